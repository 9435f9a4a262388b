#!/usr/bin/env python3
"""`o3dface rig`'s 52 shapes checked: against the sample targets' own ICT shapes, and for folds and lips.

    python scripts/check_rig.py [target-a target-b tests/assets/ict_character.glb]

Per target: the shapes as `o3dface rig` makes them (dense fit, the default deformer). For the
sample heads (ICT identities with ICT's own blendshapes) each shape's per-vertex error against
ICT's (mean and 95th percentile over the head, mm) and the median over the 51 shapes ICT has;
for every head the shapes that turn triangles over or cross lip slices (o3dface.arkit.rig.rig_checks),
jawOpen's lip opening and eyeBlinkLeft's lid closing (mm).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None):
    from o3dface.arkit.names import ARKIT_NAMES, normalise_name
    from o3dface.arkit.rig import _load, rig_checks, rig_shapes
    from o3dface.evaluate.quality.families import turned_count
    from o3dface.sample import TARGET_NAMES, load_target

    names = (argv if argv is not None else sys.argv[1:]) or ["target-a", "target-b", "tests/assets/ict_character.glb"]
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            t, c, rig = _load(name, tmp, "dense")
            S = rig_shapes(rig)
            r = rig_checks(t.V, t.F, c, S, t.unit)
            print(f"{name}: {len(t.V)} vertices, {rig.controls} controls ({len(rig.target_ids)})")
            print(f"  jawOpen lip gap {r['jawOpen']['lip_gap_mm']:+.1f} mm; eyeBlinkLeft lids "
                  f"{r['eyeBlinkLeft']['eye_l_mm']:+.2f} left / {r['eyeBlinkLeft']['eye_r_mm']:+.2f} right mm")
            bad = {k: (v["turned"], v["crossed"]) for k, v in r.items() if v["turned"] or v["crossed"]}
            print(f"  turned triangles / crossed lip slices: {bad or 'none'}")
            if name in TARGET_NAMES:
                s = load_target(name)
                errs = []
                for k, nm in enumerate(ARKIT_NAMES):
                    idx = [j for j, n in enumerate(s.names) if nm in (normalise_name(str(n)), normalise_name(str(n)[:-2]))]
                    if not idx:
                        continue
                    truth = t.V + sum(s.deltas[j] for j in idx)
                    e = np.linalg.norm(S[k] - truth, axis=1)
                    errs.append((nm, e.mean(), np.percentile(e, 95)))
                    if nm in ("jawOpen", "eyeBlinkLeft", "mouthSmileLeft", "mouthClose"):
                        print(f"  vs ICT's own {nm}: mean {e.mean():.2f} mm, p95 {np.percentile(e, 95):.2f} mm; "
                              f"turned where ICT's is not {turned_count(t.V, S[k], truth, t.F)}, ICT's own turns "
                              f"{turned_count(t.V, truth, t.V, t.F)}")
                print(f"  vs ICT's own, median over {len(errs)} shapes: mean {np.median([x[1] for x in errs]):.2f} mm, "
                      f"p95 {np.median([x[2] for x in errs]):.2f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
