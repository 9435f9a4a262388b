"""Pure array functions of the tracker: lifting landmarks to 3D, weighted rigid fits.

Camera space: x right, y down, z away from the camera (OpenCV / Open3D pinhole), mm.
Head space: the canonical face's frame, +y up, +z towards the viewer, +x the face's own left, mm.
"""

from __future__ import annotations

import numpy as np

from ..mesh import vertex_normals  # noqa: F401  (re-exported)
from ..transform import rigid_fit, similarity_fit  # noqa: F401  (re-exported: the tracker's fits)

__all__ = ["lift_landmarks", "lift_without_depth", "lift_by_pose", "fit_pose_pnp", "rigid_fit", "similarity_fit",
           "default_intrinsics", "vertex_normals", "view_cosines", "shrink_along_rays"]


def default_intrinsics(width, height):
    """(3, 3) float64 pinhole guess for a camera of unknown intrinsics (about 53 deg across)."""
    f = float(max(width, height))
    return np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]], np.float64)


def _nanmedian_rows(a):
    """(n,) median of each row of (n, k) float64 ignoring NaN (NaN where a row has none)."""
    valid = ~np.isnan(a)
    k = valid.sum(1)
    s = np.sort(np.where(valid, a, np.inf), axis=1)
    rows = np.arange(len(a))
    lo, hi = s[rows, np.maximum(k - 1, 0) // 2], s[rows, k // 2]
    out = 0.5 * (lo + hi)
    out[k == 0] = np.nan
    return out


def _fit_line(z, d, w=None):
    """Least-squares d = a + b z (with weights); returns (a, b)."""
    w = np.ones_like(z) if w is None else w
    A = np.column_stack([np.ones_like(z), z]) * w[:, None]
    (a, b), *_ = np.linalg.lstsq(A, d * w, rcond=None)
    return a, b


def lift_landmarks(landmarks_px, depth, K, radius=2, tolerance=15.0):
    """3D camera-space points of landmarks from a depth image, robust to holes and edges.

    landmarks_px : (n, 3) float64 pixels (x, y, relative z in pixel units).
    depth : (H, W) float32 mm, 0 = no data.      K : (3, 3) float64 intrinsics.
    For each landmark: the median of the valid depths in a (2 radius + 1)^2 window that lie
    within `tolerance` mm of the depth the model's relative z predicts (a robust line fit of
    depth against relative z over all landmarks); landmarks with no such depth get the
    prediction. Returns (points (n, 3) float64 mm, measured (n,) bool) or None when fewer than
    10 landmarks have depth.
    """
    H, W = depth.shape
    n = len(landmarks_px)
    u = np.clip(np.round(landmarks_px[:, 0]).astype(np.int64), 0, W - 1)
    v = np.clip(np.round(landmarks_px[:, 1]).astype(np.int64), 0, H - 1)
    r = np.arange(-radius, radius + 1)
    uu = np.clip(u[:, None, None] + r[None, None, :], 0, W - 1)
    vv = np.clip(v[:, None, None] + r[None, :, None], 0, H - 1)
    win = depth[vv, uu].reshape(n, -1).astype(np.float64)          # (n, k)
    win[win <= 0] = np.nan
    inside = (landmarks_px[:, 0] >= 0) & (landmarks_px[:, 0] < W) & (landmarks_px[:, 1] >= 0) & (landmarks_px[:, 1] < H)
    win[~inside] = np.nan
    first = _nanmedian_rows(win)
    ok = np.isfinite(first)
    if ok.sum() < 10:
        return None
    z = landmarks_px[:, 2]
    # robust line: depth ~ a + b z, reweighted twice against outliers (edges, background)
    a, b = np.nanmedian(first[ok]), 0.0
    for _ in range(3):
        res = first[ok] - (a + b * z[ok])
        s = max(1.4826 * np.median(np.abs(res - np.median(res))), 2.0)
        wts = 1.0 / (1.0 + (res / (2.5 * s)) ** 2)
        a, b = _fit_line(z[ok], first[ok], np.sqrt(wts))
    pred = a + b * z
    near = np.abs(win - pred[:, None]) <= tolerance
    win = np.where(near, win, np.nan)
    d = _nanmedian_rows(win)
    measured = np.isfinite(d)
    d = np.where(measured, d, pred)
    return _backproject(landmarks_px, d, K), measured


def _backproject(landmarks_px, d, K):
    x = (landmarks_px[:, 0] - K[0, 2]) * d / K[0, 0]
    y = (landmarks_px[:, 1] - K[1, 2]) * d / K[1, 1]
    return np.column_stack([x, y, d])


def lift_without_depth(landmarks_px, K, reference):
    """3D camera-space points from landmarks alone: scale from a reference face.

    reference : (n, 3) float64 mm of a face of the performer's size (the canonical mesh or
    the neutral). The distance is chosen so the landmarks' spread matches the reference;
    depth differences come from the model's relative z. Returns (n, 3) float64 mm.
    """
    f = 0.5 * (K[0, 0] + K[1, 1])
    P = landmarks_px.astype(np.float64)
    spread_px = np.sqrt(((P - P.mean(0)) ** 2).sum(1).mean())
    spread_mm = np.sqrt(((reference - reference.mean(0)) ** 2).sum(1).mean())
    Z0 = f * spread_mm / max(spread_px, 1e-9)
    d = Z0 + (P[:, 2] - P[:, 2].mean()) * Z0 / f
    return _backproject(P, d, K)


def _rodrigues(w):
    th = np.linalg.norm(w)
    if th < 1e-12:
        return np.eye(3)
    k = w / th
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * Kx + (1 - np.cos(th)) * Kx @ Kx


def fit_pose_pnp(X, uv, K, weights, guess=None, iterations=8, robust_px=None):
    """Weighted perspective-n-point: R, t with uv ~ project(K, X @ R.T + t).

    X : (n, 3) float64 model points (mm).  uv : (n, 2) float64 pixels.  K : (3, 3) intrinsics.
    weights : (n,) float64 >= 0.  guess : (R, t) to start from, or None (cv2.solvePnP's SQPnP
    on the weighted points).  robust_px : Cauchy scale (pixels) that down-weights points far
    off the fit (an expression moving them), or None. Gauss-Newton on the weighted squared
    reprojection error (cv2.solvePnP has no weights). Returns R (3, 3), t (3,) float64.
    """
    X, uv, w = np.asarray(X, np.float64), np.asarray(uv, np.float64), np.asarray(weights, np.float64)
    if guess is None:
        import cv2

        use = w > 0
        ok, rvec, tvec = cv2.solvePnP(X[use], uv[use], K, None, flags=cv2.SOLVEPNP_SQPNP)
        R, t = cv2.Rodrigues(rvec)[0], tvec.ravel().astype(np.float64)
    else:
        R, t = np.asarray(guess[0], np.float64), np.asarray(guess[1], np.float64)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    for _ in range(iterations):
        RX = X @ R.T
        Y = RX + t
        z = np.maximum(Y[:, 2], 1e-6)
        r = np.column_stack([fx * Y[:, 0] / z + cx, fy * Y[:, 1] / z + cy]) - uv     # (n, 2)
        wi = w if robust_px is None else w / (1.0 + (np.linalg.norm(r, axis=1) / robust_px) ** 2)
        # d proj / dY (n, 2, 3); dY / d(omega) = -[RX]x, dY / dt = I
        Jp = np.zeros((len(X), 2, 3))
        Jp[:, 0, 0], Jp[:, 0, 2] = fx / z, -fx * Y[:, 0] / z ** 2
        Jp[:, 1, 1], Jp[:, 1, 2] = fy / z, -fy * Y[:, 1] / z ** 2
        Sx = np.zeros((len(X), 3, 3))
        Sx[:, 0, 1], Sx[:, 0, 2], Sx[:, 1, 2] = -RX[:, 2], RX[:, 1], -RX[:, 0]
        Sx[:, 1, 0], Sx[:, 2, 0], Sx[:, 2, 1] = RX[:, 2], -RX[:, 1], RX[:, 0]
        J = np.concatenate([-Jp @ Sx, Jp], axis=2)                                    # (n, 2, 6)
        A = np.einsum("n,nki,nkj->ij", wi, J, J)
        b = np.einsum("n,nki,nk->i", wi, J, r)
        step = -np.linalg.solve(A + 1e-9 * np.eye(6), b)
        R, t = _rodrigues(step[:3]) @ R, t + step[3:]
        if np.abs(step).max() < 1e-7:
            break
    return R, t


def lift_by_pose(landmarks_px, K, reference, weights, guess=None, model_z=True):
    """3D camera-space points from landmarks alone, depth from the head pose fitted by PnP.

    landmarks_px : (n, 3) float64 pixels (x, y, relative z).  reference : (n, 3) float64
    head-space mm (the neutral, or the canonical face).  weights : (n,) pose weights.
    The reference is posed by a weighted, robust PnP fit of its points to the landmarks'
    (x, y) (`fit_pose_pnp`): the distance comes from the fit, not from the landmarks' spread
    (which an open mouth changes). Each landmark then gets the depth of the posed reference
    at it, or with `model_z`, the model's relative z mapped to depth by a robust line fitted
    to those depths (so expression relief the model sees stays). Returns (points (n, 3)
    float64 mm, R (3, 3), t (3,)).
    """
    P = np.asarray(landmarks_px, np.float64)
    spread = np.sqrt(((P[:, :2] - P[:, :2].mean(0)) ** 2).sum(1).mean())
    R, t = fit_pose_pnp(reference, P[:, :2], K, weights, guess, robust_px=max(0.02 * spread, 0.5))
    d_ref = reference @ R[2] + t[2]
    if model_z:
        a, b = np.median(d_ref), 0.0
        z = P[:, 2]
        for _ in range(3):
            res = d_ref - (a + b * z)
            s = max(1.4826 * np.median(np.abs(res - np.median(res))), 1.0)
            a, b = _fit_line(z, d_ref, np.sqrt(1.0 / (1.0 + (res / (2.5 * s)) ** 2)))
        d = a + b * z
    else:
        d = d_ref
    return _backproject(P, d, K), R, t


def view_cosines(normals, points, floor=0.02):
    """(n,) float64 |cos| of the angle between each surface normal and its viewing ray.

    normals : (n, 3) float64 unit normals, camera space.  points : (n, 3) float64 camera-space
    mm (the camera at the origin). Clipped below at `floor` (a ray grazing the surface).
    A landmark lifted from a depth image on a surface seen at angle theta slides along the ray by
    tan(theta) times its error in the image plane: cos^2 is the share of its error variance that
    is not that slide, and 1 at a surface facing the camera.
    """
    rays = points / np.maximum(np.linalg.norm(points, axis=1, keepdims=True), 1e-12)
    return np.clip(np.abs(np.einsum("ij,ij->i", normals, rays)), floor, 1.0)


def shrink_along_rays(D, rays, cos, sigma_plane, sigma_motion):
    """Displacements with their component along the viewing ray shrunk by its reliability.

    D : (n, 3) float64 displacements from the neutral (mm).  rays : (n, 3) float64 unit viewing
    rays in the same frame.  cos : (n,) float64 from view_cosines.  sigma_plane : (n,) or float,
    a landmark's position error in the image plane (mm: pixel error * depth / focal length).
    sigma_motion : float, the spread of real expression displacements (mm), the prior.
    A depth-lifted landmark's error along its ray is sigma_plane * tan(theta); with a zero-mean
    prior of spread sigma_motion, the best (MAP) estimate of the true along-ray displacement
    keeps a share sigma_motion^2 / (sigma_motion^2 + (sigma_plane tan theta)^2) of the measured
    one. The in-plane components are kept. Returns (n, 3) float64; inputs are not modified.
    """
    tan2 = (1.0 - cos ** 2) / cos ** 2
    keep = sigma_motion ** 2 / (sigma_motion ** 2 + np.asarray(sigma_plane) ** 2 * tan2)
    a = np.einsum("ij,ij->i", D, rays)
    return D - ((1.0 - keep) * a)[:, None] * rays
