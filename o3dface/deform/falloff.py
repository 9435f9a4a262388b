"""Fall-off with no guessing: inside the controls' region the field is whole, outside it fades.

The principle (docs/methods.md, "Exact inside the controls"): where the controls are, the
deformation reproduces their motion; only outside the region they cover does it fade to rest.

The controls' region (`control_hull`) is their geodesic hull, taken in each vertex's tangent
plane (the exponential map's first-order picture): a vertex is inside when the controls around
it (the HULL_NEIGHBOURS nearest, those seen within HULL_ELEVATION of its tangent plane), projected
onto its tangent plane, surround it, i.e. leave no angular gap wider than a half turn (it lies in
their projections' convex hull), and joined to a control through such vertices. Vertices of
mesh pieces without a control are never inside.

The distance that matters outside is along the surface (the back of the head is near the face
through the skull, far along the skin), so it is measured by Dijkstra on the mesh's edge graph
from the region (one multi-source pass; the graph path over-estimates the geodesic by a few per
cent on a triangle mesh, which a fade width does not notice), on the mouth-cut surface when
there is a cut (`o3dface.deform.mouth`). The scale is the face's own: the controls' spread

    s = sqrt(mean_k |x_k - mean(x)|^2)        (mesh units; ~45 mm on an adult face)

and the fade runs from full motion at the region's edge (d = 0: at the outermost controls) to
rest at d >= d1 = `falloff` * s (a C1 smoothstep), `falloff` = AUTO_FALLOFF by default
("auto"). So a full head, a bust and a tight mask with the same controls fade alike, in any unit.
"""

from __future__ import annotations

import numpy as np

from ..mesh.core import vertex_normals      # re-exported: the hull test's normals
from ..mesh.graph import surface_distance   # re-exported: the fall-off's distance along the surface
from ._checks import DeformError

__all__ = ["control_spread", "surface_distance", "fade_weights", "resolve_falloff", "control_hull",
           "vertex_normals", "AUTO_FALLOFF", "INNER"]

AUTO_FALLOFF = 0.8   # d1 in units of the controls' spread, from the region's edge (docs/methods.md)
INNER = 0.0          # the fade starts at the controls' region's edge (kept for callers: d0 = INNER * d1)
HULL_NEIGHBOURS = 40  # controls looked at per vertex for the hull test (all of the 38; the nearest 40 of more)
HULL_REACH = 6        # candidates: within the largest distance of a control to its 6th nearest
HULL_ELEVATION = 0.8  # ... only those with |(c - v) . n| <= this x |c - v| (within ~53 deg of the tangent plane)
HULL_SAMPLES = 8000   # above this many candidates, test an even subset of them (a big mesh)
HULL_GAP = np.pi * (1 + 1e-6)   # inside: the largest angular gap between them is at most a half turn
_HULL_BLOCK = 16384


def control_spread(V, controls):
    """RMS distance of the control vertices from their centroid (mesh units).

    V : (n, 3) float64.  controls : (k,) int.
    """
    C = np.asarray(V, np.float64)[np.asarray(controls)]
    return float(np.sqrt(((C - C.mean(axis=0)) ** 2).sum(axis=1).mean()))


