"""o3dface.view.server against a real socket on 127.0.0.1: what it serves and what it refuses."""

import http.client
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from o3dface.view.server import CSP, ViewServer


@pytest.fixture
def server(take):
    srv = ViewServer(take).start()
    yield srv
    srv.stop()


def get(srv, path, method="GET", headers=None):
    c = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=10)
    c.putrequest(method, path, skip_host=True, skip_accept_encoding=True)    # the path exactly as given
    for k, v in {"Host": f"127.0.0.1:{srv.port}", **(headers or {})}.items():
        c.putheader(k, v)
    c.endheaders()
    r = c.getresponse()
    body = r.read()
    c.close()
    return r.status, dict(r.getheaders()), body


def test_binds_loopback_only_by_default(server):
    assert server.httpd.socket.getsockname()[0] == "127.0.0.1"
    assert server.url == f"http://127.0.0.1:{server.port}/"


def test_page_static_and_take_files(server, take):
    code, h, body = get(server, "/")
    assert code == 200 and h["Content-Type"].startswith("text/html") and b"/static/view.js" in body
    assert h["Content-Security-Policy"] == CSP and h["X-Content-Type-Options"] == "nosniff"
    code, h, body = get(server, "/static/three.min.js")
    assert code == 200 and h["Content-Type"] == "text/javascript" and len(body) > 100_000
    code, h, body = get(server, "/take.json")
    assert code == 200 and json.loads(body)["name"] == "fixture"
    code, h, body = get(server, "/take/face/face.glb")
    assert code == 200 and h["Content-Type"] == "model/gltf-binary" and body == (take / "face" / "face.glb").read_bytes()
    code, h, body = get(server, "/take/frames.csv", method="HEAD")
    assert code == 200 and body == b"" and int(h["Content-Length"]) == (take / "frames.csv").stat().st_size


@pytest.mark.parametrize("path", ["/../../etc/passwd", "/take/../../etc/passwd", "/take/%2e%2e/%2e%2e/etc/passwd",
                                  "/take/%2E%2E%2F%2E%2E%2Fetc%2Fpasswd", "/take/..%5c..%5cetc%5cpasswd",
                                  "/take//etc/passwd", "//etc/passwd", "/take/%252e%252e/run.json",
                                  "/take/face/./face.glb", "/take/run.json%00.glb", "http://evil/take/run.json",
                                  "/static/../view/server.py", "/static/%2e%2e/server.py"])
def test_traversal_is_refused(server, path):
    code, _, body = get(server, path)
    assert code in (403, 404) and b"root:" not in body


def test_no_directory_listing_and_only_known_files(server, take):
    (take / ".o3dface-partial").mkdir()
    (take / ".o3dface-partial" / "config.json").write_text("{}")
    (take / ".secret.json").write_text("{}")
    for path in ("/take/", "/take/face", "/take/face/", "/static/", "/static/index.html", "/static/LICENSE-three.txt",
                 "/take/source/.hidden.py", "/favicon.ico", "/take/.o3dface-partial/track-0000000.npz",
                 "/take/.o3dface-partial/config.json", "/take/.secret.json"):
        code, _, body = get(server, path)
        assert code in (403, 404), path


def test_symlinks_out_of_the_folder(server, take, tmp_path):
    secret = tmp_path / "secret.json"
    secret.write_text('{"secret": 1}')
    os.symlink(secret, take / "escape.json")
    os.symlink(tmp_path, take / "up")
    os.symlink(take / "run.json", take / "inside.json")          # a link inside the folder is fine
    assert get(server, "/take/escape.json")[0] == 403
    assert get(server, "/take/up/secret.json")[0] == 403
    code, _, body = get(server, "/take/inside.json")
    assert code == 200 and json.loads(body)["name"] == "fixture"


def test_other_hosts_and_methods(server):
    assert get(server, "/", headers={"Host": "evil.example:80"})[0] == 403        # DNS rebinding
    assert get(server, "/", headers={"Host": f"localhost:{server.port}"})[0] == 200
    assert get(server, "/take.json", method="POST")[0] == 501
    assert get(server, "/take.json", method="PUT")[0] == 501


