"""`o3dface rig`: any head, with ARKit's 52 blendshapes as glTF morph targets, no clicks.

    o3dface rig --target character.glb --out character-arkit.glb

The head is loaded and its controls taken by `o3dface.target` (its correspondence file, else
the zero-click fit, dense preferred). Each of the 52 ARKit shapes is ICT-FaceKit's displacement
at the 468 landmarks (`o3dface.arkit.basis`, similarity-fitted to the canonical tracking mesh,
the source neutral a take starts from) retargeted onto the head by `o3dface.retarget.TargetRig`
(the default deformer): the shape at weight 1 is that deformed head. The basis is a clean source,
so dense driving keeps every point and smooths nothing (soft=0, dense_rim=0: the tracker-noise
defaults halved jawOpen's lip opening and eyeBlink's lid travel; scripts/check_rig.py). The other parts follow
(`o3dface.target.parts`: jaw-bound teeth and tongue) as they do in a take. The file keeps the
asset's document (parts, materials, skins, its own morph targets first) and gains 52 morph
targets named in `mesh.extras.targetNames` (ARKit's spelling), all at weight 0, no animation;
`o3dface retarget --drive morphs` then plays them.

    shapes = rig_shapes(rig)           # (52, n, 3) float64 head vertices, one per ARKit shape
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..errors import UserError
from .names import ARKIT_NAMES

__all__ = ["arkit_source_deltas", "rig_shapes", "rig_checks", "rig_target", "arkit_morphs", "morph_weights", "main"]


def arkit_source_deltas(source_neutral=None):
    """(52, 468, 3) float64 mm: each ARKit shape's landmark displacements on `source_neutral`
    ((468, 3) head space; None: the canonical tracking mesh)."""
    from ..tracking import canonical_mesh
    from .basis import fit_basis

    N = canonical_mesh()[0] if source_neutral is None else source_neutral
    return np.asarray(fit_basis(np.asarray(N, np.float64)).deltas)


def rig_shapes(rig, deltas=None):
    """(52, n, 3) float64: the head of TargetRig `rig` deformed by each ARKit shape
    (deltas (52, 468, 3) mm; None: arkit_source_deltas(rig.source_neutral))."""
    D = arkit_source_deltas(rig.source_neutral) if deltas is None else np.asarray(deltas, np.float64)
    return np.stack([rig.deform(d) for d in D])


def rig_checks(V, F, c, shapes, unit=1.0):
    """{ARKit name: {'turned', 'crossed', 'lip_gap_mm', 'eye_l_mm', 'eye_r_mm'}}: per shape, the
    triangles of the head it turns over (deformed normal against the rest one); the 1 mm slices
    across the inner mouth (the middle 80 % between its corners, by rest position, so a lip
    vertex stays in its slice) where the upper lip's lowest vertex ends below the lower lip's
    highest and did not at rest; the change of the lip gap at the mouth's midline controls
    (inner upper minus inner lower lip height, + opens) and of each eye's lid gap (upper minus
    lower eyelid control, - closes), in mm.
    V : (n, 3) rest.  F : (m, 3).  c : Correspondences (the 38 named).  shapes : (52, n, 3).
    unit : mm per unit of V."""
    from ..deform.mouth import Mouth, mouth_controls
    from ..evaluate.quality.families import turned_count
    from ..target import face_axes

    axes = face_axes(V, c)
    if axes is None:
        raise ValueError("the controls do not give the face's axes (eyes, mouth, nose)")
    R = np.stack(axes)                                   # rows: right, up, forward
    ids = mouth_controls(c.target_vertices, c.names)
    sides = Mouth(V, F, ids).sides
    at = {n: int(v) for n, v in zip(c.names, c.target_vertices)}

    def face(X):
        return (np.asarray(X, np.float64) @ R.T) * unit

    P0 = face(V)
    xl, xr = P0[ids["inner_lip_corner_l"], 0], P0[ids["inner_lip_corner_r"], 0]
    x0, x1 = min(xl, xr), max(xl, xr)
    m = 0.1 * (x1 - x0)
    slices = []
    for a in np.arange(x0 + m, x1 - m, 1.0):
        inside = (P0[:, 0] >= a) & (P0[:, 0] < a + 1.0)
        u, lo = np.flatnonzero(inside & (sides > 0)), np.flatnonzero(inside & (sides < 0))
        if len(u) and len(lo):
            slices.append((u, lo))

    def crossed(P):
        return np.array([P[u, 1].min() < P[lo, 1].max() - 1e-6 for u, lo in slices], bool)

    def gaps(P):
        lip = P[at["inner_upper_lip"], 1] - P[at["inner_lower_lip"], 1]
        return [lip] + [P[at[f"upper_eyelid_{s}"], 1] - P[at[f"lower_eyelid_{s}"], 1] for s in "lr"]

    g0, rest_crossed = gaps(P0), crossed(P0)
    out = {}
    for name, S in zip(ARKIT_NAMES, shapes):
        P = face(S)
        g = gaps(P)
        out[name] = {"turned": turned_count(V, S, V, F), "crossed": int((crossed(P) & ~rest_crossed).sum()),
                     "lip_gap_mm": float(g[0] - g0[0]), "eye_l_mm": float(g[1] - g0[1]),
                     "eye_r_mm": float(g[2] - g0[2])}
    return out


def _load(target, out_dir, controls, correspondences=None, method=None, options=None):
    """(o3dface.target.Target, Correspondences, TargetRig) with one message on failure."""
    from ..correspondence import CorrespondenceError
    from ..retarget import TargetRig
    from ..target import TargetError, axes_from_face, deform_options, load_target, read_controls, take_controls
    from ..target.fitted import save_fitted
    from ..tracking import canonical_mesh

    try:
        t = load_target(target, correspondences)
        c = read_controls(t)
        c, save_to, message = take_controls(t, out_dir, dense=controls == "dense", have=c)
    except (TargetError, CorrespondenceError) as exc:
        raise UserError(f"target {exc}") from None
    if message:                            # (a fit is saved at once, below)
        print(message, file=sys.stderr, flush=True)
    if save_to:
        save_fitted(save_to, c, t.V, t.F)
    axes_from_face(t, c)
    use = controls if controls == "38" or c.dense else "38"
    try:
        rig = TargetRig(t.name, t.V, t.F, c, canonical_mesh()[0], method=method,
                        options=deform_options(t, options), regions=t.regions, controls=use,
                        soft=0.0, dense_rim=0)       # a clean source: no tracker noise to smooth
    except (TypeError, ValueError) as exc:
        raise UserError(f"method {method!r} on {t.name}: {exc}") from None
    return t, c, rig


def rig_target(target, out, controls="dense", correspondences=None, method=None, options=None):
    """Write `out` (.glb): the target with the 52 ARKit morph targets; returns an info dict
    {'target', 'vertices', 'controls', 'names', 'parts_moving', 'max_mm': {name: mm}}."""
    from ..export.gltf import write_scene_glb
    from ..target import part_followers, part_frames

    out = Path(out)
    if out.suffix.lower() != ".glb":
        raise UserError(f"--out {out}: must end in .glb")
    t, c, rig = _load(target, out.parent, controls, correspondences, method, options)
    shapes = rig_shapes(rig)
    followers = part_followers(t.scene, (c.target_vertices, c.names))
    moving = part_frames(t.scene, lambda: iter([shapes]), followers)
    try:
        write_scene_glb(out, t.scene, moving, np.arange(len(ARKIT_NAMES), dtype=np.float64), basis="frames",
                        name="o3dface-rig", target_names=list(ARKIT_NAMES), animate=False)
    except ValueError as exc:
        raise UserError(f"{out}: {exc}") from None
    mm = np.linalg.norm(shapes - t.V, axis=2).max(axis=1) * t.unit
    return {"target": t.name, "vertices": len(t.V), "controls": rig.controls, "names": list(ARKIT_NAMES),
            "parts_moving": [t.scene.parts[i].name for i in moving if i != t.scene.head_index],
            "max_mm": {n: round(float(v), 3) for n, v in zip(ARKIT_NAMES, mm)}}


def arkit_morphs(scene):
    """{part index: (K,) int64} for a glTF scene whose head mesh has morph targets named for all
    52 ARKit shapes (mesh.extras.targetNames, any of the three spellings: `normalise_name`):
    each part whose mesh has ARKit-named targets, each of its K targets' index in ARKIT_NAMES
    (-1: not an ARKit name). {} for any other scene (no such morphs: drive by deforming)."""
    from .names import normalise_name

    if scene.format != "gltf":
        return {}
    doc = scene.extra["document"]
    out, meshes = {}, set()
    for i, p in enumerate(scene.parts):
        mi = p.source.get("mesh") if isinstance(p.source, dict) else None
        if mi is None or mi in meshes:
            continue
        mesh = doc["meshes"][mi]
        prims = mesh.get("primitives") or [{}]
        names = (mesh.get("extras") or {}).get("targetNames") if isinstance(mesh.get("extras"), dict) else None
        K = len(prims[0].get("targets") or [])
        if not K or not isinstance(names, list) or len(names) != K:
            continue
        cols = np.array([ARKIT_NAMES.index(n) if (n := normalise_name(x)) else -1 for x in names], np.int64)
        if (cols >= 0).any():
            out[i] = cols
            meshes.add(mi)
    head = out.get(scene.head_index)
    if head is None or len(set(head[head >= 0].tolist())) < len(ARKIT_NAMES):
        return {}
    return out


def morph_weights(morphs, W):
    """{part index: (T, K) float64} glTF weights of `arkit_morphs` columns from ARKit weights
    W (T, 52) (clipped to [0, 1]; a target with no ARKit name stays at 0)."""
    W = np.clip(np.asarray(W, np.float64), 0.0, 1.0)
    out = {}
    for i, cols in morphs.items():
        M = np.zeros((len(W), len(cols)))
        M[:, cols >= 0] = W[:, cols[cols >= 0]]
        out[i] = M
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(prog="o3dface rig", description=__doc__.splitlines()[0])
    ap.add_argument("--target", required=True, help="a head: .glb / .gltf / .obj / .ply / .npz, or a sample name")
    ap.add_argument("--out", required=True, help="the rigged .glb to write")
    ap.add_argument("--correspondences", help="its correspondence JSON (default: beside it, else fitted)")
    ap.add_argument("--controls", choices=("38", "dense"), default="dense",
                    help="drive with every fitted point (dense, default) or the 38 named ones")
    ap.add_argument("--method", help="deformation method (default: o3dface.deform.DEFAULT)")
    a = ap.parse_args(argv)
    info = rig_target(a.target, a.out, a.controls, a.correspondences, a.method)
    moved = sum(v > 0 for v in info["max_mm"].values())
    print(f"{a.out}: {info['target']} ({info['vertices']} vertices, {info['controls']} controls) with "
          f"{len(info['names'])} ARKit morph targets ({moved} move it; jawOpen up to "
          f"{info['max_mm']['jawOpen']:.1f} mm)" + (f"; following: {', '.join(info['parts_moving'])}"
                                                   if info["parts_moving"] else ""))
    return 0
