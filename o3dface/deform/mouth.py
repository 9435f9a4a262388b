"""The mouth cut: lips separate, whether the mesh's lips are open, touching or stitched shut.

Found from the correspondences: the inner lip corners and the inner upper / lower lip
controls (`o3dface.controls` names inner_lip_corner_l/r, inner_upper_lip, inner_lower_lip;
outer_upper_lip, outer_lower_lip and the cupid's bows as more seeds where known).

Which lip a vertex is on is decided on the surface, not in a projection (on ICT's faces the
upper lip overhangs the lower one: the two lips overlap in any front view): near the mouth
(within REACH x a of its centre, a = half the inner corner distance, and between the corners),
a vertex is on the upper lip when it is nearer, along the mesh's edges, to the upper-lip
controls than to the lower-lip ones, and the reverse. On an open mouth (a slit or a hole) the
competition's border is the opening itself, as paths cannot cross it; on lips that touch or
are stitched shut it falls on the short bridge between them. Then

  - `cut_triangles`: the triangles with a vertex on each lip (the bridges): the Laplacian is
    assembled without them, and surface distances are measured without them;
  - `cut_distances`: Euclidean distances for RBF, except between a point on one lip and a
    point on the other, where the path goes round the nearer lip corner (the cut surface's
    geodesic, roughly), blended back to Euclidean towards the corners and the edge of the lips
    so that the distances, and the deformation, stay continuous there.

On a mesh whose mouth is already open the Laplacian does not change; RBF does (its distances
crossed the gap). Lips welded into shared vertices are not split: the border runs through
vertices, which stay on both lips.
"""

from __future__ import annotations

import numpy as np

from ._checks import DeformError

__all__ = ["MOUTH_NAMES", "Mouth", "mouth_controls", "resolve_mouth"]

MOUTH_NAMES = ("inner_lip_corner_l", "inner_lip_corner_r", "inner_upper_lip", "inner_lower_lip")
SEED_NAMES = ("outer_upper_lip", "outer_lower_lip", "cupid_bow_l", "cupid_bow_r")
REACH = 1.0        # lips: within REACH x the inner half-width of the mouth's centre
INNER = 0.5        # the cut is whole within INNER of that reach and of the corners, fading beyond


def control_names_for(k, control_names=None):
    """Names of k controls: `control_names` as given, the mpeg4-38 preset names when k == 38,
    or for k == 468 MediaPipe's vertex order (control i = source vertex i; preset names at the
    preset's vertices, None elsewhere). None when nothing is known."""
    from ..controls import preset

    if control_names is not None:
        names = [None if n is None else str(n) for n in control_names]
        if len(names) != k:
            raise DeformError(f"control_names has {len(names)} names for {k} controls")
        return names
    if k == 38:
        return [p.name for p in preset()]
    if k == 468:
        names = [None] * 468
        for p in preset():
            names[p.source_vertex] = p.name
        return names
    return None


def mouth_controls(controls, control_names=None):
    """{name: vertex id} for the four MOUTH_NAMES, or None when the names do not give them.

    controls : (k,) int control vertex ids.  control_names : k names (or None, see
    `control_names_for`).
    """
    names = control_names_for(len(controls), control_names)
    if names is None:
        return None
    at = {n: int(c) for n, c in zip(names, np.asarray(controls)) if n is not None}
    if not all(n in at for n in MOUTH_NAMES):
        return None
    return {n: at[n] for n in MOUTH_NAMES + SEED_NAMES if n in at}


class Mouth:
    """The two lips of a rest mesh (see the module docstring).

    V : (n, 3) float64 rest vertices.  F : (m, 3) int64 triangles.  ids : {name: vertex id}
    with MOUTH_NAMES (and any of SEED_NAMES).
    Attributes: sides (n,) float64 > 0 upper lip, < 0 lower lip, 0 neither (|sides| <= 1: how
    much of the cut the vertex sees, see lip_sides); corners (2, 3) inner lip corners (right,
    left); a, half their distance.
    """

    def __init__(self, V, F, ids):
        V = np.asarray(V, np.float64)
        F = np.asarray(F, np.int64)
        self.ids = dict(ids)
        cl, cr = V[ids["inner_lip_corner_l"]], V[ids["inner_lip_corner_r"]]
        self.corners = np.stack([cr, cl])
        self.a = 0.5 * float(np.linalg.norm(cl - cr))
        if self.a <= 0:
            raise DeformError("mouth: the two inner lip corners are at the same position")
        self.sides = lip_sides(V, F, self.ids, self.a)

    def scaled(self, unit):
        """The same mouth with positions times `unit` (sides are unchanged)."""
        m = object.__new__(Mouth)
        m.ids, m.sides, m.corners, m.a = self.ids, self.sides, self.corners * unit, self.a * unit
        return m

    def cut_triangles(self, F):
        """(m,) bool: triangles of F with a vertex on each lip (removed for the deformation)."""
        sf = self.sides[np.asarray(F, np.int64)]
        return (sf > 0).any(axis=1) & (sf < 0).any(axis=1)

    def cut_distances(self, A, B, sa, sb):
        """(a, b) float64 distances between A (a, 3) and B (b, 3) whose lip sides are sa (a,),
        sb (b,): |x - y|, or round the nearer lip corner between points on opposite lips."""
        from scipy.spatial.distance import cdist

        A = np.asarray(A, np.float64)
        B = np.asarray(B, np.float64)
        D = cdist(A, B)
        sa, sb = np.asarray(sa, np.float64), np.asarray(sb, np.float64)
        rows, cols = np.nonzero(sa[:, None] * sb[None, :] < 0)
        if len(rows):
            c0, c1 = self.corners
            around = np.minimum(np.linalg.norm(A[rows] - c0, axis=1) + np.linalg.norm(B[cols] - c0, axis=1),
                                np.linalg.norm(A[rows] - c1, axis=1) + np.linalg.norm(B[cols] - c1, axis=1))
            d = D[rows, cols]
            D[rows, cols] = d + np.abs(sa[rows] * sb[cols]) * np.maximum(around - d, 0.0)
        return D


