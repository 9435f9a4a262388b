"""Families for `o3dface evaluate quality --family`: faces made by different sources.

A family is a neutral plus expressions made by one source (one topology, one author); a
default chosen on one family must hold on the others. Each case: rest mesh (V, F) in mm, its
38 controls (the mpeg4-38 points), and expressions as true shapes (the truth: every vertex).

  ict       ICT-FaceKit (MIT, /work/shared/data/ict-facekit or --shared): 20 identities (seeded
            identity weights, the full-resolution face area, 9,409 vertices), the paper's six
            expressions and 4 random mixes of its 53 ARKit shapes each. Controls: the sample
            target-a's 38, through its embedding in ICT's face (same topology for every identity).
            Skipped with a line saying how to get it when the data is not there.
  rig       MediaPipe's canonical face (Apache-2.0, shipped in o3dface/data/mediapipe) split
            twice (7,200 vertices, noise of 0.1 mm: scan-like, lips fused) and posed by an
            analytic rig, not by interpolating controls: the jaw rotates about a hinge behind
            the cheeks with smooth skin weights (linear blend skinning), the smile pulls the lip
            corners along Gaussian "muscle" fields, the pucker contracts the mouth radially and
            pushes it forward, the brows lift the forehead with a fade to the hairline.
            Controls: the preset's MediaPipe vertices (kept by the split).
  tracked   MediaPipe topology posed from real tracked frames: o3dface.tracking on the sample
            recording (its frames that hold an expression at full strength), truth = the tracked
            468-point mesh, rest = the tracker's neutral; controls the preset's 38.

Dense driving: the 38 plus farthest-point samples near them (topology.dense_controls): 468 on
ict and rig, 150 on tracked (whose mesh has 468 vertices).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["FAMILIES", "FamilyCase", "load_family", "rig_face", "rig_expressions", "DENSE", "turned_count",
           "lip_crossings"]

FAMILIES = ("ict", "rig", "tracked")
DENSE = {"ict": 468, "rig": 468, "tracked": 150}
ICT_IDENTITIES = 20
ICT_MIXES = 4
CM_TO_MM = 10.0


@dataclass
class FamilyCase:
    """One rest mesh of a family and its expressions.

    V : (n, 3) float64 mm.  F : (m, 3) int64.  controls : (38,) int64.
    shapes : {expression name: (n, 3) float64 true shape}."""

    family: str
    name: str
    V: np.ndarray
    F: np.ndarray
    controls: np.ndarray
    shapes: dict = field(default_factory=dict)


class FamilyMissing(Exception):
    """The family's data is not on this machine (the message says how to get it)."""


def shared_dir(shared=None):
    """The shared data folder: `shared`, $O3DFACE_SHARED_DATA, or ../shared/data next to the checkout."""
    if shared:
        return Path(shared)
    if os.environ.get("O3DFACE_SHARED_DATA"):
        return Path(os.environ["O3DFACE_SHARED_DATA"])
    return Path(__file__).resolve().parents[4] / "shared" / "data"


def load_family(name, shared=None, log=None, identities=ICT_IDENTITIES):
    """[FamilyCase] of family `name` (`identities`: how many ICT identities). Raises
    FamilyMissing when its data is not here."""
    if name == "ict":
        return _ict(shared_dir(shared), identities)
    if name == "rig":
        return [_rig_case()]
    if name == "tracked":
        return [_tracked_case(log)]
    raise ValueError(f"unknown family {name!r}; known: {', '.join(FAMILIES)}")


# ---- ict -----------------------------------------------------------------------------------

