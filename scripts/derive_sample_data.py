#!/usr/bin/env python3
"""Derive the embedded sample targets from ICT-FaceKit (MIT).

    python scripts/derive_sample_data.py [--shared ../shared/data]

Writes o3dface/data/target-a.npz and target-b.npz: two identities of ICT-FaceKit's face area
(seeded identity weights), in millimetres, decimated by quadric error to about the paper's two
model sizes (2,994 and 3,324 vertices). Each target vertex is embedded in the full-resolution
ICT face by its closest surface point (triangle + barycentric coordinates), and the 53 ARKit
expression deltas are interpolated there, so the same expression weights give this target's
ground-truth shape. Deterministic: same input, same output.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from o3dface import atomic  # noqa: E402
from o3dface.tracking.canonical import IBUG_TO_MEDIAPIPE, parse_canonical_obj  # noqa: E402

TARGETS = {"target-a": dict(seed=11, vertices=2994), "target-b": dict(seed=22, vertices=3324)}
CM_TO_MM = 10.0


def load_ict(shared):
    d = np.load(Path(shared) / "ict-facekit" / "ict_facekit.npz")
    return {k: d[k] for k in d.files}


def face_area(ict, seed):
    """Neutral face-area vertices (mm) of a seeded identity, its triangles, its deltas (mm)."""
    nv = int(ict["part_vertex_range"][0][1])
    nt = int(ict["part_triangle_range"][0][1])
    w = np.random.default_rng(seed).standard_normal(len(ict["identity_deltas"]))
    V = ict["neutral"][:nv].astype(np.float64) + np.tensordot(w, ict["identity_deltas"][:, :nv].astype(np.float64), 1)
    F = ict["triangles"][:nt].astype(np.int64)
    assert F.max() < nv
    return V * CM_TO_MM, F, ict["expression_deltas"][:, :nv].astype(np.float64) * CM_TO_MM, w


def decimate(V, F, n_vertices):
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(F.astype(np.int32)))
    lo, hi = n_vertices, 4 * n_vertices
    best = None
    for _ in range(30):  # bisect the triangle budget until the vertex count matches
        mid = (lo + hi) // 2
        m = mesh.simplify_quadric_decimation(mid)
        m.remove_unreferenced_vertices()
        nv = len(m.vertices)
        if best is None or abs(nv - n_vertices) < abs(len(best.vertices) - n_vertices):
            best = m
        if nv == n_vertices:
            break
        lo, hi = (mid + 1, hi) if nv < n_vertices else (lo, mid - 1)
        if lo > hi:
            break
    return np.asarray(best.vertices).copy(), np.asarray(best.triangles).astype(np.int64)


def embed(V_full, F_full, P):
    """Closest surface point of each P on (V_full, F_full): (triangle ids, barycentric (k, 3))."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(V_full.astype(np.float32), F_full.astype(np.uint32))
    ans = scene.compute_closest_points(P.astype(np.float32))
    tri = ans["primitive_ids"].numpy().astype(np.int64)
    uv = ans["primitive_uvs"].numpy().astype(np.float64)
    bary = np.column_stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]])
    return tri, bary


def region_split(V_full, landmarks68):
    """Heights (y, mm) of the top/middle and middle/bottom region borders of an ICT face."""
    L = V_full[landmarks68]
    lower_lids = L[[40, 41, 46, 47], 1].mean()
    nose_tip = L[30, 1]
    subnasale, upper_lip = L[33, 1], L[51, 1]
    return 0.5 * (lower_lids + nose_tip), 0.5 * (subnasale + upper_lip)


def read_canonical(path):
    """MediaPipe's canonical face mesh: (468, 3) mm vertices, (898, 3) triangles."""
    return parse_canonical_obj(Path(path).read_text())


def write_sample_correspondences(path, V, F, anchors, canonical_obj):
    """The 38 correspondences of a sample target: the anchors that are control points (iBUG-68
    landmarks with the same definition), the rest proposed by `correspondence.suggest`."""
    from o3dface import correspondence as corr

    Vs, Fs = read_canonical(canonical_obj)
    c = corr.new_correspondences(source=(Vs, Fs), target=(V, F))
    by_mp = {IBUG_TO_MEDIAPIPE[int(k)]: v for k, v in anchors.items()}
    for i, sv in enumerate(c.source_vertices):
        if int(sv) in by_mp:
            c = c.with_target(i, by_mp[int(sv)])
    n_anchor = c.n_picked
    c = corr.suggest(c, (Vs, Fs), (V, F))
    c = replace(c, meta={"made_by": "scripts/derive_sample_data.py", "anchors": n_anchor,
                              "note": f"{n_anchor} points from ICT-FaceKit's iBUG-68 landmark vertices, "
                                      "the rest proposed by o3dface.correspondence.suggest"})
    corr.save_correspondences(path, c, source=(Vs, Fs), target=(V, F))
    print(f"{path}: {n_anchor} anchors + {len(c) - n_anchor} suggested")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--out", default=str(ROOT / "o3dface" / "data"))
    args = ap.parse_args(argv)
    ict = load_ict(args.shared)
    for name, spec in TARGETS.items():
        V_full, F_full, D_full, w = face_area(ict, spec["seed"])
        V, F = decimate(V_full, F_full, spec["vertices"])
        tri, bary = embed(V_full, F_full, V)
        corners = F_full[tri]                                   # (n, 3) full-mesh vertex ids
        V = np.einsum("nk,nkc->nc", bary, V_full[corners])      # exactly on the full surface
        deltas = np.einsum("nk,enkc->enc", bary, D_full[:, corners])
        y_top, y_bottom = region_split(V_full, ict["landmarks68"])
        regions = np.where(V[:, 1] > y_top, 0, np.where(V[:, 1] > y_bottom, 1, 2))
        lm = {str(k): int(np.argmin(np.linalg.norm(V - V_full[ict["landmarks68"][k]], axis=1)))
              for k in IBUG_TO_MEDIAPIPE}
        out = Path(args.out) / f"{name}.npz"
        atomic.save_npz(out, vertices=V.astype(np.float32), triangles=F.astype(np.int32),
                        expression_deltas=deltas.astype(np.float16), expression_names=ict["expression_names"],
                        regions=regions.astype(np.int8), embed_triangles=tri.astype(np.int32),
                        embed_barycentric=bary.astype(np.float32), identity_weights=w.astype(np.float32),
                        anchor_ibug=np.array([int(k) for k in lm], np.int32),
                        anchor_vertices=np.array(list(lm.values()), np.int32))
        print(f"{out}: {len(V)} vertices, {len(F)} triangles, regions {np.bincount(regions)}, "
              f"{out.stat().st_size / 1e6:.2f} MB")
        V32 = V.astype(np.float32).astype(np.float64)  # what the shipped file holds
        write_sample_correspondences(Path(args.out) / f"sample-correspondences-{name}.json", V32, F, lm,
                                     Path(args.shared) / "mediapipe" / "canonical_face_model.obj")


if __name__ == "__main__":
    main()
