"""Many takes: manifests (data_schema/manifest.schema.json), folders of recordings, local or Dask runs."""

from __future__ import annotations

import os
import re
from pathlib import Path

from ..atomic import safe_name
from ..export.gltf.basis import BASES
from .spec import (DEFAULT_FORMATS, MANIFEST_FORMAT, PipelineError, TakeSpec, TargetSpec, _fail, check_formats,
                   check_method)
from .runner import run_take

# ------------------------------------------------------------------------- many takes

class _ManifestError(PipelineError):
    """A manifest refused by the bounded JSON reader: its message starts with 'manifest '."""

    def __init__(self, msg):
        super().__init__(f"manifest {msg}")


def _take_from_doc(doc, where, base, out, defaults, resolver=None, allow_devices=False, allow_out_anywhere=False,
                   manifest_defaults=()):
    """A TakeSpec of one take object. resolver: the manifest's o3dface.resolve.Resolver (its
    recordings, targets and correspondences must lie beside it, see `_ref`); None for takes made
    from paths typed on the command line (made absolute against the current folder)."""
    if not isinstance(doc, dict):
        _fail(f"{where}: must be an object")
    _check_keys(doc, TAKE_KEYS, where)
    d = {**defaults, **doc}
    if d.get("recording") is None:
        _fail(f"{where}: has no 'recording'")
    _check_take_values(d, where)
    rec = _recording(d["recording"], where, resolver if "recording" in doc else None, allow_devices)
    targets = d.get("targets")
    if not isinstance(targets, list) or not targets:
        _fail(f"{where}: 'targets' must be a non-empty list")
    # targets typed on the command line (in `defaults`) are absolute already; the manifest's are its own
    own = resolver if "targets" in doc or "targets" in manifest_defaults else None
    tspecs = []
    for j, t in enumerate(targets):
        if isinstance(t, str):
            t = {"target": t}
        if not isinstance(t, dict) or not isinstance(t.get("target"), str):
            _fail(f"{where}: target {j} must be a name, a path or an object with 'target'")
        for key in ("correspondences", "name", "part", "up", "forward"):
            if t.get(key) is not None and not isinstance(t[key], str):
                _fail(f"{where}: target {j}: '{key}' must be a string")
        if t.get("unit") is not None and (isinstance(t["unit"], bool) or not isinstance(t["unit"], (str, int, float))):
            _fail(f"{where}: target {j}: 'unit' must be mm per unit or one of 'mm', 'cm', 'm', 'in'")
        _check_keys(t, TARGET_KEYS, f"{where}: target {j}")
        for key in ("up", "forward"):
            if t.get(key) is not None and not re.fullmatch(r"[+-]?[XYZxyz]", t[key]):
                _fail(f"{where}: target {j}: '{key}' must be one of +X, -X, +Y, -Y, +Z, -Z, got {t[key]!r}")
        tgt = t["target"]
        from ..sample import TARGET_NAMES

        if tgt not in TARGET_NAMES:
            tgt = _ref(tgt, "target", f"{where}: target {j}", own)
        c = t.get("correspondences")
        if c is not None:
            c = _ref(c, "correspondences", f"{where}: target {j}", own)
        tname = safe_name(t["name"], "target") if t.get("name") else None
        tspecs.append(TargetSpec(tgt, c, tname, t.get("part"), t.get("unit"), t.get("up"), t.get("forward")))
    name = safe_name(d.get("name") or Path(rec).stem, "take")
    take_out = d.get("out")
    if take_out:
        take_out = Path(take_out) if Path(take_out).is_absolute() else out / take_out   # an output: under --out
        real, root = os.path.realpath(take_out), os.path.realpath(out)
        if not allow_out_anywhere and not (real == root or real.startswith(root.rstrip(os.sep) + os.sep)):
            _fail(f"{where}: 'out' {d['out']!r} lies outside --out {out} (to {real}); pass --allow-out-anywhere "
                  "to write there")
        take_out = Path(take_out)                      # absolute (as written: messages show it)
    else:
        take_out = out / name
    formats = d.get("formats", DEFAULT_FORMATS)
    if isinstance(formats, str):
        formats = formats.split(",")
    try:                                   # cheap checks here, before any take is sent anywhere
        check_formats(formats)
        check_method(d.get("method"), d.get("options") or {})
        if d.get("glb_basis") is not None and d["glb_basis"] not in BASES:
            _fail(f"unknown glTF basis {d['glb_basis']!r}; known: {', '.join(BASES)}")
        if d.get("controls") is not None and d["controls"] not in ("38", "dense"):
            _fail(f"unknown controls {d['controls']!r}; known: 38, dense")
    except PipelineError as exc:
        _fail(f"{where}: {exc}")
    return TakeSpec(str(rec), tspecs, str(take_out), method=str(d["method"]) if d.get("method") is not None else None,
                    options=dict(d.get("options") or {}), formats=tuple(formats), name=name,
                    neutral_frames=int(d.get("neutral_frames", 10)), filter=bool(d.get("filter", True)),
                    glb_basis=str(d.get("glb_basis", "auto")), controls=str(d.get("controls", "38")))


