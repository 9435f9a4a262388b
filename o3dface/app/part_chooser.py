"""The part chooser, mixed into the window (o3dface.app.retarget_app.RetargetApp): a combo over the top
edge of each target view whose file has several parts (a character: face, eyes, teeth, ...),
listing the parts with the one `o3dface.mesh.load_scene` found as the head selected. Choosing
another part makes it the face (`AppModel.choose_part`): the view shows that part, the picker
and the rig work on it (its own correspondences: the old part's are not valid on it, the
status line says so and Auto-fit is one click away), and the other parts follow it in the view
and in the exported glTF.

The window provides `gui`, `window`, `em`, `model`, `target_views`, `w`, `_message`, `later`,
`_after_edit`, `_refresh_picking`.

Thread role: main thread.
"""

from __future__ import annotations

__all__ = ["PartChooser"]


class PartChooser:
    """One part combo per multi-part target view."""

    def _build_part_choosers(self):
        """The combos, and every multi-part target view shows its other parts."""
        gui = self.gui
        for t, v in zip(self.model.targets, self.target_views):
            if t.other_parts() is not None:
                v.set_others(t.other_parts())
        self.part_combos = {}
        for k, t in enumerate(self.model.targets):
            if len(t.parts) < 2:
                continue
            cb = gui.Combobox()
            for name in t.parts:
                cb.add_item(name)
            cb.selected_text = t.part
            cb.background_color = gui.Color(0, 0, 0, 0)      # no band under it over the view
            cb.tooltip = "the part that is the face (picked and deformed); the others follow it"
            cb.set_on_selection_changed(self.later(lambda text, index, k=k: self._on_part(k, text)))
            self.window.add_child(cb)
            self.part_combos[k] = cb

    def _layout_part_choosers(self, ctx):
        gui = self.gui
        for k, cb in self.part_combos.items():
            f = self.target_views[k].widget.frame
            h = cb.calc_preferred_size(ctx, gui.Widget.Constraints()).height
            cb.frame = gui.Rect(f.x + 4, f.y + 4, int(min(f.width - 8, 11 * self.em)), h)

    def _on_part(self, k, part):
        """Make `part` target k's face (main thread, from the combo)."""
        try:
            msg = self.model.choose_part(k, part, on_change=None)
        except ValueError as exc:                     # its part file cannot be read: nothing changes
            self._message = str(exc).splitlines()[0]
            self.part_combos[k].selected_text = self.model.targets[k].part
            self._refresh_picking()
            return
        t = self.model.targets[k]
        self.target_views[k].set_mesh(t.V, t.F, axes=t.view_axes())
        self.target_views[k].set_others(t.other_parts())
        self.target_views[k].set_looks(t.looks()[0])
        self.model.active = k
        self.w["target"].selected_index = k
        self._message = msg
        self._after_edit()
