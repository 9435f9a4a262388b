"""Mesh units: the RBF width and the region overlap are in millimetres, meshes are not.

`unit` is the number of millimetres per mesh unit (1 for a mesh in mm, 10 for cm, 1000 for m).
When it is not given it is guessed from the face's size:

    s = the largest side of the mesh's bounding box, in mesh units
    unit = the one of 1 (mm), 10 (cm), 1000 (m) that brings s closest to 200 mm
           (on a log scale): s >= 63.2 -> mm, 2 <= s < 63.2 -> cm, s < 2 -> m

A human face (or head) is 150 to 350 mm across, so this is right for faces in those units; pass
`unit=` for anything else (a face smaller than 63 mm in mm, inches: unit=25.4).
"""

from __future__ import annotations

import numpy as np

__all__ = ["guess_unit", "resolve_unit", "UNITS"]

UNITS = {"mm": 1.0, "cm": 10.0, "m": 1000.0}
FACE_SIZE_MM = 200.0


def guess_unit(V):
    """Millimetres per mesh unit guessed from the face's size (see the module docstring).

    V : (n, 3) float vertex positions.
    """
    s = float(np.ptp(np.asarray(V, np.float64), axis=0).max())
    if not np.isfinite(s) or s <= 0:
        from ._checks import DeformError

        raise DeformError("cannot guess the mesh unit: the mesh has no extent; pass unit=")
    return min(UNITS.values(), key=lambda u: abs(np.log10(s * u / FACE_SIZE_MM)))


def resolve_unit(name, V, unit):
    """`unit` checked (a positive number or 'mm'/'cm'/'m'), or guessed when None."""
    if unit is None:
        return guess_unit(V)
    if isinstance(unit, str):
        if unit not in UNITS:
            from ._checks import DeformError

            raise DeformError(f"{name}: unit must be mm per mesh unit or one of 'mm', 'cm', 'm', got {unit!r}")
        return UNITS[unit]
    from ._checks import check_positive

    return check_positive(name, "unit", unit)