def _ict(shared, identities=ICT_IDENTITIES):
    from ...sample import EXPRESSIONS, expression_weights, load_target
    from .cases import sample_correspondences

    path = shared / "ict-facekit" / "ict_facekit.npz"
    if not path.is_file():
        raise FamilyMissing(f"family 'ict' skipped: {path} not found (ICT-FaceKit, MIT: repack its FaceXModel "
                            "as scripts/derive_sample_data.py reads it, and pass --shared DIR or set "
                            "O3DFACE_SHARED_DATA)")
    d = np.load(path)
    nv = int(d["part_vertex_range"][0][1])
    nt = int(d["part_triangle_range"][0][1])
    F = d["triangles"][:nt].astype(np.int64)
    neutral = d["neutral"][:nv].astype(np.float64)
    ids = d["identity_deltas"][:, :nv].astype(np.float64)
    deltas = d["expression_deltas"][:, :nv].astype(np.float64) * CM_TO_MM
    names = [str(n) for n in d["expression_names"]]
    # target-a's 38 controls, through its embedding in the full face (the corner of largest weight)
    ta = load_target("target-a")
    emb = np.load(Path(__file__).resolve().parents[2] / "data" / "target-a.npz")
    c_a = np.asarray(sample_correspondences("target-a", ta.V, ta.F).target_vertices)
    tri, bary = emb["embed_triangles"][c_a], emb["embed_barycentric"][c_a]
    controls = F[tri, np.argmax(bary, axis=1)]
    cases = []
    for i in range(int(identities)):
        rng = np.random.default_rng(1000 + i)
        V = (neutral + np.tensordot(rng.standard_normal(len(ids)), ids, 1)) * CM_TO_MM
        shapes = {e: V + np.tensordot(expression_weights(e, names), deltas, 1) for e in EXPRESSIONS}
        for j in range(ICT_MIXES):
            w = np.zeros(len(names))
            pick = rng.choice(len(names), size=int(rng.integers(3, 7)), replace=False)
            w[pick] = rng.uniform(0.3, 1.0, len(pick))
            shapes[f"mix{j}"] = V + np.tensordot(w, deltas, 1)
        cases.append(FamilyCase("ict", f"ict-{i:02d}", V, F, controls, shapes))
    return cases


# ---- rig -----------------------------------------------------------------------------------

def _split(V, F):
    """Midpoint split of every triangle into 4 (the old vertices keep their ids)."""
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    uniq, inv = np.unique(E, axis=0, return_inverse=True)
    mid = len(V) + inv.reshape(3, -1).T
    V = np.vstack([V, V[uniq].mean(axis=1)])
    a, b, c = F.T
    ab, bc, ca = mid.T
    F = np.concatenate([np.stack(x, 1) for x in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return V, F


def _smooth(V, F, keep, iters=3, lam=0.5):
    """Laplacian (umbrella) smoothing of the split's flat facets; `keep` ids stay put."""
    import scipy.sparse as sp

    n = len(V)
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    A = sp.coo_matrix((np.ones(2 * len(E)), (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])), shape=(n, n)).tocsr()
    A.data[:] = 1.0
    deg = np.asarray(A.sum(axis=1)).ravel()
    move = np.ones(n, bool)
    move[keep] = False
    for _ in range(iters):
        avg = (A @ V) / deg[:, None]
        V = np.where(move[:, None], V + lam * (avg - V), V)
    return V


def rig_face(seed=0, splits=2):
    """(V (n, 3) mm, F, controls (38,)): the canonical face split `splits` times (2: 7,257
    vertices; 1: 1,833, a game head's; 4: 115k, a scan's), smoothed, with 0.1 mm noise."""
    from ...controls import preset

    V, F = _read_obj(Path(__file__).resolve().parents[2] / "data" / "mediapipe" / "canonical_face_model.obj")
    V = V * CM_TO_MM
    n0 = len(V)
    for _ in range(splits):
        V, F = _split(V, F)
    V = _smooth(V, F, np.arange(n0))
    V = V + np.random.default_rng(seed).normal(0, 0.1, V.shape)
    return V, F.astype(np.int64), np.array([p.source_vertex for p in preset()], np.int64)


def _read_obj(path):
    V, F = [], []
    for line in Path(path).read_text().splitlines():
        p = line.split()
        if not p:
            continue
        if p[0] == "v":
            V.append([float(x) for x in p[1:4]])
        elif p[0] == "f":
            F.append([int(x.split("/")[0]) - 1 for x in p[1:4]])
    return np.array(V, np.float64), np.array(F, np.int64)


def _smoothstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3 - 2 * t)


