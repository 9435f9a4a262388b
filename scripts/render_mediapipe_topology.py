#!/usr/bin/env python3
"""Render docs/mediapipe-topology.png: MediaPipe's canonical face wrapped onto target-a (the
`mediapipe` topology of `o3dface evaluate quality`), deformed by o3dface.deform.DEFAULT.

    python scripts/render_mediapipe_topology.py [--target target-a] [--out docs/mediapipe-topology.png]

Columns: rest, smile (the sample's 'happy'), jaw open (ARKit jawOpen 0.7), each driven by the 38
true control displacements; rows: front and side. Triangles the deformation turns over (where
the truth does not) are red. Painter's algorithm in matplotlib (no GPU).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from render_deform_strip import _draw  # noqa: E402

SKIN, TURNED = (0.86, 0.72, 0.62), (0.9, 0.1, 0.1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", default="target-a", choices=("target-a", "target-b"))
    ap.add_argument("--out", default=str(ROOT / "docs" / "mediapipe-topology.png"))
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from o3dface.deform import DEFAULT, make_default
    from o3dface.evaluate.quality.figures import FigureSets, turned_triangles
    from o3dface.evaluate.quality.plots import save_figure
    from o3dface.evaluate.quality.topology import load_topology

    T = load_topology(args.target, "mediapipe")
    t, c = T.target, T.controls
    d = make_default(t.V, t.F, c)
    sets = FigureSets.build(t.V, t.F, c)
    frames = [("rest", t.V), ("smile", t.expression("happy")), ("jaw open", t.expression({"jawOpen": 0.7}))]
    a = np.radians(-60)
    side = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    fig, axes = plt.subplots(2, 3, figsize=(9, 7.2))
    for j, (label, truth) in enumerate(frames):
        H = d(truth[c] - t.V[c])
        bad = turned_triangles(sets, t.V, H, truth)
        ok = np.setdiff1d(np.arange(len(t.F)), bad)
        meshes = [(H, t.F[ok], SKIN), (H, t.F[bad], TURNED)]
        for i, R in enumerate((np.eye(3), side)):
            _draw(axes[i, j], meshes, R, edges=True)
        err = np.linalg.norm(H - truth, axis=1).mean()
        axes[0, j].set_title(f"{label}  (mean error {err:.2f} mm, {len(bad)} turned)", fontsize=9)
    fig.suptitle(f"MediaPipe's canonical face (468 vertices) wrapped onto {args.target}, "
                 f"o3dface.deform.DEFAULT = {DEFAULT[0]} {DEFAULT[1]}", fontsize=9)
    fig.tight_layout()
    save_figure(fig, Path(args.out), dpi=80)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
