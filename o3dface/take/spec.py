"""Take specifications and their inputs: targets, correspondences, recording, method."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import O3DFaceError

FORMATS = ("obj", "ply", "npz", "glb", "usd", "csv", "arkit")   # arkit: livelink.csv + arkit.json
DEFAULT_FORMATS = ("npz", "glb", "csv")
PARTIAL = ".o3dface-partial"
CHUNK = 50                      # frames per tracking chunk (what a kill can lose at most)
WARMUP = 10                     # saved frames re-tracked (results dropped) when resuming
MANIFEST_FORMAT = "o3dface.manifest"


class PipelineError(O3DFaceError):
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
    drive: str = "auto"             # the glb: "deform" (moved vertices), "morphs" (the target's own ARKit
                                   # morph targets, weights solved per frame), "auto": morphs where it has them
    controls: str = "38"            # "38" | "dense" (o3dface.retarget.CONTROLS)
    soft: float | None = None       # smooth source displacements first (TargetRig.soft; None: its default)
    face: object = None            # the performer: 'largest', N (from the left), 'auto', a person 'P2'
                                   # (o3dface faces); None = auto for a video or camera, largest for the rest
    seconds: float | None = None   # stop after this many seconds of frames (--seconds; a camera's length)
    shot_neutral: str = "keep"     # colour only, after a cut: 'keep' the neutral or 'refit' it
    allow_roots: tuple = ()        # folders references inside the inputs may also reach (--allow-root)
    force: bool = False            # overwrite a finished take (its run.json) in `out` (--force)
    arkit: dict = field(default_factory=dict)   # --formats arkit: {"profile": JSON path, "calibrate_neutral": N}

    def to_dict(self):
        d = dict(self.__dict__)
        d["targets"] = [dict(t.__dict__) for t in self.targets]
        d["formats"] = list(self.formats)
        d["allow_roots"] = [str(r) for r in self.allow_roots]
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
    target: object = None           # the o3dface.target.Target it was loaded as


def load_target_spec(spec, out=None, controls="38"):
    """Scene + head mesh + checked correspondences of a TargetSpec (`o3dface.target`: its one
    set of defaults), or PipelineError with one message. `LoadedTarget.scene.describe()` says
    how it was read ("target: metres (glTF), ..."). With no correspondence file (or
    `controls="dense"` and none in it) the target is fitted (`o3dface.target.rig.take_controls`)."""
    from ..correspondence import CorrespondenceError
    from ..target import TargetError, axes_from_face, load_target, read_controls, take_controls

    try:
        t = load_target(spec.target, spec.correspondences, spec.part, spec.unit, spec.up, spec.forward,
                        name=spec.name)
    except TargetError as exc:
        _fail(f"target {exc}")
    try:
        c = read_controls(t)
    except CorrespondenceError as exc:
        _fail(f"correspondences {exc}")
    if c is not None and not c.complete:
        _fail(f"correspondences {t.correspondences}: only {c.n_picked} of {len(c)} points are picked")
    try:
        c, fitted, message = take_controls(t, out or ".", dense=controls == "dense", have=c)
    except CorrespondenceError as exc:
        _fail(f"target {spec.target}: {exc}")
    if message:
        import sys

        if fitted:                     # a take keeps its fit only once it has finished (nothing left by a failed run)
            message += " when the take finishes"
        print(message, file=sys.stderr, flush=True)
    axes_from_face(t, c)               # the face's own forward / up win over the guess
    from ..atomic import safe_name

    return LoadedTarget(safe_name(t.name, "target"), t.V, t.F, c, t.regions, spec.target, t.scene, fitted=fitted and str(fitted),
                        target=t)


def check_method(method, options):
    """(method, options) resolved and checked by o3dface.deform.registry (None: DEFAULT), or
    PipelineError with its message."""
    from ..deform import DeformError, resolve

    try:
        return resolve(method, options)
    except DeformError as exc:
        _fail(str(exc))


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
    from ..export.gltf import BASES

    if spec.glb_basis not in BASES:
        _fail(f"unknown glTF basis {spec.glb_basis!r}; known: {', '.join(BASES)}")
    spec.method, spec.options = check_method(spec.method, spec.options)
    if isinstance(spec.neutral_frames, bool) or not isinstance(spec.neutral_frames, int) or spec.neutral_frames < 0:
        _fail(f"neutral frames must be an integer >= 0 (--neutral-frames), got {spec.neutral_frames!r}")
    from ..tracking.people import parse_person

    if not (spec.face in (None, "largest", "auto") or (isinstance(spec.face, int) and not isinstance(spec.face, bool)
                                                   and spec.face >= 1) or parse_person(spec.face)):
        _fail(f"face must be 'largest', 'auto', a number >= 1 or a person P1, P2, ... (--face), got {spec.face!r}")
    if spec.seconds is not None and (isinstance(spec.seconds, bool) or not isinstance(spec.seconds, (int, float))
                                     or not 0 < spec.seconds < float("inf")):
        _fail(f"seconds must be a positive number (--seconds), got {spec.seconds!r}")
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
    src = open_recording(spec.recording)          # the cheap checks first: the fit comes after them
    try:
        if _known_empty(src):
            _fail(f"recording {spec.recording}: has no frames; nothing written")
        targets, rigs = _targets_and_rigs(spec)
    except BaseException:
        src.close()
        raise
    return formats, targets, rigs, src


def _known_empty(src):
    try:
        return len(src) == 0
    except TypeError:                  # a length the source does not know (a live camera)
        return False


def _targets_and_rigs(spec):
    drive = getattr(spec, "drive", "auto")
    if drive not in ("auto", "deform", "morphs"):
        _fail(f"unknown drive {drive!r}; known: 'auto', 'deform', 'morphs'")
    targets = [load_target_spec(t, spec.out, spec.controls) for t in spec.targets]
    if drive == "morphs":
        from ..arkit.rig import arkit_morphs

        for t in targets:
            if not arkit_morphs(t.scene):
                _fail(f"--drive morphs: target {t.name} has no morph targets named for the 52 ARKit shapes "
                      "(give it some with `o3dface rig`, or use --drive deform)")
    names = [t.name for t in targets]
    if len(set(names)) != len(names):
        _fail(f"two targets share the name {sorted({n for n in names if names.count(n) > 1})[0]!r}")
    # each deformer is built here (a bad option fails before anything is written); the
    # retargeting similarity is re-fitted to the performer's neutral once it is known
    from ..target import deform_options
    from ..tracking import canonical_mesh

    Vs, _ = canonical_mesh()
    rigs = [_rig(t, Vs, spec.method, deform_options(t.target, spec.options), spec.controls, spec.soft) for t in targets]
    return targets, rigs


def save_fitted(targets):
    """Write the correspondences the fit made (LoadedTarget.fitted) beside the outputs: called
    when the take has finished, so a failed run leaves no fit behind to be reused."""
    from ..target.fitted import save_fitted as write_fitted

    for t in targets:
        if t.fitted:
            write_fitted(t.fitted, t.correspondences, t.V, t.F)


def _rig(t, source_neutral, method, options, controls="38", soft=None):
    from ..retarget import TargetRig

    try:
        return TargetRig(t.name, t.V, t.F, t.correspondences, np.asarray(source_neutral, np.float64),
                         method=method, options=dict(options), regions=t.regions, controls=controls, soft=soft)
    except (TypeError, ValueError) as exc:
        _fail(f"method {method!r} on {t.name}: {exc}")
