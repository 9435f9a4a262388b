"""The sample performer: an ICT-FaceKit head (identity seed 33, not a sample target) that
performs the paper's six expressions for the embedded sample recording.

Shipped in o3dface/data/performer.npz, derived by scripts/derive_performer.py. Millimetres,
+y up, +z towards the viewer, +x the face's own left (the model / true head space).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

from o3dface.sample import expression_weights

__all__ = ["Performer", "load_performer"]


@dataclass(frozen=True)
class Performer:
    """The performer's head and what it needs to perform.

    V : (n, 3) float64 neutral vertices, mm.     F : (m, 3) int64 triangles.
    colors : (n, 3) uint8 albedo.                parts : (n,) int8 ICT part index per vertex.
    blendshape_names : the ICT/ARKit blendshapes shipped (those the six expressions use).
    all_blendshape_names : ICT's 53 expression_names (the order of ground-truth weights).
    delta_vertices : (k,) int64 vertices the shipped blendshapes move.
    deltas : (b, k, 3) float32 their deltas there, mm.
    landmarks68 : (68,) int64 vertex ids of the iBUG-68 landmarks.
    """

    V: np.ndarray
    F: np.ndarray
    colors: np.ndarray
    parts: np.ndarray
    part_names: tuple
    blendshape_names: tuple
    all_blendshape_names: tuple
    delta_vertices: np.ndarray
    deltas: np.ndarray
    landmarks68: np.ndarray
    identity_seed: int

    def weights(self, expression, amount=1.0):
        """(53,) float64 weights (all_blendshape_names order) of a named expression or mix."""
        return expression_weights(expression, self.all_blendshape_names) * float(amount)

    def shape(self, weights):
        """(n, 3) float64 vertices for (53,) weights in all_blendshape_names order."""
        w = np.asarray(weights, np.float64)
        if w.shape != (len(self.all_blendshape_names),):
            raise ValueError(f"weights must be ({len(self.all_blendshape_names)},), got {w.shape}")
        idx = [self.all_blendshape_names.index(n) for n in self.blendshape_names]
        extra = np.delete(w, idx)
        if np.any(extra != 0):
            raise ValueError("weights use blendshapes the sample performer does not ship")
        V = self.V.copy()
        V[self.delta_vertices] += np.tensordot(w[idx], self.deltas, axes=1)
        return V

    def points(self, weights, triangles, barycentric):
        """(k, 3) float64 surface points (triangle ids (k,), barycentric (k, 3)) of a shape."""
        V = self.shape(weights)
        return np.einsum("kj,kjc->kc", barycentric, V[self.F[triangles]])


def _frozen(a):
    a.setflags(write=False)
    return a


@lru_cache(maxsize=None)
def load_performer():
    """The shipped sample performer (cached; its arrays are shared, so read-only)."""
    with resources.files("o3dface").joinpath("data", "performer.npz").open("rb") as fh:
        d = np.load(fh)
        return Performer(V=_frozen(d["vertices"].astype(np.float64)), F=_frozen(d["triangles"].astype(np.int64)),
                         colors=_frozen(d["colors"]), parts=_frozen(d["parts"]),
                         part_names=tuple(str(s) for s in d["part_names"]),
                         blendshape_names=tuple(str(s) for s in d["blendshape_names"]),
                         all_blendshape_names=tuple(str(s) for s in d["all_blendshape_names"]),
                         delta_vertices=_frozen(d["delta_vertices"].astype(np.int64)),
                         deltas=_frozen(d["deltas"].astype(np.float32)),
                         landmarks68=_frozen(d["landmarks68"].astype(np.int64)),
                         identity_seed=int(d["identity_seed"]))
