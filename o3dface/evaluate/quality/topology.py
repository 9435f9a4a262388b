"""Topologies with ground truth: every deformation choice must hold on all of them.

  face          the sample targets as shipped (ICT-FaceKit's face area: open rim round the face
                and down the neck, open eyes, mouth a thin open slit)
  mask          the same cropped to a tight face mask: every vertex within MASK_REACH x the
                controls' spread (surface distance) of a control, so the rim runs through the
                forehead, the cheeks and under the chin and moves with the expression
  closed-mouth  the sample with the lips stitched shut: the mouth slit's two rims zipped with
                triangles (lips that touch, as on most characters and scans)
  head          the same identities as whole heads (face, scalp, ears, neck: ICT's face +
                head_and_neck parts, o3dface/data/head-*.npz, scripts/derive_head_sample.py):
                for the motion of the back of the head
  mediapipe     MediaPipe's canonical face (468 vertices, 898 triangles, its eyes and mouth closed
                over: the topology of a tracked face) wrapped onto the same identities, each vertex
                at a surface point of the sample target (o3dface/data/mediapipe-*.npz,
                scripts/derive_mediapipe_topology.py), its truth the target's deltas interpolated
                there; its 38 controls are the preset's own MediaPipe vertices

Each is a SampleTarget (same expression deltas at the same surface points: the truth) plus its
38 control vertices; its name is the sample target's ('target-a') for face, else
'target-a/mask' and so on.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

__all__ = ["TOPOLOGIES", "Topology", "load_topology", "crop_mask", "stitch_mouth", "dense_controls", "dense_counterpart", "DENSE_K"]

TOPOLOGIES = ("face", "mask", "closed-mouth", "head", "mediapipe")
HEADS = {"target-a": "head-a", "target-b": "head-b"}
MEDIAPIPE = {"target-a": "mediapipe-a", "target-b": "mediapipe-b"}
MASK_REACH = 0.6
DENSE_K = 468


@dataclass(frozen=True)
class Topology:
    """target : SampleTarget (its name is '<sample target>/<topology>').  controls : (38,) int64."""

    kind: str
    target: object
    controls: np.ndarray


def _sample_controls(name, target):
    from .cases import sample_correspondences

    return sample_correspondences(name, target.V, target.F).target_vertices


def _subset(target, keep_v, F, name):
    """SampleTarget of the vertices keep_v (bool (n,)) and triangles F (old ids)."""
    from ...sample import SampleTarget

    new = -np.ones(len(keep_v), np.int64)
    new[keep_v] = np.arange(int(keep_v.sum()))
    return SampleTarget(name, target.V[keep_v], new[F], target.deltas[:, keep_v], target.names,
                        target.regions[keep_v]), new


def crop_mask(target, controls, reach=MASK_REACH):
    """(SampleTarget, controls) of the vertices within reach x spread of a control (surface
    distance), the largest connected piece."""
    from ...deform.falloff import control_spread, surface_distance
    from ...mesh.graph import components

    d = surface_distance(target.V, target.F, controls)
    keep = d <= reach * control_spread(target.V, controls)
    F = target.F[keep[target.F].all(axis=1)]
    n = len(target.V)
    comp = components(F, n)
    main = np.bincount(comp[controls]).argmax()
    keep &= comp == main
    keep &= np.bincount(F.ravel(), minlength=n) > 0
    F = F[keep[F].all(axis=1)]
    sub, new = _subset(target, keep, F, f"{target.name}/mask")
    return sub, new[controls]


def _mouth_loop(target, controls):
    """Vertex ids of the boundary loop nearest the inner lips, in loop order."""
    from ...controls import names
    from ...mesh.graph import boundary_loops

    at = dict(zip(names(), controls))
    mid = 0.5 * (target.V[at["inner_upper_lip"]] + target.V[at["inner_lower_lip"]])
    loop = min(boundary_loops(target.F, len(target.V)),
               key=lambda lp: np.linalg.norm(target.V[lp].mean(axis=0) - mid))
    return np.array(loop, np.int64), at


def stitch_mouth(target, controls):
    """(SampleTarget, controls) with the mouth slit zipped shut: its boundary loop split at the
    vertices nearest the inner lip corners into two rims, joined by a strip of triangles."""
    from ...sample import SampleTarget

    loop, at = _mouth_loop(target, controls)
    V = target.V
    i = int(np.argmin(np.linalg.norm(V[loop] - V[at["inner_lip_corner_r"]], axis=1)))
    j = int(np.argmin(np.linalg.norm(V[loop] - V[at["inner_lip_corner_l"]], axis=1)))
    loop = np.roll(loop, -i)
    j = (j - i) % len(loop)
    a = list(loop[: j + 1])                  # corner r -> corner l one way
    b = list(loop[j:]) + [loop[0]]           # corner l -> corner r the other way
    b = b[::-1]                              # corner r -> corner l
    tris = []
    p = q = 0
    while p < len(a) - 1 or q < len(b) - 1:  # zip the two rims, shorter diagonal first
        adv_a = q == len(b) - 1 or (p < len(a) - 1 and
                                    np.linalg.norm(V[a[p + 1]] - V[b[q]]) <= np.linalg.norm(V[b[q + 1]] - V[a[p]]))
        if adv_a:
            tri = (a[p], a[p + 1], b[q])
            p += 1
        else:
            tri = (a[p], b[q + 1], b[q])
            q += 1
        if len(set(tri)) == 3:
            tris.append(tri)
    T = np.array(tris, np.int64)
    # wind them like the boundary: each rim edge a -> next(a) is used reversed by the new triangle
    fn = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
    from ...mesh import vertex_normals

    vn = vertex_normals(V, target.F, zero=(0.0, 0.0, 1.0))[T].mean(axis=1)
    flip = np.einsum("ij,ij->i", fn, vn) < 0
    T[flip] = T[flip][:, ::-1]
    F = np.concatenate([target.F, T])
    return SampleTarget(f"{target.name}/closed-mouth", V, F, target.deltas, target.names, target.regions), controls


def _head_path(name):
    return resources.files("o3dface").joinpath("data", f"{HEADS[name]}.npz")


def load_head(name):
    """(SampleTarget, controls) of the sample target's identity as a whole head."""
    from ...sample import SampleTarget

    with np.load(Path(str(_head_path(name)))) as d:
        t = SampleTarget(f"{name}/head", d["vertices"].astype(np.float64), d["triangles"].astype(np.int64),
                         d["expression_deltas"].astype(np.float32), tuple(str(s) for s in d["expression_names"]),
                         d["regions"].astype(np.int64))
        return t, d["controls"].astype(np.int64)


