"""Control sources with ground truth: frames to evaluate on one target (see the package docstring)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np



@dataclass
class Case:
    """Frames to evaluate on one target from one control source.

    labels : (T,) str expression of each frame.  V_true : (T, n, 3) float64 truth.
    displacements : (T, k, 3) float64 target control displacements (already retargeted).
    frames : (T,) int frame numbers in the recording (None: 0..T-1).
    """

    target: str
    source: str
    labels: list
    V_true: np.ndarray
    displacements: np.ndarray
    note: str = ""
    frames: list | None = None

    def __post_init__(self):
        if self.frames is None:
            self.frames = list(range(len(self.labels)))


def sample_correspondences(name, V, F):
    from ...correspondence import load_correspondences

    from ...sample import correspondences_path

    return load_correspondences(Path(str(correspondences_path(name))), target=(V, F))


def _expressions(expressions):
    from ...sample import EXPRESSIONS

    return list(EXPRESSIONS) if not expressions else list(expressions)


def true_target_cases(target, controls, expressions=None, amount=1.0):
    """Case from the target's own true control displacements (isolates the deformation)."""
    exprs = _expressions(expressions)
    Vt = np.stack([target.expression(e, amount) for e in exprs])
    return Case(target.name, "true-target", exprs, Vt, Vt[:, controls] - target.V[controls])


def cross_target_cases(target, controls, performer, performer_controls, expressions=None, amount=1.0,
                       adjust=True):
    """Case from another identity's true control displacements, retargeted by s * R
    (adjust=False: applied as they are, source 'cross-target-raw', to show what s * R buys)."""
    from ...retarget import Retargeter

    exprs = _expressions(expressions)
    rt = Retargeter(performer.V[performer_controls], target.V[controls], scale=adjust, rotate=adjust)
    src = np.stack([performer.expression(e, amount)[performer_controls] - performer.V[performer_controls]
                    for e in exprs])
    Vt = np.stack([target.expression(e, amount) for e in exprs])
    return Case(target.name, "cross-target" if adjust else "cross-target-raw", exprs, Vt, rt(src),
                note=f"performer {performer.name} (the other sample target), s = {rt.scale:.3f}"
                     + ("" if adjust else ", not applied"))


def _truth_from_weights(target, names, weights):
    """(T, n, 3) true target shapes for (T, b) ARKit weights named `names`."""
    col = {n: i for i, n in enumerate(target.names)}
    W = np.zeros((len(weights), len(target.names)))
    for j, n in enumerate(names):
        if n in col:
            W[:, col[n]] = weights[:, j]
    return target.V + np.tensordot(W, target.deltas.astype(np.float64), axes=1)


def _hold_frames(rec):
    """Indices of the frames that hold an expression at full strength, and their labels."""
    idx = np.flatnonzero((rec.amount >= 0.999) & (rec.expression != "neutral"))
    return idx, [str(e) for e in rec.expression[idx]]


def track_recording(rec, log=None):
    """FaceTracker over a recording: (head (T, 468, 3) NaN where lost, neutral (468, 3), ok (T,))."""
    from ...tracking import FaceTracker

    tr = FaceTracker(filter=True)
    heads, ok = [], []
    with rec.source() as src:
        for frame in src:
            r = tr.process(frame)
            ok.append(bool(r.ok))
            heads.append(r.head if r.ok else np.full((468, 3), np.nan))
            if log and (frame.index + 1) % 50 == 0:
                log(f"  tracked {frame.index + 1}/{len(rec)} frames")
    heads = np.stack(heads)
    ok = np.array(ok, bool)
    if tr.neutral is not None:
        neutral = tr.neutral
    else:
        neutral = np.median(heads[ok], axis=0) if ok.any() else np.full((468, 3), np.nan)
    return heads, neutral, ok


def recording_cases(recording, targets, ctrl, sources, log=None):
    """Cases from a recording with ground truth (o3dface.sample.recording layout) on the
    frames that hold an expression at full strength:
      'true-source': the performer's true control displacements (true_control_displacements:
                     surface points under the control landmarks of frame 0), retargeted;
      'tracked':     o3dface.tracking.FaceTracker on the frames, retargeted (the whole chain).
    A frame the tracker lost is left out of 'tracked' (and counted in the note); when it lost
    every one of them, 'tracked' is skipped with a message to `log`."""
    from ...cli import UserError
    from ...controls import source_vertices
    from ...retarget import Retargeter
    from ...sample import recording as srec

    try:
        rec = srec.load_recording(None if recording == "sample" else recording)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    idx, labels = _hold_frames(rec)
    if not len(idx):
        raise UserError(f"{rec.path}: no frame holds an expression at full strength")
    src_ids = source_vertices()
    cases = []
    if "true-source" in sources:
        import cv2

        from ...tracking import FaceTracker

        colors = sorted((rec.path / "color").iterdir()) if (rec.path / "color").is_dir() else []
        if not colors:
            raise UserError(f"{rec.path}: no colour frames in color/ (needed to anchor the true controls)")
        first = colors[0]
        bgr = cv2.imread(str(first))
        if bgr is None:
            raise UserError(f"{first}: frame 0's colour image cannot be read (needed to anchor the true controls)")
        lm = FaceTracker().detect(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
        if lm is None:
            raise UserError(f"{rec.path}: no face found in frame 0 (needed to anchor the true controls)")
        tri, bary = srec.anchor_points(rec, lm[src_ids, :2], 0)
        P = srec.true_surface_points(rec, tri, bary)          # (T, 38, 3) performer head space
        for name, t in targets.items():
            rt = Retargeter(P[0], t.V[ctrl[name]])
            Vt = _truth_from_weights(t, rec.expression_names, rec.weights[idx])
            cases.append(Case(name, "true-source", labels, Vt, rt(P[idx] - P[0]),
                              note=f"recording performer truth, {len(idx)} frames, s = {rt.scale:.3f}",
                              frames=[int(i) for i in idx]))
    if "tracked" in sources:
        heads, neutral, ok = track_recording(rec, log)
        keep = idx[ok[idx]]
        D = heads[keep][:, src_ids] - neutral[src_ids]
        if not len(keep) and log:
            log(f"tracked: skipped, the tracker lost all {len(idx)} frames that hold an expression "
                f"({int(ok.sum())}/{len(ok)} frames tracked)")
        for name, t in (targets.items() if len(keep) else ()):
            rt = Retargeter(neutral[src_ids], t.V[ctrl[name]])
            Vt = _truth_from_weights(t, rec.expression_names, rec.weights[keep])
            cases.append(Case(name, "tracked", [str(e) for e in rec.expression[keep]], Vt, rt(D),
                              note=f"FaceTracker on {rec.path.name}: {int(ok.sum())}/{len(ok)} frames "
                                   f"tracked, {len(keep)}/{len(idx)} evaluated, s = {rt.scale:.3f}",
                              frames=[int(i) for i in keep]))
    return cases
