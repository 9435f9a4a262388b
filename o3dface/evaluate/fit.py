"""`o3dface evaluate fit`: the zero-click fit and dense driving, against ICT-FaceKit truth.

Three measurements on the sample targets (target-a, target-b):

  accuracy   mm between the auto-fitted control vertices (`o3dface.correspondence.fit`) and
             the shipped hand-made ones, per region and on the 14 'anchored' ones (ICT's own
             iBUG-68 landmark vertices; the other 24 shipped picks were auto-suggested from
             them); median, p90, max; and the fit's time.
  perfect    controls from the target's own true displacements (isolates the deformation):
             38 named controls vs dense (the 38 + the fitted dense pairs, the outline rings
             left out as by default) and dense with every point, per method; mean
             error over all vertices and over the held-out vertices (not a control of either).
  tracked    (--recording) the whole chain: FaceTracker on the sample recording, retargeted,
             deformed, on the frames that hold an expression; correspondences shipped-38,
             fitted-38, dense as TargetRig drives it by default (shipped 38 + fitted dense,
             without the tracking mesh's outline rings, soft source displacements: (I + soft
             L)^-1 on the tracking mesh, o3dface.retarget), dense soft=0, dense with every
             point, and the 38 with soft.

Metrics and cases come from `o3dface.evaluate.quality` (frame_metrics, Case, evaluate).
Writes fit.csv, driving.csv and fit-<target>.png (fitted dots, shipped picks as rings).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["fit_accuracy", "driving_rows", "tracked_rows", "main"]

METHODS = ("rbf", "rbf-regions smooth", "laplacian convex")
# the 14 shipped picks that are ICT-FaceKit's own iBUG-68 landmark vertices (scripts/
# derive_sample_data.py); the other 24 were proposed from them by auto-suggest
ANCHORED = (33, 133, 362, 263, 4, 61, 291, 152, 0, 17, 70, 107, 336, 300)
SOFT = (1.0,)


def fit_accuracy(name, fit_result, shipped, V=None, unit=1.0):
    """Rows {target, region, points, median_mm, p90_mm, max_mm, surface_mm, fit_s} of fitted vs
    shipped vertices; surface_mm: the median from the fit's surface points (before they were
    snapped to a vertex; NaN when the result has none) to the shipped vertices.
    V : (n, 3) float64 the target's vertices (default: the sample target `name`'s), in a unit
    of `unit` mm."""
    if V is None:
        from ..sample import load_target

        V = load_target(name).V
    V = np.asarray(V, np.float64) * float(unit)
    fv = fit_result.correspondences.target_vertices
    ok = fv >= 0
    d = np.full(len(fv), np.nan)
    d[ok] = np.linalg.norm(V[fv[ok]] - V[shipped.target_vertices[ok]], axis=1)
    pts = getattr(fit_result, "points", None)
    s = np.full(len(fv), np.nan)
    if pts is not None:
        s = np.linalg.norm(pts[np.asarray(shipped.source_vertices)] * float(unit) - V[shipped.target_vertices], axis=1)
    regions = np.array(shipped.regions)
    anchored = np.isin(shipped.source_vertices, ANCHORED)
    rows = []
    for reg in ("all", "top", "middle", "bottom", "anchored"):
        m = ok & (anchored if reg == "anchored" else (regions == reg) if reg != "all" else True)
        x = d[m]
        rows.append({"target": name, "region": reg, "points": int(m.sum()),
                     "median_mm": float(np.median(x)), "p90_mm": float(np.percentile(x, 90)),
                     "max_mm": float(x.max()),
                     "surface_mm": float(np.nanmedian(s[m])) if np.isfinite(s[m]).any() else float("nan"),
                     "fit_s": fit_result.ms["total"] / 1e3})
    return rows


def _names(k):
    """Control names for k controls laid out as control_pairs does: the 38 first, then unnamed."""
    from ..controls import preset

    return [p.name for p in preset()] + [None] * (k - 38)


def _held_out_mean(err, controls_list, n):
    keep = np.ones(n, bool)
    for ids in controls_list:
        keep[ids] = False
    return float(err[:, keep].mean())


def driving_rows(name, shipped, dense_c, methods=METHODS, log=None):
    """Perfect controls: 38 vs dense, per method. Rows {target, method, controls, k, mean_mm,
    held_out_mm}."""
    from ..retarget import control_pairs
    from ..sample import load_target
    from . import quality as q

    t = load_target(name)
    variants = {"38": shipped.target_vertices, "dense": control_pairs(dense_c, "dense")[1],
                "dense, every point": control_pairs(dense_c, "dense", rim=0)[1]}
    rows = []
    for label, ids in variants.items():
        geo = q.TargetGeometry.build(name, t.V, t.F, t.regions, ids, _names(len(ids)))
        case = q.true_target_cases(t, ids)
        res, errors, failed = q.evaluate([case], {name: geo}, list(methods))
        for f in failed if log else ():
            log(f"{name} {label}: {f[1]} skipped: {f[2]}")
        for m in list(methods) + ["rest"]:
            if (name, "true-target", m) not in errors:
                continue
            err = errors[(name, "true-target", m)]
            rows.append({"target": name, "source": "true-target", "method": m, "controls": label, "k": len(ids),
                         "mean_mm": float(err.mean()),
                         "held_out_mm": _held_out_mean(err, list(variants.values()), len(t.V))})
    return rows


def tracked_rows(recording, names, shipped, fitted, dense_c, methods=METHODS, soft=SOFT, log=None):
    """The whole chain on a recording: rows {target, source 'tracked', method, controls, k,
    mean_mm, held_out_mm} for shipped-38, fitted-38, dense, dense soft=S."""
    from ..controls import source_vertices
    from ..retarget import DENSE_SOFT, Retargeter, control_pairs, smoothing_matrix
    from ..sample import load_target
    from ..sample import recording as srec
    from ..tracking import canonical_mesh
    from . import quality as q
    from .quality import cases as qc

    rec = srec.load_recording(None if recording == "sample" else recording)
    idx, _ = qc._hold_frames(rec)
    heads, neutral, ok = q.track_recording(rec, log)
    keep = idx[ok[idx]]
    D_all = heads[keep] - neutral                          # (T, 468, 3)
    Fs = canonical_mesh()[1]
    rows = []
    for name in names:
        t = load_target(name)
        Vt = qc._truth_from_weights(t, rec.expression_names, rec.weights[keep])
        labels = [str(e) for e in rec.expression[keep]]
        sv = source_vertices()
        rt = Retargeter(neutral[sv], t.V[shipped[name].target_vertices])
        rt_fit = Retargeter(neutral[sv], t.V[fitted[name].target_vertices])
        ds, dt = control_pairs(dense_c[name], "dense")
        ds0, dt0 = control_pairs(dense_c[name], "dense", rim=0)
        variants = [("shipped 38", sv, shipped[name].target_vertices, rt, None),
                    ("fitted 38", sv, fitted[name].target_vertices, rt_fit, None),
                    ("dense", ds, dt, rt, smoothing_matrix(Fs, 468, DENSE_SOFT)),     # TargetRig's default
                    ("dense soft=0", ds, dt, rt, None),
                    ("dense, every point", ds0, dt0, rt, None)]
        variants += [(f"shipped 38 soft={s:g}", sv, shipped[name].target_vertices, rt, smoothing_matrix(Fs, 468, s))
                     for s in soft]
        all_ids = [v[2] for v in variants]
        for label, src_ids, tgt_ids, r, S in variants:
            D = D_all if S is None else np.einsum("ij,tjc->tic", S, D_all)
            case = q.Case(name, "tracked", labels, Vt, r(D[:, src_ids]), frames=[int(i) for i in keep])
            geo = q.TargetGeometry.build(name, t.V, t.F, t.regions, tgt_ids, _names(len(tgt_ids)))
            _, errors, _ = q.evaluate([case], {name: geo}, list(methods))
            for m in list(methods) + ["rest"]:
                if (name, "tracked", m) in errors:
                    err = errors[(name, "tracked", m)]
                    rows.append({"target": name, "source": "tracked", "method": m, "controls": label,
                                 "k": len(tgt_ids), "mean_mm": float(err.mean()),
                                 "held_out_mm": _held_out_mean(err, all_ids, len(t.V))})
        if log:
            log(f"{name}: tracked chain evaluated on {len(keep)} frames")
    return rows


def _load_extra(extra):
    """[(mesh path, Scene, Correspondences)] for --extra's (mesh, reference) pairs, checked."""
    from ..cli import UserError
    from ..correspondence import load_correspondences
    from ..mesh import mesh_identity
    from ..target import load_target

    out = []
    for mesh, ref in extra:
        try:
            scene = load_target(mesh).scene                 # the defaults of retarget, fit and the app
            c = load_correspondences(ref)
        except (OSError, ValueError) as exc:
            raise UserError(f"evaluate fit --extra: {exc}") from None
        head = scene.head
        if (not c.complete or int(np.max(c.target_vertices)) >= len(head.V)
                or (c.target_identity and (c.target_identity.get("vertices"), c.target_identity.get("topology"))
                    != (len(head.V), mesh_identity(head.V, head.F)["topology"]))):
            raise UserError(f"evaluate fit --extra: {ref}: not a complete correspondence file for the head "
                            f"part of {mesh} ({len(head.V)} vertices)")
        out.append((mesh, scene, c))
    return out


