"""The Picking section's actions and the pick wiring, mixed into the window
(o3dface.app.retarget_app.RetargetApp): choosing the active target and the control point, a click on
a view (`OrbitMouse` casts it as a ray and calls `_on_pick` with the vertex), undo / redo /
clear, Auto-suggest / Accept, and Auto-fit (o3dface.app.autofit.AutoFit, in a worker). The editing
itself lives in `o3dface.correspondence.session.PickingSession`; this only wires widgets to it
and redraws the markers.

The window provides `model`, `views`, `source_view`, `target_views`, `worker`, `autofit`, `w`,
`window`, `state_path`, `_message`, `_last_pick` and `_write_state`, `redraw_soon`.

Thread role: main thread (Auto-fit's result arrives through `post_to_main_thread`).
"""

from __future__ import annotations

import numpy as np

from .actions import button_states

__all__ = ["PickingActions"]


class PickingActions:
    """The picker: active target, selected point, picks and their edits."""

    @property
    def target(self):
        return self.model.targets[self.model.active]

    def _on_target(self, text, index):
        self.model.active = int(index)
        self._refresh_picking()

    def _on_row(self, text, is_double):
        i = self.w["list"].selected_index
        if 0 <= i < len(self.target.session):
            self.target.session.select(i)
            self._refresh_picking(keep_list=True)
            if self.state_path:
                self._write_state()

    def _on_pick(self, view, vertex):
        from o3dface.correspondence import CorrespondenceError

        s = self.target.session
        try:
            if view is self.source_view:
                s.pick_source(vertex)
                side = "source"
            else:
                k = self.target_views.index(view)
                if k != self.model.active:
                    self.model.active = k
                    self.w["target"].selected_index = k
                    s = self.target.session
                s.pick_target(vertex)
                side = "target"
        except CorrespondenceError as exc:
            self._message = str(exc)
            return
        name = s.names[s.selected]
        self._last_pick = {"view": view.name, "side": side, "vertex": int(vertex), "point": name,
                           "index": int(s.selected)}
        self._message = f"{name}: {side} vertex {vertex}"
        if side == "target":
            s.select_next_unpicked() if s.n_picked < len(s) else None
        self._after_edit()

    def _after_edit(self):
        self.worker.rebuild()
        self._refresh_picking()
        if self.state_path:
            self._write_state()

    def _refresh_picking(self, keep_list=False):
        from o3dface.controls import REGION_COLORS

        s = self.target.session
        c = s.c
        mark = {"picked": "[x]", "suggested": "[?]", "unpicked": "[ ]"}
        if not keep_list:
            self.w["list"].set_items([f"{mark[s.status(i)]} {i + 1:02d} {c.names[i]} ({c.regions[i][0].upper()})"
                                      for i in range(len(c))])
            self.w["list"].selected_index = s.selected
        self.w["progress"].text = s.progress
        colors = np.array([REGION_COLORS[r] for r in c.regions])
        sel = s.selected
        self.source_view.set_markers(c.source_vertices, colors, selected=sel, labels={sel: c.names[sel]})
        for k, (t, v) in enumerate(zip(self.model.targets, self.target_views)):
            tc = t.session.c
            tcol = np.array([REGION_COLORS[r] for r in tc.regions])
            for i in t.session.suggested:
                tcol[i] = tcol[i] * 0.45 + 0.55   # pale: a suggestion not yet accepted
            if k == self.model.active:
                v.set_markers(tc.target_vertices, tcol, selected=sel, labels={sel: tc.names[sel]})
            else:
                v.set_markers(tc.target_vertices, tcol)
        for key, on in button_states(s, autofit_running=bool(self.autofit.running)).items():
            self.w[key].enabled = on
        self.w["pick_hint"].text = (self.autofit.progress_text if self.autofit.running
                                    else f"{c.names[sel]}: click it on {self.target.name}")
        self.redraw_soon()

    def _edit(self, fn):
        from o3dface.correspondence import CorrespondenceError

        try:
            fn(self.target.session)
        except (CorrespondenceError, ValueError) as exc:
            self._message = str(exc)
        self._after_edit()

    def _on_undo(self):
        self._edit(lambda s: self._say_step("undid", s, s.undo()))

    def _on_redo(self):
        self._edit(lambda s: self._say_step("redid", s, s.redo()))

    def _say_step(self, verb, s, done):
        self._message = f"{verb}: {s.names[s.selected]} ({s.status(s.selected)})" if done else f"nothing to {verb[:-1]}"

    def _on_autofit(self):
        """Fit the active target automatically in a worker (issue 9's fit); results arrive as
        suggestions to accept or correct."""
        t = self.target
        if not self.autofit.start(t, on_done=lambda msg: self._autofit_done(t, msg),
                                  dense=t.controls == "dense"):
            self._message = f"Auto-fit is already running on {self.autofit.running}"
            return
        self._message = f"Auto-fit {t.name}: running (the picker stays usable)"
        self._refresh_picking()

    def _autofit_done(self, t, message):
        self._message = message
        if t not in self.model.targets:                  # another part was chosen as the face meanwhile
            self._message = f"{message} (for part {t.part!r}: shown when it is the face again)"
        else:
            k = self.model.targets.index(t)
            self.target_views[k].set_axes(t.view_axes())     # the fit says where the face looks
        self._after_edit()
        self._fit_next_on_open()                             # a target queued on open waits for this one

    def _on_clear(self):
        self._edit(lambda s: s.clear())

    def _on_clear_all(self):
        self._edit(lambda s: s.clear_all())

    def _on_suggest(self):
        def go(s):
            n = s.suggest()
            self._message = f"suggested {n} points: accept or re-pick each"
        self._edit(go)

    def _on_accept(self):
        self._edit(lambda s: (s.accept(), s.select_next_unpicked()))

    def _on_accept_all(self):
        self._edit(lambda s: s.accept_all())
