import numpy as np

from o3dface.bench import common
from o3dface.sample import EXPRESSIONS, load_target


def test_motion_ramps_through_the_six_expressions():
    t = load_target("target-a")
    c = np.arange(0, 380, 10)
    D = common.motion(t, c, 60)
    assert D.shape == (60, 38, 3)
    assert np.abs(D[0]).max() == 0.0 and np.abs(D[10]).max() == 0.0  # each expression starts at rest
    peak = (t.expression("happy") - t.V)[c]
    np.testing.assert_allclose(D[15], peak)  # frame 15: the 2nd expression ('happy') at amount 1
    assert list(EXPRESSIONS)[1] == "happy"


def test_controls_come_from_the_sample_correspondences():
    t = load_target("target-b")
    c, how = common.sample_controls("target-b", t.V)
    assert how == "sample correspondences" and c.shape == (38,) and len(np.unique(c)) == 38


def test_farthest_point_controls_are_spread_and_seeded():
    t = load_target("target-a")
    a, b = common.farthest_point_controls(t.V, 38, 0), common.farthest_point_controls(t.V, 38, 0)
    assert np.array_equal(a, b) and len(np.unique(a)) == 38
    d = np.linalg.norm(t.V[a][:, None] - t.V[a][None], axis=2) + np.eye(38) * 1e9
    assert d.min() > 10.0  # mm apart


def test_subdivided_mesh_keeps_the_face_and_its_controls():
    ms = common.meshes(1)
    assert [m["mesh"] for m in ms] == ["target-a", "target-b", "target-a/loop1"]
    base, sub = ms[0], ms[2]
    assert len(sub["V"]) > 3.5 * len(base["V"]) and len(sub["regions"]) == len(sub["V"])
    moved = np.linalg.norm(sub["V"][sub["controls"]] - base["V"][base["controls"]], axis=1)
    assert moved.max() < 10.0


def _frames_run(monkeypatch, dt, budget):
    """(frames timed, calls made) by time_frames for a method taking dt s a frame on a fake clock."""
    clock = [0.0]
    monkeypatch.setattr(common.time, "perf_counter", lambda: clock[0])
    calls = []

    def fn(D):
        calls.append(D)
        clock[0] += dt
    return len(common.time_frames(fn, np.zeros((10, 38, 3)), budget)), len(calls)


def test_slow_cells_stop_after_the_budget(monkeypatch):
    assert _frames_run(monkeypatch, 5.0, 3.0) == (1, 1)       # slower than the budget: once (the warm-up counts)
    assert _frames_run(monkeypatch, 0.5, 3.0) == (7, 7)       # slow: warm-up counts, then until 3 s are spent
    assert _frames_run(monkeypatch, 0.001, 0.002) == (3, 4)   # fast: a warm-up, then at least 3 frames
    assert _frames_run(monkeypatch, 0.001, 60.0) == (10, 11)  # within the budget: every frame
