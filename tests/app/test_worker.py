"""The app's model and deformation worker without a window: frames deform every target,
a method change rebuilds the rigs, the playback source moves."""

import threading

import numpy as np
import pytest

from o3dface.app.model import METHOD_LABELS, AppModel
from o3dface.app.sources import ExpressionSource
from o3dface.app.worker import RetargetWorker


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    m = AppModel.from_args(picks_dir=tmp_path_factory.mktemp("picks"))
    src = ExpressionSource(frames_per_expression=10)
    m.neutral = src.neutral
    return m, src


def test_every_target_deforms_and_follows_the_expression(model):
    m, src = model
    w = RetargetWorker(m, deliver=None)
    assert m.rebuild_rigs() and not m.errors()
    rest = w.compute(src.frame(0))                      # ~neutral: targets at rest
    peak = w.compute(src.frame(25))                     # surprise at its peak
    for t, V0, V1 in zip(m.targets, rest.targets, peak.targets):
        assert V0.shape == V1.shape == t.V.shape
        assert np.abs(V0 - t.V).max() < 1.0
        assert np.abs(V1 - t.V).max() > 5.0             # the jaw drops by millimetres
    assert peak.images is None and peak.deform_ms >= 0


def test_method_change_rebuilds_and_changes_the_result(model):
    m, src = model
    w = RetargetWorker(m, deliver=None)
    m.method = "RBF"
    m.rebuild_rigs()
    a = w.compute(src.frame(25)).targets[0]
    m.method = "Laplacian (cotan)"
    done = m.rebuild_rigs()
    assert set(done) == {"target-a", "target-b"}
    b = w.compute(src.frame(25)).targets[0]
    assert np.abs(a - b).max() > 0.1
    assert m.rebuild_rigs() == {}                        # up to date: nothing rebuilt


def test_every_method_in_the_chooser_builds_with_its_options():
    from o3dface.app.model import METHODS
    from o3dface.deform import make_deformer
    from o3dface.sample import load_target

    t = load_target("target-a")
    controls = np.arange(0, len(t.V), len(t.V) // 38)[:38]
    for label in METHOD_LABELS:
        name, options = METHODS[label]
        d = make_deformer(name, t.V, t.F, controls, **options)
        assert all(d.options[k] == v for k, v in options.items()), label


def test_worker_thread_delivers_requested_frames_with_pictures(model):
    from o3dface.app.views import OrbitCamera, Snapshot, _edges

    m, src = model
    got, ev = [], threading.Event()

    def deliver(res):
        got.append(res)
        ev.set()
    w = RetargetWorker(m, deliver).start()
    try:
        snaps = []
        for V, F in [m.source, *((t.V, t.F) for t in m.targets)]:
            snaps.append(Snapshot(V, F, _edges(F), OrbitCamera.framing(V, 0.75), (60, 80), (0.8, 0.7, 0.6),
                                  False, (None, None, None, None), False, 2.0))
        w.request(src.frame(25), snaps)
        assert ev.wait(60), w.error
        res = got[0]
        assert len(res.images) == 3 and all(i.shape == (80, 60, 3) for i in res.images)
        ev.clear()
        w.request(src.frame(3), snaps)
        assert not ev.wait(1.0)                          # waits until the last one was shown
        w.shown()
        assert ev.wait(60) and got[1].frame.index == 3
    finally:
        w.stop()


def test_export_sequence_writes_an_animation_per_target(model, tmp_path):
    from o3dface.app.model import export_sequence
    from o3dface.export import load_animation

    m, src = model
    m.method = "RBF"
    m.rebuild_rigs()
    frames = [src.frame(i) for i in range(0, 30, 3)]
    msg = export_sequence(m, frames, m.neutral, src.fps, tmp_path / "out")
    assert msg == f"exported 10 frames per target to {tmp_path / 'out'}/"
    for t in m.targets:
        d = load_animation(tmp_path / "out" / f"{t.name}.npz")
        assert d["frames"].shape == (10, len(t.V), 3)
        np.testing.assert_allclose(d["frames"][8], t.deform(frames[8].head - m.neutral), atol=0.05)
        assert (tmp_path / "out" / f"{t.name}.glb").stat().st_size > 10000
    assert export_sequence(m, [], m.neutral, 30, tmp_path) == "nothing to export yet: no frames have been read"


def test_scene_mode_shades_each_view_on_the_cpu(model):
    """--renderer scene: the worker gives Gouraud vertex colours per view, no pictures."""
    from o3dface.app.scene_views import shade
    from o3dface.app.views import OrbitCamera, Snapshot

    m, src = model
    m.rebuild_rigs()
    meshes = [m.source, *[(t.V, t.F) for t in m.targets]]
    snaps = [Snapshot(V, F, None, OrbitCamera.framing(V, 0.6), (300, 500), (0.8, 0.7, 0.6), False,
                      (None, None, None, None), False, 3.0) for V, F in meshes]
    res = RetargetWorker(m, deliver=None, draw="scene").compute(src.frame(25), snaps)
    assert res.images is None and len(res.colors) == 3
    for C, V, s in zip(res.colors, [res.source, *res.targets], snaps):
        assert C.shape == V.shape and C.dtype == np.float32 and 0 <= C.min() and C.max() <= 1
        assert np.allclose(C, shade(V, s.F, s.cam, s.color))
    front = int(np.argmax(meshes[1][0][:, 2]))                  # the nose tip faces the key light
    assert res.colors[1][front].sum() > np.percentile(res.colors[1].sum(axis=1), 50)
    with pytest.raises(ValueError, match="unknown draw mode 'gl'; known: cpu, scene"):
        RetargetWorker(m, deliver=None, draw="gl")


@pytest.mark.parametrize("draw", ["scene", "cpu"])
def test_a_view_whose_mesh_changed_skips_a_frame_deformed_for_the_old_one(model, draw):
    """Another part chosen while a frame was being deformed: that view gets nothing to show
    (not an error), the others their frame."""
    from o3dface.app.views import OrbitCamera, Snapshot

    m, src = model
    m.rebuild_rigs()
    meshes = [m.source, *[(t.V, t.F) for t in m.targets]]
    meshes[2] = (meshes[2][0][:-10], meshes[2][1][(meshes[2][1] < len(meshes[2][0]) - 10).all(axis=1)])
    snaps = [Snapshot(V, F, None, OrbitCamera.framing(V, 0.6), (60, 100), (0.8, 0.7, 0.6), False,
                      (None, None, None, None), False, 3.0) for V, F in meshes]
    res = RetargetWorker(m, deliver=None, draw=draw).compute(src.frame(25), snaps)
    pictures = res.colors if draw == "scene" else res.images
    assert [p is None for p in pictures] == [False, False, True]
    assert res.others == [None, None]                      # the sample targets have one part
