"""OFF (ascii) and STL (binary and ascii), read with numpy alone; every count is checked
against the file's size before anything is allocated, and a broken file is one MeshError.

STL stores each triangle's corners as positions, so vertices are merged where they are
exactly equal (an STL has no vertex ids to keep).
"""

from __future__ import annotations

import numpy as np

from .core import MeshError, read_mesh_bytes
from .scene import Part, Scene

__all__ = ["read_off", "read_stl", "READERS"]


def _read(path, name):
    return read_mesh_bytes(path, name)


def read_off(path, name):
    """One part from an ascii OFF (also COFF / NOFF: the extra per-vertex numbers are skipped)."""
    data = _read(path, name)
    lines = [ln.split(b"#", 1)[0].strip() for ln in data.splitlines()]
    lines = [ln for ln in lines if ln]
    if not lines or not lines[0].split()[0].endswith(b"OFF"):
        raise MeshError(f"{name}: not an OFF file (no 'OFF' header)")
    head = lines[0].split()[1:]
    body = lines[1:]
    if len(head) < 2:
        if not body:
            raise MeshError(f"{name}: OFF file without vertex and face counts")
        head, body = body[0].split(), body[1:]
    try:
        nv, nf = int(head[0]), int(head[1])
    except (ValueError, IndexError):
        raise MeshError(f"{name}: OFF counts are not numbers") from None
    if nv < 0 or nf < 0 or nv + nf > len(body):
        raise MeshError(f"{name}: OFF claims {nv} vertices and {nf} faces, the file has {len(body)} lines "
                        "(truncated or corrupt)")
    try:
        V = np.array([[float(x) for x in ln.split()[:3]] for ln in body[:nv]], np.float64).reshape(nv, 3)
        tris = []
        for ln in body[nv:nv + nf]:
            t = [int(x) for x in ln.split()]
            k = t[0]
            if k < 3 or len(t) < 1 + k:
                raise MeshError(f"{name}: OFF face {ln[:40]!r} is not a polygon of 3 or more vertices")
            tris.extend((t[1], t[1 + j], t[2 + j]) for j in range(1, k - 1))
    except (ValueError, IndexError):
        raise MeshError(f"{name}: OFF file holds something that is not a number") from None
    F = np.array(tris, np.int64).reshape(-1, 3)
    if len(F) == 0:
        raise MeshError(f"{name}: no triangles could be read (the OFF has no faces)")
    return Scene(str(path), "off", [Part("mesh", V, F, ids=np.arange(nv))])


def read_stl(path, name):
    """One part from a binary or ascii STL."""
    data = _read(path, name)
    if len(data) >= 84:
        n = int(np.frombuffer(data, "<u4", 1, 80)[0])
        if 84 + 50 * n == len(data):
            rec = np.frombuffer(data, np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]), n, 84)
            return _merged(rec["v"].astype(np.float64).reshape(-1, 3), path, name)
    if data.lstrip()[:5].lower() == b"solid":
        try:
            P = [[float(x) for x in ln.split()[1:4]] for ln in data.splitlines() if ln.strip().startswith(b"vertex")]
        except ValueError:
            raise MeshError(f"{name}: ascii STL vertex that is not three numbers") from None
        if len(P) % 3 or not all(len(p) == 3 for p in P):
            raise MeshError(f"{name}: ascii STL whose facets do not have 3 vertices each")
        return _merged(np.array(P, np.float64).reshape(-1, 3), path, name)
    raise MeshError(f"{name}: not an STL file (binary size does not match its triangle count, "
                    "and no ascii 'solid' header)")


def _merged(P, path, name):
    if len(P) == 0:
        raise MeshError(f"{name}: no triangles could be read (the STL has no facets)")
    V, inverse = np.unique(P, axis=0, return_inverse=True)
    return Scene(str(path), "stl", [Part("mesh", V, inverse.reshape(-1, 3).astype(np.int64), ids=np.arange(len(V)))])


READERS = {".off": read_off, ".stl": read_stl}
