#!/usr/bin/env python3
"""Folds and crossing lips of a deformer on the `rig` family's scan-like face (fused lips).

    python scripts/check_folds.py [--splits 2] [--methods default nearest "laplacian convex mouth"]

The rig face (o3dface.evaluate.quality.families) split `--splits` times (2: 7,257 vertices;
4: 115k, a scan's size; 1: 1,800, a game head's), posed by the analytic rig at full strength
and at 1.5x. Per method and expression it prints the triangles the deformation turns over
where the truth does not (deformed normal against the rest normal), and the vertical slices
(x bins of 1 mm within the mouth's width) where the upper lip ends below the lower lip.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None):
    from o3dface.deform import DEFAULT, make_deformer
    from o3dface.deform.mouth import Mouth, mouth_controls
    from o3dface.evaluate.quality import families as fam
    from o3dface.evaluate.quality.metrics import NearestControl
    from o3dface.evaluate.quality.run import METHODS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--splits", type=int, default=2)
    ap.add_argument("--methods", nargs="+", default=["default", "nearest", "laplacian convex mouth"])
    args = ap.parse_args(argv)
    V, F, c = fam.rig_face(splits=args.splits)
    ids = mouth_controls(c)
    a = 0.5 * np.linalg.norm(V[ids["inner_lip_corner_l"]] - V[ids["inner_lip_corner_r"]])
    sides = Mouth(V, F, ids).sides
    upper, lower = np.flatnonzero(sides > 0), np.flatnonzero(sides < 0)
    mid = 0.5 * (V[ids["inner_lip_corner_l"], 0] + V[ids["inner_lip_corner_r"], 0])
    specs = {"default": DEFAULT, **{m[0]: (m[1], m[2]) for m in METHODS}}
    print(f"# rig face, {args.splits} splits: {len(V)} vertices; turned triangles (truth not turned) / "
          "lip slices crossed")
    for amount in (1.0, 1.5):
        shapes = fam.rig_expressions(V, amount)
        for label in args.methods:
            d = NearestControl(V, F, c) if label == "nearest" else make_deformer(specs[label][0], V, F, c,
                                                                                  **specs[label][1])
            cells = []
            for e in ("jaw-open", "smile", "pucker", "smile-jaw"):
                tr = shapes[e]
                out = d(tr[c] - V[c])
                turned = fam.turned_count(V, out, tr, F)
                cross = fam.lip_crossings(out, upper, lower, mid - 0.8 * a, mid + 0.8 * a)
                truth = fam.lip_crossings(tr, upper, lower, mid - 0.8 * a, mid + 0.8 * a)
                cells.append(f"{e} {turned}/{cross}(truth {truth})")
            print(f"{amount:.1f}x {label:<24} " + "  ".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
