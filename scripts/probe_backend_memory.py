#!/usr/bin/env python3
"""How much one Open3D window grows per drawn frame, on each Filament backend.

    xvfb-run -a -s "-screen 0 1280x800x24" python scripts/probe_backend_memory.py --backend vulkan --what label
    xvfb-run -a -s "-screen 0 1280x800x24" python scripts/probe_backend_memory.py --backend opengl --what mesh

A 640x480 window that redraws every tick for --seconds, holding only a Label (`label`), an
empty SceneWidget (`empty`), an ImageWidget updated every tick (`image`) or a 3k-vertex tensor
sphere updated in place with new positions and colours (`mesh`, as the app's views). Prints one
line: RSS growth after --warmup seconds in MB a minute and per drawn frame, and ticks a second.
Measured here (Mesa 22.3.6, 35 s): vulkan label 1.09 MB/frame, empty 1.05, mesh 1.37;
opengl mesh 0.000 (86.7 ticks/s against lavapipe's 40.4).
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _rss_mb():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--backend", default="auto", choices=("auto", "opengl", "vulkan"))
    ap.add_argument("--what", default="mesh", choices=("label", "empty", "image", "mesh"))
    ap.add_argument("--seconds", type=float, default=35.0)
    ap.add_argument("--warmup", type=float, default=10.0)
    args = ap.parse_args(argv)

    import numpy as np
    import open3d as o3d
    import open3d.visualization.gui as gui
    import open3d.visualization.rendering as rendering

    from o3dface.app.launch import select_backend, widget_image

    chosen = select_backend(args.backend)
    app = gui.Application.instance
    app.initialize()
    win = app.create_window("probe", 640, 480)
    ring = collections.deque(maxlen=64)      # arrays handed to Filament stay alive a while
    if args.what == "label":
        win.add_child(gui.Label("probe"))
    elif args.what == "image":
        img = gui.ImageWidget(widget_image(np.zeros((240, 320, 3), np.uint8)))
        win.add_child(img)
    else:
        sw = gui.SceneWidget()
        sw.scene = rendering.Open3DScene(win.renderer)
        win.add_child(sw)
        v = sw.scene.view
        v.set_post_processing(False)
        v.set_antialiasing(False)
        v.set_shadowing(False, rendering.View.ShadowType.PCF)
        v.set_ambient_occlusion(False)
        if args.what == "mesh":
            sphere = o3d.geometry.TriangleMesh.create_sphere(1.0, 40)
            P0 = np.asarray(sphere.vertices, np.float32)
            m = o3d.t.geometry.TriangleMesh()
            m.vertex.positions = o3d.core.Tensor(P0)
            m.triangle.indices = o3d.core.Tensor(np.asarray(sphere.triangles, np.int32))
            m.vertex.colors = o3d.core.Tensor(np.full_like(P0, 0.7))
            mat = rendering.MaterialRecord()
            mat.shader = "defaultUnlit"
            sw.scene.add_geometry("m", m, mat)
            sw.setup_camera(60, sw.scene.bounding_box, [0, 0, 0])
    t0, n, samples = time.time(), [0], []

    def tick():
        t = time.time() - t0
        if args.what == "mesh":
            s = 1.0 + 0.2 * np.sin(3 * t)
            P = (P0 * np.array([s, 1.0, 1.0 / s], np.float32)).astype(np.float32)
            C = np.clip(0.7 + 0.2 * np.sin(t + P0), 0, 1).astype(np.float32)
            pc = o3d.t.geometry.PointCloud(o3d.core.Tensor(P))
            pc.point.colors = o3d.core.Tensor(C)
            ring.append((P, C, pc))
            sw.scene.scene.update_geometry("m", pc, rendering.Scene.UPDATE_POINTS_FLAG | rendering.Scene.UPDATE_COLORS_FLAG)
        elif args.what == "image":
            img.update_image(widget_image(np.full((240, 320, 3), n[0] % 255, np.uint8)))
        if args.what in ("mesh", "empty"):
            sw.force_redraw()
        win.post_redraw()
        n[0] += 1
        if not samples or t - samples[-1][0] >= 5:
            samples.append((t, n[0], _rss_mb()))
        if t >= args.seconds:
            w = [x for x in samples if x[0] >= args.warmup] or samples
            (ta, na, ra), (tb, nb, rb) = w[0], w[-1]
            dt = max(tb - ta, 1e-9)
            print(f"{args.what} on {chosen}: {(rb - ra) / dt * 60:.1f} MB/min, {(rb - ra) / max(nb - na, 1):.3f} "
                  f"MB/frame, {(nb - na) / dt:.1f} ticks/s, RSS {rb:.0f} MB", flush=True)
            os._exit(0)
        return True

    win.set_on_tick_event(tick)
    app.run()


if __name__ == "__main__":
    main()
