"""`o3dface evaluate quality`: retargeting error of every method against ground truth.

Ground truth comes from ICT-FaceKit: every sample target carries the 53 ARKit expression
deltas at its vertices, so the same expression weights give the true target shape
(`o3dface.sample.load_target(name).expression(expr)`). Control sources, each a row set:

  true-target   the target's own true control displacements: isolates the deformation.
  cross-target  the other sample target performs (target-b for target-a and the reverse): its
                true control displacements retargeted by the similarity s * R of the control
                points (o3dface.retarget.Retargeter): retargeting + deformation, no recording.
  cross-target-raw  (on request) the same displacements applied as they are, without s * R.
  true-source   with --recording: the recording performer's true control displacements (the
                surface points under the control landmarks of frame 0, o3dface.sample.recording),
                retargeted; frames that hold an expression at full strength.
  tracked       with --recording: the same frames tracked by o3dface.tracking (the whole chain).

Methods: every deformer variant worth a row (METHODS), any other registered deformer with
its defaults, the `nearest` baseline (every vertex moves with its nearest control point)
that every method must beat, and `rest` (no deformation), the zero line.

Metrics, per frame (expression), per target, per region (top / middle / bottom / all):
  err_mean, err_p95, err_max   |deformed - true| per vertex, mm
  err_moving                   mean of it over the vertices that truly move > 1 mm
  normal_deg_mean / _p95       angle between deformed and true area-weighted vertex normals
  detail_mean                  |L V_deformed - L V_true| of the uniform (umbrella) Laplacian
                               coordinates, mm: the differential "detail" the paper says the
                               Laplacian keeps better than RBF
  seam_mean / seam_p95         across edges whose ends lie in different regions: the jump of
                               the displacement error, |(d_i - d_j) - (d*_i - d*_j)|, mm
Outputs: a printed table (medians over frames), quality.csv (every row), summary.csv,
heat maps of per-vertex error (heatmap-<target>-<source>.png: methods x expressions) and a
bar plot (bars-<target>.png: one panel per method).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["METHODS", "Case", "NearestControl", "RestPose", "vertex_normals", "normal_angles",
           "umbrella_laplacian", "region_edges", "frame_metrics", "true_target_cases",
           "cross_target_cases", "recording_cases", "track_recording", "evaluate", "summarize", "main"]

# (row label, deformer name, options)
METHODS = (
    ("rbf", "rbf", {}),
    ("rbf+affine", "rbf", {"affine": True}),
    ("rbf-regions none (paper)", "rbf-regions", {"blend": "none"}),
    ("rbf-regions smooth", "rbf-regions", {"blend": "smooth"}),
    ("laplacian uniform", "laplacian", {"weights": "uniform"}),
    ("laplacian convex", "laplacian", {"weights": "convex"}),
    ("laplacian cotan", "laplacian", {"weights": "cotan"}),
    ("laplacian convex anchored", "laplacian", {"weights": "convex", "anchors": "boundary"}),
    ("laplacian cotan anchored", "laplacian", {"weights": "cotan", "anchors": "boundary"}),
)
BASELINES = ("nearest", "rest")
MOVING_MM = 1.0     # err_moving: vertices whose true displacement exceeds this
SOURCES = ("true-target", "cross-target", "cross-target-raw", "true-source", "tracked")
REGION_NAMES = ("top", "middle", "bottom")
METRICS = ("err_mean", "err_moving", "err_p95", "err_max", "normal_deg_mean", "normal_deg_p95", "detail_mean",
           "seam_mean", "seam_p95")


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
    from ..mesh import vertex_normals as vn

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
    from ..deform.laplacian import laplacian_matrix

    return laplacian_matrix(np.zeros((n, 3)), F, "uniform")  # uniform weights ignore positions


def region_edges(F, regions):
    """(e, 2) int64 edges whose two ends carry different region labels (the seams)."""
    from ..deform._graph import unique_edges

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

    @classmethod
    def build(cls, name, V, F, regions, controls):
        V = np.asarray(V, np.float64)
        F = np.asarray(F, np.int64)
        return cls(name, V, F, np.asarray(regions, np.int64), np.asarray(controls, np.int64),
                   umbrella_laplacian(len(V), F), region_edges(F, regions))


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
    return out, err


@dataclass
class Case:
    """Frames to evaluate on one target from one control source.

    labels : (T,) str expression of each frame.  V_true : (T, n, 3) float64 truth.
    displacements : (T, k, 3) float64 target control displacements (already retargeted).
    frames : (T,) int frame numbers in the recording (None: 0..T-1).
    """

    target: str
    source: str
    labels: list
    V_true: np.ndarray
    displacements: np.ndarray
    note: str = ""
    frames: list | None = None

    def __post_init__(self):
        if self.frames is None:
            self.frames = list(range(len(self.labels)))


def sample_correspondences(name, V, F):
    from ..correspondence import load_correspondences

    from ..sample import correspondences_path

    return load_correspondences(Path(str(correspondences_path(name))), target=(V, F))


def _expressions(expressions):
    from ..sample import EXPRESSIONS

    return list(EXPRESSIONS) if not expressions else list(expressions)


def true_target_cases(target, controls, expressions=None, amount=1.0):
    """Case from the target's own true control displacements (isolates the deformation)."""
    exprs = _expressions(expressions)
    Vt = np.stack([target.expression(e, amount) for e in exprs])
    return Case(target.name, "true-target", exprs, Vt, Vt[:, controls] - target.V[controls])