def test_huge_requests(server):
    assert get(server, "/" + "a" * 70_000)[0] == 414
    with socket.create_connection(("127.0.0.1", server.port), timeout=10) as s:
        s.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n" + b"X-A: b\r\n" * 200 + b"\r\n")
        assert s.recv(100).split()[1] == b"431"                       # too many headers


def test_missing_take_and_corrupt_glb(tmp_path, take):
    srv = ViewServer(tmp_path / "nothing").start()
    try:
        code, _, body = get(srv, "/take.json")
        assert code == 404 and "no such take folder" in json.loads(body)["error"]
        assert get(srv, "/")[0] == 200                                    # the page says so itself
    finally:
        srv.stop()
    (take / "face" / "face.glb").write_bytes(b"not a glb at all")
    srv = ViewServer(take).start()
    try:                                                                  # served as it is: the page reports it
        assert get(srv, "/take/face/face.glb")[2] == b"not a glb at all"
    finally:
        srv.stop()


def test_a_take_being_written_grows(tmp_path, take):
    import numpy as np

    t = tmp_path / "live"
    (t / ".o3dface-partial").mkdir(parents=True)
    srv = ViewServer(t).start()
    try:
        assert json.loads(get(srv, "/take.json")[2])["frames"]["frame"] == []
        np.savez(t / ".o3dface-partial" / "track-0000000.npz", index=np.arange(2), timestamp=np.arange(2) / 30,
                 ok=np.array([True, True]), reason=np.array(["", ""]))
        doc = json.loads(get(srv, "/take.json")[2])
        assert doc["frames"]["frame"] == [0, 1] and not doc["complete"]
    finally:
        srv.stop()


def _start_cli(args):
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    p = subprocess.Popen([sys.executable, "-m", "o3dface", "view", *args], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=env)
    return p, p.stdout.readline()


def test_cli_serves_and_stops_on_ctrl_c(take):
    p, line = _start_cli([str(take)])
    try:
        assert line.startswith("o3dface view: http://127.0.0.1:")
        port = int(line.split(":")[3].split("/")[0])
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
        c.request("GET", "/take.json")
        assert c.getresponse().status == 200
        c.close()
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=20) == 0
        assert "stopped" in p.stderr.read()
    finally:
        p.kill() if p.poll() is None else None
    p, line = _start_cli([str(take)])                 # and on SIGTERM (kill, a service manager)
    try:
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=20) == 0 and "stopped" in p.stderr.read()
    finally:
        p.kill() if p.poll() is None else None


def test_cli_host_is_announced_and_errors_are_one_line(take, tmp_path):
    p, line = _start_cli([str(take), "--host", "0.0.0.0"])
    try:
        deadline = time.time() + 20
        err = ""
        while "WARNING" not in err and time.time() < deadline:
            err += p.stderr.readline()
        assert "WARNING: o3dface view is listening on 0.0.0.0" in err and "anyone" in err
    finally:
        p.send_signal(signal.SIGINT)
        p.wait(timeout=20)
    r = subprocess.run([sys.executable, "-m", "o3dface", "view", str(tmp_path / "nope")], capture_output=True,
                       text=True, env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])})
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "no such take folder" in r.stderr


def test_open_take_for_the_desktop_app(take):
    from urllib.request import urlopen

    from o3dface.view import _servers, open_take

    url = open_take(take)
    try:
        assert url.startswith("http://127.0.0.1:")
        with urlopen(url + "take.json", timeout=10) as r:
            assert json.loads(r.read())["name"] == "fixture"
    finally:
        _servers.pop().stop()


def test_ctrl_c_stops_it_even_when_started_with_sigint_ignored(take):
    """A background job of a non-interactive shell (CI, `cmd &` in a script) starts with SIGINT
    ignored, and Python then installs no KeyboardInterrupt handler: the CLI installs its own."""
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    p = subprocess.Popen([sys.executable, "-m", "o3dface", "view", str(take)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=env,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        assert p.stdout.readline().startswith("o3dface view: http://127.0.0.1:")
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=20) == 0 and "stopped" in p.stderr.read()
    finally:
        p.kill() if p.poll() is None else None
