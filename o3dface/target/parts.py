"""Which part of a target is the face, which parts follow it and which stay still.

The head part (the face) is deformed by the controls; every other part moves by a rule of
`o3dface.deform.parts` (head: rigid with the head, jaw: rigid with the jaw, surface: bound to the
skin), chosen by `default_part_rule` (its name, else its geometry) unless given per part.

    rules = part_rules(scene)                              # {part name: 'head' | 'jaw' | 'surface'}
    followers = part_followers(scene, (ids, names))         # {part index: PartFollower} that move
    moving = part_frames(scene, head_chunks, followers)     # {part index: callable of (c, p, 3) chunks}
    scene2 = with_face(scene, "head_and_neck")              # the same parts, another face

Thread role: any thread; the `cache` dict of `part_followers` belongs to one caller (the app's
builder thread).
"""

from __future__ import annotations

import copy

import numpy as np

__all__ = ["part_rules", "part_followers", "part_frames", "with_face"]


def with_face(scene, part):
    """A shallow copy of `scene` whose head (face) is the part named `part` (MeshError if none)."""
    names = [p.name for p in scene.parts]
    scene.part(part)                                # MeshError naming the parts
    out = copy.copy(scene)
    out.head_index = names.index(part)
    out.how = {**scene.how, "head": "chosen"}
    return out


def part_rules(scene, rules=None):
    """{part name: 'head' | 'jaw' | 'surface'} for every part but the face: `rules` where given,
    else `o3dface.deform.parts.default_part_rule`."""
    from ..deform.parts import default_part_rule

    rules = dict(rules or {})
    H = scene.head
    return {p.name: rules.get(p.name) or default_part_rule(p.name, p.V, H.V, H.F)
            for i, p in enumerate(scene.parts) if i != scene.head_index}


def part_followers(scene, controls, rules=None, cache=None, skip_errors=False):
    """{part index: o3dface.deform.parts.PartFollower} for every non-head part that moves.

    controls : (ids (38,) int head vertex ids, names (38,) str) of the 38 named controls (the
    jaw rule fits the chin and jaw ones).  rules : {part name: 'head' | 'jaw' | 'surface'}
    overrides; the rest by `default_part_rule` (name, else geometry). A part rigid with the head
    stays at rest in head space, so it gets no follower (and no morph targets).
    cache : a dict kept between calls on one scene (the app): each part's rule and follower are
    reused, the jaw's only while the picks are the same.  skip_errors : a part whose rule cannot
    be set up (PartError) stays at rest instead of raising.
    """
    from ..deform.parts import PartError, PartFollower, default_part_rule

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
            rule = cache[("rule", i)] = default_part_rule(p.name, p.V, H.V, H.F)
        if rule == "head":
            continue
        key = (rule, tuple(int(x) for x in ids) if rule == "jaw" else None)
        held = cache.get(("follower", i))
        if held is None or held[0] != key:
            try:
                held = (key, PartFollower(rule, p.V, H.V, H.F, np.asarray(ids), list(names)))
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
