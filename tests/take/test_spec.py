"""`retarget` on a target with no correspondence file (the zero-click fit) and --controls dense."""

import json

import numpy as np

from o3dface.correspondence import load_correspondences
from o3dface.export import load_animation
from o3dface.mesh import save_mesh
from o3dface.sample import correspondences_path, load_target


from test_take import jaw_amounts, make_stream, run_cli as _run  # noqa: E402  (tests/take is on sys.path)


def test_a_new_target_with_no_correspondence_file_is_fitted_and_runs(tmp_path, capsys):
    rec, _ = make_stream(tmp_path / "take.npz", T=24)
    t = load_target("target-b")
    head = save_mesh(tmp_path / "newhead.ply", t.V / 10.0, t.F)      # centimetres
    out = tmp_path / "out"
    rc, text, err = _run(["--recording", str(rec), "--target", str(head), "--out", str(out), "--no-filter",
                          "--quiet"], capsys)
    assert rc == 0, err
    saved = out / "newhead" / "newhead.correspondences.json"
    lines = [ln for ln in err.splitlines() if "newhead" in ln]
    assert len(lines) == 1 and "no correspondence file: fitted automatically" in lines[0] and str(saved) in lines[0]
    c = load_correspondences(saved, target=(t.V / 10.0, t.F))
    assert c.complete and c.dense
    a = load_animation(out / "newhead" / "newhead.npz")
    chin = c.target_vertices[c.index("chin_bottom")]
    peak = int(np.argmax(jaw_amounts(24)[a["frame_index"]]))
    assert (a["frames"][peak, chin] - t.V[chin] / 10.0)[1] < -0.2          # the jaw opens (cm)
    assert np.abs(a["frames"][:10] - t.V / 10.0).max() < 0.01
    # a finished take is not overwritten without --force (issue 21)
    rc, _, err = _run(["--recording", str(rec), "--target", str(head), "--out", str(out), "--no-filter",
                       "--quiet"], capsys)
    assert rc == 2 and "holds a finished take (run.json); pass --force" in err
    # a second run uses the saved file (the user may have corrected it)
    rc, _, err = _run(["--recording", str(rec), "--target", str(head), "--out", str(out), "--no-filter",
                       "--quiet", "--force"], capsys)
    assert rc == 0 and f"newhead: using {saved} (fitted by an earlier run" in err


def test_dense_controls_on_a_sample_target(tmp_path, capsys):
    rec, _ = make_stream(tmp_path / "take.npz", T=16)
    out = tmp_path / "out"
    rc, text, err = _run(["--recording", str(rec), "--target", "target-a", "--controls", "dense",
                          "--out", str(out), "--no-filter", "--quiet"], capsys)
    assert rc == 0, err
    assert "target-a: its correspondence file has no dense list: fitted" in err
    c = load_correspondences(out / "target-a" / "target-a.correspondences.json")
    shipped = load_correspondences(correspondences_path("target-a"))
    assert np.array_equal(c.target_vertices, shipped.target_vertices) and len(c.dense) > 300
    run = json.loads((out / "run.json").read_text())
    assert run["tracked"] == 16
    import pytest

    with pytest.raises(SystemExit) as exc:
        _run(["--recording", str(rec), "--target", "target-a", "--controls", "many", "--out",
              str(tmp_path / "o2"), "--quiet"], capsys)
    assert exc.value.code == 2 and "invalid choice: 'many'" in capsys.readouterr().err


def test_soft_is_checked_and_reaches_the_rig(tmp_path, capsys):
    from o3dface.take import spec as take_spec

    rec, _ = make_stream(tmp_path / "take.npz", T=4)
    rc, _, err = _run(["--recording", str(rec), "--target", "target-a", "--soft", "-1", "--out",
                       str(tmp_path / "o"), "--quiet"], capsys)
    assert rc == 2 and err.strip() == "o3dface retarget: error: soft must be a number >= 0 (--soft), got -1.0"
    assert not (tmp_path / "o").exists()
    s = take_spec.TakeSpec(str(rec), [take_spec.TargetSpec("target-a")], str(tmp_path / "o"), soft=2.0)
    _, _, rigs, src = take_spec.prepare(s)
    src.close()
    assert rigs[0].soft == 2.0 and rigs[0]._smooth.shape == (468, 468)


def test_a_run_that_tracks_nothing_leaves_no_fit_behind(tmp_path, capsys):
    rec, _ = make_stream(tmp_path / "take.npz", T=3, bad=(0, 1, 2))
    t = load_target("target-b")
    head = save_mesh(tmp_path / "newhead.ply", t.V / 10.0, t.F)
    out = tmp_path / "out"
    rc, _, err = _run(["--recording", str(rec), "--target", str(head), "--out", str(out), "--quiet"], capsys)
    assert rc == 2 and "no frame could be read" in err and "when the take finishes" in err
    assert not out.exists()                   # not even newhead/newhead.correspondences.json (issue 21)
