"""CPU ray-cast pictures of meshes: one ray per pixel (`open3d.t.geometry.RaycastingScene`),
Gouraud-shaded, plain or with the target's materials and textures.

    img, z = render(V, F, cam, w, h)                 # (h, w, 3) uint8, (h, w) float32 camera z
    img, z = render_pieces(P, pieces, cam, w, h)     # the pieces of apps.looks, textured
    uv, z = project(K, E, P)                         # pixels of world points

cam is an apps.views.OrbitCamera. Pure functions: the deformation worker calls them.
"""

from __future__ import annotations

import numpy as np

from o3dface.mesh import vertex_normals
from o3dface.mesh.graph import unique_edges

__all__ = ["BACKGROUND", "project", "render", "render_pieces"]

BACKGROUND = (33, 36, 41)


def project(K, E, P):
    """(k, 2) pixel positions and (k,) camera z of world points P (k, 3)."""
    P = np.asarray(P, np.float64).reshape(-1, 3)
    C = P @ E[:3, :3].T + E[:3, 3]
    z = C[:, 2]
    uv = (C @ K.T)[:, :2] / np.where(np.abs(z) < 1e-9, 1e-9, z)[:, None]
    return uv - 0.5, z


def render(V, F, cam, w, h, color=(0.82, 0.72, 0.64), wireframe=False, edges=None, face_ids=None):
    """Ray-cast image of a mesh. Returns rgb (h, w, 3) uint8 and z (h, w) float32 (inf = none).

    V : (n, 3) float.  F : (m, 3) int.  cam : OrbitCamera.  color : RGB in [0, 1].
    face_ids : a list that gets (hit (h, w) bool, triangle ids of the hit pixels) appended.
    """
    import open3d as o3d

    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    K, E = cam.intrinsic(w, h), cam.extrinsic()
    img = np.empty((h, w, 3), np.uint8)
    img[:] = BACKGROUND
    z = np.full((h, w), np.inf, np.float32)
    # cast rays only inside the mesh's projected bounding box: the background costs nothing
    lo, hi = V.min(0), V.max(0)
    corners = np.array([[x, y, zz] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for zz in (lo[2], hi[2])])
    uvc, zc = project(K, E, corners)
    if (zc <= 0).any():
        x0, y0, x1, y1 = 0, 0, w, h
    else:
        x0, y0 = np.clip(np.floor(uvc.min(0)).astype(int) - 1, 0, [w, h])
        x1, y1 = np.clip(np.ceil(uvc.max(0)).astype(int) + 2, 0, [w, h])
    if x1 <= x0 or y1 <= y0:
        return img, z
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(V.astype(np.float32), F.astype(np.uint32))
    R = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
        o3d.core.Tensor(K), o3d.core.Tensor(E), w, h).numpy()[y0:y1, x0:x1]
    ans = scene.cast_rays(o3d.core.Tensor(np.ascontiguousarray(R)))
    t = ans["t_hit"].numpy()
    sub = np.isfinite(t)
    hit = np.zeros((h, w), bool)
    hit[y0:y1, x0:x1] = sub
    # pinhole rays have camera-space z = 1 per unit of t, so t is the camera z of the hit
    z[hit] = t[sub]
    if wireframe:
        import cv2

        uv, zz = project(K, E, V)
        pts = np.round(uv).astype(np.int32)
        E2 = edges if edges is not None else _edges(F)
        lines = pts[E2][(zz[E2] > 0).all(axis=1)]
        col = tuple(int(255 * c) for c in color)
        cv2.polylines(img, list(lines.reshape(-1, 2, 2)), False, col, 1, cv2.LINE_AA)
        return img, z
    # Gouraud shading: light each vertex (normal turned towards the camera: two-sided), then
    # interpolate that one number across the hit triangle (measured 2-3x faster per view than
    # interpolating and renormalising normals per pixel, and alike at these mesh densities).
    N = vertex_normals(V, F)
    towards = np.einsum("ij,ij->i", N, cam.eye() - V) < 0
    N[towards] *= -1
    Rc = E[:3, :3]
    key = Rc.T @ np.array([-0.35, -0.55, -0.75])   # a key light from the upper left front
    key /= np.linalg.norm(key)
    fill = Rc.T @ np.array([0.5, 0.1, -0.85])      # and a soft fill
    fill /= np.linalg.norm(fill)
    shade_v = (0.22 + 0.68 * np.clip(N @ key, 0, 1) + 0.18 * np.clip(N @ fill, 0, 1)).astype(np.float32)
    pid = ans["primitive_ids"].numpy()[sub]
    uv = ans["primitive_uvs"].numpy()[sub]
    if face_ids is not None:
        face_ids.append((hit, pid, uv))
    tri = F[pid]
    shade = ((1 - uv[:, 0] - uv[:, 1]) * shade_v[tri[:, 0]] + uv[:, 0] * shade_v[tri[:, 1]]
             + uv[:, 1] * shade_v[tri[:, 2]])
    lut = np.clip(np.outer(np.linspace(0, 1.3, 256), color) * 255, 0, 255).astype(np.uint8)
    img[hit] = lut[np.clip((shade * (255 / 1.3)).astype(np.int32), 0, 255)]
    return img, z


def render_pieces(P, pieces, cam, w, h):
    """Ray-cast image of a target's pieces (o3dface.app.looks.Piece over the drawn vertices P (q, 3)):
    each pixel is its piece's base-colour texture (nearest texel at the interpolated UV) times
    its base colour times the Gouraud light (as the scene view shows it, and the plain colours).
    Hidden pieces are not drawn.
    Returns rgb (h, w, 3) uint8, z (h, w) float32."""
    pieces = [p for p in pieces if not p.look.hidden and len(p.F)]
    F = np.concatenate([p.index[p.F] for p in pieces])
    base = np.cumsum([0] + [len(p.F) for p in pieces])
    ids = []
    grey, z = render(P, F, cam, w, h, color=(1 / 1.3,) * 3, face_ids=ids)
    img = grey.copy()
    if not ids:
        return img, z
    hit, pid, bary = ids[0]
    light = grey[hit][:, 0].astype(np.float32) * (1.3 / 255)
    which = np.searchsorted(base, pid, side="right") - 1
    out = np.zeros((len(pid), 3), np.float32)
    for k, p in enumerate(pieces):
        sel = np.flatnonzero(which == k)
        if not len(sel):
            continue
        lin = light[sel, None] * np.asarray(p.look.color, np.float32)
        c = 255.0 * np.clip(lin, 0, 1)
        if p.uv is not None and p.look.image is not None:
            tri = p.F[pid[sel] - base[k]]
            b = bary[sel]
            uv = ((1 - b[:, 0] - b[:, 1])[:, None] * p.uv[tri[:, 0]] + b[:, 0:1] * p.uv[tri[:, 1]]
                  + b[:, 1:2] * p.uv[tri[:, 2]])
            tex = p.look.image
            th, tw = tex.shape[:2]
            x = np.floor(np.mod(uv[:, 0], 1.0) * tw).astype(np.int64).clip(0, tw - 1)
            y = np.floor(np.mod(uv[:, 1], 1.0) * th).astype(np.int64).clip(0, th - 1)
            c = tex[y, x].astype(np.float32) * np.clip(lin, 0, 1)
        out[sel] = c
    img[hit] = np.clip(out, 0, 255).astype(np.uint8)
    return img, z


def _edges(F):
    F = np.asarray(F, np.int64)
    return unique_edges(F, int(F.max()) + 1 if F.size else 0)
