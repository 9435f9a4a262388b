"""The Auto-fit button's wiring, without a window: AutoFit runs a (fake) fit in a worker,
reports progress, and its result lands on the target as suggestions and view axes."""

import threading
from importlib import resources
from types import SimpleNamespace

import numpy as np
import pytest

from o3dface.app import autofit
from o3dface.app.model import AppModel
from o3dface import correspondence as corr


class MainThread:
    """Collects what the worker posts and runs it here, as the GUI's main loop would."""

    def __init__(self):
        self.queue, self.cv = [], threading.Condition()

    def post(self, fn):
        with self.cv:
            self.queue.append(fn)
            self.cv.notify_all()

    def run_until(self, cond, timeout=10.0, after=lambda: None):
        import time

        deadline = time.time() + timeout
        while not cond():
            with self.cv:
                if not self.queue:
                    self.cv.wait(max(deadline - time.time(), 0.01))
                fns, self.queue = self.queue, []
            for fn in fns:
                fn()
                after()
            assert time.time() < deadline, "the fit never finished"


@pytest.fixture
def target(tmp_path):
    m = AppModel.from_args(picks_dir=tmp_path)
    t = m.targets[0]
    t.session.clear_all()                 # a brand-new target: nothing picked
    return t


@pytest.fixture
def truth(target):
    path = resources.files("o3dface").joinpath("data", "sample-correspondences-target-a.json")
    return corr.load_correspondences(path, target=(target.V, target.F))


def test_autofit_runs_off_the_main_thread_reports_progress_and_suggests(monkeypatch, target, truth):
    seen = {}

    def fake_fit(V, F, dense=False, progress=None):
        seen["thread"] = threading.current_thread().name
        seen["n"] = len(V)
        for k in range(3):
            progress(k + 1, 3, "views")
        return SimpleNamespace(correspondences=truth.with_target(0, -1), confidence=np.full(38, 0.8),
                               forward=np.array([0.0, 0.0, 1.0]), up=np.array([0.0, 1.0, 0.0]), dense=None)

    monkeypatch.setattr(autofit, "FIT", fake_fit)
    main = MainThread()
    job = autofit.AutoFit(main.post)
    texts, done = [], []
    assert job.start(target, on_done=done.append)
    assert not job.start(target, on_done=done.append)          # one at a time
    main.run_until(lambda: done, after=lambda: texts.append(job.progress_text))
    assert seen["thread"] == "o3dface-autofit" and seen["n"] == len(target.V)
    assert "Auto-fit target-a: 3 / 3 views" in texts           # progress reached the main thread
    assert done[0].startswith("Auto-fit target-a: placed 37 / 38, median confidence 0.80; 37 shown as suggestions")
    s = target.session
    assert s.status(0) == "unpicked" and all(s.status(i) == "suggested" for i in range(1, 38))
    assert (s.c.target_vertices[1:] == truth.target_vertices[1:]).all()
    assert np.allclose(target.view_axes()[2], [0, 0, 1]) and job.running is None


def test_a_fit_error_is_one_line_and_changes_nothing(monkeypatch, target):
    class FitError(ValueError):
        pass

    def failing(V, F, dense=False, progress=None):
        raise FitError("no face found on target-a: pick 4 spread points, then Auto-suggest")

    monkeypatch.setattr(autofit, "FIT", failing)
    main = MainThread()
    done = []
    before = target.session.c
    autofit.AutoFit(main.post).start(target, on_done=done.append)
    main.run_until(lambda: done)
    assert done == ["no face found on target-a: pick 4 spread points, then Auto-suggest"]
    assert target.session.c is before and not target.session.suggested


def test_no_fit_module_says_so(monkeypatch, target):
    def missing(V, F, dense=False, progress=None):
        raise ImportError("No module named 'o3dface.correspondence.fit'")

    monkeypatch.setattr(autofit, "FIT", missing)
    main = MainThread()
    done = []
    autofit.AutoFit(main.post).start(target, on_done=done.append)
    main.run_until(lambda: done)
    assert done[0].startswith("Auto-fit is not available in this build")
