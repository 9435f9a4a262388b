"""The deformation worker: one thread that turns a requested frame into deformed targets.

The main thread calls `request(frame_data)` (latest request wins) and gets a `FrameResult`
back through `deliver` (the app wraps it in `post_to_main_thread`). The worker waits until the
main thread says the previous result was shown (`shown()`), so it never floods the GUI and the
frame rate is the rate the view really sustains. Rig rebuilds (a method change, a new pick) run
in a separate builder thread so a frame never waits for a factorisation.

Thread role: `_run` and `_build` are worker/builder threads and never touch widgets.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np

__all__ = ["FrameResult", "RetargetWorker"]


@dataclass
class FrameResult:
    """frame : FrameData shown.  source : (468, 3) source vertices or None.
    targets : list of (n, 3) float64 per target.  images : list of (h, w, 3) uint8 per view
    (source first) or None (the CPU path).  colors : list of (n, 3) float32 Gouraud vertex
    colours per view (the SceneWidget path) or None.  deform_ms / render_ms : time spent on all
    targets / drawing or shading all views.  others : per target, (positions (q, 3), colours
    (q, 3) float32 or None) of its other parts following the face, or None (one part).
    arkit : (52,) ARKit weights of the frame (o3dface.app.arkit_bars) or None; arkit_image : their
    bars picture (h, w, 3) uint8, or None where the picture is not to change this frame."""

    frame: object
    source: np.ndarray | None
    targets: list
    deform_ms: float
    images: list | None = None
    render_ms: float = 0.0
    colors: list | None = None
    others: list | None = None
    arkit: np.ndarray | None = None
    arkit_image: np.ndarray | None = None
    stamp: float = field(default_factory=time.perf_counter)


class RetargetWorker:
    """model : apps.model.AppModel.  deliver : callable(FrameResult), called in the worker."""

    def __init__(self, model, deliver, draw="cpu"):
        if draw not in ("cpu", "scene"):
            raise ValueError(f"unknown draw mode {draw!r}; known: cpu, scene")
        self.draw = draw
        self.model = model
        self.deliver = deliver
        self._cv = threading.Condition()
        self._pending = None
        self._busy_showing = False
        self._stop = False
        self._build_wanted = threading.Event()
        self.error = None
        self.version = 0
        self.arkit = None          # an o3dface.app.arkit_bars.ArkitBars, solved per frame when set
        self._thread = threading.Thread(target=self._run, name="o3dface-deform", daemon=True)
        self._builder = threading.Thread(target=self._build, name="o3dface-rig-builder", daemon=True)

    def start(self):
        self._thread.start()
        self._builder.start()
        self.rebuild()
        return self

    def stop(self):
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        self._build_wanted.set()

    def request(self, frame_data, snapshots=None):
        """Ask for a frame (main thread), drawn from view snapshots (o3dface.app.views.Snapshot, source
        first); a newer request replaces an unprocessed one."""
        with self._cv:
            self._pending = (frame_data, snapshots)
            self._cv.notify_all()

    def shown(self):
        """The main thread has put the last result on screen (main thread)."""
        with self._cv:
            self._busy_showing = False
            self._cv.notify_all()

    def rebuild(self):
        """Rebuild rigs that are out of date, in the builder thread (any thread)."""
        self._build_wanted.set()

    def _build(self):
        while True:
            self._build_wanted.wait()
            self._build_wanted.clear()
            if self._stop:
                return
            try:
                if self.model.rebuild_rigs():
                    self.version += 1     # the app re-requests the current frame on a new version
            except Exception as exc:  # a broken rig must not kill the app; the panel shows it
                self.error = f"rig build failed: {type(exc).__name__}: {exc}"

    def _run(self):
        while True:
            with self._cv:
                while not self._stop and (self._pending is None or self._busy_showing):
                    self._cv.wait(0.25)
                if self._stop:
                    return
                (fd, snaps), self._pending = self._pending, None
                self._busy_showing = True
            try:
                self.deliver(self.compute(fd, snaps))
            except Exception as exc:
                self.error = f"frame {getattr(fd, 'index', '?')}: {type(exc).__name__}: {exc}"
                with self._cv:
                    self._busy_showing = False

    def compute(self, fd, snapshots=None):
        """FrameResult for one FrameData (worker thread; also usable directly)."""
        from .views import render_snapshot

        m = self.model
        head = fd.head if fd is not None else None
        neutral = m.neutral
        disp = None if head is None or neutral is None else head - neutral
        arkit = bars = None                  # ARKit weights and their picture (not in deform_ms)
        if self.arkit is not None:
            arkit = self.arkit.weights(head, neutral, getattr(fd, "index", 0), getattr(fd, "pose", None))
            bars = self.arkit.picture(arkit)
        t0 = time.perf_counter()
        targets = list(m.targets)            # the main thread may swap one (another part chosen)
        out = [t.deform(disp) for t in targets]
        moved = [t.follow(V) for t, V in zip(targets, out)]
        t1 = time.perf_counter()
        images = colors = None
        others = [None if P is None else (P, None) for P in moved]
        if snapshots is not None:
            shapes = [head if head is not None else snapshots[0].V, *out]
            if self.draw == "scene":
                from .scene_views import shade

                # a view whose mesh changed since (another part chosen) gets None and skips this frame
                colors = [shade(V, s.F, s.cam, s.color) if len(V) == len(s.V) else None
                          for s, V in zip(snapshots, shapes)]
                others = [None if P is None or s.others_F is None or len(P) != s.others_n
                          else (P, shade(P, s.others_F, s.cam, s.others_color))
                          for s, P in zip(snapshots[1:], moved)]
            else:
                cloud = getattr(fd, "cloud", None)
                parts = [None, *moved]
                images = [render_snapshot(s, V, cloud if k == 0 else None, others=parts[k]) if len(V) == len(s.V)
                          else None for k, (s, V) in enumerate(zip(snapshots, shapes))]
        return FrameResult(fd, head, out, (t1 - t0) * 1e3, images, (time.perf_counter() - t1) * 1e3, colors, others,
                           arkit, bars)
