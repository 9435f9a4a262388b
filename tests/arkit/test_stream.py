"""o3dface stream against real receivers on 127.0.0.1 (a UDP socket, python-osc's server)."""

import socket
import threading

import numpy as np
import pytest

from o3dface.arkit.livelink import decode_packet, write_livelink_csv
from o3dface.arkit.names import ARKIT_NAMES
from o3dface.arkit.stream import StreamError, main, parse_destination
from o3dface.cli import UserError

T = 12


@pytest.fixture
def take(tmp_path):
    rng = np.random.default_rng(7)
    W = rng.uniform(0, 1, (T, 52))
    W[:, ARKIT_NAMES.index("jawOpen")] = np.arange(T) / T      # says which frame a packet is
    P = rng.uniform(-0.3, 0.3, (T, 9))
    return write_livelink_csv(tmp_path / "take.csv", W, P, fps=30), W, P


def test_livelink_packets_arrive_in_order(take):
    path, W, P = take
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(5)
    port = sock.getsockname()[1]
    got = []

    def receive():
        try:
            for _ in range(T):
                got.append(sock.recvfrom(4096)[0])
        except OSError:
            pass
    th = threading.Thread(target=receive)
    th.start()
    assert main(["--recording", str(path), "--to", f"livelink://127.0.0.1:{port}", "--subject", "me",
                 "--fps", "30"]) == 0
    th.join(10)
    sock.close()
    assert len(got) == T
    packets = [decode_packet(g) for g in got]
    assert [p["frame"] for p in packets] == list(range(T))
    for k, p in enumerate(packets):
        assert p["version"] == 6 and p["subject"] == "me" and p["fps"] == (30, 1) and len(p["values"]) == 61
        assert np.allclose(p["values"][:52], W[k], atol=1e-6) and np.allclose(p["values"][52:], P[k], atol=1e-6)


def test_vmc_messages_arrive_in_order(take):
    pytest.importorskip("pythonosc")
    from pythonosc.dispatcher import Dispatcher
    from pythonosc.osc_server import BlockingOSCUDPServer

    path, W, _ = take
    log = []
    d = Dispatcher()
    d.map("/VMC/Ext/Blend/Val", lambda addr, name, value: log.append((name, value)))
    d.map("/VMC/Ext/Blend/Apply", lambda addr, *a: log.append("apply"))
    server = BlockingOSCUDPServer(("127.0.0.1", 0), d)      # one datagram at a time, in order
    th = threading.Thread(target=server.serve_forever)
    th.start()
    try:
        assert main(["--recording", str(path), "--to", f"vmc://127.0.0.1:{server.server_address[1]}",
                     "--names", "pascal"]) == 0
        import time

        for _ in range(100):                       # the server thread handles the last datagrams
            if log.count("apply") >= T:
                break
            time.sleep(0.05)
    finally:
        server.shutdown()
        server.server_close()
        th.join()
    frames, cur = [], {}
    for e in log:
        if e == "apply":
            frames.append(cur)
            cur = {}
        else:
            cur[e[0]] = e[1]
    assert len(frames) == T and not cur
    jaw = [f["JawOpen"] for f in frames]
    assert np.allclose(jaw, np.arange(T) / T, atol=1e-6)              # in order, each frame once
    assert all(len(f) == 52 for f in frames)
    assert frames[3]["EyeBlinkLeft"] == pytest.approx(W[3, 0], abs=1e-6)


def test_destinations():
    assert parse_destination("livelink://") == ("livelink", "127.0.0.1", 11111)
    assert parse_destination("vmc://localhost") == ("vmc", "localhost", 39539)
    assert parse_destination("vmc://127.0.0.1:40000") == ("vmc", "127.0.0.1", 40000)
    with pytest.raises(StreamError, match="refusing to send to 0.0.0.0"):
        parse_destination("livelink://0.0.0.0:11111")
    assert parse_destination("livelink://0.0.0.0:1", allow_any_host=True)[1] == "0.0.0.0"
    with pytest.raises(StreamError, match="unknown destination"):
        parse_destination("http://x")
    with pytest.raises(UserError, match="no such file"):
        main(["--recording", "/nonexistent/x.mkv", "--to", "livelink://127.0.0.1:9"])
