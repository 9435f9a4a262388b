"""The Files section's actions (save, load, MeshLab .pp, export, screenshot), mixed into the
app window (o3dface.app.retarget_app.RetargetApp), which provides `target`, `model`, `player`, `out`,
`views`, `source_view`, `inset`, `renderer`, `gui`, `window`, `w`, `_message`, `_deferred`, `_edit`,
`_after_edit`, `_write_state`, `redraw_soon`.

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

    def _on_open_in_browser(self):
        """Export what was read so far as a take (<out>/browser/) and show it in the browser
        through `o3dface view`'s local server (127.0.0.1), in a thread."""
        model, player, out = self.model, self.player, self.out
        frames = [player.frame(i) for i in range(len(player))]
        neutral = model.neutral
        self._message = f"exporting {len(frames)} frames for the browser ..."

        def work():
            from .model import export_take

            msg, ok = export_take(model, frames, neutral, player.fps, out / "browser")
            if ok:
                from o3dface.view import open_take

                try:
                    msg = f"{msg}; in the browser at {open_take(out / 'browser', browser=True)}"
                except (OSError, ValueError) as exc:
                    msg = f"{msg}; the viewer could not start: {exc}"
            self.gui.Application.instance.post_to_main_thread(self.window, lambda: setattr(self, "_message", msg))
        threading.Thread(target=work, name="o3dface-browser", daemon=True).start()

    def _on_screenshot(self):
        """One PNG in --out of all views side by side, as the user sees them: Open3D's renderer
        draws each view's picture (SceneFaceView.capture, with the next frame), the CPU path
        keeps the pictures it showed. The colour inset is pasted where the window shows it."""
        if self.renderer != "scene":
            self._write_screenshot([v.last_image for v in self.views if v.last_image is not None])
            return
        got = {}

        def one(k, img):
            got[k] = img
            if len(got) == len(self.views):     # inside the window's draw: write at the next tick
                self._deferred.append((self._write_screenshot, ([got[i] for i in range(len(self.views))],)))
                self.window.post_redraw()
        for k, v in enumerate(self.views):
            v.capture(lambda img, k=k: one(k, img))
        self._message = "screenshot: drawing the views ..."
        self.redraw_soon()

    def _write_screenshot(self, imgs):
        import cv2

        from o3dface import atomic

        if not imgs:
            return
        h = min(i.shape[0] for i in imgs)
        strip = np.ascontiguousarray(np.hstack([i[:h] for i in imgs]))
        inset = getattr(self, "_inset_rgb", None)
        if self.renderer == "scene" and inset is not None and self.inset.visible:
            f, o = self.inset.frame, self.source_view.widget.frame
            x, y = f.x - o.x, f.y - o.y
            if f.width > 0 and f.height > 0 and x >= 0 and y >= 0 and y + f.height <= h:
                strip[y:y + f.height, x:x + f.width] = cv2.resize(np.asarray(inset, np.uint8), (f.width, f.height),
                                                                  interpolation=cv2.INTER_AREA)
        path = self.out / f"screenshot-{time.strftime('%Y%m%d-%H%M%S')}.png"
        ok, png = cv2.imencode(".png", np.ascontiguousarray(strip[:, :, ::-1]))
        atomic.write_bytes(path, png.tobytes())
        self._message = f"wrote {path}"
        self._screenshot = str(path)
        if self.state_path:
            self._write_state()
