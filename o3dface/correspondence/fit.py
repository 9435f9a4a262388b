"""Automatic correspondences: find the 38 control points (and the 468 source points) on a
target mesh with no clicks, by running the face tracker's models on renders of it.

    r = fit_correspondences(V, F, dense=True)    # FitResult, or FitError saying what to do
    r.correspondences, r.confidence, r.dense, r.forward, r.up

How (every step measured in `o3dface evaluate fit`):
1. Search. The mesh's axes are unknown: it is rendered (CPU ray casting, skin albedo, a key
   light: colour makes the detector far more robust than grey) from the 6 axis directions
   (+-z, then +-y, then +-x; it stops after a direction that scores over 0.6), each picture
   also turned by 0/90/180/270 degrees: 24 orientations from at most 6 renders. BlazeFace + the
   468-point landmark model run on each; a candidate scores its landmark presence times how
   well the model's relative depth of the landmarks agrees with the rendered depth under them
   (a face seen from inside an open mask is mirrored and has its nose furthest away) times
   how well the canonical face fits the landmarks cast onto the mesh (an affine fit that
   keeps handedness: stylised proportions are fine, a mirror image is not). When no axis view
   scores over 0.6, the 6 directions of the mesh's principal axes are tried too (a head turned
   45 degrees off two axes: score 0.36-0.5 from the axis views, 0.78-0.84 from these).
2. Pose. The canonical face (MediaPipe's, +z forward, +y up) is fitted (similarity) to the
   landmarks cast back onto the surface: forward, up, face size and centre.
3. Refine. Seven renders framed on the face (frontal; turned 20 and 40 degrees left and right;
   15 degrees up and down), landmarks again (ROI from the previous estimate), cast onto the
   surface (7 views instead of 3: 3.1 / 3.9 mm instead of 3.7 / 4.5 mm median from the hand
   picks on target-a / target-b). Each point's
   position is the mean of its hits weighted by presence and the square of the view cosine
   (a landmark seen at a slant slides along the surface), moved to the closest surface point.
4. Symmetry. Each left/right pair is made mirror-consistent about the face's mid-plane where
   the mesh itself is symmetric there (the mirrored point lies on the surface).
5. Confidence per point in [0, 1]: view agreement, view angle, presence; below 0.2 a point
   stays unpicked. Vertices: the nearest vertex of the surface point; the 38 get distinct
   vertices (the next-nearest free one), the dense list keeps one source point per vertex.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from .. import controls
from ..mesh import check_mesh, mesh_identity
from .files import CorrespondenceError, new_correspondences

__all__ = ["FitError", "FitResult", "fit_correspondences", "MIN_CONFIDENCE"]

MIN_CONFIDENCE = 0.2      # points below this stay unpicked
SEARCH_SIZE = 256         # pixels, the search renders
REFINE_SIZE = 384         # pixels, the renders framed on the face
REFINE_VIEWS = ((0.0, 0.0), (-20.0, 0.0), (20.0, 0.0), (-40.0, 0.0), (40.0, 0.0), (0.0, -15.0), (0.0, 15.0))  # (yaw, pitch) deg
MIN_SCORE = 0.35          # the best candidate's score below this: no face
GOOD_SCORE = 0.6          # a direction scoring this ends the search
SEARCH_STEPS = 12         # 6 axis directions + 6 principal-axis directions
_HELP = "pick 4 spread points (eyes, nose tip, mouth corners) on the target, then Auto-suggest"


class FitError(CorrespondenceError):
    """No face could be found on the mesh; the message says what to do instead."""


@dataclass
class FitResult:
    """What the fit found.

    correspondences : Correspondences (unplaced points unpicked: target -1).
    confidence : (38,) float64 in [0, 1], preset order.
    dense : list of (source_vertex, target_vertex) or None (dense=False).
    points : (468, 3) float64 surface points of the source landmarks (NaN where unplaced).
    point_confidence : (468,) float64.
    forward, up : (3,) unit vectors in mesh coordinates (where the face looks, which way is up).
    scale : mesh units per canonical-face millimetre.  score : the search's best score.
    ms : {stage: milliseconds}.
    """

    correspondences: object
    confidence: np.ndarray
    dense: list | None
    points: np.ndarray
    point_confidence: np.ndarray
    forward: np.ndarray
    up: np.ndarray
    scale: float
    score: float
    ms: dict


# ------------------------------------------------------------------------- models

class _Models:
    def __init__(self):
        from ..tracking.models import FaceDetector, FaceLandmarker

        self.det = FaceDetector(0.3)
        self.lmk = FaceLandmarker(0.5)

    def detect(self, rgb):
        """(presence, (468, 3) landmarks) of the best face in rgb, or (0, None)."""
        found = self.det(rgb)
        if not found:
            return 0.0, None
        p, lm = self.lmk(rgb, self.det.roi(found[0]))
        if p < 0.5:
            return p, None
        p2, lm2 = self.lmk(rgb, self.lmk.roi(lm))
        return (p2, lm2) if p2 >= p else (p, lm)

    def track(self, rgb, px, rounds=2):
        """(presence, landmarks) starting from a ROI around the projected points px (468, 2)."""
        lm = np.column_stack([px, np.zeros(len(px))])
        p = 0.0
        for _ in range(rounds):
            p, lm = self.lmk(rgb, self.lmk.roi(lm))
        return p, lm


def _canonical():
    from ..tracking import canonical_mesh

    return canonical_mesh()


def _mirror_index():
    """(468,) the landmark that mirrors each one about the canonical's x = 0 plane."""
    from ..tracking.canonical import mirror_index

    return mirror_index()


