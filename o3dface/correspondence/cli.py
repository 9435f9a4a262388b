"""The `o3dface fit` command: correspondences for a target mesh with no clicks.

    o3dface fit --target HEAD [--part NAME] [--dense] --out HEAD.correspondences.json [--preview fit.png]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

__all__ = ["main", "preview_image"]


def _parser():
    ap = argparse.ArgumentParser(prog="o3dface fit", description=__doc__.splitlines()[0])
    ap.add_argument("--target", required=True, help="target mesh file (or a sample name: target-a, target-b)")
    ap.add_argument("--part", help="the head part of a multi-part file (default: chosen by the loader)")
    ap.add_argument("--unit", help="mesh unit (mm, cm, m, or mm per unit); the fit itself needs none")
    ap.add_argument("--up", help="the mesh's up axis (+y, +z, ...); the fit finds it, this is only passed on")
    ap.add_argument("--forward", help="the way the face looks (+z, -z, ...); the fit finds it, this is only passed on")
    ap.add_argument("--dense", action="store_true", help="also place every point of the 468-point source mesh")
    ap.add_argument("--out", required=True, help="correspondence JSON to write")
    ap.add_argument("--preview", help="write a PNG of the fitted points on the head")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    return ap


def preview_image(V, F, r):
    """(640, 640, 3) uint8 RGB: the fit's control points (region colours) and dense points."""
    from .. import controls
    from .views import preview

    c = r.correspondences
    tv = c.target_vertices
    P = np.where((tv >= 0)[:, None], V[np.maximum(tv, 0)], np.nan)
    cols = [controls.REGION_COLORS[g] for g in c.regions]
    small = V[[b for _, b in r.dense]] if r.dense else None
    return preview(V, F, r.forward, r.up, P, cols, small=small)


def _axis_words(v):
    k = int(np.argmax(np.abs(v)))
    return f"{'+' if v[k] > 0 else '-'}{'XYZ'[k]}" + ("" if abs(v[k]) > 0.97 else " (roughly)")


def main(argv=None):
    from ..cli import UserError
    from ..mesh import MeshError
    from ..target import fit_and_save, load_target
    from .files import CorrespondenceError

    args = _parser().parse_args(argv)
    say = (lambda *a: None) if args.quiet else (lambda text: print(text, file=sys.stderr, flush=True))
    t0 = time.perf_counter()
    try:
        t = load_target(args.target, part=args.part, unit=args.unit, up=args.up, forward=args.forward)
        V, F = t.V, t.F
        last = [-1]

        def progress(done, total, what):
            if done != last[0]:
                last[0] = done
                say(f"  {done}/{total} {what}")

        r, path = fit_and_save(V, F, args.out, dense=args.dense, progress=progress)
    except (MeshError, CorrespondenceError) as exc:   # FitError is a CorrespondenceError
        raise UserError(str(exc)) from None
    c = r.correspondences
    unplaced = c.meta.get("unplaced", [])
    print(f"{args.target}: face found (score {r.score:.2f}), looking {_axis_words(r.forward)}, up "
          f"{_axis_words(r.up)}; {c.n_picked} / {len(c)} control points placed"
          + (f" (unplaced: {', '.join(unplaced)})" if unplaced else "")
          + f", median confidence {np.median(r.confidence):.2f}"
          + (f"; {len(r.dense)} of 468 dense points" if r.dense is not None else ""))
    ms = ", ".join(f"{k} {v / 1e3:.2f}" for k, v in r.ms.items())
    print(f"  seconds: {ms}; wrote {path}")
    if args.preview:
        from .. import atomic

        img = preview_image(V, F, r)
        atomic.write_bytes(args.preview, _png(img))
        print(f"  preview: {args.preview}")
    say(f"done in {time.perf_counter() - t0:.1f} s")
    return 0


def _png(rgb):
    import cv2

    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover
        raise OSError("could not encode the preview PNG")
    return buf.tobytes()
