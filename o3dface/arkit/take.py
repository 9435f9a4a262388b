"""ARKit in takes: `--formats arkit` outputs, and a weights file as a `--recording`.

    take = solve_take(heads, ok, neutral, poses, times, fps)    # tracked landmarks -> WeightsTake
    files = write_arkit_outputs(out, take)                      # livelink.csv, arkit.json
    src = WeightsSource(path)                                   # a weights file as a recording
    heads, neutral = src.heads()                                # (T, 468, 3) landmarks it means

A weights recording drives a target through the ICT basis: weights -> the basis's landmark
displacements (o3dface.arkit.basis, on its own generic neutral) -> the target's controls
(o3dface.retarget, as for tracked landmarks) -> the deformed target. Re-exported with
`--formats arkit`, its landmarks are solved again (exact data: no filter, all shapes with eye look,
hardly any regularisation) and the head / eye angles pass through as they came.
"""

from __future__ import annotations

import time

import numpy as np

from .names import ARKIT_NAMES, POSE_NAMES
from .weights import WeightsTake

__all__ = ["solve_take", "write_arkit_outputs", "WeightsSource", "run_weights_locked", "EXACT", "check_arkit_options",
           "arkit_options"]

# the solver on noise-free landmarks (a weights recording): nothing to smooth or regularise
EXACT = {"mirror": 0.05, "ridge": 0.05, "tangent": 1.0, "irises": True, "filter": False}


def check_arkit_options(options, fail):
    """TakeSpec.arkit checked before anything runs: fail(message) for a bad one."""
    from .profile import ProfileError, load_profile

    unknown = set(options) - {"profile", "calibrate_neutral"}
    if unknown:
        fail(f"unknown arkit options {sorted(unknown)}; known: profile, calibrate_neutral")
    n = options.get("calibrate_neutral", 0)
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        fail(f"calibrate neutral must be an integer >= 0 (--calibrate-neutral), got {n!r}")
    if options.get("profile"):
        try:
            load_profile(options["profile"])
        except ProfileError as exc:
            fail(f"arkit profile {exc}")


def arkit_options(options):
    """solve_take keyword arguments of TakeSpec.arkit."""
    from .profile import load_profile

    out = {"calibrate_neutral": int(options.get("calibrate_neutral", 0) or 0)}
    if options.get("profile"):
        out["profile"] = load_profile(options["profile"])
    return out


def solve_take(heads, ok, neutral, poses=None, times=None, fps=30.0, solver=None, profile=None, pose9=None,
               calibrate_neutral=0):
    """WeightsTake of tracked frames.

    heads : (T, 468, 3) float64 head-space mm (NaN rows where not tracked).  ok : (T,) bool.
    neutral : (468, 3) the tracker's neutral.  poses : (T, 4, 4) camera_from_head or None.
    times : (T,) s.  solver : ArkitSolver options (dict) or None for the defaults.
    profile : an o3dface.arkit.profile.Profile applied after the solve, or None.
    calibrate_neutral : N > 0: the median weights of the first N tracked frames become the
    profile's neutral (they read as 0).
    pose9 : (T, 9) head / eye angles to carry (else from `poses`, eyes 0).
    A frame that was not tracked repeats the last solved weights (0 before the first)."""
    from .solve import ArkitSolver, head_angles

    H = np.asarray(heads, np.float64)
    T = len(H)
    times = np.arange(T) / fps if times is None else np.asarray(times, np.float64)
    s = ArkitSolver(neutral, **(solver or {}))
    W = np.zeros((T, len(ARKIT_NAMES)))
    last = np.zeros(len(ARKIT_NAMES))
    ms = []
    for t in range(T):
        if ok[t] and np.isfinite(H[t]).all():
            t0 = time.perf_counter()
            last = s(H[t], times[t])
            ms.append((time.perf_counter() - t0) * 1e3)
        W[t] = last
    if pose9 is None:
        pose9 = np.zeros((T, len(POSE_NAMES)))
        if poses is not None:
            pose9[:, :3] = [head_angles(p) for p in poses]
            pose9 = np.nan_to_num(pose9)
    take = WeightsTake(W, np.asarray(pose9, np.float64), times, float(fps), np.ones(len(ARKIT_NAMES), bool))
    if calibrate_neutral:
        from .profile import Profile

        good = np.flatnonzero(np.asarray(ok, bool))[: int(calibrate_neutral)]
        if len(good):
            profile = Profile.calibrated(W[good], base=profile)
    if profile is not None:
        take.weights = profile.apply(take.weights, take.times)
    take.solve_ms = float(np.median(ms)) if ms else None
    take.unsolved = s.unsolved
    return take


