"""What the viewer page is told about a take folder: its characters and its frames.

    info = describe_take("takes/t1")      # a plain dict, sent to the page as JSON

A take still being written (`o3dface retarget` running into the folder) has no run.json yet:
its frames come from the run's saved tracking chunks (.o3dface-partial/track-*.npz) and it
has no characters until the run ends; the page asks again every few seconds.

info = {"name", "complete": bool, "fps", "notes": [str],
        "source": {"glb": relative path, "controls": (38, 3)} | None,
        "targets": [{"name", "glb", "controls" (38, 3) | None}],
        "control_names": [38 str],
        "frames": {"frame", "timestamp", "ok", "reason", "face_px", "shot", "flags", "anim_t": lists}}

`anim_t` is each frame's time in the characters' animation: a retargeted frame's own key
time; a skipped frame holds the last retargeted one (the first retargeted one before any).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

__all__ = ["describe_take", "TakeError", "MAX_JSON_BYTES"]

MAX_JSON_BYTES = 16 << 20          # run.json / view.json / frames.csv larger than this are refused
PARTIAL = ".o3dface-partial"


class TakeError(ValueError):
    """The folder is not a take the viewer can show (one message, CLI exit 2)."""


def _read_json(path):
    try:
        if path.stat().st_size > MAX_JSON_BYTES:
            raise TakeError(f"{path}: larger than {MAX_JSON_BYTES >> 20} MB")
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise TakeError(f"{path}: not readable JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise TakeError(f"{path}: not a JSON object")
    return doc


def _safe_rel(root, rel):
    """`rel` (a path written inside the take) if it names a regular file inside `root`, else None."""
    if not isinstance(rel, str) or not rel or "\\" in rel or "\0" in rel or rel.startswith("/"):
        return None
    parts = rel.split("/")
    if any(p in ("", ".", "..") for p in parts):
        return None
    p = (root / rel).resolve()
    try:
        p.relative_to(root.resolve())
    except ValueError:
        return None
    return rel if p.is_file() else None


def _controls(v):
    try:
        P = np.asarray(v, np.float64)
    except (TypeError, ValueError):
        return None
    return P.round(7).tolist() if P.shape == (38, 3) and np.isfinite(P).all() else None


def _rows_csv(path):
    try:
        if path.stat().st_size > MAX_JSON_BYTES:
            raise TakeError(f"{path}: larger than {MAX_JSON_BYTES >> 20} MB")
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise TakeError(f"{path}: not a readable frames.csv ({exc})") from None
    out = {k: [] for k in ("frame", "timestamp", "ok", "reason", "face_px", "shot", "flags")}
    for r in rows:
        try:
            out["frame"].append(int(r["frame"]))
            out["timestamp"].append(float(r["timestamp"]))
            out["ok"].append(r["ok"].strip() in ("1", "True", "true"))
        except (KeyError, TypeError, ValueError):
            raise TakeError(f"{path}: a row without frame, timestamp and ok ({dict(r)})"[:300]) from None
        out["reason"].append((r.get("reason") or "")[:200])
        out["face_px"].append(_num(r.get("face_px")))
        out["shot"].append(int(_num(r.get("shot"))))
        out["flags"].append((r.get("flags") or "")[:200])
    return out


def _num(x):
    try:
        v = float(x)
    except (TypeError, ValueError):
        return 0.0
    return v if np.isfinite(v) else 0.0


def _rows_partial(folder):
    """The frames a running take has tracked so far (its saved chunks)."""
    out = {k: [] for k in ("frame", "timestamp", "ok", "reason", "face_px", "shot", "flags")}
    for p in sorted(folder.glob("track-*.npz")):
        try:
            with np.load(p, allow_pickle=False) as d:
                idx, ts, ok, reason = d["index"], d["timestamp"], d["ok"], d["reason"]
                video = json.loads(str(d["video"])) if "video" in d.files else [{} for _ in idx]
        except (OSError, ValueError, KeyError, EOFError) as exc:
            raise TakeError(f"{p}: a damaged tracking chunk ({exc})") from None
        for i in range(len(idx)):
            v = video[i] if i < len(video) and isinstance(video[i], dict) else {}
            out["frame"].append(int(idx[i]))
            out["timestamp"].append(float(ts[i]))
            out["ok"].append(bool(ok[i]))
            out["reason"].append(str(reason[i])[:200])
            out["face_px"].append(_num(v.get("face_px")))
            out["shot"].append(int(_num(v.get("shot"))))
            out["flags"].append(str(v.get("flags", ""))[:200])
    return out


def _anim_times(rows, fps):
    """Each row's time in the animation (see the module docstring), as the runner keys it."""
    ok = np.array(rows["ok"], bool)
    ts = np.array(rows["timestamp"], np.float64)
    idx = np.array(rows["frame"], np.float64)
    if not ok.any():
        return [0.0] * len(ok)
    t = ts[ok]
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        t = idx[ok] / fps
    key = np.full(len(ok), np.nan)
    key[ok] = t - t[0]
    last = 0.0
    for i in range(len(key)):            # a skipped frame holds the last retargeted one
        if np.isnan(key[i]):
            key[i] = last
        else:
            last = key[i]
    return [round(float(x), 6) for x in key]


