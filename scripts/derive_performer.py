#!/usr/bin/env python3
"""Derive the sample performer and ship MediaPipe's face files (both from ../shared/data).

    python scripts/derive_performer.py [--shared ../shared/data] [--out o3dface/data]

Writes o3dface/data/performer.npz: an ICT-FaceKit identity (identity seed 33; the sample
targets use 11 and 22) with the head parts MediaPipe's models need to see a head (face,
head and neck, mouth socket, eye sockets, eyeballs), in millimetres (+y up, +z towards the
viewer, +x the face's own left), per-vertex albedo (skin, darker lips and brows, hair, painted
iris and pupil), and float16 deltas of only the ARKit blendshapes the six sample expressions
use, at only the vertices they move. Copies MediaPipe's two .tflite models, the canonical face
mesh, the Procrustes landmark weights and the LICENSE unchanged to o3dface/data/mediapipe/.
Deterministic: same input, same output.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from o3dface import atomic  # noqa: E402
from o3dface.sample import EXPRESSIONS, expression_weights  # noqa: E402

SEED = 33
CM_TO_MM = 10.0
PARTS = ("face", "head_and_neck", "mouth_socket", "eye_socket_left", "eye_socket_right",
         "eyeball_left", "eyeball_right")
MEDIAPIPE_FILES = ("LICENSE", "canonical_face_model.obj", "face_detection_short_range.tflite",
                   "face_landmark.tflite", "geometry_pipeline_metadata_landmarks.pbtxt")

SKIN, LIPS, BROW, HAIR = (222, 170, 138), (165, 82, 84), (70, 48, 36), (58, 40, 30)
MOUTH, SOCKET, SCLERA, IRIS, PUPIL = (80, 28, 32), (150, 96, 92), (236, 234, 228), (88, 62, 42), (18, 14, 14)


def _inside(poly, P):
    """(k,) bool: 2D points P (k, 2) inside polygon poly (m, 2) (even-odd rule)."""
    x, y = P[:, 0], P[:, 1]
    inside = np.zeros(len(P), bool)
    for (x0, y0), (x1, y1) in zip(poly, np.roll(poly, -1, axis=0)):
        cross = ((y0 > y) != (y1 > y)) & (x < (x1 - x0) * (y - y0) / (y1 - y0 + 1e-12) + x0)
        inside ^= cross
    return inside


def _seg_dist(P, A, B):
    """(k,) distance of 2D points P to the segment A-B."""
    AB = B - A
    s = np.clip(((P - A) @ AB) / (AB @ AB), 0, 1)
    return np.linalg.norm(P - (A + s[:, None] * AB), axis=1)


def albedo(V, part, part_names, lm):
    """(n, 3) uint8 colours of the performer's vertices. lm: (68, 3) landmark positions."""
    col = np.tile(np.array(SKIN, np.uint8), (len(V), 1))
    pid = {n: i for i, n in enumerate(part_names)}
    face = part == pid["face"]
    head = part == pid["head_and_neck"]
    # hair: top and back of the head, above a hairline over the forehead
    hair = (head | face) & ((V[:, 1] > 95 + 0.25 * np.maximum(V[:, 2] - 60, 0)) | (head & (V[:, 2] < 20) & (V[:, 1] > -30)))
    col[hair] = HAIR
    xy = V[:, :2]
    front = face & (V[:, 2] > lm[48:60, 2].min() - 12)
    lips = front & _inside(lm[48:60, :2], xy)
    col[lips] = LIPS
    for brow in (lm[17:22], lm[22:27]):
        d = np.min([_seg_dist(xy + [0, -1.5], brow[i, :2], brow[i + 1, :2]) for i in range(4)], axis=0)
        col[face & (V[:, 2] > brow[:, 2].min() - 15) & (d < 3.5)] = BROW
    col[part == pid["mouth_socket"]] = MOUTH
    col[(part == pid["eye_socket_left"]) | (part == pid["eye_socket_right"])] = SOCKET
    for name in ("eyeball_left", "eyeball_right"):
        sel = part == pid[name]
        c = V[sel].mean(0)
        u = V[sel] - c
        ang = np.arccos(np.clip(u[:, 2] / np.linalg.norm(u, axis=1), -1, 1))
        e = np.where(ang < 0.2, 0, np.where(ang < 0.5, 1, 2))
        col[np.nonzero(sel)[0]] = np.array([PUPIL, IRIS, SCLERA], np.uint8)[e]
    return col


def derive_performer(shared, out):
    """Write <out>/performer.npz from <shared>/ict-facekit/ict_facekit.npz; returns its path."""
    with np.load(Path(shared) / "ict-facekit" / "ict_facekit.npz") as npz:
        d = {k: npz[k] for k in npz.files}
    names = [str(s) for s in d["part_names"]]
    vr, tr = d["part_vertex_range"], d["part_triangle_range"]
    keep_v = np.concatenate([np.arange(*vr[names.index(p)]) for p in PARTS])
    keep_t = np.concatenate([np.arange(*tr[names.index(p)]) for p in PARTS])
    remap = -np.ones(len(d["neutral"]), np.int64)
    remap[keep_v] = np.arange(len(keep_v))
    F = remap[d["triangles"][keep_t]]
    assert F.min() >= 0
    w = np.random.default_rng(SEED).standard_normal(len(d["identity_deltas"]))
    V_all = d["neutral"].astype(np.float64) + np.tensordot(w, d["identity_deltas"].astype(np.float64), 1)
    V = V_all[keep_v] * CM_TO_MM
    part = np.zeros(len(d["neutral"]), np.int8)
    for i, (a, b) in enumerate(vr):
        if names[i] != "narrow_face":
            part[a:b] = i
    part = part[keep_v]
    expr_names = [str(s) for s in d["expression_names"]]
    W = np.array([expression_weights(e, expr_names) for e in EXPRESSIONS])
    used = np.nonzero(W.any(0))[0]
    D = d["expression_deltas"][used][:, keep_v].astype(np.float64) * CM_TO_MM
    moving = np.nonzero(np.abs(D).max(axis=(0, 2)) > 1e-4)[0]
    lm68 = remap[d["landmarks68"]]
    col = albedo(V, part, names, V[lm68])
    path = Path(out) / "performer.npz"
    atomic.save_npz(path, vertices=V.astype(np.float32), triangles=F.astype(np.int32),
                    colors=col, parts=part, part_names=np.array(names),
                    blendshape_names=np.array([expr_names[i] for i in used]),
                    all_blendshape_names=np.array(expr_names),
                    delta_vertices=moving.astype(np.int32), deltas=D[:, moving].astype(np.float16),
                    landmarks68=lm68.astype(np.int32), identity_seed=np.int32(SEED),
                    identity_weights=w.astype(np.float32))
    print(f"{path}: {len(V)} vertices, {len(F)} triangles, {len(used)} blendshapes at "
          f"{len(moving)} vertices, {path.stat().st_size / 1e6:.2f} MB")
    return path


def copy_mediapipe(shared, out):
    """Copy MediaPipe's face files unchanged to <out>/mediapipe/."""
    for name in MEDIAPIPE_FILES:
        atomic.write_bytes(Path(out) / "mediapipe" / name, (Path(shared) / "mediapipe" / name).read_bytes())
    print(f"{Path(out) / 'mediapipe'}: {', '.join(MEDIAPIPE_FILES)}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--out", default=str(ROOT / "o3dface" / "data"))
    args = ap.parse_args(argv)
    copy_mediapipe(args.shared, args.out)
    derive_performer(args.shared, args.out)


if __name__ == "__main__":
    main()
