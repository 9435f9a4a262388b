"""o3dface.arkit.take: a take's weights out as Live Link CSV, and back in as a recording (issue 18's round trip).

(Named test_arkit_take, not test_take: tests/take/test_take.py has that module name.)"""

import json

import numpy as np
import pytest

from o3dface.arkit.names import ARKIT_NAMES
from o3dface.arkit.weights import read_weights
from o3dface.take import TakeSpec, TargetSpec, run_take


def test_sample_take_to_livelink_and_back(tmp_path, short_recording):
    first = run_take(TakeSpec(recording=str(short_recording), targets=[TargetSpec("target-a")],
                              out=str(tmp_path / "a"), formats=("arkit", "npz")))
    assert first["arkit"] == ["livelink.csv", "arkit.json"]
    csv = tmp_path / "a" / "livelink.csv"
    header = csv.read_text().splitlines()[0].split(",")
    assert header[:3] == ["Timecode", "BlendShapeCount", "EyeBlinkLeft"] and len(header) == 63
    take = read_weights(csv)
    assert len(take) == first["frames"] and take.fps == 30
    jaw = take.weights[:, ARKIT_NAMES.index("jawOpen")]
    sneer = take.weights[:, ARKIT_NAMES.index("noseSneerLeft")]
    assert sneer[-4:].mean() > sneer[:10].mean() + 0.3          # the disgust the short take ends in
    assert np.abs(jaw).max() <= 1
    dump = json.loads((tmp_path / "a" / "arkit.json").read_text())
    assert np.allclose([f["values"][:52] for f in dump["frames"]], take.weights, atol=1e-5)

    # the CSV is a recording: it drives the target and gives back its weights
    second = run_take(TakeSpec(recording=str(csv), targets=[TargetSpec("target-a")], out=str(tmp_path / "b"),
                               formats=("arkit", "npz")))
    assert second["recording_kind"] == "arkit-weights" and second["frames"] == len(take)
    jsonschema = pytest.importorskip("jsonschema")
    from pathlib import Path

    schema = json.loads((Path(__file__).resolve().parents[2] / "data_schema" / "run.schema.json").read_text())
    for folder in ("a", "b"):
        jsonschema.validate(json.loads((tmp_path / folder / "run.json").read_text()), schema)
    back = read_weights(tmp_path / "b" / "livelink.csv")
    assert np.abs(back.weights - take.weights).max() <= 0.02
    assert np.allclose(back.pose, take.pose, atol=1e-7) and np.allclose(back.times, take.times)
    # the weights moved the target as the tracked landmarks did: same frames, alike fields
    with np.load(tmp_path / "a" / "target-a" / "target-a.npz") as d:
        tracked = d["offsets"]
    with np.load(tmp_path / "b" / "target-a" / "target-a.npz") as d:
        from_weights = d["offsets"]
    assert from_weights.shape == tracked.shape
    moving = np.linalg.norm(tracked, axis=2).mean(1) > 0.5
    assert moving.sum() >= 5
    corr = [np.corrcoef(tracked[t].ravel(), from_weights[t].ravel())[0, 1] for t in np.flatnonzero(moving)]
    assert np.median(corr) > 0.7


def test_calibrate_neutral_and_profile_in_a_take(tmp_path):
    from o3dface.arkit.basis import fit_basis
    from o3dface.arkit.profile import Profile
    from o3dface.arkit.take import solve_take

    fb = fit_basis()
    w = np.zeros((20, 52))
    w[:, ARKIT_NAMES.index("mouthSmileLeft")] = w[:, ARKIT_NAMES.index("mouthSmileRight")] = 0.3   # a resting smile
    w[10:, ARKIT_NAMES.index("jawOpen")] = 0.6
    heads = fb.neutral + np.tensordot(w, fb.deltas, axes=1)
    ok = np.ones(20, bool)
    plain = solve_take(heads, ok, fb.neutral, fps=30, solver={"filter": False})
    cal = solve_take(heads, ok, fb.neutral, fps=30, solver={"filter": False}, calibrate_neutral=5)
    smile = ARKIT_NAMES.index("mouthSmileLeft")
    assert plain.weights[:, smile].min() > 0.2 and np.abs(cal.weights[:, smile]).max() < 0.02
    assert cal.weights[15, ARKIT_NAMES.index("jawOpen")] > 0.5
    gain = Profile()
    gain.gain[ARKIT_NAMES.index("jawOpen")] = 0.5
    half = solve_take(heads, ok, fb.neutral, fps=30, solver={"filter": False}, profile=gain)
    assert half.weights[15, ARKIT_NAMES.index("jawOpen")] == pytest.approx(
        0.5 * plain.weights[15, ARKIT_NAMES.index("jawOpen")])


def test_bad_arkit_options_fail_before_anything_runs(tmp_path, capsys):
    from o3dface.cli import main

    bad = tmp_path / "p.json"
    bad.write_text('{"format": "nope"}')
    assert main(["retarget", "--recording", "sample", "--target", "target-a", "--formats", "arkit",
                 "--arkit-profile", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "arkit profile" in capsys.readouterr().err and not (tmp_path / "o").exists()
