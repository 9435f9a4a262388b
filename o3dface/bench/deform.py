"""`o3dface bench deform`: per-frame deformation time, the paper's Fig. 7 and beyond.

Meshes: the shipped sample targets target-a (2,994 vertices) and target-b (3,324), as in the
paper's Fig. 7, and target-a Loop-subdivided 1-3 times (about 12k, 48k, 190k vertices), so the
big meshes are still faces. Controls: the 38 vertices of the shipped sample correspondences
(o3dface/data/sample-correspondences-<target>.json); on a subdivided mesh the vertices nearest
to those. Motion: 100 frames cycling through the six sample expressions, each ramped
0 -> 1 -> 0 (sin), the control displacements of target.expression(expr, amount).

Measured side by side, one BLAS thread, median per frame (time.perf_counter per call):
  ours (every registered deformer, default options; rbf-regions also blend='none'),
  alternatives a user would pick instead: the RBF solved naively per frame, scipy's
  RBFInterpolator rebuilt per frame (thin-plate + linear, its default), the Laplacian system
  assembled and solved per frame (spsolve), the Laplacian prefactored once (SuperLU) and
  back-substituted per frame, Open3D's deform_as_rigid_as_possible (1 iteration),
  and the memory floor: one read of an n x 38 float32 matrix (the fastest of R.max() and
  ones @ R), which is what a precomputed response cannot beat.
Slow cells stop after a time budget (at least 3 frames, or 1 when one frame is longer than the
budget); the CSV says how many frames ran.

Writes <out>/bench-deform.csv and <out>/bench-deform.png atomically, prints the table.
"""

from __future__ import annotations

import argparse
import csv
import io
import os
import sys
import time

import numpy as np

from o3dface.bench.common import K_CONTROLS, meshes, motion, time_frames

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _parser():
    p = argparse.ArgumentParser(prog="o3dface bench deform", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="short run: the two sample targets and 12k vertices, 20 frames")
    p.add_argument("--out", default="bench-out", help="folder for bench-deform.csv and .png (default ./bench-out/)")
    p.add_argument("--frames", type=int, default=None, help="frames of motion (default 100, --quick 20)")
    p.add_argument("--max-subdiv", type=int, default=None, help="Loop subdivisions of target-a (default 3, --quick 1)")
    p.add_argument("--scale", action="store_true",
                   help="instead: setup and frame time with 38 and 468 controls at 3k, 47k and 186k vertices "
                        "(--quick: 3k and 12k), o3dface.bench.deform_scale")
    p.add_argument("--controls", type=int, nargs="+", choices=(38, 468), default=None,
                   help="--scale: only these control counts (default both)")
    p.add_argument("--methods", nargs="+", choices=("default", "rbf"), default=None,
                   help="--scale: only these methods (default both)")
    p.add_argument("--repeat", type=int, default=1,
                   help="--scale: set each deformer up this many times, report the median (default 1)")
    p.add_argument("--budget", type=float, default=None,
                   help="seconds per (mesh, method) before a slow cell stops early (default 3, --quick 0.5)")
    return p


def main(argv=None):
    from o3dface.cli import UserError

    args = _parser().parse_args(argv)
    if any(os.environ.get(v) != "1" for v in THREAD_VARS):
        # BLAS picks its thread count at import: rerun in a child with one BLAS thread
        import subprocess

        env = {**os.environ, **{v: "1" for v in THREAD_VARS}}
        argv = list(sys.argv[1:] if argv is None else argv)
        return subprocess.call([sys.executable, "-m", "o3dface", "bench", "deform", *argv], env=env)
    if args.scale:
        from o3dface.bench import deform_scale

        return deform_scale.main(args.quick, args.out, args.frames, controls=args.controls,
                                 methods=args.methods, repeat=args.repeat)
    frames = args.frames if args.frames is not None else (20 if args.quick else 100)
    subdiv = args.max_subdiv if args.max_subdiv is not None else (1 if args.quick else 3)
    budget = args.budget if args.budget is not None else (0.5 if args.quick else 3.0)
    if frames < 3 or not 0 <= subdiv <= 4:
        raise UserError("--frames must be at least 3 and --max-subdiv in 0..4")
    if not budget > 0:
        raise UserError(f"--budget must be a positive number of seconds, got {budget}")
    try:
        rows, traces = run(frames=frames, max_subdiv=subdiv, budget=budget, log=print)
    except MemoryError:
        raise UserError("out of memory; try a smaller --max-subdiv") from None
    csv_path, png_path = write_outputs(args.out, rows, traces)
    print(format_table(rows))
    print(f"\nwrote {csv_path} and {png_path}")
    return 0


