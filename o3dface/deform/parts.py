"""The other parts of a target (eyes, teeth, tongue, lashes, brows, hair...) follow the head.

The head part is deformed by the controls (o3dface.deform); every other part moves by a rule:

  head     rigid with the head: unchanged in head space (eyes, upper teeth, hair, hats)
  jaw      rigid with the jaw: the rigid motion (Kabsch) that best carries the chin and jaw
           controls (JAW_NAMES) from rest to their deformed positions (lower teeth, tongue)
  surface  bound to the face: each vertex keeps its offset from its nearest point on the rest
           head, in that triangle's own frame, so it slides and turns with the skin (lashes,
           brows, beards, stubble)

`default_part_rule` picks one from the part's name, else from its geometry (a part that lies
on the head surface is bound to it, anything else is rigid with the head); every rule can be
overridden per part. `PartFollower` precomputes everything, so a frame is a gather and a small
product:

    f = PartFollower(rule, V_part, head_V, head_F, control_ids, control_names)
    V_part_new = f(head_V_new)      # (p, 3), same frame and units as head_V

Thread role: build on any thread; a built follower is immutable and may be called from several.
"""

from __future__ import annotations

import re

import numpy as np

from ._checks import DeformError

__all__ = ["RULES", "JAW_NAMES", "default_part_rule", "PartFollower", "PartError"]

RULES = ("head", "jaw", "surface")
JAW_NAMES = ("chin_bottom", "chin_boss", "chin_l", "chin_r", "jaw_l", "jaw_r")
SURFACE_REACH = 0.02    # geometry default: within this fraction of the head's size of its surface

_SURFACE = re.compile(r"lash|brow|beard|moustache|mustache|stubble|goatee|sideburn|eyelid|freckle|tattoo|makeup")
_JAW = re.compile(r"tongue|jaw|mandible|chin")
_LOWER = re.compile(r"lower|bottom|bot\b|mandib")
_TEETH = re.compile(r"teeth|tooth|gum|dent")
_HEAD = re.compile(r"eye|cornea|iris|pupil|sclera|lacrimal|tear|hair|scalp|hat|helmet|cap\b|glasses|ear|teeth|tooth|gum")


class PartError(DeformError):
    """A part cannot follow the head by the rule asked for; the message says why."""


def default_part_rule(name, V_part, head_V, head_F):
    """'head', 'jaw' or 'surface' for a part named `name` (see the module docstring).

    name : str.  V_part : (p, 3) float part vertices.  head_V : (n, 3) float, head_F : (m, 3)
    int, the head part (same frame and units).
    By name (case-insensitive): lashes, brows, beards, eyelids -> surface; tongue, jaw, and
    lower teeth / gums -> jaw; eyes, hair, upper (or unqualified) teeth -> head. Otherwise by
    geometry: surface when the part's vertices lie within SURFACE_REACH x the head's size of
    its surface (median), else head.
    """
    key = str(name).lower().replace("-", "_").replace(" ", "_")
    if _SURFACE.search(key):
        return "surface"
    if _JAW.search(key) or (_TEETH.search(key) and _LOWER.search(key)):
        return "jaw"
    if _HEAD.search(key):
        return "head"
    V_part = _points(V_part, "V_part")
    head_V = _points(head_V, "head_V")
    size = float(np.ptp(head_V, axis=0).max())
    _, _, d = _closest(head_V, np.asarray(head_F, np.int64), V_part)
    return "surface" if float(np.median(d)) <= SURFACE_REACH * size else "head"


