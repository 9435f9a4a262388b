"""Starting and leaving the app: the renderer choice, a screen to draw on, a clean exit.

    renderer = resolve_renderer("auto")       # "scene" (Open3D's renderer) or "cpu"
    xvfb = ensure_screen(args, UserError)     # no DISPLAY: one line and exit 2, or Xvfb for --measure
    leave(0, xvfb)                            # exit code 0 without Open3D's teardown crash

Thread role: main thread, before and after the GUI runs.
"""

from __future__ import annotations

import os
import sys
import time

__all__ = ["leave", "resolve_renderer", "has_screen", "ensure_screen", "start_xvfb", "stop_xvfb"]


def leave(code, xvfb=None):
    """Exit now with `code`. Open3D 0.20 crashes (SIGSEGV) while tearing its renderer down,
    after `run()` returns or on `quit()`; every file is written (atomically) before this, so
    the process leaves without running those destructors."""
    stop_xvfb(xvfb)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def resolve_renderer(name):
    """'scene' or 'cpu' for a --renderer choice ('auto': scene where Open3D can update a
    tensor mesh in place, i.e. has t.geometry and Scene.UPDATE_POINTS_FLAG / COLORS_FLAG)."""
    if name in ("scene", "cpu"):
        return name
    try:
        import open3d as o3d
        import open3d.visualization.rendering as rendering

        ok = hasattr(o3d, "t") and hasattr(rendering.Scene, "UPDATE_POINTS_FLAG") and \
            hasattr(rendering.Scene, "UPDATE_COLORS_FLAG") and hasattr(o3d.visualization.gui, "SceneWidget")
    except ImportError:
        ok = False
    return "scene" if ok else "cpu"


def has_screen():
    return sys.platform in ("darwin", "win32") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def ensure_screen(args, UserError):
    """No screen: with --measure, start Xvfb (when installed) and say so; else one line saying
    what to do (exit 2). Returns the Xvfb process we started, or None."""
    import shutil

    if has_screen():
        return None
    if not args.measure or shutil.which("Xvfb") is None:
        raise UserError("no screen to open a window on (DISPLAY is not set): run it on a desktop, or on a "
                        "virtual screen with `xvfb-run -a -s '-screen 0 1280x800x24' o3dface app`")
    proc, display = start_xvfb()
    if proc is None:
        raise UserError("no screen (DISPLAY is not set) and Xvfb did not start: try `xvfb-run -a o3dface app`")
    os.environ["DISPLAY"] = display
    print(f"o3dface app: no screen: started a virtual one (Xvfb {display}) for --measure", file=sys.stderr)
    return proc


def start_xvfb(screen="1920x1200x24", timeout=20.0):
    """Start Xvfb on a free display: (process, ':N'), or (None, None) if it did not start."""
    import subprocess

    r, w = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(w), "-screen", "0", screen, "-nolisten", "tcp"],
                            pass_fds=(w,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(w)
    num, deadline = b"", time.time() + timeout
    while not num.endswith(b"\n") and time.time() < deadline:
        chunk = os.read(r, 16)
        if not chunk:
            break
        num += chunk
    os.close(r)
    if not num.strip():
        proc.kill()
        return None, None
    return proc, f":{num.decode().strip()}"


def stop_xvfb(proc):
    if proc is not None and proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(5)
        except Exception:  # noqa: BLE001 - leaving anyway
            proc.kill()
