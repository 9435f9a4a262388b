"""The Files section's actions (save, load, MeshLab .pp, export, screenshot), mixed into the
app window (apps.retarget_app.RetargetApp), which provides `target`, `model`, `player`, `out`,
`views`, `renderer`, `gui`, `window`, `w`, `_message`, `_edit`, `_after_edit`, `_write_state`.

Thread role: main thread; the sequence export runs in its own thread and crosses back through
`post_to_main_thread`.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np

from .actions import import_pp

__all__ = ["FileActions"]


class FileActions:
    """Save / Save as / Load JSON, Export / Import .pp, .pptpl, Export sequence, Screenshot."""

    def _on_save(self, path=None):
        t = self.target
        path = Path(path) if path else t.path
        try:
            t.session.save(path)
        except OSError as exc:
            self._message = f"cannot save {path}: {exc}"
            return
        t.path = path
        self._saved = str(path)
        self._message = f"saved {path.name}"
        self.w["file_label"].text = str(path)
        if self.state_path:
            self._write_state()

    def _dialog(self, mode, title, filters, done):
        gui = self.gui
        dlg = gui.FileDialog(gui.FileDialog.SAVE if mode == "save" else gui.FileDialog.OPEN, title, self.window.theme)
        for ext, text in filters:
            dlg.add_filter(ext, text)
        dlg.set_path(str(self.target.path.parent))

        def ok(path):
            self.window.close_dialog()
            done(path)
        dlg.set_on_cancel(self.window.close_dialog)
        dlg.set_on_done(ok)
        self.window.show_dialog(dlg)

    def _on_save_as(self):
        self._dialog("save", "Save correspondences", [(".json", "Correspondences (.json)")], self._on_save)

    def _on_load(self):
        def done(path):
            self._edit(lambda s: s.load(path))
            if not self._message.startswith(str(path)):
                self.target.path = Path(path)
                self._message = f"loaded {Path(path).name}"
        self._dialog("open", "Load correspondences", [(".json", "Correspondences (.json)")], done)

    def _on_export_pp(self):
        t = self.target
        path = t.path.with_suffix(".pp")
        try:
            t.session.export_pp(path, mesh_name=t.name)
        except OSError as exc:
            self._message = f"cannot write {path}: {exc.strerror or exc}"
            return
        self._message = f"wrote {path.name}"

    def _on_import_pp(self):
        def done(path):
            self._message = import_pp(self.target.session, path)
            self._after_edit()
        self._dialog("open", "Import MeshLab picked points", [(".pp", "MeshLab picked points (.pp)")], done)

    def _on_template(self):
        from o3dface.correspondence import pp as meshlab_pp

        path = self.target.path.parent / "o3dface-mpeg4-38.pptpl"
        meshlab_pp.write_pptpl(path, list(self.target.session.names))
        self._message = f"wrote {path}"

    def _on_export_sequence(self):
        """Deform every frame read so far for every target and write .npz + .glb (in a thread)."""
        model, player, out = self.model, self.player, self.out
        frames = [player.frame(i) for i in range(len(player))]
        neutral = model.neutral
        self._message = f"exporting {len(frames)} frames to {out}/ ..."

        def work():
            from .model import export_sequence

            msg = export_sequence(model, frames, neutral, player.fps, out)
            self.gui.Application.instance.post_to_main_thread(self.window, lambda: setattr(self, "_message", msg))
        threading.Thread(target=work, name="o3dface-export", daemon=True).start()

    def _on_screenshot(self):
        """One PNG of all views side by side, as drawn, in --out."""
        import cv2

        from o3dface import atomic

        if self.renderer == "scene":      # the same cameras, drawn by the CPU ray caster
            from .views import render_snapshot

            imgs = [render_snapshot(v.snapshot()) for v in self.views]
        else:
            imgs = [v.last_image for v in self.views if v.last_image is not None]
        if not imgs:
            return
        h = min(i.shape[0] for i in imgs)
        strip = np.hstack([i[:h] for i in imgs])
        path = self.out / f"screenshot-{time.strftime('%Y%m%d-%H%M%S')}.png"
        ok, png = cv2.imencode(".png", np.ascontiguousarray(strip[:, :, ::-1]))
        atomic.write_bytes(path, png.tobytes())
        self._message = f"wrote {path}"
