import json

import numpy as np
import pytest

from o3dface.cli import main as cli
from o3dface.evaluate.tracking import _lag_frames, evaluate, format_report


@pytest.fixture(scope="module")
def figures(short_recording):
    return evaluate(short_recording)


def test_figures_on_a_short_sample(figures, short_recording):
    r = figures
    assert r["frames"] == r["tracked"] and r["tracked_percent"] == 100.0
    assert r["pose_error_deg"]["median"] < 2.0
    c = r["control_error_mm"]
    assert c["median"] < 1.5 and c["median_moving"] < c["true_motion_median_moving"]
    assert set(c["by_region"]) == {"top", "middle", "bottom"} and len(c["by_point"]) == 38
    j = r["jitter_mm"]
    assert 0 < j["filtered"] < j["raw"] and j["removed_percent"] > 20
    assert 0 <= r["filter_lag_ms"] < 100
    assert {"track_median", "read_track_lift_median", "stages_median"} <= set(r["ms"])  # measured, not judged


def test_lag_estimate_finds_a_known_shift():
    t = np.arange(200) / 30.0
    u = np.sin(2 * np.pi * 0.7 * t)[:, None]
    f = np.sin(2 * np.pi * 0.7 * (t - 2.5 / 30.0))[:, None]  # 2.5 frames late
    assert _lag_frames(f, u) == pytest.approx(2.5, abs=0.06)
    assert _lag_frames(u, u) == 0.0


def test_command_prints_the_figures_and_writes_json(short_recording, tmp_path, capsys):
    out = tmp_path / "fig.json"
    assert cli(["evaluate", "tracking", "--recording", str(short_recording), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    for line in ("frames tracked:", "head pose error: median", "control displacement error: median",
                 "jitter on the still segment:", "lag the filter adds", "time per 640x480 frame (median)"):
        assert line in text
    doc = json.loads(out.read_text())
    assert doc["tracked"] == doc["frames"]


def test_command_on_a_folder_without_ground_truth_is_one_line(tmp_path, capsys):
    assert cli(["evaluate", "tracking", "--recording", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"o3dface evaluate tracking: error: {tmp_path}: no ground_truth.npz (not a recording with ground truth)"]


def _part_of(recording, folder, frames, **truth):
    """The first `frames` frames of `recording` as a recording in `folder` (links to its
    images), with ground-truth arrays replaced by `truth` (name: function of the old array)."""
    for sub in ("color", "depth"):
        (folder / sub).mkdir(parents=True)
        for p in sorted((recording / sub).iterdir())[:frames]:
            (folder / sub / p.name).symlink_to(p)
    (folder / "intrinsic.json").symlink_to(recording / "intrinsic.json")
    with np.load(recording / "ground_truth.npz") as d:
        gt = {k: d[k] for k in d.files}
    for k in ("expression", "amount", "weights", "pose", "still", "timestamps"):
        gt[k] = gt[k][:frames]
    gt.update({k: f(gt[k]) for k, f in truth.items()})
    np.savez(folder / "ground_truth.npz", **gt)
    return folder


def test_jitter_only_on_a_still_segment(short_recording, tmp_path):
    """Without still frames after calibration there is no jitter figure (it was measured on
    the first frames of head motion instead). These 14 frames are all neutral: no point moves."""
    rec = _part_of(short_recording, tmp_path / "r", 14, still=lambda s: np.zeros_like(s))
    r = evaluate(rec)
    assert r["tracked"] == 14 and "control_error_mm" in r and "jitter_mm" not in r
    assert r["control_error_mm"]["median_moving"] is None
    text = format_report(r)
    assert "no moving points (true motion > 1 mm)" in text and "jitter on the still segment" not in text


def test_frames_and_ground_truth_of_different_lengths_is_one_line(short_recording, tmp_path, capsys):
    rec = _part_of(short_recording, tmp_path / "r", 12)
    (rec / "color" / "000011.jpg").unlink()
    assert cli(["evaluate", "tracking", "--recording", str(rec)]) == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"o3dface evaluate tracking: error: {rec}: 11 frames but ground truth for 12")


def test_neutral_frames_below_one_is_one_line(short_recording, capsys):
    assert cli(["evaluate", "tracking", "--recording", str(short_recording), "--neutral-frames", "0"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "o3dface evaluate tracking: error: neutral_frames must be at least 1: displacements are measured "
        "from the neutral made of the first frames"]


def test_color_only_figures_on_a_short_sample(figures, short_recording, tmp_path, capsys):
    out = tmp_path / "both.json"
    assert cli(["evaluate", "tracking", "--recording", str(short_recording), "--color-only", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "(RGB-D)" in text and "(colour only)" in text and "colour only vs RGB-D: control error" in text
    doc = json.loads(out.read_text())
    rgbd, color = doc["rgbd"], doc["color_only"]
    assert rgbd["control_error_mm"]["median"] == pytest.approx(figures["control_error_mm"]["median"])
    assert color["mode"] == "colour only" and color["tracked"] == color["frames"]
    assert color["pose_error_deg"]["median"] < 3.0
    # colour alone, depth from the PnP head pose: the control motion is followed within 1.5x of RGB-D
    assert color["control_error_mm"]["median"] < 1.5 * rgbd["control_error_mm"]["median"]
    old = evaluate(short_recording, color_only=True, color_depth="spread")
    assert color["control_error_mm"]["median"] < old["control_error_mm"]["median"]


def test_guess_intrinsics_needs_color_only(short_recording, capsys):
    assert cli(["evaluate", "tracking", "--recording", str(short_recording), "--guess-intrinsics"]) == 2
    assert capsys.readouterr().err.strip() == ("o3dface evaluate tracking: error: --guess-intrinsics needs "
                                               "--color-only (RGB-D frames have their intrinsics)")
