"""A paused window presents every change by itself, with no pointer move (o3dface.app.playback).

The real app, paused, in a real window under Xvfb. Each change (a step with the arrow key, the
wireframe tick, a pick) is made, then the pointer stays where it is: the screenshot taken a few
seconds later must already show the change, and must equal the one taken after the pointer has
moved (a move makes Open3D redraw, so it shows what the window should have been presenting).
Screenshots are kept in artifacts/gui/ (rerun this test to make them again).
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from test_retarget_app import (_click, _open_paused, _on_screen, _shot, _state, _stop, _wait, _window_origin, _x,
                               display)

pytestmark = pytest.mark.gui

__all__ = ["display"]        # the Xvfb fixture, shared with test_retarget_app


def _changed(a, b, rect):
    x, y, w, h = rect
    d = np.abs(a[y:y + h, x:x + w] - b[y:y + h, x:x + w]).sum(axis=2)
    return float((d > 30).mean())


def _settled(display, name, state, cond, what, rect, timeout=30):
    """Wait for the app to have made the change (its state), then for the screen to stop
    changing; no pointer move. Returns the last screenshot."""
    _wait(state, cond, timeout, what)
    last = _shot(display, name)
    deadline = time.time() + 10
    while time.time() < deadline:
        time.sleep(1.0)
        img = _shot(display, name)
        if _changed(last, img, rect) == 0.0:
            return img
        last = img
    return last


def test_a_paused_view_presents_each_change_without_a_pointer_move(display, tmp_path):
    app, log, state = _open_paused(display, tmp_path, "--picks-dir", tmp_path / "picks")
    try:
        _wait(state, lambda s: s["frames_shown"] >= 1, 120, "the first frame")
        origin = _window_origin(display)
        time.sleep(2.0)
        s = _on_screen(_state(state), origin)
        src = s["views"]["source"]["rect"]
        x, y, w, h = src
        face = [x + w // 4, y + h // 4, w // 2, h // 2]

        def moved_pointer_shot(name, at):
            """The truth: what the window shows once the pointer has moved (Open3D redraws)."""
            _x(display, "mousemove", at[0], at[1])
            time.sleep(0.3)
            _x(display, "mousemove", at[0] + 40, at[1] + 7)
            time.sleep(3.0)
            return _shot(display, name)

        # the pointer rests over the source view, away from the face
        rest = (x + 12, y + h - 12)
        _x(display, "mousemove", *rest)
        time.sleep(2.0)
        before = _shot(display, "20-paused.png")

        # 1. a step: the arrow key, the pointer never moves (the window has the keyboard focus
        #    once it has been clicked: click the background of the source view)
        _click(display, *rest)
        f0 = _state(state)["frame"]
        for _ in range(12):
            _x(display, "key", "Right")
            time.sleep(0.3)
        stepped = _settled(display, "21-stepped.png", state, lambda s: s["frame"] >= f0 + 8, "the steps", face)
        assert _changed(before, stepped, face) > 0.01, "the steps did not change the source view"
        truth = moved_pointer_shot("21-stepped-after-move.png", rest)
        assert _changed(stepped, truth, src) < 0.001, "the stepped frame showed only after a pointer move"

        # 2. the wireframe tick: click it and leave the pointer on it
        s = _on_screen(_state(state), origin)
        bx, by, bw, bh = s["widgets"]["wire"]
        _click(display, bx + 8, by + bh / 2)
        wire = _settled(display, "22-wireframe.png", state, lambda s: s["wireframe"], "the wireframe tick", face)
        assert _changed(truth, wire, face) > 0.05, "the wireframe did not show without a pointer move"
        truth = moved_pointer_shot("22-wireframe-after-move.png", (int(bx + 8), int(by + bh / 2)))
        assert _changed(wire, truth, src) < 0.001, "the wireframe showed only after a pointer move"

        # 3. a pick on the source: the selected marker appears where the click was
        s = _on_screen(_state(state), origin)
        click = (x + w // 2, y + int(h * 0.62))
        _click(display, *click)
        picked = _settled(display, "23-picked.png", state, lambda s: (s["last_pick"] or {}).get("side") == "source",
                          "the source pick", face)
        assert _changed(truth, picked, face) > 0.0005, "the pick did not show without a pointer move"
        after = moved_pointer_shot("23-picked-after-move.png", click)
        assert _changed(picked, after, src) < 0.001, "the pick showed only after a pointer move"
        assert app.poll() is None, "the app died"
    finally:
        _stop(app, log)
