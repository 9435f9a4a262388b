"""End to end: the real app in a real window under Xvfb, driven with the mouse like a person.

Opens the sample (its expressions played on the source mesh: `--synthetic`, so the frames are
deterministic), selects a control point in the list, clicks its vertex on the source and on
target-a, presses Save, then Play. Checks the saved file (the clicked vertices, loadable for
target-a), the autosave, the screenshots (yellow selected markers where clicked; target-a's
pixels change between two frames) and the app's own state. Screenshots are kept in
artifacts/gui/ (rerun this test to make them again).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.gui

ROOT = Path(__file__).resolve().parents[2]
ART = ROOT / "artifacts" / "gui"
TOOLS = ("Xvfb", "xdotool", "import")


def _pythonpath():
    """This checkout first: the app runs in a subprocess from a temporary folder, where
    `python -m o3dface` would otherwise import whichever o3dface is installed."""
    return os.pathsep.join([str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])


def _missing():
    return [t for t in TOOLS if shutil.which(t) is None]


@pytest.fixture(scope="module")
def display():
    if _missing():
        pytest.skip(f"needs {', '.join(_missing())} (apt-get install xvfb xdotool imagemagick)")
    from o3dface.app.launch import start_xvfb, stop_xvfb

    xvfb, display = start_xvfb("1280x800x24")
    if xvfb is None:
        pytest.skip("Xvfb did not start")
    yield display
    stop_xvfb(xvfb)


def _x(display, *args):
    return subprocess.run(["xdotool", *map(str, args)], env={**os.environ, "DISPLAY": display},
                          capture_output=True, text=True, timeout=20).stdout


def _click(display, x, y):
    # a software-rendered frame can take most of a second here: hold each step long enough
    # for the app to see the hover, the press and the release in separate frames
    _x(display, "mousemove", int(round(x)), int(round(y)))
    time.sleep(0.6)
    _x(display, "mousedown", 1)
    time.sleep(0.5)
    _x(display, "mouseup", 1)
    time.sleep(0.4)


def _click_until(display, x, y, state, cond, what, tries=3, timeout=20):
    """Click, and click again (as a person would) if the app has not reacted yet."""
    for i in range(tries):
        _click(display, x, y)
        try:
            return _wait(state, cond, timeout, what)
        except AssertionError:
            if i == tries - 1:
                raise


def _shot(display, name):
    ART.mkdir(parents=True, exist_ok=True)
    path = ART / name
    subprocess.run(["import", "-window", "root", str(path)], env={**os.environ, "DISPLAY": display},
                   check=True, timeout=30)
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    return img[:, :, ::-1].astype(np.int32)   # RGB


def _state(path):
    try:
        return json.loads(Path(path).read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def _wait(path, cond, timeout, what):
    deadline = time.time() + timeout
    s = None
    while time.time() < deadline:
        s = _state(path)
        if s is not None and cond(s):
            return s
        time.sleep(0.3)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}; last state: "
                         f"{json.dumps({k: v for k, v in (s or {}).items() if k != 'views'})[:800]}")


def _window_origin(display):
    """Screen position of the app window's top-left corner (the window manager-less Xvfb centres it)."""
    deadline = time.time() + 60
    while time.time() < deadline:
        ids = _x(display, "search", "--name", "^o3dface$").split()
        if ids:
            geo = dict(line.split("=", 1) for line in _x(display, "getwindowgeometry", "--shell", ids[0]).split())
            return int(geo["X"]), int(geo["Y"])
        time.sleep(0.5)
    raise AssertionError("no window named o3dface appeared")


def _on_screen(s, origin):
    """The state with every rectangle moved from window to screen coordinates."""
    ox, oy = origin
    for v in s["views"].values():
        v["rect"] = [v["rect"][0] + ox, v["rect"][1] + oy, v["rect"][2], v["rect"][3]]
    s["widgets"] = {k: [r[0] + ox, r[1] + oy, r[2], r[3]] for k, r in s["widgets"].items()}
    return s


def _project(view, P):
    """Screen pixels of world points P (k, 3) in a view (pinhole K, extrinsic E from the state)."""
    x, y, w, h = view["rect"]
    K, E = np.array(view["K"]), np.array(view["E"])
    C = np.asarray(P, np.float64) @ E[:3, :3].T + E[:3, 3]
    uv = (C @ K.T)[:, :2] / C[:, 2:3] - 0.5
    return uv + [x, y]


