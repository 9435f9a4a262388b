"""`o3dface evaluate quality`: the command."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .cases import cross_target_cases, recording_cases, sample_correspondences, true_target_cases
from .metrics import METRICS, REGION_NAMES, TargetGeometry
from .plots import plot_bars, plot_heatmaps
from .run import BASELINES, METHODS, SOURCES, evaluate, format_table, summarize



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
    from ...cli import UserError
    from ...export import write_csv
    from ...sample import EXPRESSIONS, TARGET_NAMES, load_target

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
        from ...deform import DEFORMERS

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

