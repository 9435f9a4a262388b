"""`o3dface view`: a take as a web page (three.js), served from this computer or as one file.

    from o3dface.view import open_take
    url = open_take("takes/t1")          # a server on 127.0.0.1 in a daemon thread; open url

    o3dface view TAKE_DIR [--port P] [--host H] [--open]     serve it (Ctrl-C stops)
    o3dface view TAKE_DIR --html OUT.html [--max-mb M]       one self-contained file

The page shows the tracked performer and every target side by side on one timeline, the 38
controls on each, and a status strip from frames.csv. See docs/view.md.
"""

from __future__ import annotations

__all__ = ["open_take"]

_servers = []


def open_take(take_dir, browser=False):
    """Serve `take_dir` on 127.0.0.1 (a free port) from a daemon thread; returns the page's URL.
    browser : also open it in the default browser. The server lives as long as the process
    (for the desktop app's "Open in browser"); any thread may call this."""
    from .server import ViewServer

    srv = ViewServer(take_dir).start()
    _servers.append(srv)
    if browser:
        import webbrowser

        webbrowser.open(srv.url)
    return srv.url
