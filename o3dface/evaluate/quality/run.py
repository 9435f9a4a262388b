"""The methods evaluated, running them over cases, and the summary table."""

from __future__ import annotations

import time

import numpy as np

from .metrics import METRICS, NearestControl, RestPose, frame_metrics

# (row label, deformer name, options)
# every documented option worth a row; each beats the nearest-control baseline on every
# topology (tests/evaluate/test_quality.py checks the sample), or is in REFUSED
METHODS = (
    ("rbf (paper)", "rbf", {"falloff": "none"}),
    ("rbf", "rbf", {}),
    ("rbf sigma 30", "rbf", {"sigma": 30.0}),
    ("rbf sigma 30 mouth", "rbf", {"sigma": 30.0, "mouth": "auto"}),
    ("rbf+affine", "rbf", {"affine": True}),
    ("rbf thin-plate", "rbf", {"kernel": "thin-plate"}),
    ("rbf multiquadric 10", "rbf", {"kernel": "multiquadric", "sigma": 10.0}),
    ("rbf-regions none (paper)", "rbf-regions", {"blend": "none", "falloff": "none"}),
    ("rbf-regions smooth (no fall-off)", "rbf-regions", {"blend": "smooth", "falloff": "none"}),
    ("rbf-regions none", "rbf-regions", {"blend": "none"}),
    ("rbf-regions smooth", "rbf-regions", {"blend": "smooth"}),
    ("laplacian uniform", "laplacian", {"weights": "uniform"}),     # refused where the lips are joined
    ("laplacian uniform mouth", "laplacian", {"weights": "uniform", "mouth": "auto"}),
    ("laplacian convex", "laplacian", {"weights": "convex"}),
    ("laplacian cotan", "laplacian", {"weights": "cotan"}),
    ("laplacian convex mouth", "laplacian", {"weights": "convex", "mouth": "auto"}),
    ("laplacian convex hard", "laplacian", {"weights": "convex", "hard": True}),
    ("laplacian convex slivers (DEFAULT)", "laplacian", {"weights": "convex", "slivers": "hold"}),
)
# documented options that are refused with an error saying why (on the sample targets)
REFUSED = (
    ("rbf mouth", "rbf", {"mouth": "auto"}),
    ("rbf+affine (no fall-off)", "rbf", {"affine": True, "falloff": "none"}),
    ("rbf gaussian", "rbf", {"kernel": "gaussian"}),
    ("rbf multiquadric", "rbf", {"kernel": "multiquadric"}),
    ("rbf-regions +affine", "rbf-regions", {"affine": True}),
    ("laplacian convex (paper)", "laplacian", {"weights": "convex", "falloff": "none"}),
    ("laplacian convex anchored", "laplacian", {"weights": "convex", "anchors": "boundary", "falloff": "none"}),
)
BASELINES = ("nearest", "rest")
SOURCES = ("true-target", "cross-target", "cross-target-raw", "true-source", "tracked")


def build_methods(geo, methods=None):
    """[(label, deformer)] for the METHODS rows (+ other registered deformers) and baselines.

    A variant whose deformer is not registered (or fails to build) is reported and skipped.
    """
    from ...deform import DEFORMERS, make_deformer

    rows, failed = [], []
    specs = list(METHODS) + [(n, n, {}) for n in DEFORMERS if n not in {m[1] for m in METHODS}]
    for label, name, opts in specs:
        if methods and label not in methods and name not in methods:
            continue
        if name not in DEFORMERS:
            failed.append((label, f"deformer {name!r} is not registered"))
            continue
        kw = dict(opts)
        if geo.control_names is not None:
            kw.setdefault("control_names", geo.control_names)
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


WORST = ("turned", "back_pct")      # summarised by the worst frame, not the median


def _aggregate(sel, m):
    if m in WORST:
        vals = np.array([r[m] for r in sel], np.float64)
        return float(np.nanmax(vals)) if np.isfinite(vals).any() else np.nan
    if m == "lip_follow_pct":   # at each target's most open frame, median over targets
        per = {}
        for r in sel:
            if np.isfinite(r["lip_open_mm"]) and (r["target"] not in per or r["lip_open_mm"] > per[r["target"]]["lip_open_mm"]):
                per[r["target"]] = r
        vals = np.array([r[m] for r in per.values()], np.float64)
        return float(np.nanmedian(vals)) if np.isfinite(vals).any() else np.nan
    if m == "lip_open_mm":
        vals = np.array([r[m] for r in sel], np.float64)
        return float(np.nanmax(vals)) if np.isfinite(vals).any() else np.nan
    vals = np.array([r[m] for r in sel], np.float64)
    return float(np.nanmedian(vals)) if np.isfinite(vals).any() else np.nan


def summarize(rows, region="all"):
    """Per (method, source): the median over frames (and targets) of each metric; the worst
    frame for turned / back_pct, the most open frame for lip_follow_pct (figures.py)."""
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
            s[m] = _aggregate(sel, m)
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

