"""Which way a head faces, and how big its markers are: the app's initial view of a target.

    right, up, forward = face_axes(V, F)          # principal axes + mirror symmetry
    r = marker_radius(V)                           # a marker's radius from the head's size

A fitted target (issue 9's `fit_correspondences`: `result.forward`, `result.up`) or a scene
that knows its axes (`scene.forward`, `scene.up`) passes them in; without them the axes are
guessed: the mirror-symmetry plane gives `right`, the longer of the other two principal axes
is `up` (signed towards +Y, or +Z for a Z-up bust), and `forward` points where the open side
of a face mask, or else the nose, is. Axes within 20 degrees of a world axis snap to it.
Pure numpy (and scipy's KD-tree); no window.
"""

from __future__ import annotations

import numpy as np

__all__ = ["face_axes", "marker_radius", "SNAP_DEGREES"]

SNAP_DEGREES = 20.0


def marker_radius(V, fraction=0.011):
    """A marker's radius (mesh units): `fraction` of the head's bounding-box diagonal.

    V : (n, 3) float, the head part (not the whole asset: shoulders and hair would inflate it).
    """
    V = np.asarray(V, np.float64)
    return float(fraction * np.linalg.norm(np.ptp(V, axis=0)))


def _unit(v):
    v = np.asarray(v, np.float64)
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise ValueError("a view axis must not be zero")
    return v / n


def _snap(a):
    k = int(np.argmax(np.abs(a)))
    if abs(a[k]) >= np.cos(np.radians(SNAP_DEGREES)):
        out = np.zeros(3)
        out[k] = np.sign(a[k])
        return out
    return a


def face_axes(V, F=None, forward=None, up=None):
    """(right, up, forward): three orthonormal (3,) float64 axes of a head in mesh coordinates.

    V : (n, 3) float.  F : (m, 3) int or None (used for the open-side test).
    forward, up : (3,) where known (from a fit or the asset), else guessed (module docstring).
    """
    V = np.asarray(V, np.float64)
    if forward is not None and up is not None:
        f = _unit(forward)
        u = _unit(np.asarray(up, np.float64) - np.dot(up, f) * f)
        return np.cross(u, f), u, f
    c = V.mean(axis=0)
    X = V - c
    _, vecs = np.linalg.eigh(X.T @ X)
    axes = [_snap(vecs[:, k]) for k in range(3)]
    side = int(np.argmin([_mirror_error(X, a) for a in axes]))
    rest = [k for k in range(3) if k != side]
    ext = [np.ptp(X @ axes[k]) for k in rest]
    u = axes[rest[int(np.argmax(ext))]] if up is None else _unit(up)
    f = axes[rest[int(np.argmin(ext))]] if forward is None else _unit(forward)
    if up is None:
        world = np.eye(3)[1] if abs(u[1]) >= abs(u[2]) else np.eye(3)[2]
        u = u * (1.0 if np.dot(u, world) >= 0 else -1.0)
    if forward is None:
        f = f * _front_sign(X, f, F, V)
    f = _unit(f - np.dot(f, u) * u)
    return np.cross(u, f), u, f


def _mirror_error(X, a, sample=800):
    """Mean distance from the mesh's points mirrored across the plane normal to a to the mesh."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(0)
    P = X if len(X) <= sample else X[rng.choice(len(X), sample, replace=False)]
    M = P - 2.0 * np.outer(P @ a, a)
    return float(cKDTree(X).query(M)[0].mean())


def _front_sign(X, f, F, V):
    """+1 if the face looks along f, -1 if along -f."""
    if F is not None and len(F):
        F = np.asarray(F, np.int64)
        n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]).sum(axis=0)
        area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum()
        if abs(np.dot(n, f)) > 0.2 * area:       # an open face mask: its surface faces the front
            return float(np.sign(np.dot(n, f)))
    d = X @ f                                    # a closed head: the nose sticks out furthest
    return 1.0 if d.max() >= -d.min() else -1.0