# ------------------------------------------------------------------------- steps

def _unrotate(px, k, size):
    """Pixels in np.rot90(img, k) -> pixels in img ((n, 2) x, y)."""
    x, y = px[:, 0].copy(), px[:, 1].copy()
    for _ in range(k % 4):
        x, y = size - 1 - y, x
    return np.column_stack([x, y])


def _score(models, scene, view, lm, presence, C):
    """Score of a candidate: presence x depth agreement x canonical fit (see the module doc),
    and the cast points (468, 3) (NaN where missed)."""
    P, hit, _, cos = scene.cast(view, lm[:, :2])
    if hit.sum() < 100:
        return 0.0, P
    depth = (P[hit] - view.eye) @ view.R[2]
    corr = np.corrcoef(lm[hit, 2], depth)[0, 1]
    # an affine fit (a stylised head may be wider or longer than a human one) that keeps
    # handedness: a mirrored arrangement (seen from inside a mask) has det < 0
    X = np.column_stack([C[hit], np.ones(hit.sum())])
    M = np.linalg.lstsq(X, P[hit], rcond=None)[0]
    det = float(np.linalg.det(M[:3]))
    if det <= 0:
        return 0.0, P
    res = np.linalg.norm(X @ M - P[hit], axis=1)
    fit = float(np.exp(-(np.median(res) / (np.cbrt(det) * 10.0)) ** 2))   # ~3 mm on a face
    P, _, _ = _cast_landmarks(scene, view, lm)
    return float(presence * max(corr, 0.0) * fit * hit.mean()), P


def _cast_landmarks(scene, view, lm):
    """Landmarks (468, 3) (pixels + relative z) onto the surface: (P (468, 3), direct (468,)
    bool: hit where the model's depth says, cos (468,)). The model's relative z, fitted to the
    rendered depth, predicts each landmark's depth; a ray that misses or passes through a hole
    (an open eye, a mouth) to a far surface takes the surface point closest to the predicted
    point on the ray instead (direct = False), or NaN when no surface is near it (a part of
    the face the mesh does not have)."""
    P, hit, _, cos = scene.cast(view, lm[:, :2])
    if hit.sum() < 20:
        return P, hit, cos
    depth = np.full(len(P), np.nan)
    depth[hit] = (P[hit] - view.eye) @ view.R[2]
    A = np.column_stack([np.ones(len(P)), lm[:, 2]])
    use = hit.copy()
    for _ in range(3):
        coef = np.linalg.lstsq(A[use], depth[use], rcond=None)[0]
        r = np.abs(depth - A @ coef)
        mad = float(np.median(r[use])) + 1e-9
        use = hit & (r < 4.0 * mad + 1e-6)
    pred = A @ coef
    width = float(np.ptp(lm[:, 0])) * float(np.median(depth[hit])) / view.focal
    direct = hit & (np.abs(depth - pred) < 0.08 * width)
    bad = ~direct
    if bad.any():
        c = (view.size - 1) / 2.0
        d = np.column_stack([(lm[bad, 0] - c) / view.focal, (lm[bad, 1] - c) / view.focal,
                             np.ones(bad.sum())]) @ view.R
        want = view.eye + d * pred[bad, None]
        q, _ = scene.closest(want)
        near = np.linalg.norm(q - want, axis=1) < 0.05 * width     # else: no surface there
        P[bad] = np.where(near[:, None], q, np.nan)
        cos[bad] = np.where(near, 0.3, 0.0)                        # weighs like a slanted view
    return P, direct, cos


