"""Wavefront OBJ: `v` (with optional colours), `vt`, `vn`, `f` (polygons fan-split), any
whitespace, negative (relative) indices, line continuations, `o` / `g` parts, `usemtl` /
`mtllib` kept.

The file's `v` order is kept (vertex ids picked in Blender or MeshLab stay valid): a file
whose faces all belong to one part gives one part holding every `v`, in order; a file of
several `o` (or, without `o`, several `g`) groups gives a part per group, each with the
vertices its faces use, in file order (`part.ids` maps them back).
"""

from __future__ import annotations

import numpy as np

from .core import MeshError
from .scene import Part, Scene

__all__ = ["read_obj", "READERS"]


def _index(tok, count, lineno, name, what):
    i = int(tok)
    if i == 0:
        raise MeshError(f"{name}: malformed OBJ at line {lineno}: {what} index 0 (OBJ counts from 1)")
    return i - 1 if i > 0 else count + i


MAX_LINE = 1 << 20     # characters in one logical line (continuations joined): longer is refused


def _lines(fh, name):
    """(line number, tokens) with backslash continuations joined and comments dropped; linear
    in the file's size (pieces gathered in a list), MeshError past MAX_LINE characters."""
    held, size, start = [], 0, 0
    for lineno, line in enumerate(fh, 1):
        if len(line) > MAX_LINE:
            raise MeshError(f"{name}: malformed OBJ at line {lineno}: a line longer than {MAX_LINE} characters")
        line = line.split("#", 1)[0].rstrip()
        if line.endswith("\\"):
            held.append(line[:-1])
            size += len(line)
            start = start or lineno
            if size > MAX_LINE:
                raise MeshError(f"{name}: malformed OBJ at line {start}: a logical line (joined by '\\') longer "
                                f"than {MAX_LINE} characters")
            continue
        if held:
            held.append(line)
            toks = " ".join(held).split()
        else:
            toks = line.split()
        yield (start or lineno), toks
        held, size, start = [], 0, 0


