"""o3dface evaluate arkit on the short sample (20 still frames + disgust ramping up and held)."""

import json

from o3dface.evaluate.arkit import evaluate, format_table, main


def test_figures_on_the_short_sample(short_recording):
    truth = evaluate(str(short_recording), truth_landmarks=True)
    by = {r["shape"]: r for r in truth["shapes"]}
    assert truth["landmarks"] == "truth" and truth["frames"] == 36
    assert {"noseSneerLeft", "mouthUpperUpLeft", "browDownLeft"} <= {n for n, r in by.items() if r["used"]}
    assert not by["jawOpen"]["used"] and by["tongueOut"]["solved"] is False
    assert truth["median_corr_used"] > 0.9 and truth["mae_all"] < 0.05          # the basis's own ceiling
    tracked = evaluate(str(short_recording))
    assert by["noseSneerLeft"]["corr"] > 0.9
    assert {r["shape"]: r for r in tracked["shapes"]}["noseSneerLeft"]["corr"] > 0.8
    assert tracked["mae_all"] < 0.1
    text = format_table(tracked, markdown=True)
    assert text.splitlines()[0].startswith("| shape | correlation |") and "median correlation over the" in text


def test_the_command(short_recording, tmp_path, capsys):
    out = tmp_path / "f.json"
    assert main(["--recording", str(short_recording), "--raw", "--json", str(out)]) == 0
    assert "filter off" in capsys.readouterr().out
    assert json.loads(out.read_text())["filter"] is False
