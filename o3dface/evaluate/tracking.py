"""`o3dface evaluate tracking`: how well the tracker follows a recording with ground truth.

    o3dface evaluate tracking [--recording R] [--json OUT] [--min-cutoff HZ] [--beta B]
                              [--color-only [--guess-intrinsics]]

On the sample recording (the default) or any recording in its layout (data_schema/recording.md)
it prints: the share of frames tracked; the head-pose error (degrees, relative to the first
frame, median); each control point's head-space displacement from the neutral against the true
displacement of the same surface point (mm, median, all / moving / per region); the jitter the
One Euro filter removes on the still segment and the lag it adds; and timings (ms per frame,
median: tracking alone, reading + tracking + lifting). Timings are measured, never asserted.

--color-only measures the same figures twice: on the RGB-D frames, then on their colour alone
(depth dropped; the intrinsics kept, or with --guess-intrinsics guessed from the image size as
for a webcam): what a webcam user gets. The true surface points are the same in both (anchored
by the RGB-D run's neutral landmarks).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

__all__ = ["track_recording", "evaluate", "format_report", "main"]


def track_recording(recording, color_only=False, guess_intrinsics=False, **tracker_options):
    """Track every frame of a recording: (results list (one per frame, None where the reader
    skipped it), read ms list, the FaceTracker). tracker_options go to FaceTracker.
    color_only: drop each frame's depth (and with guess_intrinsics its intrinsics).
    ValueError when the recording's frames and its ground truth differ in number."""
    from o3dface.capture import Frame
    from o3dface.tracking import FaceTracker

    src = recording.source()
    if len(src) != len(recording):
        raise ValueError(f"{recording.path}: {len(src)} frames but ground truth for {len(recording)}")
    tr = FaceTracker(**tracker_options)
    results, read_ms = [None] * len(recording), []
    for i in range(len(src)):
        t = time.perf_counter()
        frame, reason = src.read(i)
        read_ms.append((time.perf_counter() - t) * 1e3)
        if frame is None:
            src.skipped[reason] = src.skipped.get(reason, 0) + 1
            continue
        if color_only:
            frame = Frame(color=frame.color, intrinsics=None if guess_intrinsics else frame.intrinsics,
                          timestamp=frame.timestamp, index=frame.index)
        results[i] = tr.process(frame)
    return results, read_ms, tr


def _angle_deg(R):
    return np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


def _nearest_rotation(M):
    U, _, Vt = np.linalg.svd(M)
    return U @ np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))]) @ Vt


def _lag_frames(f, u, max_shift=8.0, step=0.05):
    """Shift s >= 0 (frames, to `step`) minimising mean |f(t) - u(t - s)|^2, u linearly
    interpolated between frames: how far f lags behind u. f, u : (T, ...) float64."""
    T = len(f)
    best, best_err = 0.0, np.inf
    for s in np.arange(0.0, max_shift + step / 2, step):
        k, frac = int(np.floor(s)), s - np.floor(s)
        if T - k - 1 < 2:
            break
        us = (1 - frac) * u[1: T - k] + frac * u[: T - k - 1]  # u(t - s) for t = k+1 .. T-1
        err = np.mean((f[k + 1:] - us) ** 2)
        if err < best_err:
            best, best_err = s, err
    return float(best)


