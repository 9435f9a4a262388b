"""Source control displacements -> target control displacements -> deformed targets.

The paper only says "the displacement data should be adjusted". Here: a similarity fit
(Umeyama) from the source's neutral control points (head space, mm) to the target's control
vertices gives a scale s and rotation R; a source displacement d becomes s * R @ d on the
target. Scale makes a small face move less than a large one; rotation puts the head-space
axes into the target's frame (a target mesh may face any way). Translation does not apply to
displacements.

    rt = Retargeter(source_controls, target_controls)      # (k, 3) each
    target_disp = rt(source_disp)                          # (k, 3) -> (k, 3)

`TargetRig` bundles one target: its mesh, correspondences, retargeter and deformer, so a
frame is `rig.deform(source_displacements_468)` -> (n, 3). Thread role: safe in a worker.

Controls: "38" drives the target with the 38 named points; "dense" with every source point
that has a target vertex (the correspondence file's `dense` list, made by `o3dface fit
--dense`, plus the 38, whose own pairs win; one source point per target vertex). The
similarity is fitted on the 38 either way, so the two differ only in what drives the deformer.
Dense leaves out, by default, the source points within DENSE_RIM rings of the tracking mesh's
outline (its boundary: MediaPipe's 36-point face oval, then their neighbours; the 38 always
drive): the tracker slides those along the silhouette, and with them dense driving was worse
than the 38 on the tracked sample (`o3dface evaluate fit --recording sample`). `dense_rim=0`
keeps every point (clean sources: synthetic or captured ground truth). Dense driving also
smooths the source displacements by DENSE_SOFT when no `soft` is given (soft=None; 0 is off).
On a large target the dense controls are capped (`dense_limit`: n x k <= DENSE_BUDGET, the
extra points farthest-point sampled) so a frame stays cheap; max_dense overrides the cap.
`soft` > 0 smooths the source displacements over the 468-vertex tracking mesh first,
(I + soft * L)^-1 with L its uniform graph Laplacian, to average out tracker noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh.graph import adjacency, farthest_points, grow_rings
from .transform import similarity_fit

__all__ = ["Retargeter", "TargetRig", "CONTROLS", "DENSE_BUDGET", "DENSE_RIM", "DENSE_SOFT", "dense_limit",
           "control_pairs", "rim_vertices", "smoothing_matrix"]

CONTROLS = ("38", "dense")
DENSE_BUDGET = 8_000_000   # n x k response entries for dense driving (32 MB float32 read per frame)
# Tracked sample, odd hold frames, median of target-a/b, rbf / laplacian convex mean mm:
# 38: 1.61 / 1.62; dense, every point: 1.84 / 1.98; rim 1: 1.64 / 1.71; rim 2: 1.59 / 1.67;
# rim 3: 1.59 / 1.67; rim 2 + soft 1: 1.58 / 1.62. Perfect controls: 38 0.91 / 0.79, every
# point 0.46 / 0.41, rim 2 0.60 / 0.56 (rim 3: 0.65 / 0.59).
DENSE_RIM = 2              # rings of the tracking mesh's outline left out of dense driving
DENSE_SOFT = 1.0           # dense driving's source smoothing when no soft is given


def dense_limit(n):
    """The most dense controls a target of n vertices gets (at least the 38): n x k stays within
    DENSE_BUDGET, so a frame costs at most about a 32 MB read (3k and 12k vertices: all ~420;
    47k: 171; 186k: 43, i.e. the 38 and 5 more)."""
    return max(38, DENSE_BUDGET // max(int(n), 1))


def rim_vertices(rings=DENSE_RIM):
    """(r,) int64 sorted source vertices within `rings` rings of the tracking mesh's outline:
    ring 1 its boundary (MediaPipe's 36-point face oval), each further ring adds their
    neighbours; rings=0: none."""
    from .tracking.canonical import NUM_LANDMARKS, canonical_mesh, face_oval

    return grow_rings(canonical_mesh()[1], NUM_LANDMARKS, face_oval(), rings)


def control_pairs(c, controls="38", V=None, max_k=None, rim=DENSE_RIM):
    """(source ids (k,), target ids (k,)) int64 of a Correspondences for `controls`.

    "38": its named points, in preset order. "dense": those first, then every other pair of
    its `dense` list by source vertex, skipping a pair whose target vertex is already used
    and (rim > 0) one whose source vertex is in rim_vertices(rim).
    max_k (with V (n, 3), the target's vertices): keep at most max_k pairs, the extra ones
    chosen by farthest-point sampling of their target positions from the 38 (well spread).
    """
    src = np.asarray(c.source_vertices, np.int64)
    dst = np.asarray(c.target_vertices, np.int64)
    if controls == "38":
        return src, dst
    used_s, used_t = set(src.tolist()), set(dst.tolist())
    skip = set(rim_vertices(rim).tolist()) if rim else set()
    extra = []
    for a, b in sorted(c.dense or ()):
        if a not in used_s and b not in used_t and a not in skip:
            extra.append((a, b))
            used_s.add(a)
            used_t.add(b)
    if not extra:
        return src, dst
    e = np.array(extra, np.int64)
    if max_k is not None and V is not None and len(src) + len(e) > max_k:
        e = e[np.sort(farthest_points(V, max(0, int(max_k) - len(src)), fixed=dst, candidates=e[:, 1]))]
    return np.concatenate([src, e[:, 0]]), np.concatenate([dst, e[:, 1]])


def smoothing_matrix(F, n, soft):
    """(n, n) float64 (I + soft * L)^-1, L the uniform graph Laplacian of triangles F (m, 3)."""
    A = adjacency(np.asarray(F, np.int64), n).toarray()
    L = np.diag(A.sum(1)) - A
    return np.linalg.inv(np.eye(n) + float(soft) * L)


class Retargeter:
    """Maps (k, 3) source displacements onto the target by the similarity's s * R."""

    def __init__(self, source_controls, target_controls, scale=True, rotate=True):
        A = np.asarray(source_controls, np.float64)
        B = np.asarray(target_controls, np.float64)
        s, R, _ = similarity_fit(A, B, scale=scale)
        self.scale = s
        self.rotation = R if rotate else np.eye(3)
        self.M = (self.scale * self.rotation).T   # row-vector form: d @ M

    def __call__(self, displacements):
        return np.asarray(displacements, np.float64) @ self.M


@dataclass
class TargetRig:
    """One target face driven by the 38 source control points (or, controls="dense", every
    source point with a correspondence; see the module docstring).

    V : (n, 3) float64 rest vertices.   F : (m, 3) int64.
    correspondences : o3dface.correspondence.Correspondences (complete).
    regions : (n,) int or None, region labels for 'rbf-regions' (else its default split).
    source_neutral : (468, 3) float64 head-space neutral of the source tracking mesh.
    """

    name: str
    V: np.ndarray
    F: np.ndarray
    correspondences: object
    source_neutral: np.ndarray
    method: str | None = None           # None: o3dface.deform.DEFAULT (its options under `options`)
    options: dict | None = None
    regions: np.ndarray | None = None   # (n,) int 0 top / 1 middle / 2 bottom, for rbf-regions
    controls: str = "38"                # "38" | "dense"
    soft: float | None = None           # > 0: smooth source displacements first; None: the default
    max_dense: int | None = None        # most dense controls; None = dense_limit(n)
    dense_rim: int = DENSE_RIM          # dense: rings of the tracking mesh's outline left out
    dense_soft: float = DENSE_SOFT      # dense: the source smoothing when soft is None

    def __post_init__(self):
        c = self.correspondences
        if not c.complete:
            raise ValueError(f"{self.name}: correspondences are incomplete ({c.n_picked} / {len(c)} picked)")
        from .deform import resolve

        self.method, self.options = resolve(self.method, self.options)     # None: DEFAULT
        self.source_ids, self.target_ids = self._pairs(self.controls)
        self.set_soft(self.soft)
        self.set_source_neutral(self.source_neutral)
        self.set_method(self.method, **(self.options or {}))

    def _pairs(self, controls):
        if controls not in CONTROLS:
            raise ValueError(f"{self.name}: unknown controls {controls!r}; known: {', '.join(map(repr, CONTROLS))}")
        if controls == "dense" and not self.correspondences.dense:
            raise ValueError(f"{self.name}: dense driving needs a correspondence file with a 'dense' list "
                             "(make one with `o3dface fit --dense`)")
        return control_pairs(self.correspondences, controls, self.V, self.max_dense or dense_limit(len(self.V)),
                             rim=int(self.dense_rim))

    def set_controls(self, controls):
        """Drive with "38" or "dense" controls: builds the new deformer first (the old one
        serves until done; on an error the rig is unchanged). Returns the new deformer."""
        src, dst = self._pairs(controls)
        deformer = self._build(self.method, self.options or {}, dst)
        self.source_ids, self.target_ids, self.deformer, self.controls = src, dst, deformer, controls
        self.set_soft(self.soft)
        return deformer

    def set_soft(self, soft):
        """Smooth source displacements by (I + soft * L)^-1 on the tracking mesh (0 = off;
        None = the default: off with the 38, dense_soft with dense controls)."""
        if soft is None:
            self.soft = None
            soft = float(self.dense_soft) if self.controls == "dense" else 0.0
        else:
            soft = float(soft)
            if not soft >= 0:
                raise ValueError(f"{self.name}: soft must be >= 0, got {soft!r}")
            self.soft = soft
        self.soft_in_use = soft
        if soft > 0:
            from .tracking import canonical_mesh

            Fs = canonical_mesh()[1]
            self._smooth = smoothing_matrix(Fs, int(Fs.max()) + 1, soft)
        else:
            self._smooth = None

    def set_method(self, method, **options):
        """Build a new deformer (all precomputation here); the old one serves until done."""
        deformer = self._build(method, options, self.target_ids)
        self.method, self.options, self.deformer = method, dict(options), deformer
        return deformer

    def _build(self, method, options, target_ids):
        from .deform import make_deformer

        kw = dict(options)
        if method == "rbf-regions" and "regions" not in kw and self.regions is not None:
            kw["regions"] = self.regions
        return make_deformer(method, self.V, self.F, target_ids, **kw)

    def set_source_neutral(self, source_neutral):
        """Re-fit the retargeting similarity to a new source neutral ((468, 3) head space, mm),
        e.g. the performer's tracked neutral; the deformer is kept (it depends on the target only)."""
        N = np.asarray(source_neutral, np.float64)
        if N.ndim != 2 or N.shape[1] != 3 or len(N) <= self.source_ids.max():
            raise ValueError(f"{self.name}: source neutral must be a (468, 3) array, got {N.shape}")
        self.source_neutral = N
        c = self.correspondences           # the similarity comes from the 38, whatever drives
        self.retargeter = Retargeter(N[np.asarray(c.source_vertices)], self.V[np.asarray(c.target_vertices)])
        return self.retargeter

    def target_displacements(self, source_displacements):
        """(468, 3) source displacements (head space) -> (k, 3) target control displacements."""
        D = np.asarray(source_displacements, np.float64)
        if self._smooth is not None and len(D) == len(self._smooth):
            D = self._smooth @ D
        return self.retargeter(D[self.source_ids])

    def deform(self, source_displacements):
        """(468, 3) source displacements -> (n, 3) deformed target vertices."""
        return self.deformer(self.target_displacements(source_displacements))
