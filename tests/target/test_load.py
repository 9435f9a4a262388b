"""One loader: the same five kinds of target read through `retarget`, `fit` and the app agree
(head part, vertices, triangles, unit, axes, correspondence file), and the loader's defaults."""

import shutil
from pathlib import Path

import numpy as np
import pytest

from o3dface.correspondence import load_correspondences, save_correspondences
from o3dface.mesh import save_mesh
from o3dface.sample import correspondences_path, load_target as load_sample
from o3dface.target import TargetError, axes_from_face, correspondences_beside, deform_options, load_target, read_controls

ASSETS = Path(__file__).parents[1] / "assets"


def _metres_obj(folder):
    """target-a written in metres as an OBJ, with its shipped picks re-saved for that mesh beside it."""
    t = load_sample("target-a")
    path = save_mesh(folder / "head_m.obj", t.V / 1000.0, t.F)
    c = load_correspondences(correspondences_path("target-a"))
    save_correspondences(correspondences_beside(path), c, target=(t.V / 1000.0, t.F))
    return path


def _five(folder):
    """{kind: (what to pass as the target, its correspondence file)}."""
    out = {"sample": ("target-a", None)}
    for kind, name in (("obj_uv", "mediapipe_face.obj"), ("ply_scan", "target_b_strips.ply"),
                       ("gltf_parts", "ict_character.glb")):
        for f in (name, Path(name).stem + ".correspondences.json"):
            shutil.copy(ASSETS / f, folder / f)
        out[kind] = (str(folder / name), None)
    out["obj_metres"] = (str(_metres_obj(folder)), None)
    return out


def _retarget(target, corr):
    from o3dface.take.spec import TargetSpec, load_target_spec

    t = load_target_spec(TargetSpec(target, corr))
    return t.V, t.F, t.scene, t.target.correspondences


def _fit(target, corr, monkeypatch, tmp_path):
    """What `o3dface fit` hands the fit: the fit itself is replaced by a recorder that stops the command."""
    from o3dface import cli
    from o3dface.correspondence import fit as fit_module

    seen = {}

    def record(V, F, **kw):
        seen["V"], seen["F"] = V, F
        raise fit_module.FitError("recorded")
    monkeypatch.setattr(fit_module, "fit_correspondences", record)
    assert cli.main(["fit", "--target", target, "--out", str(tmp_path / "fit.json"), "--quiet"]) == 2
    return seen["V"], seen["F"]


def _app(target, corr, tmp_path):
    from o3dface.app.model import AppModel

    m = AppModel.from_args([target], [corr] if corr else [], picks_dir=tmp_path / "picks")
    s = m.targets[0]
    return s.V, s.F, s.target.scene, s.target.correspondences, s


def test_five_kinds_of_target_agree_through_retarget_fit_and_the_app(tmp_path, monkeypatch, capsys):
    for kind, (target, corr) in _five(tmp_path).items():
        want = load_target(target, corr)
        axes_from_face(want, read_controls(want))      # the picks beside it give the axes (retarget, app)
        rV, rF, rscene, rcorr = _retarget(target, corr)
        fV, fF = _fit(target, corr, monkeypatch, tmp_path)
        aV, aF, ascene, acorr, state = _app(target, corr, tmp_path)
        for V, F in ((rV, rF), (fV, fF), (aV, aF)):
            assert np.array_equal(V, want.V) and np.array_equal(F, want.F), kind
        for scene in (rscene, ascene):
            assert scene.describe() == want.scene.describe(), kind
            assert (scene.unit, scene.up, scene.forward, scene.head.name) == \
                (want.unit, want.scene.up, want.scene.forward, want.part), kind
        assert rcorr == acorr == want.correspondences is not None, kind
        assert state.session.c.complete, kind            # the app opened the same picks
    capsys.readouterr()


def test_the_defaults_of_each_kind(tmp_path):
    five = _five(tmp_path)
    got = {k: load_target(t, c) for k, (t, c) in five.items()}
    assert got["sample"].is_sample and got["sample"].unit == 1.0 and got["sample"].regions is not None
    assert got["sample"].correspondences == correspondences_path("target-a")
    assert got["obj_uv"].scene.head.uv is not None and got["obj_uv"].unit == 10.0          # cm, guessed
    assert got["obj_metres"].unit == 1000.0 and not got["obj_metres"].unit_known            # m, guessed
    assert got["ply_scan"].unit == 1.0
    g = got["gltf_parts"]
    assert g.unit == 1000.0 and g.unit_known and len(g.parts) == 17 and g.part == "face"
    assert g.scene.how["head"] == "by the points"                  # the file beside it says where the face is
    assert np.allclose(g.forward, [0, 0, 1]) and np.allclose(g.up, [0, 1, 0])
    for k, t in got.items():
        assert t.correspondences is not None and t.name == (k == "sample" and "target-a" or Path(five[k][0]).stem)
    assert deform_options(g, {"weights": "cotan"}) == {"weights": "cotan", "unit": 1000.0}
    assert deform_options(got["obj_metres"], {}) == {}             # a guessed unit is left to the deformer
    assert deform_options(g, {"unit": 1.0}) == {"unit": 1.0}


