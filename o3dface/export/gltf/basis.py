"""Morph-target bases of a take, computed from frames streamed in chunks (memory bounded by
the basis, not by the take's length).

    frames : a callable; each call returns a fresh iterator of (c, n, 3) float offset chunks
             (frame minus rest), all frames in order. It is called once per pass.

- 'frames': one target per frame (exact); weights one-hot (T, T): a file growing as T².
- 'pca': the K leading principal directions (signed weights in [-1, 1]; the writer stores each
  as a positive and a negative target so the file's weights lie in [0, 1]) by a randomized SVD in two passes over the
  frames (a sketch X @ Omega, then B = Q^T X); a third pass measures the error it leaves.
  For the linear deformers the offsets have rank <= 3 * 38 = 114, so K = 114 is exact up to
  float32.
"""

from __future__ import annotations

import numpy as np

__all__ = ["pca_basis", "BASES", "choose_basis", "AUTO_FRAMES_MAX"]

BASES = ("auto", "frames", "pca")
# 'auto' keeps one target per frame up to this many frames: the file's PCA basis holds up to two
# targets per component (positive and negative, so weights stay in [0, 1]), so a frame basis is no
# larger than the 114-component one up to 228 frames
AUTO_FRAMES_MAX = 228


def choose_basis(basis, T, n_basis=114):
    """'frames' or 'pca' for a take of T frames; ValueError for an unknown basis name."""
    if basis not in BASES:
        raise ValueError(f"unknown glTF basis {basis!r}; known: {', '.join(BASES)}")
    if basis == "auto":
        return "frames" if T <= max(AUTO_FRAMES_MAX, 2 * n_basis) else "pca"
    return basis


def pca_basis(frames, T, n, n_basis=114, oversample=16, seed=0):
    """(targets (K, n, 3) float32, weights (T, K) float64, error) with offsets ~ weights @ targets.

    Weights are scaled into [-1, 1] (each target holds its peak), as glTF viewers expect.
    error : {'max': float, 'mean': float} per-vertex distance the basis leaves, in the
    frames' units (max over all frames and vertices; mean over them).
    """
    L = int(min(T, n_basis + oversample, 3 * n))
    rng = np.random.default_rng(seed)
    omega = rng.standard_normal((3 * n, L), dtype=np.float32)
    Y = np.zeros((T, L))
    t = 0
    for c in frames():
        X = np.asarray(c, np.float32).reshape(len(c), -1)
        Y[t:t + len(c)] = X @ omega
        t += len(c)
    del omega
    Q, _ = np.linalg.qr(Y)                               # (T, L)
    B = np.zeros((L, 3 * n), np.float32)              # float32: the basis is stored in float32 anyway
    Q32 = Q.astype(np.float32)
    t = 0
    for c in frames():
        X = np.asarray(c, np.float32).reshape(len(c), -1)
        B += Q32[t:t + len(c)].T @ X
        t += len(c)
    G = np.zeros((L, L))
    for s in range(0, 3 * n, 1 << 16):                  # B B^T in float64, a block of columns at a time
        b = B[:, s:s + (1 << 16)].astype(np.float64)
        G += b @ b.T
    Ub, s2, _ = np.linalg.svd(G)                        # B = Ub S Vt, without the (L, 3n) Vt
    S = np.sqrt(np.maximum(s2, 0.0))
    K = int(min(n_basis, L))
    keep = S[:K] > (S[0] * 1e-7 if len(S) and S[0] > 0 else np.inf)
    K = max(1, int(keep.sum()))
    weights = Q @ Ub[:, :K]                              # (T, K)
    peak = np.abs(weights).max(axis=0)
    peak[peak == 0] = 1.0
    weights /= peak
    targets32 = (Ub[:, :K] * peak).T.astype(np.float32) @ B       # (K, 3n) = S Vt, scaled by the peaks
    del B
    err_max, err_sum, count, t = 0.0, 0.0, 0, 0
    for c in frames():
        X = np.asarray(c, np.float32).reshape(len(c), n, 3)
        R = X - (weights[t:t + len(c)].astype(np.float32) @ targets32).reshape(len(c), n, 3)
        d = np.linalg.norm(R, axis=2)
        err_max = max(err_max, float(d.max()) if d.size else 0.0)
        err_sum += float(d.sum())
        count += d.size
        t += len(c)
    return targets32.reshape(K, n, 3), weights, {"max": err_max, "mean": err_sum / max(count, 1)}
