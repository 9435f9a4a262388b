"""`laplacian`: Laplacian mesh deformation, the paper's eqs. (4)-(7), precomputed.

delta = L V0; minimise |L V - delta|^2 + sum_j w^2 |v_j - c_j|^2 over V, with c_j = v0_j + d_j.
In displacements U = V - V0 this is |L U|^2 + w^2 |U_C - D|^2 (delta cancels), so the
solution is linear in D. The constructor factorises K_FF once (K = L^T L, F the free vertices)
and solves it for the k control columns, giving the hard-constraint response
R_hard = [I; -K_FF^-1 K_FC]. Eliminating the free vertices leaves the k x k Schur complement
Kc = K_CC - K_CF K_FF^-1 K_FC, and the soft solution is exactly
R = R_hard @ w^2 (Kc + w^2 I)^-1, so the control error matrix is E = (Kc + w^2 I)^-1 Kc, known
in closed form: the default w is the smallest with max row sum |E| <= 1%, i.e. every control
lands within 1% of the largest control displacement. hard=True uses R_hard (exact).

L = I - D^-1 W (random-walk form, rows sum to 0, dimensionless: the same on a mesh in mm or m),
with edge weights W_ij:
  uniform: 1 per edge (eq. 5, L = I - D^-1 A);
  convex (default, eq. 6): mean-value weights (tan(a/2) + tan(b/2)) / |v_i - v_j|, with a, b the
    angles at v_i of the two triangles on the edge; always positive;
  cotan: (cot g + cot h) / 2 with g, h the angles opposite the edge, negative values clamped
    to 0 (so each row stays a convex combination on obtuse meshes).
Open boundaries need nothing special: the random-walk rows are defined at boundary vertices.

anchors: with 38 controls and nothing else held, |L U|^2 lets the whole face follow the
controls with no fall-off (measured by `o3dface evaluate quality`: worse than RBF away from
the controls). `anchors="boundary"` holds the mesh's open boundary (for a face-area mesh:
the cut around the neck, ears and scalp) at rest, the usual region-of-interest set-up of
Laplacian editing; an array of vertex ids holds those instead. Anchors are hard (exact zero
displacement); a control on an anchor stays a control. anchors="none" with falloff="none" is
the paper's set-up (a translation of all controls translates the mesh) and is refused: on a
whole head it moves the back of the head with the face (worse than the nearest-control
baseline, measured). `anchors="boundary"` is demoted: on a closed head there is no boundary,
and where the rim runs near the controls (open eyes and mouth, a tight mask whose rim moves
with the expression) holding it is worse than the baseline (measured), so it is refused there.
`falloff` ('auto' or the fade end in controls' spreads, o3dface.deform.falloff): the operator
is assembled only on the triangles within the fade end of the controls' region, with a free edge
there (nothing held at rest, so a translation of the controls moves all of it exactly); the
response is then made affine-exact inside the region and faded to rest outside it
(falloff.affine_precise): on heads, busts and masks alike.
`mouth='auto'` (o3dface.deform.mouth) assembles the Laplacian without the triangles that
bridge the lips, so a stitched or touching mouth opens. weights='uniform' without it is refused
where the lips are joined (triangles bridge them, found from the control names where they name
a plausible mouth): each bridge
pulls a lip vertex as hard as any other edge, so the lower lip hangs on the upper one and its
triangles turn over as the jaw opens (on MediaPipe's 468-vertex face wrapped onto target-b,
lips closed over: 10 turned, the nearest-control baseline 4, measured; with the cut: 0).

`slivers='hold'` adds, for every sliver of the operator's triangles (a corner p wider than
120 degrees whose height over the opposite edge qr is below SLIVER_HEIGHT x the median edge and
half that edge),
the row s (u_p - (1 - t) u_q - t u_r) to L (t: the foot's place on qr; s = SLIVER_WEIGHT x
SLIVER_HEIGHT x median edge / height, at most SLIVER_CAP x SLIVER_WEIGHT): the corner keeps to its edge's motion, so a sliver no
longer turns over when its corners' errors exceed its height (ICT's meshes have them at the lip
corners and eyelids). Measured (`o3dface evaluate quality --topology all`): the DEFAULT with it
turns 0 mouth triangles on all five topologies (without: 1 on the head and 1 on MediaPipe's
face), p95 0.01-0.015 mm lower on four, the same on the mask, the mask's mean 0.005 mm higher:
in the DEFAULT since (setup at 186k vertices: 3.2 s against 2.6 s without).

Solver: CHOLMOD (scikit-sparse, optional extra `[fast]`) when it imports, else SuperLU; the
system K_FF = (L^T L)_FF is symmetric positive definite. `info['solver']` says which ran.

Documented repairs (never NaN): a triangle with 2 * area <= 1e-8 * (longest edge)^2 (zero-length
edges, zero or straight angles) adds nothing to the convex / cotan weights; a vertex left with
no weight uses uniform weights over its triangles' vertices. Vertices in no triangle, and whole
mesh pieces without a control, do not move (their rows of R are 0); a control on such a vertex
moves by its own displacement.
"""