def read_obj(path, name):
    """Scene of an OBJ file (see the module docstring); MeshError for a malformed one."""
    V, C, UV, N = [], [], [], []
    groups = {}         # (o name, g name) -> [(line, material, [(v, vt, vn) per corner])]
    mtllib, material, obj_name, group = [], None, None, None
    have_o = False
    lineno = 0
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            for lineno, toks in _lines(fh, name):
                if not toks:
                    continue
                key = toks[0]
                if key == "v":
                    V.append([float(x) for x in toks[1:4]])
                    if len(V[-1]) != 3:
                        raise ValueError
                    if len(toks) >= 7:
                        C.append((len(V) - 1, [float(x) for x in toks[4:7]]))
                elif key == "vt":
                    uv = [float(x) for x in toks[1:3]]
                    UV.append(uv + [0.0] * (2 - len(uv)))
                elif key == "vn":
                    N.append([float(x) for x in toks[1:4]])
                    if len(N[-1]) != 3:
                        raise ValueError
                elif key == "f":
                    corners = []
                    nv, nt, nn = len(V), len(UV), len(N)
                    for tok in toks[1:]:
                        bits = tok.split("/")
                        v = int(bits[0])
                        v = v - 1 if v > 0 else (nv + v if v < 0 else _index(bits[0], nv, lineno, name, "vertex"))
                        t = n = -1
                        if len(bits) > 1 and bits[1]:
                            t = int(bits[1])
                            t = t - 1 if t > 0 else (nt + t if t < 0 else _index(bits[1], nt, lineno, name, "texture"))
                        if len(bits) > 2 and bits[2]:
                            n = int(bits[2])
                            n = n - 1 if n > 0 else (nn + n if n < 0 else _index(bits[2], nn, lineno, name, "normal"))
                        corners.append((v, t, n))
                    if len(corners) < 3:
                        raise MeshError(f"{name}: malformed OBJ at line {lineno}: a face needs 3 or more vertices")
                    groups.setdefault((obj_name, group), []).append((lineno, material, corners))
                elif key == "o":
                    obj_name, have_o = " ".join(toks[1:]) or "object", True
                elif key == "g":
                    group = " ".join(toks[1:]) or "default"
                elif key == "usemtl":
                    material = " ".join(toks[1:]) or None
                elif key == "mtllib":
                    mtllib.extend(toks[1:])
    except MeshError:
        raise
    except (ValueError, IndexError):
        raise MeshError(f"{name}: malformed OBJ at line {lineno}") from None
    except OSError as exc:
        raise MeshError(f"{name}: cannot be read ({exc.strerror or exc})") from None
    if not V or not groups:
        raise MeshError(f"{name}: no triangles could be read (not a mesh, or a broken file)")
    V = np.array(V, np.float64)
    UV = np.array(UV, np.float64).reshape(-1, 2)
    N = np.array(N, np.float64).reshape(-1, 3)
    colors = None
    if len(C) == len(V):
        colors = np.array([c for _, c in C], np.float64)
        colors = colors / 255.0 if colors.max() > 1.0 else colors
    # parts: by `o` where the file has it, else by `g`
    by_part = {}
    for (o, g), faces in groups.items():
        by_part.setdefault(o if have_o else g, []).extend(faces)
    order = list(by_part)
    for faces in by_part.values():
        faces.sort(key=lambda f: f[0])           # file order, also where groups interleave
    parts = []
    for pk in order:
        tris, mats = [], []
        for _, mat, corners in by_part[pk]:
            c0 = corners[0]
            for j in range(1, len(corners) - 1):
                tris.append((c0, corners[j], corners[j + 1]))
            mats.extend([mat] * (len(corners) - 2))
        T = np.array(tris, np.int64)             # (m, 3 corners, (v, vt, vn))
        Fv = T[:, :, 0]
        if Fv.min() < 0 or Fv.max() >= len(V):
            bad = int(Fv.max() if Fv.max() >= len(V) else Fv.min())
            raise MeshError(f"{name}: a face uses vertex {bad + 1}, the file has {len(V)}")
        ids = np.arange(len(V)) if len(order) == 1 else np.unique(Fv)
        remap = np.full(len(V), -1, np.int64)
        remap[ids] = np.arange(len(ids))
        part = Part(str(pk) if pk is not None else "mesh", V[ids], remap[Fv], ids=ids,
                    colors=None if colors is None else colors[ids])
        Ft, Fn = T[:, :, 1], T[:, :, 2]
        if len(UV) and (Ft >= 0).all():
            if Ft.max() >= len(UV) or Ft.min() < 0:
                raise MeshError(f"{name}: a face uses texture coordinate {int(Ft.max()) + 1}, the file has {len(UV)}")
            part.corner_uv = (UV, Ft)
            uv = np.zeros((len(ids), 2))
            uv[part.F.reshape(-1)] = UV[Ft.reshape(-1)]
            part.uv = uv
        if len(N) and (Fn >= 0).all():
            if Fn.max() >= len(N) or Fn.min() < 0:
                raise MeshError(f"{name}: a face uses normal {int(Fn.max()) + 1}, the file has {len(N)}")
            nn = np.zeros((len(ids), 3))
            nn[part.F.reshape(-1)] = N[Fn.reshape(-1)]
            part.normals = nn
        names = list(dict.fromkeys(mats))
        part.material = names[0]
        part.source = {"materials": names, "face_material": np.array([names.index(m) for m in mats], np.int64)}
        parts.append(part)
    if len(parts) > 1 and parts[0].name == "mesh":
        parts[0].name = "default"
    return Scene(str(path), "obj", parts, extra={"mtllib": mtllib, "materials": read_materials(path, mtllib)})


_KEEP = ("Ka", "Kd", "Ks", "Ke", "Ns", "Ni", "d", "Tr", "Tf", "illum")   # mtl lines of numbers only


def read_materials(path, mtllib):
    """{material name: {"Kd": (3,) float64 in [0, 1], "texture": Path or None, "lines": [str]}} of
    an OBJ's material libraries, each read through o3dface.resolve (beside the OBJ, at most
    1 MB; its `map_Kd`, named from the OBJ's folder as before, checked the same way); a refused library or texture is skipped with one
    warning line. "lines" keeps the numeric lines (Ka, Ks, Ns, d, illum ...) for writers."""
    from ..resolve import Resolver

    out = {}
    r = Resolver(path)
    for lib in mtllib:
        data = r.read_or_skip(lib, "material")
        if data is None:
            continue
        cur = None
        for ln in data.decode("utf-8", "replace").splitlines():
            t = ln.split("#", 1)[0].split()
            if not t:
                continue
            if t[0] == "newmtl" and len(t) > 1:
                cur = " ".join(t[1:])
                out[cur] = {"Kd": np.array([0.8, 0.62, 0.52]), "texture": None, "lines": []}
            elif cur and t[0] == "Kd" and len(t) >= 4:
                try:
                    kd = np.array([float(x) for x in t[1:4]])
                except ValueError:
                    continue
                if np.isfinite(kd).all():
                    out[cur]["Kd"] = np.clip(kd, 0, 1)
            elif cur and t[0] == "map_Kd" and len(t) > 1:
                out[cur]["texture"] = r.path_or_skip(t[-1], "texture")
            elif cur and t[0] in _KEEP and len(t) <= 5:
                try:
                    vals = [float(x) for x in t[1:]]
                except ValueError:
                    continue
                if all(np.isfinite(vals)):
                    out[cur]["lines"].append(" ".join([t[0]] + [f"{v:g}" for v in vals]))
    return out


READERS = {".obj": read_obj}
