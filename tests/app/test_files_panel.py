"""The Files section in the real window (o3dface.app.files_panel): Screenshot writes what the user sees.

The real app, paused, under Xvfb: press Screenshot, then compare the PNG it wrote with a
screenshot of the window, view by view (the PNG is the views side by side, left of the panel).
On Open3D's renderer the PNG is Filament's own picture of each view (not the CPU ray caster's,
whose markers are flat discs with outlines); on `--renderer cpu` it is the picture shown.
Both pictures are kept in artifacts/gui/ (rerun this test to make them again).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest
from test_retarget_app import ART, _click_until, _on_screen, _pythonpath, _shot, _state, _stop, _wait, _window_origin, display

pytestmark = pytest.mark.gui

__all__ = ["display"]        # the Xvfb fixture, shared with test_retarget_app


def _read_rgb(path):
    import cv2

    return cv2.imread(str(path), cv2.IMREAD_COLOR)[:, :, ::-1].astype(np.int32)


@pytest.mark.parametrize("renderer", ["scene", "cpu", pytest.param("recording", marks=pytest.mark.slow)])
def test_screenshot_writes_what_the_window_shows(display, tmp_path, renderer):
    """renderer "recording": Open3D's renderer on the sample recording, tracked: the colour
    inset over the source view is in the PNG where the window shows it (the sample recording
    is made on first use, about a minute, and cached)."""
    state = tmp_path / "state.json"
    env = {**os.environ, "PYTHONPATH": _pythonpath(), "DISPLAY": display, "O3DFACE_APP_STATE": str(state),
           "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    if renderer == "recording":
        source = ["--renderer", "scene"]
    else:
        env["O3DFACE_CACHE"] = str(tmp_path / "cache")
        source = ["--synthetic", "--renderer", renderer, "--render-scale", "1"]
    log = open(tmp_path / "app.log", "w")
    app = subprocess.Popen([sys.executable, "-m", "o3dface", "app", *source, "--paused", "--size", "1280x800",
                            "--out", str(tmp_path / "out"), "--picks-dir", str(tmp_path / "picks")],
                           env=env, cwd=tmp_path, stdout=log, stderr=log)
    try:
        _wait(state, lambda s: s["frames_shown"] >= 1, 300, "the first frame")
        origin = _window_origin(display)
        time.sleep(3.0)
        s = _on_screen(_state(state), origin)
        bx, by, bw, bh = s["widgets"]["screenshot"]
        s = _click_until(display, bx + bw / 2, by + bh / 2, state, lambda s: s["screenshot"] is not None,
                         "the screenshot", timeout=30)
        png = _read_rgb(s["screenshot"])
        s = _on_screen(s, origin)
        time.sleep(2.0)
        screen = _shot(display, f"30-window-{renderer}.png")
        shutil.copy(s["screenshot"], ART / f"31-screenshot-{renderer}.png")
        rects = [s["views"][n]["rect"] for n in ("source", "target-a", "target-b")]
        x0 = rects[0][0]
        assert png.shape[0] == rects[0][3] and png.shape[1] == sum(r[2] for r in rects), png.shape
        for name, (x, y, w, h) in zip(("source", "target-a", "target-b"), rects):
            mine = png[:, x - x0: x - x0 + w]
            seen = screen[y:y + h, x:x + w]
            differ = float((np.abs(mine - seen).sum(axis=2) > 40).mean())
            face = float((np.abs(seen - seen[2, 2]).sum(axis=2) > 40).mean())      # not the background
            assert face > 0.1, f"{name}: the window shows no face"
            # measured: Filament's picture 0-0.3% (the label's font), the CPU path's own 0%; the
            # CPU ray caster's picture that the scene path used to write: 76% of the source view
            assert differ < 0.01, f"{name}: {differ:.2%} of the screenshot's pixels differ from the window"
        if renderer == "recording":       # the colour inset, lower left of the source view
            x, y, w, h = rects[0]
            corner = (slice(h - 40, h - 10), slice(10, 60))
            assert png[corner].std() > 10, "no colour inset in the screenshot"
            assert np.abs(png[corner] - screen[y:y + h, x:x + w][corner]).mean() < 8
        assert app.poll() is None, "the app died"
    finally:
        _stop(app, log)
