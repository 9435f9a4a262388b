"""glTF 2.0 binary (.glb) with an animated face: morph targets played by an animation.

Written by hand (numpy + struct + json), so no glTF library is needed at run time. The file
has one node with the rest mesh, K morph targets (POSITION and NORMAL offsets) and one
animation whose `weights` channel plays them at the recording's times (LINEAR, so a viewer
interpolates between frames exactly as a linear blend of the two shapes).

Bases (`basis=`):
- "frames" (default): one morph target per frame, weights one-hot per key. Exact; the file
  grows as T * n * 24 bytes plus T * T * 4 for the weight keys.
- "pca": the K leading principal components of the frame offsets (weights scaled into
  [-1, 1]). Much smaller for long takes; for the linear deformers the offsets have rank at
  most 3 * 38 = 114, so K = 114 is exact up to float32.

glTF units are metres and +y up, +z towards the viewer: vertices are scaled by `unit`
(metres per input unit; None, the default: guessed from the face's size as
o3dface.mesh.guess_unit does, so mm data gets 0.001, cm 0.01, metres 1). This writes one mesh
in its own axes; `o3dface.export.scene_glb.write_scene_glb` writes a whole target scene. Blender and three.js read the morph target names from `mesh.extras.targetNames`.
"""

from __future__ import annotations

import json
import struct

import numpy as np

from .. import atomic
from ..mesh import vertex_normals as _vertex_normals

__all__ = ["write_glb", "glb_bytes", "vertex_normals"]

_FLOAT, _UINT16, _UINT32 = 5126, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def vertex_normals(V, F):
    """(n, 3) float64 unit area-weighted vertex normals (zero-area vertices get +z)."""
    return _vertex_normals(V, F, zero=(0.0, 0.0, 1.0))


