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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .transform import similarity_fit

__all__ = ["Retargeter", "TargetRig"]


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
    """One target face driven by the 38 source control points.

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
    method: str = "rbf"
    options: dict | None = None
    regions: np.ndarray | None = None   # (n,) int 0 top / 1 middle / 2 bottom, for rbf-regions

    def __post_init__(self):
        c = self.correspondences
        if not c.complete:
            raise ValueError(f"{self.name}: correspondences are incomplete ({c.n_picked} / {len(c)} picked)")
        self.source_ids = np.asarray(c.source_vertices, np.int64)
        self.target_ids = np.asarray(c.target_vertices, np.int64)
        self.set_source_neutral(self.source_neutral)
        self.set_method(self.method, **(self.options or {}))

    def set_method(self, method, **options):
        """Build a new deformer (all precomputation here); the old one serves until done."""
        from .deform import make_deformer

        kw = dict(options)
        if method == "rbf-regions" and "regions" not in kw and self.regions is not None:
            kw["regions"] = self.regions
        deformer = make_deformer(method, self.V, self.F, self.target_ids, **kw)
        self.method, self.options, self.deformer = method, dict(options), deformer
        return deformer

    def set_source_neutral(self, source_neutral):
        """Re-fit the retargeting similarity to a new source neutral ((468, 3) head space, mm),
        e.g. the performer's tracked neutral; the deformer is kept (it depends on the target only)."""
        N = np.asarray(source_neutral, np.float64)
        if N.ndim != 2 or N.shape[1] != 3 or len(N) <= self.source_ids.max():
            raise ValueError(f"{self.name}: source neutral must be a (468, 3) array, got {N.shape}")
        self.source_neutral = N
        self.retargeter = Retargeter(N[self.source_ids], self.V[self.target_ids])
        return self.retargeter

    def target_displacements(self, source_displacements):
        """(468, 3) source displacements (head space) -> (k, 3) target control displacements."""
        return self.retargeter(np.asarray(source_displacements)[self.source_ids])

    def deform(self, source_displacements):
        """(468, 3) source displacements -> (n, 3) deformed target vertices."""
        return self.deformer(self.target_displacements(source_displacements))
