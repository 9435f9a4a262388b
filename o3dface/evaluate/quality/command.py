"""`o3dface evaluate quality`: the command."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .cases import cross_target_cases, recording_cases, true_target_cases
from .metrics import METRICS, REGION_NAMES, TargetGeometry
from .topology import DENSE_K, TOPOLOGIES, dense_controls, dense_counterpart, load_topology
from .plots import plot_bars, plot_heatmaps
from .run import BASELINES, METHODS, SOURCES, evaluate, format_table, summarize



def _parser():
    ap = argparse.ArgumentParser(prog="o3dface evaluate quality", description=__doc__.splitlines()[0])
    ap.add_argument("--targets", nargs="+", default=["target-a", "target-b"], metavar="NAME",
                    help="sample targets (with ground truth): target-a, target-b")
    ap.add_argument("--topology", nargs="+", default=["face"], choices=TOPOLOGIES + ("all",),
                    help="face (the sample as shipped, default), mask (cropped tight), closed-mouth (lips "
                         "stitched shut), head (whole head), mediapipe (MediaPipe's canonical face wrapped "
                         "onto the target), or all")
    ap.add_argument("--controls", type=int, choices=(38, DENSE_K), default=38,
                    help=f"38 (the sample correspondences, default) or {DENSE_K} (dense driving: the 38 plus "
                         "well-spread face vertices; true-target and cross-target sources only)")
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
    ap.add_argument("--family", nargs="+", metavar="NAME",
                    help="instead: faces made by other sources, ict, rig, tracked or all (families.py): every "
                         "method against the nearest-control baseline, 38 and dense, and the "
                         "leave-one-family-out choice of the default")
    ap.add_argument("--shared", help="--family ict: the folder holding ict-facekit/ict_facekit.npz "
                                     "(default $O3DFACE_SHARED_DATA or ../shared/data)")
    ap.add_argument("--identities", type=int, default=20, help="--family ict: how many identities (default 20)")
    return ap


def family_main(args, argv, log):
    """`--family`: print the per-family and leave-one-family-out tables, write families.csv."""
    from ...cli import UserError
    from ...export import write_csv
    from .families import FAMILIES
    from .family_run import family_table, lofo_table, run_families

    bad = [f for f in args.family if f not in FAMILIES + ("all",)]
    if bad:
        raise UserError(f"unknown family {bad[0]!r}; known: {', '.join(FAMILIES)}, all")
    if args.identities < 1:
        raise UserError(f"--identities must be at least 1, got {args.identities}")
    rows, refused, ran, skipped = run_families(args.family, args.shared, args.methods, args.identities, log)
    print(f"# o3dface evaluate quality {' '.join(argv if argv is not None else sys.argv[1:])}")
    for line in skipped:
        print(f"# {line}")
    if not rows:
        raise UserError("nothing to evaluate: every family was skipped")
    for (fam, cs, label), why in sorted(refused.items()):
        print(f"# {fam} {cs}: {label} refused: {why}")
    print("## per family and overall: mean / p95 per-vertex error, mm (mean over frames); "
          "* = does not beat nearest")
    print(family_table(rows, ran))
    print("## leave-one-family-out: the default chosen without the family, scored on it (mean / p95 mm)")
    print(lofo_table(rows, ran))
    write_csv(Path(args.out) / "families.csv", rows,
              ["family", "case", "controls", "method", "expression", "err_mean", "err_p95"])
    return 0


def format_topologies(rows, kinds, source="true-target"):
    """Text table: a row per method, per topology 'mean/p95 turned back follow' (true-target)."""
    per = {kind: {r["method"]: r for r in summarize([x for x in rows if x["topology"] == kind and
                                                       x["source"] == source])} for kind in kinds}
    methods = list(dict.fromkeys(r["method"] for r in rows))
    w = max(len(m) for m in methods)
    head = f"{'method':<{w}} " + " ".join(f"{k:>30}" for k in kinds)
    lines = [head, "-" * len(head)]
    for m in methods:
        cells = []
        for k in kinds:
            r = per[k].get(m)
            cells.append(f"{'-':>30}" if r is None else
                         f"{r['err_mean']:5.2f}/{r['err_p95']:5.2f} {r['turned']:4.0f} {r['back_pct']:6.2f}% "
                         f"{r['lip_follow_pct']:5.0f}%".rjust(30))
        lines.append(f"{m:<{w}} " + " ".join(cells))
    return "\n".join(lines)


def main(argv=None):
    from ...cli import UserError
    from ...export import write_csv
    from ...sample import EXPRESSIONS, TARGET_NAMES

    args = _parser().parse_args(argv)
    if args.family:
        return family_main(args, argv, lambda s: print(s, file=sys.stderr, flush=True))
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
    if need and args.controls != 38:
        raise UserError(f"source {need[0]!r} drives the 38 controls only; use --controls 38")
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

    kinds = list(TOPOLOGIES) if "all" in args.topology else list(dict.fromkeys(args.topology))
    targets, ctrl, geos, cases = {}, {}, {}, []
    if args.controls != 38 and "mediapipe" in kinds:
        why = (f"its {DENSE_K} vertices are MediaPipe's landmarks, so dense driving would make every vertex "
               "a control (exact by construction)")
        if kinds == ["mediapipe"]:
            raise UserError(f"--topology mediapipe with --controls {args.controls}: {why}; use --controls 38")
        kinds.remove("mediapipe")
        log(f"mediapipe: skipped with --controls {args.controls}: {why}")
    for kind in kinds:
        topo = {n: load_topology(n, kind) for n in TARGET_NAMES}
        names = {}
        if args.controls != 38:
            dense = {n: dense_controls(topo[n].target.V, topo[n].target.F, topo[n].controls) for n in TARGET_NAMES}
            names = {n: dense[n][1] for n in TARGET_NAMES}
            topo = {n: type(topo[n])(kind, topo[n].target, dense[n][0]) for n in TARGET_NAMES}
        for n in args.targets:
            t, c = topo[n].target, topo[n].controls
            targets[t.name], ctrl[t.name] = t, c
            geos[t.name] = TargetGeometry.build(t.name, t.V, t.F, t.regions, c, names.get(n))
            if "true-target" in args.sources:
                cases.append(true_target_cases(t, c, args.expressions, args.amount))
            perf = next(topo[m] for m in TARGET_NAMES if m != n)
            pc = perf.controls
            if args.controls != 38:        # the performer's points matching this target's dense ones
                pc = dense_counterpart(t.V, c, 38, perf.target.V, perf.target.F, perf.controls[:38])
            for src in ("cross-target", "cross-target-raw"):
                if src in args.sources:
                    cases.append(cross_target_cases(t, c, perf.target, pc, args.expressions, args.amount,
                                                    adjust=src == "cross-target"))
    if args.recording and ({"true-source", "tracked"} & set(args.sources)):
        cases += recording_cases(args.recording, targets, ctrl, args.sources, log)
    if not cases:
        raise UserError("nothing to evaluate: no frames from the sources " + ", ".join(args.sources))
    t0 = time.perf_counter()
    rows, errors, failed = evaluate(cases, geos, args.methods, log)
    for f in failed:
        log(f"{f[0]}: {f[1]} skipped: {f[2]}")
    for r in rows:
        r["topology"] = r["target"].split("/")[1] if "/" in r["target"] else "face"
    methods = list(dict.fromkeys(r["method"] for r in rows))
    sources = list(dict.fromkeys(r["source"] for r in rows))
    cols = ["topology", "target", "source", "method", "expression", "frame", "region"] + list(METRICS)
    write_csv(out / "quality.csv", rows, cols)
    by_region = [{"topology": kind, "region": reg, **r} for kind in kinds for reg in ("all",) + REGION_NAMES
                 for r in summarize([x for x in rows if x["topology"] == kind], reg)]
    write_csv(out / "summary.csv", by_region, ["topology", "method", "source", "region", "frames"] + list(METRICS))
    print(f"# o3dface evaluate quality {' '.join(argv if argv is not None else sys.argv[1:])}")
    print(f"# targets {', '.join(targets)}; medians over frames x targets (column 'frames'); mm and degrees; "
          "turned / back_pct: worst frame; lip_follow_pct: most open frame")
    for c in cases:
        if c.note:
            print(f"# {c.target} {c.source}: {c.note}")
    for kind in kinds:
        print(f"## topology {kind}")
        print(format_table(summarize([x for x in rows if x["topology"] == kind])))
    if len(kinds) > 1:
        print("## every topology, true-target: mean / p95 mm, turned triangles, back of head %, upper lip follows %")
        print(format_topologies(rows, kinds))
    written = [out / "quality.csv", out / "summary.csv"]
    if not args.no_plots:
        for case in cases:
            p = out / f"heatmap-{case.target.replace('/', '-')}-{case.source}.png"
            plot_heatmaps(p, geos[case.target], case, errors,
                          [m for m in methods if (case.target, case.source, m) in errors])   # refused: not here
            written.append(p)
        for n in targets:
            p = out / f"bars-{n.replace('/', '-')}.png"
            plot_bars(p, rows, n, methods, sources)
            written.append(p)
    log(f"evaluated {len(methods)} methods x {len(cases)} cases in {time.perf_counter() - t0:.1f} s; "
        f"wrote {', '.join(str(w) for w in written)}")
    return 0