def _frames(V):
    from .views import axis_frames

    frames = axis_frames()
    yield from (frames[i] for i in (4, 5, 3, 2, 0, 1))      # +z, -z, -y, +y, +x, -x
    X = V - V.mean(0)
    _, _, W = np.linalg.svd(X[:: max(1, len(X) // 20000)], full_matrices=False)
    for k in range(3):
        for sgn in (1.0, -1.0):
            yield sgn * W[k], W[(k + 1) % 3]


def _search(models, scene, V, progress):
    from .views import View

    C = _canonical()[0]
    centre = 0.5 * (V.min(0) + V.max(0))
    size = float(np.ptp(V, axis=0).max())
    S = SEARCH_SIZE
    best = (0.0, None, None, None)
    for i, (f, u) in enumerate(_frames(V)):
        if best[0] >= GOOD_SCORE:
            break
        view = View.looking(centre, f, u, 1.6 * size, 1.2 * S, S)
        img = scene.render(view)
        for k in range(4):
            presence, lm = models.detect(np.ascontiguousarray(np.rot90(img, k)))
            if lm is None:
                continue
            lm = np.column_stack([_unrotate(lm[:, :2], k, S), lm[:, 2]])
            sc, P = _score(models, scene, view, lm, presence, C)
            if sc > best[0]:
                best = (sc, view, lm, P)
        if progress:
            progress(i + 1, SEARCH_STEPS + len(REFINE_VIEWS), "searching for a face")
    return best


def _pose(P, w=None):
    """Canonical -> mesh similarity from surface points P (468, 3) (NaN rows skipped)."""
    from ..transform import similarity_fit

    C = _canonical()[0]
    ok = np.all(np.isfinite(P), axis=1)
    w = np.ones(ok.sum()) if w is None else w[ok]
    return similarity_fit(C[ok], P[ok], w)


def _refine(models, scene, P0, progress, done):
    """(468, 3) points, (468,) confidence, forward, up, scale, presences (per view) from
    renders framed on the face."""
    from ..transform import apply
    from .views import View

    C = _canonical()[0]
    s, R, t = _pose(P0)
    face_w = s * float(np.ptp(C[:, 0]))
    centre = apply(s, R, t, C.mean(0)[None])[0]
    S = REFINE_SIZE
    focal = 1.5 * S
    dist = face_w * focal / (0.6 * S)
    est = P0.copy()
    hits, weights, pres = [], [], []
    for j, (yaw, pitch) in enumerate(REFINE_VIEWS):
        a, b = np.radians(yaw), np.radians(pitch)
        f = R @ np.array([np.sin(a) * np.cos(b), np.sin(b), np.cos(a) * np.cos(b)])
        view = View.looking(centre, f, R[:, 1], dist, focal, S)
        img = scene.render(view)
        guess = apply(s, R, t, C) if j else est
        guess = np.where(np.isfinite(guess), guess, apply(s, R, t, C))
        p, lm = models.track(img, view.project(guess))
        P, hit, cos = _cast_landmarks(scene, view, lm)
        hit = np.isfinite(P).all(1)
        if p < 0.5:
            hit[:] = False
        if j == 0 and hit.sum() > 100:   # the frontal view re-fits the pose for the turned ones
            est = np.where(hit[:, None], P, est)
            s, R, t = _pose(est)
        hits.append(np.where(hit[:, None], P, 0.0))
        weights.append(np.where(hit, p * cos ** 2, 0.0))
        pres.append(p)
        if progress:
            progress(done + j + 1, done + len(REFINE_VIEWS), "refining on the face")
    H, W = np.stack(hits), np.stack(weights)
    wsum = W.sum(0)
    ok = wsum > 1e-9
    mean = np.full((len(C), 3), np.nan)
    mean[ok] = (W[:, ok, None] * H[:, ok]).sum(0) / wsum[ok, None]
    # spread of the views' hits about the mean, relative to the face (10% of its width = 0)
    d = np.linalg.norm(H - np.nan_to_num(mean)[None], axis=2)
    spread = np.sqrt((W * d ** 2).sum(0) / np.maximum(wsum, 1e-9))
    agree = np.clip(1.0 - spread / (0.10 * face_w), 0.0, 1.0)
    seen = np.clip(W.max(0) / 0.5, 0.0, 1.0)                   # presence x cos^2 of the best view
    conf = np.where(ok, np.sqrt(agree * seen), 0.0)
    q, _ = scene.closest(np.nan_to_num(mean))
    pts = np.where(ok[:, None], q, np.nan)
    s, R, t = _pose(pts, conf)
    return pts, conf, R[:, 2].copy(), R[:, 1].copy(), s, (s, R, t), pres


def _symmetrize(scene, P, conf, pose, face_w):
    """Make mirror pairs consistent about the face's mid-plane where the mesh is symmetric."""
    s, R, t = pose
    n = R[:, 0]
    mir = _mirror_index()
    ok = np.isfinite(P).all(1)
    M = P - 2.0 * ((P - t) @ n)[:, None] * n[None]      # each point mirrored
    Pm = M[mir]                                         # the mirror partner, mirrored back
    okm = ok & ok[mir]
    q, _ = scene.closest(np.nan_to_num(Pm))
    on_surface = np.linalg.norm(q - np.nan_to_num(Pm), axis=1) < 0.02 * face_w
    use = okm & on_surface & (mir != np.arange(len(P)))
    avg = P.copy()
    wa, wb = conf, conf[mir]
    avg[use] = (wa[use, None] * P[use] + wb[use, None] * Pm[use]) / np.maximum(wa[use] + wb[use], 1e-9)[:, None]
    # points on the mid-plane: onto the plane
    mid = ok & (mir == np.arange(len(P)))
    avg[mid] = P[mid] - ((P[mid] - t) @ n)[:, None] * n[None]
    out = P.copy()
    sel = use | mid
    out[sel] = scene.closest(avg[sel])[0] if sel.any() else out[sel]
    return out


def _unique_controls(V, ids, P, fixed_order):
    """Distinct vertices for the controls: a later (less confident) point that took a used
    vertex gets the nearest free one."""
    ids = ids.copy()
    used = set()
    for i in fixed_order:
        if ids[i] < 0:
            continue
        if int(ids[i]) in used:
            d = np.linalg.norm(V - P[i], axis=1)
            for v in np.argsort(d)[:64]:
                if int(v) not in used:
                    ids[i] = int(v)
                    break
        used.add(int(ids[i]))
    return ids


# ------------------------------------------------------------------------- the fit

def fit_correspondences(V, F, dense=False, progress=None, symmetric=True):
    """Fit the 38 control points (and, dense=True, the 468 source points) to a target mesh.

    V : (n, 3) float64 (any unit, any axes).  F : (m, 3) int64.
    progress : callable(done, total, what) or None; may be called from a worker thread
        (the thread that runs the fit). symmetric : the mirror-consistency step (step 4).
    Returns FitResult; raises FitError (a CorrespondenceError) when no face is found.
    Thread role: safe in a worker thread (it owns its models and scene).
    """
    from .views import MeshScene

    V, F = check_mesh(V, F, "target")
    ms = {}
    t0 = time.perf_counter()
    models = _Models()
    scene = MeshScene(V, F)
    ms["setup"] = (time.perf_counter() - t0) * 1e3
    t = time.perf_counter()
    score, view, lm, P0 = _search(models, scene, V, progress)
    ms["search"] = (time.perf_counter() - t) * 1e3
    if score < MIN_SCORE:
        raise FitError(f"no face found on the target mesh (best detection score {score:.2f} of "
                       f"{MIN_SCORE} needed): {_HELP}")
    t = time.perf_counter()
    P, conf, fwd, up, s, pose, pres = _refine(models, scene, P0, progress, SEARCH_STEPS)
    ms["refine"] = (time.perf_counter() - t) * 1e3
    C = _canonical()[0]
    face_w = s * float(np.ptp(C[:, 0]))
    if symmetric:
        P = _symmetrize(scene, P, conf, pose, face_w)
    placed = np.isfinite(P).all(1) & (conf >= MIN_CONFIDENCE)
    verts = np.full(len(P), -1, np.int64)
    if placed.any():
        verts[placed] = scene.closest(P[placed])[1]
    src = controls.source_vertices()
    order = [int(i) for i in np.argsort(-conf[src])]
    cids = _unique_controls(V, verts[src], P[src], order)
    c = new_correspondences(target=(V, F))
    c = replace(c, target_vertices=cids)
    ctrl_conf = np.where(cids >= 0, conf[src], 0.0)
    unplaced = [c.names[i] for i in np.flatnonzero(cids < 0)]
    dense_pairs = None
    if dense:
        best = {}
        for i in np.flatnonzero(placed):
            v = int(verts[i])
            if v not in best or conf[i] > conf[best[v]]:
                best[v] = int(i)
        for k, i in enumerate(src):           # the 38 keep their own (distinct) vertices
            if cids[k] >= 0:
                best = {v: j for v, j in best.items() if j != i}
                best[int(cids[k])] = int(i)
        dense_pairs = sorted((j, v) for v, j in best.items())
    ms["total"] = (time.perf_counter() - t0) * 1e3
    meta = {"made_by": "o3dface fit", "score": round(score, 3),
            "confidence": {n: round(float(x), 3) for n, x in zip(c.names, ctrl_conf)},
            "unplaced": unplaced, "forward": [round(float(x), 4) for x in fwd],
            "up": [round(float(x), 4) for x in up]}
    if dense_pairs is not None:
        meta["dense_placed"] = len(dense_pairs)
        meta["dense_unplaced"] = int(len(P) - len(dense_pairs))
    c = replace(c, meta=meta, target_identity=mesh_identity(V, F),
                dense=tuple(dense_pairs) if dense_pairs is not None else None)
    return FitResult(c, ctrl_conf, dense_pairs, P, conf, fwd, up, float(s), float(score), ms)
