"""The `o3dface view` command (see o3dface.view)."""

from __future__ import annotations

import argparse
import signal
import sys


def _stop(signum, frame):
    raise KeyboardInterrupt


def _parser():
    ap = argparse.ArgumentParser(prog="o3dface view", description="look at a take in a web browser: the performer "
                                 "and every target on one timeline (three.js)")
    ap.add_argument("take", metavar="TAKE_DIR", help="a take folder written by `o3dface retarget` (may still be running)")
    ap.add_argument("--port", type=int, default=0, help="the port (default: a free one)")
    ap.add_argument("--host", default="127.0.0.1",
                    help="the address to listen on (default 127.0.0.1, this computer only; anything else lets "
                         "others on the network see the take)")
    ap.add_argument("--open", action="store_true", help="open the page in the default browser")
    ap.add_argument("--html", metavar="OUT.html", help="write the viewer as one self-contained file instead of serving")
    ap.add_argument("--max-mb", type=float, default=None,
                    help="with --html: the largest file to write (default 100); past it the characters' morph "
                         "normals, then frames or components are dropped, with a warning")
    return ap


def main(argv=None):
    from ..cli import UserError
    from .take import TakeError, describe_take

    args = _parser().parse_args(argv)
    try:
        describe_take(args.take)                 # one clear error for a missing or broken take
    except TakeError as exc:
        raise UserError(str(exc)) from None
    if args.html:
        from .html import DEFAULT_MAX_MB, write_html

        try:
            size, dropped = write_html(args.take, args.html, args.max_mb or DEFAULT_MAX_MB)
        except TakeError as exc:
            raise UserError(str(exc)) from None
        for d in dropped:
            print(f"warning: {d}", file=sys.stderr)
        print(f"{args.html}: {size / 1e6:.1f} MB")
        return 0
    if args.max_mb is not None:
        raise UserError("--max-mb is for --html")
    if not 0 <= args.port <= 65535:
        raise UserError(f"--port {args.port}: not a port (0-65535)")
    from .server import ViewServer

    signal.signal(signal.SIGTERM, _stop)          # `kill` stops it as cleanly as Ctrl-C
    # Ctrl-C stops it even where it was started with SIGINT ignored (a background job of a
    # non-interactive shell inherits that, and Python then installs no handler of its own)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    srv = None
    try:
        srv = ViewServer(args.take, args.host, args.port)
        print(f"o3dface view: {srv.url}  (Ctrl-C stops)", flush=True)
        if args.open:
            import webbrowser

            webbrowser.open(srv.url)
        srv.serve_forever()
    except KeyboardInterrupt:
        if srv is not None:
            srv.httpd.server_close()
        print("o3dface view: stopped", file=sys.stderr)
    return 0
