"""The app's state without widgets: targets (mesh + picking session + rig), methods, neutral.

    m = AppModel.from_args(recording=None, targets=[], correspondences=[])   # the sample
    m.targets[0].session.pick_target(123); m.set_method("Laplacian (cotan)")
    V = m.targets[0].deform(frame_data.head - m.neutral)

Thread role: built and edited on the main thread; `TargetState.deform` runs in the worker
(it reads `rig`, which `rebuild` swaps in one assignment once a new deformer is built).
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from o3dface import correspondence as corr
from o3dface.correspondence.session import PickingSession, autosave_path_for
from o3dface.deform import DEFAULT

from .sources import source_mesh

__all__ = ["METHODS", "METHOD_LABELS", "TargetState", "AppModel", "cache_dir", "export_sequence"]

# label -> (registry name, options); the app's method chooser lists these in order
METHODS = {
    # o3dface.deform.DEFAULT, measured best on every topology (o3dface evaluate quality --topology all)
    "Default (Laplacian, fall-off)": (DEFAULT[0], dict(DEFAULT[1])),
    "RBF": ("rbf", {}),
    "Per-region RBF (hard split)": ("rbf-regions", {"blend": "none"}),
    "Per-region RBF (seam-free)": ("rbf-regions", {"blend": "smooth"}),
    "Laplacian (uniform)": ("laplacian", {"weights": "uniform"}),
    "Laplacian (convex)": ("laplacian", {"weights": "convex"}),
    "Laplacian (cotan)": ("laplacian", {"weights": "cotan"}),
}
METHOD_LABELS = tuple(METHODS)
DEFAULT_LABEL = METHOD_LABELS[0]


def cache_dir():
    """$O3DFACE_CACHE or ~/.cache/o3dface (created)."""
    p = Path(os.environ.get("O3DFACE_CACHE") or Path.home() / ".cache" / "o3dface")
    p.mkdir(parents=True, exist_ok=True)
    return p


@dataclass
class TargetState:
    """One target: mesh, its picking session and the rig that deforms it.

    V : (n, 3) float64 rest vertices.  F : (m, 3) int64.  regions : (n,) int64 or None.
    path : where Save writes the correspondences.  note : a line for the user (autosave restored).
    """

    name: str
    V: np.ndarray
    F: np.ndarray
    session: PickingSession
    path: Path
    regions: np.ndarray | None = None
    note: str | None = None
    rig: object = None
    rig_error: str | None = None
    forward: np.ndarray | None = None     # where the face looks and which way is up (mesh
    up: np.ndarray | None = None          # coordinates), from a fit or the asset; None = guess
    dense: list | None = None             # (source_vertex, target_vertex) pairs from a dense fit
    controls: str = "38"                  # "38" | "dense": what drives the rig (issue 9)
    scene: object = None                  # the whole target file (o3dface.mesh.Scene); None: a sample
    file: Path | None = None              # the target file (None: a sample target)
    followers: dict | None = None         # {part index: PartFollower} for the current controls
    target: object = None                 # the o3dface.target.Target it was loaded as (its unit)
    _rig_for: object = field(default=None, repr=False)
    _others: tuple | None = field(default=None, repr=False)
    _follow_cache: dict = field(default_factory=dict, repr=False)
    _axes: tuple | None = field(default=None, repr=False)
    _looks: tuple | None = field(default=None, repr=False)

    def view_axes(self):
        """(right, up, forward) unit (3,) axes of the face for the initial view
        (o3dface.app.framing.face_axes: the known forward/up, else principal axes + symmetry)."""
        key = (None if self.forward is None else tuple(self.forward), None if self.up is None else tuple(self.up))
        if self._axes is None or self._axes[0] != key:
            from .framing import face_axes

            self._axes = (key, face_axes(self.V, self.F, forward=self.forward, up=self.up))
        return self._axes[1]

    def deform(self, displacement):
        """(468, 3) source displacement -> (n, 3) deformed vertices (rest while no rig)."""
        rig = self.rig
        if rig is None or displacement is None:
            return self.V
        return rig.deform(displacement)

    def rebuild(self, method, options, source_neutral):
        """Build a rig for the current correspondences and method (worker or builder thread).

        Keeps serving the old rig until the new one is ready; an incomplete or unusable set
        of correspondences leaves the old rig and records why in `rig_error`.
        """
        from o3dface.retarget import TargetRig

        c = self.session.c
        if not c.complete:
            self.rig_error = f"{self.name}: {c.n_picked} / {len(c)} picked: retargeting waits for all 38"
            return False
        from o3dface.target import deform_options

        try:
            rig = TargetRig(self.name, self.V, self.F, c, source_neutral, method=method,
                            options=options if self.target is None else deform_options(self.target, options),
                            regions=self.regions)
        except (ValueError, np.linalg.LinAlgError) as exc:
            self.rig_error = f"{self.name}: {exc}"
            return False
        note = set_rig_controls(rig, self.controls, self.name)
        followers = self._followers(c)
        self.rig, self.rig_error, self._rig_for = rig, note, (c, method, tuple(sorted(options.items())), self.controls)
        self.followers = followers
        return True

    def other_parts(self):
        """(V (q, 3) float64, F (r, 3) int64) of every part but the face, in one mesh (the
        file's frame), or None for a one-part target."""
        if self.scene is None or len(self.scene.parts) < 2:
            return None
        if self._others is None:
            others = [p for i, p in enumerate(self.scene.parts) if i != self.scene.head_index]
            base = np.cumsum([0] + [len(p.V) for p in others])
            self._others = (np.concatenate([p.V for p in others]).astype(np.float64),
                            np.concatenate([np.asarray(p.F, np.int64) + b for p, b in zip(others, base)]))
        return self._others

    def follow(self, head_V):
        """(q, 3) the other parts (as other_parts) moved with the face head_V (n, 3) by their
        rules (o3dface.deform.parts), at rest where a part has no follower; None for one part.
        Worker thread (it reads `followers`, which `rebuild` swaps in one assignment)."""
        rest = self.other_parts()
        if rest is None:
            return None
        followers = self.followers
        if not followers or head_V is self.V:
            return rest[0]
        out = []
        for i, p in enumerate(self.scene.parts):
            if i == self.scene.head_index:
                continue
            f = followers.get(i)
            out.append(p.V if f is None else f(head_V))
        return np.concatenate(out)

    def looks(self):
        """([apps.looks.Piece], [note]) of this target's file with this head part (cached), or
        ([], []) for a sample target or a file without materials."""
        key = None if self.scene is None else self.scene.head_index
        if self._looks is None or self._looks[0] != key:
            from .looks import scene_pieces

            self._looks = (key, scene_pieces(self.scene))
        return self._looks[1]

    def _followers(self, c):
        """{part index: PartFollower} of the parts that move with this face for the controls c,
        or None for one part: `o3dface.take.export.part_followers` with this target's cache (a
        part whose rule cannot be set up stays at rest). Builder thread."""
        if self.scene is None or len(self.scene.parts) < 2:
            return None
        from o3dface.target import part_followers

        return part_followers(self.scene, (c.target_vertices, c.names), cache=self._follow_cache, skip_errors=True)

    @property
    def parts(self):
        """Names of the target file's parts (one name for a one-part file; () for a sample)."""
        return () if self.scene is None else tuple(p.name for p in self.scene.parts)

    @property
    def part(self):
        """Name of the part that is the face (None for a sample target)."""
        return None if self.scene is None else self.scene.head.name

    def needs_rebuild(self, method, options):
        return self._rig_for != (self.session.c, method, tuple(sorted(options.items())), self.controls)


CONTROLS = {"38 points": "38", "dense": "dense"}     # chooser label -> TargetRig controls


def set_rig_controls(rig, controls, name="target"):
    """Drive `rig` with "38" or "dense" controls (`TargetRig.set_controls`); returns None, or a
    line saying why not (e.g. a method whose conditioning check refuses dense controls)."""
    try:
        rig.set_controls(controls)
    except ValueError as exc:
        return str(exc)
    return None


class AppModel:
    """Everything the window shows, minus the widgets.

    source : (V (468, 3), F) source mesh.  targets : list of TargetState.  method : label in
    METHODS.  sigma : RBF width (mm, None = the deformer's default).  neutral : (468, 3) or None.
    """

    def __init__(self, targets, method=DEFAULT_LABEL):
        self.source = source_mesh()
        self.targets = targets
        self.method = method
        self.sigma = None
        self.neutral = None
        self.active = 0
        self._build_lock = threading.Lock()
        self._parts = {}                # {target index: {part name: TargetState}} (choose_part)
        self.build_ms = {}

    # ---- construction --------------------------------------------------------------------
    @classmethod
    def from_args(cls, targets=(), correspondences=(), on_change=None, picks_dir=None, part=None):
        """Targets from mesh paths or sample names with their correspondence files (None: the
        file beside the mesh when there is one, else start unpicked), or the two sample targets
        when `targets` is empty (a sample's edited copy of its shipped file lives in `picks_dir`,
        default <cache>/correspondences). `part` names the head
        part of multi-part targets (default: found). Targets load through `o3dface.target`,
        with the defaults `retarget` and `fit` use (a TargetError, a ValueError, names the file)."""
        from o3dface.sample import TARGET_NAMES
        from o3dface.target import axes_from_face, correspondences_beside, load_target

        out = []
        src = source_mesh()
        names = list(targets) or list(TARGET_NAMES)
        correspondences = list(correspondences) + [None] * (len(names) - len(correspondences))
        for path, cpath in zip(names, correspondences):
            t = load_target(path, cpath, part=part)              # its errors already name the file
            if t.is_sample:                                      # edited copies of its shipped file
                work = Path(cpath) if cpath else Path(picks_dir or cache_dir() / "correspondences") / f"{t.name}.json"
                state = _open_target(t.name, t.V, t.F, t.regions, work, t.correspondences, src, on_change)
            else:
                work = Path(cpath) if cpath else correspondences_beside(path)
                state = _open_target(t.name, t.V, t.F, None, work, work if work.exists() else None, src, on_change)
                axes_from_face(t, state.session.c)       # picked controls: the face's own axes win
                state.forward, state.up, state.scene, state.file = t.forward, t.up, t.scene, Path(path)
            state.target = t
            out.append(state)
        return cls(out)

    # ---- which part is the face ----------------------------------------------------------
    def choose_part(self, k, part, on_change=None):
        """Make part `part` (a name in target k's file) its face; returns one line for the user.

        The target's picks, rig and view axes belong to its face part, so another part gets its
        own TargetState: its correspondences are read from <file>.<part>.correspondences.json
        (or its autosave) when there, else it starts unpicked (the old part's are not valid on
        it). The state of every part chosen before is kept, so choosing a part again restores
        it. Main thread; the rig builder picks the new state up at its next rebuild. A part file
        that cannot be read is a CorrespondenceError (a ValueError) naming it; nothing changes.
        """
        t = self.targets[k]
        if part not in t.parts:
            raise ValueError(f"{t.name}: no part named {part!r}; parts: {', '.join(t.parts)}")
        if part == t.part:
            return f"{t.name}: {part!r} is already the face"
        cache = self._parts.setdefault(k, {})
        cache[t.part] = t
        new = cache.get(part)
        if new is None:
            new = _part_target(t, part, self.source, on_change)
            cache[part] = new
        with self._build_lock:
            self.targets[k] = new
        if new.session.n_picked == 0 and not new.session.suggested:
            return (f"{t.name}: the face is now part {part!r} ({len(new.V)} vertices); the correspondences of "
                    f"{t.part!r} are not valid on it: pick the 38 points or press Auto-fit")
        return f"{t.name}: the face is now part {part!r} ({new.session.progress} picked)" + \
            (f"; {new.note}" if new.note else "")

    # ---- methods -------------------------------------------------------------------------
    def method_spec(self, label=None):
        """(registry name, options) of a method label (default: the current one)."""
        name, opts = METHODS[label or self.method]
        opts = dict(opts)
        if name.startswith("rbf") and self.sigma is not None:
            opts["sigma"] = float(self.sigma)
        return name, opts

    def rebuild_rigs(self):
        """Bring every target's rig up to date with its correspondences and the method.

        Safe to call from a builder thread; returns {target: ms} of the rebuilt ones.
        """
        name, opts = self.method_spec()
        done = {}
        with self._build_lock:
            for t in self.targets:
                if t.needs_rebuild(name, opts):
                    t0 = time.perf_counter()
                    if t.rebuild(name, opts, self.source[0]):
                        done[t.name] = (time.perf_counter() - t0) * 1e3
        self.build_ms.update(done)
        return done

    def errors(self):
        return [t.rig_error for t in self.targets if t.rig_error]


def _part_target(t, part, src, on_change=None):
    """A TargetState for part `part` of target t's file as its face (see AppModel.choose_part)."""
    from o3dface.target import with_face

    scene = with_face(t.scene, part)                 # the same parts, another head
    base = Path(t.file) if t.file is not None else Path(t.path)
    work = base.with_name(f"{base.name.split('.')[0]}.{part}.correspondences.json")
    H = scene.head
    new = _open_target(t.name, H.V, H.F, None, work, None, src, on_change)   # CorrespondenceError: a bad file
    new.forward, new.up, new.scene, new.file = t.forward, t.up, scene, t.file
    new.controls, new.target = t.controls, t.target
    return new


def _open_target(name, V, F, regions, work, shipped, src, on_change):
    """A TargetState whose session reads `work` (or its autosave) when it exists, else `shipped`
    (a file to start from) or nothing (unpicked)."""
    note = None
    if Path(work).exists():
        session, note = PickingSession.open(work, src, (V, F), on_change=on_change)
    else:
        auto = autosave_path_for(work)
        if shipped is not None:
            c = corr.load_correspondences(shipped, target=(V, F), source=src)
        else:
            c = corr.new_correspondences(target=(V, F), source=src)
        restored = None
        if auto.exists():
            try:
                restored = corr.load_correspondences(auto, target=(V, F), source=src)
            except corr.CorrespondenceError as exc:
                note = f"{name}: ignored an unreadable autosave ({exc})"
        if restored is not None:
            c = restored
            note = f"{name}: restored unsaved picks from {auto} ({c.n_picked} / {len(c)} picked)"
        from o3dface.correspondence.session import suggested_from_meta

        session = PickingSession(c, src, (V, F), autosave_path=auto, on_change=on_change,
                                 suggested=suggested_from_meta(c))
    return TargetState(name, np.asarray(V, np.float64), np.asarray(F, np.int64), session, Path(work),
                       regions=regions, note=note)


def _write_scene(path, t, seq, times):
    """The target's own scene animated (as `retarget` writes it): seq (T, n, 3) head frames."""
    from o3dface.export.gltf import write_scene_glb
    from o3dface.target import part_frames

    c = t.session.c
    followers = t._followers(c) if c.complete else None       # as the view moves them; else at rest
    write_scene_glb(path, t.scene, part_frames(t.scene, lambda: iter([seq]), followers), times)


def export_sequence(model, frames, neutral, fps, out):
    """Deform `frames` (FrameData list) for every target; write <out>/<target>.npz and .glb.

    neutral : (468, 3) source neutral or None.  Returns one line for the user. Worker thread.
    """
    from o3dface.export import save_animation, write_glb

    out = Path(out)
    if not frames:
        return "nothing to export yet: no frames have been read"
    try:
        times = np.arange(len(frames)) / float(fps)
        for t in model.targets:
            seq = np.stack([t.deform(None if f.head is None or neutral is None else f.head - neutral) for f in frames])
            meta = {"method": model.method, "frames": [int(f.index) for f in frames]}
            save_animation(out / f"{t.name}.npz", t.V, t.F, seq, times, meta=meta)
            if t.scene is None:
                write_glb(out / f"{t.name}.glb", t.V, t.F, seq, times, name=t.name)
            else:                       # the whole character, its other parts following the face
                _write_scene(out / f"{t.name}.glb", t, seq, times)
    except (OSError, ValueError) as exc:
        return f"export failed: {exc}"
    return f"exported {len(frames)} frames per target to {out}/"


def export_take(model, frames, neutral, fps, folder):
    """export_sequence into `folder` as a take `o3dface view` shows: the .npz + .glb per target
    and a run.json naming them. Returns (one line for the user, True when written). Worker thread."""
    from o3dface import atomic

    folder = Path(folder)
    line = export_sequence(model, frames, neutral, fps, folder)
    if not line.startswith("exported"):
        return line, False
    targets = {t.name: {"outputs": [f"{t.name}.glb", f"{t.name}.npz"]} for t in model.targets}
    atomic.write_json(folder / "run.json", {"format": "o3dface.run", "version": 1, "name": folder.name,
                                            "recording": "o3dface app", "method": model.method, "fps": float(fps),
                                            "frames": len(frames), "tracked": len(frames), "targets": targets})
    return line, True