# ----------------------------------------------------------------------------- methods

def _ours(name, **opts):
    def setup(m):
        from o3dface.deform import make_deformer

        kw = {"regions": m["regions"], **opts} if name == "rbf-regions" else opts
        return make_deformer(name, m["V"], m["F"], m["controls"], **kw)
    return setup


def _naive_rbf(m):
    from scipy.spatial.distance import cdist

    V, C = m["V"], m["V"][m["controls"]]

    def frame(D):
        p = np.linalg.solve(np.exp(-cdist(C, C) / 64.0), D)
        return V + np.exp(-cdist(V, C) / 64.0) @ p
    return frame


def _scipy_rbf(m):
    from scipy.interpolate import RBFInterpolator

    V, C = m["V"], m["V"][m["controls"]]
    return lambda D: V + RBFInterpolator(C, D)(V)


def _laplacian_system(m):
    import scipy.sparse as sp

    from o3dface.deform import make_deformer
    from o3dface.deform.laplacian import laplacian_matrix

    V, c = m["V"], m["controls"]
    n, k = len(V), len(c)
    w = make_deformer("laplacian", V, m["F"], c).options["w"] if n < 20000 else 10.0
    L = laplacian_matrix(V, m["F"], "convex")
    S = sp.coo_matrix((np.ones(k), (np.arange(k), c)), shape=(k, n)).tocsr()
    return L, S, w


def _laplacian_per_frame(m):
    from scipy.sparse.linalg import spsolve

    L, S, w = _laplacian_system(m)
    V = m["V"]

    def frame(D):
        A = (L.T @ L + (w * w) * (S.T @ S)).tocsc()
        return V + spsolve(A, (w * w) * (S.T @ D))
    return frame


def _laplacian_prefactored(m):
    from scipy.sparse.linalg import splu

    L, S, w = _laplacian_system(m)
    V = m["V"]
    lu = splu((L.T @ L + (w * w) * (S.T @ S)).tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
              options={"SymmetricMode": True})
    ST = (w * w) * S.T.tocsr()
    return lambda D: V + lu.solve(np.asarray(ST @ D))


def _arap(m):
    import open3d as o3d

    V, c = m["V"], m["controls"]
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(m["F"].astype(np.int32)))
    ids = o3d.utility.IntVector(c.astype(np.int32).tolist())

    def frame(D):
        out = mesh.deform_as_rigid_as_possible(ids, o3d.utility.Vector3dVector(V[c] + D), max_iter=1)
        return np.asarray(out.vertices)
    return frame


METHODS = [  # (label, kind, setup(mesh) -> callable(D) -> (n,3))
    ("rbf", "ours", _ours("rbf")),
    ("rbf-regions", "ours", _ours("rbf-regions")),
    ("rbf-regions blend=none", "ours", _ours("rbf-regions", blend="none")),
    ("laplacian", "ours", _ours("laplacian")),
    ("rbf solved per frame (naive)", "alternative", _naive_rbf),
    ("scipy RBFInterpolator per frame", "alternative", _scipy_rbf),
    ("laplacian assembled+spsolve per frame", "alternative", _laplacian_per_frame),
    ("laplacian prefactored (SuperLU) per frame", "alternative", _laplacian_prefactored),
    ("open3d ARAP 1 iteration", "alternative", _arap),
]


# ----------------------------------------------------------------------------- measuring

def _floor(n, reps):
    R = np.random.default_rng(0).random((n, K_CONTROLS), dtype=np.float32)
    ones = np.ones(n, np.float32)
    best = np.inf
    for f in (R.max, lambda: ones @ R):
        f()
        ts = []
        for _ in range(reps):
            t0 = time.perf_counter()
            f()
            ts.append(time.perf_counter() - t0)
        best = min(best, float(np.median(ts)))
    return best


