"""`o3dface bench app`: the app's frame rate and memory over a long playback (a soak test).

Runs the real app in a subprocess, `o3dface app --measure SECONDS --report-memory`, in a real
window (on the screen in $DISPLAY, or on a virtual Xvfb screen this command starts and stops),
with the embedded sample recording tracked live and both sample targets (or `--synthetic`:
the sample expressions on the source mesh, no tracking). The app samples its own resident
memory (RSS, /proc) every 5 s; this command prints the frame rate and the memory after
warm-up and at the end, and writes everything as JSON.

    o3dface bench app --seconds 600                       # the 10-minute soak
    o3dface bench app --seconds 60 --renderer cpu --json out/bench-app.json
    o3dface bench app --seconds 60 --subdivide 3           # target-a Loop-subdivided: 191k vertices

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

from pathlib import Path

__all__ = ["main", "run_app", "subdivided_target"]


def subdivided_target(n, folder):
    """App arguments for target-a Loop-subdivided n times, written to `folder` (a .ply and its
    correspondences: the sample ones moved to the nearest vertices, so no fit is needed)."""
    from dataclasses import replace

    import open3d as o3d

    from o3dface.bench.common import meshes
    from o3dface.correspondence import load_correspondences, save_correspondences
    from o3dface.sample import correspondences_path

    m = meshes(n)[-1]
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(m["V"]), o3d.utility.Vector3iVector(m["F"]))
    ply, corr = folder / f"target-a-loop{n}.ply", folder / f"target-a-loop{n}.correspondences.json"
    o3d.io.write_triangle_mesh(str(ply), mesh)
    base = load_correspondences(Path(str(correspondences_path("target-a"))))
    save_correspondences(corr, replace(base, target_vertices=m["controls"], target_identity=None, dense=None),
                         target=(m["V"], m["F"]))
    return ["--target", str(ply), "--correspondences", str(corr)]


def _parser():
    p = argparse.ArgumentParser(prog="o3dface bench app", description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=120.0, help="how long to play (default 120; the soak: 600)")
    p.add_argument("--warmup", type=float, default=60.0, help="seconds before memory growth is counted (default 60)")
    p.add_argument("--size", default="1280x800", help="window size (default 1280x800)")
    p.add_argument("--renderer", default="auto", choices=("auto", "scene", "cpu"))
    p.add_argument("--backend", default="auto", choices=("auto", "opengl", "vulkan"),
                   help="Filament's graphics API, passed to the app (see o3dface app --help)")
    p.add_argument("--synthetic", action="store_true", help="the sample expressions, no tracking")
    p.add_argument("--target", action="append", default=[], help="a target mesh for the app (repeatable; "
                   "default: the two sample targets); its correspondences are fitted if it has none")
    p.add_argument("--subdivide", type=int, default=0, metavar="N",
                   help="instead: target-a Loop-subdivided N times (1: 12k, 2: 48k, 3: 191k vertices), "
                        "with its sample correspondences moved to the nearest vertices")
    p.add_argument("--paused", action="store_true", help="open paused (an idle window)")
    p.add_argument("--json", help="also write the app's full report here (atomically)")
    p.add_argument("--max-rss-mb", type=float, help="stop the app early when its RSS passes this")
    p.add_argument("--min-available-mb", type=float, default=3000.0,
                   help="stop the app early when the machine has less memory available (default 3000)")
    return p


def _proc_mb(path, key):
    """The `key` line of a /proc file (a size in kB) in MB, or None where there is none."""
    try:
        with open(path) as f:
            for line in f:
                if line.startswith(key):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def _rss_mb(pid):
    return _proc_mb(f"/proc/{pid}/status", "VmRSS:")


def _available_mb():
    return _proc_mb("/proc/meminfo", "MemAvailable:")


def run_app(seconds, size="1280x800", renderer="auto", synthetic=False, paused=False, extra=(), backend="auto",
            max_rss_mb=None, min_available_mb=None, every_s=5.0):
    """Run `o3dface app --measure` in a subprocess; returns its summary dict (the JSON line).

    Starts Xvfb (screen a little larger than `size`) when there is no DISPLAY. Samples the
    app's RSS itself every `every_s` (`watch`: [(s, MB)]), and stops it early (`stopped`: why)
    when its RSS passes max_rss_mb or the machine's available memory falls below
    min_available_mb, so a leaking driver cannot take the machine down.
    """
    from o3dface.cli import UserError

    w, h = (int(x) for x in size.lower().split("x"))
    env = dict(os.environ)
    xvfb = None
    if not env.get("DISPLAY"):
        from o3dface.app.launch import start_xvfb

        xvfb, display = start_xvfb(f"{w + 64}x{h + 64}x24")
        if xvfb is None:
            raise UserError("no screen (DISPLAY is not set) and Xvfb did not start: install xvfb, or run under xvfb-run -a")
        env["DISPLAY"] = display
    cmd = [sys.executable, "-m", "o3dface", "app", "--measure", str(seconds), "--report-memory", "--size", size,
           "--renderer", renderer, "--backend", backend, *(["--synthetic"] if synthetic else []), *(["--paused"] if paused else []), *extra]
    import tempfile

    watch, stopped = [], None
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=err, text=True)
        t0 = time.time()
        try:
            while proc.poll() is None:
                time.sleep(min(every_s, 1.0))
                now = time.time() - t0
                if watch and now - watch[-1][0] < every_s:
                    continue
                rss, avail = _rss_mb(proc.pid), _available_mb()
                if rss is not None:
                    watch.append((round(now, 1), round(rss, 1)))
                if max_rss_mb and rss and rss > max_rss_mb:
                    stopped = f"stopped after {now:.0f} s: the app's RSS reached {rss:.0f} MB (--max-rss-mb {max_rss_mb})"
                elif min_available_mb and avail is not None and avail < min_available_mb:
                    stopped = (f"stopped after {now:.0f} s: the machine had {avail:.0f} MB available "
                               f"(--min-available-mb {min_available_mb})")
                if stopped:
                    proc.terminate()
                    proc.wait(30)
                    break
                if now > seconds + 600:
                    stopped = "stopped: the app did not finish"
                    proc.kill()
                    break
        finally:
            if proc.poll() is None:
                proc.kill()
            if xvfb is not None:
                xvfb.terminate()
                xvfb.wait(10)
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    lines = [x for x in stdout.splitlines() if x.startswith("{")]
    if not lines and stopped is None:
        tail = (stderr.strip().splitlines() or ["no output"])[-1]
        raise UserError(f"the app exited with code {proc.returncode} and no report: {tail}")
    summary = json.loads(lines[-1]) if lines else {"renderer": renderer, "frames_shown": None, "fps": None,
                                                   "median_frame_interval_ms": None, "targets": [],
                                                   "memory": {"samples": []}}
    summary.update(exit_code=proc.returncode, watch=watch, stopped=stopped)
    return summary


def main(argv=None):
    from o3dface.app.actions import memory_report
    from o3dface.cli import UserError

    args = _parser().parse_args(argv)
    if args.seconds <= 0:
        raise UserError(f"--seconds must be > 0, got {args.seconds}")
    if not 0 <= args.subdivide <= 4:
        raise UserError(f"--subdivide must be 0 to 4, got {args.subdivide}")
    if args.subdivide and args.target:
        raise UserError("--subdivide makes its own target: give it or --target, not both")
    import tempfile

    tmp = tempfile.TemporaryDirectory(prefix="o3dface-bench-app-")   # removed when this returns
    extra = [a for t in args.target for a in ("--target", t)]
    if args.subdivide:
        extra = subdivided_target(args.subdivide, Path(tmp.name))
    t0 = time.time()
    s = run_app(args.seconds, args.size, args.renderer, args.synthetic, args.paused, extra=extra, backend=args.backend,
                max_rss_mb=args.max_rss_mb, min_available_mb=args.min_available_mb)
    samples = s["memory"]["samples"] or s["watch"]          # the app's own, or ours if it was stopped
    mem = memory_report([tuple(x) for x in samples], warmup_s=args.warmup)
    s["memory"] = mem
    if s["stopped"]:
        print(f"o3dface bench app: {s['stopped']}; memory below is from {len(samples)} samples up to then")
    what = "sample expressions (synthetic)" if args.synthetic else "sample recording, tracked live"
    print(f"o3dface bench app: {args.seconds:.0f} s, {args.size}, renderer {s['renderer']}, backend {s.get('backend')}, {what}, "
          f"targets: {', '.join(s['targets'])}{' (paused)' if args.paused else ''}")
    if s["frames_shown"] is not None:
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
