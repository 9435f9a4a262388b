#!/usr/bin/env python3
"""Derive the MediaPipe topology with ground truth: MediaPipe's canonical face wrapped onto
each sample target.

    python scripts/derive_mediapipe_topology.py [--shared ../shared/data] [--out o3dface/data]

Writes o3dface/data/mediapipe-a.npz and mediapipe-b.npz for `o3dface evaluate quality
--topology mediapipe`: MediaPipe's 468-vertex, 898-triangle canonical face (its own
triangles, from ../shared/data/mediapipe/canonical_face_model.obj: eyes and mouth closed over)
with each vertex embedded in the sample target (target-a, target-b) at a surface point
(`anchor_triangles` (468,) ids into the target's triangles, `anchor_barycentric` (468, 3)), so
its truth is the target's expression deltas interpolated there; and its 38 controls
(`controls`, MediaPipe vertex ids: the preset's own source vertices, o3dface.controls).

How the 468 points are placed:
1. o3dface.correspondence.fit_correspondences(V, F, dense=True) on the target: MediaPipe's
   landmark model on CPU renders, the 468 landmarks cast back onto the surface, with a
   confidence each.
2. The inner lip contours (MediaPipe's upper 78-191-...-13-...-415-308 and lower 78-95-...-14-
   ...-324-308) go on the target's mouth slit, upper on its upper rim and lower on its lower
   rim (corners at its corners, 13 and 14 at the rim point nearest their landmark, the others
   between at the canonical's arc-length fractions):
   lips where they belong, the canonical's bridges across the closed mouth spanning the slit.
3. The canonical face, similarity-fitted to the landmarks, is bent onto them: least squares
   of its cotangent Laplacian coordinates (weight LAMBDA) and the landmarks (weight: their
   confidence; the lip contours of step 2 fixed), which irons out the landmarks' noise.
4. Each vertex then goes to its closest surface point; a vertex on the upper lip (on the
   canonical, nearer the upper contour than the lower, between the corners) only onto
   triangles of the target's upper lip side, and the reverse (the lips overlap).
5. Folds (a triangle whose normal points against the surface under it; across the eyes and the
   mouth, where there is no surface, against the fitted canonical's) are untangled: a fold's
   vertices not on the lip contours, one at a time or together, move to where a similarity fit
   of the canonical's one-ring onto the wrapped one-ring puts them (or to their one-ring's
   mean, plus some of the canonical's offset from it), re-projected, kept while that lowers the
   count. The count left is printed (and tested: 1 on target-a, a 3.5 mm² triangle at the
   right mouth corner; 0 on target-b).

Deterministic on one machine (the fit runs fixed models on fixed renders).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from derive_sample_data import read_canonical  # noqa: E402

from o3dface import atomic  # noqa: E402
from o3dface.mesh.graph import boundary_loops  # noqa: E402
from o3dface.tracking.canonical import EYE_CONTOURS, INNER_LIP_LOWER, INNER_LIP_UPPER  # noqa: E402

OUTPUTS = {"target-a": "mediapipe-a.npz", "target-b": "mediapipe-b.npz"}
UPPER, LOWER = INNER_LIP_UPPER, INNER_LIP_LOWER     # inner lip contours, right corner -> left
EYES = EYE_CONTOURS
LAMBDA = 1.0
UNTANGLE_ROUNDS = 30


def _face_normals(X, F):
    return np.cross(X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]])


def split_loop(V, loop, corner_a, corner_b, upper_point):
    """(upper, lower) chains of a boundary loop, each from the vertex nearest corner_a to the one
    nearest corner_b (points (3,)); upper: the chain whose mean is nearer upper_point."""
    loop = np.asarray(loop)
    i = int(np.argmin(np.linalg.norm(V[loop] - corner_a, axis=1)))
    j = int(np.argmin(np.linalg.norm(V[loop] - corner_b, axis=1)))
    loop = np.roll(loop, -i)
    j = (j - i) % len(loop)
    a = list(loop[: j + 1])
    b = (list(loop[j:]) + [loop[0]])[::-1]
    da, db = (np.linalg.norm(V[c].mean(axis=0) - upper_point) for c in (a, b))
    return (a, b) if da < db else (b, a)


def mouth_rims(t, controls):
    """[(upper rim, UPPER), (lower rim, LOWER)]: the target's boundary loop nearest the inner lip
    controls (its mouth slit), split at the inner lip corners, each rim paired with the
    canonical's inner lip contour that goes on it."""
    from o3dface.controls import names

    at = dict(zip(names(), controls))
    centre = t.V[[at[n] for n in ("inner_lip_corner_r", "inner_lip_corner_l", "inner_upper_lip", "inner_lower_lip")]]
    loop = min(boundary_loops(t.F, len(t.V)), key=lambda lp: np.linalg.norm(t.V[lp].mean(axis=0) - centre.mean(axis=0)))
    up, lo = split_loop(t.V, loop, centre[0], centre[1], centre[2])
    return [(up, UPPER), (lo, LOWER)]


