"""Starting the app: no screen is one line and exit code 2; the renderer choice."""

import os
import subprocess
import sys
from pathlib import Path

from o3dface.app.launch import resolve_renderer

ROOT = Path(__file__).resolve().parents[2]


def test_no_screen_is_one_line_and_exit_2(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["O3DFACE_CACHE"] = str(tmp_path)
    r = subprocess.run([sys.executable, "-m", "o3dface", "app", "--synthetic"], env=env, cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "xvfb-run -a" in lines[0] and "DISPLAY is not set" in lines[0], r.stderr


def test_renderer_choice():
    assert resolve_renderer("cpu") == "cpu" and resolve_renderer("scene") == "scene"
    assert resolve_renderer("auto") == "scene"        # open3d 0.20 updates tensor meshes in place