from __future__ import annotations

import time

import numpy as np

from ..mesh.graph import adjacency, boundary_vertices, components, unique_edges
from ._checks import DeformError, check_choice, check_options, check_positive
from ._surface import resolve_surface
from .base import LinearDeformer, _frozen_or_none, prepare
from .units import resolve_unit

__all__ = ["LaplacianDeformer", "laplacian_matrix", "edge_weights", "WEIGHTS"]

WEIGHTS = ("convex", "uniform", "cotan")
SLIVERS = ("free", "hold")
SLIVER_HEIGHT = 0.12      # slivers='hold': corners lower than this x the median edge over their edge
SLIVER_WEIGHT = 0.7       # their rows' weight at that height (more for thinner ones)
SLIVER_COS = -0.5         # ... and wider than 120 degrees there (a cap: the corner that can cross its edge)
SLIVER_CAP = 2.0          # a row weighs at most this x SLIVER_WEIGHT (slivers under half SLIVER_HEIGHT):
                          # uncapped, the tracked MediaPipe neutral's 68 slivers (weights to 14) stiffened
                          # the system 12x and DEFAULT lost to nearest (4.30 mm against 1.71; capped 1.31)
DEGENERATE = 1e-8
DEFAULT_TOLERANCE = 0.01
RIM_REACH = 0.25          # anchors='boundary' is refused where the rim comes this close (x controls' spread)


def edge_weights(V, F, weights="convex"):
    """(n, n) scipy.sparse CSR W >= 0 of the Laplacian's edge weights (see module docstring).

    V : (n, 3) float64.   F : (m, 3) int64.   weights : 'convex', 'uniform' or 'cotan'.
    """
    import scipy.sparse as sp

    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    n = len(V)

    def uniform():
        return adjacency(F, n)

    if weights == "uniform":
        return uniform()
    rows, cols, vals = [], [], []
    P = V[F]  # (m, 3 corners, 3)
    Ed = [P[:, (c + 1) % 3] - P[:, c] for c in range(3)]      # edge c: corner c -> c + 1
    le = [np.sqrt(np.einsum("ij,ij->i", e, e)) for e in Ed]
    cross = np.linalg.norm(np.cross(Ed[0], -Ed[2]), axis=1)   # 2 x area: the same at every corner
    lmax = np.maximum(np.maximum(le[0], le[1]), le[2])
    ok = cross > DEGENERATE * lmax * lmax
    for c in range(3):
        i, j, l = F[:, c], F[:, (c + 1) % 3], F[:, (c + 2) % 3]
        la, lb = le[c], le[(c + 2) % 3]                       # |v_j - v_i|, |v_l - v_i|
        dot = -np.einsum("ij,ij->i", Ed[c], Ed[(c + 2) % 3])   # (v_j - v_i) . (v_l - v_i)
        with np.errstate(divide="ignore", invalid="ignore"):
            if weights == "convex":
                th = np.where(ok, cross / (la * lb + dot), 0.0)  # tan(angle at i / 2)
                rows += [i, i]
                cols += [j, l]
                vals += [np.where(ok, th / la, 0.0), np.where(ok, th / lb, 0.0)]
            else:  # cotan of the angle at corner c, for the opposite edge (j, l)
                cot = np.where(ok, dot / cross, 0.0) / 2.0
                rows += [j, l]
                cols += [l, j]
                vals += [cot, cot]
    W = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n)).tocsr()
    W.sum_duplicates()
    W.data = np.maximum(W.data, 0.0)  # cotan: clamp negative (obtuse) weights; convex: no-op
    W.eliminate_zeros()
    in_triangle = np.bincount(F.ravel(), minlength=n) > 0
    empty = (np.asarray(W.sum(axis=1)).ravel() <= 0) & in_triangle
    if np.any(empty):  # repair: uniform weights for vertices with no usable triangle
        W = (W + sp.diags(empty.astype(np.float64)) @ uniform()).tocsr()
    return W


