"""Per-frame metrics of a deformed mesh against the truth, and the two baselines."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MOVING_MM = 1.0     # err_moving: vertices whose true displacement exceeds this
REGION_NAMES = ("top", "middle", "bottom")
METRICS = ("err_mean", "err_moving", "err_p95", "err_max", "normal_deg_mean", "normal_deg_p95", "detail_mean",
           "seam_mean", "seam_p95", "turned", "back_pct", "lip_open_mm", "lip_follow_pct")


class NearestControl:
    """Baseline deformer: each vertex moves with its nearest control point (rest distance).

    V : (n, 3) float64 rest.  controls : (k,) int vertex ids.  __call__((k, 3)) -> (n, 3).
    """

    name = "nearest"

    def __init__(self, V, F, controls):
        from scipy.spatial import cKDTree

        self.rest = np.asarray(V, np.float64)
        self.controls = np.asarray(controls, np.int64)
        self.owner = cKDTree(self.rest[self.controls]).query(self.rest)[1]

    def __call__(self, displacements):
        return self.rest + np.asarray(displacements, np.float64)[self.owner]


class RestPose:
    """The zero line: the rest mesh, whatever the controls do."""

    name = "rest"

    def __init__(self, V, F, controls):
        self.rest = np.asarray(V, np.float64)

    def __call__(self, displacements):
        return self.rest.copy()


def vertex_normals(V, F):
    """(n, 3) float64 unit area-weighted vertex normals of (V (n,3), F (m,3))."""
    from ...mesh import vertex_normals as vn

    return vn(V, F, zero=(0.0, 0.0, 1.0))


def normal_angles(V, W, F):
    """(n,) float64 degrees between the vertex normals of V and W (same F)."""
    c = np.einsum("ij,ij->i", vertex_normals(V, F), vertex_normals(W, F))
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def umbrella_laplacian(n, F):
    """(n, n) scipy.sparse: L V = v_i - mean of its edge neighbours (uniform weights).

    The deformer's own uniform Laplacian (o3dface.deform.laplacian, eq. 5): rows of vertices in
    no triangle are 0, and a degenerate triangle's repeated corner is no neighbour of itself.
    """
    from ...deform.laplacian import laplacian_matrix

    return laplacian_matrix(np.zeros((n, 3)), F, "uniform")  # uniform weights ignore positions


def region_edges(F, regions):
    """(e, 2) int64 edges whose two ends carry different region labels (the seams)."""
    from ...mesh.graph import unique_edges

    r = np.asarray(regions)
    E = unique_edges(F, len(r))
    return E[r[E[:, 0]] != r[E[:, 1]]]


@dataclass
class TargetGeometry:
    """What the metrics need of one target, computed once."""

    name: str
    V: np.ndarray
    F: np.ndarray
    regions: np.ndarray
    controls: np.ndarray
    L: object = field(repr=False)
    seams: np.ndarray = field(repr=False)
    figures: object = field(default=None, repr=False)
    control_names: list | None = field(default=None, repr=False)

    @classmethod
    def build(cls, name, V, F, regions, controls, control_names=None):
        """control_names : k names (default: the mpeg4-38 order) for the mouth / back figures."""
        from .figures import FigureSets

        V = np.asarray(V, np.float64)
        F = np.asarray(F, np.int64)
        return cls(name, V, F, np.asarray(regions, np.int64), np.asarray(controls, np.int64),
                   umbrella_laplacian(len(V), F), region_edges(F, regions),
                   FigureSets.build(V, F, controls, control_names), control_names)


def _stats(x, prefix):
    if x.size == 0:
        return {f"{prefix}_mean": np.nan, f"{prefix}_p95": np.nan, f"{prefix}_max": np.nan}
    return {f"{prefix}_mean": float(x.mean()), f"{prefix}_p95": float(np.percentile(x, 95)),
            f"{prefix}_max": float(x.max())}


def frame_metrics(geo, V_pred, V_true):
    """Metric dicts for one frame: {'all': {...}, 'top': {...}, 'middle': ..., 'bottom': ...}.

    V_pred, V_true : (n, 3) float64.  See the module docstring for the metric names.
    """
    err = np.linalg.norm(V_pred - V_true, axis=1)
    ang = normal_angles(V_pred, V_true, geo.F)
    det = np.linalg.norm(geo.L @ V_pred - geo.L @ V_true, axis=1)
    d_err = (V_pred - geo.V) - (V_true - geo.V)
    moving = np.linalg.norm(V_true - geo.V, axis=1) > MOVING_MM
    E = geo.seams
    jump = np.linalg.norm(d_err[E[:, 0]] - d_err[E[:, 1]], axis=1) if len(E) else np.zeros(0)
    out = {}
    for rname, mask in [("all", np.ones(len(err), bool))] + [
            (REGION_NAMES[r], geo.regions == r) for r in range(len(REGION_NAMES))]:
        m = _stats(err[mask], "err")
        mv = mask & moving
        m["err_moving"] = float(err[mv].mean()) if mv.any() else np.nan
        a = _stats(ang[mask], "normal_deg")
        m.update({"normal_deg_mean": a["normal_deg_mean"], "normal_deg_p95": a["normal_deg_p95"],
                  "detail_mean": float(det[mask].mean()) if mask.any() else np.nan})
        # a seam edge belongs to a region when either end lies in it
        sel = mask[E[:, 0]] | mask[E[:, 1]]
        s = _stats(jump[sel], "seam")
        m.update({"seam_mean": s["seam_mean"], "seam_p95": s["seam_p95"]})
        out[rname] = m
    from .figures import FIGURES, frame_figures

    figs = frame_figures(geo.figures, geo.V, V_pred, V_true) if geo.figures is not None else {}
    for rname, m in out.items():   # whole-mesh figures: on the 'all' row only
        m.update({f: (figs.get(f, np.nan) if rname == "all" else np.nan) for f in FIGURES})
    return out, err

