"""One mesh per frame: Wavefront OBJ (text) and binary PLY, written by hand with numpy.

Both open in Blender and MeshLab; neither needs open3d, so a worker writing thousands of
frames stays light. Writers are picked by file ending from `MESH_WRITERS`.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from .. import atomic

__all__ = ["MESH_WRITERS", "write_mesh", "write_obj", "write_ply", "obj_bytes", "ply_bytes"]


def _check(V, F):
    V = np.asarray(V, np.float64)
    F = np.asarray(F)
    if V.ndim != 2 or V.shape[1] != 3:
        raise ValueError(f"vertices must have shape (n, 3), got {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3:
        raise ValueError(f"triangles must have shape (m, 3), got {F.shape}")
    if len(F) and (F.min() < 0 or F.max() >= len(V)):
        raise ValueError(f"triangle index out of range [0, {len(V)})")
    return V, F.astype(np.int64)


def obj_bytes(V, F, comment=None):
    """OBJ text of a triangle mesh. V : (n, 3) float64, F : (m, 3) int (0-based)."""
    V, F = _check(V, F)
    out = io.StringIO()
    if comment:
        out.write("".join(f"# {line}\n" for line in str(comment).splitlines()))
    np.savetxt(out, V, fmt="v %.6f %.6f %.6f")
    np.savetxt(out, F + 1, fmt="f %d %d %d")
    return out.getvalue().encode("ascii")


def ply_bytes(V, F, comment=None):
    """Binary little-endian PLY: float32 x, y, z and uchar-counted int32 triangle lists."""
    V, F = _check(V, F)
    lines = ["ply", "format binary_little_endian 1.0"]
    if comment:
        lines += [f"comment {line}" for line in str(comment).splitlines()]
    lines += [f"element vertex {len(V)}", "property float x", "property float y", "property float z",
              f"element face {len(F)}", "property list uchar int vertex_indices", "end_header"]
    head = ("\n".join(lines) + "\n").encode("ascii")
    faces = np.empty(len(F), dtype=[("n", "u1"), ("v", "<i4", (3,))])
    faces["n"] = 3
    faces["v"] = F
    return head + V.astype("<f4").tobytes() + faces.tobytes()


def write_obj(path, V, F, comment=None):
    """Write an OBJ atomically; returns the path."""
    return atomic.write_bytes(path, obj_bytes(V, F, comment))


def write_ply(path, V, F, comment=None):
    """Write a binary PLY atomically; returns the path."""
    return atomic.write_bytes(path, ply_bytes(V, F, comment))


MESH_WRITERS = {".obj": write_obj, ".ply": write_ply}


def write_mesh(path, V, F, comment=None):
    """Write (V, F) by the path's ending (.obj or .ply)."""
    ending = Path(path).suffix.lower()
    if ending not in MESH_WRITERS:
        raise ValueError(f"{path}: cannot write {ending or 'no ending'!r} meshes; known: "
                         f"{', '.join(MESH_WRITERS)}")
    return MESH_WRITERS[ending](path, V, F, comment)
