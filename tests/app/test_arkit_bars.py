"""The app's ARKit section (o3dface.app.arkit_bars): the controller driven through the deformation
worker without a window (weights per frame, the solver fitted again on a new neutral, the Stream
toggle against a real UDP receiver on 127.0.0.1), the bars picture, and the real window under
Xvfb: the bars are drawn and change between two frames, and packets reach a receiver while
Stream is ticked (its URL typed into the field) and stop when it is not. The window's screenshots are kept in
artifacts/gui/ (rerun this test to make them again; docs/app-arkit-bars.png is one of them)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from o3dface.app.arkit_bars import COLUMNS, GROUPS, ArkitBars, draw_bars
from o3dface.app.model import AppModel
from o3dface.app.sources import ExpressionSource
from o3dface.app.worker import RetargetWorker
from o3dface.arkit.livelink import decode_packet
from o3dface.arkit.names import ARKIT_NAMES
from o3dface.arkit.stream import StreamError


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    m = AppModel.from_args(picks_dir=tmp_path_factory.mktemp("picks"))
    src = ExpressionSource(frames_per_expression=10)
    m.neutral = src.neutral
    m.rebuild_rigs()
    return m, src


def _worker(m, bars):
    w = RetargetWorker(m, deliver=None)
    w.arkit = bars
    return w


def test_weights_per_frame_in_range_and_order(model):
    m, src = model
    bars = ArkitBars()
    w = _worker(m, bars)
    rest, peak = w.compute(src.frame(0)).arkit, w.compute(src.frame(25)).arkit
    for a in (rest, peak):
        assert a.shape == (len(ARKIT_NAMES),) == (52,)
        assert a.min() >= 0.0 and a.max() <= 1.0
    assert rest.max() < 0.1                                    # frame 0: about the neutral
    assert peak.max() > 0.5 and np.abs(peak - rest).max() > 0.5
    # the solver's own (unfiltered) answer, in ARKIT_NAMES order
    assert np.allclose(bars.solver.solve(src.frame(25).head), peak, atol=0.35)
    assert bars.builds == 1
    assert sorted(i for _, ids in GROUPS for i in ids) == list(range(52))     # every name once
    assert all(list(ids) == sorted(ids) for _, ids in GROUPS)               # ARKit order inside a group
    assert sorted(g for col in COLUMNS for g in col) == sorted(g for g, _ in GROUPS)


def test_solver_fitted_again_on_a_new_neutral_only(model):
    m, src = model
    bars = ArkitBars(solver=None)
    w = _worker(m, bars)
    w.compute(src.frame(25))
    w.compute(src.frame(26))
    assert bars.builds == 1
    first = bars.solver
    old = m.neutral
    try:
        m.neutral = np.asarray(src.frame(25).head, np.float64).copy()      # "Set neutral" on the peak
        a = w.compute(src.frame(25)).arkit
        assert bars.builds == 2 and bars.solver is not first
        assert a.max() < 0.1                                   # the new neutral's own frame: nothing moves
    finally:
        m.neutral = old


def test_hidden_and_not_streaming_solves_nothing(model):
    m, src = model
    bars = ArkitBars(show=False)
    assert _worker(m, bars).compute(src.frame(25)).arkit is None and bars.builds == 0
    assert ArkitBars().weights(src.frame(25).head, None) is None       # no neutral yet
    bad = src.frame(25).head.copy()
    bad[0, 0] = np.nan
    assert ArkitBars().weights(bad, src.neutral) is None               # said in the status, not raised


def test_stream_toggle_sends_livelink_packets_to_a_real_receiver(model):
    m, src = model
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.5)
    port = sock.getsockname()[1]
    got, done = [], threading.Event()

    def receive():
        while not done.is_set():
            try:
                got.append(sock.recvfrom(4096)[0])
            except socket.timeout:
                continue
            except OSError:
                return
    bars = ArkitBars(show=False)                 # streaming alone is reason enough to solve
    w = _worker(m, bars)
    th = threading.Thread(target=receive, daemon=True)
    th.start()
    try:
        w.compute(src.frame(3))                  # toggle off: nothing sent
        bars.set_stream(f"livelink://127.0.0.1:{port}")
        sent = [w.compute(src.frame(k)).arkit for k in (20, 22, 25)]
        bars.set_stream(None)                    # toggle off again
        w.compute(src.frame(30))
        deadline = time.time() + 10
        while len(got) < 3 and time.time() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)                          # and nothing more comes
    finally:
        done.set()
        th.join(5)
        sock.close()
    assert bars.sent == 0 and "stream off" in bars.status()
    assert len(got) == 3
    packets = [decode_packet(g) for g in got]
    assert [p["frame"] for p in packets] == [20, 22, 25]
    for p, a in zip(packets, sent):
        assert len(p["values"]) == 61 and np.allclose(p["values"][:52], a, atol=1e-6)
        assert p["fps"] == (30, 1)


def test_streamed_head_angles_come_from_the_pose(model):
    from scipy.spatial.transform import Rotation

    from o3dface.arkit.solve import head_angles

    m, src = model
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(5)
    bars = ArkitBars()
    bars.set_stream(f"livelink://127.0.0.1:{sock.getsockname()[1]}")
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("YXZ", [0.3, -0.2, 0.1]).as_matrix()
    pose[:3, 3] = (0, 0, 500)
    try:
        bars.weights(src.frame(25).head, src.neutral, 7, pose)
        bars.weights(src.frame(25).head, src.neutral, 8)             # no pose: angles 0
        a, b = (decode_packet(sock.recvfrom(4096)[0]) for _ in range(2))
    finally:
        sock.close()
    want = head_angles(pose)
    assert np.abs(want).min() > 0.05
    assert np.allclose(a["values"][52:55], want, atol=1e-5) and np.allclose(a["values"][55:], 0)
    assert np.allclose(b["values"][52:], 0) and (a["frame"], b["frame"]) == (7, 8)


def test_stream_destinations():
    bars = ArkitBars()
    for bad in ("livelink://0.0.0.0:11111", "vmc://255.255.255.255", "http://127.0.0.1:80"):
        with pytest.raises(StreamError):
            bars.set_stream(bad)
    assert not bars.streaming
    bars.set_stream("vmc://")
    assert bars._dest == ("vmc", "127.0.0.1", 39539)
    bars.set_stream("livelink://")
    assert bars._dest == ("livelink", "127.0.0.1", 11111)


def test_draw_bars_follows_the_weights():
    zero, one = draw_bars(np.zeros(52)), draw_bars(np.ones(52))
    assert zero.shape == one.shape and zero.dtype == np.uint8
    green = lambda img: ((img[..., 1] > 150) & (img[..., 0] < 120) & (img[..., 2] < 160)).sum()   # noqa: E731
    assert green(zero) == 0 and green(one) > 52 * 20
    w = np.zeros(52)
    w[ARKIT_NAMES.index("jawOpen")] = 1.0
    assert 0 < green(draw_bars(w)) < green(one) / 20


def test_picture_only_when_shown_and_changed(model):
    m, src = model
    bars = ArkitBars()
    res = _worker(m, bars).compute(src.frame(25))
    assert res.arkit_image is not None and np.array_equal(res.arkit_image, draw_bars(res.arkit))
    w = res.arkit
    assert bars.picture(w) is None                    # within PICTURE_EVERY_S of the last one
    bars.PICTURE_EVERY_S = 0.0
    assert bars.picture(w) is None                    # the same weights: keep the picture
    w2 = w.copy()
    w2[ARKIT_NAMES.index("jawOpen")] = 1.0 - w2[ARKIT_NAMES.index("jawOpen")]
    assert bars.picture(w2) is not None
    bars.show = False
    assert bars.picture(w) is None


# ---- the real window ---------------------------------------------------------------------------

@pytest.mark.gui
def test_bars_are_drawn_and_change_between_frames(tmp_path):
    import shutil

    from test_retarget_app import _on_screen, _pythonpath, _shot, _state, _stop, _wait, _window_origin, _x, _click, _click_until

    if any(shutil.which(t) is None for t in ("Xvfb", "xdotool", "import")):
        pytest.skip("needs Xvfb, xdotool, import (apt-get install xvfb xdotool imagemagick)")
    from o3dface.app.launch import start_xvfb, stop_xvfb

    xvfb, display = start_xvfb("1280x1400x24")
    if xvfb is None:
        pytest.skip("Xvfb did not start")
    state = tmp_path / "state.json"
    env = {**os.environ, "PYTHONPATH": _pythonpath(), "DISPLAY": display, "O3DFACE_APP_STATE": str(state),
           "O3DFACE_CACHE": str(tmp_path / "cache"), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    log = open(tmp_path / "app.log", "w")
    # a window tall enough for the whole panel (the section is its last; a person scrolls to it)
    app = subprocess.Popen([sys.executable, "-m", "o3dface", "app", "--synthetic", "--size", "1280x1380",
                            "--out", str(tmp_path / "out")], env=env, cwd=tmp_path, stdout=log, stderr=log)
    try:
        _wait(state, lambda s: s["frames_shown"] >= 3 and s["arkit"]["weights"] is not None, 120, "weights")
        origin = _window_origin(display)
        green = lambda img: ((img[..., 1] > 150) & (img[..., 0] < 120) & (img[..., 2] < 160)).sum()  # noqa: E731
        changed = lambda a, b: (np.abs(a - b).sum(axis=2) > 60).mean()                      # noqa: E731

        def bars(name):
            s = _on_screen(_state(state), origin)
            x, y, w, h = s["widgets"]["arkit_image"]
            img = _shot(display, name)
            return s, img[y:y + h, x:x + w]
        shots = []
        for k in range(12):                       # the synthetic source plays one expression after another
            s, crop = bars(f"50-arkit-bars-{k % 2}.png")
            shots.append((s, crop))
            if len(shots) >= 2 and changed(shots[0][1], crop) > 0.01:
                break
            time.sleep(1.0)
        (s0, a), (s1, b) = shots[0], shots[-1]
        assert a.shape[0] > 200 and a.shape[1] > 200, "the bars picture is not on screen"
        assert green(a) > 100 or green(b) > 100, "no bar is drawn"
        assert changed(a, b) > 0.01, "the bars did not change between two frames"
        assert s0["arkit"]["weights"] != s1["arkit"]["weights"] and s1["arkit"]["builds"] == 1
        assert len(s1["arkit"]["weights"]) == 52

        # the Stream toggle, as a person uses it: type the URL of a receiver, tick Stream
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(0.5)
        port = sock.getsockname()[1]
        got = []

        def receive():
            while True:
                try:
                    got.append(sock.recvfrom(4096)[0])
                except socket.timeout:
                    continue
                except OSError:
                    return
        th = threading.Thread(target=receive, daemon=True)
        th.start()
        try:
            time.sleep(1.0)
            assert not got, "packets before the toggle was on"
            ux, uy, uw, uh = s1["widgets"]["arkit_url"]
            _click(display, ux + uw // 2, uy + uh // 2)
            _x(display, "key", "ctrl+a")
            _x(display, "type", "--delay", "40", f"livelink://127.0.0.1:{port}")
            _x(display, "key", "Return")
            cx, cy, cw, ch = s1["widgets"]["arkit_stream"]
            s2 = _click_until(display, cx + 8, cy + ch // 2, state, lambda s: s["arkit"]["sent"] >= 5,
                              "packets sent")
            assert f"127.0.0.1:{port}" in s2["arkit"]["status"], s2["arkit"]["status"]
            time.sleep(1.0)
            _shot(display, "51-arkit-streaming.png")
            deadline = time.time() + 10
            while len(got) < 5 and time.time() < deadline:
                time.sleep(0.2)
            assert len(got) >= 5, f"{len(got)} packets arrived"
            packets = [decode_packet(g) for g in got[:5]]
            assert all(len(p["values"]) == 61 and min(p["values"][:52]) >= 0 and max(p["values"][:52]) <= 1
                       for p in packets)
            frames = [p["frame"] for p in packets]
            assert len(set(frames)) > 1, frames                  # a moving take, frame by frame
            _click_until(display, cx + 8, cy + ch // 2, state, lambda s: s["arkit"]["status"] == "stream off",
                         "the stream off")
            time.sleep(1.0)
            n = len(got)
            time.sleep(1.5)
            assert len(got) == n, "packets after the toggle was off"
        finally:
            sock.close()
    finally:
        _stop(app, log)
        stop_xvfb(xvfb)