def sliver_rows(V, F, height=SLIVER_HEIGHT, weight=SLIVER_WEIGHT):
    """(s, n) scipy.sparse CSR: a row s (e_p - (1 - t) e_q - t e_r) per sliver corner p over
    edge qr of F (see the module docstring), or None when F has none.

    V : (n, 3) float64.  F : (m, 3) int64.  height : in median edges.  weight : at that height.
    """
    import scipy.sparse as sp

    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    E = unique_edges(F, len(V))
    if not len(E):
        return None
    unit = height * float(np.median(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)))
    found = []
    for c in range(3):
        p, q, r = F[:, c], F[:, (c + 1) % 3], F[:, (c + 2) % 3]
        qr = V[r] - V[q]
        l2 = np.einsum("ij,ij->i", qr, qr)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.einsum("ij,ij->i", V[p] - V[q], qr) / l2
        h = np.linalg.norm(V[p] - V[q] - np.nan_to_num(t)[:, None] * qr, axis=1)
        a, b = V[q] - V[p], V[r] - V[p]
        obtuse = np.einsum("ij,ij->i", a, b) < SLIVER_COS * np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
        ok = obtuse & (l2 > 4 * h * h) & (t > 0) & (t < 1) & (h < unit) & (h > DEGENERATE * np.sqrt(l2))
        s_row = np.minimum(weight * unit / np.where(ok, h, 1.0), SLIVER_CAP * weight)
        found.append(np.column_stack([p, q, r, t, s_row])[ok])
    R = np.concatenate(found)
    if not len(R):
        return None
    t, w = R[:, 3], R[:, 4]
    vals = np.column_stack([w, -w * (1 - t), -w * t]).ravel()
    return sp.csr_matrix((vals, (np.repeat(np.arange(len(R)), 3), R[:, :3].astype(np.int64).ravel())),
                         shape=(len(R), len(V)))


def laplacian_matrix(V, F, weights="convex"):
    """(n, n) scipy.sparse CSR L = I - D^-1 W; rows of vertices in no triangle are 0."""
    import scipy.sparse as sp

    W = edge_weights(V, F, weights)
    s = np.asarray(W.sum(axis=1)).ravel()
    has = s > 0
    inv = np.where(has, 1.0 / np.where(has, s, 1.0), 0.0)
    return (sp.diags(has.astype(np.float64)) - sp.diags(inv) @ W).tocsr()


def _default_w(Kc, tol):
    """Smallest w (found by bisection on log w) with max_i sum_j |E_ij| <= tol."""
    lam, Q = np.linalg.eigh(0.5 * (Kc + Kc.T))
    lam = np.maximum(lam, 0.0)

    def err(w2):
        return np.abs((Q * (lam / (lam + w2))) @ Q.T).sum(axis=1).max()

    top = max(float(lam.max()), 1e-12)
    hi = top * (1 - tol) / tol * len(lam)  # guarantees ||E||_inf <= sqrt(k) ||E||_2 <= tol
    lo = top * 1e-3
    for _ in range(30):   # log-bisection over a ~1e9 range: 30 halvings leave w within 2e-9 relative
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if err(mid) <= tol else (mid, hi)
    return float(np.sqrt(hi))