def cross_target_cases(target, controls, performer, performer_controls, expressions=None, amount=1.0,
                       adjust=True):
    """Case from another identity's true control displacements, retargeted by s * R
    (adjust=False: applied as they are, source 'cross-target-raw', to show what s * R buys)."""
    from ..retarget import Retargeter

    exprs = _expressions(expressions)
    rt = Retargeter(performer.V[performer_controls], target.V[controls], scale=adjust, rotate=adjust)
    src = np.stack([performer.expression(e, amount)[performer_controls] - performer.V[performer_controls]
                    for e in exprs])
    Vt = np.stack([target.expression(e, amount) for e in exprs])
    return Case(target.name, "cross-target" if adjust else "cross-target-raw", exprs, Vt, rt(src),
                note=f"performer {performer.name} (the other sample target), s = {rt.scale:.3f}"
                     + ("" if adjust else ", not applied"))


def build_methods(geo, methods=None):
    """[(label, deformer)] for the METHODS rows (+ other registered deformers) and baselines.

    A variant whose deformer is not registered (or fails to build) is reported and skipped.
    """
    from ..deform import DEFORMERS, make_deformer

    rows, failed = [], []
    specs = list(METHODS) + [(n, n, {}) for n in DEFORMERS if n not in {m[1] for m in METHODS}]
    for label, name, opts in specs:
        if methods and label not in methods and name not in methods:
            continue
        if name not in DEFORMERS:
            failed.append((label, f"deformer {name!r} is not registered"))
            continue
        kw = dict(opts)
        if name == "rbf-regions":
            kw.setdefault("regions", geo.regions)
        try:
            rows.append((label, make_deformer(name, geo.V, geo.F, geo.controls, **kw)))
        except (TypeError, ValueError) as exc:
            failed.append((label, f"{type(exc).__name__}: {exc}"))
    # the baselines are always there: every method is read against them
    rows += [("nearest", NearestControl(geo.V, geo.F, geo.controls)), ("rest", RestPose(geo.V, geo.F, geo.controls))]
    return rows, failed


def evaluate(cases, geos, methods=None, progress=None):
    """Run every method on every case. Returns (rows, errors, failed).

    rows : list of dict (target, source, method, label, region, metrics..., build_ms).
    errors : {(target, source, method): (T, n) float64 per-vertex error}.
    """
    rows, errors, failed = [], {}, []
    built = {}
    for case in cases:
        geo = geos[case.target]
        if case.target not in built:
            t0 = time.perf_counter()
            built[case.target], f = build_methods(geo, methods)
            failed += [(case.target,) + x for x in f]
            if progress:
                progress(f"{case.target}: {len(built[case.target])} methods built in "
                         f"{time.perf_counter() - t0:.1f} s")
        for label, deformer in built[case.target]:
            errs = []
            for i, (lab, disp) in enumerate(zip(case.labels, case.displacements)):
                V_pred = deformer(disp)
                per_region, err = frame_metrics(geo, V_pred, case.V_true[i])
                errs.append(err)
                for rname, m in per_region.items():
                    rows.append({"target": case.target, "source": case.source, "method": label,
                                 "expression": lab, "frame": int(case.frames[i]), "region": rname, **m})
            errors[(case.target, case.source, label)] = np.stack(errs)
    return rows, errors, failed


