"""The `o3dface fit` command: correspondences for a target mesh with no clicks.

    o3dface fit --target HEAD [--part NAME] [--dense] --out HEAD.correspondences.json [--preview fit.png]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["main", "load_head", "fit_and_save", "preview_image"]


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


def load_head(path, part=None, unit=None, up=None, forward=None):
    """(V, F) of the target's head part (`o3dface.mesh.load_scene`): the one place that
    chooses it. A sample name gives the sample target. The fit finds the face's axes itself
    and works in any unit; part/unit/up/forward choose what is read as the head."""
    from ..mesh import load_scene
    from ..sample import TARGET_NAMES, load_target

    if str(path) in TARGET_NAMES:
        t = load_target(str(path))
        return t.V, t.F
    scene = load_scene(path, part=part, unit=unit, up=up, forward=forward)
    return scene.head.V, scene.head.F


def fit_and_save(V, F, out, dense=False, progress=None):
    """Fit, then write the correspondence file atomically; returns (FitResult, path)."""
    from ..tracking import canonical_mesh
    from .fit import fit_correspondences
    from .files import save_correspondences

    r = fit_correspondences(V, F, dense=dense, progress=progress)
    c = r.correspondences
    path = save_correspondences(out, c, source=canonical_mesh(), target=(V, F))
    return r, path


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
    from .files import CorrespondenceError

    args = _parser().parse_args(argv)
    say = (lambda *a: None) if args.quiet else (lambda text: print(text, file=sys.stderr, flush=True))
    t0 = time.perf_counter()
    try:
        V, F = load_head(args.target, args.part, args.unit, args.up, args.forward)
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


def fitted_path(out, name):
    """Where `retarget` keeps a target's fitted file: <out>/<name>/<name>.correspondences.json."""
    return Path(out) / name / f"{name}.correspondences.json"


def correspondences_for_take(V, F, name, out, have=None, dense=False):
    """Correspondences for a take's target that has no file (have=None), or whose file has no
    dense list when dense driving is asked for (have = its Correspondences: its 38 are kept,
    the fit adds the dense list).

    A file fitted by an earlier run in `out` (fitted_path) is used again when it matches the
    mesh (and has a dense list if one is needed): delete it to fit again.
    Returns (Correspondences, the path to save it to or None, a one-line message).
    Raises CorrespondenceError (FitError when no face is found).
    """
    from dataclasses import replace

    from .files import CorrespondenceError, load_correspondences

    path = fitted_path(out, name)
    if path.is_file():
        try:
            c = load_correspondences(path, target=(V, F))
            if c.complete and (c.dense or not dense):
                return c, None, f"{name}: using {path} (fitted by an earlier run; delete it to fit again)"
        except CorrespondenceError:
            pass
    from .fit import fit_correspondences

    t0 = time.perf_counter()
    r = fit_correspondences(V, F, dense=True)
    c = r.correspondences
    secs = time.perf_counter() - t0
    if have is not None:
        c = replace(have, dense=c.dense, meta={**have.meta, "dense_made_by": "o3dface fit"})
        return c, path, (f"{name}: its correspondence file has no dense list: fitted {len(c.dense)} dense points "
                         f"in {secs:.1f} s, saved to {path} when the take finishes")
    if not c.complete:
        raise CorrespondenceError(f"{name}: the automatic fit placed only {c.n_picked} of {len(c)} control points "
                                  f"(unplaced: {', '.join(c.meta['unplaced'])}); saved nothing: pick them in "
                                  "`o3dface app` (or run `o3dface fit --out` and complete the file), then pass "
                                  "it with --correspondences")
    return c, path, (f"{name}: no correspondence file: fitted automatically in {secs:.1f} s (38 / 38 points, "
                     f"score {r.score:.2f}), saved to {path} when the take finishes")
