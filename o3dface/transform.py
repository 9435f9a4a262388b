"""Similarity / rigid fits between point sets (Umeyama 1991), weighted.

    s, R, t = similarity_fit(A, B)      # B ~ s * A @ R.T + t
"""

from __future__ import annotations

import numpy as np

__all__ = ["similarity_fit", "rigid_fit", "apply"]


def similarity_fit(A, B, weights=None, scale=True):
    """Least-squares s, R, t with B ~ s * A @ R.T + t.

    A, B : (k, 3) float corresponding points, k >= 3 not all collinear.
    weights : (k,) float >= 0 or None.   scale : False gives a rigid fit (s = 1).
    Returns s float, R (3, 3) float64 rotation (det +1), t (3,) float64.
    """
    A = np.asarray(A, np.float64)
    B = np.asarray(B, np.float64)
    if A.shape != B.shape or A.ndim != 2 or A.shape[1] != 3:
        raise ValueError(f"similarity_fit needs two (k, 3) arrays of one shape, got {A.shape} and {B.shape}")
    if len(A) < 3:
        raise ValueError(f"similarity_fit needs at least 3 point pairs, got {len(A)}")
    w = np.ones(len(A)) if weights is None else np.asarray(weights, np.float64)
    w = w / w.sum()
    ma, mb = w @ A, w @ B
    A0, B0 = A - ma, B - mb
    C = (B0 * w[:, None]).T @ A0
    U, S, Vt = np.linalg.svd(C)
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(U @ Vt)) or 1.0
    R = U @ D @ Vt
    var_a = float(w @ (A0**2).sum(axis=1))
    if var_a <= 1e-24:
        raise ValueError("similarity_fit: the source points all coincide")
    s = float(np.trace(np.diag(S) @ D) / var_a) if scale else 1.0
    t = mb - s * R @ ma
    return s, R, t


def rigid_fit(A, B, weights=None):
    """Weighted rigid fit B ~ A @ R.T + t: (R (3, 3) float64, t (3,) float64)."""
    _, R, t = similarity_fit(A, B, weights, scale=False)
    return R, t


def apply(s, R, t, P):
    """(k, 3) points P mapped by the similarity: s * P @ R.T + t."""
    return s * np.asarray(P, np.float64) @ R.T + t