def control_hull(V, F, controls, neighbours=HULL_NEIGHBOURS):
    """(n,) bool: the vertices inside the controls' surface region (see the module docstring).

    V : (n, 3) float64.  F : (m, 3) int64.  controls : (k,) int.  The controls are inside.
    """
    from scipy.sparse.csgraph import connected_components
    import scipy.sparse as sp

    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    controls = np.asarray(controls, np.int64)
    n = len(V)
    C = V[controls]
    N = vertex_normals(V, F)
    from scipy.spatial import cKDTree

    m = min(len(C), int(neighbours))
    inside = np.zeros(n, bool)
    tree = cKDTree(C)
    # only vertices that a gap between controls can hold: no farther from the nearest control
    # than any control is from its HULL_REACH-th nearest (a bound, not a tuning: it only saves time)
    j = min(len(C) - 1, HULL_REACH)
    reach = float(tree.query(C, j + 1)[0][:, j].max()) if j > 0 else 0.0
    todo = np.flatnonzero(np.abs(N).sum(axis=1) > 0)   # (pieces without a control drop out below)
    todo = todo[tree.query(V[todo])[0] <= reach]
    rest = None
    if len(todo) > HULL_SAMPLES:
        # a big mesh: test an even subset, the others take their nearest tested vertex's answer
        # (the region's edge moves by at most that spacing; exactness inside does not depend on it)
        step = int(np.ceil(len(todo) / HULL_SAMPLES))
        rest, todo = todo, todo[::step]
    near = tree.query(V[todo], m)[1].reshape(len(todo), m)
    for s in range(0, len(todo), _HULL_BLOCK):
        ids = todo[s:s + _HULL_BLOCK]
        nb = near[s:s + _HULL_BLOCK]
        Px, Py, Pz = (C[nb, j] - V[ids, j, None] for j in range(3))     # (b, m) each
        nv = N[ids]
        h = Px * nv[:, :1] + Py * nv[:, 1:2] + Pz * nv[:, 2:]
        r = np.sqrt(Px * Px + Py * Py + Pz * Pz)
        e1 = np.cross(nv, np.where(np.abs(nv[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 = np.cross(nv, e1)
        # the tangential part's coordinates (the normal part is orthogonal to e1, e2)
        ang = np.arctan2(Px * e2[:, :1] + Py * e2[:, 1:2] + Pz * e2[:, 2:],
                         Px * e1[:, :1] + Py * e1[:, 1:2] + Pz * e1[:, 2:])
        seen = (np.abs(h) <= HULL_ELEVATION * r) & (r > 0)
        ang = np.sort(np.where(seen, ang, np.inf), axis=1)
        cnt = seen.sum(axis=1)
        first = ang[:, 0]
        last = np.take_along_axis(ang, np.maximum(cnt - 1, 0)[:, None], axis=1)[:, 0]
        gaps = np.diff(np.where(np.isfinite(ang), ang, np.nan), axis=1)
        inner = np.nanmax(np.where(np.isnan(gaps), -np.inf, gaps), axis=1) if m > 1 else np.full(len(ids), -np.inf)
        with np.errstate(invalid="ignore"):
            wrap = first + 2 * np.pi - last
        inside[ids] = (cnt >= 3) & (np.maximum(inner, wrap) <= HULL_GAP)
    if rest is not None:
        inside[rest] = inside[todo][cKDTree(V[todo]).query(V[rest])[1]]
    inside[controls] = True
    # the region is one piece with the controls: drop islands (an ear's fold, a mouth bag) that
    # the tangent-plane test lets in without a path through the region to a control
    inner = F[inside[F].all(axis=1)]
    G = sp.coo_matrix((np.ones(inner.size), (inner.ravel(), inner[:, [1, 2, 0]].ravel())), shape=(n, n))
    _, piece = connected_components(G, directed=False)
    return inside & np.isin(piece, piece[controls])


def fade_weights(d, d1):
    """(n,) float64 in [0, 1]: 1 for d <= INNER d1 (d = 0: inside the controls' region), C1
    smoothstep down to 0 at d >= d1."""
    d0 = INNER * d1
    t = np.clip((np.asarray(d, np.float64) - d0) / (d1 - d0), 0.0, 1.0)
    t = np.where(np.isfinite(d), t, 1.0)
    return 1.0 - t * t * (3.0 - 2.0 * t)


def resolve_falloff(name, value):
    """None (no fall-off) or the fade end d1 in units of the controls' spread."""
    if value is None or value == "none":
        return None
    if value == "auto":
        return AUTO_FALLOFF
    if isinstance(value, str) or isinstance(value, bool):
        raise DeformError(f"{name}: falloff must be 'auto', 'none' or a positive number "
                          f"(fade end in units of the controls' spread), got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not np.isfinite(v) or v <= 0:
        raise DeformError(f"{name}: falloff must be 'auto', 'none' or a positive number "
                          f"(fade end in units of the controls' spread), got {value!r}")
    return v


def falloff_distances(V, F, controls, falloff, hull=None):
    """(d (n,) surface distance from the controls' region, d1) for a resolved `falloff` factor.

    d is 0 inside the region (`control_hull`, or `hull` (n,) bool when given). Dijkstra stops
    at the fade end: d is exact up to d1 and inf beyond (where every fade weight is 0 anyway); a
    shortest path's prefixes are shorter than it, so the limit does not change any distance it
    keeps."""
    d1 = falloff * control_spread(V, controls)
    if hull is None:
        hull = control_hull(V, F, controls)
    return surface_distance(V, F, np.flatnonzero(hull), limit=d1 * (1.0 + 1e-9)), d1


def affine_precise(R, V, F, controls, fade, block=_HULL_BLOCK):
    """(n, k) float64: the response R made exact for affine motions inside the controls'
    region, then faded: fade * (R + fade * (X P - R X_C P)), per mesh piece.

    R : (n, k) float64 any linear response with R[controls] ~ I.  V : (n, 3) float64.
    F : (m, 3) int64.  controls : (k,) int.  fade : (n,) float64 in [0, 1], 1 inside the region.
    X = [1, (V - centroid) / spread] (n, 4) and P = pinv(X_C) (4, k), over the controls of the
    vertex's own mesh piece: X P D is the least-squares affine fit of their displacements D,
    evaluated everywhere. Inside the region (fade 1) an affine D gives X P D exactly (the
    correction replaces R's own error on the fit); outside, the correction fades faster than
    the field, so far from the controls R's own continuation remains. A response that already
    reproduces affine motions (rbf with affine=True) is unchanged up to rounding, and one that
    reproduces translations keeps doing so everywhere. Works in place on R, block by block.
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    controls = np.asarray(controls, np.int64)
    n = len(V)
    A = sp.coo_matrix((np.ones(F.size), (F.ravel(), F[:, [1, 2, 0]].ravel())), shape=(n, n))
    _, comp = connected_components(A, directed=False)
    s = max(control_spread(V, controls), 1e-300)
    for piece in np.unique(comp[controls]):
        cols = np.flatnonzero(comp[controls] == piece)
        rows = np.flatnonzero((comp == piece) & (fade > 0))
        C = V[controls[cols]]
        c0 = C.mean(axis=0)
        XC = np.hstack([np.ones((len(C), 1)), (C - c0) / s])
        P = np.linalg.pinv(XC)                          # (4, kp)
        for a in range(0, len(rows), block):
            r = rows[a:a + block]
            f = fade[r, None]
            X = np.hstack([np.ones((len(r), 1)), (V[r] - c0) / s])
            Rb = R[r]
            Rb[:, cols] += f * (X @ P - (Rb[:, cols] @ XC) @ P)
            R[r] = Rb * f
    R[fade <= 0] = 0.0
    return R