class LaplacianDeformer(LinearDeformer):
    """Laplacian deformation (the paper's eqs. 4-7) with a precomputed response.

    V : (n, 3) float rest vertices.  F : (m, 3) int triangles.  controls : (k,) int vertex ids.
    Options: weights ('convex' default, 'uniform', 'cotan'), anchors ('none' default,
    'boundary' (refused where the rim runs near the controls), or (a,) int vertex ids held at
    rest), falloff ('auto' default, or the fade end in controls' spreads: vertices beyond it
    are held at rest; 'none', the paper's set-up, only with anchors), mouth ('none'
    default, 'auto', {name: vertex id}: cut the lips apart), control_names (for mouth='auto';
    default the mpeg4-38 order for k = 38), w (soft constraint weight;
    default: the smallest that lands every control within 1% of the largest control
    displacement), hard (bool: controls exact, default False), unit (recorded only: the
    Laplacian is scale-free), slivers ('free' default, 'hold': see the module docstring).
    `control_tolerance` gives the bound for the w in use.
    """

    name = "laplacian"
    OPTIONS = ("weights", "anchors", "falloff", "mouth", "control_names", "w", "hard", "unit", "slivers")
    DEFAULTS = {"weights": "convex", "anchors": "none", "falloff": "auto", "mouth": "none",
                "control_names": None, "w": None, "hard": False, "unit": None, "slivers": "free"}
    # for choosers: what works on any face ('boundary', falloff='none' are refused on most)
    CHOICES = {"weights": WEIGHTS, "anchors": ("none",), "falloff": ("auto",), "mouth": ("none", "auto"),
               "slivers": SLIVERS}

    def __init__(self, V, F, controls, **options):
        import scipy.sparse as sp

        check_options(self.name, options, self.OPTIONS)
        V, F, controls = prepare(V, F, controls, self.name)
        weights = check_choice(self.name, "weights", options.get("weights", "convex"), WEIGHTS)
        slivers = check_choice(self.name, "slivers", options.get("slivers", "free"), SLIVERS)
        hard = options.get("hard", False)
        if not isinstance(hard, (bool, np.bool_)):
            raise DeformError(f"{self.name}: hard must be True or False, got {hard!r}")
        w = options.get("w")
        if w is not None:
            w = check_positive(self.name, "w", w)
        unit = resolve_unit(self.name, V, options.get("unit"))
        n, k = len(V), len(controls)
        t0 = time.perf_counter()
        surf = resolve_surface(self.name, V, F, controls, options, default_falloff="auto")
        t_surface = time.perf_counter() - t0
        Fc = surf.F_cut
        if surf.falloff is not None:
            # the operator lives on the part of the surface the fade reaches, with a free edge there
            # (no vertex held at rest): a translation of the controls moves all of it exactly
            Fc = Fc[np.all(surf.dist[Fc] <= surf.d1, axis=1)]
        if weights == "uniform" and surf.mouth is None:
            _check_lips_open(self.name, V, F, controls, options.get("control_names"))

        t0 = time.perf_counter()
        L = laplacian_matrix(V, Fc, weights)
        S = sliver_rows(V, Fc) if slivers == "hold" else None
        if S is not None:
            L = sp.vstack([L, S]).tocsr()      # (n + s, n): hard_response only needs L^T L
        comp = components(Fc, n)
        movable = np.isin(comp, comp[controls]) & (np.bincount(Fc.ravel(), minlength=n) > 0)
        is_ctrl = np.zeros(n, bool)
        is_ctrl[controls] = True
        anchor_ids, anchors_opt = _anchors(self.name, options.get("anchors", "none"), F, n)
        is_anchor = np.zeros(n, bool)
        is_anchor[anchor_ids] = True
        if anchors_opt == "boundary":
            _check_boundary_far(self.name, V, F, controls, anchor_ids)
        elif anchors_opt == "none" and surf.falloff is None:
            raise DeformError(f"{self.name}: falloff='none' with no anchors holds nothing but the controls, so the "
                              "whole mesh follows them with no fall-off (worse than the nearest-control baseline "
                              "on whole heads, measured); use falloff='auto' or give anchors")
        free = np.flatnonzero(movable & ~is_ctrl & ~is_anchor)
        Rh, Kc, solver, times = hard_response(L, free, controls, self.name)
        times = {"surface_s": t_surface, "assembly_s": time.perf_counter() - t0 - sum(times.values()), **times}
        info = {"free": int(len(free)), "fixed": int(n - len(free) - k),
                "sliver_rows": 0 if S is None else int(S.shape[0]),
                "anchored": int(np.count_nonzero(is_anchor & ~is_ctrl)),
                "solver": solver, "setup_times": times, **surf.info()}
        if hard:
            R, tol, self.exact_controls = Rh, 0.0, True
            w_used = None
        else:
            w_used = _default_w(Kc, 0.999 * DEFAULT_TOLERANCE) if w is None else w
            w2 = w_used * w_used
            G = w2 * np.linalg.inv(Kc + w2 * np.eye(k))
            Err = np.eye(k) - G
            tol = float(np.abs(Err).sum(axis=1).max())
            R, self.exact_controls = Rh @ G, False
        R = surf.finish(R, V, controls)
        R[is_anchor & ~is_ctrl] = 0.0          # held vertices stay held (the principle does not cover them)
        super().__init__(V, F, controls, {"weights": weights, "slivers": slivers, "anchors": anchors_opt,
                                          **surf.options(),
                                          "w": w_used, "hard": bool(hard), "unit": unit},
                         R, info=info, control_tolerance=tol)
        self.region = _frozen_or_none(surf.hull)