def run(frames=100, max_subdiv=3, budget=3.0, log=print):
    """Measure every method on every mesh. Returns (rows: list of dict, traces: dict).

    traces[(mesh, method)] : (frames,) float64 seconds per frame (the Fig. 7 curves).
    """
    import open3d  # noqa: F401  (imports outside the timed setups)
    import scipy.interpolate  # noqa: F401
    import scipy.sparse.csgraph  # noqa: F401
    import scipy.sparse.linalg  # noqa: F401
    import scipy.spatial  # noqa: F401

    rows, traces = [], {}
    for m in meshes(max_subdiv):
        n = len(m["V"])
        Ds = motion(m["target"], m["base_controls"], frames)
        floor = _floor(n, 200 if n < 50000 else 40)
        log(f"{m['mesh']}: {n} vertices, controls from {m['controls_from']}, floor {floor * 1e3:.4f} ms")
        rows.append(dict(mesh=m["mesh"], vertices=n, method="floor: read n x 38 float32", kind="floor",
                         setup_ms=0.0, frame_ms=floor * 1e3, frame_p90_ms=floor * 1e3, frames=0, x_floor=1.0))
        for label, kind, setup in METHODS:
            reps = 5 if (kind == "ours" and n < 20000) else 1
            setups = []
            for _ in range(reps):
                t0 = time.perf_counter()
                fn = setup(m)
                setups.append(time.perf_counter() - t0)
            t = time_frames(fn, Ds, budget)
            traces[(m["mesh"], label)] = t
            med = float(np.median(t))
            rows.append(dict(mesh=m["mesh"], vertices=n, method=label, kind=kind,
                             setup_ms=float(np.median(setups)) * 1e3, frame_ms=med * 1e3,
                             frame_p90_ms=float(np.percentile(t, 90)) * 1e3, frames=len(t), x_floor=med / floor))
            log(f"  {label:<42} setup {rows[-1]['setup_ms']:10.2f} ms   frame {med * 1e3:10.4f} ms"
                f"   x{med / floor:8.2f} floor   ({len(t)} frames)")
            del fn
    return rows, traces


# ----------------------------------------------------------------------------- outputs

FIELDS = ("mesh", "vertices", "method", "kind", "setup_ms", "frame_ms", "frame_p90_ms", "frames", "x_floor")


def format_table(rows):
    lines = [f"{'mesh':<16} {'vertices':>8}  {'method':<42} {'setup ms':>10} {'frame ms':>10} {'x floor':>8}"]
    for r in rows:
        lines.append(f"{r['mesh']:<16} {r['vertices']:>8}  {r['method']:<42} {r['setup_ms']:>10.2f} "
                     f"{r['frame_ms']:>10.4f} {r['x_floor']:>8.2f}")
    return "\n".join(lines)


def write_outputs(out, rows, traces):
    from pathlib import Path

    from o3dface.atomic import atomic_path, write_text

    out = Path(out)
    buf = io.StringIO()
    w = csv.DictWriter(buf, FIELDS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{r[k]:.6g}" if isinstance(r[k], float) else r[k]) for k in FIELDS})
    csv_path = write_text(out / "bench-deform.csv", buf.getvalue())
    png_path = out / "bench-deform.png"
    fig = plot(rows, traces)
    with atomic_path(png_path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return csv_path, png_path


def plot(rows, traces):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(14, 5.5))
    ours = [label for label, kind, _ in METHODS if kind == "ours"]
    colors = dict(zip([label for label, _, _ in METHODS], plt.cm.tab10.colors))
    for mesh, style in (("target-a", "-"), ("target-b", "--")):
        for label in ours:
            t = traces.get((mesh, label))
            if t is not None:
                a.plot(np.arange(len(t)), t * 1e3, style, color=colors[label], lw=1, label=f"{label} ({mesh})")
    for r in rows:
        if r["kind"] == "floor" and r["mesh"] in ("target-a", "target-b"):
            a.axhline(r["frame_ms"], color="k", ls=":" if r["mesh"] == "target-a" else "-.", lw=1.5,
                      label=f"floor: read n x 38 float32 ({r['mesh']})")
    a.set(xlabel="frame", ylabel="deformation time per frame (ms)", yscale="log",
          title="Fig. 7: per-frame time, target-a (2,994 v, solid) / target-b (3,324 v, dashed)")
    a.legend(fontsize=7)
    meshes_sorted = sorted({(r["vertices"], r["mesh"]) for r in rows})
    for label in ["floor: read n x 38 float32"] + [label for label, _, _ in METHODS]:
        pts = [(r["vertices"], r["frame_ms"]) for r in rows if r["method"] == label]
        pts = [p for p in pts if p[0] in {v for v, name in meshes_sorted if name != "target-b"}]
        if pts:
            x, y = zip(*sorted(pts))
            kw = dict(color="k", lw=2, ls=":") if label.startswith("floor") else dict(color=colors[label])
            b.plot(x, y, marker="o", label=label, **kw)
    b.set(xscale="log", yscale="log", xlabel="vertices", ylabel="median time per frame (ms)",
          title="per-frame time vs mesh size (one BLAS thread)")
    b.legend(fontsize=7)
    b.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    sys.exit(main())