def test_no_file_beside_means_no_correspondences_and_errors_name_the_file(tmp_path):
    shutil.copy(ASSETS / "target_b_strips.ply", tmp_path / "scan.ply")
    t = load_target(tmp_path / "scan.ply", unit="mm", up="+Y", forward="+Z")
    assert t.correspondences is None and t.scene.how["unit"] == "given" and t.name == "scan"
    with pytest.raises(TargetError, match=r"scan\.ply: no part named 'nose'; parts: "):
        load_target(tmp_path / "scan.ply", part="nose")
    with pytest.raises(TargetError, match=r"missing\.obj: no such file"):
        load_target(tmp_path / "missing.obj")
    assert issubclass(TargetError, ValueError)


def _rotations():
    """The 24 axis-aligned rotations (signed permutation matrices with determinant +1)."""
    import itertools

    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            R = np.zeros((3, 3))
            R[range(3), perm] = signs
            if np.linalg.det(R) > 0:
                out.append(R)
    return out


def test_the_face_gives_the_axes_and_every_orientation_exports_facing_plus_z(tmp_path):
    """target-b's scan turned to all 24 axis-aligned orientations, its picks beside it: the face's
    own axes win over the symmetry guess, and the exported glb faces +Z with +Y up every time."""
    from o3dface.export.gltf import write_scene_glb
    from o3dface.mesh import load_scene
    from o3dface.target import axes_from_face, face_axes, read_controls

    s = load_sample("target-b")
    c = load_correspondences(correspondences_path("target-b"))
    rots = _rotations()
    assert np.array_equal(rots[0], np.eye(3)) and len(rots) == 24 and len({tuple(R.ravel()) for R in rots}) == 24
    guessed_wrong = 0
    for k, R in enumerate(rots):
        V = s.V @ R.T
        path = save_mesh(tmp_path / f"scan{k}.ply", V, s.F)
        save_correspondences(correspondences_beside(path), c, target=(V, s.F))
        t = load_target(path)
        want_up, want_fwd = R @ [0, 1.0, 0], R @ [0, 0, 1.0]
        guessed_wrong += not (np.allclose(t.up, want_up) and np.allclose(t.forward, want_fwd))
        assert axes_from_face(t, read_controls(t)) and t.scene.how["up"] == "from the face"
        assert np.allclose(t.up, want_up) and np.allclose(t.forward, want_fwd), k
        write_scene_glb(tmp_path / f"scan{k}.glb", t.scene, {t.scene.head_index: lambda t=t: iter([t.V[None]])}, [0.0])
        g = load_scene(tmp_path / f"scan{k}.glb")
        got = np.stack(face_axes(g.head.V, c))                       # the face in the file, read back
        first = got if k == 0 else first
        assert np.allclose(got, first, atol=1e-6), k                  # the same way every time:
        assert got[2] @ [0, 0, 1] > 0.95 and got[1] @ [0, 1, 0] > 0.95, k   # +Z (the face leans 14 deg), +Y up
    assert guessed_wrong > 0                  # the symmetry guess alone gets some of them wrong
    sample = load_target("target-b")
    assert not axes_from_face(sample, c)      # a sample's axes are its own
    given = load_target(tmp_path / "scan0.ply", up="+Z", forward="+X")
    assert not axes_from_face(given, c) and given.scene.up == "+Z"   # given axes are kept


def test_retarget_exports_a_turned_scan_facing_plus_z(tmp_path, capsys):
    """Through `retarget`: a scan the symmetry guess turns the wrong way, its picks beside it."""
    import sys

    from o3dface import cli
    from o3dface.mesh import load_scene, nearest_axis
    from o3dface.mesh.scene import guess_axes
    from o3dface.target import face_axes

    sys.path.insert(0, str(Path(__file__).parents[1] / "take"))
    from test_take import make_stream

    s = load_sample("target-b")
    c = load_correspondences(correspondences_path("target-b"))
    R = next(R for R in _rotations() if guess_axes(s.V @ R.T) != (nearest_axis(R @ [0, 1, 0]), nearest_axis(R @ [0, 0, 1])))
    V = s.V @ R.T
    path = save_mesh(tmp_path / "scan.ply", V, s.F)
    save_correspondences(correspondences_beside(path), c, target=(V, s.F))
    rec, _ = make_stream(tmp_path / "take.npz", T=12)
    assert cli.main(["retarget", "--recording", str(rec), "--target", str(path), "--out", str(tmp_path / "out"),
                     "--formats", "glb", "--no-filter", "--quiet"]) == 0
    assert "(from the face)" in capsys.readouterr().out
    got = np.stack(face_axes(load_scene(tmp_path / "out" / "scan" / "scan.glb").head.V, c))
    assert np.allclose(got, np.stack(face_axes(s.V, c)), atol=1e-6)           # as the upright sample faces