def write_arkit_outputs(out, take, style="arkit"):
    """OUT/livelink.csv (Live Link Face's layout) and OUT/arkit.json (per-frame dump); returns the
    file names relative to OUT."""
    from pathlib import Path

    from .livelink import write_livelink_csv
    from .weights import write_weights_json

    out = Path(out)
    write_livelink_csv(out / "livelink.csv", take.weights, take.pose, take.fps)
    write_weights_json(out / "arkit.json", take, style)
    return ["livelink.csv", "arkit.json"]


class WeightsSource:
    """A weights file opened as a recording (`kind` 'arkit-weights'); see o3dface.arkit.weights."""

    kind = "arkit-weights"

    def __init__(self, path, fps=None):
        from .weights import read_weights

        self.path = str(path)
        self.take = read_weights(path, fps)
        self.fps = self.take.fps
        self.skipped = {}

    def __len__(self):
        return len(self.take)

    def heads(self):
        """((T, 468, 3) landmarks, (468, 3) neutral) in the generic basis's space, mm."""
        from .basis import fit_basis

        fb = fit_basis()
        D = np.tensordot(self.take.weights, fb.deltas, axes=1)
        return fb.neutral + D, fb.neutral

    def close(self):
        pass


def run_weights_locked(spec, formats, targets, rigs, src, report, export_target, head_frames):
    """o3dface.take.run_take for a weights recording (the output folder locked by the caller).
    export_target, head_frames : o3dface.take.export's (passed in: o3dface.take imports this
    package, never the other way round)."""
    import shutil
    from pathlib import Path

    from .. import atomic

    t_start = time.perf_counter()
    out = Path(spec.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "run.json").unlink(missing_ok=True)
    heads, neutral = src.heads()
    disp = heads - neutral
    times, idx = src.take.times, np.arange(len(src))
    outputs, exports, deform_ms = {}, {}, {}
    from .rig import arkit_morphs, morph_weights

    drive = getattr(spec, "drive", "auto")          # the file's own weights play the target's ARKit morphs
    morphs = {t.name: arkit_morphs(t.scene) for t in targets} if drive != "deform" else {}
    for t, rig in zip(targets, rigs):
        rig.set_source_neutral(neutral)
        head = head_frames(rig, disp)
        t1 = time.perf_counter()
        for _ in head():
            pass
        deform_ms[t.name] = round((time.perf_counter() - t1) * 1e3 / max(len(disp), 1), 4)
        for ending in (".npz", ".glb", ".usdc"):
            (out / t.name / f"{t.name}{ending}").unlink(missing_ok=True)
        shutil.rmtree(out / t.name / "frames", ignore_errors=True)
        meta = {"target": t.name, "method": spec.method, "options": spec.options, "fps": src.fps,
                "recording": src.path}
        outputs[t.name], exports[t.name] = export_target(t, head, times, idx, formats, out / t.name, out,
                                                         spec.glb_basis, meta, report, False,
                                                         morphs=morph_weights(morphs[t.name], src.take.weights)
                                                         if morphs.get(t.name) else None)
    files = []
    if "arkit" in formats:
        take = solve_take(heads, np.ones(len(heads), bool), neutral, times=times, fps=src.fps, solver=EXACT,
                          pose9=src.take.pose)
        files = write_arkit_outputs(out, take)
    summary = {"format": "o3dface.run", "version": 1, "name": spec.name or out.name, "recording": src.path,
               "recording_kind": src.kind, "method": spec.method, "options": spec.options,
               "frames": len(src), "tracked": len(src), "skipped": {}, "fps": src.fps, "ms_median": {}, "deform_ms": deform_ms,
               "seconds": round(time.perf_counter() - t_start, 3), "arkit": files,
               "targets": {t.name: {"source": t.source, "vertices": len(t.V), "read_as": t.scene.describe(),
                                    "outputs": outputs[t.name], **exports[t.name]} for t in targets}}
    atomic.write_json(out / "run.json", summary)
    return summary
