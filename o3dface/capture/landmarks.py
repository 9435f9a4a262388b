"""Landmark streams: per-frame 3D points from another tracker (any fixed N, e.g. the Kinect
SDK's 121 face points), as CSV, JSON or NPZ. The formats are in
data_schema/landmark_stream.schema.json (JSON; CSV and NPZ are described there too):

    CSV   header `frame,timestamp,point,x,y,z`, one row per point (long format)
    JSON  {"format": "o3dface-landmark-stream", "version": 1, "units": "mm", "fps": 30,
           "num_points": N, "frames": [{"index": 0, "timestamp": 0.0, "points": [[x, y, z], ...]}]}
    NPZ   points (T, N, 3); optional timestamps (T,), fps (), units ()

Coordinates are camera space (x right, y down, z away from the camera), converted to mm from
`units` (mm, cm or m). Without an fps, it comes from the timestamps. Frames carry `landmarks`
(N, 3) float64 and no images.

The index rule. Frame indices (JSON `index`, CSV `frame`; NPZ frames are numbered by
position) are whole numbers from 0 to 2^31 - 1 that strictly increase in file order; gaps
are allowed (frames the other tracker dropped). A JSON frame without an index follows the
one before (the first is 0). A stream with a repeated, decreasing, negative or non-integer
index is refused as a whole (SourceError naming the first offending frame): a shuffled or
duplicated stream cannot be played back without guessing, and guessing loses frames. In a
CSV the rows of one frame are contiguous (a frame number seen again after another frame is a
repeat); its point numbers are 0..N-1, each once, in any row order.

Per frame, never aborting the stream: a frame with a missing or repeated point number, a
point count other than the stream's usual N, a non-finite coordinate or one beyond 1 km
(MAX_COORD_MM) is skipped and counted by reason ("malformed points", "wrong point count",
"non-finite points", "points beyond 1 km"). A timestamp that is absent or not a finite
number is replaced by index / fps.

Hostile files: regular files only, at most MAX_STREAM_BYTES; JSON through o3dface.safeio
(bounded depth, no NaN / Infinity / huge integers); an NPZ's array headers are read first and
a shape claiming more bytes than the member holds is refused before anything is allocated;
'timestamps' must be (T,). Every problem is one SourceError naming the file.
"""

from __future__ import annotations

import csv
import zipfile
import zlib
from pathlib import Path

import numpy as np

from o3dface.capture import Frame, Source, SourceError, positive_number

__all__ = ["LandmarkSource", "read_landmark_stream", "write_landmark_stream", "UNITS"]

UNITS = {"mm": 1.0, "cm": 10.0, "m": 1000.0}
FORMAT = "o3dface-landmark-stream"


MAX_INDEX = 2**31 - 1
MAX_COORD_MM = 1e6             # a point farther than 1 km from the camera is not a face
MAX_STREAM_BYTES = 2**30       # a landmark file over 1 GB is refused before it is read
NPZ_MAX_RATIO = 1100           # deflate cannot expand more than ~1032x


def _units(u, path):
    if not isinstance(u, str) or u not in UNITS:
        raise SourceError(f"{path}: unknown units {u!r} (known: mm, cm, m)")
    return UNITS[u]


def _time(t):
    """A timestamp in seconds, or nan (absent, or not a finite number: index / fps is used)."""
    if isinstance(t, bool) or not isinstance(t, (int, float)):
        return np.nan
    t = float(t)
    return t if np.isfinite(t) else np.nan


def check_indices(path, indices):
    """SourceError unless frame `indices` are whole numbers 0 <= i <= MAX_INDEX that strictly
    increase in file order (see the module docstring: the index rule)."""
    prev = -1
    for pos, i in enumerate(indices):
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i <= MAX_INDEX:
            raise SourceError(f"{path}: frame {pos}: index {i!r} is not a whole number from 0 to {MAX_INDEX}")
        if i <= prev:
            what = "repeats" if i == prev else "is lower than"
            raise SourceError(f"{path}: frame {pos}: index {i} {what} the previous frame's ({prev}); frame indices "
                              f"must strictly increase in file order")
        prev = i


