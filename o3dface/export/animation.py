"""A whole retargeted take in one compact NPZ: rest mesh, per-frame vertex offsets, times.

Keys (format "o3dface.animation", version 1):
    vertices (n, 3) float32 rest, triangles (m, 3) int32,
    offsets (T, n, 3) float16 or float32: frame vertices minus rest, mm,
    times (T,) float64 seconds, frame_index (T,) int64 (index in the recording),
    format, version, meta (JSON text).
float16 offsets keep about 0.01 mm for offsets under 16 mm (the default stores float32
when any offset is larger than 60 mm, where float16's step passes 0.03 mm).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import atomic

__all__ = ["save_animation", "load_animation", "FORMAT"]

FORMAT = "o3dface.animation"


def save_animation(path, V, F, frames, times, frame_index=None, meta=None, dtype="auto"):
    """V : (n, 3) rest.  F : (m, 3).  frames : (T, n, 3) vertex positions.  times : (T,) s.

    `frames` may also be a callable returning an iterator of (c, n, 3) chunks (all T frames
    in order): they are then streamed into the file, never all held (`dtype` 'auto' takes
    one more pass over them to find the largest offset).
    """
    V = np.asarray(V, np.float64)
    if callable(frames):
        return _save_streamed(path, V, F, frames, np.asarray(times, np.float64), frame_index, meta, dtype)
    frames = np.asarray(frames, np.float64)
    times = np.asarray(times, np.float64)
    if frames.ndim != 3 or frames.shape[1:] != V.shape:
        raise ValueError(f"frames must have shape (T, {len(V)}, 3), got {frames.shape}")
    if times.shape != (len(frames),):
        raise ValueError(f"times must have shape ({len(frames)},), got {times.shape}")
    idx = np.arange(len(frames)) if frame_index is None else np.asarray(frame_index, np.int64)
    off = frames - V
    if dtype == "auto":
        dtype = np.float16 if (off.size == 0 or np.abs(off).max() < 60.0) else np.float32
    return atomic.save_npz(path, vertices=V.astype(np.float32), triangles=np.asarray(F, np.int32),
                           offsets=off.astype(dtype), times=times, frame_index=idx,
                           format=np.array(FORMAT), version=np.array(1),
                           meta=np.array(json.dumps(meta or {})))


def _save_streamed(path, V, F, frames, times, frame_index, meta, dtype):
    import zipfile

    T = len(times)
    if dtype == "auto":
        peak = max((float(np.abs(np.asarray(c) - V).max()) for c in frames() if len(c)), default=0.0)
        dtype = np.float16 if peak < 60.0 else np.float32
    idx = np.arange(T) if frame_index is None else np.asarray(frame_index, np.int64)
    small = {"vertices": V.astype(np.float32), "triangles": np.asarray(F, np.int32), "times": times,
             "frame_index": idx, "format": np.array(FORMAT), "version": np.array(1),
             "meta": np.array(json.dumps(meta or {}))}
    with atomic.atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED, allowZip64=True) as zf:
            for key, arr in small.items():
                with zf.open(f"{key}.npy", "w") as fh:
                    np.lib.format.write_array(fh, np.asarray(arr), allow_pickle=False)
            with zf.open("offsets.npy", "w", force_zip64=True) as fh:
                np.lib.format.write_array_header_2_0(fh, {"descr": np.dtype(dtype).str, "fortran_order": False,
                                                          "shape": (T, len(V), 3)})
                count = 0
                for c in frames():
                    c = np.asarray(c, np.float64)
                    if c.ndim != 3 or c.shape[1:] != V.shape:
                        raise ValueError(f"frames must have shape (T, {len(V)}, 3), got a chunk {c.shape}")
                    fh.write(np.ascontiguousarray(c - V, dtype).tobytes())
                    count += len(c)
                if count != T:
                    raise ValueError(f"times has {T} entries, the frames {count}")
    return Path(path)


def load_animation(path):
    """dict with V (n,3), F (m,3), frames (T,n,3) float64, times, frame_index, meta (dict).

    ValueError "<path>: not an o3dface animation .npz" for any other file (not a zip, torn,
    another NPZ, keys missing); OSError when it cannot be read at all.
    """
    import zipfile

    try:
        with np.load(path) as d:
            if "format" not in d.files or str(d["format"]) != FORMAT:
                raise KeyError("format")
            V = d["vertices"].astype(np.float64)
            return {"V": V, "F": d["triangles"].astype(np.int64),
                    "frames": V + d["offsets"].astype(np.float64), "times": d["times"],
                    "frame_index": d["frame_index"], "meta": json.loads(str(d["meta"]))}
    except (ValueError, KeyError, EOFError, zipfile.BadZipFile):
        raise ValueError(f"{path}: not an o3dface animation .npz") from None
