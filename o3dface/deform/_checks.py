"""Checks where data enters the deformation engine, with exact messages.

Every failure is a `DeformError` (a `ValueError`); the messages are part of the API and tested.
"""

from __future__ import annotations

import numpy as np

from ..mesh import check_mesh
from ..errors import O3DFaceError

__all__ = ["DeformError", "check_inputs", "check_controls", "check_displacements", "check_options",
           "MIN_CONTROLS"]

MIN_CONTROLS = 4


class DeformError(O3DFaceError):
    """A deformer cannot be built or called with these arguments; the message says why."""


def check_controls(controls, n):
    """(k,) int64 copy of `controls`, or DeformError.

    controls : (k,) int vertex ids, distinct, in [0, n), k >= 4.
    """
    c = np.asarray(controls)
    if c.ndim != 1:
        raise DeformError(f"controls must be a 1-D array of vertex ids, got shape {c.shape}")
    if c.size and not np.issubdtype(c.dtype, np.integer):
        if not (np.issubdtype(c.dtype, np.floating) and np.all(np.isfinite(c)) and np.all(np.mod(c, 1) == 0)):
            raise DeformError("controls must be integer vertex ids")
    c = c.astype(np.int64)
    if len(c) < MIN_CONTROLS:
        raise DeformError(f"need at least {MIN_CONTROLS} controls, got {len(c)}")
    bad = c[(c < 0) | (c >= n)]
    if len(bad):
        raise DeformError(f"control vertex id {int(bad[0])} out of range [0, {n})")
    uniq, counts = np.unique(c, return_counts=True)
    if np.any(counts > 1):
        raise DeformError(f"control vertex {int(uniq[counts > 1][0])} given more than once")
    return c


def check_inputs(V, F, controls, name):
    """(V (n,3) float64, F (m,3) int64, controls (k,) int64) checked, or a ValueError."""
    V, F = check_mesh(V, F, name)
    return V, F, check_controls(controls, len(V))


def check_displacements(D, k):
    """(k, 3) float64 view/copy of the per-frame control displacements, or DeformError."""
    D = np.asarray(D, dtype=np.float64)
    if D.shape != (k, 3):
        raise DeformError(f"displacements must have shape ({k}, 3), got {D.shape}")
    if not np.isfinite(D).all():
        raise DeformError("displacements contain NaN or infinite values")
    return D


def check_options(name, options, known):
    """Raise DeformError for an option name the deformer `name` does not take."""
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise DeformError(f"{name}: unknown option {unknown[0]!r}; known: {', '.join(known)}")


def check_choice(name, option, value, choices):
    if value not in choices:
        raise DeformError(f"{name}: {option} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def check_positive(name, option, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise DeformError(f"{name}: {option} must be a positive number, got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise DeformError(f"{name}: {option} must be a positive number, got {value!r}")
    return v