def _read_csv(path, units):
    from o3dface.safeio import check_regular

    st = check_regular(path, SourceError)
    if st.st_size > MAX_STREAM_BYTES:
        raise SourceError(f"{path}: {st.st_size} bytes, over the {MAX_STREAM_BYTES} byte limit for a landmark stream")
    order, rows = [], {}
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            need = {"frame", "timestamp", "point", "x", "y", "z"}
            if reader.fieldnames is None or not need <= set(reader.fieldnames):
                raise SourceError(f"{path}: a landmark CSV needs the header frame,timestamp,point,x,y,z")
            for line, r in enumerate(reader, start=2):
                try:
                    f, k = int(r["frame"]), int(r["point"])
                    t = float(r["timestamp"])
                    xyz = (float(r["x"]), float(r["y"]), float(r["z"]))
                except (TypeError, ValueError):
                    raise SourceError(f"{path}: line {line}: not numbers") from None
                if not order or order[-1] != f:
                    if f in rows:
                        raise SourceError(f"{path}: line {line}: frame {f} appears again after frame {order[-1]}; "
                                          "a frame's rows must be together and frame numbers must strictly increase")
                    order.append(f)
                    rows[f] = [t, {}, False]
                entry = rows[f]
                if k in entry[1] or not 0 <= k <= MAX_INDEX:
                    entry[2] = True            # a repeated or impossible point number: the frame is malformed
                entry[1][k] = xyz
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise SourceError(f"{path}: cannot read ({exc})") from None
    check_indices(path, order)
    frames = []
    for f in order:
        t, pts, bad = rows[f]
        ids = sorted(pts)
        ok = not bad and ids == list(range(len(ids)))
        P = np.array([pts[k] for k in ids], np.float64) if ok else None
        frames.append((f, _time(t), P))
    return frames, None, _units(units, path)


def _read_json(path, units):
    from o3dface.safeio import load_json

    doc = load_json(path, SourceError, max_bytes=MAX_STREAM_BYTES, what="landmark stream")
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or not isinstance(doc.get("frames"), list):
        raise SourceError(f"{path}: not a landmark stream (needs \"format\": \"{FORMAT}\" and a frames list)")
    scale = _units(doc.get("units", units), path)
    frames, prev = [], -1
    for pos, fr in enumerate(doc["frames"]):
        fr = fr if isinstance(fr, dict) else {}
        index = fr.get("index", prev + 1)
        try:
            P = np.asarray(fr["points"], np.float64)
        except (KeyError, TypeError, ValueError):
            P = None
        frames.append((index, _time(fr.get("timestamp")), P))
        prev = index if isinstance(index, int) and not isinstance(index, bool) else prev + 1
    check_indices(path, [f[0] for f in frames])
    return frames, doc.get("fps"), scale


def _npz_headers(path):
    """{member: (shape, dtype)} of an NPZ's arrays, read from their headers, after checking
    that each claimed size fits in the member and the member in its compressed bytes: a tiny
    file cannot make np.load allocate gigabytes."""
    out = {}
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
            if info.file_size > NPZ_MAX_RATIO * info.compress_size + 2**20 or info.file_size > 4 * MAX_STREAM_BYTES:
                raise SourceError(f"{path}: member {name!r} claims {info.file_size} bytes from "
                                  f"{info.compress_size} compressed bytes")
            with zf.open(info) as fh:
                major, _ = np.lib.format.read_magic(fh)
                read = {1: np.lib.format.read_array_header_1_0, 2: np.lib.format.read_array_header_2_0}.get(major)
                if read is None:
                    raise ValueError(f"unsupported .npy version {major}")
                shape, _, dtype = read(fh)
            if dtype.hasobject:
                raise SourceError(f"{path}: member {name!r} holds Python objects (not read, for safety)")
            if any(int(n) < 0 for n in shape):
                raise ValueError(f"negative dimension in {name!r}")
            if any(int(n) > MAX_INDEX for n in shape):     # (2^40, 0, 3) holds no bytes but 2^40 frames
                raise SourceError(f"{path}: member {name!r} claims shape {tuple(shape)}, a dimension over {MAX_INDEX}")
            need = int(np.prod([int(n) for n in shape], dtype=object)) * dtype.itemsize
            if need > info.file_size:
                raise SourceError(f"{path}: member {name!r} claims shape {tuple(shape)} ({need} bytes) but holds "
                                  f"{info.file_size} bytes")
            out[name] = (tuple(shape), dtype)
    return out


