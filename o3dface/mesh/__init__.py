"""Triangle meshes and the targets users bring: load, validate, identify.

    V : (n, 3) float64 vertex positions
    F : (m, 3) int64 triangle vertex ids

    scene = load_scene("character.glb")        # every part, the head found, unit + axes
    print(scene.describe())   # target: metres (glTF), Y-up, faces +Z (glTF), head part 'Head' (of 7, found)
    V, F = scene.head.V, scene.head.F
    V, F = load_mesh("face.obj")               # (V, F) of the head part, for old callers

Readers are picked by file ending from `READERS` (one module per format family: obj, ply,
offstl, gltf; o3dface's own .npz here). None of them uses Open3D's readers, which crash the
process on some corrupt files: a broken file is one `MeshError` (a `ValueError`) that names
the file and the problem.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .core import MeshError, check_mesh, mesh_identity, same_mesh, save_mesh, snap_to_vertices, vertex_normals
from .scene import (Part, Scene, axis_vector, find_head, frame_rotation, guess_axes, guess_unit, nearest_axis,
                    parse_axis, parse_unit)

__all__ = ["MeshError", "check_mesh", "load_mesh", "load_scene", "save_mesh", "mesh_identity", "same_mesh",
           "snap_to_vertices", "vertex_normals", "MESH_ENDINGS", "READERS", "Part", "Scene", "parse_axis",
           "parse_unit", "guess_unit", "axis_vector", "nearest_axis", "frame_rotation"]


def _read_npz(path, name):
    """o3dface's own mesh .npz (arrays `vertices` and `triangles`, millimetres)."""
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as d:
            V, F = d["vertices"], d["triangles"]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise MeshError(f"{name}: not an o3dface mesh .npz ({type(exc).__name__}: {exc})") from None
    V, F = check_mesh(V, F, name)
    return Scene(str(path), "npz", [Part("mesh", V, F, ids=np.arange(len(V)))], unit=1.0, how={"unit": "o3dface npz"})


def _readers():
    from . import gltf, obj, offstl, ply

    return {**obj.READERS, **ply.READERS, **offstl.READERS, **gltf.READERS, ".npz": _read_npz}


READERS = _readers()
MESH_ENDINGS = tuple(READERS)


def _read(path, name):
    path = Path(path)
    if not path.is_file():
        raise MeshError(f"{name}: no such file")
    ending = path.suffix.lower()
    if ending not in READERS:
        raise MeshError(f"{name}: not a mesh file (expected one of {', '.join(MESH_ENDINGS)})")
    try:
        return READERS[ending](path, name)
    except MeshError:
        raise
    except MemoryError:
        raise MeshError(f"{name}: out of memory reading it ({path.stat().st_size / 2**20:.1f} MB)") from None
    except (TypeError, AttributeError, KeyError, IndexError, ValueError, OverflowError, RecursionError) as exc:   # a value of the wrong kind deep in a document: still the file's fault
        raise MeshError(f"{name}: malformed {ending[1:].upper()} file ({type(exc).__name__}: {exc})") from None


def load_scene(path, part=None, unit=None, up=None, forward=None, points=None, name=None):
    """Every part of a target file, its head part, unit and axes; MeshError saying why not.

    part : name of the head part (None: found, see `scene.find_head`).
    unit : mm per file unit, or 'mm' | 'cm' | 'm' | 'in' (None: glTF's metres, else guessed
      from the head's size as `o3dface.deform.units` does).
    up, forward : signed axis names '+Y', '-Z', ... (None: glTF's +Y / +Z, else guessed; a
      fitted direction vector becomes one with `nearest_axis(v)`).
    points : (k, 3) float positions (picked or fitted) on the head: the part they lie on is the head.
    """
    name = name or str(path)
    scene = _read(path, name)
    parts = []
    for p in scene.parts:
        if len(p.F) == 0:
            continue
        p.name = clean_name(p.name, "mesh")
        if p.material is not None:
            p.material = clean_name(p.material, "material")
        if p.source.get("materials"):
            p.source["materials"] = [None if m is None else clean_name(m, "material") for m in p.source["materials"]]
        p.V, p.F = check_mesh(p.V, p.F, f"{name} part {p.name!r}")
        parts.append(p)
    if not parts:
        raise MeshError(f"{name}: no triangles could be read (not a mesh, or a broken file)")
    scene.parts = parts
    how = dict(scene.how)
    is_gltf = scene.format == "gltf"
    if up is not None:
        scene.up, how["up"] = parse_axis(up, name), "given"
    if forward is not None:
        scene.forward = parse_axis(forward, name, "forward")
        how["up"] = "given"
    if part is not None:
        names = [p.name for p in parts]
        if part not in names:
            raise MeshError(f"{name}: no part named {part!r}; parts: {', '.join(names)}")
        scene.head_index, how["head"] = names.index(part), "given"
    else:
        scene.head_index = find_head(parts, scene.up if (up is not None or is_gltf) else _up_of(parts), points)
        how["head"] = "by the points" if points is not None and len(parts) > 1 else "found"
    if up is None or forward is None:
        g_up, g_fwd = ("+Y", scene.extra.get("forward", "+Z")) if is_gltf else guess_axes(scene.head.V)
        if up is None:
            scene.up = g_up
        if forward is None:
            scene.forward = g_fwd if axis_vector(g_fwd) @ axis_vector(scene.up) == 0 else \
                next(a for a in ("+Z", "+Y", "+X") if axis_vector(a) @ axis_vector(scene.up) == 0)
        how.setdefault("up", "glTF" if is_gltf else "guessed")
    frame_rotation(scene.up, scene.forward)          # refuses up == forward
    if unit is not None:
        scene.unit, how["unit"] = parse_unit(unit, name), "given"
    elif is_gltf:
        scene.unit, how["unit"] = 1000.0, "glTF"
    elif scene.format != "npz":
        scene.unit, how["unit"] = float(guess_unit(scene.head.V)), "guessed"
    scene.how = how
    return scene


def clean_name(text, default):
    """A part or material name as the writers can put it in a line of text (an OBJ `o` /
    `usemtl`, a USD prim, a glTF name): control characters (NUL, newlines) and lone
    surrogates become '_', at most 200 characters; `default` when nothing is left."""
    import re

    s = str(text).encode("utf-8", "replace").decode("utf-8")
    s = re.sub(r"[\x00-\x1f\x7f]", "_", s).strip()[:200]
    return s or default


def _up_of(parts):
    """Up guessed on the largest part (for finding the head before the head is known)."""
    return guess_axes(max(parts, key=lambda p: len(p.V)).V)[0]


def load_mesh(path, name=None, part=None):
    """(V, F) of a mesh file's head part (the whole mesh for one-part files); MeshError if not."""
    s = load_scene(path, part=part, name=name)
    return s.head.V, s.head.F