def _extra_accuracy(extras, log):
    """fit_accuracy rows for each (mesh path, Scene, reference Correspondences) of _load_extra."""
    from ..correspondence.fit import fit_correspondences

    rows = []
    for mesh, scene, c in extras:
        head = scene.head
        r = fit_correspondences(head.V, head.F)
        log(f"{Path(mesh).name}: fitted in {r.ms['total'] / 1e3:.2f} s ({r.correspondences.n_picked} / 38)")
        rows += fit_accuracy(Path(mesh).stem, r, c, V=head.V, unit=scene.unit)
    return rows


def _medians(rows, keys):
    out = {}
    for r in rows:
        out.setdefault(tuple(r[k] for k in keys), []).append(r)
    return [{**dict(zip(keys, k)), "k": int(np.median([x["k"] for x in v])),
             "mean_mm": float(np.median([x["mean_mm"] for x in v])),
             "held_out_mm": float(np.median([x["held_out_mm"] for x in v]))} for k, v in out.items()]


def _parser():
    ap = argparse.ArgumentParser(prog="o3dface evaluate fit", description=__doc__.splitlines()[0])
    ap.add_argument("--recording", help="a sample recording with ground truth for the tracked chain "
                                        "('sample' = the embedded one)")
    ap.add_argument("--methods", nargs="+", default=list(METHODS), metavar="LABEL",
                    help=f"rows of `evaluate quality` (default: {', '.join(METHODS)})")
    ap.add_argument("--extra", nargs=2, action="append", default=[], metavar=("MESH", "REFERENCE"),
                    help="also measure fit accuracy on MESH (its head part) against the correspondence "
                         "file REFERENCE, e.g. tests/assets/ict_character.glb "
                         "tests/assets/ict_character.correspondences.json (repeatable)")
    ap.add_argument("--out", default="out/fit", help="folder for CSV and PNG (default out/fit)")
    return ap


