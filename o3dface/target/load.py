"""A target by name or path -> a `Target`: its scene, head part, unit, axes, materials and
correspondence file, with ONE set of defaults for `retarget`, `fit`, the app and the benches.

The defaults (each was decided differently by each command before):

  name            the sample's name, else the file's stem (`name=` overrides)
  parts           every part of the file (`o3dface.mesh.load_scene`); samples are one part 'face'
  head part       given (`part=`), else the part the correspondence file's points lie on, else
                  found (`o3dface.mesh.scene.find_head`: the largest skin-like part near the top)
  unit            given, else glTF's metres, else guessed from the head's size (mm, cm or m);
                  samples are millimetres
  up / forward    given, else from the face where its controls are known (`axes_from_face`: the
                  eye line, eyes over mouth, the nose in front; wins over any guess), else glTF's
                  +Y / +Z, else guessed from the head's symmetry
  correspondences given, else the sample's own file, else `<mesh>.correspondences.json` beside
                  the mesh when there is one (what the app saves), else none: the target is
                  fitted when opened (`o3dface.target.rig`)

    t = load_target("tests/assets/ict_character.glb")
    t.V, t.F            # (n, 3) float64, (m, 3) int64: the head part, in the file's units and axes
    t.scene.describe()  # "target: metres (glTF), Y-up, faces +Z (glTF), head part 'face' (of 17, ...)"

Errors: `TargetError` (a `o3dface.mesh.MeshError`, so a ValueError) naming the file and the problem.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..mesh import MeshError, Part, Scene, axis_vector, load_scene

__all__ = ["Target", "TargetError", "load_target", "correspondences_beside", "deform_options", "picked_positions",
           "face_axes", "axes_from_face"]


class TargetError(MeshError):
    """A target that cannot be loaded; the message names it and says why."""


@dataclass
class Target:
    """A loaded target.

    name : str.  source : str, what was asked for (a sample name or a path).
    scene : o3dface.mesh.Scene, every part; `scene.head` is the part that is deformed.
    regions : (n,) int64 or None (the samples' top / middle / bottom labels).
    correspondences : Path or None, the file its controls are read from (see the defaults).
    is_sample : bool.
    """

    name: str
    source: str
    scene: Scene
    regions: np.ndarray | None = None
    correspondences: Path | None = None
    is_sample: bool = False

    @property
    def V(self):
        """(n, 3) float64 rest vertices of the head part."""
        return self.scene.head.V

    @property
    def F(self):
        """(m, 3) int64 triangles of the head part."""
        return self.scene.head.F

    @property
    def part(self):
        """Name of the head part."""
        return self.scene.head.name

    @property
    def parts(self):
        """Names of every part, the head's included."""
        return tuple(p.name for p in self.scene.parts)

    @property
    def unit(self):
        """mm per unit of the file."""
        return float(self.scene.unit)

    @property
    def unit_known(self):
        """True where the unit was given or read from the format (not guessed from the size)."""
        return self.scene.how.get("unit", "guessed") != "guessed"

    @property
    def forward(self):
        """(3,) float64 unit vector: where the face looks, in file coordinates."""
        return axis_vector(self.scene.forward)

    @property
    def up(self):
        """(3,) float64 unit vector: the top of the head, in file coordinates."""
        return axis_vector(self.scene.up)

    @property
    def materials(self):
        """{part name: material name or None}."""
        return {p.name: p.material for p in self.scene.parts}


def correspondences_beside(path):
    """The correspondence file a mesh keeps beside it: face.obj -> face.correspondences.json."""
    return Path(path).with_suffix(".correspondences.json")


def load_target(target, correspondences=None, part=None, unit=None, up=None, forward=None, name=None):
    """Target for a sample name ('target-a', 'target-b') or a mesh path; TargetError if not.

    correspondences : path of its correspondence file (None: the defaults above).
    part, unit, up, forward : as `o3dface.mesh.load_scene` (None: the defaults above).
    """
    from ..sample import TARGET_NAMES, correspondences_path
    from ..sample import load_target as load_sample

    target = str(target)
    if target in TARGET_NAMES:
        t = load_sample(target)
        scene = Scene(target, "npz", [Part("face", t.V, t.F, ids=np.arange(len(t.V)))], unit=1.0,
                      how={"unit": "sample", "up": "sample", "head": "sample"})
        corr = Path(correspondences) if correspondences else correspondences_path(target)
        return Target(name or target, target, scene, t.regions, corr, is_sample=True)
    corr = Path(correspondences) if correspondences else None
    if corr is None and correspondences_beside(target).is_file():
        corr = correspondences_beside(target)
    points = picked_positions(corr) if part is None and corr is not None else None
    try:
        scene = load_scene(target, part=part, unit=unit, up=up, forward=forward, points=points)
    except MeshError as exc:
        raise TargetError(str(exc)) from None
    except OSError as exc:
        raise TargetError(f"{target}: cannot be read ({exc.strerror or exc})") from None
    return Target(name or Path(target).stem, target, scene, None, corr)


def picked_positions(path):
    """(k, 3) target positions saved in a correspondence file, or None (the file's own problems
    are reported when it is loaded against the head part)."""
    from ..safeio import load_json

    try:
        doc = load_json(path, max_bytes=16 << 20, what="correspondence file")     # bounded, regular files only
        P = np.array([p["target_position"] for p in doc.get("points", []) if p.get("target_position")], np.float64)
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return None
    return P if P.ndim == 2 and P.shape[1:] == (3,) and len(P) and np.isfinite(P).all() else None


def deform_options(target, options):
    """The method options with the target's unit where it was given or read (not guessed), so
    a deformer's millimetre options mean millimetres on it (samples: 1.0, millimetres)."""
    options = dict(options or {})
    if "unit" in options or not target.unit_known:
        return options
    return {**options, "unit": target.unit}


_EYE_L, _EYE_R = ("eye_outer_l", "eye_inner_l"), ("eye_outer_r", "eye_inner_r")
_MOUTH = ("mouth_corner_l", "mouth_corner_r")


def face_axes(V, c):
    """(right, up, forward) (3,) float64 unit vectors of the face in V's frame from its controls,
    or None where the eye, mouth and nose points are not all picked.

    V : (n, 3) float the head.  c : Correspondences on it. right runs from the face's right eye
    to its left (+X in glTF's frame), up from the mouth to the eyes, made square to right;
    forward = right x up (+Z), and the nose tip lies in front of the eyes (checked).
    """
    names = _EYE_L + _EYE_R + _MOUTH + ("nose_tip",)
    try:
        ids = {n: int(c.target_vertices[c.index(n)]) for n in names}
    except (ValueError, KeyError, AttributeError):
        return None
    if min(ids.values()) < 0:
        return None
    V = np.asarray(V, np.float64)
    P = {n: V[i] for n, i in ids.items()}
    left, right_eye = np.mean([P[n] for n in _EYE_L], 0), np.mean([P[n] for n in _EYE_R], 0)
    x = left - right_eye
    y = (left + right_eye) / 2 - np.mean([P[n] for n in _MOUTH], 0)
    if np.linalg.norm(x) == 0:
        return None
    x = x / np.linalg.norm(x)
    y = y - (y @ x) * x
    if np.linalg.norm(y) == 0:
        return None
    y = y / np.linalg.norm(y)
    z = np.cross(x, y)
    if (P["nose_tip"] - (left + right_eye) / 2) @ z <= 0:      # a mirrored face or mislabelled points
        return None
    return x, y, z


def axes_from_face(target, c):
    """Take the target's up / forward from its controls c (`face_axes`, snapped to the nearest
    axes) where they were not given; the scene says 'from the face'. Returns True if it did."""
    from ..mesh import nearest_axis

    how = target.scene.how
    if target.is_sample or how.get("up") == "given" or c is None:
        return False
    axes = face_axes(target.V, c)
    if axes is None:
        return False
    up, forward = nearest_axis(axes[1]), nearest_axis(axes[2])
    if up[1] == forward[1]:                  # the face sits near 45 degrees: keep what there was
        return False
    target.scene.up, target.scene.forward = up, forward
    target.scene.how = {**how, "up": "from the face"}
    return True