def _ref(ref, kind, where, resolver):
    """An absolute path for a path inside a manifest (checked by its resolver: beside the
    manifest or under --allow-root), or for one typed on the command line (resolver None:
    made absolute against the current folder)."""
    if resolver is None:
        return os.path.abspath(ref)
    from ..resolve import RefusedReference

    try:
        return str(resolver.path(ref, kind, must_exist=False))
    except RefusedReference as exc:
        _fail(f"{where}: {kind} {exc.ref!r:.80} is refused: {exc.why}")


def _recording(rec, where, resolver, allow_devices):
    from ..capture import SourceError, parse_device

    if rec == "sample":
        return rec
    try:
        device = parse_device(rec)
    except SourceError as exc:
        _fail(f"{where}: {exc}")
    if device is not None or str(rec).lower().startswith("camera:"):    # camera:N / camera:FILE (a live camera)
        if resolver is not None and not allow_devices:
            _fail(f"{where}: recording {rec!r} is a device; a manifest may not open a camera (give it on the "
                  "command line, --recording, or pass --allow-devices)")
        return rec
    return _ref(rec, "recording", where, resolver)


_TAKE_VALUES = {  # key: (accepted type, what the message says), as in data_schema/manifest.schema.json
    "recording": (str, "a string"), "name": (str, "a string"), "out": (str, "a string"),
    "method": (str, "a string"), "options": (dict, "an object"), "formats": ((list, str), "a list of formats"),
    "neutral_frames": (int, "an integer >= 0"), "filter": (bool, "true or false"),
    "glb_basis": (str, "a string"),
    "controls": (str, "a string"),
}


SETTING_KEYS = ("targets", "method", "options", "formats", "neutral_frames", "filter", "glb_basis", "controls")
TAKE_KEYS = ("recording", "name", "out") + SETTING_KEYS
TARGET_KEYS = ("target", "correspondences", "name", "part", "unit", "up", "forward")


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


def load_manifest(path, out, defaults=None, allow_devices=False, allow_out_anywhere=False):
    """TakeSpecs of a manifest JSON (data_schema/manifest.schema.json); paths in it are
    relative to its folder (symlinks followed) and must stay in it (o3dface.resolve; more
    folders with resolve.allow_roots, --allow-root); a take's `out` must lie inside `out`
    unless `allow_out_anywhere`; a device recording needs `allow_devices`. Every path in the
    specs is absolute. PipelineError with one message for a malformed file."""
    from ..resolve import Resolver
    from ..safeio import load_json

    path = Path(os.path.abspath(path))
    out = os.path.abspath(out)
    doc = load_json(path, _ManifestError, max_bytes=64 * 2**20, what="manifest")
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
    r = Resolver(path)
    specs = [_take_from_doc(t, f"manifest {path}: take {i}", Path(r.root), Path(out), d0, r, allow_devices,
                            allow_out_anywhere, tuple(doc.get("defaults") or ())) for i, t in enumerate(takes)]
    _check_distinct_outputs(specs, f"manifest {path}")
    return specs


def _check_distinct_outputs(specs, where):
    """PipelineError when two takes resolve to one output folder ('o' and 'x/../o', or a
    symlink to it): they would write into each other."""
    seen = {}
    for i, s in enumerate(specs):
        key = os.path.realpath(os.path.abspath(s.out))
        if key in seen:
            j = seen[key]
            _fail(f"{where}: takes {j} and {i} write to one folder ({specs[j].out} and {s.out} are both {key})")
        seen[key] = i


