"""Takes of ARKit weights: read any weights file, write the JSON per-frame dump.

    take = read_weights(path)        # WeightsTake: weights (T, 52), pose (T, 9), times (T,), fps
    write_weights_json(path, take)   # {"format": "o3dface.arkit-weights", ...}
    is_weights_file(path)            # a --recording that is weights, not frames

Read (names in any of the three styles, o3dface.arkit.names; unknown columns are ignored):
- Live Link Face CSV (`Timecode,BlendShapeCount,...`): times from the timecodes at the take's
  rate (given; else, for a take longer than a second, the smallest common rate above the
  largest frame field seen; else 60, Live Link Face's default).
- Any CSV with a header naming ARKit shapes, and optionally `timestamp` (s), `timestamp_ms`,
  `time` or `frame` columns (MediaPipe exports, spreadsheets).
- JSON: our dump; or a list of frames (or {"frames": [...]}) where a frame is {name: weight}
  or MediaPipe's {"blendshapes" | "face_blendshapes" | "categories": [{"category_name" |
  "categoryName", "score"}]} (a list of faces: the first), with `timestamp_ms` or `timestamp` (s).
Weights are checked finite; a file over 256 MB, with no ARKit name or no frame, is refused
(WeightsError, one line).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .livelink import LivelinkError, parse_timecode
from .names import ARKIT_NAMES, POSE_NAMES, normalise_name

__all__ = ["WeightsTake", "WeightsError", "read_weights", "write_weights_json", "is_weights_file",
           "weights_json_doc", "MAX_BYTES"]

MAX_BYTES = 256 << 20
FORMAT = "o3dface.arkit-weights"
_RATES = (24.0, 25.0, 30.0, 48.0, 50.0, 60.0, 120.0, 240.0)
_TIME_COLUMNS = ("timestamp", "time", "timestamp_ms", "frame")
_POSE = {n.lower(): i for i, n in enumerate(POSE_NAMES)}


class WeightsError(ValueError):
    """A weights file that cannot be read, with the reason."""


@dataclass
class WeightsTake:
    """weights : (T, 52) float64 in ARKIT_NAMES order.  pose : (T, 9) float64 radians (POSE_NAMES).
    times : (T,) float64 s, increasing.  fps : float.  present : (52,) bool, shapes the file had."""

    weights: np.ndarray
    pose: np.ndarray
    times: np.ndarray
    fps: float
    present: np.ndarray
    source: str = ""

    def __len__(self):
        return len(self.weights)


def _table(columns, rows, where):
    """(weights (T, 52), pose (T, 9), present (52,)) from named columns of float rows."""
    W = np.zeros((len(rows), len(ARKIT_NAMES)))
    P = np.zeros((len(rows), len(POSE_NAMES)))
    present = np.zeros(len(ARKIT_NAMES), bool)
    for c, name in enumerate(columns):
        a = normalise_name(name)
        if a is not None:
            W[:, ARKIT_NAMES.index(a)] = rows[:, c]
            present[ARKIT_NAMES.index(a)] = True
        elif str(name).strip().lower() in _POSE:
            P[:, _POSE[str(name).strip().lower()]] = rows[:, c]
    if not present.any():
        raise WeightsError(f"{where}: no column is an ARKit blendshape name (e.g. eyeBlinkLeft)")
    if not (np.isfinite(W).all() and np.isfinite(P).all()):
        raise WeightsError(f"{where}: a weight is not a finite number")
    return W, P, present


def _floats(rows, where, first_line=2):
    out = []
    for k, r in enumerate(rows):
        try:
            out.append([float(x) if x.strip() else 0.0 for x in r])
        except ValueError:
            raise WeightsError(f"{where}: line {k + first_line}: not a number in {r[:4]}...") from None
    return np.array(out, np.float64)


def _guess_rate(max_frame_field):
    return next((r for r in _RATES if r > max_frame_field), 60.0)


def _read_csv(text, where, fps=None):
    rows = [r for r in csv.reader(io.StringIO(text)) if r and any(x.strip() for x in r)]
    if len(rows) < 2:
        raise WeightsError(f"{where}: no frame (a header and at least one row are needed)")
    header = [h.strip() for h in rows[0]]
    body = rows[1:]
    if any(len(r) != len(header) for r in body):
        bad = next(k for k, r in enumerate(body) if len(r) != len(header))
        raise WeightsError(f"{where}: line {bad + 2} has {len(body[bad])} cells, the header {len(header)}")
    low = [h.lower() for h in header]
    if low[0] == "timecode":                                     # Live Link Face
        try:
            tc = [parse_timecode(r[0]) for r in body]
        except LivelinkError as exc:
            raise WeightsError(f"{where}: {exc}") from None
        whole_seconds = {sec for sec, _, _ in tc}
        # the rate: given; else, once the take crosses a second, the smallest common rate above
        # its largest frame field; else Live Link Face's default, 60
        rate = float(fps) if fps else (_guess_rate(max(f for _, f, _ in tc)) if len(whole_seconds) > 1 else 60.0)
        times = np.array([s + (f + sub) / rate for s, f, sub in tc])
        times -= times[0]
        keep = [c for c, h in enumerate(low) if h not in ("timecode", "blendshapecount")]
    else:
        keep = [c for c, h in enumerate(low) if h not in _TIME_COLUMNS]
        times, rate = None, float(fps) if fps else None
    vals = _floats([[r[c] for c in keep] for r in body], where)
    W, P, present = _table([header[c] for c in keep], vals, where)
    if times is None:
        times, rate = _times_from_columns(low, body, where, rate)
    return WeightsTake(W, P, times, rate, present, where)


def _times_from_columns(low, body, where, rate):
    for col, scale in (("timestamp", 1.0), ("time", 1.0), ("timestamp_ms", 1e-3)):
        if col in low:
            t = _floats([[r[low.index(col)]] for r in body], where)[:, 0] * scale
            return t - t[0], rate or _rate_of(t)
    rate = rate or 30.0
    if "frame" in low:
        f = _floats([[r[low.index("frame")]] for r in body], where)[:, 0]
        return (f - f[0]) / rate, rate
    return np.arange(len(body)) / rate, rate


def _rate_of(t):
    d = np.diff(t)
    return float(1.0 / np.median(d)) if len(d) and np.median(d) > 0 else 30.0


def _frame_weights(frame, where, k):
    """{name: value} of one JSON frame."""
    if not isinstance(frame, dict):
        raise WeightsError(f"{where}: frame {k} is not an object")
    for key in ("blendshapes", "face_blendshapes", "faceBlendshapes", "categories"):
        if key in frame:
            cats = frame[key]
            if isinstance(cats, list) and cats and isinstance(cats[0], list):
                cats = cats[0]                                   # several faces: the first
            if isinstance(cats, dict) and "categories" in cats:
                cats = cats["categories"]
            if not isinstance(cats, list):
                raise WeightsError(f"{where}: frame {k}: {key} is not a list")
            out = {}
            for c in cats:
                if isinstance(c, dict):
                    name = c.get("category_name", c.get("categoryName", c.get("name")))
                    if name is not None:
                        out[str(name)] = c.get("score", c.get("value", 0.0))
            return out
    if "weights" in frame and isinstance(frame["weights"], dict):
        return frame["weights"]
    return {n: v for n, v in frame.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}


def _doc_fps(doc, where):
    """A document's "fps" (None when absent); WeightsError when it is not a number > 0."""
    v = doc.get("fps") if isinstance(doc, dict) else None
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v < 1e6):
        raise WeightsError(f"{where}: fps must be a number > 0, got {v!r}")
    return float(v)


