"""`o3dface evaluate arkit`: the 52 ARKit weights solved from tracking, against ground truth.

    o3dface evaluate arkit [--recording R] [--raw] [--mirror M] [--ridge R] [--tangent T] [--json OUT] [--markdown]

Tracks the recording (the sample by default: its ground truth holds ICT-FaceKit weights, here
turned into ARKit's 52), solves every frame (o3dface.arkit.ArkitSolver, with the per-region
filters unless --raw) and prints per shape: Pearson correlation with the truth (shapes the take
uses: their truth varies), mean absolute error, the truth's and the solve's range. The summary:
the median correlation over the used shapes and the MAE over all 52 (and over the used ones).
--truth-landmarks solves from the true surface points under the landmarks instead of the
tracked ones: the basis's own ceiling, without tracking error.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

__all__ = ["evaluate", "format_table", "main"]


def _true_heads(rec, results):
    from o3dface.sample.recording import anchor_points, true_surface_points

    r0 = next(r for r in results if r is not None and r.ok)
    tri, bary = anchor_points(rec, r0.head @ r0.pose[:3, :3].T + r0.pose[:3, 3], r0.index)
    P = true_surface_points(rec, tri, bary)
    return P, P[r0.index]


def evaluate(recording=None, filter=True, mirror=None, ridge=None, truth_landmarks=False, log=None, tangent=None):
    """Figures (a dict) of the solve on a recording with ground truth."""
    from o3dface.arkit.basis import ict_to_arkit
    from o3dface.arkit.names import ARKIT_NAMES
    from o3dface.arkit.take import solve_take
    from o3dface.evaluate.tracking import track_recording
    from o3dface.sample.recording import load_recording

    rec = load_recording(recording)
    if log:
        log(f"tracking {len(rec)} frames of {rec.path}...")
    results, _, tr = track_recording(rec, filter=True, neutral_frames=10)
    ok = np.array([r is not None and r.ok for r in results])
    heads = np.stack([r.head if (r is not None and r.ok) else np.full((468, 3), np.nan) for r in results])
    poses = np.stack([r.pose if (r is not None and r.pose is not None) else np.full((4, 4), np.nan) for r in results])
    neutral = tr.neutral
    if truth_landmarks:
        heads, neutral = _true_heads(rec, results)
        ok = np.ones(len(heads), bool)
    opts = {"filter": filter}
    if mirror is not None:
        opts["mirror"] = mirror
    if ridge is not None:
        opts["ridge"] = ridge
    if tangent is not None:
        opts["tangent"] = tangent
    take = solve_take(heads, ok, neutral, poses, np.arange(len(rec)) / rec.fps, rec.fps, solver=opts)
    truth = ict_to_arkit(rec.weights, rec.expression_names)
    est = take.weights
    rows = []
    for i, n in enumerate(ARKIT_NAMES):
        used = bool(truth[:, i].std() > 1e-6)
        corr = float(np.corrcoef(est[:, i], truth[:, i])[0, 1]) if used and est[:, i].std() > 0 else None
        rows.append({"shape": n, "used": used, "corr": corr, "mae": float(np.abs(est[:, i] - truth[:, i]).mean()),
                     "truth_max": float(truth[:, i].max()), "solved_max": float(est[:, i].max()),
                     "solved": n not in take.unsolved})
    used = [r for r in rows if r["used"]]
    corrs = [r["corr"] if r["corr"] is not None else 0.0 for r in used]
    return {"recording": str(rec.path), "frames": len(rec), "tracked": int(ok.sum()), "filter": filter,
            "landmarks": "truth" if truth_landmarks else "tracked", "solver": opts,
            "median_corr_used": float(np.median(corrs)) if corrs else None,
            "mae_all": float(np.abs(est - truth).mean()),
            "mae_used": float(np.mean([r["mae"] for r in used])) if used else None,
            "solve_ms_median": take.solve_ms, "unsolved": list(take.unsolved), "shapes": rows}


def format_table(res, markdown=False, used_only=True):
    lines = []
    if markdown:
        lines += ["| shape | correlation | MAE | truth max | solved max |", "| --- | ---: | ---: | ---: | ---: |"]
    for r in res["shapes"]:
        if used_only and not r["used"]:
            continue
        c = "n/a" if r["corr"] is None else f"{r['corr']:.3f}"
        if markdown:
            lines.append(f"| {r['shape']} | {c} | {r['mae']:.3f} | {r['truth_max']:.2f} | {r['solved_max']:.2f} |")
        else:
            lines.append(f"  {r['shape']:<20} corr {c:>6}  MAE {r['mae']:.3f}  truth max {r['truth_max']:.2f}  "
                         f"solved max {r['solved_max']:.2f}")
    lines.append(f"median correlation over the {sum(r['used'] for r in res['shapes'])} used shapes: "
                 f"{res['median_corr_used']:.3f}; MAE all 52: {res['mae_all']:.3f}, used: {res['mae_used']:.3f}; "
                 f"solve {res['solve_ms_median']:.2f} ms/frame (median); {res['landmarks']} landmarks, "
                 f"filter {'on' if res['filter'] else 'off'}")
    return "\n".join(lines)


def main(argv=None):
    import sys

    ap = argparse.ArgumentParser(prog="o3dface evaluate arkit", description=__doc__.splitlines()[0])
    ap.add_argument("--recording", default=None, help="a recording with ground truth (default: the sample)")
    ap.add_argument("--raw", action="store_true", help="no temporal filter")
    ap.add_argument("--mirror", type=float, default=None, help="weight of the Left = Right prior")
    ap.add_argument("--ridge", type=float, default=None, help="weight of the pull towards 0")
    ap.add_argument("--tangent", type=float, default=None, help="weight of motion along the surface (1: as across)")
    ap.add_argument("--truth-landmarks", action="store_true", help="solve from the true surface points")
    ap.add_argument("--json", default=None, help="also write the figures here")
    ap.add_argument("--markdown", action="store_true", help="the table in Markdown")
    a = ap.parse_args(argv)
    from o3dface.cli import UserError

    try:
        res = evaluate(a.recording, not a.raw, a.mirror, a.ridge, a.truth_landmarks,
                       log=lambda m: print(m, file=sys.stderr), tangent=a.tangent)
    except (ValueError, OSError) as exc:
        raise UserError(str(exc)) from None
    print(format_table(res, a.markdown))
    if a.json:
        from o3dface import atomic

        atomic.write_json(a.json, res)
    return 0
