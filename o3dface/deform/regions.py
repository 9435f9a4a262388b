"""`rbf-regions`: RBF per face region (top / middle / bottom), the paper's fix for opposite
motions cancelling, with a seam-free blend.

Each region r gets its own RBF from its own controls (a control takes its vertex's label),
evaluated over the whole mesh: R_r (n, k). Then

- blend='none' (the paper's hard split, kept as the reference): a vertex of region r moves by
  R_r only. Neighbouring vertices in different regions follow different fields: it tears.
- blend='smooth' (default): a partition of unity w_r (n,) (sum_r w_r = 1, smooth over the
  surface) blends the fields, R_blend = sum_r diag(w_r) R_r. w_r falls from 1 to 0 over
  `overlap` mm of surface (graph) distance outside region r (a C1 smoothstep), then all w are
  normalised. Across a region border the field changes gradually, so there is no seam. At
  controls near a border the blend is not exact, so the pseudo-displacements that make it
  exact are folded in: R = R_blend M^-1 with M = R_blend[controls] (k, k). R is still a
  linear combination of the blended fields (seam-free) and every control lands exactly.

Regions come from `regions=` ((n,) ints 0 top, 1 middle, 2 bottom) or, by default, from a
split by height along +y (the project's up axis) at the two heights that divide the controls
into thirds.
"""

from __future__ import annotations

import numpy as np

from ..mesh.graph import edge_graph
from ._checks import DeformError, check_choice, check_options, check_positive
from .base import LinearDeformer, _frozen_or_none, prepare
from .rbf import RBF_OPTIONS, check_amplification, rbf_response, resolve_rbf_options, surface_response

__all__ = ["RegionRBFDeformer", "default_regions", "blend_weights", "REGION_NAMES"]

REGION_NAMES = ("top", "middle", "bottom")
BLENDS = ("smooth", "none")
M_COND_LIMIT = 1e8


def default_regions(V, controls):
    """(n,) int64 labels 0 top / 1 middle / 2 bottom: split by height (+y) at the heights
    halfway between the controls ranked k/3 and k/3+1 (and 2k/3, 2k/3+1) from the top.

    V : (n, 3) float.   controls : (k,) int.
    """
    y = np.asarray(V, np.float64)[:, 1]
    hc = np.sort(y[np.asarray(controls)])[::-1]
    k = len(hc)
    a, b = k // 3, (2 * k) // 3
    t1 = 0.5 * (hc[a - 1] + hc[a])
    t2 = 0.5 * (hc[b - 1] + hc[b])
    return np.where(y > t1, 0, np.where(y > t2, 1, 2)).astype(np.int64)


def blend_weights(V, F, labels, overlap=25.0, unit=1.0):
    """(n, r) float64 partition of unity over the regions (rows sum to 1).

    V : (n, 3) float, mesh units.  F : (m, 3) int.  labels : (n,) int in [0, r).
    overlap : mm of surface distance over which a region's weight falls from 1 to 0 outside it.
    unit : mm per mesh unit.
    """
    from scipy.sparse.csgraph import dijkstra

    labels = np.asarray(labels)
    n_regions = int(labels.max()) + 1
    G = edge_graph(np.asarray(V, np.float64), np.asarray(F), unit)
    S = np.zeros((len(V), n_regions))
    for r in range(n_regions):
        src = np.flatnonzero(labels == r)
        if len(src) == 0:
            continue
        d = dijkstra(G, directed=False, indices=src, min_only=True, limit=overlap)
        t = np.clip(np.where(np.isfinite(d), d, np.inf) / overlap, 0.0, 1.0)
        S[:, r] = 1.0 - t * t * (3.0 - 2.0 * t)
        S[src, r] = 1.0
    return S / S.sum(axis=1, keepdims=True)


def check_regions(regions, n, name):
    lab = np.asarray(regions)
    if lab.shape != (n,):
        raise DeformError(f"{name}: regions must have shape ({n},), one label per vertex, got {lab.shape}")
    if lab.size and not np.issubdtype(lab.dtype, np.integer):
        raise DeformError(f"{name}: regions must be integer labels 0 top, 1 middle, 2 bottom")
    if lab.min() < 0 or lab.max() > 2:
        raise DeformError(f"{name}: regions must be 0 top, 1 middle or 2 bottom, got labels "
                          f"{int(lab.min())}..{int(lab.max())}")
    return lab.astype(np.int64)