class _Bin:
    """Accumulates buffer views (4-byte aligned) and accessors."""

    def __init__(self):
        self.chunks, self.size, self.views, self.accessors = [], 0, [], []

    def add(self, array, component, kind, target=None, minmax=False):
        data = np.ascontiguousarray(array).tobytes()
        view = {"buffer": 0, "byteOffset": self.size, "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        self.chunks.append(data)
        self.size += len(data)
        pad = (-self.size) % 4
        if pad:
            self.chunks.append(b"\0" * pad)
            self.size += pad
        self.views.append(view)
        count = int(np.size(array)) if kind == "SCALAR" else int(len(array))
        acc = {"bufferView": len(self.views) - 1, "componentType": component, "count": int(count),
               "type": kind}
        if minmax:
            a = np.asarray(array, np.float64).reshape(count, -1)
            acc["min"] = [float(x) for x in a.min(axis=0)]
            acc["max"] = [float(x) for x in a.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def data(self):
        return b"".join(self.chunks)


def _basis(offsets, basis, n_basis):
    """Morph targets (K, n, 3) and key weights (T, K) with frames ~ weights @ targets."""
    T = len(offsets)
    if basis == "frames":
        return offsets, np.eye(T)
    if basis != "pca":
        raise ValueError(f"unknown glTF basis {basis!r}; known: 'frames', 'pca'")
    X = offsets.reshape(T, -1)
    U, S, Vt = np.linalg.svd(X, full_matrices=False)
    K = min(int(n_basis or 114), len(S))
    keep = S[:K] > S[0] * 1e-9 if len(S) and S[0] > 0 else np.zeros(K, bool)
    K = max(1, int(keep.sum()))
    peak = np.abs(U[:, :K]).max(axis=0)
    peak[peak == 0] = 1.0
    weights = U[:, :K] / peak
    targets = (S[:K] * peak)[:, None] * Vt[:K]
    return targets.reshape(K, *offsets.shape[1:]), weights


def glb_bytes(V, F, frames, times, name="face", basis="frames", n_basis=None, normals=True, unit=None,
              color=(0.8, 0.62, 0.52)):
    """The bytes of a .glb; see `write_glb` for the arguments."""
    from .meshes import _check

    V, F = _check(V, F)
    frames = np.asarray(frames, np.float64)
    times = np.asarray(times, np.float64)
    if frames.ndim != 3 or frames.shape[1:] != V.shape:
        raise ValueError(f"frames must have shape (T, {len(V)}, 3), got {frames.shape}")
    if len(frames) < 1:
        raise ValueError("a glTF animation needs at least one frame")
    if times.shape != (len(frames),):
        raise ValueError(f"times must have shape ({len(frames)},), got {times.shape}")
    if not (np.isfinite(V).all() and np.isfinite(frames).all() and np.isfinite(times).all()):
        raise ValueError("vertices, frames and times must be finite (no NaN or infinite values)")
    if len(times) > 1 and not np.all(np.diff(times) > 0):
        raise ValueError("frame times must increase strictly")
    if unit is None:
        from ..mesh import guess_unit

        unit = guess_unit(V) / 1000.0
    targets, weights = _basis(frames - V, basis, n_basis)
    b = _Bin()
    index_type = _UINT16 if len(V) < 65535 else _UINT32
    idx = b.add(F.reshape(-1).astype(np.uint16 if index_type == _UINT16 else np.uint32), index_type, "SCALAR",
                _ELEMENT_ARRAY_BUFFER)
    pos = b.add((V * unit).astype(np.float32), _FLOAT, "VEC3", _ARRAY_BUFFER, minmax=True)
    attributes = {"POSITION": pos}
    N0 = vertex_normals(V, F)
    if normals:
        attributes["NORMAL"] = b.add(N0.astype(np.float32), _FLOAT, "VEC3", _ARRAY_BUFFER)
    morphs = []
    for k, D in enumerate(targets):
        m = {"POSITION": b.add((D * unit).astype(np.float32), _FLOAT, "VEC3", _ARRAY_BUFFER, minmax=True)}
        if normals:
            # frames: each target's own normals; pca: normals of the target at weight 1
            m["NORMAL"] = b.add((vertex_normals(V + D, F) - N0).astype(np.float32), _FLOAT, "VEC3", _ARRAY_BUFFER)
        morphs.append(m)
    t0 = times - times[0]
    t_in = b.add(t0.astype(np.float32), _FLOAT, "SCALAR", minmax=True)
    w_out = b.add(weights.astype(np.float32).reshape(-1), _FLOAT, "SCALAR")
    names = ([f"frame_{i:06d}" for i in range(len(targets))] if basis == "frames"
             else [f"pc_{i:03d}" for i in range(len(targets))])
    doc = {
        "asset": {"version": "2.0", "generator": "o3dface"},
        "scene": 0,
        "scenes": [{"name": name, "nodes": [0]}],
        "nodes": [{"name": name, "mesh": 0}],
        "materials": [{"name": "skin", "pbrMetallicRoughness": {
            "baseColorFactor": [float(c) for c in color] + [1.0], "metallicFactor": 0.0, "roughnessFactor": 0.7}}],
        "meshes": [{"name": name, "primitives": [{"attributes": attributes, "indices": idx, "material": 0,
                                                   "mode": 4, "targets": morphs}],
                    "weights": [float(w) for w in weights[0]],
                    "extras": {"targetNames": names}}],
        "animations": [{"name": "retarget", "samplers": [{"input": t_in, "output": w_out, "interpolation": "LINEAR"}],
                        "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]}],
        "accessors": b.accessors,
        "bufferViews": b.views,
        "buffers": [{"byteLength": b.size}],
        "extras": {"o3dface": {"basis": basis, "frames": len(frames), "unit_m": unit,
                               "start_time_s": float(times[0])}},
    }
    js = json.dumps(doc, separators=(",", ":")).encode("utf-8")
    js += b" " * ((-len(js)) % 4)
    binary = b.data()
    total = 12 + 8 + len(js) + 8 + len(binary)
    return b"".join([struct.pack("<4sII", b"glTF", 2, total),
                     struct.pack("<I4s", len(js), b"JSON"), js,
                     struct.pack("<I4s", len(binary), b"BIN\0"), binary])


def write_glb(path, V, F, frames, times, name="face", basis="frames", n_basis=None, normals=True, unit=None):
    """Write an animated .glb atomically; returns the path.

    V : (n, 3) float64 rest vertices, mm.   F : (m, 3) int triangles.
    frames : (T, n, 3) float64 vertices per frame, mm.   times : (T,) float64 s, increasing.
    basis : 'frames' | 'pca' (n_basis components, default 114).
    unit : metres per input unit (None: guessed from the face's size: mm, cm or m).
    """
    return atomic.write_bytes(path, glb_bytes(V, F, frames, times, name, basis, n_basis, normals, unit))
