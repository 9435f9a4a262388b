import json

import numpy as np
import pytest

from o3dface.cli import main as cli
from o3dface.evaluate.tracking import _lag_frames, evaluate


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
