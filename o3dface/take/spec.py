"""Take specifications and their inputs: targets, correspondences, recording, method."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FORMATS = ("obj", "ply", "npz", "glb", "usd", "csv", "arkit")   # arkit: livelink.csv + arkit.json
DEFAULT_FORMATS = ("npz", "glb", "csv")
PARTIAL = ".o3dface-partial"
CHUNK = 50                      # frames per tracking chunk (what a kill can lose at most)
WARMUP = 10                     # saved frames re-tracked (results dropped) when resuming
MANIFEST_FORMAT = "o3dface.manifest"


class PipelineError(ValueError):
    """A take that cannot run, with a message that says why (becomes UserError in main)."""


@dataclass
class TargetSpec:
    """A target: a sample name ('target-a') or a mesh path, and its correspondence file
    (None: the sample's own file, for sample targets only); the head part's name, the unit
    (mm per unit or 'mm' | 'cm' | 'm' | 'in') and the up / forward axes ('+Y', '-Z', ...) where
    the guess is not wanted."""

    target: str
    correspondences: str | None = None
    name: str | None = None
    part: str | None = None
    unit: str | float | None = None
    up: str | None = None
    forward: str | None = None


@dataclass
class TakeSpec:
    """One recording onto its targets, written to `out`."""

    recording: str
    targets: list
    out: str
    method: str | None = None       # None: o3dface.deform.DEFAULT (its options under `options`)
    options: dict = field(default_factory=dict)
    formats: tuple = DEFAULT_FORMATS
    name: str | None = None
    neutral_frames: int = 10
    filter: bool = True
    resume: bool = False
    glb_basis: str = "auto"
    controls: str = "38"            # "38" | "dense" (o3dface.retarget.CONTROLS)
    soft: float | None = None       # smooth source displacements first (TargetRig.soft; None: its default)
    face: object = None            # the performer: 'largest', N (from the left), 'auto'; None = auto for a
                                   # video file, largest for the rest
    shot_neutral: str = "keep"     # colour only, after a cut: 'keep' the neutral or 'refit' it
    arkit: dict = field(default_factory=dict)   # --formats arkit: {"profile": JSON path, "calibrate_neutral": N}

    def to_dict(self):
        d = dict(self.__dict__)
        d["targets"] = [dict(t.__dict__) for t in self.targets]
        d["formats"] = list(self.formats)
        return d


# ------------------------------------------------------------------------- loading inputs

def _fail(msg):
    raise PipelineError(msg)


@dataclass
class LoadedTarget:
    """A loaded target: the head part (V, F) that is deformed, in the target's own units and
    axes, and the whole scene it came in (o3dface.mesh.Scene) for the exporters."""

    name: str
    V: np.ndarray
    F: np.ndarray
    correspondences: object
    regions: np.ndarray | None
    source: str
    scene: object = None
    fitted: str | None = None       # the fit made the correspondences: save them here


def load_target_spec(spec, out=None, controls="38"):
    """Scene + head mesh + checked correspondences of a TargetSpec, or PipelineError with one
    message. `LoadedTarget.scene.describe()` says how it was read ("target: metres (glTF), ...").
    With no correspondence file (or `controls="dense"` and none in it) the target is fitted."""
    from ..correspondence import CorrespondenceError, load_correspondences
    from ..mesh import MeshError, Part, Scene, load_scene
    from ..sample import TARGET_NAMES, correspondences_path, load_target

    regions = None
    given = {k: getattr(spec, k, None) for k in ("part", "unit", "up", "forward")}
    if spec.target in TARGET_NAMES:
        t = load_target(spec.target)
        V, F, regions, name = t.V, t.F, t.regions, spec.target
        corr = spec.correspondences or str(correspondences_path(spec.target))
        scene = Scene(spec.target, "npz", [Part("face", V, F, ids=np.arange(len(V)))], unit=1.0,
                      how={"unit": "sample", "up": "sample", "head": "sample"})
    else:
        if given["part"] is None and spec.correspondences:
            given["points"] = _picked_positions(spec.correspondences)   # the head is where they were picked
        try:
            scene = load_scene(spec.target, **given)
        except MeshError as exc:
            _fail(f"target {exc}")
        V, F = scene.head.V, scene.head.F
        name = Path(spec.target).stem
        corr = spec.correspondences
    c = None
    if corr is not None:
        try:
            c = load_correspondences(corr, target=(V, F))
        except CorrespondenceError as exc:
            _fail(f"correspondences {exc}")
        if not c.complete:
            _fail(f"correspondences {corr}: only {c.n_picked} of {len(c)} points are picked")
    fitted = None
    if c is None or (controls == "dense" and not c.dense):   # the zero-click fit (issue 9)
        import sys

        from ..correspondence.cli import correspondences_for_take

        try:
            c, fitted, message = correspondences_for_take(V, F, spec.name or name, out or ".", have=c,
                                                          dense=controls == "dense")
        except CorrespondenceError as exc:
            _fail(f"target {spec.target}: {exc}")
        print(message, file=sys.stderr, flush=True)
    return LoadedTarget(spec.name or name, V, F, c, regions, spec.target, scene, fitted=fitted and str(fitted))


def _picked_positions(path):
    """(k, 3) target positions saved in a correspondence file, or None (the file's own problems
    are reported when it is loaded against the head part)."""
    import json
    import os

    try:
        if os.path.getsize(path) > (16 << 20):
            return None
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
        P = np.array([p["target_position"] for p in doc.get("points", []) if p.get("target_position")], np.float64)
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return None
    return P if P.ndim == 2 and P.shape[1:] == (3,) and len(P) and np.isfinite(P).all() else None


def check_method(method, options):
    from ..deform import DEFORMERS

    if method is None:                 # o3dface.deform.DEFAULT
        return
    if method not in DEFORMERS:
        _fail(f"unknown method {method!r}; known: {', '.join(sorted(DEFORMERS))}")
    if not isinstance(options, dict):
        _fail("method options must be an object of name: value")


def check_formats(formats):
    bad = [f for f in formats if f not in FORMATS]
    if bad:
        _fail(f"unknown output format {bad[0]!r}; known: {', '.join(FORMATS)}")
    return tuple(dict.fromkeys(formats))


def open_recording(path):
    from ..capture import SourceError, open_source

    if str(path) == "sample":
        from ..sample.recording import ensure_sample_recording

        path = ensure_sample_recording()
    from ..arkit.weights import WeightsError, is_weights_file

    if is_weights_file(path):            # ARKit weights (Live Link Face CSV, MediaPipe JSON/CSV)
        from ..arkit.take import WeightsSource

        try:
            return WeightsSource(path)
        except WeightsError as exc:
            _fail(f"recording {exc}")
    try:
        return open_source(path)
    except SourceError as exc:
        _fail(f"recording {exc}" if str(path) not in str(exc) else str(exc))


def prepare(spec):
    """Everything a take needs that can fail on bad input, before any file is written."""
    formats = check_formats(spec.formats)
    from ..export.basis import BASES

    if spec.glb_basis not in BASES:
        _fail(f"unknown glTF basis {spec.glb_basis!r}; known: {', '.join(BASES)}")
    if spec.method is None:
        from ..deform import DEFAULT

        spec.method, spec.options = DEFAULT[0], {**DEFAULT[1], **(spec.options or {})}
    check_method(spec.method, spec.options)
    if isinstance(spec.neutral_frames, bool) or not isinstance(spec.neutral_frames, int) or spec.neutral_frames < 0:
        _fail(f"neutral frames must be an integer >= 0 (--neutral-frames), got {spec.neutral_frames!r}")
    if not (spec.face in (None, "largest", "auto") or (isinstance(spec.face, int) and not isinstance(spec.face, bool)
                                                   and spec.face >= 1)):
        _fail(f"face must be 'largest', 'auto' or a number >= 1 (--face), got {spec.face!r}")
    if spec.shot_neutral not in ("keep", "refit"):
        _fail(f"shot neutral must be 'keep' or 'refit' (--shot-neutral), got {spec.shot_neutral!r}")
    if spec.arkit:
        from ..arkit.take import check_arkit_options

        check_arkit_options(spec.arkit, _fail)
    if not spec.targets:
        _fail("no target given (--target)")
    if spec.controls not in ("38", "dense"):
        _fail(f"unknown controls {spec.controls!r}; known: 38, dense")
    if spec.soft is not None and (isinstance(spec.soft, bool) or not isinstance(spec.soft, (int, float))
                                  or not spec.soft >= 0):
        _fail(f"soft must be a number >= 0 (--soft), got {spec.soft!r}")
    targets = [load_target_spec(t, spec.out, spec.controls) for t in spec.targets]
    names = [t.name for t in targets]
    if len(set(names)) != len(names):
        _fail(f"two targets share the name {sorted({n for n in names if names.count(n) > 1})[0]!r}")
    # each deformer is built here (a bad option fails before anything is written); the
    # retargeting similarity is re-fitted to the performer's neutral once it is known
    from ..tracking import canonical_mesh

    Vs, _ = canonical_mesh()
    rigs = [_rig(t, Vs, spec.method, _with_unit(spec.options, t), spec.controls, spec.soft) for t in targets]
    src = open_recording(spec.recording)
    from ..correspondence import save_correspondences

    for t in targets:          # fitted files are written once every input has been checked
        if t.fitted:
            save_correspondences(t.fitted, t.correspondences, source=canonical_mesh(), target=(t.V, t.F))
    return formats, targets, rigs, src


def _with_unit(options, t):
    """The method options with the target's unit where it was given or read (not guessed), so
    the deformer's millimetre options mean millimetres on it."""
    how = (t.scene.how.get("unit") if t.scene is not None else None) or "guessed"
    if "unit" in options or how == "guessed":
        return dict(options)
    return {**options, "unit": float(t.scene.unit)}


def _rig(t, source_neutral, method, options, controls="38", soft=None):
    from ..retarget import TargetRig

    try:
        return TargetRig(t.name, t.V, t.F, t.correspondences, np.asarray(source_neutral, np.float64),
                         method=method, options=dict(options), regions=t.regions, controls=controls, soft=soft)
    except (TypeError, ValueError) as exc:
        _fail(f"method {method!r} on {t.name}: {exc}")
