#!/usr/bin/env python3
"""Render docs/deform-strip.png: o3dface.deform.DEFAULT on a multi-part sample head.

    python scripts/render_deform_strip.py [--out docs/deform-strip.png]

The head is the sample head-a (o3dface evaluate quality --topology head); around it this
script puts synthetic parts: two eyeballs, upper and lower teeth (curved bands behind the
lips) and upper lashes (a band just off the left and right upper lids). The head is deformed
by DEFAULT from the 38 true control displacements of each expression; the parts follow by
o3dface.deform.parts (default_part_rule: eyes and upper teeth with the head, lower teeth with
the jaw, lashes bound to the skin). Columns: rest, smile (the sample's 'happy'), jaw open
(ARKit jawOpen 0.7); rows: front and side. Painter's algorithm in matplotlib (no GPU).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

COLORS = {"head": (0.86, 0.72, 0.62), "eyeball_left": (0.95, 0.95, 0.93), "eyeball_right": (0.95, 0.95, 0.93),
          "upper_teeth": (1.0, 1.0, 0.85), "lower_teeth": (1.0, 0.95, 0.75),
          "eyelashes_left": (0.1, 0.07, 0.05), "eyelashes_right": (0.1, 0.07, 0.05)}


def _sphere(centre, r):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_sphere(radius=r, resolution=12)
    return np.asarray(m.vertices) + centre, np.asarray(m.triangles).astype(np.int64)


def _band(points, up, back, height, thick):
    """A closed curved band along `points` (p, 3): height along `up`, thickness `back` (-z)."""
    p = len(points)
    rings = [points, points + up * height, points + up * height - back * thick, points - back * thick]
    V = np.concatenate(rings)
    F = []
    for r in range(4):
        a, b = r * p, ((r + 1) % 4) * p
        for i in range(p - 1):
            F += [[a + i, a + i + 1, b + i], [a + i + 1, b + i + 1, b + i]]
    return V, np.array(F, np.int64)


def _arc(a, b, mid, n=14):
    t = np.linspace(0, 1, n)[:, None]
    return (1 - t) ** 2 * a + 2 * t * (1 - t) * mid + t ** 2 * b


def synthetic_parts(V, controls):
    """{name: (V_part, F_part)} round a sample head (mm, +y up, +z forward)."""
    from o3dface.controls import names

    P = {n: V[i] for n, i in zip(names(), controls)}
    parts = {}
    for side in ("l", "r"):
        c = 0.5 * (P[f"eye_inner_{side}"] + P[f"eye_outer_{side}"]) - [0, 0, 12.0]
        parts[f"eyeball_{'left' if side == 'l' else 'right'}"] = _sphere(c, 12.0)
        lid = _arc(P[f"eye_inner_{side}"], P[f"eye_outer_{side}"], 2 * P[f"upper_eyelid_{side}"]
                   - 0.5 * (P[f"eye_inner_{side}"] + P[f"eye_outer_{side}"]), 10) + [0, 0.5, 1.0]
        parts[f"eyelashes_{'left' if side == 'l' else 'right'}"] = _band(lid, np.array([0, 0.6, 0.8]),
                                                                         np.array([0, 0, 1.0]), 3.0, 0.4)
    up = np.array([0.0, 1.0, 0.0])
    back = np.array([0.0, 0.0, 1.0])
    ut = _arc(P["mouth_corner_r"], P["mouth_corner_l"], P["inner_upper_lip"] + [0, 0, 4.0]) - [0, 0, 9.0]
    parts["upper_teeth"] = _band(ut + [0, -1.0, 0] - [0, 7.0, 0], up, back, 7.0, 4.0)
    lt = _arc(P["mouth_corner_r"], P["mouth_corner_l"], P["inner_lower_lip"] + [0, 0, 4.0]) - [0, 0, 10.0]
    parts["lower_teeth"] = _band(lt + [0, 1.0, 0], up, back, 6.0, 4.0)
    return parts


def _draw(ax, meshes, R, edges=False):
    from matplotlib.collections import PolyCollection

    polys, cols, depth = [], [], []
    light = np.array([0.3, 0.4, 1.0]) / np.linalg.norm([0.3, 0.4, 1.0])
    for V, F, col in meshes:
        W = V @ R.T
        T = W[F]
        n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        shade = 0.3 + 0.7 * np.abs(n @ light)
        polys.append(T[:, :, :2])
        cols.append(np.clip(np.array(col)[None] * shade[:, None], 0, 1))
        depth.append(T[:, :, 2].mean(axis=1))
    polys, cols, depth = np.concatenate(polys), np.concatenate(cols), np.concatenate(depth)
    order = np.argsort(depth)
    ax.add_collection(PolyCollection(polys[order], facecolors=cols[order], antialiased=False,
                                     edgecolors=(0.2, 0.15, 0.1, 0.5) if edges else "none", linewidths=0.3))
    allp = polys.reshape(-1, 2)
    ax.set_xlim(allp[:, 0].min(), allp[:, 0].max())
    ax.set_ylim(allp[:, 1].min(), allp[:, 1].max())
    ax.set_aspect("equal")
    ax.axis("off")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "deform-strip.png"))
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from o3dface.deform import DEFAULT, make_default
    from o3dface.deform.parts import PartFollower, default_part_rule
    from o3dface.evaluate.quality.plots import save_figure
    from o3dface.evaluate.quality.topology import load_topology

    T = load_topology("target-a", "head")
    t, c = T.target, T.controls
    parts = synthetic_parts(t.V, c)
    d = make_default(t.V, t.F, c)
    followers = {n: PartFollower(default_part_rule(n, Vp, t.V, t.F), Vp, t.V, t.F, c) for n, (Vp, _) in parts.items()}
    frames = [("rest", t.V), ("smile", t.expression("happy")), ("jaw open", t.expression({"jawOpen": 0.7}))]
    a = np.radians(-75)
    side = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    fig, axes = plt.subplots(2, 3, figsize=(10.5, 8.2))
    for j, (label, truth) in enumerate(frames):
        H = d(truth[c] - t.V[c])
        meshes = [(H, t.F, COLORS["head"])] + [(followers[n](H), Fp, COLORS[n]) for n, (_, Fp) in parts.items()]
        for i, R in enumerate((np.eye(3), side)):
            _draw(axes[i, j], meshes, R)
        err = np.linalg.norm(H - truth, axis=1).mean()
        axes[0, j].set_title(f"{label}  (mean error {err:.2f} mm)", fontsize=10)
    rules = ", ".join(f"{n}: {f.rule}" for n, f in followers.items())
    fig.suptitle(f"o3dface.deform.DEFAULT = {DEFAULT[0]} {DEFAULT[1]} on head-a, parts by o3dface.deform.parts\n"
                 f"({rules})", fontsize=8)
    fig.tight_layout()
    save_figure(fig, Path(args.out), dpi=90)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
