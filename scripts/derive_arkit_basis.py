#!/usr/bin/env python3
"""Derive the ARKit solve basis: ICT-FaceKit's expression shapes at MediaPipe's 468 landmarks.

    python scripts/derive_arkit_basis.py [--shared ../shared/data] [--out o3dface/data]

Writes o3dface/data/arkit-basis.npz (about 0.2 MB), what `o3dface.arkit` needs at run time:

    neutral      (468, 3) float32  ICT-FaceKit's generic neutral at the 468 landmarks, mm
    deltas       (53, 468, 3) float16  each ICT expression's displacement there, mm
    ict_names    (53,) str         ICT's expression names (eyeBlink_L, ..., browInnerUp_L/_R)

Where each landmark sits on the ICT face: MediaPipe's 468 points were wrapped onto both sample
targets (scripts/derive_mediapipe_topology.py: `anchor_triangles`, `anchor_barycentric` into the
target's triangles), and each target vertex is a point of ICT's full face mesh
(scripts/derive_sample_data.py: `embed_triangles`, `embed_barycentric`). Composing the two gives
each landmark as a weighted sum of (at most 9) ICT vertices per target; the two targets' sums are
averaged (18 vertices), then evaluated on the generic neutral and on every expression shape.
ICT-FaceKit's expression shapes do not depend on the identity, so the basis is the same for any
ICT identity; `o3dface.arkit.basis.fit_basis` fits it to a performer's neutral.

ICT's `_L` is the face's own left (+x; ARKit's Left). Deterministic.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from o3dface import atomic  # noqa: E402

CM_TO_MM = 10.0
TARGETS = ("target-a", "target-b")


def landmark_weights(data, F_ict, n_ict):
    """(468, n_ict) dense weights: each landmark as the mean over TARGETS of its ICT vertex sums."""
    W = np.zeros((468, n_ict))
    for name in TARGETS:
        suffix = name.split("-")[1]
        with np.load(Path(data) / f"{name}.npz") as t, np.load(Path(data) / f"mediapipe-{suffix}.npz") as m:
            Ft, et, eb = t["triangles"], t["embed_triangles"], t["embed_barycentric"].astype(np.float64)
            at, ab = m["anchor_triangles"], m["anchor_barycentric"].astype(np.float64)
        rows = np.arange(468)
        corners = Ft[at]                                 # (468, 3) target vertices
        for j in range(3):
            v = corners[:, j]                            # (468,) target vertex
            for k in range(3):
                ict_v = F_ict[et[v], k]                   # (468,) ICT vertex id
                np.add.at(W, (rows, ict_v), ab[:, j] * eb[v, k] / len(TARGETS))
    return W


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--out", default=str(ROOT / "o3dface" / "data"))
    args = ap.parse_args(argv)
    with np.load(Path(args.shared) / "ict-facekit" / "ict_facekit.npz") as d:
        ict = {k: d[k] for k in ("neutral", "triangles", "expression_names", "expression_deltas",
                                 "part_triangle_range")}
    nt = int(ict["part_triangle_range"][0][1])        # the face area's triangles (embed_* index these)
    W = landmark_weights(args.out, ict["triangles"][:nt].astype(np.int64), len(ict["neutral"]))
    assert np.allclose(W.sum(1), 1.0, atol=1e-5), "landmark weights must sum to 1"
    neutral = W @ ict["neutral"].astype(np.float64) * CM_TO_MM
    deltas = np.einsum("lv,evc->elc", W, ict["expression_deltas"].astype(np.float64)) * CM_TO_MM
    out = Path(args.out) / "arkit-basis.npz"
    atomic.save_npz(out, neutral=neutral.astype(np.float32), deltas=deltas.astype(np.float16),
                    ict_names=np.array([str(s) for s in ict["expression_names"]]))
    peak = np.linalg.norm(deltas, axis=2).max(1)
    print(f"{out}: {out.stat().st_size / 1e6:.2f} MB; largest landmark motion per shape "
          f"{peak.min():.2f}..{peak.max():.2f} mm (median {np.median(peak):.2f})")


if __name__ == "__main__":
    main()
