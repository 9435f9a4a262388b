"""The viewer's web server: the page, its three files and the take's folder, read-only.

    srv = ViewServer("takes/t1")            # binds 127.0.0.1 on a free port
    print(srv.url); srv.serve_forever()      # or srv.start() (a daemon thread) ... srv.stop()

What it answers (GET and HEAD only; anything else 501 from http.server):
    /                  the page                 /static/NAME   the page's script, style, three.js
    /take.json         o3dface.view.take.describe_take of the folder, fresh on every request
    /take/REL          a regular file of the take, REL relative (.glb .json .csv .png .jpg),
                       none hidden (no segment starting with '.')
Everything else is 404, and a path with '..', '.', empty or backslash segments, a NUL or an
absolute name (before or after %-decoding) is 403, as is a file whose real path (symlinks
followed) leaves the take's folder. No directory is ever listed. Every answer carries a
Content-Security-Policy (the page's own origin only; blob: and data: for glTF textures) and
nosniff; the Host header must name this server (no DNS rebinding) unless --host was given.
Threads: each request runs in its own daemon thread; nothing is shared but the folder path.
"""

from __future__ import annotations

import http.server
import json
import os
import shutil
import stat
import sys
import threading
from pathlib import Path
from urllib.parse import unquote, urlsplit

from .take import TakeError, describe_take

__all__ = ["ViewServer", "STATIC", "CSP", "page_html"]

STATIC = Path(__file__).parent / "static"
# the files under /static/ (a fixed list: nothing else there is served)
STATIC_FILES = {"three.min.js": "text/javascript", "view.js": "text/javascript", "view.css": "text/css"}
TAKE_TYPES = {".glb": "model/gltf-binary", ".json": "application/json", ".csv": "text/csv; charset=utf-8",
              ".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}
CSP = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; "
       "connect-src 'self' blob: data:; base-uri 'none'; form-action 'none'; frame-ancestors 'none'")


def page_html(head, body_attrs=""):
    """The page (static/index.html) with `head` (tags for its style and scripts) put in."""
    text = (STATIC / "index.html").read_text(encoding="utf-8")
    return text.replace("<!--HEAD-->", head).replace("<!--ATTRS-->", body_attrs)


_SERVED_HEAD = ('<link rel="stylesheet" href="/static/view.css">\n<script src="/static/three.min.js"></script>\n'
                '<script src="/static/view.js"></script>')


def _clean(path):
    """The %-decoded request path split into segments, or None when it is not allowed."""
    if not path.startswith("/") or path.startswith("//"):
        return None
    raw = urlsplit(path).path
    text = unquote(raw, errors="strict") if "%" in raw else raw
    if "\0" in text or "\\" in text or "%" in text:       # a NUL, a backslash, or encoded twice
        return None
    segs = text.split("/")[1:]
    if segs == [""]:
        return []
    if any(s in ("", ".", "..") for s in segs) or ":" in segs[0]:
        return None
    return segs


