#!/usr/bin/env python3
"""Derive the two sample heads (face + scalp, ears and neck) from ICT-FaceKit (MIT).

    python scripts/derive_head_sample.py [--shared ../shared/data]

Writes o3dface/data/head-a.npz and head-b.npz: the same two identities as the sample targets
(target-a seed 11, target-b seed 22), but ICT-FaceKit's `face` and `head_and_neck` parts
together (a head open only at the eyes, the mouth and the neck cut), decimated by quadric
error to about 4,000 vertices, in millimetres. As for the targets, every vertex is embedded in
the full-resolution ICT surface and the 53 ARKit expression deltas are interpolated there (the
ground truth), and each of the 38 controls is the head vertex nearest the sample target's
control vertex (both lie on the same identity's surface). Used by `o3dface evaluate quality
--topology head` (motion of the back of the head). Deterministic.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from derive_sample_data import CM_TO_MM, TARGETS, decimate, embed, load_ict, region_split  # noqa: E402

from o3dface import atomic  # noqa: E402

HEADS = {"head-a": "target-a", "head-b": "target-b"}
VERTICES = {"head-a": 4000, "head-b": 4400}


def head_area(ict, seed):
    """Neutral face + head-and-neck vertices (mm) of a seeded identity, triangles, deltas (mm)."""
    names = [str(s) for s in ict["part_names"]]
    hn = names.index("head_and_neck")
    nv = int(ict["part_vertex_range"][hn][1])
    nt = int(ict["part_triangle_range"][hn][1])
    w = np.random.default_rng(seed).standard_normal(len(ict["identity_deltas"]))
    V = ict["neutral"][:nv].astype(np.float64) + np.tensordot(w, ict["identity_deltas"][:, :nv].astype(np.float64), 1)
    F = ict["triangles"][:nt].astype(np.int64)
    assert F.max() < nv
    return V * CM_TO_MM, F, ict["expression_deltas"][:, :nv].astype(np.float64) * CM_TO_MM


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--out", default=str(ROOT / "o3dface" / "data"))
    args = ap.parse_args(argv)
    ict = load_ict(args.shared)
    from o3dface.correspondence import load_correspondences
    from o3dface.sample import correspondences_path, load_target

    for name, target in HEADS.items():
        V_full, F_full, D_full = head_area(ict, TARGETS[target]["seed"])
        V, F = decimate(V_full, F_full, VERTICES[name])
        tri, bary = embed(V_full, F_full, V)
        corners = F_full[tri]
        V = np.einsum("nk,nkc->nc", bary, V_full[corners])
        deltas = np.einsum("nk,enkc->enc", bary, D_full[:, corners])
        y_top, y_bottom = region_split(V_full, ict["landmarks68"])
        regions = np.where(V[:, 1] > y_top, 0, np.where(V[:, 1] > y_bottom, 1, 2))
        t = load_target(target)
        c = load_correspondences(Path(str(correspondences_path(target))), target=(t.V, t.F))
        P = t.V[c.target_vertices]
        controls = np.array([int(np.argmin(np.linalg.norm(V - p, axis=1))) for p in P], np.int64)
        assert len(np.unique(controls)) == len(controls), "two controls on one head vertex"
        out = Path(args.out) / f"{name}.npz"
        atomic.save_npz(out, vertices=V.astype(np.float32), triangles=F.astype(np.int32),
                        expression_deltas=deltas.astype(np.float16), expression_names=ict["expression_names"],
                        regions=regions.astype(np.int8), controls=controls.astype(np.int32),
                        control_names=np.array(c.names))
        gap = np.linalg.norm(V[controls] - P, axis=1)
        print(f"{out}: {len(V)} vertices, {len(F)} triangles, controls within {gap.max():.2f} mm of "
              f"{target}'s, {out.stat().st_size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
