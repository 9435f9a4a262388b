"""A user's own character, right the first time: the real app, a real window under Xvfb, no clicks.

Opens the 17-part textured test character (tests/assets/ict_character.glb: metres, skin and
eye textures, teeth, eyeballs, eye films) moved up by 1.6 m, as a standing avatar's head is,
with no correspondence file. With no input at all the app must: fit it on open and save the
fit beside the output (not beside the character), draw every part with its materials and
textures (the eye films hidden, the eyes drawn), draw the 38 markers (a head far from the
origin: they were culled before), and move it while playing. Screenshots are kept in
artifacts/gui/ (docs/app-character-*.png are copies of them: rerun this test to make them again).
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_retarget_app import _on_screen, _project, _pythonpath, _shot, _state, _stop, _wait, _window_origin, display

pytestmark = pytest.mark.gui

__all__ = ["display"]        # the Xvfb fixture, shared with test_retarget_app

ASSETS = Path(__file__).resolve().parents[1] / "assets"
LIFT = 1.6                   # metres: the character's head where a standing avatar's is


def lifted(src, dst, dy):
    """Write the .glb `src` to `dst` with its skeleton's root moved up by dy (metres): every
    skinned part moves with it (the inverse bind matrices stay)."""
    b = Path(src).read_bytes()
    n = struct.unpack_from("<I", b, 12)[0]
    doc = json.loads(b[20:20 + n])
    root = next(node for node in doc["nodes"] if node.get("name") == "root")
    root["translation"][1] += dy
    j = json.dumps(doc, separators=(",", ":")).encode()
    j += b" " * (-len(j) % 4)
    out = b[:12] + struct.pack("<II", len(j), 0x4E4F534A) + j + b[20 + n:]
    Path(dst).write_bytes(out[:8] + struct.pack("<I", len(out)) + out[12:])


def _open(display, tmp_path, *args):
    state = tmp_path / "state.json"
    env = {**os.environ, "PYTHONPATH": _pythonpath(), "DISPLAY": display, "O3DFACE_APP_STATE": str(state),
           "O3DFACE_CACHE": str(tmp_path / "cache"), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    log = open(tmp_path / "app.log", "w")
    app = subprocess.Popen([sys.executable, "-m", "o3dface", "app", "--synthetic", "--size", "1280x800",
                            *map(str, args)], env=env, cwd=tmp_path, stdout=log, stderr=log)
    return app, log, state


def _detail(img, rect):
    """Mean |grey - its 9x9 blur| over a patch (x, y, w, h): texture (grid, freckles) vs smooth shading."""
    import cv2

    x, y, w, h = rect
    g = img[y:y + h, x:x + w].mean(axis=2).astype(np.float32)
    return float(np.abs(g - cv2.GaussianBlur(g, (9, 9), 0)).mean())


def _patch(view, P, margin=4):
    """Screen rectangle (x, y, w, h) spanned by world points P (k, 3) in a view."""
    uv = _project(view, P)
    lo, hi = np.floor(uv.min(axis=0)).astype(int) + margin, np.ceil(uv.max(axis=0)).astype(int) - margin
    return int(lo[0]), int(lo[1]), int(max(hi[0] - lo[0], 4)), int(max(hi[1] - lo[1], 4))


@pytest.mark.parametrize("renderer", ["scene", "cpu"])
def test_a_textured_character_with_no_correspondences_moves_with_no_clicks(display, tmp_path, renderer):
    from o3dface.correspondence import load_correspondences
    from o3dface.mesh import load_scene

    glb = tmp_path / "ict_character.glb"
    lifted(ASSETS / "ict_character.glb", glb, LIFT)
    out = tmp_path / "out"
    app, log, state = _open(display, tmp_path, "--renderer", renderer, "--target", glb, "--out", out)
    try:
        s = _wait(state, lambda s: "fitted automatically" in s["message"] and s["progress"] == "38 / 38", 240,
                  "the fit on open")
        saved = out / "ict_character" / "ict_character.correspondences.json"
        assert str(saved) in s["message"], s["message"]
        assert not (tmp_path / "ict_character.correspondences.json").exists(), "saved beside the user's file"
        g = load_scene(glb)
        assert load_correspondences(saved, target=(g.head.V, g.head.F)).complete
        drawn = s["drawn"]["ict_character"]
        assert {"eyeball_left", "eyeball_right", "teeth", "gums_and_tongue", "face"} <= set(drawn["parts"]), drawn
        assert {"face", "head_and_neck", "eyeball_left", "eyeball_right"} <= set(drawn["textured"]), drawn
        assert not any(p.startswith(("eye_occlusion", "lacrimal")) for p in drawn["parts"]), drawn
        time.sleep(4.0)                                     # the rig is built: frames of the moving face
        origin = _window_origin(display)
        s = _on_screen(_state(state), origin)
        tv = s["views"]["ict_character"]
        x, y, w, h = tv["rect"]
        a = _shot(display, f"50-character-{renderer}.png")
        f0 = _state(state)["frame"]
        best, b = 0.0, a
        for k in range(6):                                  # the expressions ease in and out: some frame differs
            time.sleep(0.7)
            b = _shot(display, f"51-character-playing-{renderer}.png")
            best = max(best, float((np.abs(b[y:y + h, x:x + w] - a[y:y + h, x:x + w]).sum(axis=2) > 30).mean()))
        assert _state(state)["frame"] != f0, "not playing"
        assert best > 0.002, f"the character did not move ({best:.4f} of its view changed)"

        # textured: the scalp (skin texture, no markers there) shows the texture's grid and freckles, and its
        # hue (green / red 170 / 215 = 0.79; the plain colour's is 0.88)
        hn = g.part("head_and_neck").V
        top = hn[(hn[:, 1] > np.percentile(hn[:, 1], 92)) & (hn[:, 2] > np.percentile(hn[:, 2], 60))]
        scalp = _patch(tv, top)
        assert _detail(a, scalp) > 1.0, f"the scalp is smooth: untextured ({_detail(a, scalp):.2f})"
        skin = a[scalp[1]:scalp[1] + scalp[3], scalp[0]:scalp[0] + scalp[2]].reshape(-1, 3).mean(axis=0)
        assert skin[1] / skin[0] < 0.84 and skin[2] < skin[1], f"not the skin texture's colour: {skin}"
        # the markers: each region's colour covers some pixels of the target view
        from o3dface.controls import REGION_COLORS

        view = a[y:y + h, x:x + w]
        for region, rgb in REGION_COLORS.items():
            near = (np.abs(view - np.array(rgb) * 255).max(axis=2) < 40).sum()
            assert near > 30, f"no {region} markers drawn ({near} pixels)"
        if renderer == "scene":           # the pupil at the front of each eye is drawn (the films hidden)
            for part in ("eyeball_left", "eyeball_right"):
                E = g.part(part).V
                px, py = np.round(_project(tv, E[np.argmax(E[:, 2])][None])[0]).astype(int)
                around = a[py - 3:py + 4, px - 3:px + 4].reshape(-1, 3)
                assert around.sum(axis=1).min() < 150, f"{part}: no dark pupil at {px, py}: {around.min(axis=0)}"
        assert app.poll() is None, "the app died"
    finally:
        _stop(app, log)
    # opened again: the fitted file is used, no second fit
    state.unlink()
    app, log, state = _open(display, tmp_path, "--renderer", renderer, "--target", glb, "--out", out, "--paused")
    try:
        s = _wait(state, lambda s: s["frames_shown"] >= 1, 120, "the first frame")
        assert f"using {saved}" in s["message"] and s["progress"] == "38 / 38", s["message"]
    finally:
        _stop(app, log)


def test_no_fit_leaves_the_character_unpicked(display, tmp_path):
    shutil.copy(ASSETS / "ict_character.glb", tmp_path / "ict_character.glb")
    app, log, state = _open(display, tmp_path, "--target", tmp_path / "ict_character.glb", "--out", tmp_path / "out",
                            "--no-fit", "--paused")
    try:
        s = _wait(state, lambda s: s["frames_shown"] >= 1, 120, "the first frame")
        time.sleep(3.0)
        s = _state(state)
        assert s["progress"] == "0 / 38" and "fit" not in s["message"], s["message"]
        assert not (tmp_path / "out").exists()
    finally:
        _stop(app, log)
