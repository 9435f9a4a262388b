"""ICT-FaceKit's ARKit-named expression basis at MediaPipe's 468 landmarks, fitted to a performer.

    B = load_basis()                       # generic: neutral (468, 3) mm, 53 ICT shapes
    fb = fit_basis(performer_neutral)      # similarity-fitted into the performer's head space
    D = fb.displacements(w)                # (52,) ARKit weights -> (468, 3) mm

The data ship in o3dface/data/arkit-basis.npz (made by scripts/derive_arkit_basis.py from
ICT-FaceKit, MIT). ICT has 53 shapes: ARKit's 52 less tongueOut, with browInnerUp and cheekPuff
split into _L / _R. In ARKit terms a merged shape drives both halves (their deltas summed), and
tongueOut moves no landmark.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

from .names import ARKIT_NAMES, normalise_name

__all__ = ["IctBasis", "FittedBasis", "load_basis", "fit_basis", "arkit_matrix", "ict_to_arkit"]


@dataclass(frozen=True)
class IctBasis:
    """neutral : (468, 3) float64 mm.  deltas : (53, 468, 3) float64 mm.  ict_names : (53,) str."""

    neutral: np.ndarray
    deltas: np.ndarray
    ict_names: tuple


@lru_cache(maxsize=None)
def load_basis():
    """The shipped generic basis (cached; read-only arrays)."""
    with resources.files("o3dface").joinpath("data", "arkit-basis.npz").open("rb") as fh:
        d = np.load(fh)
        neutral, deltas = d["neutral"].astype(np.float64), d["deltas"].astype(np.float64)
        names = tuple(str(s) for s in d["ict_names"])
    for a in (neutral, deltas):
        a.setflags(write=False)
    return IctBasis(neutral, deltas, names)


@lru_cache(maxsize=None)
def arkit_matrix(ict_names):
    """(52, 53) float64 M with ARKit deltas = M @ ICT deltas: 1 where an ICT shape is (half of) an
    ARKit shape. ICT weights from ARKit ones: w_ict = M.T @ w_arkit."""
    M = np.zeros((len(ARKIT_NAMES), len(ict_names)))
    for j, n in enumerate(ict_names):
        a = normalise_name(n) or normalise_name(n[:-2])          # browInnerUp_L -> browInnerUp
        if a is None:
            raise ValueError(f"ICT shape {n!r} has no ARKit name")
        M[ARKIT_NAMES.index(a), j] = 1.0
    M.setflags(write=False)
    return M


def ict_to_arkit(w_ict, ict_names):
    """(..., 53) ICT weights -> (..., 52) ARKit weights (a merged shape: the mean of its halves)."""
    M = arkit_matrix(tuple(ict_names))
    return np.asarray(w_ict, np.float64) @ (M / np.maximum(M.sum(1, keepdims=True), 1)).T


def _similarity(A, B, w=None):
    """s, R (3, 3), a, b with B ~ s * (A - a) @ R.T + b (weighted Umeyama)."""
    w = np.ones(len(A)) if w is None else np.asarray(w, np.float64)
    w = w / w.sum()
    a, b = w @ A, w @ B
    A0, B0 = A - a, B - b
    U, S, Vt = np.linalg.svd((A0 * w[:, None]).T @ B0)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = (U @ D @ Vt).T
    s = float((S * np.diag(D)).sum() / (w @ (A0 ** 2).sum(1)))
    return s, R, a, b


@dataclass(frozen=True)
class FittedBasis:
    """The basis in a performer's head space.

    neutral : (468, 3) float64 mm, the performer's neutral it was fitted to.
    deltas : (52, 468, 3) float64 mm, each ARKit shape's landmark displacements (tongueOut: 0).
    scale : float, the similarity's scale.  rms_mm : float, the fit's residual.
    """

    neutral: np.ndarray
    deltas: np.ndarray
    scale: float
    rms_mm: float

    def displacements(self, weights):
        """(52,) ARKit weights -> (468, 3) float64 mm landmark displacements."""
        w = np.asarray(weights, np.float64)
        if w.shape != (len(ARKIT_NAMES),):
            raise ValueError(f"weights must be ({len(ARKIT_NAMES)},), got {w.shape}")
        return np.tensordot(w, self.deltas, axes=1)


def fit_basis(neutral=None, basis=None):
    """Fit the generic basis to a performer's neutral (468, 3) mm head-space landmarks (None:
    the basis's own neutral): a similarity on the landmarks MediaPipe's head-pose fit trusts
    (o3dface.tracking.STABLE_LANDMARKS), the shapes rotated and scaled with it."""
    from ..tracking import STABLE_LANDMARKS

    B = basis or load_basis()
    N = B.neutral if neutral is None else np.asarray(neutral, np.float64)
    if N.shape != (468, 3) or not np.isfinite(N).all():
        raise ValueError(f"the performer's neutral must be finite (468, 3) landmarks, got {N.shape}")
    ids = np.array(STABLE_LANDMARKS)
    s, R, a, b = _similarity(B.neutral[ids], N[ids])
    fitted = s * (B.neutral - a) @ R.T + b
    rms = float(np.sqrt(((fitted - N) ** 2).sum(1).mean()))
    D = arkit_matrix(B.ict_names) @ B.deltas.reshape(len(B.ict_names), -1)
    D = s * D.reshape(len(ARKIT_NAMES), 468, 3) @ R.T
    D.setflags(write=False)
    return FittedBasis(N.copy(), D, s, rms)