def describe_take(folder):
    """The take in `folder` as the viewer shows it (module docstring); TakeError if it is none."""
    root = Path(folder)
    if not root.is_dir():
        raise TakeError(f"{folder}: no such take folder")
    notes = []
    run = _read_json(root / "run.json") if (root / "run.json").is_file() else None
    view = _read_json(root / "view.json") if (root / "view.json").is_file() else None
    if (root / "frames.csv").is_file():
        rows = _rows_csv(root / "frames.csv")
    elif (root / PARTIAL).is_dir():
        rows = _rows_partial(root / PARTIAL)
        notes.append("the take is still being written: the frames tracked so far")
    elif run is None:
        raise TakeError(f"{folder}: not a take (no run.json, frames.csv or running retarget in it)")
    else:
        rows = {k: [] for k in ("frame", "timestamp", "ok", "reason", "face_px", "shot", "flags")}
        notes.append("no frames.csv in the take (made without csv in --formats): no status strip")
    fps = _num((run or {}).get("fps")) or 30.0
    unread = int(_num((run or {}).get("frames"))) - len(rows["frame"])
    if rows["frame"] and unread > 0:
        notes.append(f"{unread} frames of the recording could not be read: not on the strip (run.json's skipped)")
    targets, source = [], None
    if run is not None:
        vt = (view or {}).get("targets") if isinstance((view or {}).get("targets"), dict) else {}
        for name, t in (run.get("targets") or {}).items():
            outs = t.get("outputs") if isinstance(t, dict) else None
            glb = next((o for o in outs or [] if isinstance(o, str) and o.endswith(".glb")), None)
            if glb is None:
                notes.append(f"{name}: no .glb in the take (add glb to --formats)")
                continue
            if _safe_rel(root, glb) is None:
                notes.append(f"{name}: {glb} is missing or outside the take")
                continue
            c = _controls((vt.get(name) or {}).get("controls")) if isinstance(vt.get(name), dict) else None
            targets.append({"name": str(name)[:100], "glb": glb, "controls": c})
        s = (view or {}).get("source")
        if isinstance(s, dict) and _safe_rel(root, s.get("glb")):
            source = {"glb": s["glb"], "controls": _controls(s.get("controls"))}
        else:
            notes.append("no source/source.glb (a take made before `o3dface view`): the performer is not "
                         "shown; run the take again to see it")
    names = (view or {}).get("control_names")
    return {"name": str((run or {}).get("name") or root.resolve().name)[:200], "complete": run is not None,
            "fps": fps, "notes": notes, "source": source, "targets": targets,
            "control_names": [str(n)[:60] for n in names][:38] if isinstance(names, list) else [],
            "frames": {**rows, "anim_t": _anim_times(rows, fps)}}