def evaluate(recording=None, neutral_frames=10, min_cutoff=1.0, beta=0.5, log=None, color_only=False,
             guess_intrinsics=False, **tracker_options):
    """Figures of the tracker on a recording with ground truth (a dict; see format_report).
    color_only / guess_intrinsics: track the colour frames alone (track_recording)."""
    from o3dface.controls import REGIONS, region_labels, source_vertices
    from o3dface.sample.recording import load_recording, true_control_displacements

    if int(neutral_frames) < 1:
        raise ValueError("neutral_frames must be at least 1: displacements are measured from the neutral "
                         "made of the first frames")
    rec = load_recording(recording)
    T = len(rec)
    ctrl, regions = source_vertices(), region_labels()
    runs = {}
    what = ("colour only, " + ("guessed intrinsics, " if guess_intrinsics else "")) if color_only else ""
    for name, flt in (("filtered", True), ("raw", False)):
        if log:
            log(f"tracking {T} frames of {rec.path} ({what}{name})...")
        runs[name] = track_recording(rec, color_only, guess_intrinsics, filter=flt, neutral_frames=neutral_frames,
                                     min_cutoff=min_cutoff, beta=beta, **tracker_options)
    res, read_ms, _ = runs["filtered"]
    raw, _, _ = runs["raw"]
    ok = np.array([r is not None and r.ok for r in res])
    out = {"recording": str(rec.path), "mode": ("colour only" + (", guessed intrinsics" if guess_intrinsics else ""))
           if color_only else "RGB-D", "frames": T, "tracked": int(ok.sum()),
           "tracked_percent": 100.0 * ok.mean(), "neutral_frames": neutral_frames,
           "filter": {"min_cutoff": min_cutoff, "beta": beta}}
    if ok.sum() < neutral_frames + 2:
        return out
    okf = np.nonzero(ok)[0]
    # head pose, relative to the first tracked frame, compared with the truth
    Rt = np.array([r.pose[:3, :3] if r is not None and r.ok else np.eye(3) for r in res])
    Rg = rec.pose[:, :3, :3]
    f0 = okf[0]
    pose_err = np.array([_angle_deg((Rg[t] @ Rg[f0].T).T @ (Rt[t] @ Rt[f0].T)) for t in okf])
    out["pose_error_deg"] = {"median": float(np.median(pose_err)), "p95": float(np.percentile(pose_err, 95)),
                             "max": float(pose_err.max())}
    # the tracker's head space -> the performer's: fixed, from still frames after calibration
    still = [t for t in okf if rec.still[t] and t >= neutral_frames and res[t].displacement is not None]
    align = still or [t for t in okf if res[t].displacement is not None][:5]
    R_align = _nearest_rotation(sum(Rg[t].T @ Rt[t] for t in align))
    # the true displacement of the surface points under the neutral landmarks
    calib = [t for t in okf[:neutral_frames]]
    lifted = raw
    if color_only:  # the same surface points as the RGB-D figures: anchored by depth
        lifted, _, _ = track_recording(rec, filter=False, neutral_frames=neutral_frames)
    anchors = np.median(np.stack([lifted[t].points[ctrl] for t in calib if lifted[t] is not None and lifted[t].ok]),
                        axis=0)
    true = true_control_displacements(rec, anchors, frame=int(calib[0]))
    have = np.array([r is not None and r.ok and r.displacement is not None for r in res])
    idx = np.nonzero(have)[0]

    def control_errors(results):
        D = np.stack([results[t].displacement[ctrl] @ R_align.T for t in idx])
        return np.linalg.norm(D - true[idx], axis=2), D  # (k, 38)

    err, D = control_errors(res)
    err_raw, D_raw = control_errors(raw) if all(raw[t] is not None and raw[t].ok for t in idx) else (None, None)
    mag = np.linalg.norm(true[idx], axis=2)
    moving = mag > 1.0
    out["control_error_mm"] = {
        "median": float(np.median(err)), "p95": float(np.percentile(err, 95)),
        "median_moving": float(np.median(err[moving])) if moving.any() else None,
        "true_motion_median_moving": float(np.median(mag[moving])) if moving.any() else None,
        "median_unfiltered": None if err_raw is None else float(np.median(err_raw)),
        "by_region": {REGIONS[k]: float(np.median(err[:, regions == k])) for k in range(3)},
        "by_expression_peak": {e: float(np.median(err[(rec.expression[idx] == e) & (rec.amount[idx] == 1.0)]))
                               for e in dict.fromkeys(rec.expression[idx])
                               if e != "neutral" and np.any((rec.expression[idx] == e) & (rec.amount[idx] == 1.0))},
        "by_point": {str(i): float(np.median(err[:, i])) for i in range(len(ctrl))},
    }
    # jitter on the still segment (after calibration): spread of head-space points over time
    st = [t for t in still if raw[t] is not None and raw[t].ok]
    if len(st) >= 3:
        jit = {}
        for name, rr in (("raw", raw), ("filtered", res)):
            H = np.stack([rr[t].head for t in st])
            jit[name] = float(np.median(np.linalg.norm(H - H.mean(0), axis=2).mean(0)))
        jit["removed_percent"] = 100.0 * (1 - jit["filtered"] / jit["raw"]) if jit["raw"] > 0 else 0.0
        out["jitter_mm"] = jit
    # lag the filter adds on the expression segments (filtered vs raw control displacements)
    if D_raw is not None:
        moving_frames = ~rec.still[idx]
        lag = _lag_frames(D[moving_frames], D_raw[moving_frames])
        out["filter_lag_ms"] = 1000.0 * lag / rec.fps
    tr_ms = [r.ms["total"] for r in res if r is not None and "total" in r.ms]
    full = [read_ms[t] + res[t].ms["total"] for t in okf]
    stages = {}
    for r in res:
        for k, v in (r.ms.items() if r is not None else ()):
            stages.setdefault(k, []).append(v)
    import os

    out["ms"] = {"load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
                 "cpus": os.cpu_count(), "track_median": float(np.median(tr_ms)), "read_track_lift_median": float(np.median(full)),
                 "read_median": float(np.median(read_ms)),
                 "stages_median": {k: float(np.median(v)) for k, v in stages.items()}}
    return out


