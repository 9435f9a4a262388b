"""`o3dface retarget`: headless capture -> tracking -> retargeting -> deformation -> export.

One take (a recording onto one or more targets):

    o3dface retarget --recording R --target T [--target T2 ...] [--correspondences C ...]
                     --method M [--option key=value ...] --out DIR [--formats obj,npz,glb,csv]

Many takes, from a manifest (data_schema/manifest.schema.json) or a folder of recordings
(every entry `o3dface.capture.open_source` reads is a take, all onto the --target list):

    o3dface retarget --manifest takes.json --out DIR [--jobs N]      # local processes
    o3dface retarget --manifest recordings/ --target T --out DIR --scheduler tcp://host:8786

Output of a take (DIR, or DIR/<take> for many):
    frames.csv                  per frame: tracking status and reason, head pose, ms per stage
    <target>/frames/frame_NNNNNN.obj|.ply   one mesh per tracked frame (N = recording frame)
    <target>/<target>.npz       all frames (o3dface.export.save_animation)
    <target>/<target>.glb       glTF 2.0: the target with morph targets and an animation
    run.json                    the summary, written last: its presence means "complete"
    .o3dface-partial/           tracking state in chunks while running (removed at the end)

Every file is written atomically. A run killed half-way leaves complete chunks and complete
frame files only; `--resume` keeps them and goes on from the last saved frame (the neutral is
kept; the tracker re-tracks the last WARMUP saved frames, dropping their results, so its
filter and face ROI are warm again; later frames match an uninterrupted run up to tracker noise).

Retargeting: displacements are measured from the performer's neutral (the tracker's median
of its first frames) in head space and mapped onto each target by the similarity s * R
between the performer's neutral control points and the target's (o3dface.retarget).

Thread role: `run_take` runs in a worker process (local pool or a Dask worker); it touches no
GUI and shares no state. Only `main` prints.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["TakeSpec", "TargetSpec", "run_take", "load_manifest", "takes_from_folder", "run_takes",
           "main", "FORMATS"]

FORMATS = ("obj", "ply", "npz", "glb", "csv")
DEFAULT_FORMATS = ("npz", "glb", "csv")
PARTIAL = ".o3dface-partial"
CHUNK = 50                      # frames per tracking chunk (what a kill can lose at most)
WARMUP = 10                     # saved frames re-tracked (results dropped) when resuming
MANIFEST_FORMAT = "o3dface.manifest"


class PipelineError(ValueError):
    """A take that cannot run, with a message that says why (becomes UserError in main)."""


@dataclass
class TargetSpec:
    """A target: a sample name ('target-a') or a mesh path, and its correspondence file
    (None: the sample's own file, for sample targets only)."""

    target: str
    correspondences: str | None = None
    name: str | None = None


@dataclass
class TakeSpec:
    """One recording onto its targets, written to `out`."""

    recording: str
    targets: list
    out: str
    method: str = "rbf"
    options: dict = field(default_factory=dict)
    formats: tuple = DEFAULT_FORMATS
    name: str | None = None
    neutral_frames: int = 10
    filter: bool = True
    resume: bool = False
    glb_basis: str = "frames"

    def to_dict(self):
        d = dict(self.__dict__)
        d["targets"] = [dict(t.__dict__) for t in self.targets]
        d["formats"] = list(self.formats)
        return d


# ------------------------------------------------------------------------- loading inputs

def _fail(msg):
    raise PipelineError(msg)


@dataclass
class LoadedTarget:
    name: str
    V: np.ndarray
    F: np.ndarray
    correspondences: object
    regions: np.ndarray | None
    source: str


def load_target_spec(spec):
    """Mesh + checked correspondences of a TargetSpec, or PipelineError with one message."""
    from .correspondence import CorrespondenceError, load_correspondences
    from .mesh import MeshError, load_mesh
    from .sample import TARGET_NAMES, correspondences_path, load_target

    regions = None
    if spec.target in TARGET_NAMES:
        t = load_target(spec.target)
        V, F, regions, name = t.V, t.F, t.regions, spec.target
        corr = spec.correspondences or str(correspondences_path(spec.target))
    else:
        try:
            V, F = load_mesh(spec.target)
        except MeshError as exc:
            _fail(f"target {exc}")
        name = Path(spec.target).stem
        corr = spec.correspondences
        if corr is None:
            _fail(f"target {spec.target}: needs a correspondence file (--correspondences), "
                  "made with `o3dface app` or MeshLab")
    try:
        c = load_correspondences(corr, target=(V, F))
    except CorrespondenceError as exc:
        _fail(f"correspondences {exc}")
    if not c.complete:
        _fail(f"correspondences {corr}: only {c.n_picked} of {len(c)} points are picked")
    return LoadedTarget(spec.name or name, V, F, c, regions, spec.target)


def check_method(method, options):
    from .deform import DEFORMERS

    if method not in DEFORMERS:
        _fail(f"unknown method {method!r}; known: {', '.join(sorted(DEFORMERS))}")
    if not isinstance(options, dict):
        _fail("method options must be an object of name: value")


def check_formats(formats):
    bad = [f for f in formats if f not in FORMATS]
    if bad:
        _fail(f"unknown output format {bad[0]!r}; known: {', '.join(FORMATS)}")
    return tuple(dict.fromkeys(formats))


def open_recording(path):
    from .capture import SourceError, open_source

    if str(path) == "sample":
        from .sample.recording import ensure_sample_recording

        path = ensure_sample_recording()
    try:
        return open_source(path)
    except SourceError as exc:
        _fail(f"recording {exc}" if str(path) not in str(exc) else str(exc))


def prepare(spec):
    """Everything a take needs that can fail on bad input, before any file is written."""
    formats = check_formats(spec.formats)
    if spec.glb_basis not in ("frames", "pca"):
        _fail(f"unknown glTF basis {spec.glb_basis!r}; known: frames, pca")
    check_method(spec.method, spec.options)
    if isinstance(spec.neutral_frames, bool) or not isinstance(spec.neutral_frames, int) or spec.neutral_frames < 0:
        _fail(f"neutral frames must be an integer >= 0 (--neutral-frames), got {spec.neutral_frames!r}")
    if not spec.targets:
        _fail("no target given (--target)")
    targets = [load_target_spec(t) for t in spec.targets]
    names = [t.name for t in targets]
    if len(set(names)) != len(names):
        _fail(f"two targets share the name {sorted({n for n in names if names.count(n) > 1})[0]!r}")
    # each deformer is built here (a bad option fails before anything is written); the
    # retargeting similarity is re-fitted to the performer's neutral once it is known
    from .tracking import canonical_mesh

    Vs, _ = canonical_mesh()
    rigs = [_rig(t, Vs, spec.method, spec.options) for t in targets]
    src = open_recording(spec.recording)
    return formats, targets, rigs, src


def _rig(t, source_neutral, method, options):
    from .retarget import TargetRig

    try:
        return TargetRig(t.name, t.V, t.F, t.correspondences, np.asarray(source_neutral, np.float64),
                         method=method, options=dict(options), regions=t.regions)
    except (TypeError, ValueError) as exc:
        _fail(f"method {method!r} on {t.name}: {exc}")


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
        from . import atomic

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
    from .mesh import mesh_identity

    return {"recording": str(Path(spec.recording).resolve()) if Path(spec.recording).exists() else spec.recording,
            "method": spec.method, "options": spec.options, "neutral_frames": spec.neutral_frames,
            "filter": spec.filter,
            "targets": [{"name": t.name, "mesh": mesh_identity(t.V, t.F)} for t in targets]}


def _median_ms(ms_list):
    keys = list(dict.fromkeys(k for m in ms_list for k in m))
    return {k: round(float(np.median([m[k] for m in ms_list if k in m])), 3) for k in keys}


def run_take(spec, report=None):
    """Run one take; returns its summary dict (also written to OUT/run.json).

    spec : TakeSpec (or its dict).  report : callable(done, total, seconds, what) or None.
    Raises PipelineError for bad input before writing anything.
    """
    from . import atomic
    from .export import save_animation, write_glb, write_mesh
    from .tracking import FaceTracker

    if isinstance(spec, dict):
        spec = TakeSpec(**{**spec, "targets": [TargetSpec(**t) for t in spec["targets"]]})
    formats, targets, rigs, src = prepare(spec)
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
    outputs, deform_ms, scales = {}, {}, {}
    for t, rig in zip(targets, rigs):
        rig.set_source_neutral(neutral)
        scales[t.name] = round(float(rig.retargeter.scale), 5)
        t1 = time.perf_counter()
        frames = np.stack([rig.deform(d) for d in disp])
        deform_ms[t.name] = round((time.perf_counter() - t1) * 1e3 / len(disp), 4)
        tdir = out / t.name
        files = []
        for ending in ("obj", "ply"):
            if ending in formats:
                t2 = time.perf_counter()
                for j, (k, V) in enumerate(zip(idx, frames), 1):
                    p = tdir / "frames" / f"frame_{k:06d}.{ending}"
                    if not (spec.resume and p.is_file()):
                        write_mesh(p, V, t.F)
                    if j % 25 == 0 or j == len(idx):
                        _progress(report, j, len(idx), t2, f"{t.name} .{ending}")
                files.append(str((tdir / "frames").relative_to(out)) + f"/frame_*.{ending}")
        meta = {"target": t.name, "method": spec.method, "options": spec.options, "fps": fps,
                "recording": config["recording"]}
        if "npz" in formats:
            files.append(str(save_animation(tdir / f"{t.name}.npz", t.V, t.F, frames, times, idx, meta).relative_to(out)))
        if "glb" in formats:
            files.append(str(write_glb(tdir / f"{t.name}.glb", t.V, t.F, frames, times, name=t.name,
                                       basis=spec.glb_basis).relative_to(out)))
        outputs[t.name] = files
    if "csv" in formats:
        _write_frames_csv(out / "frames.csv", log, deform_ms)
    stage_ms = _median_ms([m for m, good in zip(log.ms, log.ok) if good])
    summary = {
        "format": "o3dface.run", "version": 1, "name": spec.name or out.name,
        "recording": config["recording"], "method": spec.method, "options": spec.options,
        "frames": len(log) + sum(log.source_skipped.values()), "tracked": int(ok.sum()),
        "skipped": _skipped(log), "fps": fps, "ms_median": stage_ms, "deform_ms": deform_ms,
        "resumed_from_frame": resumed_from, "seconds": round(time.perf_counter() - t_start, 3),
        "targets": {t.name: {"source": t.source, "vertices": len(t.V), "outputs": outputs[t.name]} for t in targets},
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
        for ending in (".npz", ".glb"):
            (out / t.name / f"{t.name}{ending}").unlink(missing_ok=True)


def _drop_temp_files(out, targets):
    """Remove the temp files (o3dface.atomic's '.<name>.<random>.tmp<ending>') a killed writer
    left in the folders a take writes to; never a finished name, never another folder's files
    (--out may be a folder that holds other things)."""
    folders = [out, out / PARTIAL] + [out / t.name / sub for t in targets for sub in ("", "frames")]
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
    from .export import write_csv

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


# ------------------------------------------------------------------------- many takes

def _take_from_doc(doc, where, base, out, defaults):
    if not isinstance(doc, dict):
        _fail(f"{where}: must be an object")
    _check_keys(doc, TAKE_KEYS, where)
    d = {**defaults, **doc}
    if d.get("recording") is None:
        _fail(f"{where}: has no 'recording'")
    _check_take_values(d, where)
    rec = Path(d["recording"])
    rec = rec if rec.is_absolute() or ":" in str(rec) else base / rec
    targets = d.get("targets")
    if not isinstance(targets, list) or not targets:
        _fail(f"{where}: 'targets' must be a non-empty list")
    tspecs = []
    for j, t in enumerate(targets):
        if isinstance(t, str):
            t = {"target": t}
        if not isinstance(t, dict) or not isinstance(t.get("target"), str):
            _fail(f"{where}: target {j} must be a name, a path or an object with 'target'")
        for key in ("correspondences", "name"):
            if t.get(key) is not None and not isinstance(t[key], str):
                _fail(f"{where}: target {j}: '{key}' must be a string")
        tgt = t["target"]
        from .sample import TARGET_NAMES

        if tgt not in TARGET_NAMES and not Path(tgt).is_absolute():
            tgt = str(base / tgt)
        c = t.get("correspondences")
        if c is not None and not Path(c).is_absolute():
            c = str(base / c)
        tspecs.append(TargetSpec(tgt, c, t.get("name")))
    name = str(d.get("name") or rec.stem)
    take_out = d.get("out")
    take_out = Path(take_out) if take_out else out / name
    if not take_out.is_absolute() and d.get("out"):
        take_out = base / take_out
    formats = d.get("formats", DEFAULT_FORMATS)
    if isinstance(formats, str):
        formats = formats.split(",")
    return TakeSpec(str(rec), tspecs, str(take_out), method=str(d.get("method", "rbf")),
                    options=dict(d.get("options") or {}), formats=tuple(formats), name=name,
                    neutral_frames=int(d.get("neutral_frames", 10)), filter=bool(d.get("filter", True)),
                    glb_basis=str(d.get("glb_basis", "frames")))


_TAKE_VALUES = {  # key: (accepted type, what the message says), as in data_schema/manifest.schema.json
    "recording": (str, "a string"), "name": (str, "a string"), "out": (str, "a string"),
    "method": (str, "a string"), "options": (dict, "an object"), "formats": ((list, str), "a list of formats"),
    "neutral_frames": (int, "an integer >= 0"), "filter": (bool, "true or false"),
    "glb_basis": (str, "a string"),
}


SETTING_KEYS = ("targets", "method", "options", "formats", "neutral_frames", "filter", "glb_basis")
TAKE_KEYS = ("recording", "name", "out") + SETTING_KEYS


def _check_keys(doc, known, where):
    """PipelineError for a key the manifest does not define (a typo would be silently ignored)."""
    unknown = [k for k in doc if k not in known]
    if unknown:
        _fail(f"{where}: unknown key {unknown[0]!r}; known: {', '.join(known)}")


def _check_take_values(d, where):
    """PipelineError for a take value of the wrong type (a manifest is JSON: anything goes)."""
    for key, (kind, what) in _TAKE_VALUES.items():
        v = d.get(key)
        if v is None:
            continue
        ok = isinstance(v, kind) and not (kind is int and isinstance(v, bool))
        if key == "neutral_frames":
            ok = ok and v >= 0
        if key == "formats" and isinstance(v, list):
            ok = all(isinstance(f, str) for f in v)
        if not ok:
            _fail(f"{where}: '{key}' must be {what}, got {v!r}")


def load_manifest(path, out, defaults=None):
    """TakeSpecs of a manifest JSON (data_schema/manifest.schema.json); paths in it are
    relative to its folder. PipelineError with one message for a malformed file."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        _fail(f"manifest {path}: no such file")
    except (OSError, UnicodeDecodeError) as exc:
        _fail(f"manifest {path}: cannot be read ({exc})")
    except json.JSONDecodeError as exc:
        _fail(f"manifest {path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})")
    if not isinstance(doc, dict) or doc.get("format") != MANIFEST_FORMAT:
        _fail(f"manifest {path}: not an o3dface manifest (expected \"format\": \"{MANIFEST_FORMAT}\")")
    if doc.get("version") != 1:
        _fail(f"manifest {path}: unsupported version {doc.get('version')!r} (this o3dface reads version 1)")
    takes = doc.get("takes")
    if not isinstance(takes, list) or not takes:
        _fail(f"manifest {path}: 'takes' must be a non-empty list")
    if not isinstance(doc.get("defaults") or {}, dict):
        _fail(f"manifest {path}: 'defaults' must be an object")
    _check_keys(doc.get("defaults") or {}, SETTING_KEYS, f"manifest {path}: defaults")
    d0 = {**(defaults or {}), **(doc.get("defaults") or {})}
    specs = [_take_from_doc(t, f"manifest {path}: take {i}", path.parent, Path(out), d0) for i, t in enumerate(takes)]
    names = [s.out for s in specs]
    if len(set(names)) != len(names):
        _fail(f"manifest {path}: two takes write to one folder ({sorted({n for n in names if names.count(n) > 1})[0]})")
    return specs


def takes_from_folder(folder, out, defaults):
    """One TakeSpec per recording in `folder` (sub-folders and files open_source reads)."""
    from .capture import LANDMARK_ENDINGS, VIDEO_ENDINGS

    endings = {".bag", ".mkv", *LANDMARK_ENDINGS, *VIDEO_ENDINGS}
    entries = sorted(p for p in Path(folder).iterdir()
                     if not p.name.startswith(".") and (p.is_dir() or p.suffix.lower() in endings))
    if not entries:
        _fail(f"{folder}: no recordings in this folder (sub-folders, .bag, .mkv, videos, landmark streams)")
    return [_take_from_doc({"recording": str(p), "name": p.stem}, f"{folder}", Path(folder), Path(out), defaults)
            for p in entries]


def _run_take_dict(d):
    """Worker entry point (picklable): a summary dict, or {'error': message}."""
    try:
        return run_take(d)
    except PipelineError as exc:
        return {"name": d.get("name"), "error": str(exc)}
    except OSError as exc:        # this take's folder unwritable, its disk full: the other takes go on
        where = f": {exc.filename}" if exc.filename else ""
        return {"name": d.get("name"), "error": f"{exc.strerror or exc}{where}"}


def run_takes(specs, jobs=None, scheduler=None, report=None):
    """Run many takes: a local process pool (jobs, default the cores) or a Dask cluster at
    `scheduler` (one task per take). Yields summary dicts (with 'error' for a failed take)
    in completion order."""
    docs = [s.to_dict() for s in specs]
    if scheduler:
        try:
            from distributed import Client, as_completed
        except ImportError:
            _fail("--scheduler needs dask.distributed: pip install 'o3dface[cluster]'")
        try:
            client = Client(scheduler, timeout="10s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            _fail(f"cannot reach the Dask scheduler at {scheduler} ({type(exc).__name__}: {exc})")
        try:
            futures = client.map(_run_take_dict, docs, pure=False, key=[f"o3dface-take-{d['name']}-{i}"
                                                                        for i, d in enumerate(docs)])
            for fut in as_completed(futures, loop=client.loop):
                yield fut.result()
        finally:
            client.close()
        return
    jobs = max(1, int(jobs or os.cpu_count() or 1))
    if jobs == 1 or len(docs) == 1:
        for d in docs:
            yield _run_take_dict(d)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed as done

    with ProcessPoolExecutor(max_workers=min(jobs, len(docs)), mp_context=mp.get_context("spawn")) as ex:
        futs = [ex.submit(_run_take_dict, d) for d in docs]
        for f in done(futs):
            yield f.result()


# ------------------------------------------------------------------------- command

def _parse_option(text):
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"option {text!r} must look like name=value")
    k, v = text.split("=", 1)
    try:
        return k.strip(), json.loads(v)
    except json.JSONDecodeError:
        return k.strip(), v


def _parser():
    ap = argparse.ArgumentParser(prog="o3dface retarget", description=__doc__.splitlines()[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--recording", help="a recording: image folder, .bag, .mkv, video, landmark stream; "
                                         "'sample' = the embedded sample (made on first use)")
    src.add_argument("--manifest", help="a manifest JSON of many takes, or a folder of recordings")
    ap.add_argument("--target", action="append", default=[], metavar="T",
                    help="target mesh file or sample name (target-a, target-b); repeat for several")
    ap.add_argument("--correspondences", action="append", default=[], metavar="C",
                    help="correspondence JSON per --target, in order (sample targets: optional)")
    ap.add_argument("--method", default="rbf", help="deformation method (default rbf)")
    ap.add_argument("--option", action="append", default=[], type=_parse_option, metavar="NAME=VALUE",
                    help="method option, e.g. affine=true, sigma=64, blend=smooth, weights=cotan")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--formats", default=",".join(DEFAULT_FORMATS),
                    help=f"comma-separated, of {', '.join(FORMATS)} (default {','.join(DEFAULT_FORMATS)})")
    ap.add_argument("--glb-basis", choices=("frames", "pca"), default="frames",
                    help="glTF morph targets: one per frame (exact; default) or 114 principal "
                         "components (compact for long takes)")
    ap.add_argument("--neutral-frames", type=int, default=10, help="frames whose median is the neutral (default 10)")
    ap.add_argument("--no-filter", action="store_true", help="turn off the tracker's landmark filter")
    ap.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    ap.add_argument("--jobs", type=int, help="local processes for many takes (default: the cores)")
    ap.add_argument("--scheduler", metavar="ADDRESS", help="run the takes on this Dask scheduler (tcp://host:8786)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    return ap


class _Bar:
    """A progress line on stderr (carriage return on a terminal, a few lines otherwise)."""

    def __init__(self, quiet):
        self.quiet, self.tty, self.last, self.step = quiet, sys.stderr.isatty(), 0.0, -1

    def __call__(self, done, total, seconds, what):
        if self.quiet:
            return
        rate = done / seconds if seconds > 0 else 0.0
        if total:
            frac = min(1.0, done / total)
            bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
            text = f"[{bar}] {done}/{total} {what}  {rate:.1f}/s"
            step = int(frac * 4)
        else:
            text, step = f"{done} {what}  {rate:.1f}/s", done // 100
        now = time.perf_counter()
        if self.tty and (now - self.last > 0.1 or done == total):
            print("\r" + text, end="\n" if done == total else "", file=sys.stderr, flush=True)
            self.last = now
        elif not self.tty and step != self.step:
            print(text, file=sys.stderr, flush=True)
            self.step = step
        if done == total:
            self.step = -1


def _print_summary(s, out=None):
    out = out or sys.stdout
    if "error" in s:
        print(f"{s.get('name')}: FAILED: {s['error']}", file=out)
        return
    sk = ", ".join(f"{k} {v}" for k, v in s["skipped"].items()) or "none"
    ms = ", ".join(f"{k} {v:.1f}" for k, v in s["ms_median"].items())
    dm = ", ".join(f"{k} {v:.3f}" for k, v in s["deform_ms"].items())
    print(f"{s['name']}: {s['frames']} frames, {s['tracked']} tracked, skipped: {sk}", file=out)
    print(f"  median ms per frame: {ms}; deform: {dm}", file=out)
    for name, t in s["targets"].items():
        print(f"  {name}: {', '.join(t['outputs'])}", file=out)
    if s.get("resumed_from_frame"):
        print(f"  resumed after {s['resumed_from_frame']} saved frames", file=out)


def main(argv=None):
    from .cli import UserError

    args = _parser().parse_args(argv)
    formats = tuple(f.strip() for f in args.formats.split(",") if f.strip())
    options = dict(args.option)
    if args.correspondences and len(args.correspondences) != len(args.target):
        raise UserError(f"give one --correspondences per --target ({len(args.target)} targets, "
                        f"{len(args.correspondences)} correspondence files)")
    tspecs = [TargetSpec(t, args.correspondences[i] if args.correspondences else None) for i, t in enumerate(args.target)]
    bar = _Bar(args.quiet)
    try:
        check_formats(formats)
        check_method(args.method, options)
        if args.recording:
            spec = TakeSpec(args.recording, tspecs, args.out, args.method, options, formats,
                            name=Path(args.out).name, neutral_frames=args.neutral_frames,
                            filter=not args.no_filter, resume=args.resume, glb_basis=args.glb_basis)
            try:
                summary = run_take(spec, report=bar)
            except KeyboardInterrupt:
                print("interrupted: the frames tracked so far are saved; continue with --resume", file=sys.stderr)
                return 130
            _print_summary(summary)
            return 0
        defaults = {"method": args.method, "options": options, "formats": list(formats),
                    "neutral_frames": args.neutral_frames, "filter": not args.no_filter,
                    "glb_basis": args.glb_basis}
        if tspecs:
            defaults["targets"] = [dict(t.__dict__) for t in tspecs]
        m = Path(args.manifest)
        if m.is_dir():
            if not tspecs:
                raise UserError("a folder of recordings needs --target (and --correspondences for mesh files)")
            specs = takes_from_folder(m, args.out, defaults)
        else:
            specs = load_manifest(m, args.out, defaults)
        for s in specs:
            s.resume = args.resume
        failed = 0
        where = f"the Dask scheduler at {args.scheduler}" if args.scheduler else "local processes"
        print(f"{len(specs)} takes on {where}", file=sys.stderr)
        for k, s in enumerate(run_takes(specs, args.jobs, args.scheduler), 1):
            failed += "error" in s
            _print_summary(s)
            bar(k, len(specs), 1.0, "takes")
        if failed:
            print(f"{failed} of {len(specs)} takes failed", file=sys.stderr)
            return 1
        return 0
    except PipelineError as exc:
        raise UserError(str(exc)) from None