def lip_sides(V, F, ids, a):
    """(n,) float64: > 0 upper lip, < 0 lower lip, 0 elsewhere (see the module docstring); the
    magnitude, 1 in the middle of the lips, falls smoothly to 0 towards the corners and the
    edge of the lips' neighbourhood (how much of the cut the vertex sees)."""
    from .falloff import surface_distance

    up = [ids[n] for n in ("inner_upper_lip", "outer_upper_lip", "cupid_bow_l", "cupid_bow_r") if n in ids]
    lo = [ids[n] for n in ("inner_lower_lip", "outer_lower_lip") if n in ids]
    cl, cr = V[ids["inner_lip_corner_l"]], V[ids["inner_lip_corner_r"]]
    centre = 0.5 * (V[ids["inner_upper_lip"]] + V[ids["inner_lower_lip"]])
    axis = (cl - cr) / (2 * a)
    mid = 0.5 * (cl + cr)
    near = (np.linalg.norm(V - centre, axis=1) < REACH * a) & (np.abs((V - mid) @ axis) < a)
    limit = 2 * REACH * a
    du = surface_distance(V, F, up, limit=limit)
    dl = surface_distance(V, F, lo, limit=limit)
    # how much of the cut a vertex sees: 1 in the middle of the lips, 0 towards the corners and
    # the edge of the neighbourhood (C1), so the cut distances change continuously there
    r = np.maximum(np.abs((V - mid) @ axis) / a, np.linalg.norm(V - centre, axis=1) / (REACH * a))
    t = np.clip((r - INNER) / (1.0 - INNER), 0.0, 1.0)
    beta = 1.0 - t * t * (3.0 - 2.0 * t)
    s = np.zeros(len(V))
    s[near & (du < dl)] = 1.0
    s[near & (dl < du)] = -1.0
    return s * beta


def resolve_mouth(name, V, F, controls, mouth, control_names=None):
    """A Mouth, or None (no cut), from the `mouth` option.

    mouth : 'none' / None (no cut), 'auto' (from the control names: the mpeg4-38 order by
    default, see `control_names_for`; no cut when they do not name the four lip controls), or
    {name: vertex id} for MOUTH_NAMES.
    """
    if mouth is None or (isinstance(mouth, str) and mouth == "none"):
        return None
    if isinstance(mouth, str):
        if mouth != "auto":
            raise DeformError(f"{name}: mouth must be 'auto', 'none' or {{name: vertex id}} for "
                              f"{', '.join(MOUTH_NAMES)}, got {mouth!r}")
        ids = mouth_controls(controls, control_names)
        return None if ids is None else Mouth(V, F, ids)
    if isinstance(mouth, Mouth):
        return mouth
    if not isinstance(mouth, dict) or any(n not in mouth for n in MOUTH_NAMES):
        raise DeformError(f"{name}: mouth must be 'auto', 'none' or {{name: vertex id}} for "
                          f"{', '.join(MOUTH_NAMES)}, got {mouth!r}")
    n = len(V)
    ids = {}
    for key in MOUTH_NAMES:
        try:
            i = int(mouth[key])
        except (TypeError, ValueError):
            raise DeformError(f"{name}: mouth[{key!r}] must be a vertex id, got {mouth[key]!r}") from None
        if not 0 <= i < n:
            raise DeformError(f"{name}: mouth[{key!r}] vertex id {i} out of range [0, {n})")
        ids[key] = i
    for key in SEED_NAMES:
        if key in mouth:
            ids[key] = int(mouth[key])
    return Mouth(V, F, ids)
