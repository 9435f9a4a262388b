"""Run one take: track, retarget, deform, export; chunked tracking state for --resume."""

from __future__ import annotations

import json
import shutil
import time
import warnings
from pathlib import Path

import numpy as np

from .spec import CHUNK, PARTIAL, WARMUP, TakeSpec, TargetSpec, _fail, prepare

# ------------------------------------------------------------------------- tracking state

class TrackLog:
    """Per-frame tracking results, saved in atomic chunks under DIR/.o3dface-partial/."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.index, self.timestamp, self.ok, self.reason = [], [], [], []
        self.head, self.pose, self.ms = [], [], []
        self.neutral = None
        self.source_skipped = {}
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

    def __len__(self):
        return len(self.index)

    @property
    def last_index(self):
        return self.index[-1] if self.index else -1

    def flush(self, force=False):
        """Save the unsaved frames as one chunk when CHUNK are waiting (or `force`)."""
        from .. import atomic

        n = len(self) - self._saved
        if n <= 0 or (n < CHUNK and not force):
            return
        a, b = self._saved, len(self)
        atomic.save_npz(self.folder / f"track-{a:07d}.npz", index=np.array(self.index[a:b], np.int64),
                        timestamp=np.array(self.timestamp[a:b]), ok=np.array(self.ok[a:b]),
                        reason=np.array(self.reason[a:b], dtype=str), head=np.stack(self.head[a:b]),
                        pose=np.stack(self.pose[a:b]), ms=np.array(json.dumps(self.ms[a:b])),
                        neutral=np.asarray(self.neutral if self.neutral is not None else np.zeros((0, 3))),
                        source_skipped=np.array(json.dumps(self.source_skipped)))
        self._saved = b

    @classmethod
    def load(cls, folder):
        """The saved chunks of an interrupted run, in order (a torn chunk cannot exist)."""
        log = cls(folder)
        for p in sorted(Path(folder).glob("track-*.npz")):
            with np.load(p) as d:
                log.index += d["index"].tolist()
                log.timestamp += d["timestamp"].tolist()
                log.ok += d["ok"].tolist()
                log.reason += [str(s) for s in d["reason"]]
                log.head += list(d["head"])
                log.pose += list(d["pose"])
                log.ms += json.loads(str(d["ms"]))
                if d["neutral"].size:
                    log.neutral = d["neutral"].astype(np.float64)
                log.source_skipped = json.loads(str(d["source_skipped"]))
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
            "filter": spec.filter,
            "targets": [{"name": t.name, "mesh": mesh_identity(t.V, t.F),
                         "scene": t.scene.describe() if t.scene is not None else None} for t in targets]}


def _median_ms(ms_list):
    keys = list(dict.fromkeys(k for m in ms_list for k in m))
    return {k: round(float(np.median([m[k] for m in ms_list if k in m])), 3) for k in keys}


def run_take(spec, report=None):
    """Run one take; returns its summary dict (also written to OUT/run.json).

    spec : TakeSpec (or its dict).  report : callable(done, total, seconds, what) or None.
    Raises PipelineError for bad input before writing anything.
    """
    import sys

    from .. import atomic
    from ..tracking import FaceTracker

    if isinstance(spec, dict):
        spec = TakeSpec(**{**spec, "targets": [TargetSpec(**t) for t in spec["targets"]]})
    formats, targets, rigs, src = prepare(spec, report=lambda line: print(line, file=sys.stderr))
    try:                               # until the tracking loop's `with src` owns the source
        out = Path(spec.out)
        partial = out / PARTIAL
        config = _config(spec, targets)
        t_start = time.perf_counter()
        resumed_from = 0
        if spec.resume and (partial / "config.json").is_file():
            old = json.loads((partial / "config.json").read_text())
            if old != json.loads(json.dumps(config)):
                _fail(f"{out}: the interrupted run there was made with other settings; run without --resume "
                      "to start over")
            log = TrackLog.load(partial)
            resumed_from = len(log)
        elif spec.resume and (out / "run.json").is_file():
            summary = json.loads((out / "run.json").read_text())
            summary["resumed"] = "already complete"
            src.close()
            return summary
        else:
            _start_over(out, targets)
            atomic.write_json(partial / "config.json", config)
            log = TrackLog(partial)
        _drop_temp_files(out, targets)

        # -- capture + tracking ------------------------------------------------------------
        tracker = FaceTracker(filter=spec.filter, neutral_frames=spec.neutral_frames)
        if log.neutral is not None:
            tracker.set_neutral(log.neutral)
    except BaseException:
        src.close()
        raise
    try:
        total = len(src)
    except TypeError:                  # live sources and some streams have no length
        total = None
    t0 = time.perf_counter()
    try:
        with src, warnings.catch_warnings():
            warnings.simplefilter("ignore")      # skipped frames are counted and summarised
            for frame in src:
                if frame.index <= log.last_index:
                    if frame.index > log.last_index - WARMUP:
                        tracker.process(frame)   # resuming: warm the filter and ROI up, keep the saved result
                    continue
                r = tracker.process(frame)
                if tracker.neutral is not None and log.neutral is None:
                    log.neutral = tracker.neutral.copy()
                log.source_skipped = dict(src.skipped)
                log.add(r)
                log.flush()
                _progress(report, len(log), total, t0)
    finally:
        log.flush(force=True)          # Ctrl-C or a crash: keep every frame tracked so far
    fps = float(getattr(src, "fps", 30.0) or 30.0)
    ok = np.array(log.ok, bool)
    heads = np.stack(log.head).astype(np.float64) if len(log) else np.zeros((0, 468, 3))
    if not ok.any():
        _write_frames_csv(out / "frames.csv", log, None) if "csv" in formats else None
        _fail(f"recording {spec.recording}: no face was tracked in any of {len(log)} frames "
              f"({_reasons(log, src)})")
    neutral = log.neutral if log.neutral is not None else np.median(heads[ok], axis=0)
    disp = heads[ok] - neutral
    idx = np.array(log.index)[ok]
    times = np.array(log.timestamp)[ok]
    if len(times) > 1 and not np.all(np.diff(times) > 0):
        times = idx / fps                  # timestamps missing or not increasing: the frame rate

    # -- retarget + deform + export per target -----------------------------------------
    from .export import export_target, head_frames

    outputs, deform_ms, scales, exports = {}, {}, {}, {}
    for t, rig in zip(targets, rigs):
        rig.set_source_neutral(neutral)
        scales[t.name] = round(float(rig.retargeter.scale), 5)
        head = head_frames(rig, disp)
        t1 = time.perf_counter()
        for _ in head():               # one timed pass (the writers deform again as they stream)
            pass
        deform_ms[t.name] = round((time.perf_counter() - t1) * 1e3 / len(disp), 4)
        meta = {"target": t.name, "method": spec.method, "options": spec.options, "fps": fps,
                "recording": config["recording"]}
        outputs[t.name], exports[t.name] = export_target(t, head, times, idx, formats, out / t.name, out,
                                                         spec.glb_basis, meta, report, spec.resume)
    if "csv" in formats:
        _write_frames_csv(out / "frames.csv", log, deform_ms)
    stage_ms = _median_ms([m for m, good in zip(log.ms, log.ok) if good])
    summary = {
        "format": "o3dface.run", "version": 1, "name": spec.name or out.name,
        "recording": config["recording"], "method": spec.method, "options": spec.options,
        "frames": len(log) + sum(log.source_skipped.values()), "tracked": int(ok.sum()),
        "skipped": _skipped(log), "fps": fps, "ms_median": stage_ms, "deform_ms": deform_ms,
        "resumed_from_frame": resumed_from, "seconds": round(time.perf_counter() - t_start, 3),
        "targets": {t.name: {"source": t.source, "vertices": len(t.V), "outputs": outputs[t.name],
                             **exports[t.name]} for t in targets},
        "retarget_scale": scales,
    }
    atomic.write_json(out / "run.json", summary)
    shutil.rmtree(partial, ignore_errors=True)
    return summary


def _start_over(out, targets):
    """A fresh run in an old folder: first drop what would make it look complete or mixed
    (run.json, the partial state, this run's targets' frame files and animations)."""
    (out / "run.json").unlink(missing_ok=True)
    shutil.rmtree(out / PARTIAL, ignore_errors=True)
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
    folders = [out, out / PARTIAL] + [out / t.name / sub for t in targets for sub in ("", "frames", f"{t.name}.clips")]
    for d in folders:
        for p in d.glob(".*.tmp*") if d.is_dir() else ():
            p.unlink(missing_ok=True)


def _skipped(log):
    out = dict(log.source_skipped)
    for good, reason in zip(log.ok, log.reason):
        if not good:
            out[reason or "failed"] = out.get(reason or "failed", 0) + 1
    return out


def _reasons(log, src):
    sk = _skipped(log)
    return ", ".join(f"{k}: {v}" for k, v in sk.items()) or "no frames"


CSV_COLUMNS = ["frame", "timestamp", "ok", "reason", "tx_mm", "ty_mm", "tz_mm", "qw", "qx", "qy", "qz"]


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
