"""One mesh per frame: Wavefront OBJ (text) and binary PLY, written by hand with numpy.

Both open in Blender and MeshLab; neither needs open3d, so a worker writing thousands of
frames stays light. Writers are picked by file ending from `MESH_WRITERS`.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from .. import atomic

__all__ = ["MESH_WRITERS", "write_mesh", "write_obj", "write_ply", "obj_bytes", "ply_bytes", "scene_obj_bytes",
           "scene_ply_bytes", "SCENE_WRITERS"]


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


def _rows(out, fmt, A):
    """Write one formatted line per row of A (Python's % over the whole table: faster than savetxt)."""
    A = np.asarray(A)
    if len(A):
        out.write(((fmt + "\n") * len(A)) % tuple(A.reshape(-1).tolist()))


def scene_obj_bytes(parts, mtllib=(), comment=None):
    """OBJ text of several parts (an `o` each), with `vt` / `vn` and `usemtl` where they have them.

    parts : list of dicts with name, V (n, 3), F (m, 3) and optionally
      normals (n, 3); uv (n, 2) per vertex, or corner_uv = (UV (u, 2), F_uv (m, 3)) per corner;
      materials (list of names) + face_material (m,) int index into them.
    mtllib : material library file names for the `mtllib` line.
    """
    out = io.StringIO()
    if comment:
        out.write("".join(f"# {line}\n" for line in str(comment).splitlines()))
    if mtllib:
        out.write(f"mtllib {' '.join(mtllib)}\n")
    nv = nt = nn = 0
    for p in parts:
        V, F = _check(p["V"], p["F"])
        out.write(f"o {p['name']}\n")
        _rows(out, "v %.6f %.6f %.6f", V)
        Ft = None
        if p.get("corner_uv") is not None:
            UV, Ft = p["corner_uv"]
            _rows(out, "vt %.6f %.6f", UV)
            Ft = np.asarray(Ft) + nt + 1
            nt += len(UV)
        elif p.get("uv") is not None:
            _rows(out, "vt %.6f %.6f", p["uv"])
            Ft = F + nt + 1
            nt += len(V)
        Fn = None
        if p.get("normals") is not None:
            _rows(out, "vn %.5f %.5f %.5f", p["normals"])
            Fn = F + nn + 1
            nn += len(V)
        Fv = F + nv + 1
        nv += len(V)
        names = p.get("materials") or [None]
        fm = p.get("face_material")
        fm = np.zeros(len(F), np.int64) if fm is None or len(fm) != len(F) else np.asarray(fm)
        for k, mname in enumerate(names):
            sel = np.flatnonzero(fm == k)
            if not len(sel):
                continue
            if mname:
                out.write(f"usemtl {mname}\n")
            cols = [Fv[sel]] + ([Ft[sel]] if Ft is not None else []) + ([Fn[sel]] if Fn is not None else [])
            if Ft is not None and Fn is not None:
                fmt = "f %d/%d/%d %d/%d/%d %d/%d/%d"
                rows = np.stack(cols, axis=2).reshape(len(sel), 9)
            elif Ft is not None:
                fmt, rows = "f %d/%d %d/%d %d/%d", np.stack(cols, axis=2).reshape(len(sel), 6)
            elif Fn is not None:
                fmt, rows = "f %d//%d %d//%d %d//%d", np.stack(cols, axis=2).reshape(len(sel), 6)
            else:
                fmt, rows = "f %d %d %d", Fv[sel]
            _rows(out, fmt, rows)
    return out.getvalue().encode("utf-8")


def scene_ply_bytes(parts, comment=None):
    """Binary PLY of several parts merged into one mesh: x y z, nx ny nz where every part has
    normals, s t where every part has per-vertex UVs, red green blue where every part has colours."""
    Vs, Fs, base = [], [], 0
    for p in parts:
        V, F = _check(p["V"], p["F"])
        Vs.append(V)
        Fs.append(F + base)
        base += len(V)
    V, F = np.concatenate(Vs), np.concatenate(Fs)
    cols = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    data = {"x": V[:, 0], "y": V[:, 1], "z": V[:, 2]}
    if all(p.get("normals") is not None for p in parts):
        N = np.concatenate([p["normals"] for p in parts])
        cols += [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
        data.update(nx=N[:, 0], ny=N[:, 1], nz=N[:, 2])
    if all(p.get("uv") is not None for p in parts):
        UV = np.concatenate([p["uv"] for p in parts])
        cols += [("s", "<f4"), ("t", "<f4")]
        data.update(s=UV[:, 0], t=UV[:, 1])
    if all(p.get("colors") is not None for p in parts):
        C = np.clip(np.concatenate([p["colors"] for p in parts]) * 255 + 0.5, 0, 255)
        cols += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        data.update(red=C[:, 0], green=C[:, 1], blue=C[:, 2])
    names = {"<f4": "float", "u1": "uchar"}
    lines = ["ply", "format binary_little_endian 1.0"]
    if comment:
        lines += [f"comment {line}" for line in str(comment).splitlines()]
    lines += [f"element vertex {len(V)}"] + [f"property {names[t]} {n}" for n, t in cols]
    lines += [f"element face {len(F)}", "property list uchar int vertex_indices", "end_header"]
    vert = np.empty(len(V), cols)
    for n, _ in cols:
        vert[n] = data[n]
    faces = np.empty(len(F), dtype=[("n", "u1"), ("v", "<i4", (3,))])
    faces["n"] = 3
    faces["v"] = F
    return ("\n".join(lines) + "\n").encode("ascii") + vert.tobytes() + faces.tobytes()


SCENE_WRITERS = {".obj": lambda path, parts, mtllib=(), comment=None: atomic.write_bytes(
                     path, scene_obj_bytes(parts, mtllib, comment)),
                 ".ply": lambda path, parts, mtllib=(), comment=None: atomic.write_bytes(
                     path, scene_ply_bytes(parts, comment))}

MESH_WRITERS = {".obj": write_obj, ".ply": write_ply}


def write_mesh(path, V, F, comment=None):
    """Write (V, F) by the path's ending (.obj or .ply)."""
    ending = Path(path).suffix.lower()
    if ending not in MESH_WRITERS:
        raise ValueError(f"{path}: cannot write {ending or 'no ending'!r} meshes; known: "
                         f"{', '.join(MESH_WRITERS)}")
    return MESH_WRITERS[ending](path, V, F, comment)
