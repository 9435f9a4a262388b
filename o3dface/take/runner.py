"""Run one take: track, retarget, deform, export; chunked tracking state for --resume."""

from __future__ import annotations

import json
import shutil
import time
import warnings
import zipfile
from pathlib import Path

import numpy as np

from .lock import folder_lock
from .spec import CHUNK, PARTIAL, WARMUP, PipelineError, TakeSpec, TargetSpec, _fail, prepare, save_fitted

# ------------------------------------------------------------------------- tracking state

class TrackLog:
    """Per-frame tracking results, saved in atomic chunks under DIR/.o3dface-partial/."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.index, self.timestamp, self.ok, self.reason = [], [], [], []
        self.head, self.pose, self.ms = [], [], []
        self.video = []   # per frame {face_px, shot, flags} (issue 13: small faces, several, cuts)
        self.neutral = None
        self.source_skipped = {}
        self.state = None              # (frames logged, tracker.checkpoint()) after the last add
        self._saved = 0

    def add(self, r):
        self.index.append(int(r.index))
        self.timestamp.append(float(r.timestamp))
        self.ok.append(bool(r.ok))
        self.reason.append(r.reason or "")
        self.head.append(np.asarray(r.head, np.float32) if r.ok and r.head is not None
                         else np.full((468, 3), np.nan, np.float32))
        self.pose.append(np.asarray(r.pose, np.float64) if r.pose is not None else np.full((4, 4), np.nan))
        self.ms.append({k: float(v) for k, v in (r.ms or {}).items()})
        self.video.append({"face_px": round(float(getattr(r, "face_px", 0.0)), 1), "shot": int(getattr(r, "shot", 0)),
                           "flags": " ".join(getattr(r, "flags", None) or ())})

    def __len__(self):
        return len(self.index)

    @property
    def last_index(self):
        return self.index[-1] if self.index else -1

    def _lists(self):
        return (self.index, self.timestamp, self.ok, self.reason, self.head, self.pose, self.ms, self.video)

    def flush(self, force=False):
        """Save the unsaved frames as one chunk when CHUNK are waiting (or `force`), with the
        tracker's state after the chunk's last frame. Frames logged after the last state (an
        interrupt between the two) are dropped first: they are tracked again on resume."""
        from .. import atomic
        from ..tracking.checkpoint import to_fields

        if self.state is not None:
            for lst in self._lists():
                del lst[self.state[0]:]
        n = len(self) - self._saved
        if n <= 0 or (n < CHUNK and not force):
            return
        a, b = self._saved, len(self)
        atomic.save_npz(self.folder / f"track-{a:07d}.npz", index=np.array(self.index[a:b], np.int64),
                        timestamp=np.array(self.timestamp[a:b]), ok=np.array(self.ok[a:b]),
                        reason=np.array(self.reason[a:b], dtype=str), head=np.stack(self.head[a:b]),
                        pose=np.stack(self.pose[a:b]), ms=np.array(json.dumps(self.ms[a:b])),
                        video=np.array(json.dumps(self.video[a:b])),
                        neutral=np.asarray(self.neutral if self.neutral is not None else np.zeros((0, 3))),
                        source_skipped=np.array(json.dumps(self.source_skipped)),
                        **(to_fields(self.state[1]) if self.state is not None else {}))
        self._saved = b

    @classmethod
    def load(cls, folder):
        """The saved chunks of an interrupted run, in order (a torn chunk cannot exist), and
        the tracker state saved with the last one. PipelineError when they are damaged."""
        from ..tracking.checkpoint import CheckpointError, from_fields

        log = cls(folder)
        for p in sorted(Path(folder).glob("track-*.npz")):
            try:
                if int(p.stem.split("-")[1]) != len(log):
                    raise ValueError(f"chunk {p.name} does not follow frame {len(log)}")
                with np.load(p, allow_pickle=False) as d:
                    lists = [d["index"].tolist(), d["timestamp"].tolist(), d["ok"].tolist(),
                             [str(x) for x in d["reason"]], list(d["head"]), list(d["pose"]), json.loads(str(d["ms"])),
                             json.loads(str(d["video"])) if "video" in d else [{} for _ in d["index"]]]
                    if len({len(x) for x in lists}) != 1:
                        raise ValueError(f"chunk {p.name} has lists of different lengths")
                    for lst, new in zip(log._lists(), lists):
                        lst += new
                    if d["neutral"].size:
                        log.neutral = d["neutral"].astype(np.float64)
                    log.source_skipped = json.loads(str(d["source_skipped"]))
                    log.state = (len(log), from_fields(d)) if "state" in d.files else None
            except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, CheckpointError) as exc:
                _fail(f"{folder}: the interrupted run's saved state is damaged ({exc}); run without "
                      "--resume to start over")
        log._saved = len(log)
        return log


# ------------------------------------------------------------------------- one take

def _progress(report, done, total, t0, what="frames"):
    if report:
        report(done, total, time.perf_counter() - t0, what)


def _config(spec, targets):
    from ..mesh import mesh_identity

    return {"recording": str(Path(spec.recording).resolve()) if Path(spec.recording).exists() else spec.recording,
            "method": spec.method, "options": spec.options, "neutral_frames": spec.neutral_frames,
            "filter": spec.filter, "face": spec.face, "shot_neutral": spec.shot_neutral,
            "targets": [{"name": t.name, "mesh": mesh_identity(t.V, t.F),
                         "scene": t.scene.describe() if t.scene is not None else None} for t in targets]}


def _morph_drive(spec, targets, heads, ok, neutral, log, fps):
    """{target name: {part index: (T_ok, K) weights}} for the targets the glb drives by their own
    ARKit morph targets (`--drive`: morphs, or auto where a target has them); PipelineError for
    --drive morphs on a target without them."""
    from ..arkit.rig import arkit_morphs, morph_weights

    drive = getattr(spec, "drive", "auto") or "auto"
    if drive == "deform":
        return {}
    found = {t.name: arkit_morphs(t.scene) for t in targets}
    if drive == "morphs":
        bad = [n for n, m in found.items() if not m]
        if bad:
            raise PipelineError(f"--drive morphs: target {bad[0]} has no morph targets named for the 52 ARKit "
                                "shapes (give it some with `o3dface rig`, or use --drive deform)")
    found = {n: m for n, m in found.items() if m}
    if not found:
        return {}
    from ..arkit.take import arkit_options, solve_take

    W = solve_take(heads, ok, neutral, np.stack(log.pose), np.array(log.timestamp), fps,
                   **arkit_options(spec.arkit)).weights[ok]
    return {n: morph_weights(m, W) for n, m in found.items()}


def _median_ms(ms_list):
    keys = list(dict.fromkeys(k for m in ms_list for k in m))
    return {k: round(float(np.median([m[k] for m in ms_list if k in m])), 3) for k in keys}


def run_take(spec, report=None):
    """Run one take; returns its summary dict (also written to OUT/run.json).

    spec : TakeSpec (or its dict).  report : callable(done, total, seconds, what) or None.
    Raises PipelineError for bad input before writing anything, and when another run holds
    the output folder (o3dface.take.lock) or no frame could be tracked (then a folder this run
    created is removed again; in an existing one only this run's partial state is).
    """
    from .. import atomic, resolve

    if isinstance(spec, dict):
        spec = TakeSpec(**{**spec, "targets": [TargetSpec(**t) for t in spec["targets"]],
                           "allow_roots": tuple(spec.get("allow_roots") or ())})
    out = Path(spec.out)
    if (out / "run.json").is_file() and not (spec.resume or spec.force):
        _fail(f"{out}: holds a finished take (run.json); pass --force to overwrite it, or --resume")
    # every reference the inputs make stays in their folders (or --allow-root), every write in `out`
    with resolve.allow_roots(spec.allow_roots), atomic.confine_writes(out):
        return _run_confined(spec, out, report)


def _run_confined(spec, out, report):
    created = not out.exists()
    formats, targets, rigs, src = prepare(spec)
    try:
        with folder_lock(out):
            if getattr(src, "kind", "") == "arkit-weights":       # a weights take: no tracking
                from ..arkit.take import run_weights_locked
                from .export import export_target, head_frames

                return run_weights_locked(spec, formats, targets, rigs, src, report, export_target, head_frames)
            return _run_locked(spec, formats, targets, rigs, src, report)
    except _NothingRead as exc:                   # no frame tracked: leave nothing behind
        if created:
            shutil.rmtree(out, ignore_errors=True)
        else:
            shutil.rmtree(out / PARTIAL, ignore_errors=True)
        _fail(str(exc))
    finally:
        src.close()


class _NothingRead(PipelineError):
    pass


def _run_locked(spec, formats, targets, rigs, src, report):
    from .. import atomic
    from ..tracking import FaceTracker

    out = Path(spec.out)
    partial = out / PARTIAL
    config = _config(spec, targets)
    t_start = time.perf_counter()
    resumed_from = 0
    if spec.resume and (partial / "config.json").is_file():
        try:
            old = json.loads((partial / "config.json").read_text())
        except (OSError, ValueError):
            old = None
        if old != json.loads(json.dumps(config)):
            _fail(f"{out}: the interrupted run there was made with other settings; run without --resume "
                  "to start over")
        log = TrackLog.load(partial)
        resumed_from = len(log)
    elif spec.resume and (out / "run.json").is_file():
        from ..safeio import load_json

        summary = load_json(out / "run.json", PipelineError, what="run summary")
        if not isinstance(summary, dict):
            _fail(f"{out / 'run.json'}: not a run summary; run with --force to start over")
        summary["resumed"] = "already complete"
        return summary
    else:
        _start_over(out, targets)
        atomic.write_json(partial / "config.json", config)
        log = TrackLog(partial)
    _drop_temp_files(out, targets)

    # -- capture + tracking ------------------------------------------------------------
    tracker = FaceTracker(filter=spec.filter, neutral_frames=spec.neutral_frames, shot_neutral=spec.shot_neutral,
                          face=spec.face if isinstance(spec.face, int) or spec.face == "largest" else None)
    if spec.seconds is not None:
        from ..capture.camera import limit_seconds

        src = limit_seconds(src, spec.seconds)
    if log.state is None:               # the performer as a person would choose (o3dface.tracking.people)
        from ..tracking.people import follow

        try:
            src, _ = follow(tracker, src, spec.face, spec.recording, spec.seconds)
        except ValueError as exc:
            _fail(str(exc))
    warmup = 0
    if log.state is not None:
        tracker.restore(log.state[1])            # exactly where the saved chunk ended
    elif log.neutral is not None:                # a chunk without state (an older o3dface)
        tracker.set_neutral(log.neutral)
        warmup = WARMUP
    try:
        total = len(src)
    except TypeError:                  # live sources and some streams have no length
        total = None
    t0 = time.perf_counter()
    state = tracker.checkpoint()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # skipped frames are counted and summarised
            for frame in src:
                if frame.index <= log.last_index:
                    if frame.index > log.last_index - warmup:
                        _track(tracker, frame, tracker.checkpoint())   # old chunks: warm up, keep the saved result
                    continue
                r = _track(tracker, frame, state)
                state = tracker.checkpoint()
                if tracker.neutral is not None and log.neutral is None:
                    log.neutral = tracker.neutral.copy()
                log.source_skipped = dict(src.skipped)
                log.add(r)
                log.state = (len(log), state)
                log.flush()
                _progress(report, len(log), total, t0)
        log.source_skipped = dict(src.skipped)   # frames skipped after the last one read count too
    finally:
        log.flush(force=True)          # Ctrl-C or a crash: keep every frame tracked so far
    fps = float(getattr(src, "fps", 30.0) or 30.0)
    ok = np.array(log.ok, bool)
    heads = np.stack(log.head).astype(np.float64) if len(log) else np.zeros((0, 468, 3))
    if not ok.any():
        n = len(log) + sum(log.source_skipped.values())
        what = f"no face was tracked in any of {n} frames" if len(log) else f"no frame could be read ({n} skipped"
        what += f" ({_reasons(log, src)})" if len(log) else f": {_reasons(log, src)})"
        raise _NothingRead(f"recording {spec.recording}: {what}; nothing written")
    neutral = log.neutral if log.neutral is not None else np.median(heads[ok], axis=0)
    disp = heads[ok] - neutral
    idx = np.array(log.index)[ok]
    times = np.array(log.timestamp)[ok]
    if len(times) > 1 and not np.all(np.diff(times) > 0):
        times = idx / fps                  # timestamps missing or not increasing: the frame rate

    # -- retarget + deform + export per target -----------------------------------------
    from .export import export_target, head_frames

    outputs, deform_ms, scales, exports, soft_used = {}, {}, {}, {}, {}
    drive = _morph_drive(spec, targets, heads, ok, neutral, log, fps)
    for t, rig in zip(targets, rigs):
        rig.set_source_neutral(neutral)
        scales[t.name] = round(float(rig.retargeter.scale), 5)
        soft_used[t.name] = rig.soft_in_use
        head = head_frames(rig, disp)
        t1 = time.perf_counter()
        for _ in head():               # one timed pass (the writers deform again as they stream)
            pass
        deform_ms[t.name] = round((time.perf_counter() - t1) * 1e3 / len(disp), 4)
        meta = {"target": t.name, "method": spec.method, "options": spec.options, "fps": fps,
                "recording": config["recording"]}
        outputs[t.name], exports[t.name] = export_target(t, head, times, idx, formats, out / t.name, out,
                                                         spec.glb_basis, meta, report, spec.resume,
                                                         take=spec.name or Path(spec.out).name,
                                                         morphs=drive.get(t.name))
    if "glb" in formats:               # the tracked source and the 38 for `o3dface view`
        from .viewdata import write_view_data

        write_view_data(out, neutral, heads[ok], times, targets, spec.glb_basis)
    if "csv" in formats:
        _write_frames_csv(out / "frames.csv", log, deform_ms)
    arkit = []
    if "arkit" in formats:              # the 52 ARKit weights: livelink.csv, arkit.json
        from ..arkit.take import arkit_options, solve_take, write_arkit_outputs

        arkit = write_arkit_outputs(out, solve_take(heads, ok, neutral, np.stack(log.pose), np.array(log.timestamp),
                                                    fps, **arkit_options(spec.arkit)))
    stage_ms = _median_ms([m for m, good in zip(log.ms, log.ok) if good])
    summary = {
        "format": "o3dface.run", "version": 1, "name": spec.name or out.name,
        "recording": config["recording"], "method": spec.method, "options": spec.options,
        "frames": len(log) + sum(log.source_skipped.values()), "tracked": int(ok.sum()),
        "skipped": _skipped(log), "fps": fps, "ms_median": stage_ms, "deform_ms": deform_ms,
        "resumed_from_frame": resumed_from, "seconds": round(time.perf_counter() - t_start, 3),
        "targets": {t.name: {"source": t.source, "vertices": len(t.V), "read_as": t.scene.describe(),
                             "outputs": outputs[t.name],
                             **exports[t.name]} for t in targets},
        "retarget_scale": scales, "soft": soft_used,
        "video": _video_summary(log),
    }
    save_fitted(targets)                                # the take is done: now the fit is kept
    if arkit:
        summary["arkit"] = arkit
    atomic.write_json(out / "run.json", summary)
    (partial / "config.json").unlink(missing_ok=True)   # first: a half-removed partial is never resumed
    shutil.rmtree(partial, ignore_errors=True)
    return summary


def _track(tracker, frame, before):
    """tracker.process(frame); a frame the tracker cannot handle (a degenerate fit on hostile
    input) is a failed frame with the reason, counted like the others, not the end of the take:
    the tracker is put back to `before` (its checkpoint before the frame), so the frame leaves
    no half-updated state behind."""
    from ..tracking import TrackResult

    try:
        return tracker.process(frame)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        tracker.restore(before)
        return TrackResult(ok=False, reason=f"tracking error ({type(exc).__name__}: {str(exc)[:60]})",
                           index=int(frame.index), timestamp=float(frame.timestamp))


def _start_over(out, targets):
    """A fresh run in an old folder: first drop what would make it look complete or mixed
    (run.json, the partial state, this run's targets' frame files and animations)."""
    (out / "run.json").unlink(missing_ok=True)
    shutil.rmtree(out / PARTIAL, ignore_errors=True)
    for p in (out / "view.json", out / "source" / "source.glb"):      # `o3dface view`'s (viewdata.py)
        p.unlink(missing_ok=True)
    for t in targets:
        for p in (out / t.name / "frames").glob("frame_*.*") if (out / t.name / "frames").is_dir() else ():
            if p.suffix in (".obj", ".ply"):
                p.unlink()
        for ending in (".npz", ".glb", ".usdc"):
            (out / t.name / f"{t.name}{ending}").unlink(missing_ok=True)
        shutil.rmtree(out / t.name / f"{t.name}.clips", ignore_errors=True)     # USD value clips


def _drop_temp_files(out, targets):
    """Remove the temp files (o3dface.atomic's '.<name>.<random>.tmp<ending>') a killed writer
    left in the folders a take writes to; never a finished name, never another folder's files
    (--out may be a folder that holds other things)."""
    folders = [out, out / PARTIAL, out / "source"] + [out / t.name / sub for t in targets for sub in ("", "frames", f"{t.name}.clips")]
    for d in folders:
        for p in d.glob(".*.tmp*") if d.is_dir() else ():
            p.unlink(missing_ok=True)


def _skipped(log):
    out = dict(log.source_skipped)
    for good, reason in zip(log.ok, log.reason):
        if not good:
            out[reason or "failed"] = out.get(reason or "failed", 0) + 1
    return out


def _video_summary(log):
    """Shots, cuts, face sizes and frames without the performer, for run.json (issue 13)."""
    v = log.video
    sizes = [e.get("face_px", 0) for e, ok in zip(v, log.ok) if ok and e.get("face_px")]
    return {"shots": 1 + max([e.get("shot", 0) for e in v] or [0]),
            "cuts_at_frames": [k for k, e in zip(log.index, v) if "cut" in e.get("flags", "").split()],
            "face_px_median": round(float(np.median(sizes)), 1) if sizes else None,
            "performer_not_in_view": sum(r.startswith("performer not in view") for r in log.reason)}


def _reasons(log, src):
    sk = _skipped(log)
    return ", ".join(f"{k}: {v}" for k, v in sk.items()) or "no frames"


CSV_COLUMNS = ["frame", "timestamp", "ok", "reason", "face_px", "shot", "flags", "tx_mm", "ty_mm", "tz_mm",
               "qw", "qx", "qy", "qz"]


def _quat(R):
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return (w, x, y, z) if w >= 0 else (-w, -x, -y, -z)


def _write_frames_csv(path, log, deform_ms):
    from ..export import write_csv

    stages = list(dict.fromkeys(k for m in log.ms for k in m))
    rows = []
    for i in range(len(log)):
        # the timestamp to the microsecond, not write_csv's 6 significant digits (which lose
        # the frame rate after 1000 s, and all of it for a stream's clock-time stamps)
        r = {"frame": log.index[i], "timestamp": repr(round(float(log.timestamp[i]), 6)), "ok": log.ok[i],
             "reason": log.reason[i]}
        r.update(log.video[i])
        P = log.pose[i]
        if log.ok[i] and np.all(np.isfinite(P)):
            r.update(zip(("tx_mm", "ty_mm", "tz_mm"), P[:3, 3].tolist()))
            r.update(zip(("qw", "qx", "qy", "qz"), _quat(P[:3, :3])))
        r.update({f"ms_{k}": v for k, v in log.ms[i].items()})
        if deform_ms and log.ok[i]:
            r.update({f"ms_deform_{k}": v for k, v in deform_ms.items()})
        rows.append(r)
    cols = CSV_COLUMNS + [f"ms_{k}" for k in stages] + [f"ms_deform_{k}" for k in (deform_ms or {})]
    return write_csv(path, rows, cols)