def takes_from_folder(folder, out, defaults):
    """One TakeSpec per recording in `folder` (sub-folders and files open_source reads)."""
    from ..capture import LANDMARK_ENDINGS, VIDEO_ENDINGS

    endings = {".bag", ".mkv", *LANDMARK_ENDINGS, *VIDEO_ENDINGS}
    folder, out = Path(os.path.abspath(folder)), os.path.abspath(out)
    entries = sorted(p for p in folder.iterdir()
                     if not p.name.startswith(".") and (p.is_dir() or p.suffix.lower() in endings))
    if not entries:
        _fail(f"{folder}: no recordings in this folder (sub-folders, .bag, .mkv, videos, landmark streams)")
    specs = [_take_from_doc({"recording": str(p), "name": p.stem}, f"{folder}", Path(folder), Path(out), defaults)
             for p in entries]
    _check_distinct_outputs(specs, str(folder))       # take.npz and take/ share a name
    return specs


def _run_take_dict(d):
    """Worker entry point (picklable): a summary dict, or {'name', 'error': one line}. No
    exception escapes: one take's failure, whatever it is, never stops the others."""
    try:
        return run_take(d)
    except PipelineError as exc:
        return {"name": d.get("name"), "error": str(exc)}
    except OSError as exc:        # this take's folder unwritable, its disk full: the other takes go on
        where = f": {exc.filename}" if exc.filename else ""
        return {"name": d.get("name"), "error": f"{exc.strerror or exc}{where}"}
    except (Exception, KeyboardInterrupt) as exc:    # a bug or a resource limit: still one line
        if isinstance(exc, KeyboardInterrupt):
            raise
        text = " ".join(str(exc).split()) or "no message"
        return {"name": d.get("name"), "error": f"{type(exc).__name__}: {text[:300]}"}


def _worker(d, conn):
    try:
        conn.send(_run_take_dict(d))
    except KeyboardInterrupt:     # Ctrl-C reaches the whole process group: the take saved its chunks
        conn.send({"name": d.get("name"), "error": "interrupted; continue with --resume"})
    finally:
        conn.close()


def _died(d, code):
    import signal

    how = f"signal {signal.Signals(-code).name}" if code is not None and code < 0 else f"exit code {code}"
    return {"name": d.get("name"), "error": f"its worker process died ({how}); the other takes went on"}


def _run_local(docs, jobs):
    """One spawned process per take, at most `jobs` at once; a worker that dies (a native
    crash, the OOM killer) fails its own take only. Yields in completion order."""
    import multiprocessing as mp
    from multiprocessing.connection import wait

    ctx = mp.get_context("spawn")
    pending, running = list(docs), {}
    try:
        while pending or running:
            while pending and len(running) < jobs:
                d = pending.pop(0)
                r, w = ctx.Pipe(duplex=False)
                p = ctx.Process(target=_worker, args=(d, w), daemon=True)
                p.start()
                w.close()
                running[r] = (p, d)
            for conn in wait(list(running)):
                p, d = running.pop(conn)
                try:
                    result = conn.recv()
                except (EOFError, OSError):
                    result = None
                conn.close()
                p.join()
                yield result if result is not None else _died(d, p.exitcode)
    finally:
        for p, _ in running.values():
            p.terminate()
            p.join()


def run_takes(specs, jobs=None, scheduler=None, report=None):
    """Run many takes: local processes (jobs, default the cores) or a Dask cluster at
    `scheduler` (one task per take). Yields summary dicts (with 'error' for a failed take)
    in completion order; every take is yielded once, whatever happens to the others."""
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
            which = {f.key: d for f, d in zip(futures, docs)}
            for fut in as_completed(futures, loop=client.loop):
                try:
                    yield fut.result()
                except Exception as exc:      # the worker died or the task was lost
                    yield {"name": which[fut.key].get("name"), "error": f"{type(exc).__name__}: {exc}"}
        finally:
            client.close()
        return
    jobs = max(1, int(jobs or os.cpu_count() or 1))
    if jobs == 1 or len(docs) == 1:
        for d in docs:
            yield _run_take_dict(d)
        return
    yield from _run_local(docs, min(jobs, len(docs)))