def load_mediapipe(name):
    """(SampleTarget, controls) of MediaPipe's canonical face wrapped onto sample target `name`:
    vertex i at the surface point (anchor_triangles[i], anchor_barycentric[i]) of the target,
    its deltas interpolated there, its region the nearest corner's."""
    from ...sample import SampleTarget, load_target

    t = load_target(name)
    path = Path(str(resources.files("o3dface").joinpath("data", f"{MEDIAPIPE[name]}.npz")))
    with np.load(path) as d:
        F = d["triangles"].astype(np.int64)
        corners = t.F[d["anchor_triangles"].astype(np.int64)]
        bary = d["anchor_barycentric"].astype(np.float64)
        controls = d["controls"].astype(np.int64)
    V = np.einsum("nk,nkc->nc", bary, t.V[corners])
    deltas = np.einsum("nk,enkc->enc", bary, t.deltas[:, corners].astype(np.float64)).astype(np.float32)
    regions = t.regions[corners[np.arange(len(V)), bary.argmax(axis=1)]]
    return SampleTarget(f"{name}/mediapipe", V, F, deltas, t.names, regions), controls


@lru_cache(maxsize=None)
def load_topology(name, kind):
    """Topology `kind` (one of TOPOLOGIES) of sample target `name`."""
    from ...sample import load_target

    if kind not in TOPOLOGIES:
        raise ValueError(f"unknown topology {kind!r}; known: {', '.join(TOPOLOGIES)}")
    t = load_target(name)
    c = _sample_controls(name, t)
    if kind == "face":
        return Topology(kind, t, c)
    if kind == "mask":
        return Topology(kind, *crop_mask(t, c))
    if kind == "closed-mouth":
        return Topology(kind, *stitch_mouth(t, c))
    if kind == "mediapipe":
        return Topology(kind, *load_mediapipe(name))
    return Topology(kind, *load_head(name))


def dense_controls(V, F, controls, k=DENSE_K, reach=MASK_REACH):
    """((k,) int64 control ids, k names) for dense driving: the 38 controls first (their
    preset names), then farthest-point samples (by Euclidean distance, from the 38) among the
    vertices within `reach` x the controls' spread of a control along the surface, unnamed.
    Stands in for the fit issue's 468 dense correspondences on the targets with ground truth."""
    from ...controls import names
    from ...deform.falloff import control_spread, surface_distance
    from ...mesh.graph import farthest_points

    V = np.asarray(V, np.float64)
    pool = np.flatnonzero(surface_distance(V, F, controls) <= reach * control_spread(V, controls))
    controls = np.asarray(controls, np.int64)
    need = max(0, k - len(controls))
    picked, dist = farthest_points(V, need, fixed=controls, candidates=pool, return_distances=True)
    distinct = int(np.argmin(dist > 0)) if (dist <= 0).any() else len(picked)
    if distinct < need:
        raise ValueError(f"only {len(controls) + distinct} distinct vertices near the controls; need {k}")
    return np.concatenate([controls, pool[picked]]), list(names()) + [None] * (k - len(controls))


def dense_counterpart(V, ids, n_named, V_other, F_other, named_other):
    """(k,) int64 vertices of another identity (V_other, F_other) matching dense controls `ids`
    of V: the first n_named are the named ones (`named_other`, already matched by name); every
    other one is the other mesh's surface vertex nearest to it after a similarity fit of the
    named controls (V's onto the other's). Dense points are unnamed, so pairing two identities'
    own farthest-point samples by index pairs unrelated points (the cross-target retargeting
    scale then came out 0.06)."""
    from scipy.spatial import cKDTree

    from ...transform import similarity_fit

    ids = np.asarray(ids, np.int64)
    named_other = np.asarray(named_other, np.int64)
    s, R, t = similarity_fit(V[ids[:n_named]], V_other[named_other])
    used = np.unique(np.asarray(F_other, np.int64))
    tree = cKDTree(V_other[used])
    mapped = s * V[ids[n_named:]] @ R.T + t
    return np.concatenate([named_other, used[tree.query(mapped)[1]]]).astype(np.int64)
