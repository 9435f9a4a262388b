"""Landmark streams: per-frame 3D points from another tracker (any fixed N, e.g. the Kinect
SDK's 121 face points), as CSV, JSON or NPZ. The formats are in
data_schema/landmark_stream.schema.json (JSON; CSV and NPZ are described there too):

    CSV   header `frame,timestamp,point,x,y,z`, one row per point (long format)
    JSON  {"format": "o3dface-landmark-stream", "version": 1, "units": "mm", "fps": 30,
           "num_points": N, "frames": [{"index": 0, "timestamp": 0.0, "points": [[x, y, z], ...]}]}
    NPZ   points (T, N, 3); optional timestamps (T,), fps (), units ()

Coordinates are camera space (x right, y down, z away from the camera), converted to mm from
`units` (mm, cm or m). Without an fps, it comes from the timestamps. A frame with the wrong number of points or non-finite values is skipped
and counted. Frames carry `landmarks` (N, 3) float64 and no images.
"""

from __future__ import annotations

import csv
import json
import zipfile
from pathlib import Path

import numpy as np

from o3dface.capture import Frame, Source, SourceError, positive_number

__all__ = ["LandmarkSource", "read_landmark_stream", "write_landmark_stream", "UNITS"]

UNITS = {"mm": 1.0, "cm": 10.0, "m": 1000.0}
FORMAT = "o3dface-landmark-stream"


def _units(u, path):
    if not isinstance(u, str) or u not in UNITS:
        raise SourceError(f"{path}: unknown units {u!r} (known: mm, cm, m)")
    return UNITS[u]


def _read_csv(path, units):
    rows = {}
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            need = {"frame", "timestamp", "point", "x", "y", "z"}
            if reader.fieldnames is None or not need <= set(reader.fieldnames):
                raise SourceError(f"{path}: a landmark CSV needs the header frame,timestamp,point,x,y,z")
            for line, r in enumerate(reader, start=2):
                try:
                    f, t, k = int(r["frame"]), float(r["timestamp"]), int(r["point"])
                    xyz = (float(r["x"]), float(r["y"]), float(r["z"]))
                except (TypeError, ValueError):
                    raise SourceError(f"{path}: line {line}: not numbers") from None
                rows.setdefault(f, [t, {}])[1][k] = xyz
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise SourceError(f"{path}: cannot read ({exc})") from None
    frames = []
    for f in sorted(rows):
        t, pts = rows[f]
        ids = sorted(pts)
        P = np.array([pts[k] for k in ids], np.float64) if ids == list(range(len(ids))) else None
        frames.append((f, t, P))
    return frames, None, _units(units, path)


def _read_json(path, units):
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        raise SourceError(f"{path}: not a JSON file") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or not isinstance(doc.get("frames"), list):
        raise SourceError(f"{path}: not a landmark stream (needs \"format\": \"{FORMAT}\" and a frames list)")
    scale = _units(doc.get("units", units), path)
    frames = []
    for i, fr in enumerate(doc["frames"]):
        try:
            P = np.asarray(fr["points"], np.float64)
            frames.append((int(fr.get("index", i)), float(fr.get("timestamp", np.nan)), P))
        except (KeyError, TypeError, ValueError):
            frames.append((i, np.nan, None))
    return frames, doc.get("fps"), scale


def _read_npz(path, units):
    try:
        with np.load(path, allow_pickle=False) as d:
            P = np.asarray(d["points"], np.float64)
            ts = np.asarray(d["timestamps"], np.float64) if "timestamps" in d.files else None
            fps = d["fps"][()] if "fps" in d.files else None
            units = str(d["units"]) if "units" in d.files else units
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise SourceError(f"{path}: not a landmark NPZ with a (T, N, 3) 'points' array ({exc})") from None
    if P.ndim != 3 or P.shape[2] != 3:
        raise SourceError(f"{path}: 'points' must be (T, N, 3), got {P.shape}")
    frames = [(i, np.nan if ts is None or i >= len(ts) else float(ts[i]), P[i]) for i in range(len(P))]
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
            if P is None or P.ndim != 2 or P.shape[1] != 3:
                self._skip(index, "malformed points")
            elif len(P) != self.num_points:
                self._skip(index, "wrong point count")
            elif not np.all(np.isfinite(P)):
                self._skip(index, "non-finite points")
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