def _arc(P):
    """(p,) cumulative length along the polyline P (p, 3)."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])


def place_on_rim(t, rim, chain, P, Vc):
    """(triangle ids, barycentric) of the canonical chain's vertices on the target's rim
    polyline: its ends at the rim's ends (the corners), its middle vertex (13 or 14) at the rim
    point nearest its landmark P[v] (P (468, 3)), the others between at the canonical's own
    arc-length fractions of each half."""
    edge = {}
    for fi, f in enumerate(t.F):
        for q in range(3):
            edge[(int(f[q]), int(f[(q + 1) % 3]))] = fi
            edge.setdefault((int(f[(q + 1) % 3]), int(f[q])), fi)
    R = t.V[rim]
    A, AB = R[:-1], R[1:] - R[:-1]
    sr = _arc(R)
    m = len(chain) // 2
    u = np.clip(np.einsum("ij,ij->i", P[chain[m]] - A, AB) / np.maximum(np.einsum("ij,ij->i", AB, AB), 1e-12), 0, 1)
    k = int(np.argmin(np.linalg.norm(A + u[:, None] * AB - P[chain[m]], axis=1)))
    s_mid = sr[k] + u[k] * (sr[k + 1] - sr[k])
    sc = _arc(Vc[list(chain)])
    at = np.concatenate([sc[: m + 1] / sc[m] * s_mid,
                         s_mid + (sc[m + 1:] - sc[m]) / (sc[-1] - sc[m]) * (sr[-1] - s_mid)])
    tri, bary = [], []
    for s in at:
        k = min(int(np.searchsorted(sr, s, side="right")) - 1, len(rim) - 2)
        w = (s - sr[k]) / max(sr[k + 1] - sr[k], 1e-12)
        p, q = int(rim[k]), int(rim[k + 1])
        fi = edge[(p, q)]
        b = np.zeros(3)
        b[list(t.F[fi]).index(p)] += 1.0 - w
        b[list(t.F[fi]).index(q)] += w
        tri.append(fi)
        bary.append(b)
    return np.array(tri, np.int64), np.array(bary)


def canonical_lip_sides(Vc, Fc):
    """(468,) +1 upper lip, -1 lower lip, 0 elsewhere, on the canonical face: nearer (along its
    edges, the bridges between the contours cut) to one inner contour than the other, between
    the inner corners and within 1.2 x half their distance of the mouth's middle."""
    from o3dface.deform.falloff import surface_distance

    up, lo = list(UPPER[1:-1]), list(LOWER[1:-1])
    bridge = np.isin(Fc, up).any(axis=1) & np.isin(Fc, lo).any(axis=1)
    du = surface_distance(Vc, Fc[~bridge], up)
    dl = surface_distance(Vc, Fc[~bridge], lo)
    cl, cr = Vc[UPPER[-1]], Vc[UPPER[0]]
    a = 0.5 * np.linalg.norm(cl - cr)
    axis, mid = (cl - cr) / (2 * a), 0.5 * (cl + cr)
    near = (np.abs((Vc - mid) @ axis) < a) & (np.linalg.norm(Vc - mid, axis=1) < 1.2 * a)
    return np.where(near & np.isfinite(du) & np.isfinite(dl), np.sign(dl - du), 0.0)


