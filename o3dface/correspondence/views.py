"""Virtual cameras around a mesh: shaded skin-coloured renders and rays back onto the surface.

Used by `fit` (the face detector runs on these renders). A `View` is a pinhole camera that
looks at a point from a direction, with an up vector, all in mesh coordinates:

    scene = MeshScene(V, F)                                # one BVH for every view
    view = View.looking(centre, forward, up, distance, focal, size)
    rgb = scene.render(view)                               # (size, size, 3) uint8
    P, hit, tri, cos = scene.cast(view, pixels)           # pixels (k, 2) -> surface points

Thread role: a MeshScene is used by one thread at a time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SKIN", "View", "MeshScene", "axis_frames"]

SKIN = np.array([222.0, 170.0, 138.0])      # albedo (RGB): colour makes the detector robust
BACKGROUND = np.array([70.0, 74.0, 82.0])
_LIGHT = np.array([0.35, -0.55, -1.0]) / np.linalg.norm([0.35, -0.55, -1.0])  # camera frame, towards the light


@dataclass(frozen=True)
class View:
    """A square pinhole camera in mesh coordinates.

    eye : (3,) camera centre.  R : (3, 3) rows = the camera's x (right), y (down), z (into
    the picture) axes in mesh coordinates.  focal : pixels.  size : image side in pixels.
    """

    eye: np.ndarray
    R: np.ndarray
    focal: float
    size: int

    @staticmethod
    def looking(centre, forward, up, distance, focal, size):
        """A camera `distance` from `centre` along `forward` (the way the face looks), looking
        back at it, with `up` (mesh coordinates) up in the picture."""
        f = _unit(forward)
        u = _unit(np.asarray(up, np.float64) - f * (np.dot(up, f)))
        z, y = -f, -u
        x = np.cross(y, z)
        return View(np.asarray(centre, np.float64) + f * distance, np.stack([x, y, z]), float(focal), int(size))

    def rays(self, pixels=None):
        """(k, 6) float32 Open3D rays (origin, direction) through `pixels` ((k, 2) x, y), or
        through every pixel centre (row-major) when None."""
        if pixels is None:
            v, u = np.mgrid[0:self.size, 0:self.size]
            pixels = np.column_stack([u.ravel(), v.ravel()]).astype(np.float64)
        c = (self.size - 1) / 2.0
        d = np.column_stack([(pixels[:, 0] - c) / self.focal, (pixels[:, 1] - c) / self.focal,
                             np.ones(len(pixels))]) @ self.R
        return np.hstack([np.broadcast_to(self.eye, d.shape), d]).astype(np.float32)

    def project(self, P):
        """(k, 2) pixels of mesh-space points P (k, 3)."""
        q = (np.asarray(P, np.float64) - self.eye) @ self.R.T
        c = (self.size - 1) / 2.0
        return np.column_stack([q[:, 0] / q[:, 2] * self.focal + c, q[:, 1] / q[:, 2] * self.focal + c])


def _unit(v):
    v = np.asarray(v, np.float64)
    return v / max(float(np.linalg.norm(v)), 1e-12)


def axis_frames():
    """The 6 axis directions a face could look along, each with one up perpendicular to it
    (the other three ups come from turning the picture by 90-degree steps)."""
    out = []
    for k in range(3):
        for sgn in (1.0, -1.0):
            f = np.zeros(3)
            f[k] = sgn
            u = np.zeros(3)
            u[(k + 1) % 3] = 1.0
            out.append((f, u))
    return out


class MeshScene:
    """A mesh in Open3D's ray-casting scene, with its vertex normals.

    V : (n, 3) float64.  F : (m, 3) int64.
    """

    def __init__(self, V, F):
        import open3d as o3d

        from ..mesh import vertex_normals

        self.V = np.asarray(V, np.float64)
        self.F = np.asarray(F, np.int64)
        self.N = vertex_normals(self.V, self.F)
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(self.V.astype(np.float32), self.F.astype(np.uint32))
        self._o3d = o3d

    def _cast(self, rays):
        ans = self.scene.cast_rays(self._o3d.core.Tensor(rays), nthreads=0)
        t = ans["t_hit"].numpy().astype(np.float64)
        prim = ans["primitive_ids"].numpy().astype(np.int64)
        uv = ans["primitive_uvs"].numpy().astype(np.float64)
        return t, prim, uv

    def _surface(self, rays, t, prim, uv):
        """Hit points, interpolated normals facing the ray, and |cos| to the ray, for hits."""
        hit = np.isfinite(t)
        idx = np.flatnonzero(hit)
        tri = self.F[prim[idx]]
        bary = np.column_stack([1 - uv[idx, 0] - uv[idx, 1], uv[idx, 0], uv[idx, 1]])
        n = np.einsum("kj,kjc->kc", bary, self.N[tri])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        d = rays[idx, 3:].astype(np.float64)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        cos = np.einsum("kc,kc->k", n, d)
        n[cos > 0] *= -1
        P = rays[idx, :3] + d * t[idx, None] * np.linalg.norm(rays[idx, 3:], axis=1, keepdims=True)
        return hit, idx, P, n, np.abs(cos)

    def render(self, view):
        """(size, size, 3) uint8 RGB: skin albedo, Lambert key light + a soft highlight."""
        rays = view.rays()
        t, prim, uv = self._cast(rays)
        hit, idx, _, n, _ = self._surface(rays, t, prim, uv)
        light = _LIGHT @ view.R
        d = rays[idx, 3:].astype(np.float64)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        lam = np.clip(n @ light, 0, None)
        half = light[None, :] - d
        half /= np.linalg.norm(half, axis=1, keepdims=True)
        spec = 24.0 * np.clip(np.einsum("kc,kc->k", n, half), 0, None) ** 24
        rgb = np.tile(BACKGROUND, (len(rays), 1))
        rgb[idx] = SKIN * (0.30 + 0.75 * lam[:, None]) + spec[:, None]
        return np.clip(np.round(rgb), 0, 255).astype(np.uint8).reshape(view.size, view.size, 3)

    def cast(self, view, pixels):
        """Surface points under `pixels` ((k, 2) x, y): P (k, 3) (NaN where nothing is hit),
        hit (k,) bool, triangle (k,) int64 (-1), cos (k,) |cos| of the view angle (0)."""
        pixels = np.asarray(pixels, np.float64).reshape(-1, 2)
        rays = view.rays(pixels)
        t, prim, uv = self._cast(rays)
        hit, idx, P_hit, _, cos_hit = self._surface(rays, t, prim, uv)
        P = np.full((len(pixels), 3), np.nan)
        P[idx] = P_hit
        cos = np.zeros(len(pixels))
        cos[idx] = cos_hit
        tri = np.where(hit, prim, -1)
        return P, hit, tri, cos

    def closest(self, P):
        """(k, 3) closest surface points to P (k, 3) and the nearest vertex of each one's triangle."""
        ans = self.scene.compute_closest_points(self._o3d.core.Tensor(np.asarray(P, np.float32)))
        q = ans["points"].numpy().astype(np.float64)
        tri = self.F[ans["primitive_ids"].numpy().astype(np.int64)]
        d = np.linalg.norm(self.V[tri] - q[:, None, :], axis=2)
        return q, tri[np.arange(len(q)), d.argmin(axis=1)].astype(np.int64)