class PartFollower:
    """Moves one part with the deformed head by a rule (see the module docstring).

    rule : 'head' | 'jaw' | 'surface'.  V_part : (p, 3) float rest part vertices.
    head_V : (n, 3) float rest head vertices, head_F : (m, 3) int.  control_ids : (k,) int the
    head's control vertex ids, control_names : k names (None: the mpeg4-38 order for k = 38,
    MediaPipe's vertex order for k = 468), needed by 'jaw'.
    __call__(head_V_new (n, 3)) -> (p, 3) float64 new part vertices.
    """

    def __init__(self, rule, V_part, head_V, head_F, control_ids=None, control_names=None):
        if rule not in RULES:
            raise PartError(f"unknown part rule {rule!r}; known: {', '.join(map(repr, RULES))}")
        self.rule = rule
        self.rest = _points(V_part, "V_part")
        self.rest.setflags(write=False)
        head_V = _points(head_V, "head_V")
        self.n = len(head_V)
        head_F = np.asarray(head_F, np.int64)
        if rule == "jaw":
            self._jaw_ids = _jaw_ids(control_ids, control_names, self.n)
            self._jaw_rest = head_V[self._jaw_ids]
            self._jaw_c = self._jaw_rest.mean(axis=0)
        elif rule == "surface":
            if head_F.ndim != 2 or head_F.shape[1] != 3 or len(head_F) == 0:
                raise PartError(f"head_F must have shape (m, 3) with m > 0, got {head_F.shape}")
            tri, bary, _ = _closest(head_V, head_F, self.rest)
            self._corners = head_F[tri]                       # (p, 3) head vertex ids
            self._bary = bary                                 # (p, 3)
            foot = np.einsum("pk,pkc->pc", bary, head_V[self._corners])
            frames = _frames(head_V[self._corners])           # (p, 3, 3) rows: axes
            self._local = np.einsum("pij,pj->pi", frames, self.rest - foot)   # offset in the frame

    def __call__(self, head_V_new):
        """(p, 3) float64 part vertices for the deformed head (n, 3), same frame as the rest."""
        H = np.asarray(head_V_new, np.float64)
        if H.shape != (self.n, 3):
            raise PartError(f"head vertices must have shape ({self.n}, 3), got {H.shape}")
        if self.rule == "head":
            return self.rest.copy()
        if self.rule == "jaw":
            R, t = _kabsch(self._jaw_rest, H[self._jaw_ids])
            return self.rest @ R.T + t
        P = H[self._corners]
        foot = np.einsum("pk,pkc->pc", self._bary, P)
        return foot + np.einsum("pji,pj->pi", _frames(P), self._local)

    def __repr__(self):
        return f"<PartFollower {self.rule!r} p={len(self.rest)}>"


def _points(V, what):
    V = np.asarray(V, np.float64)
    if V.ndim != 2 or V.shape[1] != 3 or len(V) == 0:
        raise PartError(f"{what} must have shape (p, 3) with p > 0, got {V.shape}")
    if not np.isfinite(V).all():
        raise PartError(f"{what} contains NaN or infinite values")
    return V.copy()


def _jaw_ids(control_ids, control_names, n):
    from .mouth import control_names_for

    if control_ids is None:
        raise PartError("rule 'jaw' needs the head's control vertex ids (control_ids)")
    ids = np.asarray(control_ids, np.int64)
    names = control_names_for(len(ids), control_names)
    at = {} if names is None else {nm: int(i) for nm, i in zip(names, ids) if nm is not None}
    have = [at[nm] for nm in JAW_NAMES if nm in at]
    if len(have) < 3:
        raise PartError(f"rule 'jaw' needs at least 3 of the chin and jaw controls ({', '.join(JAW_NAMES)}); "
                        f"found {len(have)} among the control names")
    have = np.array(have, np.int64)
    if have.min() < 0 or have.max() >= n:
        raise PartError(f"a jaw control vertex id is out of range [0, {n})")
    return have


def _kabsch(A, B):
    """Rotation R (3, 3) and translation t (3,) minimising |A R^T + t - B|."""
    ca, cb = A.mean(axis=0), B.mean(axis=0)
    U, _, Vt = np.linalg.svd((A - ca).T @ (B - cb))
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, cb - ca @ R.T


def _frames(P):
    """(p, 3, 3) orthonormal frames (rows: edge, in-plane normal, triangle normal) of the
    triangles P (p, 3 corners, 3)."""
    e = P[:, 1] - P[:, 0]
    nrm = np.cross(e, P[:, 2] - P[:, 0])
    e = e / np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-300)
    nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    return np.stack([e, np.cross(nrm, e), nrm], axis=1)


def _closest(V, F, P):
    """Closest point of each P (p, 3) on the mesh (V, F): (triangle ids (p,), barycentric
    (p, 3), distance (p,))."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(np.asarray(V, np.float32), np.asarray(F, np.uint32))
    ans = scene.compute_closest_points(np.asarray(P, np.float32))
    tri = ans["primitive_ids"].numpy().astype(np.int64)
    uv = ans["primitive_uvs"].numpy().astype(np.float64)
    bary = np.column_stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]])
    foot = np.einsum("pk,pkc->pc", bary, np.asarray(V, np.float64)[np.asarray(F)[tri]])
    return tri, bary, np.linalg.norm(np.asarray(P, np.float64) - foot, axis=1)
