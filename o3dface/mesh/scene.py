"""A target as it comes: a scene of parts, its unit, its axes and which part is the head.

    Part : one mesh of the asset (an OBJ `o`/`g` group, a glTF node's mesh, a whole PLY).
      name : str.  V : (n, 3) float64 positions in the file's units and frame (glTF: node
      transforms and the rest skin applied).  F : (m, 3) int64.
      uv : (n, 2) float64 or None (per vertex).   normals : (n, 3) float64 or None.
      colors : (n, 3) float64 in [0, 1] or None.   material : str or None.
      corner_uv : (UV (u, 2), F_uv (m, 3)) or None: per-corner UVs (OBJ `vt`, seams kept).
      ids : (n,) int64 index of each vertex in the file's own vertex list.
      source : dict, what a writer needs to put the part back (format specific).

    Scene : parts, head (the Part that is deformed), unit (mm per unit), up / forward
      (signed axis names '+Y', '-Z', ...), and how each was decided ('guessed', 'given', 'glTF').

Axes name the file's frame: up is the direction of the top of the head, forward the direction
the face looks. Nothing here moves the target; writers use unit / up / forward to convert to
what their format says (glTF: metres, +Y up, +Z forward).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from .core import MeshError

__all__ = ["Part", "Scene", "parse_axis", "parse_unit", "axis_vector", "nearest_axis", "find_head", "guess_axes",
           "UNIT_NAMES", "frame_rotation", "guess_unit"]

UNIT_NAMES = {"mm": 1.0, "millimetres": 1.0, "millimeters": 1.0, "cm": 10.0, "centimetres": 10.0,
              "centimeters": 10.0, "m": 1000.0, "metres": 1000.0, "meters": 1000.0, "in": 25.4,
              "inches": 25.4}
_SHOW_UNIT = {1.0: "millimetres", 10.0: "centimetres", 1000.0: "metres", 25.4: "inches"}
# parts that are never the face: the head is found among the others first
_NOT_HEAD = re.compile(r"eye|lash|brow|teeth|tooth|tongue|gum|mouth_socket|socket|lacrimal|occlusion|"
                       r"hair|cloth|shirt|shoe|hand|glove|pant|jacket|hat|cornea|iris|pupil|tear",
                       re.IGNORECASE)
_HEAD = re.compile(r"head|face|skin", re.IGNORECASE)


@dataclass
class Part:
    name: str
    V: np.ndarray
    F: np.ndarray
    uv: np.ndarray | None = None
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    material: str | None = None
    corner_uv: tuple | None = None
    ids: np.ndarray | None = None
    source: dict = field(default_factory=dict)

    def __repr__(self):
        return f"<Part {self.name!r} {len(self.V)} vertices, {len(self.F)} triangles>"


@dataclass
class Scene:
    path: str
    format: str
    parts: list
    head_index: int = 0
    unit: float = 1.0
    up: str = "+Y"
    forward: str = "+Z"
    how: dict = field(default_factory=dict)   # {'unit'|'up'|'forward'|'head': 'guessed'|'given'|...}
    extra: dict = field(default_factory=dict)  # format specific (glTF document, OBJ mtllib, ...)

    @property
    def head(self):
        return self.parts[self.head_index]

    def part(self, name):
        """The part called `name`, or MeshError listing the names."""
        for p in self.parts:
            if p.name == name:
                return p
        raise MeshError(f"{self.path}: no part named {name!r}; parts: {', '.join(p.name for p in self.parts)}")

    def describe(self):
        """One line: "target: metres (glTF), Y-up, faces +Z, head part 'Head' (of 7)"."""
        u = _SHOW_UNIT.get(float(self.unit), f"{self.unit:g} mm per unit")
        up = self.up[1:] if self.up.startswith("+") else self.up
        axes = self.how.get("up", "guessed")
        return (f"target: {u} ({self.how.get('unit', 'guessed')}), {up}-up, faces {self.forward} ({axes}), "
                f"head part '{self.head.name}' (of {len(self.parts)}, {self.how.get('head', 'found')})")

    def to_y_up_metres(self):
        """(4, 4) float64 matrix taking file coordinates to metres, +Y up, +Z forward."""
        M = np.eye(4)
        M[:3, :3] = frame_rotation(self.up, self.forward) * (self.unit / 1000.0)
        return M


# ------------------------------------------------------------------------- units and axes

def guess_unit(V):
    """mm per unit of a face or head V (n, 3): of mm, cm and m, the one that makes the largest
    side of its bounding box closest to 200 mm on a log scale (the rule of o3dface.deform.units)."""
    s = float(np.ptp(np.asarray(V, np.float64), axis=0).max())
    if not np.isfinite(s) or s <= 0:
        raise MeshError("cannot guess the unit of a mesh with no extent; give it (--unit)")
    return min((1.0, 10.0, 1000.0), key=lambda u: abs(np.log10(s * u / 200.0)))


def parse_unit(unit, where):
    """mm per unit from a number or a name ('mm', 'cm', 'm', 'in', 'metres', ...)."""
    if isinstance(unit, str):
        key = unit.strip().lower()
        if key in UNIT_NAMES:
            return UNIT_NAMES[key]
        try:
            unit = float(key)
        except ValueError:
            raise MeshError(f"{where}: unit must be mm per unit or one of {', '.join(sorted(set(UNIT_NAMES)))}, "
                            f"got {unit!r}") from None
    u = float(unit)
    if not np.isfinite(u) or u <= 0:
        raise MeshError(f"{where}: unit must be a positive number of mm per unit, got {unit!r}")
    return u


def parse_axis(axis, where, what="up"):
    """'+X' | '-X' | ... | '-Z' from 'y', 'Y', '+y', '-z', ...; MeshError otherwise."""
    s = str(axis).strip().upper()
    if s in ("X", "Y", "Z"):
        s = "+" + s
    if len(s) != 2 or s[0] not in "+-" or s[1] not in "XYZ":
        raise MeshError(f"{where}: {what} must be one of +X, -X, +Y, -Y, +Z, -Z, got {axis!r}")
    return s


def axis_vector(axis):
    """(3,) float64 unit vector of a signed axis name."""
    v = np.zeros(3)
    v["XYZ".index(axis[1])] = 1.0 if axis[0] == "+" else -1.0
    return v


def nearest_axis(v):
    """The signed axis name ('+Y', '-Z', ...) nearest a direction v (3,), e.g. a fitted `up`."""
    v = np.asarray(v, np.float64).reshape(3)
    a = int(np.argmax(np.abs(v)))
    return ("+" if v[a] >= 0 else "-") + "XYZ"[a]


def frame_rotation(up, forward):
    """(3, 3) rotation taking `up` to +Y and `forward` to +Z (glTF's frame)."""
    u, f = axis_vector(up), axis_vector(forward)
    if abs(u @ f) > 0.5:
        raise MeshError(f"up {up} and forward {forward} must be different axes")
    x = np.cross(u, f)                     # right-handed: X = Y x Z
    return np.stack([x, u, f])             # rows: where each file axis goes is R @ v


def guess_axes(V):
    """(up, forward) signed axis names guessed from a face or head V (n, 3).

    The face is mirror-symmetric left to right: the axis whose mirror image fits the mesh best
    is the side axis. Of the other two, up is the longer (faces and heads are taller than
    deep, busts more so), taken positive (files are seldom upside down). Forward is the side
    of the nose: the vertices nearest the extreme along it lie in a narrow strip across the
    side axis (the nose tip), while at the back they spread (a mask's edges by the ears, the
    round back of a head).
    """
    V = np.asarray(V, np.float64)
    C = V - np.median(V, axis=0)
    ext = np.ptp(V, axis=0)
    sample = C[:: max(1, len(C) // 2000)]
    from scipy.spatial import cKDTree

    tree = cKDTree(sample)
    err = []
    for a in range(3):
        M = sample.copy()
        M[:, a] *= -1
        err.append(np.median(tree.query(M)[0]) / (ext.max() or 1.0))
    side = int(np.argmin(err))
    rest = [a for a in range(3) if a != side]
    up_axis = max(rest, key=lambda a: ext[a])
    fwd_axis = [a for a in rest if a != up_axis][0]

    def spread(sign):
        z = sign * C[:, fwd_axis]
        near = z >= z.max() - 0.08 * (ext[fwd_axis] or 1.0)
        return np.ptp(C[near, side]) if near.any() else np.inf

    fwd_sign = "+" if spread(1.0) <= spread(-1.0) else "-"
    names = "XYZ"
    return "+" + names[up_axis], fwd_sign + names[fwd_axis]


# ------------------------------------------------------------------------- the head part

def find_head(parts, up="+Y", points=None):
    """Index of the head part: the part nearest the given points (k, 3) when given, else the
    largest part near the top that is not an eye, tooth, lash, hair or garment by its name."""
    if len(parts) == 1:
        return 0
    if points is not None:
        P = np.asarray(points, np.float64).reshape(-1, 3)
        from scipy.spatial import cKDTree

        d = np.stack([cKDTree(p.V).query(P)[0] for p in parts])     # (parts, k)
        return int(np.bincount(d.argmin(axis=0), minlength=len(parts)).argmax())
    u = axis_vector(up)
    heights = [p.V @ u for p in parts]
    lo = min(h.min() for h in heights)
    hi = max(h.max() for h in heights)
    span = (hi - lo) or 1.0

    def score(i):
        p = parts[i]
        name = f"{p.name} {p.material or ''}"
        top = (np.median(heights[i]) - lo) / span            # 0 bottom .. 1 top
        s = float(len(p.V))
        if _NOT_HEAD.search(name) and not re.search(r"head|face", p.name, re.IGNORECASE):
            s *= 0.01
        if _HEAD.search(name):
            s *= 4.0
        if top < 0.6:
            s *= 0.1
        return s

    return int(max(range(len(parts)), key=score))
