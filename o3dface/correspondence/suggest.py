"""Auto-suggest: fill the unpicked correspondences from a few picked pairs.

    c2 = suggest(c, source=(Vs, Fs), target=(Vt, Ft))  # fill the unpicked from >= 4 picked
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..mesh import mesh_identity, snap_to_vertices
from .files import CorrespondenceError

__all__ = ["suggest", "regions_needing_a_pick"]

REGION_WORDS = {"top": "top (eyes, brows)", "middle": "middle (nose, cheeks)", "bottom": "bottom (mouth, chin)"}


def regions_needing_a_pick(c):
    """Regions ('top', 'middle', 'bottom') whose points a suggestion from c's picks would have
    to extrapolate: top and bottom each need a pick; middle needs one unless both top and
    bottom have one (it is then interpolated). [] when the picks span the face."""
    have = {r for r, p in zip(c.regions, c.picked) if p}
    need = [r for r in ("top", "bottom") if r not in have]
    if "middle" not in have and need:
        need.insert(1 if "top" in need else 0, "middle")
    return need


def suggest(c, source, target, min_pairs=4, keep_picked=True):
    """Propose target vertices for the unpicked points from the picked ones.

    source, target : (V, F) meshes (the source in any pose/scale: e.g. the canonical or a
    neutral tracked mesh). Fits a similarity transform from the picked pairs, then warps the
    residuals with a thin-plate spline so the picked points land exactly (>= 4 pairs), and
    snaps each moved source point to the nearest vertex of the nearest target triangle.
    Returns a new Correspondences; picked points are kept unless keep_picked is False.
    Raises CorrespondenceError with fewer than min_pairs picks, or when the picks do not span
    the face (`regions_needing_a_pick`: the message names the regions that need a pick),
    instead of collapsing the unpicked regions onto the picked one.
    """
    from ..transform import apply, similarity_fit

    picked = np.flatnonzero(c.picked)
    if len(picked) < min_pairs:
        raise CorrespondenceError(f"auto-suggest needs at least {min_pairs} picked pairs, have {len(picked)}")
    need = regions_needing_a_pick(c)
    if need:
        counts = {}
        for i in picked:
            counts[c.regions[i]] = counts.get(c.regions[i], 0) + 1
        have = ", ".join(f"{n} in {r}" for r, n in counts.items())
        raise CorrespondenceError(f"auto-suggest needs picks spread over the face: pick at least one point in the "
                                  f"{' and '.join(REGION_WORDS[r] for r in need)} region{'s' if len(need) > 1 else ''} "
                                  f"too (picked: {have})")
    Vs = np.asarray(source[0], np.float64)
    Vt, Ft = np.asarray(target[0], np.float64), np.asarray(target[1], np.int64)
    A, B = Vs[c.source_vertices[picked]], Vt[c.target_vertices[picked]]
    s, R, t = similarity_fit(A, B)
    P = apply(s, R, t, Vs[c.source_vertices])
    residual = B - apply(s, R, t, A)
    if len(picked) >= 5:
        from scipy.interpolate import RBFInterpolator

        size = float(np.ptp(Vt, axis=0).max())
        warp = RBFInterpolator(apply(s, R, t, A) / size, residual / size, kernel="thin_plate_spline",
                               degree=1, smoothing=1e-6)
        P = P + warp(P / size) * size
    tv = snap_to_vertices(Vt, Ft, P)[0]
    if keep_picked:
        tv[picked] = c.target_vertices[picked]
    tv = _dedupe(tv, Vt, P, fixed=set(picked.tolist()) if keep_picked else set())
    return replace(c, target_vertices=tv, target_identity=mesh_identity(Vt, Ft))


def _dedupe(tv, V, P, fixed):
    """Give points that snapped to one vertex the next-nearest free vertex instead."""
    tv = tv.copy()
    used = {}
    order = sorted(range(len(tv)), key=lambda i: (i not in fixed, np.linalg.norm(V[tv[i]] - P[i])))
    for i in order:
        if tv[i] in used.values():
            dist = np.linalg.norm(V - P[i], axis=1)
            for v in np.argsort(dist):
                if int(v) not in used.values():
                    tv[i] = int(v)
                    break
        used[i] = int(tv[i])
    return tv
