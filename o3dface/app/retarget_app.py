"""`o3dface app`: live side-by-side retargeting and the 38-point correspondence picker.

Left: the tracked 468-vertex source face (shaded or wireframe, optionally over the frame's
point cloud, the colour frame as an inset). Right: every target, deformed every frame.
Side panel: recording, method, picking, files, view and performance sections.

    o3dface app                                  # the embedded sample recording + both targets
    o3dface app --recording take/ --target head.obj --correspondences head.json
    xvfb-run -a o3dface app --measure 20         # play 20 s, print where the time goes

Threads: the recording is read and tracked in a worker (o3dface.app.sources.TrackedRecording), the
targets are deformed in another (o3dface.app.worker.RetargetWorker), rigs are rebuilt in a third;
only the main thread touches widgets, through `post_to_main_thread`.

Test hook: with O3DFACE_APP_STATE=<path> the app writes a JSON state (frame, picks, camera
matrices and widget rectangles) after every shown frame (at most 4 a second), pick and save.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from .actions import memory_report
from .arkit_bars import ArkitActions
from .files_panel import FileActions
from .launch import BACKENDS, ensure_screen, leave, resolve_renderer, select_backend, stop_xvfb
from .part_chooser import PartChooser
from .people_chooser import PeopleChoice, PeopleChooser
from .picking_actions import PickingActions
from .playback import PlaybackLoop

__all__ = ["main", "RetargetApp"]

TITLE = "o3dface"


def _parser():
    p = argparse.ArgumentParser(prog="o3dface app", description=__doc__.split("\n\n")[0])
    p.add_argument("--recording", help="a recording o3dface.capture reads (image folder, .bag, .mkv, video, "
                                       "landmark file); default: the embedded sample recording")
    p.add_argument("--camera", metavar="N|FILE", help="track a live colour webcam (0, 1, ...), or a video file "
                                                     "played as a camera, instead of a recording")
    p.add_argument("--face", metavar="auto|P2", default=None,
                   help="the performer: auto (the frontal face that talks and stays longest; a camera's first "
                        "3 s; the default for a video or camera) or a person `o3dface faces` lists")
    p.add_argument("--target", action="append", default=[], help="a target mesh (repeatable); default: "
                                                                 "the two sample targets")
    p.add_argument("--part", help="the head part of multi-part targets (default: found: the part the "
                                  "points lie on, else the largest skin-like part near the top)")
    p.add_argument("--correspondences", action="append", default=[],
                   help="correspondence JSON for each --target, in order (made if missing)")
    p.add_argument("--picks-dir", help="where edited sample-target correspondences are saved "
                                       "(default: <cache>/correspondences)")
    p.add_argument("--method", default=None, help="starting method label (see the Method section; default: the first, o3dface.deform.DEFAULT)")
    p.add_argument("--synthetic", action="store_true",
                   help="play the sample expressions on the canonical mesh instead of a tracked recording")
    p.add_argument("--out", default="o3dface-out", help="folder for exported sequences and screenshots")
    p.add_argument("--size", default="1280x800", help="window size WxH in pixels")
    p.add_argument("--measure", type=float, default=0.0, metavar="SECONDS",
                   help="play for SECONDS, print the frame rate and where the time goes, then quit")
    p.add_argument("--paused", action="store_true", help="start paused")
    p.add_argument("--no-fit", action="store_true",
                   help="do not fit a --target that has no correspondence file when the app opens it (default: "
                        "fitted automatically and saved to <out>/<name>/<name>.correspondences.json, as retarget does)")
    p.add_argument("--renderer", default="auto", choices=("auto", "scene", "cpu"),
                   help="scene: Open3D's renderer (SceneWidgets, meshes updated in place; the GPU on a "
                        "desktop); cpu: ray-cast on the CPU into image widgets; auto (default): scene "
                        "where this Open3D can update meshes in place, else cpu")
    p.add_argument("--backend", default="auto", choices=BACKENDS,
                   help="Filament's graphics API: auto (default): OpenGL where Vulkan has only a software "
                        "device (Mesa's lavapipe before 23.1 grows about 1 MB per drawn frame), else "
                        "Open3D's own choice (Vulkan)")
    p.add_argument("--report-memory", action="store_true",
                   help="with --measure: sample the process's memory (RSS) every 5 s and report it")
    p.add_argument("--render-scale", default="auto",
                   help="--renderer cpu only: rendered pixels per screen pixel (below 1 is faster), or "
                        "'auto' (default): start at 1 and lower it while drawing takes over 50 ms a frame")
    return p


def main(argv=None):
    from o3dface.cli import UserError

    args = _parser().parse_args(argv)
    xvfb = ensure_screen(args, UserError)
    from .model import DEFAULT_LABEL, METHODS, AppModel

    args.method = args.method or DEFAULT_LABEL
    if args.method not in METHODS:
        raise UserError(f"unknown method {args.method!r}; known: {', '.join(METHODS)}")
    if args.correspondences and len(args.correspondences) > len(args.target):
        raise UserError("--correspondences needs one --target per file")
    try:
        w, h = (int(x) for x in args.size.lower().split("x"))
    except ValueError:
        raise UserError(f"--size must look like 1280x800, got {args.size!r}") from None
    try:
        model = AppModel.from_args(args.target, args.correspondences, picks_dir=args.picks_dir, part=args.part)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    model.method = args.method
    player, title = _open_player(args, UserError)
    if args.render_scale != "auto":
        try:
            args.render_scale = float(args.render_scale)
        except ValueError:
            raise UserError(f"--render-scale must be 'auto' or a number, got {args.render_scale!r}") from None
        if not 0.1 <= args.render_scale <= 2.0:
            raise UserError(f"--render-scale must be between 0.1 and 2, got {args.render_scale}")
    backend = select_backend(args.backend)
    app = RetargetApp(model, player, title, out=Path(args.out), size=(w, h), measure=args.measure,
                      paused=args.paused, render_scale=args.render_scale, renderer=resolve_renderer(args.renderer),
                      report_memory=args.report_memory, backend=backend, on_exit=lambda: stop_xvfb(xvfb),
                      fit_on_open=not args.no_fit)
    code = app.run()
    leave(code, xvfb)


def _open_player(args, UserError):
    from .sources import ExpressionSource, TrackedRecording

    if args.synthetic:
        return ExpressionSource(), "sample expressions on the canonical mesh (no tracking)"
    if args.camera is not None:
        if args.recording:
            raise UserError("give --recording or --camera, not both")
        args.recording = f"camera:{args.camera}"
    from o3dface.tracking.people import parse_person

    if args.face not in (None, "auto") and not parse_person(args.face):
        raise UserError(f"--face must be auto or a person P1, P2, ... (o3dface faces lists them), got {args.face!r}")
    path = args.recording
    if path is None:
        try:
            from o3dface.sample.recording import ensure_sample_recording
        except ImportError:
            print("o3dface app: the sample recording module is not available; playing the sample "
                  "expressions on the canonical mesh instead", file=sys.stderr)
            return ExpressionSource(), "sample expressions (no recording available)"
        print("o3dface app: opening the sample recording (made on first use, about a minute)", file=sys.stderr)
        path = ensure_sample_recording()
    try:
        rec = TrackedRecording(path, face=args.face)
    except ImportError as exc:
        raise UserError(f"cannot read recordings here: {exc}") from None
    except ValueError as exc:
        raise UserError(str(exc)) from None
    return rec.start(), f"{Path(str(path)).name} (tracked live)"


class RetargetApp(PlaybackLoop, PickingActions, PartChooser, PeopleChooser, FileActions, ArkitActions):
    """The window (its frame loop in apps.playback, the picker in apps.picking_actions, the
    part chooser in apps.part_chooser, the Files section in apps.files_panel). model : apps.model.AppModel.  player : ExpressionSource | TrackedRecording."""

    def __init__(self, model, player, source_title, out, size=(1280, 800), measure=0.0, paused=False,
                 render_scale=1.0, renderer="scene", report_memory=False, backend=None, on_exit=None,
                 fit_on_open=True):
        self.model = model
        self.fit_on_open = bool(fit_on_open)
        self._fit_queue = []
        self._created = time.perf_counter()
        self.fit_on_open_s = {}        # {target: seconds from the window's creation to its fit on open}
        self.player = player
        self.people_choice = PeopleChoice(player)     # the People section (apps.people_chooser)
        self.source_title = source_title
        self.out = Path(out)
        self.size = size
        self.measure = float(measure)
        self.start_paused = paused
        self.renderer = renderer
        self.backend = backend     # Filament's graphics API as chosen by launch.select_backend, in words
        self.report_memory = bool(report_memory)
        self.memory = []              # (seconds since start, RSS MB), every MEMORY_EVERY_S
        self.on_exit = on_exit
        self._last_inset = None
        self.auto_scale = render_scale == "auto" and renderer == "cpu"
        self.render_scale = 1.0 if render_scale == "auto" else float(render_scale)
        self.state_path = os.environ.get("O3DFACE_APP_STATE")
        self.n_frames = max(len(player), 1) if not hasattr(player, "expected") else (player.expected or 1)
        self.stats = {"interval": [], "apply": [], "deform": [], "render": [], "track": []}
        self._last_shown = None
        self._last_state = 0.0
        self._requested = (None, None, None)
        self._current = None
        self._message = ""
        self._last_pick = None
        self._saved = None
        self._screenshot = None        # the last screenshot written
        self._inset_rgb = None
        self._neutral_frame = None
        self._want_redraw = True
        self._changed_at = 0.0         # when something visible last changed (perf_counter)
        self._deferred = []

    # ---- building ------------------------------------------------------------------------
    def run(self):
        import open3d.visualization.gui as gui

        from o3dface.correspondence.session import PlaybackClock

        from .panel import build_panel
        from .views import FaceView
        from .worker import RetargetWorker

        self.gui = gui
        app = gui.Application.instance
        app.initialize()
        self.window = win = app.create_window(TITLE, *self.size)
        em = win.theme.font_size
        self.em = em
        Vs, Fs = self.model.source
        kw = dict(on_pick=self.later(self._on_pick), on_camera=self._on_camera, scale=self.render_scale)
        if self.renderer == "scene":
            from .scene_views import SceneFaceView

            def View(name, V, F, **k):
                return SceneFaceView(name, V, F, win, **k)
        else:
            View = FaceView
        self.source_view = View("source", Vs, Fs, color=(0.62, 0.74, 0.86), **kw)
        self.target_views = [View(t.name, t.V, t.F, axes=t.view_axes(), **kw) for t in self.model.targets]
        self.views = [self.source_view, *self.target_views]
        for v in self.views:
            win.add_child(v.widget)
            v.on_input = self.settle
        import open3d as o3d

        self.inset = gui.ImageWidget(o3d.geometry.Image(np.zeros((90, 120, 3), np.uint8)))
        self.inset.visible = False
        win.add_child(self.inset)
        self._build_part_choosers()
        looks_notes = []
        for t, v in zip(self.model.targets, self.target_views):     # materials and textures (o3dface.app.looks)
            pieces, found = t.looks()
            v.set_looks(pieces)
            looks_notes += [f"{t.name}: {n}" for n in found]
        self.panel, self.w = build_panel(gui, self, em)
        win.add_child(self.panel)
        win.set_on_layout(self._on_layout)
        win.set_on_close(self._on_close)
        win.set_on_key(self._on_key)
        self._ctrl = False
        self.clock = PlaybackClock(max(len(self.player), 0), self.player.fps, loop=True)
        self.w["method"].selected_text = self.model.method
        if getattr(self.player, "neutral", None) is not None and not hasattr(self.player, "tracker"):
            self.model.neutral = np.asarray(self.player.neutral, np.float64)
        self.worker = RetargetWorker(self.model, self._deliver, draw=self.renderer)
        self.worker.arkit, self.arkit.fps = self.arkit, float(self.player.fps or 30.0)   # o3dface.app.arkit_bars
        self.worker.start()
        from .autofit import AutoFit

        self.autofit = AutoFit(lambda fn: app.post_to_main_thread(win, lambda: self._guard(fn)))
        notes = [t.note for t in self.model.targets if t.note] + looks_notes
        if self.fit_on_open:                 # apps.fit_on_open: a target with no correspondences
            from .fit_on_open import targets_to_fit

            self._fit_queue, lines = targets_to_fit(self.model, self.out)
            notes += lines
            self.worker.rebuild()
        self._message = "; ".join(notes)
        self._refresh_picking()
        self._fit_next_on_open()
        if not self.start_paused:            # --measure --paused: an idle window
            self.clock.play()
        self._t_start = time.perf_counter()
        win.set_on_tick_event(self._on_tick_event)
        app.run()
        self._shutdown()
        return 0

    def _fit_next_on_open(self):
        """Start the fit of the next target queued on open (main thread); one at a time."""
        while self._fit_queue:
            t = self._fit_queue[0]
            if t not in self.model.targets:           # another part was chosen as its face meanwhile
                self._fit_queue.pop(0)
                continue
            if not self.autofit.start(t, on_done=lambda msg, t=t: self._fit_on_open_done(t, msg), dense=True):
                return                                # a fit the user started runs: after it
            self._fit_queue.pop(0)
            self._message = f"{t.name}: no correspondence file: fitting it automatically (--no-fit turns this off)"
            self._refresh_picking()
            return

    def _fit_on_open_done(self, t, message):
        from .fit_on_open import keep_fit

        line = keep_fit(t, self.out, message)
        self.fit_on_open_s[t.name] = round(time.perf_counter() - self._created, 1)
        print(f"o3dface app: {line}", file=sys.stderr, flush=True)
        if t is self.target and Path(t.path).is_file():           # in view; the status line is further down
            from .actions import wrap_status

            self.w["file_label"].text = wrap_status(f"fitted, saved to {t.path}", 44, 3)
            self.window.set_needs_layout()                        # the label grew: the sections below move
        self._autofit_done(t, line)                               # and the next queued fit starts

    def _shutdown(self):
        self.worker.stop()
        if hasattr(self.player, "stop"):
            self.player.stop()
        if self.on_exit is not None:
            self.on_exit()

    def later(self, fn):
        """Wrap a widget callback so it runs at the start of the next loop pass (main thread).

        Widget callbacks fire while ImGui builds the frame; changing the scene or its labels
        from there stopped the window from drawing again here, so the work waits one pass.
        """
        def queued(*args):
            self._deferred.append((fn, args))
        return queued

    def _on_tick_event(self):
        if self._deferred:
            while self._deferred:
                fn, args = self._deferred.pop(0)
                self._guard(fn, *args)
            self.redraw_soon()             # a button's label or a view changed
        return bool(self._tick())

    def _on_layout(self, ctx):
        gui = self.gui
        r = self.window.content_rect
        pw = int(min(24 * self.em, r.width * 0.4))
        vw = (r.width - pw) // len(self.views)
        for k, v in enumerate(self.views):
            v.widget.frame = gui.Rect(r.x + k * vw, r.y, vw, r.height)
        self.panel.frame = gui.Rect(r.x + len(self.views) * vw, r.y, r.width - len(self.views) * vw, r.height)
        self._layout_part_choosers(ctx)
        iw = int(min(vw * 0.45, 12 * self.em))
        self.inset.frame = gui.Rect(r.x + 4, r.y + r.height - int(iw * 0.75) - 4, iw, int(iw * 0.75))
        if not getattr(self, "_framed", False):      # frame the faces once the widgets have sizes
            self._framed = True
            for v in self.views:
                v.reset_camera()
        elif self.renderer == "scene":
            for v in self.views:
                v._apply_camera()                    # the aspect follows the widget

    def _on_key(self, event):
        """Space play/pause, Left/Right step, Ctrl+Z undo, Ctrl+Y redo, Ctrl+S save."""
        gui = self.gui
        self.settle()
        K = gui.KeyName
        if event.key in (K.LEFT_CONTROL, K.RIGHT_CONTROL):
            self._ctrl = event.type == gui.KeyEvent.Type.DOWN
            return False
        if event.type != gui.KeyEvent.Type.DOWN:
            return False
        if self._ctrl:
            action = {K.Z: self._on_undo, K.Y: self._on_redo, K.S: self._on_save}.get(event.key)
        else:
            action = {K.SPACE: self._on_play, K.LEFT: lambda: self._on_step(-1),
                      K.RIGHT: lambda: self._on_step(1)}.get(event.key)
        if action is None:
            return False
        self.later(action)()
        return True

    def _on_close(self):
        """Window closed: everything is autosaved already; leave with code 0 (not Open3D's
        teardown crash)."""
        self._shutdown()
        leave(0)
        return True

    # ---- view ----------------------------------------------------------------------------
    def _on_wireframe(self, on):
        self.source_view.set_wireframe(on)

    def _on_cloud(self, on):
        self.source_view.set_show_cloud(on)

    def _on_link(self, on):
        if on:
            for v in self.target_views:
                v.follow(self.source_view)

    def _on_camera(self, view):
        if self.w["link"].checked:
            for o in self.views:
                if o is not view:
                    o.follow(view)

    def _on_reset_cameras(self):
        for v in self.views:
            v.reset_camera()

    # ---- method --------------------------------------------------------------------------
    def _on_method(self, text, index):
        self.model.method = text
        self.worker.rebuild()

    def _on_controls(self, text, index):
        from .model import CONTROLS

        for t in self.model.targets:
            t.controls = CONTROLS[text]
        self.worker.rebuild()
        self._message = f"controls: {text}"

    def _on_sigma(self, value):
        self.model.sigma = float(value)
        if self.model.method_spec()[0].startswith("rbf"):
            self.worker.rebuild()

    # ---- measuring and the test hook -----------------------------------------------------
    def summary(self):
        st = self.stats
        med = lambda a: round(float(np.median(a)), 2) if a else None   # noqa: E731
        iv = st["interval"][5:] or st["interval"]
        return {"frames_shown": len(st["apply"]), "median_frame_interval_ms": med(iv),
                "fps": round(1e3 / float(np.median(iv)), 2) if iv else None,
                "median_main_thread_update_ms": med(st["apply"]), "median_deform_ms_all_targets": med(st["deform"]),
                "median_render_ms_all_views": med(st["render"]), "render_scale": self.render_scale,
                "median_tracking_ms": med(st["track"]), "recording_fps": self.player.fps,
                "targets": [f"{t.name} ({len(t.V)} vertices)" for t in self.model.targets],
                "method": self.model.method, "window": list(self.size), "renderer": self.renderer,
                "backend": self.backend, **({"fit_on_open_s": self.fit_on_open_s} if self.fit_on_open_s else {}),
                **({"memory": memory_report(self.memory)} if self.report_memory else {})}

    def _report_measure(self):
        print(json.dumps(self.summary()))          # one line: Open3D logs to stdout too
        sys.stdout.flush()

    def _write_state(self):
        from o3dface import atomic

        self._last_state = time.perf_counter()

        def rect(wd):
            f = wd.frame
            return [f.x, f.y, f.width, f.height]
        views = {}
        for v in self.views:
            K, E = v.matrices()
            views[v.name] = {"rect": rect(v.widget), "K": K.tolist(), "E": E.tolist()}
        s = self.target.session
        res = self._current
        state = {"frame": None if res is None else int(res.frame.index),
                 "frames_shown": len(self.stats["apply"]), "available": len(self.player),
                 "active_target": self.target.name, "selected": int(s.selected),
                 "selected_name": s.names[s.selected], "progress": s.progress,
                 "last_pick": self._last_pick, "saved": self._saved, "screenshot": self._screenshot, "message": self._message,
                 "method": self.model.method, "views": views, "wireframe": self.source_view.wireframe,
                 "parts": {t.name: t.part for t in self.model.targets if t.part is not None},
                 "drawn": {v.name: {"parts": sorted({p.part for p in v.pieces}),
                                    "textured": sorted({p.part for p in v.pieces if p.uv is not None
                                                        and p.look.image is not None})} for v in self.target_views},
                 "people": self._people_state(rect),
                 "part_widgets": {self.model.targets[k].name: rect(cb) for k, cb in self.part_combos.items()},
                 "widgets": {k: rect(self.w[k]) for k in ("save", "play", "list", "undo", "suggest", "target", "wire", "autofit",
                                                            "screenshot", "export_seq", "arkit_image",
                                                            "arkit_stream", "arkit_url")},
                 "arkit": {"weights": None if self.arkit.last is None else self.arkit.last.round(4).tolist(),
                           "builds": self.arkit.builds, "sent": self.arkit.sent, "status": self.arkit.status()},
                 "summary": self.summary()}
        atomic.write_json(self.state_path, state)


if __name__ == "__main__":
    sys.exit(main())
