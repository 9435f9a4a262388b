"""Filament's graphics API: OpenGL where Vulkan has only a software device; pictures upright on both."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import o3dface.app.launch as launch

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def asked(monkeypatch):
    calls = []
    monkeypatch.setattr(launch, "_select", lambda kind: calls.append(kind) or True)
    monkeypatch.setattr(launch.sys, "platform", "linux")
    monkeypatch.setattr(launch, "_flip_images", False)
    monkeypatch.setattr(launch, "has_opengl", lambda: True)
    return calls


def test_auto_takes_opengl_where_vulkan_has_only_a_software_device(asked, monkeypatch):
    monkeypatch.setattr(launch, "vulkan_devices", lambda: [(4, "llvmpipe (LLVM 15.0.6, 256 bits)")])
    said = launch.select_backend("auto")
    assert asked == ["opengl"] and said.startswith("opengl") and "llvmpipe" in said
    assert launch._flip_images                              # its ImageWidgets are drawn flipped


def test_auto_takes_opengl_where_there_is_no_vulkan_device(asked, monkeypatch):
    monkeypatch.setattr(launch, "vulkan_devices", lambda: [])
    assert launch.select_backend("auto") == "opengl (no Vulkan device)" and asked == ["opengl"]


def test_auto_stays_on_vulkan_where_there_is_no_opengl_driver(asked, monkeypatch):
    monkeypatch.setattr(launch, "vulkan_devices", lambda: [(4, "llvmpipe")])
    monkeypatch.setattr(launch, "has_opengl", lambda: False)
    said = launch.select_backend("auto")
    assert asked == [] and "no OpenGL driver" in said and "libgl1-mesa-dri" in said


def test_auto_leaves_a_hardware_device_to_open3d(asked, monkeypatch):
    monkeypatch.setattr(launch, "vulkan_devices", lambda: [(4, "llvmpipe"), (2, "NVIDIA H100")])
    said = launch.select_backend("auto")
    assert asked == [] and "NVIDIA H100" in said and not launch._flip_images


def test_a_named_backend_is_asked_for_and_an_unknown_one_refused(asked):
    assert launch.select_backend("vulkan") == "vulkan" and asked == ["vulkan"] and not launch._flip_images
    with pytest.raises(ValueError, match="unknown backend 'metal'; known: auto, opengl, vulkan"):
        launch.select_backend("metal")


def test_vulkan_devices_are_type_and_name_pairs():
    devices = launch.vulkan_devices()
    if not devices:
        pytest.skip("no Vulkan device here")
    for kind, name in devices:
        assert 0 <= kind <= 4 and isinstance(name, str) and name


def test_opengl_needs_mesa_with_its_rasteriser_or_nvidia(monkeypatch, tmp_path):
    import ctypes
    import ctypes.util

    libs = {"GLX_mesa": "libGLX_mesa.so.0", "GL": "libGL.so.1"}
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: libs.get(name))
    monkeypatch.setattr(ctypes, "CDLL", lambda path: object())          # every library found loads
    monkeypatch.setattr(launch, "DRI_DIRS", (str(tmp_path),))
    monkeypatch.setenv("LIBGL_DRIVERS_PATH", "")
    assert not launch.has_opengl()                         # Mesa's GLX but no swrast_dri.so
    (tmp_path / "swrast_dri.so").write_bytes(b"")
    assert launch.has_opengl()
    libs.pop("GLX_mesa")
    assert not launch.has_opengl()                         # a bare libGL is not a driver
    libs["GLX_nvidia"] = "libGLX_nvidia.so.0"
    assert launch.has_opengl()


SHOW = textwrap.dedent("""
    import os, sys, time
    import numpy as np
    import open3d.visualization.gui as gui
    from o3dface.app.launch import select_backend, widget_image
    select_backend(sys.argv[1])
    app = gui.Application.instance
    app.initialize()
    win = app.create_window("upright", 320, 240)
    a = np.zeros((240, 320, 3), np.uint8)
    a[:120, :, 0] = 255          # top half red
    a[120:, :, 2] = 255          # bottom half blue
    w = gui.ImageWidget(widget_image(a))
    win.add_child(w)
    win.set_on_layout(lambda ctx: setattr(w, "frame", win.content_rect))
    t0 = time.time()
    def tick():
        w.update_image(widget_image(a))
        win.post_redraw()
        if time.time() - t0 > 4 and not os.path.exists(sys.argv[2]):
            open(sys.argv[2], "w").close()          # drawn for a while: ready for the screenshot
        return True
    win.set_on_tick_event(tick)
    app.run()
""")


@pytest.mark.gui
@pytest.mark.parametrize("backend", ["opengl", "vulkan"])
def test_an_image_widget_shows_its_picture_upright(backend, tmp_path):
    if any(shutil.which(t) is None for t in ("Xvfb", "import")):
        pytest.skip("needs Xvfb and ImageMagick's import")
    xvfb, display = launch.start_xvfb("320x240x24")
    if xvfb is None:
        pytest.skip("Xvfb did not start")
    env = {**os.environ, "DISPLAY": display, "PYTHONPATH": str(ROOT)}
    ready, shot = tmp_path / "ready", tmp_path / "shot.png"
    proc = subprocess.Popen([sys.executable, "-c", SHOW, backend, str(ready)], env=env, cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(300):
            if ready.exists() or proc.poll() is not None:
                break
            subprocess.run(["sleep", "0.1"])
        assert ready.exists(), f"the window did not draw (exit code {proc.poll()})"
        subprocess.run(["import", "-window", "root", str(shot)], env=env, check=True, timeout=30)
    finally:
        proc.kill()
        proc.wait()
        launch.stop_xvfb(xvfb)
    import cv2

    img = cv2.imread(str(shot))[:, :, ::-1]          # RGB
    h = img.shape[0]
    top, bottom = img[h // 8: h // 3].reshape(-1, 3).mean(0), img[2 * h // 3: 7 * h // 8].reshape(-1, 3).mean(0)
    assert top[0] > 150 > top[2], f"{backend}: top of the picture is {top}, not red"
    assert bottom[2] > 150 > bottom[0], f"{backend}: bottom of the picture is {bottom}, not blue"
