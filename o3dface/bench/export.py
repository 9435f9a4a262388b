"""`o3dface bench export`: seconds, peak memory and file size of each writer on long takes.

Targets: the sample target-b (3,324 vertices) and target-b Loop-subdivided three times then
decimated to about 134k vertices (a scan-sized face). Motion: T frames of smooth control
displacements (sums of sines, up to 5 mm) on 38 farthest-point controls, deformed by 'rbf'.
Each cell runs in its own process with one BLAS thread (so its peak RSS is its own) and streams its frames to one
writer: the .glb of the scene (--glb-basis auto, and 'frames' for comparison), the NPZ
animation, USD, OBJ frames; 'legacy-glb' is the writer before streaming (every frame in
memory, o3dface.export.write_glb). `rss_before_mb` is the process before the writer runs
(mesh, deformer, motion), `peak_rss_mb` its peak over the whole cell.

    o3dface bench export [--quick] [--out bench-out]

Writes <out>/bench-export.csv atomically and prints the table.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

CELLS = [  # (mesh, frames, writer)
    ("3k", 174, "glb"), ("3k", 174, "glb-frames"), ("3k", 174, "legacy-glb"), ("3k", 174, "npz"),
    ("3k", 174, "usd"), ("3k", 174, "obj"),
    ("3k", 3000, "glb"), ("3k", 3000, "npz"), ("3k", 3000, "usd"),
    ("134k", 174, "glb"), ("134k", 174, "glb-frames"), ("134k", 174, "legacy-glb"), ("134k", 174, "npz"),
    ("134k", 174, "usd"),
    ("134k", 3000, "glb"), ("134k", 3000, "npz"), ("134k", 3000, "usd"),
]
QUICK = [c for c in CELLS if c[0] == "3k" and c[1] == 174]


def _parser():
    p = argparse.ArgumentParser(prog="o3dface bench export", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="the 3k target, 174 frames only")
    p.add_argument("--out", default="bench-out", help="folder for bench-export.csv and the files (default ./bench-out/)")
    p.add_argument("--cell", nargs=3, metavar=("MESH", "FRAMES", "WRITER"), help=argparse.SUPPRESS)
    return p


def mesh(name, cache):
    """(V, F) of a bench mesh (the 134k one cached as an npz in `cache`)."""
    from o3dface.sample import load_target

    t = load_target("target-b")
    if name == "3k":
        return t.V, t.F
    path = Path(cache) / "bench-export-134k.npz"
    if path.is_file():
        with np.load(path) as d:
            return d["V"], d["F"]
    import open3d as o3d

    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(t.V), o3d.utility.Vector3iVector(t.F.astype(np.int32)))
    m = m.subdivide_loop(3).simplify_quadric_decimation(target_number_of_triangles=266000)
    m.remove_unreferenced_vertices()
    V, F = np.asarray(m.vertices), np.asarray(m.triangles).astype(np.int64)
    from o3dface import atomic

    atomic.save_npz(path, V=V, F=F)
    return V, F


def motion(T, k=38, seed=0):
    """(T, k, 3) smooth control displacements in mm."""
    rng = np.random.default_rng(seed)
    f = rng.uniform(0.2, 2.0, (4, k, 3))
    ph = rng.uniform(0, 2 * np.pi, (4, k, 3))
    t = np.arange(T)[:, None, None, None] / 30.0
    return 1.25 * np.sin(2 * np.pi * f * t + ph).sum(axis=1)


def cell(mesh_name, T, writer, out):
    """Run one cell in this process; returns its row."""
    from o3dface.bench.common import farthest_point_controls
    from o3dface.deform import make_deformer
    from o3dface.mesh import Part, Scene

    out = Path(out)
    V, F = mesh(mesh_name, out)
    controls = farthest_point_controls(V)
    d = make_deformer("rbf", V, F, controls)
    D = motion(T)
    times = np.arange(T) / 30.0
    scene = Scene("bench", "npz", [Part("face", V, F, ids=np.arange(len(V)))], unit=1.0)

    def frames(chunk=32):
        for a in range(0, T, chunk):
            yield np.stack([d(x) for x in D[a:a + chunk]])

    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    path = out / f"bench-{mesh_name}-{T}-{writer}"
    t0 = time.perf_counter()
    info = {}
    if writer in ("glb", "glb-frames"):
        from o3dface.export.gltf import write_scene_glb

        path = path.with_suffix(".glb")
        info = write_scene_glb(path, scene, {0: frames}, times, basis="auto" if writer == "glb" else "frames")
    elif writer == "legacy-glb":
        from o3dface.export import write_glb

        path = path.with_suffix(".glb")
        write_glb(path, V, F, np.concatenate(list(frames())), times, basis="frames")
    elif writer == "npz":
        from o3dface.export import save_animation

        path = path.with_suffix(".npz")
        save_animation(path, V, F, frames, times)
    elif writer == "usd":
        from o3dface.export.usd import write_usd

        path = path.with_suffix(".usdc")
        write_usd(path, scene, {0: frames}, times)
    elif writer == "obj":
        from o3dface.export.meshes import SCENE_WRITERS
        from o3dface.mesh import vertex_normals

        path.mkdir(parents=True, exist_ok=True)
        for j, c in enumerate(x for ch in frames() for x in ch):
            SCENE_WRITERS[".obj"](path / f"frame_{j:06d}.obj",
                                  [{"name": "face", "V": c, "F": F, "normals": vertex_normals(c, F)}])
    else:
        raise ValueError(f"unknown writer {writer!r}")
    seconds = time.perf_counter() - t0
    size = sum(p.stat().st_size for p in path.iterdir()) if path.is_dir() else path.stat().st_size
    clips = path.parent / f"{path.stem}.clips"                # USD's value clips
    size += sum(p.stat().st_size for p in clips.iterdir()) if clips.is_dir() else 0
    err = next(iter(info.get("error_mm", {}).values()), {}) if info else {}
    return {"mesh": mesh_name, "vertices": len(V), "frames": T, "writer": writer, "basis": info.get("basis", ""),
            "seconds": round(seconds, 2), "rss_before_mb": round(rss0), "peak_rss_mb":
            round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024), "file_mb": round(size / 1e6, 1),
            "error_max_mm": err.get("max", ""), "error_mean_mm": err.get("mean", "")}


COLUMNS = ["mesh", "vertices", "frames", "writer", "basis", "seconds", "rss_before_mb", "peak_rss_mb", "file_mb",
           "error_max_mm", "error_mean_mm"]


def format_table(rows):
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(str(r.get(c, "")) for c in COLUMNS) + " |" for r in rows]
    return "\n".join(lines)


def main(argv=None):
    from o3dface.cli import UserError

    args = _parser().parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.cell:
        print(json.dumps(cell(args.cell[0], int(args.cell[1]), args.cell[2], out)))
        return 0
    # one BLAS thread per cell, as `bench deform`: on a shared machine a threaded BLAS spins
    # (the 3k pca cell took 9.6 s threaded, 2.2 s on one thread)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    rows = []
    for m, T, w in QUICK if args.quick else CELLS:
        r = subprocess.run([sys.executable, "-m", "o3dface", "bench", "export", "--out", str(out), "--cell", m, str(T), w],
                           capture_output=True, text=True, env=env)
        if r.returncode != 0:
            raise UserError(f"bench cell {m} {T} {w} failed: {r.stderr.strip().splitlines()[-1:]}")
        rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
        print(f"{m} {T} {w}: {rows[-1]['seconds']} s, peak {rows[-1]['peak_rss_mb']} MB, "
              f"{rows[-1]['file_mb']} MB", file=sys.stderr, flush=True)
        for p in out.glob(f"bench-{m}-{T}-{w}*"):
            if p.is_dir():
                import shutil

                shutil.rmtree(p)
            else:
                p.unlink()
    from o3dface.export import write_csv

    write_csv(out / "bench-export.csv", rows, COLUMNS)
    print(format_table(rows))
    print(f"\nwrote {out / 'bench-export.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