def format_report(r):
    """The figures as the lines the command prints."""
    from o3dface.controls import preset

    L = [f"recording: {r['recording']} ({r.get('mode', 'RGB-D')})",
         f"frames tracked: {r['tracked']}/{r['frames']} ({r['tracked_percent']:.1f}%)   target >= 98%"]
    if "pose_error_deg" not in r:
        return "\n".join(L + ["too few frames tracked for the other figures"])
    p, c = r["pose_error_deg"], r["control_error_mm"]
    L.append(f"head pose error: median {p['median']:.2f} deg, p95 {p['p95']:.2f}, max {p['max']:.2f}   target <= 2 deg median")
    moving = ("no moving points (true motion > 1 mm)" if c["median_moving"] is None else
              f"on moving points (true motion > 1 mm, median {c['true_motion_median_moving']:.1f} mm): "
              f"median {c['median_moving']:.2f} mm")
    L.append(f"control displacement error: median {c['median']:.2f} mm (p95 {c['p95']:.2f}); {moving}   "
             f"target <= 1.5 mm median")
    if c["median_unfiltered"] is not None:
        L.append(f"  without the filter: median {c['median_unfiltered']:.2f} mm")
    L.append("  by region: " + ", ".join(f"{k} {v:.2f}" for k, v in c["by_region"].items()))
    if c["by_expression_peak"]:
        L.append("  at each expression's peak: " + ", ".join(f"{k} {v:.2f}" for k, v in c["by_expression_peak"].items()))
    worst = sorted(c["by_point"].items(), key=lambda kv: -kv[1])[:5]
    pts = preset()
    L.append("  worst points: " + ", ".join(f"{pts[int(i)].fdp} {pts[int(i)].name} {v:.2f}" for i, v in worst))
    if "jitter_mm" in r:
        j = r["jitter_mm"]
        L.append(f"jitter on the still segment: {j['raw']:.3f} mm raw -> {j['filtered']:.3f} mm filtered "
                 f"({j['removed_percent']:.0f}% removed; min_cutoff {r['filter']['min_cutoff']} Hz, beta {r['filter']['beta']})")
    if "filter_lag_ms" in r:
        L.append(f"lag the filter adds on the expressions: {r['filter_lag_ms']:.1f} ms")
    m = r["ms"]
    L.append(f"time per 640x480 frame (median): tracking {m['track_median']:.1f} ms (target <= 7), "
             f"reading + tracking + lifting {m['read_track_lift_median']:.1f} ms (target <= 15)")
    L.append("  stages: " + ", ".join(f"{k} {v:.2f}" for k, v in m["stages_median"].items())
             + (f"   (machine load {m['load_average_1min']:.1f} on {m['cpus']} CPUs)" if m["load_average_1min"] is not None else ""))
    return "\n".join(L)


def color_only_summary(rgbd, color):
    """One line comparing the colour-only figures with the RGB-D ones."""
    if "control_error_mm" not in rgbd or "control_error_mm" not in color:
        return "colour only vs RGB-D: too few frames tracked to compare"
    a, b = rgbd["control_error_mm"]["median"], color["control_error_mm"]["median"]
    pa, pb = rgbd["pose_error_deg"]["median"], color["pose_error_deg"]["median"]
    return (f"colour only vs RGB-D: control error {b:.2f} vs {a:.2f} mm median ({b / a:.2f}x; target <= 1.5x), "
            f"head pose {pb:.2f} vs {pa:.2f} deg")


def main(argv=None):
    from o3dface.cli import UserError

    ap = argparse.ArgumentParser(prog="o3dface evaluate tracking", description=__doc__.splitlines()[0])
    ap.add_argument("--recording", default="sample", help="a recording with ground_truth.npz (default: the sample)")
    ap.add_argument("--neutral-frames", type=int, default=10)
    ap.add_argument("--min-cutoff", type=float, default=1.0, help="One Euro min cutoff, Hz")
    ap.add_argument("--beta", type=float, default=0.5, help="One Euro speed coefficient, 1/mm")
    ap.add_argument("--threads", type=int, help="OpenCV threads for the models (default: OpenCV's choice)")
    ap.add_argument("--color-only", action="store_true",
                    help="also track the colour frames alone (depth dropped) and print both sets of figures")
    ap.add_argument("--guess-intrinsics", action="store_true",
                    help="with --color-only: guess the intrinsics from the image size (a webcam)")
    ap.add_argument("--color-depth", choices=("pose+z", "pose", "model-z", "spread"), default="pose+z",
                    help="colour-only depth (FaceTracker color_depth): pose+z (default: the head pose fitted to "
                         "the model's z mapped by PnP, depths from the reference at that pose), pose (PnP "
                         "alone), model-z, or spread (the old landmark-spread guess)")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    import cv2

    if args.threads:
        cv2.setNumThreads(args.threads)
    if args.guess_intrinsics and not args.color_only:
        raise UserError("--guess-intrinsics needs --color-only (RGB-D frames have their intrinsics)")
    try:
        r = evaluate(args.recording, args.neutral_frames, args.min_cutoff, args.beta, log=print)
        if args.color_only:
            c = evaluate(args.recording, args.neutral_frames, args.min_cutoff, args.beta, log=print, color_only=True,
                         guess_intrinsics=args.guess_intrinsics, color_depth=args.color_depth)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    print(format_report(r))
    if args.color_only:
        print()
        print(format_report(c))
        print(color_only_summary(r, c))
        r = {"rgbd": r, "color_only": c}
    if args.json:
        from o3dface import atomic

        atomic.write_json(args.json, r)
    return 0
