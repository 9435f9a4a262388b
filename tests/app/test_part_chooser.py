"""The part chooser in the real window (o3dface.app.part_chooser), driven with the mouse under Xvfb.

Opens the 17-part test character (tests/assets/ict_character.glb, its face part found as the
head, with its correspondences), picks another part as the face in the combo over the target
view, twice: `mouth_socket` (no correspondences for it: the status says the face's are not
valid on it, 0 / 38 picked) and `head_and_neck` (a correspondence file for that part lies beside
the target: 38 / 38). The view changes each time; playing moves the new face; the exported
glTF animates it, with the gums and tongue following it by the jaw rule. Screenshots are kept
in artifacts/gui/ (rerun this test to make them again).
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from test_retarget_app import _click, _on_screen, _open_paused, _shot, _state, _stop, _wait, _window_origin, _x, display

pytestmark = pytest.mark.gui

__all__ = ["display"]        # the Xvfb fixture, shared with test_retarget_app

ASSETS = Path(__file__).resolve().parents[1] / "assets"


def _head_and_neck_picks(folder):
    """<folder>/ict_character.head_and_neck.correspondences.json: the face part's 38 picks moved
    to the nearest unused vertices of the head_and_neck part (a valid, complete set for it)."""
    from scipy.spatial import cKDTree

    from o3dface.app.sources import source_mesh
    from o3dface.correspondence import load_correspondences, new_correspondences, save_correspondences
    from o3dface.mesh import load_scene

    s = load_scene(folder / "ict_character.glb")
    face, hn = s.parts[0], s.part("head_and_neck")
    c = load_correspondences(folder / "ict_character.correspondences.json", target=(face.V, face.F))
    _, near = cKDTree(hn.V).query(face.V[c.target_vertices], k=200)
    src = source_mesh()
    out, used = new_correspondences(target=(hn.V, hn.F), source=src), set()
    for i, row in enumerate(near):
        v = next(int(x) for x in row if int(x) not in used)
        used.add(v)
        out = out.with_target(i, v)
    save_correspondences(folder / "ict_character.head_and_neck.correspondences.json", out, source=src,
                         target=(hn.V, hn.F))
    return out


def _changed(a, b, rect):
    x, y, w, h = rect
    d = np.abs(a[y:y + h, x:x + w] - b[y:y + h, x:x + w]).sum(axis=2)
    return float((d > 30).mean())


@pytest.mark.parametrize("renderer", ["scene", "cpu"])
def test_choosing_another_part_as_the_face(display, tmp_path, renderer):
    for f in ("ict_character.glb", "ict_character.correspondences.json"):
        shutil.copy(ASSETS / f, tmp_path / f)
    _head_and_neck_picks(tmp_path)
    app, log, state = _open_paused(display, tmp_path, "--renderer", renderer, "--target", tmp_path / "ict_character.glb",
                                   "--correspondences", tmp_path / "ict_character.correspondences.json",
                                   "--out", tmp_path / "out")
    try:
        s = _wait(state, lambda s: s["frames_shown"] >= 1, 120, "the first frame")
        assert s["parts"] == {"ict_character": "face"} and s["progress"] == "38 / 38"
        origin = _window_origin(display)
        time.sleep(3.0)
        s = _on_screen(_state(state), origin)
        view = s["views"]["ict_character"]["rect"]
        cx, cy, cw, ch = s["part_widgets"]["ict_character"]
        # the combo sits over the view's top edge; its list opens below it, one row per part
        row_h, first = ch - 2, cy + ch + 8

        def choose(index, part, what):
            for _ in range(3):
                _click(display, cx + cw / 2, cy + ch / 2)          # open the list
                _x(display, "mousemove", cx + 40, first + row_h * index - 3)   # a move shows it
                time.sleep(0.8)
                _click(display, cx + 40, first + row_h * index)
                try:
                    return _wait(state, lambda s: s["parts"]["ict_character"] == part, 20, what)
                except AssertionError:
                    _x(display, "key", "Escape")
            raise AssertionError(f"could not choose {part}")

        face = _shot(display, f"40-part-face-{renderer}.png")
        # 1. a part without correspondences of its own
        s = choose(2, "mouth_socket", "mouth_socket chosen")
        assert s["progress"] == "0 / 38"
        assert "not valid" in s["message"] and "Auto-fit" in s["message"] and "'face'" in s["message"], s["message"]
        time.sleep(3.0)
        mouth = _shot(display, f"41-part-mouth-socket-{renderer}.png")
        assert _changed(face, mouth, view) > 0.05, "the view did not change for the mouth socket"
        # 2. a part with its own correspondence file beside the target: 38 / 38 picked
        s = choose(1, "head_and_neck", "head_and_neck chosen")
        s = _wait(state, lambda s: s["progress"] == "38 / 38", 20, "the head_and_neck picks")
        assert "not valid" not in s["message"], s["message"]
        time.sleep(3.0)
        neck = _shot(display, f"42-part-head-and-neck-{renderer}.png")
        assert _changed(mouth, neck, view) > 0.05, "the view did not change for the head and neck"
        # the face part is still drawn (following): the view's middle is not the background
        x, y, w, h = view
        assert (neck[y + h // 3: y + h // 2, x + w // 3: x + 2 * w // 3].sum(axis=2) > 150).mean() > 0.9

        # a click on the face part (drawn, not the face now) picks nothing; one on the neck picks
        from o3dface.mesh import load_scene
        from test_retarget_app import _project

        g0 = load_scene(tmp_path / "ict_character.glb")
        s = _on_screen(_state(state), origin)
        tv = s["views"]["ict_character"]
        nose = g0.parts[0].V[np.argmax(g0.parts[0].V[:, 2])]
        _click(display, *_project(tv, nose[None])[0])
        time.sleep(2.0)
        assert _state(state)["last_pick"] is None, "a click on the face part picked the head and neck behind it"
        hn = g0.part("head_and_neck").V
        low = hn[hn[:, 1] < np.percentile(hn[:, 1], 15)]
        front = low[np.argmax(low[:, 2])] + [0, 0.01, 0]       # the front of the neck, a little up
        at = _project(tv, front[None])[0]
        _click(display, *at)
        s = _wait(state, lambda s: (s["last_pick"] or {}).get("side") == "target", 20, "the neck pick")
        assert np.linalg.norm(_project(tv, hn[s["last_pick"]["vertex"]][None])[0] - at) < 8

        # 3. play: the new face moves; then export the sequence
        s = _on_screen(_state(state), origin)
        px, py, pw, ph = s["widgets"]["play"]
        _click(display, px + pw / 2, py + ph / 2)
        s = _wait(state, lambda s: s["frame"] >= 40, 60, "playback")
        best = 0.0
        for _ in range(6):                     # the expressions ease in and out: some frame differs
            time.sleep(0.5)
            best = max(best, _changed(neck, _shot(display, f"43-part-head-and-neck-playing-{renderer}.png"), view))
        assert best > 0.002, f"the head and neck did not move while playing ({best:.4f} of the view)"
        ex, ey, ew, eh = s["widgets"]["export_seq"]
        _click(display, ex + ew / 2, ey + eh / 2)
        s = _wait(state, lambda s: s["message"].startswith("exported"), 120, "the export")

        g = load_scene(tmp_path / "out" / "ict_character.glb")
        doc = g.extra["document"]
        animated = {m["name"] for m in doc["meshes"] if any("targets" in q for q in m["primitives"])}
        assert {"head_and_neck", "gums_and_tongue"} <= animated, animated
        assert "face" not in animated and "eyeball_left" not in animated, animated
        assert app.poll() is None, "the app died"
    finally:
        _stop(app, log)
