"""Which part is the face, which follow it and which stay still."""

from pathlib import Path

import numpy as np
import pytest

from o3dface.correspondence import load_correspondences
from o3dface.mesh import MeshError
from o3dface.target import load_target, part_followers, part_frames, part_rules, with_face

ASSETS = Path(__file__).parents[1] / "assets"


def test_rules_of_the_character_parts():
    t = load_target(ASSETS / "ict_character.glb")
    rules = part_rules(t.scene)
    assert "face" not in rules and len(rules) == 16
    assert rules["gums_and_tongue"] == "jaw" and rules["eyelashes_left"] == "surface"
    assert rules["eyeball_left"] == "head"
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
