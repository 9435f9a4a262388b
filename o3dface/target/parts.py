"""Which part of a target is the face, which parts follow it and which stay still.

The head part (the face) is deformed by the controls; every other part moves by a rule of
`o3dface.deform.parts` (head: rigid with the head, jaw: rigid with the jaw, surface: bound to the
skin), chosen by `default_part_rule` (its name, else its geometry) unless given per part, plus
one rule of this module:

  teeth    one mesh holding both rows (named teeth / tooth / gums, neither upper nor lower):
           its pieces (connected components) below the lip line (the inner lip and mouth
           corner controls' height) follow the jaw, the others stay with the head

    rules = part_rules(scene)                              # {part name: 'head' | 'jaw' | 'surface'}
    followers = part_followers(scene, (ids, names))         # {part index: PartFollower} that move
    moving = part_frames(scene, head_chunks, followers)     # {part index: callable of (c, p, 3) chunks}
    scene2 = with_face(scene, "head_and_neck")              # the same parts, another face

Thread role: any thread; the `cache` dict of `part_followers` belongs to one caller (the app's
builder thread).
"""

from __future__ import annotations

import copy
import re

import numpy as np

__all__ = ["part_rules", "part_followers", "part_frames", "with_face", "TeethFollower", "lower_pieces"]

_BOTH_ROWS = re.compile(r"teeth|tooth|dent|gum", re.IGNORECASE)
_ONE_ROW = re.compile(r"upper|lower|top|bottom|\bbot\b|mandib|maxill", re.IGNORECASE)
LIP_LINE = ("inner_upper_lip", "inner_lower_lip", "inner_lip_corner_l", "inner_lip_corner_r", "mouth_corner_l",
            "mouth_corner_r")


def with_face(scene, part):
    """A shallow copy of `scene` whose head (face) is the part named `part` (MeshError if none)."""
    names = [p.name for p in scene.parts]
    scene.part(part)                                # MeshError naming the parts
    out = copy.copy(scene)
    out.head_index = names.index(part)
    out.how = {**scene.how, "head": "chosen"}
    return out


def part_rules(scene, rules=None):
    """{part name: 'head' | 'jaw' | 'surface' | 'teeth'} for every part but the face: `rules`
    where given, else `o3dface.deform.parts.default_part_rule`, with both rows of teeth in one
    part (named teeth, tooth or gums, neither upper nor lower) split: 'teeth'."""
    rules = dict(rules or {})
    H = scene.head
    return {p.name: rules.get(p.name) or _default_rule(p, H)
            for i, p in enumerate(scene.parts) if i != scene.head_index}


def _default_rule(p, H):
    from ..deform.parts import default_part_rule

    rule = default_part_rule(p.name, p.V, H.V, H.F)
    if rule == "head" and _BOTH_ROWS.search(p.name) and not _ONE_ROW.search(p.name):
        return "teeth"
    return rule


def lower_pieces(V_part, F_part, up, lip_height):
    """(q,) int64 vertex ids of the part's connected pieces whose centroid lies below
    `lip_height` along `up` (3,); lip_height None: below the largest gap between the pieces'
    heights (two rows with nothing between). Empty where none is below."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    V = np.asarray(V_part, np.float64)
    F = np.asarray(F_part, np.int64)
    n = len(V)
    A = coo_matrix((np.ones(F.size), (F.ravel(), F[:, [1, 2, 0]].ravel())), shape=(n, n))
    k, label = connected_components(A, directed=False)
    h = V @ np.asarray(up, np.float64)
    centre = np.bincount(label, weights=h, minlength=k) / np.maximum(np.bincount(label, minlength=k), 1)
    if lip_height is None:
        if k < 2:
            return np.zeros(0, np.int64)
        order = np.sort(centre)
        gap = int(np.argmax(np.diff(order)))
        lip_height = 0.5 * (order[gap] + order[gap + 1])
    return np.flatnonzero(centre[label] < lip_height).astype(np.int64)


class TeethFollower:
    """Both rows of teeth in one part: the lower pieces (vertex ids `lower`) move rigidly with
    the jaw (o3dface.deform.parts' jaw rule), the rest stays with the head.
    __call__(head_V_new (n, 3)) -> (p, 3) float64. Immutable once built; any thread."""

    rule = "teeth"

    def __init__(self, V_part, lower, head_V, head_F, control_ids, control_names):
        from ..deform.parts import PartFollower

        self.rest = np.asarray(V_part, np.float64)
        self.rest.setflags(write=False)
        self.lower = np.asarray(lower, np.int64)
        self._jaw = PartFollower("jaw", self.rest[self.lower], head_V, head_F, control_ids, control_names)

    def __call__(self, head_V_new):
        out = self.rest.copy()
        out[self.lower] = self._jaw(head_V_new)
        return out

    def __repr__(self):
        return f"<TeethFollower p={len(self.rest)}, {len(self.lower)} with the jaw>"


def _lip_height(scene, ids, names, up):
    H = scene.head.V
    at = [int(i) for i, nm in zip(ids, names) if nm in LIP_LINE and 0 <= int(i) < len(H)]
    return float(np.mean(H[at] @ up)) if at else None


def part_followers(scene, controls, rules=None, cache=None, skip_errors=False):
    """{part index: o3dface.deform.parts.PartFollower} for every non-head part that moves.

    controls : (ids (38,) int head vertex ids, names (38,) str) of the 38 named controls (the
    jaw rule fits the chin and jaw ones).  rules : {part name: 'head' | 'jaw' | 'surface' |
    'teeth'} overrides; the rest by `part_rules`' defaults (name, else geometry). A part rigid with the head
    stays at rest in head space, so it gets no follower (and no morph targets).
    cache : a dict kept between calls on one scene (the app): each part's rule and follower are
    reused, the jaw's only while the picks are the same.  skip_errors : a part whose rule cannot
    be set up (PartError) stays at rest instead of raising.
    """
    from ..deform.parts import PartError, PartFollower
    from ..mesh import axis_vector

    ids, names = controls
    H = scene.head
    rules = dict(rules or {})
    cache = {} if cache is None else cache
    out = {}
    for i, p in enumerate(scene.parts):
        if i == scene.head_index:
            continue
        rule = rules.get(p.name) or cache.get(("rule", i))
        if rule is None:
            rule = cache[("rule", i)] = _default_rule(p, H)
        if rule == "head":
            continue
        key = (rule, tuple(int(x) for x in ids) if rule in ("jaw", "teeth") else None)
        held = cache.get(("follower", i))
        if held is None or held[0] != key:
            try:
                if rule == "teeth":
                    up = axis_vector(scene.up)
                    lower = lower_pieces(p.V, p.F, up, _lip_height(scene, ids, names, up))
                    f = TeethFollower(p.V, lower, H.V, H.F, np.asarray(ids), list(names)) if len(lower) else None
                else:
                    f = PartFollower(rule, p.V, H.V, H.F, np.asarray(ids), list(names))
                held = (key, f)
            except PartError:
                if not skip_errors:
                    raise
                held = (key, None)
            cache[("follower", i)] = held
        if held[1] is not None:
            out[i] = held[1]
    return out


def part_frames(scene, head, followers=None):
    """{part index: callable of (c, p, 3) chunks} for the head and every part that moves with
    it (`followers` from `part_followers`; None: the other parts stay at rest)."""
    moving = {scene.head_index: head}
    for i, f in (followers or {}).items():
        def frames(f=f):
            for c in head():
                yield np.stack([f(H) for H in c])
        moving[i] = frames
    return moving