class _Surface:
    """Closest points on the target, all of it or one lip side's triangles only."""

    def __init__(self, t, sides):
        import open3d as o3d

        self.t = t
        s = np.sign(sides)[t.F]
        allowed = {0: np.arange(len(t.F)), 1: np.flatnonzero(~(s < 0).any(axis=1)),
                   -1: np.flatnonzero(~(s > 0).any(axis=1))}
        self.scenes = {}
        for k, ids in allowed.items():
            sc = o3d.t.geometry.RaycastingScene()
            sc.add_triangles(t.V.astype(np.float32), t.F[ids].astype(np.uint32))
            self.scenes[k] = (sc, ids)

    def closest(self, Q, side):
        """(triangle ids, barycentric) of the closest points to Q (q, 3) on side 0 / 1 / -1."""
        sc, ids = self.scenes[int(side)]
        a = sc.compute_closest_points(np.asarray(Q, np.float32))
        uv = a["primitive_uvs"].numpy().astype(np.float64)
        return ids[a["primitive_ids"].numpy().astype(np.int64)], np.column_stack([1 - uv.sum(axis=1), uv])

    def points(self, tri, bary):
        return np.einsum("nk,nkc->nc", bary, self.t.V[self.t.F[tri]])


def folds(t, W, Fc, Vc):
    """(f,) ids of the canonical triangles that the embedding W (468, 3) turns over (see step 5)."""
    import open3d as o3d

    from o3dface.transform import apply, similarity_fit

    lips = np.isin(Fc, UPPER[1:-1]).any(axis=1) & np.isin(Fc, LOWER[1:-1]).any(axis=1)
    hole = np.isin(Fc, EYES).all(axis=1) | lips | np.isin(Fc, UPPER + LOWER).all(axis=1)
    sc = o3d.t.geometry.RaycastingScene()
    sc.add_triangles(t.V.astype(np.float32), t.F.astype(np.uint32))
    under = sc.compute_closest_points(W[Fc].mean(axis=1).astype(np.float32))["primitive_ids"].numpy()
    ref = _face_normals(t.V, t.F)[under.astype(np.int64)]
    ref[hole] = _face_normals(apply(*similarity_fit(Vc, W), Vc), Fc)[hole]
    return np.flatnonzero(np.einsum("ij,ij->i", _face_normals(W, Fc), ref) < 0)