def rig_expressions(V, amount=1.0):
    """{name: (n, 3) true shape} of the analytic rig (see the module docstring) on the canonical
    face's split (its first 468 vertices are MediaPipe's, ids below are MediaPipe's)."""
    V = np.asarray(V, np.float64)
    up_lip, lo_lip, cl, cr = V[13], V[14], V[61], V[291]
    chin, nose, brow_l, brow_r = V[152], V[4], V[105], V[334]
    eye_y = 0.5 * (V[159, 1] + V[386, 1])
    seam_y = 0.5 * (up_lip[1] + lo_lip[1])
    mouth = 0.5 * (up_lip + lo_lip)
    width = np.linalg.norm(cl - cr)

    def jaw(theta):
        hinge = np.array([0.0, nose[1], mouth[2] - 1.1 * width])
        w = _smoothstep((seam_y + 1.0 - V[:, 1]) / 6.0) * _smoothstep((V[:, 2] - hinge[2]) / (0.5 * width))
        c, s = np.cos(theta), np.sin(theta)
        P = V - hinge
        rot = np.stack([P[:, 0], c * P[:, 1] - s * P[:, 2], s * P[:, 1] + c * P[:, 2]], 1) + hinge  # chin down, back
        return V + w[:, None] * (rot - V)

    def smile(mm):
        U = np.zeros_like(V)
        for corner, sx in ((cl, np.sign(cl[0] - mouth[0])), (cr, np.sign(cr[0] - mouth[0]))):
            g = np.exp(-((V - corner) ** 2).sum(axis=1) / (2 * (0.28 * width) ** 2))
            U += g[:, None] * mm * np.array([0.55 * sx, 0.65, -0.25])
            cheek = corner + [0.35 * width * sx, 0.45 * width, 0.0]
            gc = np.exp(-((V - cheek) ** 2).sum(axis=1) / (2 * (0.35 * width) ** 2))
            U += gc[:, None] * np.array([0.0, 0.25 * mm, 0.3 * mm])
        return V + U

    def pucker(k):
        g = np.exp(-((V - mouth) ** 2).sum(axis=1) / (2 * (0.45 * width) ** 2))
        U = np.zeros_like(V)
        U[:, 0] = -k * (V[:, 0] - mouth[0]) * g
        U[:, 1] = -0.5 * k * (V[:, 1] - mouth[1]) * g
        U[:, 2] = 0.12 * width * k * g
        return V + U

    def brows(mm):
        brow_y = 0.5 * (brow_l[1] + brow_r[1])
        w = _smoothstep((V[:, 1] - eye_y) / (brow_y - eye_y + 1e-9)) * np.exp(-np.maximum(0, V[:, 1] - brow_y) / 40.0)
        return V + w[:, None] * np.array([0.0, mm, 0.1 * mm])

    a = amount
    out = {"jaw-open": jaw(np.radians(14 * a)), "smile": smile(6.0 * a), "pucker": pucker(0.35 * a),
           "brows-up": brows(5.0 * a)}
    out["smile-jaw"] = smile(6.0 * a) + jaw(np.radians(7 * a)) - V
    del chin
    return out


def turned_count(rest, V_pred, V_true, F):
    """Triangles of F (m, 3) the deformation turns over (deformed normal against the rest
    normal) where the truth does not. rest, V_pred, V_true : (n, 3) float64."""
    def nrm(V):
        return np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])

    n0 = nrm(rest)
    return int((((nrm(V_pred) * n0).sum(1) < 0) & ((nrm(V_true) * n0).sum(1) >= 0)).sum())


def lip_crossings(V, upper, lower, x0, x1, step=1.0):
    """Vertical slices (x bins of `step` mm in [x0, x1]) where the upper lip's lowest vertex is
    below the lower lip's highest. V : (n, 3).  upper, lower : vertex ids of the two lips."""
    n = 0
    for a in np.arange(x0, x1, step):
        u = upper[(V[upper, 0] >= a) & (V[upper, 0] < a + step)]
        lo = lower[(V[lower, 0] >= a) & (V[lower, 0] < a + step)]
        if len(u) and len(lo) and V[u, 1].min() < V[lo, 1].max() - 1e-6:
            n += 1
    return n


def _rig_case():
    V, F, c = rig_face()
    return FamilyCase("rig", "rig", V, F, c, rig_expressions(V))


# ---- tracked -------------------------------------------------------------------------------

def _tracked_case(log=None):
    from ...controls import preset
    from ...sample import recording as srec
    from .cases import _hold_frames, track_recording

    rec = srec.load_recording(None)
    idx, labels = _hold_frames(rec)
    heads, neutral, ok = track_recording(rec, log)
    if not np.isfinite(neutral).all():
        raise FamilyMissing("family 'tracked' skipped: the tracker found no face in the sample recording")
    F = _read_obj(Path(__file__).resolve().parents[2] / "data" / "mediapipe" / "canonical_face_model.obj")[1]
    scale = CM_TO_MM if np.ptp(neutral[:, 0]) < 40 else 1.0
    shapes = {}
    for i, lab in zip(idx, labels):
        if ok[i] and np.isfinite(heads[i]).all():
            shapes.setdefault(str(lab), heads[i] * scale)
    return FamilyCase("tracked", "tracked", neutral * scale, np.asarray(F, np.int64),
                      np.array([p.source_vertex for p in preset()], np.int64), shapes)