class _Handler(http.server.BaseHTTPRequestHandler):
    server_version = "o3dface-view"
    sys_version = ""
    protocol_version = "HTTP/1.1"
    timeout = 60                              # an idle connection's thread ends after a minute

    def log_message(self, fmt, *args):       # quiet: errors only
        if self.server.verbose:
            super().log_message(fmt, *args)

    def _headers(self, code, mime, length):
        self.send_response(code)
        self.send_header("Content-Type", mime)
        self.send_header("Content-Length", str(length))
        self.send_header("Content-Security-Policy", CSP)
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        self.send_header("Cache-Control", "no-store")
        self.end_headers()

    def _send(self, code, mime, data):
        self._headers(code, mime, len(data))
        if self.command != "HEAD":
            self.wfile.write(data)

    def _error(self, code, text):
        self._send(code, "text/plain; charset=utf-8", f"{code} {text}\n".encode())

    def _host_ok(self):
        if self.server.any_host:
            return True
        host = (self.headers.get("Host") or "").lower()
        return host in self.server.hosts

    def do_HEAD(self):
        self.do_GET()

    def do_GET(self):
        if not self._host_ok():
            return self._error(403, "forbidden host")
        try:
            segs = _clean(self.path)
        except UnicodeDecodeError:
            segs = None
        if segs is None:
            return self._error(403, "forbidden")
        if segs == [] or segs == ["index.html"]:
            return self._send(200, "text/html; charset=utf-8", page_html(_SERVED_HEAD).encode())
        if len(segs) == 2 and segs[0] == "static" and segs[1] in STATIC_FILES:
            return self._file(STATIC / segs[1], STATIC_FILES[segs[1]])
        if segs == ["take.json"]:
            try:
                doc = describe_take(self.server.take)
            except TakeError as exc:
                return self._send(404, "application/json", json.dumps({"error": str(exc)}).encode())
            return self._send(200, "application/json", json.dumps(doc, separators=(",", ":")).encode())
        if len(segs) >= 2 and segs[0] == "take":
            mime = TAKE_TYPES.get(Path(segs[-1]).suffix.lower())
            if mime is None or any(x.startswith(".") for x in segs):      # no hidden files (partial state, lock)
                return self._error(404, "not found")
            root = self.server.take.resolve()
            p = root.joinpath(*segs[1:])
            try:
                real = p.resolve(strict=True)
            except (OSError, RuntimeError):
                return self._error(404, "not found")
            if real != root and root not in real.parents:
                return self._error(403, "forbidden")
            return self._file(real, mime)
        return self._error(404, "not found")

    def _file(self, path, mime):
        try:
            fh = open(path, "rb")
        except OSError:
            return self._error(404, "not found")
        with fh:
            st = os.fstat(fh.fileno())
            if not stat.S_ISREG(st.st_mode):
                return self._error(404, "not found")
            self._headers(200, mime, st.st_size)
            if self.command != "HEAD":
                try:
                    shutil.copyfileobj(fh, self.wfile, 1 << 20)
                except (BrokenPipeError, ConnectionResetError):
                    pass


class _Server(http.server.ThreadingHTTPServer):
    daemon_threads = True


class ViewServer:
    """The server of one take folder (see the module docstring).

    take : the folder.  host : the address to bind (127.0.0.1; anything else is announced on
    stderr).  port : 0 for a free one.  The folder need not be a finished take (a running
    retarget), nor exist yet: the page says what is missing.
    """

    def __init__(self, take, host="127.0.0.1", port=0, verbose=False):
        self.httpd = _Server((host, int(port)), _Handler)
        self.httpd.take = Path(take)
        self.httpd.verbose = verbose
        self.httpd.any_host = host not in ("127.0.0.1", "localhost", "::1")
        h, p = self.httpd.server_address[:2]
        self.host, self.port = h, p
        self.httpd.hosts = {f"{n}:{p}" for n in ("127.0.0.1", "localhost", "[::1]")}
        self._thread = None
        if self.httpd.any_host:
            print(f"WARNING: o3dface view is listening on {host}:{p}, not only this computer: anyone who can "
                  "reach this address can see the take", file=sys.stderr)

    @property
    def url(self):
        host = "127.0.0.1" if self.host in ("0.0.0.0", "::") else self.host
        return f"http://{host}:{self.port}/"

    def serve_forever(self):
        """Serve on this thread until stop() or Ctrl-C (then the socket is closed)."""
        try:
            self.httpd.serve_forever(poll_interval=0.2)
        finally:
            self.httpd.server_close()

    def start(self):
        """Serve from a daemon thread; returns self."""
        self._thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.2},
                                        name="o3dface-view", daemon=True)
        self._thread.start()
        return self

    def stop(self):
        """Stop serving and close the socket."""
        if self._thread is not None:
            self.httpd.shutdown()
            self._thread.join()
            self._thread = None
        self.httpd.server_close()
