import csv

import numpy as np
import pytest

from o3dface.bench import deform as bench
from o3dface.cli import UserError
from o3dface.sample import EXPRESSIONS, load_target


@pytest.fixture
def one_thread(monkeypatch):
    for v in bench.THREAD_VARS:
        monkeypatch.setenv(v, "1")


def test_motion_ramps_through_the_six_expressions():
    t = load_target("target-a")
    c = np.arange(0, 380, 10)
    D = bench.motion(t, c, 60)
    assert D.shape == (60, 38, 3)
    assert np.abs(D[0]).max() == 0.0 and np.abs(D[10]).max() == 0.0  # each expression starts at rest
    peak = (t.expression("happy") - t.V)[c]
    np.testing.assert_allclose(D[15], peak)  # frame 15: the 2nd expression ('happy') at amount 1
    assert list(EXPRESSIONS)[1] == "happy"


def test_controls_come_from_the_sample_correspondences():
    t = load_target("target-b")
    c, how = bench.sample_controls("target-b", t.V)
    assert how == "sample correspondences" and c.shape == (38,) and len(np.unique(c)) == 38


def test_farthest_point_controls_are_spread_and_seeded():
    t = load_target("target-a")
    a, b = bench.farthest_point_controls(t.V, 38, 0), bench.farthest_point_controls(t.V, 38, 0)
    assert np.array_equal(a, b) and len(np.unique(a)) == 38
    d = np.linalg.norm(t.V[a][:, None] - t.V[a][None], axis=2) + np.eye(38) * 1e9
    assert d.min() > 10.0  # mm apart


def test_subdivided_mesh_keeps_the_face_and_its_controls():
    ms = bench.meshes(1)
    assert [m["mesh"] for m in ms] == ["target-a", "target-b", "target-a/loop1"]
    base, sub = ms[0], ms[2]
    assert len(sub["V"]) > 3.5 * len(base["V"]) and len(sub["regions"]) == len(sub["V"])
    moved = np.linalg.norm(sub["V"][sub["controls"]] - base["V"][base["controls"]], axis=1)
    assert moved.max() < 10.0


def _frames_run(monkeypatch, dt, budget):
    """(frames timed, calls made) by _time_frames for a method taking dt s a frame on a fake clock."""
    clock = [0.0]
    monkeypatch.setattr(bench.time, "perf_counter", lambda: clock[0])
    calls = []

    def fn(D):
        calls.append(D)
        clock[0] += dt
    return len(bench._time_frames(fn, np.zeros((10, 38, 3)), budget)), len(calls)


def test_slow_cells_stop_after_the_budget(monkeypatch):
    assert _frames_run(monkeypatch, 5.0, 3.0) == (1, 1)       # slower than the budget: once (the warm-up counts)
    assert _frames_run(monkeypatch, 0.5, 3.0) == (7, 7)       # slow: warm-up counts, then until 3 s are spent
    assert _frames_run(monkeypatch, 0.001, 0.002) == (3, 4)   # fast: a warm-up, then at least 3 frames
    assert _frames_run(monkeypatch, 0.001, 60.0) == (10, 11)  # within the budget: every frame


def test_quick_run_writes_csv_and_png(tmp_path, one_thread, capsys):
    out = tmp_path / "b"
    assert bench.main(["--quick", "--frames", "3", "--max-subdiv", "0", "--budget", "0.01", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["bench-deform.csv", "bench-deform.png"]
    assert (out / "bench-deform.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader((out / "bench-deform.csv").read_text().splitlines()))
    methods = [label for label, _, _ in bench.METHODS]
    for mesh in ("target-a", "target-b"):
        got = [r["method"] for r in rows if r["mesh"] == mesh]
        assert got == ["floor: read n x 38 float32"] + methods
    for r in rows:
        assert float(r["frame_ms"]) > 0 and np.isfinite(float(r["x_floor"]))
        assert int(r["frames"]) >= (0 if r["kind"] == "floor" else 1)
    assert "x floor" in capsys.readouterr().out


def test_bad_arguments_are_one_line_errors(one_thread):
    for argv in (["--frames", "2"], ["--frames", "0"], ["--max-subdiv", "5"]):
        with pytest.raises(UserError) as e:
            bench.main(argv)
        assert str(e.value) == "--frames must be at least 3 and --max-subdiv in 0..4"
    with pytest.raises(UserError) as e:
        bench.main(["--budget", "0"])
    assert str(e.value) == "--budget must be a positive number of seconds, got 0.0"