def _read_npz(path, units):
    from o3dface.safeio import check_regular

    st = check_regular(path, SourceError)
    if st.st_size > MAX_STREAM_BYTES:
        raise SourceError(f"{path}: {st.st_size} bytes, over the {MAX_STREAM_BYTES} byte limit for a landmark stream")
    try:
        if st.st_size == 0:
            raise ValueError("empty file")
        heads = _npz_headers(path)
        if "points" not in heads:
            raise KeyError("points")
        shape, dtype = heads["points"]
        if len(shape) != 3 or shape[2] != 3 or shape[1] == 0 or dtype.kind not in "biuf":
            raise SourceError(f"{path}: 'points' must be (T, N, 3) numbers, got {shape} {dtype}")
        if "timestamps" in heads and heads["timestamps"][0] != (shape[0],):
            raise SourceError(f"{path}: 'timestamps' must be ({shape[0]},), one per frame, got "
                              f"{heads['timestamps'][0]}")
        with np.load(path, allow_pickle=False) as d:
            P = np.asarray(d["points"], np.float64)
            ts = np.asarray(d["timestamps"], np.float64) if "timestamps" in d.files else None
            fps = d["fps"][()] if "fps" in d.files else None
            units = str(d["units"]) if "units" in d.files else units
    except SourceError:
        raise
    except (OSError, ValueError, KeyError, EOFError, TypeError, zipfile.BadZipFile, NotImplementedError,
            RuntimeError, zlib.error) as exc:
        raise SourceError(f"{path}: not a landmark NPZ with a (T, N, 3) 'points' array ({exc})") from None
    frames = [(i, np.nan if ts is None else _time(float(ts[i])), P[i]) for i in range(len(P))]
    return frames, fps, _units(units, path)


_READERS = {".csv": _read_csv, ".json": _read_json, ".npz": _read_npz}


def read_landmark_stream(path, units="mm"):
    """(frames list of (index, timestamp s or nan, (N, 3) array or None), fps or None, mm scale)."""
    ending = Path(path).suffix.lower()
    if ending not in _READERS:
        raise SourceError(f"{path}: unknown landmark stream ending {ending!r} (known: .csv, .json, .npz)")
    return _READERS[ending](path, units)


class LandmarkSource(Source):
    """Frames of a landmark stream (Frame.landmarks (N, 3) mm; no images)."""

    kind = "landmarks"

    def __init__(self, path, units="mm", fps=None):
        super().__init__()
        self.path = Path(path)
        self.frames, file_fps, self.scale = read_landmark_stream(path, units)
        if file_fps is not None:
            file_fps = positive_number(file_fps, "fps", path)
        ts = np.array([t for _, t, _ in self.frames], np.float64)
        steps = np.diff(ts[np.isfinite(ts)])
        from_times = 1.0 / np.median(steps) if len(steps) and np.median(steps) > 0 else None
        self.fps = float(fps or file_fps or from_times or 30.0)
        sizes = [len(P) for _, _, P in self.frames if P is not None and P.ndim == 2]
        if not sizes:
            raise SourceError(f"{path}: no frames with points")
        self.num_points = int(np.bincount(sizes).argmax())

    def __len__(self):
        return len(self.frames)

    def __iter__(self):
        for index, t, P in self.frames:
            if P is None or P.ndim != 2 or P.shape[1] != 3 or len(P) == 0:
                self._skip(index, "malformed points")
            elif len(P) != self.num_points:
                self._skip(index, "wrong point count")
            elif not np.all(np.isfinite(P)):
                self._skip(index, "non-finite points")
            elif np.abs(P).max() * self.scale > MAX_COORD_MM:
                self._skip(index, "points beyond 1 km")
            else:
                yield Frame(landmarks=P * self.scale, timestamp=index / self.fps if np.isnan(t) else t,
                            index=index)


def write_landmark_stream(path, points, timestamps=None, fps=30.0):
    """Write (T, N, 3) mm points as a landmark stream; the format follows the ending.

    timestamps : (T,) float64 seconds, or None for index / fps.   fps : float > 0.
    """
    from o3dface import atomic

    P = np.asarray(points, np.float64)
    if P.ndim != 3 or P.shape[2] != 3:
        raise ValueError(f"points must be (T, N, 3), got {P.shape}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    fps = float(fps)
    ts = np.arange(len(P)) / fps if timestamps is None else np.asarray(timestamps, np.float64)
    if ts.shape != (len(P),):
        raise ValueError(f"timestamps must be ({len(P)},), one per frame, got {ts.shape}")
    ending = Path(path).suffix.lower()
    if ending == ".npz":
        return atomic.save_npz(path, points=P, timestamps=ts, fps=np.float64(fps), units=np.str_("mm"))
    if ending == ".json":
        return atomic.write_json(path, {"format": FORMAT, "version": 1, "units": "mm", "fps": fps,
                                        "num_points": P.shape[1],
                                        "frames": [{"index": i, "timestamp": float(ts[i]),
                                                    "points": P[i].round(4).tolist()} for i in range(len(P))]},
                                 indent=None)
    if ending == ".csv":
        lines = ["frame,timestamp,point,x,y,z"]
        for i in range(len(P)):
            lines += [f"{i},{ts[i]:.6f},{k},{x:.4f},{y:.4f},{z:.4f}" for k, (x, y, z) in enumerate(P[i])]
        return atomic.write_text(path, "\n".join(lines) + "\n")
    raise ValueError(f"unknown landmark stream ending {ending!r} (known: .csv, .json, .npz)")
