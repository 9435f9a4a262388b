"""AppModel targets from files: the head's axes for the initial view, and the controls chooser."""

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
    old = SimpleNamespace()                        # a TargetRig from before dense driving
    assert set_rig_controls(old, "38", "a") is None
    assert set_rig_controls(old, "dense", "a").startswith("a: dense controls need a TargetRig with set_controls")