def summarize(rows, region="all"):
    """Median over frames (and targets) of each metric, per (method, source): list of dicts."""
    keys = []
    for r in rows:
        k = (r["method"], r["source"])
        if r["region"] == region and k not in keys:
            keys.append(k)
    out = []
    for method, source in keys:
        sel = [r for r in rows if r["method"] == method and r["source"] == source and r["region"] == region]
        s = {"method": method, "source": source, "frames": len(sel)}
        for m in METRICS:
            vals = np.array([r[m] for r in sel], np.float64)
            s[m] = float(np.nanmedian(vals)) if np.isfinite(vals).any() else np.nan
        out.append(s)
    return out


def format_table(summary):
    """Fixed-width text table of `summarize` rows."""
    method_w = max([6] + [len(r["method"]) for r in summary])
    cols = [("method", method_w), ("source", 16), ("frames", 6)] + [(m, max(8, len(m))) for m in METRICS]
    head = " ".join(f"{c:>{w}}" if c not in ("method", "source") else f"{c:<{w}}" for c, w in cols)
    lines = [head, "-" * len(head)]
    for r in summary:
        cells = []
        for c, w in cols:
            v = r[c]
            cells.append(f"{v:<{w}}" if c in ("method", "source") else
                         f"{v:>{w}d}" if isinstance(v, int) else f"{v:>{w}.3f}")
        lines.append(" ".join(cells))
    return "\n".join(lines)


# ---------------------------------------------------------------------------------- plots

def _shade(V, F):
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-20)
    light = np.array([0.3, 0.4, 1.0]) / np.linalg.norm([0.3, 0.4, 1.0])
    return 0.35 + 0.65 * np.clip(fn @ light, 0, 1)


def draw_heat(ax, V, F, values, norm, cmap):
    """Frontal (x, y) view of (V, F) coloured by per-vertex `values`, Lambert-shaded."""
    from matplotlib.collections import PolyCollection

    F = np.asarray(F, np.int64)
    order = np.argsort(V[F].mean(axis=1)[:, 2])      # far first: painter's algorithm
    Fo = F[order]
    face_val = np.asarray(values)[Fo].mean(axis=1)
    rgba = cmap(norm(face_val))
    rgba[:, :3] *= _shade(V, Fo)[:, None]
    ax.add_collection(PolyCollection(V[Fo][:, :, :2], facecolors=rgba, edgecolors="none", antialiased=False))
    ax.set_xlim(V[:, 0].min(), V[:, 0].max())
    ax.set_ylim(V[:, 1].min(), V[:, 1].max())
    ax.set_aspect("equal")
    ax.axis("off")


def save_figure(fig, path, dpi=100):
    from .. import atomic

    with atomic.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")