def preview(V, F, forward, up, points, colors, size=640, labels=None, rings=None, small=None):
    """(size, size, 3) uint8 RGB picture of the face seen from `forward` with `up` up, and a
    dot at each of `points` ((k, 3) mesh coordinates, NaN rows skipped) in its `colors` ((k, 3)
    float RGB in [0, 1]); rings : optional (j, 3) points drawn as white circles (references);
    small : optional (j, 3) points drawn as small pale-yellow dots (the dense points)."""
    import cv2

    V = np.asarray(V, np.float64)
    P = np.asarray(points, np.float64).reshape(-1, 3)
    ok = np.isfinite(P).all(1)
    pts = P[ok] if ok.any() else V
    centre = 0.5 * (pts.min(0) + pts.max(0))
    extent = float(np.ptp(pts, axis=0).max()) * 1.35 or float(np.ptp(V, axis=0).max())
    focal = 2.0 * size
    view = View.looking(centre, forward, up, extent * focal / size, focal, size)
    scene = MeshScene(V, F)
    img = np.ascontiguousarray(scene.render(view))
    r = max(2, size // 110)
    if small is not None:
        Q = np.asarray(small, np.float64).reshape(-1, 3)
        for x, y in view.project(Q[np.isfinite(Q).all(1)]):
            cv2.circle(img, (int(round(x)), int(round(y))), max(1, r // 2), (255, 240, 120), -1, cv2.LINE_AA)
    if rings is not None:
        Q = np.asarray(rings, np.float64).reshape(-1, 3)
        for x, y in view.project(Q[np.isfinite(Q).all(1)]):
            cv2.circle(img, (int(round(x)), int(round(y))), r + 2, (255, 255, 255), 1, cv2.LINE_AA)
    px = view.project(P[ok]) if ok.any() else np.zeros((0, 2))
    cols = np.asarray(colors, np.float64).reshape(-1, 3)[ok]
    for (x, y), c in zip(px, cols):
        cv2.circle(img, (int(round(x)), int(round(y))), r, tuple(int(255 * v) for v in c), -1, cv2.LINE_AA)
    if labels is not None:
        lab = [lab for lab, o in zip(labels, ok) if o]
        for (x, y), text in zip(px, lab):
            cv2.putText(img, text, (int(x) + r + 1, int(y) - r), cv2.FONT_HERSHEY_SIMPLEX, size / 2200.0,
                        (255, 255, 255), 1, cv2.LINE_AA)
    return img