def wrap(t, Vc, Fc, log=print):
    """(triangle ids (468,), barycentric (468, 3)) of the canonical face on target t."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as sla

    from o3dface.correspondence import load_correspondences
    from o3dface.correspondence.fit import fit_correspondences
    from o3dface.deform.laplacian import laplacian_matrix
    from o3dface.deform.mouth import Mouth, mouth_controls
    from o3dface.sample import correspondences_path
    from o3dface.transform import apply, similarity_fit

    n = len(Vc)
    r = fit_correspondences(t.V, t.F, dense=True)
    P, w = r.points, r.point_confidence
    ok = np.isfinite(P).all(axis=1)
    P, w = np.where(ok[:, None], P, 0.0), np.where(ok, w, 0.0)
    controls = load_correspondences(Path(str(correspondences_path(t.name))), target=(t.V, t.F)).target_vertices
    tri, bary = np.zeros(n, np.int64), np.zeros((n, 3))
    for rim, chain in mouth_rims(t, controls):
        tri[list(chain)], bary[list(chain)] = place_on_rim(t, rim, chain, P, Vc)
    surf = _Surface(t, Mouth(t.V, t.F, mouth_controls(controls)).sides)
    lips = sorted(set(UPPER) | set(LOWER))
    # 3. the canonical bent onto the landmarks
    Y0 = apply(*similarity_fit(Vc, P, w), Vc)
    L = laplacian_matrix(Vc, Fc, "cotan")
    wt, Pt = w.copy(), P.copy()
    wt[lips], Pt[lips] = 1e4, surf.points(tri[lips], bary[lips])
    A = sp.vstack([np.sqrt(LAMBDA) * L, sp.diags(np.sqrt(wt))]).tocsr()
    b = np.vstack([np.sqrt(LAMBDA) * (L @ Y0), np.sqrt(wt)[:, None] * Pt])
    X = sla.spsolve((A.T @ A).tocsc(), A.T @ b)
    # 4. onto the surface, each lip onto its own side
    side = canonical_lip_sides(Vc, Fc)
    free = np.ones(n, bool)
    free[lips] = False

    def project(X, sel):
        tr, ba = tri.copy(), bary.copy()
        for s in (0, 1, -1):
            m = sel & (side == s)
            if m.any():
                tr[m], ba[m] = surf.closest(X[m], s)
        return tr, ba

    tri, bary = project(X, free)
    W = surf.points(tri, bary)
    bad = folds(t, W, Fc, Vc)
    log(f"{t.name}: fit score {r.score:.2f}, {int(ok.sum())}/468 landmarks placed; bent and projected: "
        f"{np.median(np.linalg.norm(W - P, axis=1)[ok]):.2f} mm median from the landmarks, {len(bad)} folds")
    # 5. untangle: a fold's free vertices, one at a time or together, to where a similarity fit
    # of the canonical's one-ring onto the wrapped one-ring puts them (or their one-ring's mean,
    # plus some of the canonical's offset from it); kept where that lowers the count
    nb = [set() for _ in range(n)]
    for f in Fc:
        for k in range(3):
            nb[f[k]].update(int(x) for x in f if x != f[k])
    nb = [sorted(x) for x in nb]

    def candidates(v, W):
        ring, offset = W[nb[v]].mean(axis=0), Y0[v] - Y0[nb[v]].mean(axis=0)
        local = apply(*similarity_fit(Y0[nb[v]], W[nb[v]]), Y0[v:v + 1])[0]
        return [local] + [ring + k * offset for k in (1.0, 0.0, 2.0, 0.5)]

    for _ in range(UNTANGLE_ROUNDS):
        before = len(bad)
        moves = [[v] for v in sorted(set(Fc[bad].ravel().tolist())) if free[v]]
        moves += [vs for vs in ([int(v) for v in f if free[v]] for f in Fc[bad]) if len(vs) > 1]
        for vs in moves:
            for opt in [[(v, q) for v in vs] for q in range(5)]:
                Q, sel = W.copy(), np.zeros(n, bool)
                for v, k in opt:
                    Q[v], sel[v] = candidates(v, W)[k], True
                tr, ba = project(Q, sel)
                W2 = surf.points(tr, ba)
                bad2 = folds(t, W2, Fc, Vc)
                if len(bad2) < len(bad):
                    tri, bary, W, bad = tr, ba, W2, bad2
                    break
            if not len(bad):
                break
        if not len(bad) or len(bad) == before:
            break
    log(f"{t.name}: untangled: {len(bad)} folds left {bad.tolist()}, "
        f"{np.median(np.linalg.norm(W - P, axis=1)[ok]):.2f} mm median from the landmarks")
    return tri, bary


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--out", default=str(ROOT / "o3dface" / "data"))
    args = ap.parse_args(argv)
    from o3dface.controls import names, source_vertices
    from o3dface.sample import load_target

    Vc, Fc = read_canonical(Path(args.shared) / "mediapipe" / "canonical_face_model.obj")
    controls = source_vertices()
    assert len(np.unique(controls)) == len(controls), "two controls on one MediaPipe vertex"
    for name, fname in OUTPUTS.items():
        t = load_target(name)
        tri, bary = wrap(t, Vc, Fc)
        out = Path(args.out) / fname
        atomic.save_npz(out, triangles=Fc.astype(np.int16), anchor_triangles=tri.astype(np.int32),
                        anchor_barycentric=bary, controls=controls.astype(np.int16), control_names=np.array(names()))
        print(f"{out}: {len(Vc)} vertices, {len(Fc)} triangles on {name}, {out.stat().st_size / 1e3:.1f} kB")


if __name__ == "__main__":
    main()