def main(argv=None):
    from .. import atomic, controls
    from ..cli import UserError
    from ..correspondence.cli import _png
    from ..correspondence.fit import fit_correspondences
    from ..correspondence.views import preview
    from ..export import write_csv
    from ..sample import TARGET_NAMES, load_target
    from . import quality as q

    args = _parser().parse_args(argv)
    known = {m[0] for m in q.METHODS}
    bad = [m for m in args.methods if m not in known]
    if bad:
        raise UserError(f"unknown method {bad[0]!r}; known: {', '.join(sorted(known))}")
    out = Path(args.out)
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    extras = _load_extra(args.extra)                     # bad input: one line before any work
    shipped, fitted, dense_c, acc = {}, {}, {}, []
    from dataclasses import replace

    for name in TARGET_NAMES:
        t = load_target(name)
        shipped[name] = q.sample_correspondences(name, t.V, t.F)
        t0 = time.perf_counter()
        r = fit_correspondences(t.V, t.F, dense=True)
        log(f"{name}: fitted in {time.perf_counter() - t0:.2f} s ({r.correspondences.n_picked} / 38, "
            f"{len(r.dense)} dense)")
        fitted[name] = r.correspondences
        dense_c[name] = replace(shipped[name], dense=tuple(r.dense))
        acc += fit_accuracy(name, r, shipped[name])
        sv = shipped[name].target_vertices
        tv = r.correspondences.target_vertices
        img = preview(t.V, t.F, r.forward, r.up, np.where((tv >= 0)[:, None], t.V[np.maximum(tv, 0)], np.nan),
                      [controls.REGION_COLORS[g] for g in shipped[name].regions], rings=t.V[sv])
        atomic.write_bytes(out / f"fit-{name}.png", _png(img))
    acc += _extra_accuracy(extras, log)
    print("# o3dface evaluate fit: auto-fitted vs shipped control vertices, mm")
    print(f"{'target':10s} {'region':8s} {'points':>6s} {'median':>7s} {'p90':>6s} {'max':>6s} {'surface':>7s} "
          f"{'fit s':>6s}")
    for r in acc:
        print(f"{r['target']:10s} {r['region']:8s} {r['points']:6d} {r['median_mm']:7.2f} {r['p90_mm']:6.2f} "
              f"{r['max_mm']:6.2f} {r['surface_mm']:7.2f} {r['fit_s']:6.2f}")
    rows = []
    for name in TARGET_NAMES:
        rows += driving_rows(name, shipped[name], dense_c[name], args.methods, log)
    if args.recording:
        rows += tracked_rows(args.recording, TARGET_NAMES, shipped, fitted, dense_c, args.methods, log=log)
    print("# driving error, mm (median over the two targets of the mean over frames x vertices; "
          "held-out: vertices that are a control of no variant)")
    print(f"{'source':12s} {'method':28s} {'controls':22s} {'k':>4s} {'mean':>6s} {'held-out':>8s}")
    for r in _medians(rows, ("source", "method", "controls")):
        print(f"{r['source']:12s} {r['method']:28s} {r['controls']:22s} {r['k']:4d} {r['mean_mm']:6.3f} "
              f"{r['held_out_mm']:8.3f}")
    write_csv(out / "fit.csv", acc, ["target", "region", "points", "median_mm", "p90_mm", "max_mm", "surface_mm", "fit_s"])
    write_csv(out / "driving.csv", rows, ["target", "source", "method", "controls", "k", "mean_mm", "held_out_mm"])
    log(f"wrote {out / 'fit.csv'}, {out / 'driving.csv'}, " + ", ".join(str(out / f"fit-{n}.png") for n in TARGET_NAMES))
    return 0
