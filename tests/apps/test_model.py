"""AppModel targets from files: the head's axes for the initial view, and the controls chooser."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from apps.model import AppModel, _axis, set_rig_controls
from o3dface import sample


def test_axis_names_and_vectors():
    assert np.allclose(_axis("+Z"), [0, 0, 1]) and np.allclose(_axis("-y"), [0, -1, 0])
    assert np.allclose(_axis([0, 3.0, 0]), [0, 1, 0])
    assert _axis("front") is None and _axis(None) is None and _axis([0, 0, 0]) is None


def test_a_z_up_obj_target_opens_facing_its_face(tmp_path):
    t = sample.load_target("target-a")
    V = t.V @ np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]).T      # Z-up, facing -Y
    path = tmp_path / "bust.obj"
    path.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in V) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in t.F))
    m = AppModel.from_args([str(path)], picks_dir=tmp_path)
    right, up, fwd = m.targets[0].view_axes()
    assert np.dot(up, [0, 0, 1]) > 0.97 and np.dot(fwd, [0, -1, 0]) > 0.97
    m.targets[0].forward, m.targets[0].up = np.array([0, 0, 1.0]), np.array([0, 1.0, 0])   # a fit says otherwise
    assert np.allclose(m.targets[0].view_axes()[2], [0, 0, 1])


def test_controls_go_to_rigs_that_can_take_them():
    calls = []
    rig = SimpleNamespace(set_controls=calls.append)
    assert set_rig_controls(rig, "dense", "a") is None and calls == ["dense"]

    def refuse(controls):
        raise ValueError("a: rbf-regions: refused for dense controls")
    assert set_rig_controls(SimpleNamespace(set_controls=refuse), "dense", "a") == "a: rbf-regions: refused for dense controls"


def test_a_multi_part_target_exports_as_the_whole_character(tmp_path):
    from o3dface.mesh import load_scene
    from apps.model import export_sequence

    assets = Path(__file__).parents[1] / "assets"
    m = AppModel.from_args([str(assets / "ict_character.glb")], [str(assets / "ict_character.correspondences.json")],
                           picks_dir=tmp_path)
    t = m.targets[0]
    assert t.scene is not None and len(t.V) == len(t.scene.head.V) and t.scene.head.name == "face"
    src = m.source[0]
    lips = np.zeros_like(src)
    lips[[14, 17, 152, 199, 400, 176], 1] = -8.0          # lower lip, chin and jaw down (mm)
    frames = [SimpleNamespace(head=src + a * lips, index=i) for i, a in enumerate((0.0, 0.5, 1.0))]
    line = export_sequence(m, frames, src, 30.0, tmp_path / "out")
    assert line.startswith("exported 3 frames"), line
    g = load_scene(tmp_path / "out" / "ict_character.glb")
    doc = g.extra["document"]
    assert [p.name for p in g.parts] == [p.name for p in t.scene.parts]
    animated = {x["name"] for x in doc["meshes"] if any("targets" in q for q in x["primitives"])}
    assert {"face", "gums_and_tongue"} <= animated and "eyeball_left" not in animated
