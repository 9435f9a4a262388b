"""Triangle meshes as plain arrays: validate, identify, save.

    V : (n, 3) float64 vertex positions
    F : (m, 3) int64 triangle vertex ids

Everything that takes a mesh from a user goes through `check_mesh` (the readers in this package
call it), which raises one `MeshError` (a `ValueError`) with a message that says what is wrong.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from ..errors import O3DFaceError

__all__ = ["MeshError", "read_mesh_bytes", "MAX_MESH_BYTES", "check_mesh", "save_mesh", "mesh_identity", "same_mesh", "snap_to_vertices", "vertex_normals"]


class MeshError(O3DFaceError):
    """A mesh that cannot be used, with a message that says why."""


MAX_COORDINATE = 1e9          # |x| in file units: 1000 km in mm; past it an SVD does not converge
MAX_MESH_BYTES = 4 << 30      # 4 GiB: a 50M-triangle binary PLY; larger is refused, not read


def read_mesh_bytes(path, name=None):
    """The bytes of mesh file `path` (regular files only: a pipe cannot block; at most
    MAX_MESH_BYTES), else one MeshError naming it (o3dface.safeio.read_regular). `name` is
    accepted for the readers' signature; messages name the path."""
    from ..safeio import read_regular

    return read_regular(path, MAX_MESH_BYTES, MeshError, what="mesh file")


def check_mesh(V, F, name="mesh"):
    """Return (V float64 (n,3), F int64 (m,3)) or raise MeshError with an exact message."""
    V = np.asarray(V)
    F = np.asarray(F)
    if V.ndim != 2 or V.shape[1] != 3:
        raise MeshError(f"{name}: vertices must have shape (n, 3), got {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3:
        raise MeshError(f"{name}: triangles must have shape (m, 3), got {F.shape}")
    if len(V) < 3 or len(F) < 1:
        raise MeshError(f"{name}: needs at least 3 vertices and 1 triangle, got {len(V)} and {len(F)}")
    if not np.issubdtype(F.dtype, np.integer):
        if not np.all(np.mod(F, 1) == 0):
            raise MeshError(f"{name}: triangle indices must be integers")
    V = V.astype(np.float64)
    F = F.astype(np.int64)
    if not np.all(np.isfinite(V)):
        bad = int(np.count_nonzero(~np.isfinite(V).all(axis=1)))
        raise MeshError(f"{name}: {bad} vertices have NaN or infinite coordinates")
    if len(V) and np.abs(V).max() >= MAX_COORDINATE:
        raise MeshError(f"{name}: coordinates reach {np.abs(V).max():.3g}, past the {MAX_COORDINATE:.0e} a mesh "
                        "may have in its own units (not a real object)")
    if F.min() < 0 or F.max() >= len(V):
        raise MeshError(f"{name}: triangle index out of range [0, {len(V)}): min {F.min()}, max {F.max()}")
    return V, F


def save_mesh(path, V, F, vertex_normals=True):
    """Write (V, F) to .ply/.obj/.off/.stl atomically (Open3D's writers)."""
    import open3d as o3d

    from ..atomic import atomic_path

    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.asarray(V, np.float64)),
                                     o3d.utility.Vector3iVector(np.asarray(F, np.int32)))
    if vertex_normals:
        mesh.compute_vertex_normals()
    with atomic_path(path) as tmp:
        if not o3d.io.write_triangle_mesh(str(tmp), mesh, write_ascii=False, print_progress=False):
            raise OSError(f"could not write mesh to {path}")
    return Path(path)


def mesh_identity(V, F, positions=True):
    """A short identity of a mesh: vertex and triangle counts, hashes and a fingerprint.

    {'vertices': n, 'triangles': m, 'topology': sha of the triangles,
     'sha256': sha of triangles + positions (float32), 'fingerprint': 12 floats}
    Positions are not hashed when `positions` is False (a source topology). The fingerprint
    (centroid, index-weighted centroid, bounding box corners) lets `same_mesh` accept a mesh
    re-saved in another format (float rounding) while refusing a moved or edited one.
    """
    V = np.asarray(V, np.float64)
    F = np.ascontiguousarray(np.asarray(F, np.int64))
    topo = hashlib.sha256(F.tobytes()).hexdigest()[:16]
    ident = {"vertices": int(len(V)), "triangles": int(len(F)), "topology": topo}
    if positions:
        h = hashlib.sha256(F.tobytes())
        h.update(np.ascontiguousarray(V, np.float32).tobytes())
        ident["sha256"] = h.hexdigest()[:16]
        ramp = (np.arange(len(V)) + 1.0) / len(V)
        fp = np.concatenate([V.mean(0), (ramp @ V) / ramp.sum(), V.min(0), V.max(0)])
        ident["fingerprint"] = [round(float(x), 6) for x in fp]
    return ident


def same_mesh(have, want, rtol=1e-4):
    """True when two `mesh_identity` dicts name the same mesh (up to float rounding)."""
    keys = ("vertices", "triangles", "topology")
    if any(have.get(k) != want.get(k) for k in keys):
        return False
    if "fingerprint" not in want or "fingerprint" not in have:
        return True
    if have.get("sha256") == want.get("sha256"):
        return True
    a, b = np.asarray(have["fingerprint"]), np.asarray(want["fingerprint"])
    size = float(np.abs(b[9:12] - b[6:9]).max()) or 1.0
    return bool(np.abs(a - b).max() <= rtol * size)


def snap_to_vertices(V, F, P):
    """Nearest vertex of the closest triangle to each point.

    V : (n, 3) float.  F : (m, 3) int.  P : (k, 3) float.
    Returns vertices : (k,) int64 and distance : (k,) float64 from each point to the surface.
    """
    import open3d as o3d

    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    P = np.asarray(P, np.float64).reshape(-1, 3)
    if len(P) == 0:
        return np.zeros(0, np.int64), np.zeros(0)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(V.astype(np.float32), F.astype(np.uint32))
    ans = scene.compute_closest_points(P.astype(np.float32))
    tri = F[ans["primitive_ids"].numpy().astype(np.int64)]
    q = ans["points"].numpy().astype(np.float64)
    d = np.linalg.norm(V[tri] - q[:, None, :], axis=2)
    return tri[np.arange(len(P)), d.argmin(axis=1)].astype(np.int64), np.linalg.norm(P - q, axis=1)


def vertex_normals(V, F, zero=None):
    """(n, 3) float64 unit area-weighted vertex normals of V (n, 3) float, F (m, 3) int.

    A vertex with no area around it (isolated, or only degenerate triangles) gets a zero
    normal, or `zero` (3,) where given (glTF, for one, requires unit normals).
    """
    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    N = np.zeros_like(V)
    for k in range(3):          # bincount: 5-10x faster than np.add.at on big meshes
        for c in range(3):
            N[:, c] += np.bincount(F[:, k], weights=fn[:, c], minlength=len(V))
    length = np.linalg.norm(N, axis=1, keepdims=True)
    N = N / np.maximum(length, 1e-12)
    if zero is not None:
        N[length[:, 0] <= 1e-20] = zero
    return N
