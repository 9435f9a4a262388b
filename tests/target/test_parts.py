"""Which part is the face, which follow it and which stay still."""

from pathlib import Path

import numpy as np
import pytest

from o3dface.correspondence import load_correspondences
from o3dface.mesh import MeshError, load_scene
from o3dface.target import load_target, part_followers, part_frames, part_rules, with_face

ASSETS = Path(__file__).parents[1] / "assets"


def test_rules_of_the_character_parts():
    t = load_target(ASSETS / "ict_character.glb")
    rules = part_rules(t.scene)
    assert "face" not in rules and len(rules) == 16
    assert rules["gums_and_tongue"] == "jaw" and rules["eyelashes_left"] == "surface"
    assert rules["eyeball_left"] == "head" and rules["teeth"] == "teeth"      # both rows in one mesh
    assert part_rules(t.scene, {"eyeball_left": "surface"})["eyeball_left"] == "surface"


def test_followers_move_only_the_parts_that_follow():
    t = load_target(ASSETS / "ict_character.glb")
    c = load_correspondences(t.correspondences)
    f = part_followers(t.scene, (c.target_vertices, c.names))
    names = {t.scene.parts[i].name for i in f}
    assert names == {n for n, r in part_rules(t.scene).items() if r != "head"}
    H = t.V.copy()
    moving = part_frames(t.scene, lambda: iter([H[None]]), f)
    assert set(moving) == set(f) | {t.scene.head_index}
    i = next(iter(f))
    assert np.allclose(next(moving[i]())[0], t.scene.parts[i].V, atol=1e-9)   # rest head: rest part


def test_another_part_as_the_face_leaves_the_scene_alone():
    t = load_target(ASSETS / "ict_character.glb")
    s = with_face(t.scene, "mouth_socket")
    assert s.head.name == "mouth_socket" and s.how["head"] == "chosen" and t.scene.head.name == "face"
    with pytest.raises(MeshError, match="no part named 'nose'"):
        with_face(t.scene, "nose")


def test_the_lower_teeth_follow_the_jaw_and_the_upper_stay():
    """ICT's one teeth mesh: its 16 pieces below the lip line drop with the jaw, the 16 above do not."""
    from o3dface.deform.parts import JAW_NAMES

    t = load_target(ASSETS / "ict_character.glb")
    c = load_correspondences(t.correspondences)
    f = part_followers(t.scene, (c.target_vertices, c.names))
    i = t.parts.index("teeth")
    teeth = f[i]
    P = t.scene.parts[i]
    assert len(teeth.lower) < len(P.V) and (P.V[teeth.lower, 1].max() < P.V[:, 1].max())
    H = t.V.copy()
    jaw = [c.target_vertices[c.index(n)] for n in JAW_NAMES]
    H[jaw, 1] -= 0.01                                     # the jaw drops 10 mm (metres file)
    moved = teeth(H) - P.V
    upper = np.setdiff1d(np.arange(len(P.V)), teeth.lower)
    assert np.abs(moved[upper]).max() == 0.0
    assert np.allclose(moved[teeth.lower, 1], -0.01, atol=1e-6)


def test_part_followers_move_the_tongue_rigidly_with_the_jaw():
    scene = load_scene(ASSETS / "ict_character.glb")
    H = scene.head
    c = load_correspondences(ASSETS / "ict_character.correspondences.json", target=(H.V, H.F))
    followers = part_followers(scene, (c.target_vertices, c.names))
    names = {scene.parts[i].name: f for i, f in followers.items()}
    assert set(names) == {"gums_and_tongue", "teeth", "eyelashes_left", "eyelashes_right"}
    jaw = np.isin(np.arange(len(H.V)), c.target_vertices[[c.names.index(n) for n in
                                                            ("chin_bottom", "chin_boss", "chin_l", "chin_r", "jaw_l", "jaw_r")]])
    V1 = H.V.copy()
    V1[jaw, 1] -= 0.01                                        # the chin and jaw controls 10 mm down
    tongue = scene.parts[[p.name for p in scene.parts].index("gums_and_tongue")].V
    moved = names["gums_and_tongue"](V1)
    assert np.allclose(moved - tongue, [0, -0.01, 0], atol=1e-6)
    assert np.allclose(names["eyelashes_left"](H.V), scene.parts[[p.name for p in scene.parts].index("eyelashes_left")].V,
                       atol=1e-9)


def test_part_followers_reuse_a_cache_and_rebuild_the_jaw_for_new_picks():
    """The app keeps one cache per target: the same picks give the same follower objects, new
    picks a new jaw follower only (the surface rule does not depend on them)."""
    scene = load_scene(ASSETS / "ict_character.glb")
    H = scene.head
    c = load_correspondences(ASSETS / "ict_character.correspondences.json", target=(H.V, H.F))
    cache = {}
    first = part_followers(scene, (c.target_vertices, c.names), cache=cache)
    again = part_followers(scene, (c.target_vertices, c.names), cache=cache)
    assert all(first[i] is again[i] for i in first)
    ids = c.target_vertices.copy()
    ids[c.names.index("chin_bottom")] = ids[c.names.index("chin_boss")] + 1    # another chin pick
    moved = part_followers(scene, (ids, c.names), cache=cache)
    by_name = {scene.parts[i].name: i for i in moved}
    jaw, lash = by_name["gums_and_tongue"], by_name["eyelashes_left"]
    assert moved[jaw] is not first[jaw] and moved[lash] is first[lash]
    assert sum(1 for k in cache if k[0] == "follower") == len(first)          # one entry per part