def _visible_vertex(view, V, F, near_px):
    """The nearest vertex of the triangle a ray through screen pixel near_px hits first."""
    import open3d as o3d

    x, y, w, h = view["rect"]
    K, E = np.array(view["K"]), np.array(view["E"])
    d = E[:3, :3].T @ np.linalg.solve(K, [near_px[0] - x + 0.5, near_px[1] - y + 0.5, 1.0])
    o = -E[:3, :3].T @ E[:3, 3]
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(np.asarray(V, np.float32), np.asarray(F, np.uint32))
    ans = scene.cast_rays(o3d.core.Tensor(np.r_[o, d / np.linalg.norm(d)][None].astype(np.float32)))
    t = float(ans["t_hit"].numpy()[0])
    if not np.isfinite(t):
        return None
    tri = np.asarray(F)[int(ans["primitive_ids"].numpy()[0])]
    hit = o + t * d / np.linalg.norm(d)
    return int(tri[np.argmin(np.linalg.norm(V[tri] - hit, axis=1))])


def _wm_delete(display_name, window_id):
    """Send WM_DELETE_WINDOW to a window, as a window manager's close button does."""
    import ctypes
    import ctypes.util

    x = ctypes.cdll.LoadLibrary(ctypes.util.find_library("X11"))
    x.XOpenDisplay.restype = ctypes.c_void_p
    x.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x.XFlush.argtypes = [ctypes.c_void_p]
    x.XCloseDisplay.argtypes = [ctypes.c_void_p]
    x.XInternAtom.restype = ctypes.c_ulong
    x.XInternAtom.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int]
    d = x.XOpenDisplay(display_name.encode())
    if not d:
        raise RuntimeError(f"cannot open display {display_name}")
    protocols = x.XInternAtom(d, b"WM_PROTOCOLS", 0)
    delete = x.XInternAtom(d, b"WM_DELETE_WINDOW", 0)

    class XClientMessageEvent(ctypes.Structure):
        _fields_ = [("type", ctypes.c_int), ("serial", ctypes.c_ulong), ("send_event", ctypes.c_int),
                    ("display", ctypes.c_void_p), ("window", ctypes.c_ulong), ("message_type", ctypes.c_ulong),
                    ("format", ctypes.c_int), ("data", ctypes.c_long * 5)]

    class XEvent(ctypes.Union):
        _fields_ = [("xclient", XClientMessageEvent), ("pad", ctypes.c_long * 24)]

    ev = XEvent()
    ev.xclient.type = 33               # ClientMessage
    ev.xclient.window = window_id
    ev.xclient.message_type = protocols
    ev.xclient.format = 32
    ev.xclient.data[0] = delete
    ev.xclient.data[1] = 0             # CurrentTime
    x.XSendEvent.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_int, ctypes.c_long, ctypes.c_void_p]
    x.XSendEvent(d, window_id, 0, 0, ctypes.byref(ev))
    x.XFlush(d)
    x.XCloseDisplay(d)


def _stop(app, log):
    """End the app subprocess (SIGTERM, then kill after 10 s) and close its log."""
    app.send_signal(signal.SIGTERM)
    try:
        app.wait(10)
    except subprocess.TimeoutExpired:
        app.kill()
    log.close()