def _read_json(text, where, fps=None):
    from ..safeio import loads_json

    doc = loads_json(text, where, WeightsError)
    if isinstance(doc, dict) and doc.get("format") == FORMAT:
        names = doc.get("names")
        frames = doc.get("frames")
        if not isinstance(names, list) or not isinstance(frames, list) or not frames:
            raise WeightsError(f"{where}: needs 'names' and a non-empty 'frames' list")
        try:
            vals = np.array([f["values"] for f in frames], np.float64)
            times = np.array([f["time"] for f in frames], np.float64)
        except (KeyError, TypeError, ValueError):
            raise WeightsError(f"{where}: each frame needs 'time' and 'values' (one per name)") from None
        if vals.ndim != 2 or vals.shape[1] != len(names):
            raise WeightsError(f"{where}: each frame needs one value per name ({len(names)})")
        W, P, present = _table(names, vals, where)
        if times.ndim != 1 or not np.isfinite(times).all():
            raise WeightsError(f"{where}: each frame's 'time' must be a finite number")
        return WeightsTake(W, P, times - times[0], float(fps or _doc_fps(doc, where) or _rate_of(times)), present, where)
    frames = doc.get("frames") if isinstance(doc, dict) else doc
    if not isinstance(frames, list) or not frames:
        raise WeightsError(f"{where}: no frames (want a list of frames or {{\"frames\": [...]}})")
    dicts = [_frame_weights(f, where, k) for k, f in enumerate(frames)]
    names = list(dict.fromkeys(n for d in dicts for n in d))
    try:
        vals = np.array([[float(d.get(n, 0.0)) for n in names] for d in dicts], np.float64)
    except (TypeError, ValueError):
        raise WeightsError(f"{where}: a weight is not a number") from None
    W, P, present = _table(names, vals.reshape(len(dicts), len(names)), where)
    t = []
    try:
        for f in frames:
            if "timestamp_ms" in f:
                t.append(float(f["timestamp_ms"]) * 1e-3)
            elif "timestamp" in f:
                t.append(float(f["timestamp"]))
    except (TypeError, ValueError):
        raise WeightsError(f"{where}: a timestamp is not a number") from None
    if not np.isfinite(t).all():
        raise WeightsError(f"{where}: a timestamp is not a finite number")
    if len(t) == len(frames):
        times = np.array(t) - t[0]
        rate = float(fps or _doc_fps(doc, where) or _rate_of(times))
    else:
        rate = float(fps or _doc_fps(doc, where) or 30.0)
        times = np.arange(len(frames)) / rate
    return WeightsTake(W, P, times, rate, present, where)


