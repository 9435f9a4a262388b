"""AppModel targets from files: the head's axes for the initial view, and the controls chooser."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from o3dface.app.model import AppModel, set_rig_controls
from o3dface import sample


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
    from o3dface.app.model import export_sequence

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


def _character(tmp_path):
    import shutil

    assets = Path(__file__).parents[1] / "assets"
    for f in ("ict_character.glb", "ict_character.correspondences.json"):
        shutil.copy(assets / f, tmp_path / f)
    return AppModel.from_args([str(tmp_path / "ict_character.glb")], [str(tmp_path / "ict_character.correspondences.json")],
                              picks_dir=tmp_path)


def test_choosing_another_part_as_the_face_gives_it_its_own_picks(tmp_path):
    import pytest

    m = _character(tmp_path)
    face = m.targets[0]
    assert face.part == "face" and len(face.parts) == 17 and face.session.progress == "38 / 38"
    line = m.choose_part(0, "mouth_socket")
    t = m.targets[0]
    assert line == ("ict_character: the face is now part 'mouth_socket' (2120 vertices); the correspondences of "
                    "'face' are not valid on it: pick the 38 points or press Auto-fit")
    assert t is not face and t.part == "mouth_socket" and t.name == face.name
    assert len(t.V) == len(face.scene.part("mouth_socket").V) and t.session.n_picked == 0
    assert t.path == tmp_path / "ict_character.mouth_socket.correspondences.json"
    assert face.scene.head.name == "face"                    # the first part's scene is untouched
    t.session.pick_target(5)
    assert m.rebuild_rigs() == {} and m.errors() == ["ict_character: 1 / 38 picked: retargeting waits for all 38"]
    assert m.choose_part(0, "face") == "ict_character: the face is now part 'face' (38 / 38 picked)"
    assert m.targets[0] is face
    m.choose_part(0, "mouth_socket")
    assert m.targets[0] is t and t.session.c.target_vertices[t.session.selected] == 5     # kept
    assert m.choose_part(0, "mouth_socket") == "ict_character: 'mouth_socket' is already the face"
    with pytest.raises(ValueError, match="no part named 'nose'; parts: face, head_and_neck, mouth_socket"):
        m.choose_part(0, "nose")


def test_the_other_parts_follow_the_face(tmp_path):
    m = _character(tmp_path)
    t = m.targets[0]
    V, F = t.other_parts()
    others = [p for p in t.scene.parts if p.name != "face"]
    assert V.shape == (sum(len(p.V) for p in others), 3) and F.max() == len(V) - 1
    assert t.follow(t.V) is V                               # no rig yet: at rest
    m.rebuild_rigs()
    assert t.rig is not None and {t.scene.parts[i].name for i in t.followers} == \
        {"gums_and_tongue", "teeth", "eyelashes_left", "eyelashes_right"}          # the lower teeth: the jaw
    src = m.source[0]
    jaw = np.zeros_like(src)
    jaw[[14, 17, 152, 199, 400, 176], 1] = -8.0             # lower lip, chin and jaw down (mm)
    moved = t.follow(t.deform(jaw))
    k = [p.name for p in others].index("gums_and_tongue")
    lo = sum(len(p.V) for p in others[:k])
    gums = slice(lo, lo + len(others[k].V))
    assert np.abs(moved[gums] - V[gums]).max() > 1e-3        # metres: the jaw opened by millimetres
    rest = np.ones(len(V), bool)
    rest[gums] = False
    for name in ("eyelashes_left", "eyelashes_right", "teeth"):
        j = [p.name for p in others].index(name)
        rest[sum(len(p.V) for p in others[:j]): sum(len(p.V) for p in others[:j + 1])] = False
    assert np.array_equal(moved[rest], V[rest])             # the eyes and head stay
    j = [p.name for p in others].index("teeth")
    teeth = slice(sum(len(p.V) for p in others[:j]), sum(len(p.V) for p in others[:j + 1]))
    still = (np.abs(moved[teeth] - V[teeth]).max(axis=1) == 0).mean()
    assert 0.3 < still < 0.7                                # the upper row stays, the lower drops


def test_open_in_browser_exports_a_take_the_viewer_serves(tmp_path):
    """The app's "Open in browser": the frames read so far become a take (run.json + a .glb per
    target) that `o3dface view` describes and serves; its page fetches every target's glb."""
    import urllib.request

    from o3dface.app.model import export_take
    from o3dface.view import open_take
    from o3dface.view.take import describe_take

    m = AppModel.from_args(["target-a", "target-b"], picks_dir=tmp_path)
    src = m.source[0]
    up = np.zeros_like(src)
    up[:, 1] = 2.0
    frames = [SimpleNamespace(head=src + a * up, index=i) for i, a in enumerate((0.0, 1.0))]
    line, ok = export_take(m, frames, src, 30.0, tmp_path / "out" / "browser")
    assert ok and line.startswith("exported 2 frames"), line
    take = describe_take(tmp_path / "out" / "browser")
    assert [t["name"] for t in take["targets"]] == ["target-a", "target-b"] and take["complete"]
    url = open_take(tmp_path / "out" / "browser")
    assert url.startswith("http://127.0.0.1:")
    for t in take["targets"]:
        with urllib.request.urlopen(url.rstrip("/") + "/take/" + t["glb"], timeout=10) as r:
            assert r.status == 200 and r.read(4) == b"glTF"
    assert export_take(m, [], src, 30.0, tmp_path / "empty") == ("nothing to export yet: no frames have been read",
                                                                   False)
    assert not (tmp_path / "empty").exists()