def hard_response(L, free, controls, name="laplacian"):
    """(Rh (n, k) float64, Kc (k, k) float64, solver name or None, {step: seconds}): the
    hard-constraint response
    [I; -K_FF^-1 K_FC] of min |L U|^2 with the controls given and every vertex neither free nor
    a control held at rest (K = L^T L), and Kc = K_CC + K_CF X, the k x k Schur complement.

    L : (r, n) sparse (r >= n: extra rows such as sliver_rows').  free : (f,) int vertex ids
    solved for.  controls : (k,) int.
    Only L's columns of the free vertices and the controls are used: K_FF = L_F^T L_F and
    K_FC = L_F^T L_C, with L_F = L[:, free] (the held vertices are eliminated, never assembled).
    """
    n, k = L.shape[1], len(controls)
    times = {"factor_s": 0.0, "solve_s": 0.0}
    Rh = np.zeros((n, k))
    Rh[controls, np.arange(k)] = 1.0
    Lc = L.tocsc()
    L_C = Lc[:, controls]
    solver = None
    if len(free):
        L_F = Lc[:, free]
        K_FF = (L_F.T @ L_F).tocsc()
        K_FC = (L_F.T @ L_C).toarray()
        t0 = time.perf_counter()
        solve, solver = spd_solver(K_FF, name)
        times["factor_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        Rh[free] = -solve(K_FC)
        times["solve_s"] = time.perf_counter() - t0
    Kc = np.asarray(L_C.T @ (L @ Rh))  # (k, k) = (L^T L)[C] Rh: the Schur complement
    return Rh, Kc, solver, times


def spd_solver(A, name="laplacian"):
    """(solve, solver name) for a sparse symmetric positive definite A (CSC): solve(B) = A^-1 B.

    CHOLMOD (scikit-sparse) when it imports, else SuperLU with a symmetric ordering and no
    pivoting (3x faster than SuperLU's default on these systems, measured).
    """
    try:
        from sksparse.cholmod import CholmodError, cholesky
    except ImportError:
        cholesky = None
    if cholesky is not None:
        try:
            # AMD: CHOLMOD's default also tries METIS and keeps the sparser factor; on the faded
            # part of a 186k face it picked METIS, whose ordering alone cost more than it saved
            # (1.85 s against 1.01 s with AMD, measured)
            f = cholesky(A.tocsc(), ordering_method="amd")
        except CholmodError as exc:
            raise DeformError(f"{name}: the Laplacian system is singular for this mesh ({exc})") from None
        return f, "cholmod"
    from scipy.sparse.linalg import splu

    try:
        lu = splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    except RuntimeError as exc:
        raise DeformError(f"{name}: the Laplacian system is singular for this mesh ({exc})") from None
    return lu.solve, "superlu"


def _check_lips_open(name, V, F, controls, control_names=None):
    """Refuse uniform weights on lips that are joined (see the module docstring); nothing to
    check where the control names do not give a mouth (a plausible one: the inner lip corners
    closer than the controls' spread, the inner lips within half their distance of their middle)."""
    from .falloff import control_spread
    from .mouth import Mouth, mouth_controls

    ids = mouth_controls(controls, control_names)
    if ids is None:
        return
    cl, cr = V[ids["inner_lip_corner_l"]], V[ids["inner_lip_corner_r"]]
    a, mid = 0.5 * np.linalg.norm(cl - cr), 0.5 * (cl + cr)
    lips = V[[ids["inner_upper_lip"], ids["inner_lower_lip"]]]
    if not 0 < 2 * a < control_spread(V, controls) or np.linalg.norm(lips - mid, axis=1).max() > a:
        return
    bridges = int(Mouth(V, F, ids).cut_triangles(F).sum())
    if bridges:
        raise DeformError(f"{name}: weights='uniform' on lips that are joined ({bridges} triangles bridge them) "
                          "holds the lower lip to the upper one, and lip triangles turn over as the jaw opens "
                          "(worse than the nearest-control baseline on MediaPipe's face, measured); use "
                          "mouth='auto' to cut the lips apart, or weights='convex'")


def _check_boundary_far(name, V, F, controls, rim):
    """Refuse anchors='boundary' where the open rim runs close to the controls (open eyes, an
    open mouth, a tight mask's edge: rims that move with the face)."""
    from scipy.spatial import cKDTree

    from .falloff import control_spread

    rim = np.setdiff1d(rim, controls)
    if not len(rim):
        return
    d, j = cKDTree(V[controls]).query(V[rim])
    reach = RIM_REACH * control_spread(V, controls)
    if d.min() < reach:
        i = int(np.argmin(d))
        raise DeformError(f"{name}: anchors='boundary' would hold the mesh's open rim at rest where it runs "
                          f"{d[i]:.3g} mesh units from control {int(j[i])} (open eyes or mouth, or a tight "
                          f"mask's edge: they move with the face; worse than the nearest-control baseline, "
                          f"measured); use falloff='auto'")


def _anchors(name, anchors, F, n):
    """(a,) int64 anchored vertex ids and the option's resolved value."""
    if isinstance(anchors, str):
        check_choice(name, "anchors", anchors, ("none", "boundary"))
        ids = boundary_vertices(F, n) if anchors == "boundary" else np.zeros(0, np.int64)
        return ids, anchors
    a = np.asarray(anchors)
    if a.ndim != 1 or (a.size and not np.issubdtype(a.dtype, np.integer)):
        raise DeformError(f"{name}: anchors must be 'none', 'boundary' or a 1-D array of vertex ids")
    a = a.astype(np.int64)
    bad = a[(a < 0) | (a >= n)]
    if len(bad):
        raise DeformError(f"{name}: anchor vertex id {int(bad[0])} out of range [0, {n})")
    return np.unique(a), f"{len(np.unique(a))} vertices"