def _open_paused(display, tmp_path, *args):
    """Start the app paused (synthetic source, 1280x800, `args` added), logging to app.log and
    its state to state.json in tmp_path. Returns (process, log, state path); _stop ends it."""
    state = tmp_path / "state.json"
    env = {**os.environ, "PYTHONPATH": _pythonpath(), "DISPLAY": display, "O3DFACE_APP_STATE": str(state),
           "O3DFACE_CACHE": str(tmp_path / "cache"), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    log = open(tmp_path / "app.log", "w")
    app = subprocess.Popen([sys.executable, "-m", "o3dface", "app", "--synthetic", "--paused", "--size", "1280x800",
                            *map(str, args)], env=env, cwd=tmp_path, stdout=log, stderr=log)
    return app, log, state


def test_pick_a_pair_save_and_play(display, tmp_path):
    from o3dface.app.sources import ExpressionSource, source_mesh
    from o3dface import correspondence as corr, sample

    state = tmp_path / "state.json"
    env = {**os.environ, "PYTHONPATH": _pythonpath(), "DISPLAY": display, "O3DFACE_APP_STATE": str(state), "O3DFACE_CACHE": str(tmp_path / "cache"),
           "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    log = open(tmp_path / "app.log", "w")
    app = subprocess.Popen([sys.executable, "-m", "o3dface", "app", "--synthetic", "--paused", "--size", "1000x640",
                            "--picks-dir", str(tmp_path / "picks")], env=env, cwd=tmp_path, stdout=log, stderr=log)
    try:
        s = _wait(state, lambda s: s["frames_shown"] >= 1, 120, "the first frame")
        origin = _window_origin(display)
        s = _on_screen(s, origin)

        def drawn(img):
            # faces in every view, not a black (never drawn) screen
            for name in ("source", "target-a", "target-b"):
                x, y, w, h = s["views"][name]["rect"]
                if img[y + h // 4: y + 3 * h // 4, x + w // 4: x + 3 * w // 4].std() <= 8:
                    return False
            return True
        deadline = time.time() + 90
        while True:
            before = _shot(display, "01-opened.png")
            if drawn(before) or time.time() > deadline:
                break
            time.sleep(1.0)
        assert drawn(before), "the views never showed the faces"
        time.sleep(1.0)
        s = _on_screen(_state(state), origin)
        before = _shot(display, "01-opened.png")

        # 1. select row 4 ("05 inner_lip_corner_r") in the list
        lx, ly, lw, lh = s["widgets"]["list"]
        row_h = lh / 9
        k = 4
        s = _on_screen(_click_until(display, lx + lw / 3, ly + row_h * (k + 0.5), state,
                                    lambda s: s["selected"] == k, f"row {k} selected"), origin)
        name = s["selected_name"]

        # 2. click a vertex on the source: a little left of the mouth centre (frame 0 ~ neutral)
        Vs, Fs = source_mesh()
        src0 = ExpressionSource().frame(0).head
        sv = s["views"]["source"]
        target_src = src0[61] * 0.5 + src0[13] * 0.5           # between a mouth corner and the lip
        click_s = _project(sv, target_src[None])[0]
        want_s = _visible_vertex(sv, src0, Fs, click_s)
        assert want_s is not None
        s = _on_screen(_click_until(display, *click_s, state, lambda s: (s["last_pick"] or {}).get("side") == "source",
                                    "the source pick"), origin)
        assert s["last_pick"]["vertex"] == want_s and s["last_pick"]["point"] == name

        # 3. click its match on target-a (cheek area, left of the mouth)
        t = sample.load_target("target-a")
        tv = s["views"]["target-a"]
        c0 = corr.load_correspondences(ROOT / "o3dface/data/sample-correspondences-target-a.json", target=(t.V, t.F))
        old_target = int(c0.target_vertices[k])
        anchor = t.V[c0.target_vertices[c0.index("mouth_corner_r")]] + np.array([-8.0, 4.0, 0.0])
        click_t = _project(tv, anchor[None])[0]
        want_t = _visible_vertex(tv, t.V, t.F, click_t)
        assert want_t is not None and want_t != old_target
        s = _on_screen(_click_until(display, *click_t, state, lambda s: (s["last_pick"] or {}).get("side") == "target",
                                    "the target pick"), origin)
        assert s["last_pick"]["vertex"] == want_t and s["last_pick"]["view"] == "target-a"
        # the picked vertex is where the user clicked (within a few pixels)
        assert np.linalg.norm(_project(tv, t.V[want_t][None])[0] - click_t) < 6
        auto = tmp_path / "picks" / "target-a.autosave.json"
        assert auto.exists(), "every change autosaves"
        doc = json.loads(auto.read_text())
        assert doc["points"][k]["target_vertex"] == want_t

        # 4. press Save
        bx, by, bw, bh = s["widgets"]["save"]
        s = _on_screen(_click_until(display, bx + bw / 2, by + bh / 2, state, lambda s: s["saved"] is not None,
                                    "the save"), origin)
        saved = Path(s["saved"])
        assert saved == tmp_path / "picks" / "target-a.json"
        c = corr.load_correspondences(saved, target=(t.V, t.F), source=(Vs, Fs))
        assert c.names[k] == name
        assert c.source_vertices[k] == want_s and c.target_vertices[k] == want_t
        assert c.complete and s["progress"] == "38 / 38"
        # only point k changed
        assert (np.flatnonzero(c.target_vertices != c0.target_vertices) == [k]).all()
        time.sleep(1.0)
        picked = _shot(display, "02-picked-and-saved.png")
        # yellow (selected) markers where the clicks were
        for (px, py), side in ((click_s, "source"), (click_t, "target-a")):
            px, py = int(round(px)), int(round(py))
            def yellow(img):
                patch = img[py - 3: py + 4, px - 3: px + 4].reshape(-1, 3)
                return ((patch[:, 0] > 180) & (patch[:, 1] > 160) & (patch[:, 2] < 110)).mean()
            assert yellow(picked) > 0.3, f"no yellow marker at the {side} click ({px}, {py})"
            assert yellow(before) < 0.05, f"yellow at the {side} click before it was made"

        # 5. Play: the target changes between two frames
        px_, py_, pw_, ph_ = s["widgets"]["play"]
        f0 = s["frame"]
        s1 = _click_until(display, px_ + pw_ / 2, py_ + ph_ / 2, state,
                          lambda s: s["frame"] is not None and s["frame"] > f0 + 5, "playback", timeout=40)
        # the expressions ease in and out (about a second each): over four seconds of play,
        # some frame of target-a differs from the first one shot
        x, y, w, h = s["views"]["target-a"]["rect"]
        a = _shot(display, "03-playing-a.png")
        best, b = 0.0, None
        for k in range(8):
            time.sleep(0.5)
            img = _shot(display, "04-playing-b.png")
            diff = np.abs(a[y:y + h, x:x + w] - img[y:y + h, x:x + w]).sum(axis=2)
            if (diff > 30).mean() > best:
                best, b = float((diff > 30).mean()), img
        assert best > 0.002, f"target-a did not change while playing (at most {best:.4f} of its pixels)"
        import cv2

        cv2.imwrite(str(ART / "04-playing-b.png"), b[:, :, ::-1].astype(np.uint8))
        s2 = _state(state)
        assert s2["frame"] != s1["frame"]
        print(json.dumps(s2["summary"]))
    finally:
        _stop(app, log)
        shutil.copy(tmp_path / "app.log", ART / "app.log") if (tmp_path / "app.log").exists() and ART.exists() else None


@pytest.mark.slow
def test_the_default_app_tracks_and_plays_the_sample_recording(display, tmp_path):
    """`o3dface app` with no arguments: the embedded sample recording, tracked live, drives both
    targets; the colour frame shows as an inset. (Makes the recording on first use: ~1 min.)"""
    state = tmp_path / "state.json"
    env = {**os.environ, "PYTHONPATH": _pythonpath(), "DISPLAY": display, "O3DFACE_APP_STATE": str(state),
           "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    log = open(tmp_path / "app.log", "w")
    app = subprocess.Popen([sys.executable, "-m", "o3dface", "app", "--size", "1000x640", "--render-scale", "0.5",
                            "--picks-dir", str(tmp_path / "picks")], env=env, cwd=tmp_path, stdout=log, stderr=log)
    try:
        s1 = _wait(state, lambda s: s["frames_shown"] >= 5 and s["summary"]["median_tracking_ms"] is not None,
                   300, "tracked frames")
        origin = _window_origin(display)
        a = _shot(display, "05-recording-a.png")
        # about one expression later (the take holds six expressions in 174 frames)
        s2 = _wait(state, lambda s: abs(s["frame"] - s1["frame"]) >= 25 and s["frames_shown"] >= s1["frames_shown"] + 5,
                   90, "frames of another expression")
        b = _shot(display, "06-recording-b.png")
        assert s2["available"] >= s1["available"] >= 5      # frames are read and tracked as it plays
        s2 = _on_screen(s2, origin)
        x, y, w, h = s2["views"]["target-a"]["rect"]
        diff = np.abs(a[y:y + h, x:x + w] - b[y:y + h, x:x + w]).sum(axis=2)
        assert (diff > 30).mean() > 0.001, "target-a did not change while the recording played"
        # the colour inset at the source view's lower left shows the camera image, not the background
        sx, sy, sw, sh = s2["views"]["source"]["rect"]
        corner = b[sy + sh - 40: sy + sh - 10, sx + 10: sx + 60]
        assert corner.std() > 10, "no colour inset"
        print(json.dumps(s2["summary"]))
    finally:
        _stop(app, log)


@pytest.mark.parametrize("renderer", ["scene", "cpu"])
def test_measure_reports_and_exits_with_code_0(display, tmp_path, renderer):
    env = {**os.environ, "PYTHONPATH": _pythonpath(), "DISPLAY": display, "O3DFACE_CACHE": str(tmp_path / "cache"), "OMP_NUM_THREADS": "1"}
    r = subprocess.run([sys.executable, "-m", "o3dface", "app", "--synthetic", "--measure", "6", "--report-memory",
                        "--size", "900x560", "--renderer", renderer, "--picks-dir", str(tmp_path / "picks")],
                       env=env, cwd=tmp_path, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr[-2000:]                # was 139: a crash in Open3D's teardown
    summary = json.loads([x for x in r.stdout.splitlines() if x.startswith("{")][-1])
    assert summary["renderer"] == renderer and summary["frames_shown"] >= 5 and summary["fps"] > 0
    assert len(summary["memory"]["samples"]) >= 2 and summary["memory"]["samples"][0][1] > 50


def test_closing_the_window_exits_with_code_0(display, tmp_path):
    state = tmp_path / "state.json"
    env = {**os.environ, "PYTHONPATH": _pythonpath(), "DISPLAY": display, "O3DFACE_APP_STATE": str(state), "O3DFACE_CACHE": str(tmp_path / "cache"),
           "OMP_NUM_THREADS": "1"}
    log = open(tmp_path / "app.log", "w")
    app = subprocess.Popen([sys.executable, "-m", "o3dface", "app", "--synthetic", "--size", "900x560",
                            "--picks-dir", str(tmp_path / "picks")], env=env, cwd=tmp_path, stdout=log, stderr=log)
    try:
        _wait(state, lambda s: s["frames_shown"] >= 3, 120, "frames")
        _window_origin(display)
        wid = int(_x(display, "search", "--name", "^o3dface$").split()[0])
        _wm_delete(display, wid)                               # what a window manager's close button sends
        assert app.wait(30) == 0
    finally:
        if app.poll() is None:
            app.kill()
        log.close()


def test_source_wireframe_draws_edges_over_the_background(display, tmp_path):
    """Tick "Source wireframe": the shaded source face becomes lines with background between.
    (A full-screen window: the View section is the panel's last.)"""
    app, log, state = _open_paused(display, tmp_path, "--picks-dir", tmp_path / "picks")
    try:
        _wait(state, lambda s: s["frames_shown"] >= 1, 120, "the first frame")
        origin = _window_origin(display)
        time.sleep(2.0)
        s = _on_screen(_state(state), origin)
        x, y, w, h = s["views"]["source"]["rect"]
        box = (slice(y + h // 3, y + 2 * h // 3), slice(x + w // 4, x + 3 * w // 4))   # the middle of the face

        def background(img):
            patch = img[box].reshape(-1, 3)
            return float((patch.sum(axis=1) < 60).mean())
        shaded = _shot(display, "07-shaded.png")
        assert background(shaded) < 0.15, f"the source face is not drawn filled ({background(shaded):.2f})"
        bx, by, bw, bh = s["widgets"]["wire"]
        _click_until(display, bx + 8, by + bh / 2, state, lambda s: s["wireframe"], "the wireframe tick")
        # seen here: while the pointer rests on the panel right after the click, a paused view's
        # in-place update was not always presented (until the pointer moved); a user moves on
        _x(display, "mousemove", x + w // 2, y + 20)
        deadline = time.time() + 30
        while True:
            wire = _shot(display, "08-wireframe.png")
            if background(wire) > 0.3 or time.time() > deadline:
                break
            time.sleep(1.0)
        assert background(wire) > 0.3, f"no background between the edges ({background(wire):.2f})"
        lines = wire[box].reshape(-1, 3)
        assert ((lines[:, 2] > 150) & (lines[:, 0] > 100)).mean() > 0.05, "no light-blue edges"
        assert app.poll() is None, "the app died"
    finally:
        _stop(app, log)
