"""`o3dface bench deform --scale`: setup and frame time with 38 and 468 controls, 3k to 186k.

Meshes: target-a (2,994 vertices) and target-a Loop-subdivided twice and three times (46,758 and
186,254 vertices; --quick: once, 11,786). Controls: k = 38 (the sample correspondences) and
k = 468 (dense driving: the 38 plus well-spread face vertices,
o3dface.evaluate.quality.topology.dense_controls), on a subdivided mesh the vertices nearest
those. Methods: o3dface.deform.DEFAULT and the rbf with its defaults. One BLAS thread, the
median of the frames of the 100-frame motion (20 with --quick) and one setup per cell; the
Laplacian's solver (CHOLMOD when scikit-sparse imports, else SuperLU) and whether the response
is stored sparse are in the table. Writes <out>/bench-deform-scale.csv.
"""

from __future__ import annotations

import time

import numpy as np

FIELDS = ("mesh", "vertices", "k", "method", "setup_s", "setup_runs", "setup_steps", "frame_ms", "frames",
          "solver", "sparse_fill", "sparse_error")


def _meshes(max_subdiv, quick):
    from o3dface.bench.common import meshes

    ms = [m for m in meshes(max_subdiv) if m["mesh"] != "target-b"]
    keep = {"target-a", "target-a/loop1"} if quick else {"target-a", "target-a/loop2", "target-a/loop3"}
    return [m for m in ms if m["mesh"] in keep]


def run(quick=False, frames=None, log=print, controls=None, methods=None, repeat=1):
    """Rows (dicts with FIELDS), one per (mesh, k, method). controls : control counts to run
    (default 38 and 468); methods : 'default' and / or 'rbf'; repeat : setups per cell (median).
    setup_steps: the Laplacian's own breakdown (info['setup_times']: surface distance,
    assembly, factorisation, solve), seconds, of the last setup."""
    from scipy.spatial import cKDTree

    from o3dface.bench.common import motion, time_frames
    from o3dface.deform import DEFAULT, make_deformer
    from o3dface.evaluate.quality.topology import dense_controls

    frames = frames or (20 if quick else 100)
    ms = _meshes(1 if quick else 3, quick)
    base = ms[0]
    dense, names = dense_controls(base["V"], base["F"], base["controls"])
    rows = []
    for m in ms:
        tree = cKDTree(m["V"])
        for k, ids0, nm in ((38, base["controls"], None), (468, dense, names)):
            if controls and k not in controls:
                continue
            ids = tree.query(base["V"][ids0])[1].astype(np.int64)
            Ds = motion(base["target"], ids0, frames)
            for key, label, (name, opts) in (("default", "default: " + DEFAULT[0], DEFAULT), ("rbf", "rbf", ("rbf", {}))):
                if methods and key not in methods:
                    continue
                kw = dict(opts)
                if nm is not None:
                    kw["control_names"] = nm
                runs = []
                for _ in range(max(1, repeat)):
                    d = None
                    t0 = time.perf_counter()
                    d = make_deformer(name, m["V"], m["F"], ids, **kw)
                    runs.append(time.perf_counter() - t0)
                setup = float(np.median(runs))
                steps = " ".join(f"{s[:-2]}={v:.2f}" for s, v in d.info.get("setup_times", {}).items())
                t = time_frames(d, Ds, 3.0)
                rows.append(dict(mesh=m["mesh"], vertices=len(m["V"]), k=k, method=label, setup_s=setup,
                                 setup_runs=" ".join(f"{r:.2f}" for r in runs), setup_steps=steps,
                                 frame_ms=float(np.median(t)) * 1e3, frames=len(t),
                                 solver=d.info.get("solver", "-"), sparse_fill=d.info.get("sparse_fill", 1.0),
                                 sparse_error=d.info.get("sparse_error", 0.0)))
                r = rows[-1]
                log(f"{r['mesh']:<14} {r['vertices']:>7} k={k:<3} {label:<20} setup {setup:8.2f} s  frame "
                    f"{r['frame_ms']:9.3f} ms  {r['solver']}  fill {r['sparse_fill']:.3f}  {steps}")
                del d
    return rows


def system_blas():
    """The BLAS library this process loaded for CHOLMOD (from /proc/self/maps; '?' elsewhere):
    the reference BLAS makes CHOLMOD's factorisation 2-3x slower than OpenBLAS (measured)."""
    try:
        with open("/proc/self/maps") as f:
            libs = {ln.split()[-1] for ln in f if "blas" in ln.lower() and "/" in ln}
    except OSError:
        return "?"
    libs = sorted(x for x in libs if "numpy" not in x and "scipy" not in x)
    return ", ".join(libs) or "none loaded"


def main(quick, out, frames=None, controls=None, methods=None, repeat=1):
    from pathlib import Path

    from o3dface.export import write_csv

    rows = run(quick, frames, controls=controls, methods=methods, repeat=repeat)
    print(f"system BLAS (CHOLMOD's): {system_blas()}")
    path = Path(out) / "bench-deform-scale.csv"
    write_csv(path, rows, list(FIELDS))
    print(f"wrote {path}")
    return 0
