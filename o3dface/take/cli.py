"""The `o3dface retarget` command (see `o3dface.take` for what a take writes)."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from ..capture import SourceError, parse_device
from ..resolve import allow_roots
from . import __doc__ as _TAKE_DOC
from .manifest import load_manifest, run_takes, takes_from_folder
from .runner import run_take
from .spec import DEFAULT_FORMATS, FORMATS, PipelineError, TakeSpec, TargetSpec, check_formats, check_method

# ------------------------------------------------------------------------- command

def _parse_option(text):
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"option {text!r} must look like name=value")
    from ..safeio import SafeReadError, loads_json

    k, v = text.split("=", 1)
    try:
        return k.strip(), loads_json(v, "--option", SafeReadError)   # bounded: no NaN, 1e400, deep nesting
    except SafeReadError:
        return k.strip(), v


def _face(text):
    from ..tracking.people import parse_person

    if text in ("largest", "auto"):
        return text
    if text.isdigit() and int(text) >= 1:
        return int(text)
    if parse_person(text):
        return text.upper()
    raise argparse.ArgumentTypeError(f"{text!r} is not 'largest', 'auto', a number >= 1 or a person P1, P2, ... "
                                     "(o3dface faces CLIP lists them)")


def _seconds(text):
    try:
        x = float(text)
    except ValueError:
        x = float("nan")
    if not 0 < x < float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number of seconds")
    return x


def _parser():
    ap = argparse.ArgumentParser(prog="o3dface retarget", description=_TAKE_DOC.splitlines()[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--recording", help="a recording: image folder, .bag, .mkv, video, landmark stream; "
                                         "'sample' = the embedded sample (made on first use)")
    src.add_argument("--manifest", help="a manifest JSON of many takes, or a folder of recordings")
    src.add_argument("--camera", metavar="N|FILE", help="a live colour webcam (0, 1, ...; OpenCV), or a video file "
                                                       "played as a camera, looped; stop it with --seconds or Ctrl-C")
    ap.add_argument("--seconds", type=_seconds, metavar="S", help="stop after S seconds of frames (a camera's length)")
    ap.add_argument("--target", action="append", default=[], metavar="T",
                    help="target mesh file or sample name (target-a, target-b); repeat for several")
    ap.add_argument("--correspondences", action="append", default=[], metavar="C",
                    help="correspondence JSON per --target, in order (sample targets: optional)")
    for flag, text in (("--part", "the head part's name (default: found: the largest skin-like part near the top)"),
                       ("--unit", "mm per target unit, or mm, cm, m, in (default: glTF's metres, else guessed)"),
                       ("--up", "the target's up axis: +Y, -Z, ... (write --up=-Z for a minus) (default: glTF's +Y, else guessed)"),
                       ("--forward", "where the target's face looks: +Z, -Y, ... (default: glTF's +Z, else guessed)")):
        ap.add_argument(flag, action="append", default=[], metavar=flag[2:].upper(),
                        help=text + "; once for all targets or once per --target")
    ap.add_argument("--method", help="deformation method (default: o3dface.deform.DEFAULT, the convex "
                                         "Laplacian with surface fall-off)")
    ap.add_argument("--option", action="append", default=[], type=_parse_option, metavar="NAME=VALUE",
                    help="method option, e.g. affine=true, sigma=64, blend=smooth, weights=cotan")
    ap.add_argument("--controls", choices=("38", "dense"), default="38",
                    help="drive each target with the 38 named points (default) or with every source point "
                         "that has a correspondence (dense; fitted when the file has no dense list)")
    ap.add_argument("--soft", type=float, default=None, metavar="S",
                    help="smooth the tracked displacements over the tracking mesh first, (I + S L)^-1 "
                         "(0 = off; default off with the 38, 1 with --controls dense; 1-3 averages "
                         "tracker noise: `o3dface evaluate fit`)")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--formats", default=",".join(DEFAULT_FORMATS),
                    help=f"comma-separated, of {', '.join(FORMATS)} (default {','.join(DEFAULT_FORMATS)})")
    ap.add_argument("--glb-basis", choices=("auto", "frames", "pca"), default="auto",
                    help="glTF morph targets: one per frame (exact), or 114 principal components "
                         "(compact for long takes; the error left is in run.json); auto (default): "
                         "frames up to 114 frames, pca past that")
    ap.add_argument("--drive", choices=("auto", "deform", "morphs"), default="auto",
                    help="the glb: deform (moved vertices as new morph targets), morphs (an animation of the "
                         "target's own 52 ARKit-named morph targets, e.g. from `o3dface rig`, weights solved per "
                         "frame); auto (default): morphs where the target has them, else deform")
    ap.add_argument("--neutral-frames", type=int, default=10, help="frames whose median is the neutral (default 10)")
    ap.add_argument("--no-filter", action="store_true", help="turn off the tracker's landmark filter")
    ap.add_argument("--face", type=_face, metavar="auto|P2|largest|N",
                    help="the performer among several faces: auto (a first pass finds the frontal face that "
                         "talks and stays longest; a camera's first 3 s), a person found by `o3dface faces` "
                         "(P1, P2, ...), the largest, or the N-th from the left; default auto for a video "
                         "or camera, largest for the rest")
    ap.add_argument("--shot-neutral", choices=("keep", "refit"), default="keep",
                    help="colour only, after a shot cut: keep the first neutral (default; frames.csv marks "
                         "the shot) or refit it from the new shot's first frames (if each shot starts neutral)")
    ap.add_argument("--arkit-profile", metavar="JSON", help="--formats arkit: per-channel gain/offset/clamp/smoothing")
    ap.add_argument("--calibrate-neutral", type=int, default=0, metavar="N",
                    help="--formats arkit: the first N tracked frames' weights read as 0 (the resting face)")
    ap.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    ap.add_argument("--force", action="store_true", help="overwrite a finished take (its run.json) in --out")
    ap.add_argument("--allow-root", action="append", default=[], metavar="DIR",
                    help="references inside the inputs (textures, .mtl, buffers, a manifest's recordings and "
                         "targets) may also reach files under DIR (default: only beside the file; repeatable)")
    ap.add_argument("--allow-out-anywhere", action="store_true",
                    help="a manifest take's 'out' may lie outside --out")
    ap.add_argument("--allow-devices", action="store_true",
                    help="a manifest's recordings may be devices (webcam:N, realsense, azure-kinect)")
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
        if t.get("read_as"):
            print(f"  {name}: {t['read_as']}", file=out)
        print(f"  {name}: {', '.join(t['outputs'])}", file=out)
        g = t.get("glb")
        if g and g.get("drive") == "morphs":
            print(f"  {name}.glb: plays its own ARKit morph targets (--drive morphs)", file=out)
        elif g:
            err = "; ".join(f"{p} {e['max']:.3f} max, {e['mean']:.3f} mean" for p, e in g["error_mm"].items())
            print(f"  {name}.glb: {g['basis']} basis, {sum(g['targets'].values())} morph targets, "
                  f"error left (mm): {err}", file=out)
    if s.get("resumed_from_frame"):
        print(f"  resumed after {s['resumed_from_frame']} saved frames", file=out)


def main(argv=None):
    from ..cli import UserError

    args = _parser().parse_args(argv)
    formats = tuple(f.strip() for f in args.formats.split(",") if f.strip())
    options = dict(args.option)
    if args.correspondences and len(args.correspondences) != len(args.target):
        raise UserError(f"give one --correspondences per --target ({len(args.target)} targets, "
                        f"{len(args.correspondences)} correspondence files)")
    per = {}
    for key in ("part", "unit", "up", "forward"):
        vals = getattr(args, key)
        if len(vals) not in (0, 1, len(args.target)):
            raise UserError(f"give --{key} once for all targets or once per --target ({len(args.target)} targets, "
                            f"{len(vals)} --{key})")
        per[key] = vals
    # paths typed here resolve against the current folder, now, before any take goes to a worker
    from ..sample import TARGET_NAMES

    args.out = os.path.abspath(args.out)
    args.target = [t if t in TARGET_NAMES else os.path.abspath(t) for t in args.target]
    args.correspondences = [os.path.abspath(c) for c in args.correspondences]
    roots = tuple(os.path.abspath(r) for r in args.allow_root)
    tspecs = [TargetSpec(t, args.correspondences[i] if args.correspondences else None,
                         **{k: (v[i] if len(v) > 1 else v[0]) if v else None for k, v in per.items()})
              for i, t in enumerate(args.target)]
    bar = _Bar(args.quiet)
    try:
        check_formats(formats)
        check_method(args.method, options)
        if args.camera is not None:        # a device number, or a video file played as a camera
            cam = str(args.camera)
            args.recording = f"camera:{cam if cam.isdigit() else os.path.abspath(cam)}"
        if args.recording:
            rec = args.recording
            if rec != "sample" and parse_device(rec) is None and not rec.startswith("camera:"):
                rec = os.path.abspath(rec)
            spec = TakeSpec(rec, tspecs, args.out, args.method, options, formats,
                            name=Path(args.out).name, neutral_frames=args.neutral_frames,
                            filter=not args.no_filter, resume=args.resume, glb_basis=args.glb_basis, drive=args.drive,
                            controls=args.controls, soft=args.soft, face=args.face,
                            shot_neutral=args.shot_neutral, allow_roots=roots, force=args.force,
                            seconds=args.seconds,
                            arkit={k: v for k, v in (("profile", args.arkit_profile),
                                                     ("calibrate_neutral", args.calibrate_neutral)) if v})
            try:
                summary = run_take(spec, report=bar)
            except KeyboardInterrupt:
                print("interrupted: the frames tracked so far are saved; continue with --resume", file=sys.stderr)
                return 130
            _print_summary(summary)
            return 0
        defaults = {"options": options, "formats": list(formats),
                    "neutral_frames": args.neutral_frames, "filter": not args.no_filter,
                    "glb_basis": args.glb_basis, "controls": args.controls}
        if args.method is not None:
            defaults["method"] = args.method
        if tspecs:
            defaults["targets"] = [dict(t.__dict__) for t in tspecs]
        m = Path(args.manifest)
        if m.is_dir():
            if not tspecs:
                raise UserError("a folder of recordings needs --target (and --correspondences for mesh files)")
            specs = takes_from_folder(m, args.out, defaults)
        else:
            with allow_roots(roots):
                specs = load_manifest(m, args.out, defaults, allow_devices=args.allow_devices,
                                      allow_out_anywhere=args.allow_out_anywhere)
        for s in specs:
            s.resume, s.force, s.allow_roots = args.resume, args.force, roots
        failed = 0
        where = f"the Dask scheduler at {args.scheduler}" if args.scheduler else "local processes"
        print(f"{len(specs)} takes on {where}", file=sys.stderr)
        for k, s in enumerate(run_takes(specs, args.jobs, args.scheduler), 1):
            failed += "error" in s
            _print_summary(s)
            bar(k, len(specs), 1.0, "takes")
        if failed:
            print(f"{failed} of {len(specs)} takes failed", file=sys.stderr)
            return 2
        return 0
    except (PipelineError, SourceError) as exc:
        raise UserError(str(exc)) from None
