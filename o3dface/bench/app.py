"""`o3dface bench app`: the app's frame rate and memory over a long playback (a soak test).

Runs the real app in a subprocess, `o3dface app --measure SECONDS --report-memory`, in a real
window (on the screen in $DISPLAY, or on a virtual Xvfb screen this command starts and stops),
with the embedded sample recording tracked live and both sample targets (or `--synthetic`:
the sample expressions on the source mesh, no tracking). The app samples its own resident
memory (RSS, /proc) every 5 s; this command prints the frame rate and the memory after
warm-up and at the end, and writes everything as JSON.

    o3dface bench app --seconds 600                       # the 10-minute soak
    o3dface bench app --seconds 60 --renderer cpu --json out/bench-app.json

Numbers: fps = 1000 / median interval between shown frames (after the first 5); growth = RSS
at the end minus RSS at the first sample after `--warmup` seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

__all__ = ["main", "run_app"]


def _parser():
    p = argparse.ArgumentParser(prog="o3dface bench app", description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=120.0, help="how long to play (default 120; the soak: 600)")
    p.add_argument("--warmup", type=float, default=60.0, help="seconds before memory growth is counted (default 60)")
    p.add_argument("--size", default="1280x800", help="window size (default 1280x800)")
    p.add_argument("--renderer", default="auto", choices=("auto", "scene", "cpu"))
    p.add_argument("--synthetic", action="store_true", help="the sample expressions, no tracking")
    p.add_argument("--paused", action="store_true", help="open paused (an idle window)")
    p.add_argument("--json", help="also write the app's full report here (atomically)")
    return p


def run_app(seconds, size="1280x800", renderer="auto", synthetic=False, paused=False, extra=()):
    """Run `o3dface app --measure` in a subprocess; returns its summary dict (the JSON line).

    Starts Xvfb (screen a little larger than `size`) when there is no DISPLAY.
    """
    from o3dface.cli import UserError

    w, h = (int(x) for x in size.lower().split("x"))
    env = dict(os.environ)
    xvfb = None
    if not env.get("DISPLAY"):
        from apps.launch import start_xvfb

        xvfb, display = start_xvfb(f"{w + 64}x{h + 64}x24")
        if xvfb is None:
            raise UserError("no screen (DISPLAY is not set) and Xvfb did not start: install xvfb, or run under xvfb-run -a")
        env["DISPLAY"] = display
    cmd = [sys.executable, "-m", "o3dface", "app", "--measure", str(seconds), "--report-memory", "--size", size,
           "--renderer", renderer, *(["--synthetic"] if synthetic else []), *(["--paused"] if paused else []), *extra]
    try:
        r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=seconds + 600)
    finally:
        if xvfb is not None:
            xvfb.terminate()
            xvfb.wait(10)
    lines = [x for x in r.stdout.splitlines() if x.startswith("{")]
    if r.returncode != 0 or not lines:
        tail = (r.stderr.strip().splitlines() or ["no output"])[-1]
        raise UserError(f"the app exited with code {r.returncode} and no report: {tail}")
    out = json.loads(lines[-1])
    out["exit_code"] = r.returncode
    return out


def main(argv=None):
    from apps.actions import memory_report
    from o3dface.cli import UserError

    args = _parser().parse_args(argv)
    if args.seconds <= 0:
        raise UserError(f"--seconds must be > 0, got {args.seconds}")
    t0 = time.time()
    s = run_app(args.seconds, args.size, args.renderer, args.synthetic, args.paused)
    mem = memory_report([tuple(x) for x in s["memory"]["samples"]], warmup_s=args.warmup)
    s["memory"] = mem
    what = "sample expressions (synthetic)" if args.synthetic else "sample recording, tracked live"
    print(f"o3dface bench app: {args.seconds:.0f} s, {args.size}, renderer {s['renderer']}, {what}, "
          f"targets: {', '.join(s['targets'])}{' (paused)' if args.paused else ''}")
    print(f"  frames shown {s['frames_shown']}, {s['fps']} fps (median frame interval "
          f"{s['median_frame_interval_ms']} ms); deform {s['median_deform_ms_all_targets']} ms, "
          f"shade/draw {s['median_render_ms_all_views']} ms, tracking {s['median_tracking_ms']} ms")
    if mem.get("samples"):
        print(f"  memory (RSS): {mem['samples'][0][1]:.0f} MB at start, {mem['after_warmup_mb']:.0f} MB at "
              f"{mem['warmup_s']:.0f} s, {mem['end_mb']:.0f} MB at the end: growth {mem['growth_mb']} MB after "
              f"warm-up ({mem['growth_mb_per_min']} MB/min); exit code {s['exit_code']}")
    s["wall_s"] = round(time.time() - t0, 1)
    if args.json:
        from o3dface import atomic

        atomic.write_json(args.json, s)
    return 0
