"""The app's frame loop, mixed into the window (o3dface.app.retarget_app.RetargetApp): the tick that
requests frames from the deformation worker, showing each result, the frame-rate readout, the
CPU path's automatic render scale, and the Recording section's play / step / scrub / loop /
set-neutral actions over `o3dface.correspondence.session.PlaybackClock`.

The window provides `player`, `model`, `clock`, `worker`, `views`, `source_view`, `inset`, `w`,
`window`, `gui`, `stats`, `memory`, `measure`, `report_memory`, `auto_scale`, `render_scale`,
`state_path` and `_write_state`, `_report_measure`, `_shutdown`.

Thread role: main thread, except `_deliver` (called in the deformation worker; it only posts
to the main thread).
"""

from __future__ import annotations

import time

import numpy as np

from .actions import rss_mb, wrap_status
from .launch import leave

__all__ = ["PlaybackLoop"]


class PlaybackLoop:
    """Tick, show, measure; the Recording section's actions."""

    def _deliver(self, result):
        """Worker thread: hand a result to the main thread."""
        self.gui.Application.instance.post_to_main_thread(self.window, lambda: self._guard(self._apply, result))

    def _guard(self, fn, *args):
        """Run a main-thread callback; an unexpected error becomes one status line, not a dead view."""
        try:
            return fn(*args)
        except Exception as exc:  # noqa: BLE001 - shown to the user and printed, never silent
            import traceback

            traceback.print_exc()
            self._message = f"{type(exc).__name__}: {exc}"

    def _tick(self):
        self._poll_people()            # the People section fills once the tracked source has looked
        p = self.player
        n = len(p)
        if n != self.clock.n_frames:
            self.clock.set_available(n)
            self.w["scrub"].set_limits(0, max(n - 1, 1))
        if self.model.neutral is None and getattr(p, "neutral", None) is None and hasattr(p, "tracker"):
            tr = p.tracker
            if tr is not None and tr.neutral is not None:
                self.model.neutral = np.asarray(tr.neutral, np.float64).copy()
        if n:
            i = self.clock.frame
            key = (i, self.worker.version, id(self.model.neutral), tuple(v.version for v in self.views),
                   tuple(v.image_size() for v in self.views))
            if key != self._requested:
                self._requested = key
                self.worker.request(p.frame(i), [v.snapshot() for v in self.views])
        now = time.perf_counter() - self._t_start
        if self.report_memory and (not self.memory or now - self.memory[-1][0] >= self.MEMORY_EVERY_S):
            self.memory.append((round(now, 1), round(rss_mb(), 1)))
        if self.measure and now > self.measure:
            self._report_measure()
            self._shutdown()
            leave(0)
        if self._want_redraw:          # returning True is what reliably redraws the window here
            self._want_redraw = False
            return True
        # a change shows one drawn frame late on this renderer (see SETTLE_S): while nothing
        # else redraws (paused), draw a few more frames after the last change
        return not self.clock.playing and time.perf_counter() - self._changed_at < self.SETTLE_S

    def settle(self):
        """Main thread: an input event (its own redraw is coming): paused, keep drawing for
        SETTLE_S after it, so that what it changed inside the window (a list opening, a hover)
        is presented too."""
        self._changed_at = time.perf_counter()

    def redraw_soon(self):
        """Main thread: something visible changed; draw it (and, paused, settle: SETTLE_S)."""
        self._want_redraw = True
        self._changed_at = time.perf_counter()
        self.window.post_redraw()

    def _apply(self, res):
        """Main thread: show one FrameResult."""
        t0 = time.perf_counter()
        try:
            self._current = res
            fd = res.frame
            shapes = [res.source if res.source is not None else self.source_view.V, *res.targets]
            parts = [None, *(res.others or [None] * len(res.targets))]
            if res.images is not None:
                for v, V, img, o in zip(self.views, shapes, res.images, parts):
                    v.show(V, img, None if o is None else o[0])
            elif res.colors is not None:
                cloud = getattr(fd, "cloud", None)
                for k, (v, V, C) in enumerate(zip(self.views, shapes, res.colors)):
                    if k == 0:
                        v.show(V, C, cloud)
                    else:
                        v.show(V, C, None, parts[k])
            if getattr(fd, "color", None) is not None and fd.index != self._last_inset:
                from .launch import widget_image

                self._last_inset = fd.index            # a new texture only for a new frame
                self._inset_rgb = fd.color             # for the screenshot
                self.inset.update_image(widget_image(fd.color))
                self.inset.visible = True
            now = time.perf_counter()
            if self._last_shown is not None:
                self.stats["interval"].append((now - self._last_shown) * 1e3)
            self._last_shown = now
            self.stats["deform"].append(res.deform_ms)
            self.stats["render"].append(res.render_ms)
            if self.auto_scale:
                self._adapt_render_scale()
            if getattr(fd, "track_ms", 0):
                self.stats["track"].append(fd.track_ms)
            if res.arkit is not None:
                self._show_arkit(res.arkit_image)      # o3dface.app.arkit_bars.ArkitActions
            self._update_labels(fd)
            self.redraw_soon()
        finally:
            self.stats["apply"].append((time.perf_counter() - t0) * 1e3)
            self.worker.shown()
        if self.state_path and time.perf_counter() - self._last_state > 0.25:
            self._write_state()

    MEMORY_EVERY_S = 5.0
    # Measured here (Filament on software Vulkan, Xvfb): the window presents the frame drawn
    # before the last one, so a single redraw after a change left a paused window one change
    # behind until the pointer moved. Paused, the window keeps drawing this long after a change.
    SETTLE_S = 0.6
    RENDER_BUDGET_MS = 50.0     # drawing all views; the rest of a frame is the window's own redraw
    MIN_AUTO_SCALE = 0.5        # below this, labels and markers get hard to read

    def _adapt_render_scale(self):
        """'auto' render scale: every 10 drawn frames, move the scale so that drawing the views
        takes about RENDER_BUDGET_MS (time goes with pixels, i.e. with scale squared)."""
        r = self.stats["render"]
        if len(r) % 10 or len(r) < 10:
            return
        m = float(np.median(r[-10:]))
        if m <= 0:
            return
        if m > self.RENDER_BUDGET_MS or (m < 0.5 * self.RENDER_BUDGET_MS and self.render_scale < 1.0):
            new = self.render_scale * np.sqrt(0.9 * self.RENDER_BUDGET_MS / m)
            new = float(np.clip(new, self.MIN_AUTO_SCALE, 1.0))
            if abs(new - self.render_scale) > 0.05 * self.render_scale:
                self.render_scale = new
                for v in self.views:
                    v.scale = new

    def _update_labels(self, fd):
        w = self.w
        idx = getattr(fd, "index", 0)
        w["frame_label"].text = f"frame {idx + 1} / {len(self.player)}" + (f"  {fd.reason}" if fd.reason else "")
        w["play"].text = "Pause" if self.clock.playing else "Play"   # also after autoplay / loop end
        if self.clock.playing:            # leave the slider alone while the user scrubs
            w["scrub"].int_value = int(idx)
        st = self.stats
        med = lambda a: float(np.median(a[-30:])) if a else float("nan")   # noqa: E731
        fps = 1e3 / med(st["interval"]) if st["interval"] else 0.0
        w["perf"].text = (f"track {med(st['track']):.0f} ms  deform {med(st['deform']):.1f} ms  "
                          f"draw {med(st['render']):.0f} ms  {fps:.1f} fps")
        errs = self.model.errors() + [e for e in (self.worker.error, getattr(self.player, "error", None)) if e]
        w["status"].text = wrap_status(self._message + ("  " if self._message and errs else "") + "; ".join(errs))
        if self.autofit.running:
            w["pick_hint"].text = self.autofit.progress_text

    # ---- recording -----------------------------------------------------------------------
    def _on_play(self):
        self.w["play"].text = "Pause" if self.clock.toggle() else "Play"

    def _on_step(self, k):
        self.clock.step(k)
        self.w["play"].text = "Play"

    def _on_scrub(self, value):
        self.clock.seek(int(value))

    def _on_loop(self, on):
        self.clock.loop = bool(on)

    def _on_set_neutral(self):
        res = self._current
        if res is not None and res.source is not None:
            self.model.neutral = np.asarray(res.source, np.float64).copy()
            self._neutral_frame = res.frame.index
            self._message = f"neutral set on frame {res.frame.index + 1}"
