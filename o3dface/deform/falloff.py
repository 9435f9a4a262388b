"""Fall-off with no guessing: far from every control, vertices fade to rest.

The distance that matters is along the surface (the back of the head is near the face through
the skull, far along the skin), so it is measured by Dijkstra on the mesh's edge graph (one
multi-source pass; the graph path over-estimates the geodesic by a few per cent on a triangle
mesh, which a fade width does not notice), on the mouth-cut surface when there is a cut
(`o3dface.deform.mouth`). The scale is the face's own: the controls' spread

    s = sqrt(mean_k |x_k - mean(x)|^2)        (mesh units; ~45 mm on an adult face)

and the fade runs from full motion at d <= d0 = 0.25 d1 to rest at d >= d1 = `falloff` * s
(a C1 smoothstep), `falloff` = 1 by default ("auto"). So a full head, a bust and a tight mask
with the same controls fade alike, in any unit.
"""

from __future__ import annotations

import numpy as np

from ..mesh.graph import surface_distance   # re-exported: the fall-off's distance along the surface
from ._checks import DeformError

__all__ = ["control_spread", "surface_distance", "fade_weights", "resolve_falloff", "AUTO_FALLOFF",
           "INNER"]

AUTO_FALLOFF = 1.0   # d1 in units of the controls' spread (chosen by `o3dface evaluate quality`)
INNER = 0.25         # d0 = INNER * d1


def control_spread(V, controls):
    """RMS distance of the control vertices from their centroid (mesh units).

    V : (n, 3) float64.  controls : (k,) int.
    """
    C = np.asarray(V, np.float64)[np.asarray(controls)]
    return float(np.sqrt(((C - C.mean(axis=0)) ** 2).sum(axis=1).mean()))


def fade_weights(d, d1):
    """(n,) float64 in [0, 1]: 1 for d <= INNER d1, C1 smoothstep down to 0 at d >= d1."""
    d0 = INNER * d1
    t = np.clip((np.asarray(d, np.float64) - d0) / (d1 - d0), 0.0, 1.0)
    t = np.where(np.isfinite(d), t, 1.0)
    return 1.0 - t * t * (3.0 - 2.0 * t)


def resolve_falloff(name, value):
    """None (no fall-off) or the fade end d1 in units of the controls' spread."""
    if value is None or value == "none":
        return None
    if value == "auto":
        return AUTO_FALLOFF
    if isinstance(value, str) or isinstance(value, bool):
        raise DeformError(f"{name}: falloff must be 'auto', 'none' or a positive number "
                          f"(fade end in units of the controls' spread), got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not np.isfinite(v) or v <= 0:
        raise DeformError(f"{name}: falloff must be 'auto', 'none' or a positive number "
                          f"(fade end in units of the controls' spread), got {value!r}")
    return v


def falloff_distances(V, F, controls, falloff):
    """(d (n,) surface distance to the nearest control, d1) for a resolved `falloff` factor.

    Dijkstra stops at the fade end: d is exact up to d1 and inf beyond (where every fade
    weight is 0 anyway); a shortest path's prefixes are shorter than it, so the limit does not
    change any distance it keeps."""
    d1 = falloff * control_spread(V, controls)
    return surface_distance(V, F, controls, limit=d1 * (1.0 + 1e-9)), d1
