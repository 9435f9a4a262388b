"""Starting and leaving the app: the renderer choice, a screen to draw on, a clean exit.

    renderer = resolve_renderer("auto")       # "scene" (Open3D's renderer) or "cpu"
    backend = select_backend("auto")          # Filament's graphics API, before the GUI starts
    xvfb = ensure_screen(args, UserError)     # no DISPLAY: one line and exit 2, or Xvfb for --measure
    leave(0, xvfb)                            # exit code 0 without Open3D's teardown crash

Thread role: main thread, before and after the GUI runs.
"""

from __future__ import annotations

import os
import sys
import time

__all__ = ["leave", "resolve_renderer", "select_backend", "vulkan_devices", "widget_image", "has_screen", "ensure_screen", "start_xvfb", "stop_xvfb"]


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


# open3d's rendering::RenderingType (EngineInstance.h): kDefault, kOpenGL, kVulkan, kMetal
_RENDERING_TYPE = {"opengl": 1, "vulkan": 2}
_SELECT_BACKEND = "_ZN6open3d13visualization9rendering14EngineInstance13SelectBackendENS1_13RenderingTypeE"
BACKENDS = ("auto", "opengl", "vulkan")
_flip_images = False     # this Open3D's OpenGL backend shows ImageWidget pictures upside down


def vulkan_devices():
    """[(device type, name)] of the Vulkan physical devices (type 4 = CPU, i.e. a software
    driver such as lavapipe), [] where Vulkan is missing or has no device."""
    import ctypes
    import ctypes.util

    class InstanceInfo(ctypes.Structure):
        _fields_ = [("sType", ctypes.c_int), ("pNext", ctypes.c_void_p), ("flags", ctypes.c_uint32),
                    ("pApplicationInfo", ctypes.c_void_p), ("enabledLayerCount", ctypes.c_uint32),
                    ("ppEnabledLayerNames", ctypes.c_void_p), ("enabledExtensionCount", ctypes.c_uint32),
                    ("ppEnabledExtensionNames", ctypes.c_void_p)]

    try:
        vk = ctypes.CDLL(ctypes.util.find_library("vulkan") or "libvulkan.so.1")
        inst = ctypes.c_void_p()
        if vk.vkCreateInstance(ctypes.byref(InstanceInfo(1, None, 0, None, 0, None, 0, None)), None,
                               ctypes.byref(inst)) != 0:
            return []
    except (OSError, AttributeError):
        return []
    try:
        n = ctypes.c_uint32(0)
        vk.vkEnumeratePhysicalDevices(inst, ctypes.byref(n), None)
        handles = (ctypes.c_void_p * n.value)()
        vk.vkEnumeratePhysicalDevices(inst, ctypes.byref(n), handles)
        out = []
        for h in handles[: n.value]:
            props = (ctypes.c_ubyte * 1024)()   # VkPhysicalDeviceProperties: 824 bytes
            vk.vkGetPhysicalDeviceProperties(ctypes.c_void_p(h), props)
            raw = bytes(props)
            out.append((int.from_bytes(raw[16:20], "little"), raw[20:276].split(b"\0")[0].decode(errors="replace")))
        return out
    finally:
        vk.vkDestroyInstance(inst, None)


def _select(kind):
    """Ask Open3D's renderer for `kind` ('opengl'/'vulkan'); False where this Open3D has no such
    switch (other builds, other platforms)."""
    import ctypes
    import glob

    import open3d

    for path in sorted(glob.glob(os.path.join(os.path.dirname(open3d.__file__), "libOpen3D.so*"))):
        try:
            fn = getattr(ctypes.CDLL(path), _SELECT_BACKEND)
        except (OSError, AttributeError):
            continue
        fn.argtypes, fn.restype = [ctypes.c_int], None
        fn(_RENDERING_TYPE[kind])
        return True
    return False


def widget_image(a):
    """o3d.geometry.Image of the (h, w, 3) uint8 array `a` for an ImageWidget, turned the way
    the chosen backend shows it upright (open3d 0.20's OpenGL backend draws them flipped)."""
    import numpy as np
    import open3d as o3d

    return o3d.geometry.Image(np.ascontiguousarray(a[::-1] if _flip_images else a))


def select_backend(name="auto"):
    """Choose Filament's graphics API before the GUI starts; returns what was chosen, in words.

    auto (default): OpenGL where the only Vulkan devices are software ones (lavapipe) or there
    are none (Linux), else what this Open3D build picks (Vulkan). Why: on Mesa's lavapipe before
    23.1 (Debian 12 has 22.3.6) every Filament frame re-compiles a shader and keeps it (about
    1 MB per drawn frame, several GB in ten minutes), while the same window on Mesa's OpenGL
    (llvmpipe) stays flat and draws faster (README: the app's "Renderer backend")."""
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; known: {', '.join(BACKENDS)}")
    if not sys.platform.startswith("linux"):
        return "platform default"
    if name == "auto":
        devices = vulkan_devices()
        hardware = [d for d in devices if d[0] != 4]
        if hardware:
            return f"Open3D's default (Vulkan device: {hardware[0][1]})"
        why = f"software Vulkan device only: {devices[0][1]}" if devices else "no Vulkan device"
        if not has_opengl():
            return f"Open3D's default ({why}, but no OpenGL driver: install libgl1-mesa-dri libglx-mesa0)"
        return f"opengl ({why})" if _use("opengl") else "Open3D's default"
    return name if _use(name) else f"Open3D's default (this Open3D cannot switch to {name})"


DRI_DIRS = ("/usr/lib/x86_64-linux-gnu/dri", "/usr/lib/aarch64-linux-gnu/dri", "/usr/lib64/dri", "/usr/lib/dri")


def has_opengl():
    """Whether an OpenGL driver for X is there: NVIDIA's GLX vendor library, or Mesa's together
    with its software rasteriser (swrast_dri.so: libglx-mesa0 loads without libgl1-mesa-dri,
    and then no context can be made). A bare libglvnd libGL does not count."""
    import ctypes
    import ctypes.util

    def loads(name):
        path = ctypes.util.find_library(name)
        if not path:
            return False
        try:
            ctypes.CDLL(path)
            return True
        except OSError:
            return False

    if loads("GLX_nvidia"):
        return True
    dirs = [d for d in os.environ.get("LIBGL_DRIVERS_PATH", "").split(os.pathsep) if d] + list(DRI_DIRS)
    return loads("GLX_mesa") and any(os.path.exists(os.path.join(d, "swrast_dri.so")) for d in dirs)


def _use(kind):
    global _flip_images
    ok = _select(kind)
    _flip_images = ok and kind == "opengl"
    return ok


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