def read_weights(path, fps=None):
    """A WeightsTake from a weights file (see the module doc); WeightsError with one line."""
    from ..safeio import SafeReadError, read_regular

    where = str(path)
    try:
        data = read_regular(path, MAX_BYTES, WeightsError, what="weights file")
    except SafeReadError as exc:
        raise WeightsError(str(exc)) from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise WeightsError(f"{where}: not UTF-8 text") from None
    take = _read_json(text, where, fps) if Path(path).suffix.lower() == ".json" else _read_csv(text, where, fps)
    if not (np.isfinite(take.fps) and 0 < take.fps <= 1000):
        raise WeightsError(f"{where}: a frame rate of {take.fps:g} fps is out of range (0, 1000]")
    if len(take.times) > 1 and not np.all(np.diff(take.times) > 0):
        take.times = np.arange(len(take)) / take.fps     # repeated / decreasing times: the rate
    return take


def is_weights_file(path):
    """True when `path` is a .csv / .json file whose start names ARKit shapes (not landmarks)."""
    p = Path(str(path))
    if p.suffix.lower() not in (".csv", ".json") or not p.is_file():
        return False
    try:
        with open(p, "rb") as fh:
            head = fh.read(4096).decode("utf-8", "replace")
    except OSError:
        return False
    if p.suffix.lower() == ".csv":
        first = head.lstrip("\ufeff").splitlines()[0] if head.strip() else ""
        return any(normalise_name(c) for c in first.split(","))
    if FORMAT in head:
        return True
    low = head.lower()
    return ("blendshapes" in low or "categories" in low) or any(
        f'"{n.lower()}"' in low for n in ("eyeBlinkLeft", "jawOpen", "EyeBlinkLeft", "eyeBlink_L"))


def weights_json_doc(take, style="arkit"):
    """Our per-frame JSON dump of a take: names (52 then the 9 pose values), fps, frames."""
    from .names import styled

    names = [styled(n, style) for n in ARKIT_NAMES] + list(POSE_NAMES)
    V = np.hstack([take.weights, take.pose])
    return {"format": FORMAT, "version": 1, "fps": float(take.fps), "names": names,
            "frames": [{"frame": k, "time": round(float(t), 6), "values": [round(float(v), 6) for v in row]}
                       for k, (t, row) in enumerate(zip(take.times, V))]}


def write_weights_json(path, take, style="arkit"):
    from .. import atomic

    return atomic.write_json(path, weights_json_doc(take, style), indent=None)