def plot_heatmaps(path, geo, case, errors, methods, vmax=None):
    """PNG: rows = methods, columns = frames; target coloured by per-vertex error (mm)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize

    E = {m: errors[(case.target, case.source, m)] for m in methods}
    labels = list(dict.fromkeys(case.labels))
    pick = []
    for lab in labels:
        hits = [i for i, x in enumerate(case.labels) if x == lab]
        pick.append(hits[len(hits) // 2])
    vmax = vmax or float(np.percentile(np.concatenate([e.ravel() for e in E.values()]), 99))
    norm, cmap = Normalize(0, max(vmax, 1e-6)), plt.get_cmap("inferno")
    nr, nc = len(methods), len(pick)
    fig, axes = plt.subplots(nr, nc, figsize=(1.45 * nc + 0.9, 1.75 * nr + 0.6), squeeze=False)
    for i, m in enumerate(methods):
        for j, k in enumerate(pick):
            ax = axes[i, j]
            draw_heat(ax, case.V_true[k], geo.F, E[m][k], norm, cmap)
            ax.set_title(f"{case.labels[k]}  {E[m][k].mean():.2f}", fontsize=7)
        axes[i, 0].text(-0.08, 0.5, m, transform=axes[i, 0].transAxes, rotation=90, ha="right",
                        va="center", fontsize=7)
    fig.suptitle(f"{case.target}, {case.source}: per-vertex error (mm) on the true shape; title = mean",
                 fontsize=9, y=0.995)
    fig.subplots_adjust(left=0.06, right=0.9, top=1 - 0.45 / fig.get_figheight(), bottom=0.01, wspace=0.02, hspace=0.18)
    cax = fig.add_axes([0.92, 0.2, 0.015, 0.6])
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), cax=cax, label="mm")
    save_figure(fig, path)
    plt.close(fig)


def plot_bars(path, rows, target, methods, sources):
    """PNG: one panel per method; mean error per frame (expression), one bar per source."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sel = [r for r in rows if r["target"] == target and r["region"] == "all"]
    frames = list(dict.fromkeys(r["expression"] for r in sel))
    ymax = max([r["err_mean"] for r in sel if r["method"] in methods] + [1e-6]) * 1.1
    nc = 3
    nr = -(-len(methods) // nc)
    fig, axes = plt.subplots(nr, nc, figsize=(4.2 * nc, 2.6 * nr), squeeze=False, sharey=True)
    width = 0.8 / max(1, len(sources))
    x = np.arange(len(frames))
    for ax, m in zip(axes.ravel(), methods):
        for k, s in enumerate(sources):
            val = {}
            for r in sel:
                if r["method"] == m and r["source"] == s:
                    val.setdefault(r["expression"], []).append(r["err_mean"])
            ax.bar(x + (k - (len(sources) - 1) / 2) * width, [np.mean(val[f]) if f in val else np.nan for f in frames],
                   width, label=s)
        base = [r["err_mean"] for r in sel if r["method"] == "nearest" and r["source"] == sources[0]]
        if base and m not in BASELINES:
            ax.axhline(np.median(base), color="k", ls="--", lw=0.8, label=f"nearest ({sources[0]}), median")
        ax.set_title(m, fontsize=9)
        ax.set_xticks(x, frames, rotation=30, fontsize=7)
        ax.set_ylim(0, ymax)
        ax.set_ylabel("mean error (mm)", fontsize=8)
    for ax in axes.ravel()[len(methods):]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{target}: mean per-vertex error per expression", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


# ---------------------------------------------------------------------------------- command

def _parser():
    ap = argparse.ArgumentParser(prog="o3dface evaluate quality", description=__doc__.splitlines()[0])
    ap.add_argument("--targets", nargs="+", default=["target-a", "target-b"], metavar="NAME",
                    help="sample targets (with ground truth): target-a, target-b")
    ap.add_argument("--sources", nargs="+", choices=SOURCES,
                    help="control sources (default: true-target cross-target, and true-source tracked "
                         "with --recording)")
    ap.add_argument("--recording", help="a sample recording with ground truth (for 'tracked'); "
                                        "'sample' = the embedded one (made on first use)")
    ap.add_argument("--methods", nargs="+", metavar="LABEL", help="only these rows (labels or deformer names)")
    ap.add_argument("--expressions", nargs="+", metavar="EXPR", help="default: the six of the paper")
    ap.add_argument("--amount", type=float, default=1.0, help="expression strength (default 1)")
    ap.add_argument("--out", default="out/quality", help="folder for CSV and PNG (default out/quality)")
    ap.add_argument("--no-plots", action="store_true", help="CSV and table only")
    return ap


def main(argv=None):
    from ..cli import UserError
    from ..export import write_csv
    from ..sample import EXPRESSIONS, TARGET_NAMES, load_target

    args = _parser().parse_args(argv)
    for t in args.targets:
        if t not in TARGET_NAMES:
            raise UserError(f"unknown sample target {t!r}; known: {', '.join(TARGET_NAMES)} "
                            "(the evaluation needs a target with ground truth)")
    for e in args.expressions or []:
        if e not in EXPRESSIONS:
            raise UserError(f"unknown expression {e!r}; known: {', '.join(EXPRESSIONS)}")
    if args.sources is None:
        args.sources = ["true-target", "cross-target"] + (["true-source", "tracked"] if args.recording else [])
    need = [s for s in args.sources if s in ("true-source", "tracked")]
    if need and not args.recording:
        raise UserError(f"source {need[0]!r} needs --recording (a recording with ground truth, or 'sample')")
    if args.methods:
        from ..deform import DEFORMERS

        known = {m[0] for m in METHODS} | {m[1] for m in METHODS} | set(BASELINES) | set(DEFORMERS)
        bad = [m for m in args.methods if m not in known]
        if bad:
            raise UserError(f"unknown method {bad[0]!r}; known: {', '.join(sorted(known))}")
    out = Path(args.out)
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731

    targets = {n: load_target(n) for n in args.targets}
    all_targets = {n: load_target(n) for n in TARGET_NAMES}
    ctrl = {n: sample_correspondences(n, t.V, t.F).target_vertices for n, t in all_targets.items()}
    geos = {n: TargetGeometry.build(n, t.V, t.F, t.regions, ctrl[n]) for n, t in targets.items()}
    cases = []
    for n, t in targets.items():
        if "true-target" in args.sources:
            cases.append(true_target_cases(t, ctrl[n], args.expressions, args.amount))
        perf = next(all_targets[m] for m in TARGET_NAMES if m != n)
        for src in ("cross-target", "cross-target-raw"):
            if src in args.sources:
                cases.append(cross_target_cases(t, ctrl[n], perf, ctrl[perf.name], args.expressions, args.amount,
                                                adjust=src == "cross-target"))
    if args.recording and ({"true-source", "tracked"} & set(args.sources)):
        cases += recording_cases(args.recording, targets, ctrl, args.sources, log)
    if not cases:
        raise UserError("nothing to evaluate: no frames from the sources " + ", ".join(args.sources))
    t0 = time.perf_counter()
    rows, errors, failed = evaluate(cases, geos, args.methods, log)
    for f in failed:
        log(f"{f[0]}: {f[1]} skipped: {f[2]}")
    summary = summarize(rows)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    sources = list(dict.fromkeys(r["source"] for r in rows))
    cols = ["target", "source", "method", "expression", "frame", "region"] + list(METRICS)
    write_csv(out / "quality.csv", rows, cols)
    by_region = [{"region": reg, **r} for reg in ("all",) + REGION_NAMES for r in summarize(rows, reg)]
    write_csv(out / "summary.csv", by_region, ["method", "source", "region", "frames"] + list(METRICS))
    print(f"# o3dface evaluate quality {' '.join(argv if argv is not None else sys.argv[1:])}")
    print(f"# targets {', '.join(targets)}; medians over frames x targets (column 'frames'); mm and degrees")
    for c in cases:
        if c.note:
            print(f"# {c.target} {c.source}: {c.note}")
    print(format_table(summary))
    written = [out / "quality.csv", out / "summary.csv"]
    if not args.no_plots:
        for case in cases:
            p = out / f"heatmap-{case.target}-{case.source}.png"
            plot_heatmaps(p, geos[case.target], case, errors, methods)
            written.append(p)
        for n in targets:
            p = out / f"bars-{n}.png"
            plot_bars(p, rows, n, methods, sources)
            written.append(p)
    log(f"evaluated {len(methods)} methods x {len(cases)} cases in {time.perf_counter() - t0:.1f} s; "
        f"wrote {', '.join(str(w) for w in written)}")
    return 0


def _truth_from_weights(target, names, weights):
    """(T, n, 3) true target shapes for (T, b) ARKit weights named `names`."""
    col = {n: i for i, n in enumerate(target.names)}
    W = np.zeros((len(weights), len(target.names)))
    for j, n in enumerate(names):
        if n in col:
            W[:, col[n]] = weights[:, j]
    return target.V + np.tensordot(W, target.deltas.astype(np.float64), axes=1)


def _hold_frames(rec):
    """Indices of the frames that hold an expression at full strength, and their labels."""
    idx = np.flatnonzero((rec.amount >= 0.999) & (rec.expression != "neutral"))
    return idx, [str(e) for e in rec.expression[idx]]


def track_recording(rec, log=None):
    """FaceTracker over a recording: (head (T, 468, 3) NaN where lost, neutral (468, 3), ok (T,))."""
    from ..tracking import FaceTracker

    tr = FaceTracker(filter=True)
    heads, ok = [], []
    with rec.source() as src:
        for frame in src:
            r = tr.process(frame)
            ok.append(bool(r.ok))
            heads.append(r.head if r.ok else np.full((468, 3), np.nan))
            if log and (frame.index + 1) % 50 == 0:
                log(f"  tracked {frame.index + 1}/{len(rec)} frames")
    heads = np.stack(heads)
    ok = np.array(ok, bool)
    if tr.neutral is not None:
        neutral = tr.neutral
    else:
        neutral = np.median(heads[ok], axis=0) if ok.any() else np.full((468, 3), np.nan)
    return heads, neutral, ok


def recording_cases(recording, targets, ctrl, sources, log=None):
    """Cases from a recording with ground truth (o3dface.sample.recording layout) on the
    frames that hold an expression at full strength:
      'true-source': the performer's true control displacements (true_control_displacements:
                     surface points under the control landmarks of frame 0), retargeted;
      'tracked':     o3dface.tracking.FaceTracker on the frames, retargeted (the whole chain).
    A frame the tracker lost is left out of 'tracked' (and counted in the note); when it lost
    every one of them, 'tracked' is skipped with a message to `log`."""
    from ..cli import UserError
    from ..controls import source_vertices
    from ..retarget import Retargeter
    from ..sample import recording as srec

    try:
        rec = srec.load_recording(None if recording == "sample" else recording)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    idx, labels = _hold_frames(rec)
    if not len(idx):
        raise UserError(f"{rec.path}: no frame holds an expression at full strength")
    src_ids = source_vertices()
    cases = []
    if "true-source" in sources:
        import cv2

        from ..tracking import FaceTracker

        colors = sorted((rec.path / "color").iterdir()) if (rec.path / "color").is_dir() else []
        if not colors:
            raise UserError(f"{rec.path}: no colour frames in color/ (needed to anchor the true controls)")
        first = colors[0]
        bgr = cv2.imread(str(first))
        if bgr is None:
            raise UserError(f"{first}: frame 0's colour image cannot be read (needed to anchor the true controls)")
        lm = FaceTracker().detect(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
        if lm is None:
            raise UserError(f"{rec.path}: no face found in frame 0 (needed to anchor the true controls)")
        tri, bary = srec.anchor_points(rec, lm[src_ids, :2], 0)
        P = srec.true_surface_points(rec, tri, bary)          # (T, 38, 3) performer head space
        for name, t in targets.items():
            rt = Retargeter(P[0], t.V[ctrl[name]])
            Vt = _truth_from_weights(t, rec.expression_names, rec.weights[idx])
            cases.append(Case(name, "true-source", labels, Vt, rt(P[idx] - P[0]),
                              note=f"recording performer truth, {len(idx)} frames, s = {rt.scale:.3f}",
                              frames=[int(i) for i in idx]))
    if "tracked" in sources:
        heads, neutral, ok = track_recording(rec, log)
        keep = idx[ok[idx]]
        D = heads[keep][:, src_ids] - neutral[src_ids]
        if not len(keep) and log:
            log(f"tracked: skipped, the tracker lost all {len(idx)} frames that hold an expression "
                f"({int(ok.sum())}/{len(ok)} frames tracked)")
        for name, t in (targets.items() if len(keep) else ()):
            rt = Retargeter(neutral[src_ids], t.V[ctrl[name]])
            Vt = _truth_from_weights(t, rec.expression_names, rec.weights[keep])
            cases.append(Case(name, "tracked", [str(e) for e in rec.expression[keep]], Vt, rt(D),
                              note=f"FaceTracker on {rec.path.name}: {int(ok.sum())}/{len(ok)} frames "
                                   f"tracked, {len(keep)}/{len(idx)} evaluated, s = {rt.scale:.3f}",
                              frames=[int(i) for i in keep]))
    return cases