class RegionRBFDeformer(LinearDeformer):
    """Per-region RBF (top / middle / bottom), seam-free by default.

    V : (n, 3) float rest vertices.  F : (m, 3) int triangles.  controls : (k,) int vertex ids.
    Options: regions ((n,) int labels 0 top / 1 middle / 2 bottom; default: split by height,
    see `default_regions`), blend ('smooth' default, seam-free; 'none' = the paper's hard
    split), overlap (mm, default 25: width of the smooth blend outside each region), and rbf's
    kernel, sigma, affine, unit, falloff, mouth, control_names (the blend's surface distances
    are measured on the mouth-cut surface too). Each region needs at least 1 control (4 off one plane with
    affine). Controls land exactly on their targets in both modes.
    """

    name = "rbf-regions"
    OPTIONS = ("regions", "blend", "overlap") + RBF_OPTIONS
    DEFAULTS = {"regions": None, "blend": "smooth", "overlap": 25.0, "kernel": "exp", "sigma": 64.0,
                "affine": None, "unit": None, "falloff": "auto", "mouth": "none", "control_names": None}
    CHOICES = {"blend": BLENDS, "kernel": ("exp",), "falloff": ("auto", "none"), "mouth": ("none", "auto")}

    def __init__(self, V, F, controls, **options):
        check_options(self.name, options, self.OPTIONS)
        V, F, controls = prepare(V, F, controls, self.name)
        regions = options.pop("regions", None)
        blend = check_choice(self.name, "blend", options.pop("blend", "smooth"), BLENDS)
        overlap = check_positive(self.name, "overlap", options.pop("overlap", 25.0))
        opts = resolve_rbf_options(self.name, V, **{k: v for k, v in options.items()
                                                     if k in ("kernel", "sigma", "affine", "unit")})
        surf, Xmm, mouth = surface_response(self.name, V, F, controls, opts, options)
        source = "given"
        if regions is None:
            labels, source = default_regions(V, controls), "height split"
        else:
            labels = check_regions(regions, len(V), self.name)
        clab = labels[controls]
        n, k = len(V), len(controls)
        fields = np.zeros((3, n, k))
        conds = {}
        for r, rname in enumerate(REGION_NAMES):
            cols = np.flatnonzero(clab == r)
            if not np.any(labels == r):
                continue
            if len(cols) == 0:
                raise DeformError(f"{self.name}: region '{rname}' has no controls")
            if opts["affine"] and len(cols) < 4:
                raise DeformError(f"{self.name}: region '{rname}' has {len(cols)} controls; "
                                  "affine=True needs at least 4")
            Rr, conds[rname] = rbf_response(Xmm, Xmm[controls[cols]], opts["kernel"], opts["sigma"],
                                            opts["affine"], f"{self.name} ({rname})", mouth=mouth,
                                            sides=None if mouth is None else (mouth.sides, mouth.sides[controls[cols]]))
            fields[r][:, cols] = Rr
        info = {"cond": conds, "regions_from": source, **surf.info()}
        if blend == "none":
            R = fields[labels, np.arange(n)]
        else:
            W = blend_weights(V, surf.F_cut, labels, overlap, opts["unit"])
            R = np.einsum("nr,rnk->nk", W, fields)
            M = R[controls]
            condM = float(np.linalg.cond(M))
            if not np.isfinite(condM) or condM > M_COND_LIMIT:
                raise DeformError(f"{self.name}: controls too close to region borders for blend='smooth' "
                                  f"(condition {condM:.3g}); use a smaller overlap")
            R = np.linalg.solve(M.T, R.T).T
            info["cond_blend"] = condM
        info["amplification"] = check_amplification(self.name, R, opts["kernel"], opts["sigma"], Xmm, Xmm[controls],
                                                    mouth is not None)
        if blend == "none":     # the paper's hard split, a reference: faded only (it claims no precision)
            fade = surf.fade()
            R = R if fade is None else R * fade[:, None]
        else:
            R = surf.finish(R, V, controls)
        self.labels = labels
        self.labels.setflags(write=False)
        super().__init__(V, F, controls, {"blend": blend, "overlap": overlap, **opts, **surf.options(),
                                          "regions": source}, R, info=info)
        self.region = _frozen_or_none(surf.hull if blend == "smooth" else None)
