"""What the surface-aware options (`falloff`, `mouth`, `control_names`) resolve to, shared by
the backends: the mouth cut, the triangles left after it, and the fall-off distances."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .falloff import affine_precise, control_hull, falloff_distances, fade_weights, resolve_falloff
from .mouth import resolve_mouth

__all__ = ["Surface", "resolve_surface", "SURFACE_OPTIONS"]

SURFACE_OPTIONS = ("falloff", "mouth", "control_names")


@dataclass
class Surface:
    """mouth : Mouth or None.  F_cut : (m', 3) int64 triangles without the mouth-bridging ones.
    falloff : fade end in controls' spreads, or None.  dist : (n,) surface distance from the
    controls' region (0 inside it; None without fall-off).  d1 : fade end, mesh units.
    hull : (n,) bool, the controls' region (None without fall-off)."""

    mouth: object
    F_cut: np.ndarray
    n_cut: int
    falloff: float | None
    dist: np.ndarray | None
    d1: float | None

    def fade(self):
        """(n,) float64 fade weights (1 inside the controls' region, 0 far), or None without fall-off."""
        return None if self.falloff is None else fade_weights(self.dist, self.d1)

    def finish(self, R, V, controls):
        """R (n, k) float64 made affine-exact inside the controls' region and faded outside it
        (falloff.affine_precise); unchanged without fall-off. Modifies R in place."""
        fade = self.fade()
        return R if fade is None else affine_precise(R, V, self.F_cut, controls, fade)

    given: object = None
    hull: np.ndarray | None = None

    def options(self):
        """The resolved options as a deformer records them ('auto' as given, else the factor)."""
        f = "none" if self.falloff is None else ("auto" if self.given == "auto" else self.falloff)
        return {"falloff": f, "mouth": "none" if self.mouth is None else self.mouth_given}

    mouth_given: object = "auto"

    def info(self):
        return {"mouth_cut_triangles": self.n_cut, "falloff_end": self.d1,
                "hull_vertices": None if self.hull is None else int(self.hull.sum())}


def resolve_surface(name, V, F, controls, options, default_falloff="none", default_mouth="none"):
    """Surface for a deformer's options (pops nothing: reads falloff, mouth, control_names)."""
    F = np.asarray(F, np.int64)
    mouth = resolve_mouth(name, V, F, controls, options.get("mouth", default_mouth), options.get("control_names"))
    if mouth is None:
        F_cut, n_cut = F, 0
    else:
        cut = mouth.cut_triangles(F)
        F_cut, n_cut = F[~cut], int(cut.sum())
    given = options.get("falloff", default_falloff)
    falloff = resolve_falloff(name, given)
    dist = d1 = hull = None
    if falloff is not None:
        hull = control_hull(V, F_cut, controls)
        dist, d1 = falloff_distances(V, F_cut, controls, falloff, hull)
    m = options.get("mouth", default_mouth)
    return Surface(mouth, F_cut, n_cut, falloff, dist, d1, given=given,
                   mouth_given=m if isinstance(m, str) else "given", hull=hull)
