import json

import numpy as np
import pytest

from o3dface.capture import open_source
from o3dface.cli import main as cli
from o3dface.sample import recording as R
from o3dface.sample.performer import load_performer


def test_script_covers_the_six_expressions_with_a_still_start():
    seq = R.sequence()
    names = [s[0] for s in seq]
    assert names[: R.STILL] == ["neutral"] * R.STILL and all(s[3] for s in seq[: R.STILL])
    assert {"disgust", "happy", "surprise", "sad", "fear", "anger"} <= set(names)
    assert max(s[1] for s in seq) == 1.0
    yaw = [np.degrees(np.arctan2(s[2][0, 2], s[2][0, 0])) for s in seq]
    assert 3 < max(np.abs(yaw)) < 10  # small head motion


def test_recording_layout_is_the_folder_reader_layout(short_recording):
    src = open_source(short_recording)
    frames = list(src)
    assert len(frames) == len(src) == len(R.load_recording(short_recording)) and src.skipped == {}
    f = frames[0]
    assert f.color.shape == (480, 640, 3) and f.depth.shape == (480, 640)
    np.testing.assert_allclose(f.intrinsics, R.INTRINSICS)
    head = f.depth[200:280, 280:360]
    assert 400 < np.median(head[head > 0]) < 520  # the face, ~0.45 m away, in mm
    assert abs(src.fps - R.FPS) < 1e-9
    doc = json.loads((short_recording / "intrinsic.json").read_text())
    assert doc["depth_scale"] == 1000.0


def test_ground_truth(short_recording):
    rec = R.load_recording(short_recording)
    T = len(rec)
    perf = load_performer()
    assert rec.weights.shape == (T, 53) and rec.pose.shape == (T, 4, 4)
    assert rec.expression_names == perf.all_blendshape_names
    t = int(np.argmax(rec.amount))
    np.testing.assert_allclose(rec.weights[t], perf.weights(rec.expression[t], rec.amount[t]), atol=1e-6)
    assert np.all(rec.weights[: R.STILL] == 0) and rec.still[: R.STILL].all()
    # the depth image is the rendered surface: the pose and shape in the truth reproduce it
    V = perf.shape(rec.weights[t]) @ rec.pose[t, :3, :3].T + rec.pose[t, :3, 3]
    tip = V[perf.landmarks68[30]]
    K = rec.intrinsics
    u, v = (tip[:2] / tip[2] * [K[0, 0], K[1, 1]] + K[:2, 2]).round().astype(int)
    frame, _ = rec.source().read(t)
    assert abs(frame.depth[v, u] - tip[2]) < 3.0


def test_true_control_displacements(short_recording):
    rec = R.load_recording(short_recording)
    D = R.true_control_displacements(rec)
    assert D.shape == (len(rec), 38, 3)
    np.testing.assert_allclose(D[: R.STILL], 0, atol=1e-9)
    t = int(np.argmax(rec.amount))
    assert np.linalg.norm(D[t], axis=1).max() > 8   # disgust raises the upper lip
    with pytest.raises(ValueError, match=r"anchors must be \(k, 2\) pixels or \(k, 3\) camera-space mm"):
        R.true_control_displacements(rec, np.zeros((38, 4)))


@pytest.mark.parametrize("content", [b"", b"PK\x03\x04 cut short"])
def test_broken_ground_truth_is_one_clear_error_and_the_cache_remakes_it(tmp_path, content):
    (tmp_path / "ground_truth.npz").write_bytes(content)
    with pytest.raises(ValueError, match=f"^{tmp_path / 'ground_truth.npz'}: unreadable ground truth"):
        R.load_recording(tmp_path)
    assert R._complete(tmp_path) is False  # ensure_sample_recording makes it again


def test_generation_is_deterministic(tmp_path):
    a = R.make_recording(tmp_path / "a", frames=2, log=None)
    b = R.make_recording(tmp_path / "b", frames=2, log=None)
    for sub in ("color/000001.jpg", "depth/000001.png", "intrinsic.json"):
        assert (a / sub).read_bytes() == (b / sub).read_bytes(), sub
    ga, gb = np.load(a / "ground_truth.npz"), np.load(b / "ground_truth.npz")
    for k in ga.files:
        np.testing.assert_array_equal(ga[k], gb[k])


def test_ensure_sample_recording_uses_the_cache(tmp_path, monkeypatch):
    made = []
    monkeypatch.setenv("O3DFACE_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(R, "sequence", lambda real=R.sequence: real()[:2])
    monkeypatch.setattr(R, "make_recording", lambda out, frames=None, log=None, real=R.make_recording:
                        made.append(out) or real(out, frames, log))
    p = R.ensure_sample_recording()
    assert p.parent == tmp_path / "cache" and len(made) == 1
    assert R.ensure_sample_recording() == p and len(made) == 1   # made once, then reused
    (p / "ground_truth.npz").unlink()                            # an unfinished one is remade
    R.ensure_sample_recording()
    assert len(made) == 2


def test_parallel_first_uses_make_the_sample_once(tmp_path, monkeypatch):
    """Takes run side by side (o3dface retarget on local processes) may all ask for the sample on
    a fresh machine: one makes it while the others wait, then all use the same one."""
    import threading

    monkeypatch.setenv("O3DFACE_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(R, "sequence", lambda real=R.sequence: real()[:2])
    asked, made, second, threads = threading.Event(), [], [], []

    def complete(path, real=R._complete):
        if threading.current_thread() is not threading.main_thread():
            asked.set()  # the second caller has looked, and found no finished recording
        return real(path)

    def make(out, frames=None, log=None, real=R.make_recording):
        made.append(out)
        if len(made) == 1:  # while the first caller makes it, a second one asks for it
            threads.append(threading.Thread(target=lambda: second.append(R.ensure_sample_recording())))
            threads[0].start()
            assert asked.wait(60)
        return real(out, frames, log)

    monkeypatch.setattr(R, "_complete", complete)
    monkeypatch.setattr(R, "make_recording", make)
    stale = tmp_path / "cache" / f".sample-recording-v{R.VERSION}.partial-999999"
    (stale / "color").mkdir(parents=True)  # left by a run that was killed
    p = R.ensure_sample_recording()
    threads[0].join(60)
    assert second == [p] and made == [p] and R._complete(p)
    assert not stale.exists()


def test_a_failed_render_leaves_no_partial_folder(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(R, "render_frame", broken)
    with pytest.raises(KeyboardInterrupt):
        R.make_recording(tmp_path / "rec", frames=2, log=None)
    assert list(tmp_path.iterdir()) == []


def test_sample_command(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("O3DFACE_CACHE", str(tmp_path / "cache"))
    assert cli(["sample", "--out", str(tmp_path / "rec"), "--frames", "2"]) == 0
    assert len(list((tmp_path / "rec" / "color").iterdir())) == 2
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "x.txt").write_text("mine")
    assert cli(["sample", "--out", str(tmp_path / "junk")]) == 2
    assert "is a non-empty folder that is not a recording; choose another" in capsys.readouterr().err
    assert (tmp_path / "junk" / "x.txt").read_text() == "mine"
    assert cli(["sample", "--frames", "2"]) == 2  # not a short recording in the cache's place
    assert "--frames needs --out (the cache holds the whole recording)" in capsys.readouterr().err
    assert not (tmp_path / "cache").exists()
