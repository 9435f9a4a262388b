"""Stanford PLY, read with numpy alone (Open3D's reader crashes the process on some corrupt
files): ascii, binary little- and big-endian; `face` (any polygon, fan-split) and `tristrips`
(-1 restarts) elements; vertex normals, colours and UVs (`u v`, `s t`, `texture_u texture_v`).

Untrusted input: every count the header claims is checked against what is left of the file
before anything is allocated, and every broken file gives one MeshError.
"""

from __future__ import annotations

import numpy as np

from .core import MeshError, read_mesh_bytes
from .scene import Part, Scene

__all__ = ["read_ply", "READERS"]

_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
          "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
          "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
_MAX_HEADER = 1 << 16


def _header(data, name):
    end = data.find(b"end_header", 0, _MAX_HEADER)
    if not data.startswith(b"ply") or end < 0:
        raise MeshError(f"{name}: not a PLY file (no 'ply' ... 'end_header' header)")
    stop = data.find(b"\n", end)
    body = stop + 1 if stop >= 0 else len(data)
    lines = data[:end].decode("ascii", errors="replace").splitlines()[1:]
    fmt, elements = None, []
    for line in lines:
        toks = line.split()
        if not toks or toks[0] in ("comment", "obj_info"):
            continue
        if toks[0] == "format":
            if len(toks) < 2 or toks[1] not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise MeshError(f"{name}: not a PLY file this reader knows (format line {line.strip()!r})")
            fmt = toks[1]
        elif toks[0] == "element":
            if len(toks) != 3 or not toks[2].isdigit():
                raise MeshError(f"{name}: broken PLY header line {line.strip()!r}")
            elements.append((toks[1], int(toks[2]), []))
        elif toks[0] == "property":
            if not elements:
                raise MeshError(f"{name}: broken PLY header: a property before any element")
            if len(toks) == 5 and toks[1] == "list" and toks[2] in _TYPES and toks[3] in _TYPES:
                elements[-1][2].append((toks[4], _TYPES[toks[2]], _TYPES[toks[3]]))
            elif len(toks) == 3 and toks[1] in _TYPES:
                elements[-1][2].append((toks[2], _TYPES[toks[1]], None))
            else:
                raise MeshError(f"{name}: broken PLY header line {line.strip()!r}")
        else:
            raise MeshError(f"{name}: broken PLY header line {line.strip()!r}")
    if fmt is None:
        raise MeshError(f"{name}: not a PLY file (no format line)")
    return fmt, elements, body


def _binary(data, pos, elements, endian, name):
    """{element: {property: array}} of a binary body; lists become lists of arrays."""
    out = {}
    for el, count, props in elements:
        left = len(data) - pos
        if all(p[2] is None for p in props):
            dt = np.dtype([(p[0], endian + p[1]) for p in props])
            if dt.itemsize == 0 and count:
                raise MeshError(f"{name}: PLY element '{el}' has no properties")
            if count * dt.itemsize > left:
                raise MeshError(f"{name}: PLY element '{el}' claims {count} items of {dt.itemsize} bytes, "
                                f"the file has {left} bytes left (truncated or corrupt)")
            a = np.frombuffer(data, dt, count, pos)
            pos += count * dt.itemsize
            out[el] = {p[0]: a[p[0]] for p in props}
            continue
        smallest = sum(np.dtype(p[1]).itemsize for p in props)
        if count * smallest > left:
            raise MeshError(f"{name}: PLY element '{el}' claims {count} items, the file has {left} bytes "
                            "left (truncated or corrupt)")
        # fast path: one list of a fixed length (triangles) with the scalars before it
        fast = _fixed_lists(data, pos, count, props, endian)
        if fast is not None:
            out[el], pos = fast
            continue
        cols = {p[0]: [] for p in props}
        for _ in range(count):
            for pname, ctype, itype in props:
                size = np.dtype(ctype).itemsize
                if pos + size > len(data):
                    raise MeshError(f"{name}: PLY element '{el}' is cut short (truncated file)")
                v = np.frombuffer(data, endian + ctype, 1, pos)[0]
                pos += size
                if itype is None:
                    cols[pname].append(v)
                    continue
                n = int(v)
                isz = np.dtype(itype).itemsize
                if n < 0 or pos + n * isz > len(data):
                    raise MeshError(f"{name}: PLY element '{el}' has a list of {n} items past the end of the file")
                cols[pname].append(np.frombuffer(data, endian + itype, n, pos))
                pos += n * isz
        out[el] = {k: (v if any(p[0] == k and p[2] for p in props) else np.array(v)) for k, v in cols.items()}
    return out, pos


def _fixed_lists(data, pos, count, props, endian):
    """The element read in one go when its only list has the same length in every item."""
    lists = [i for i, p in enumerate(props) if p[2] is not None]
    if len(lists) != 1 or count == 0:
        return None
    j = lists[0]
    head = sum(np.dtype(p[1]).itemsize for p in props[:j])
    ctype, itype = props[j][1], props[j][2]
    first = pos + head
    if first + np.dtype(ctype).itemsize > len(data):
        return None
    n = int(np.frombuffer(data, endian + ctype, 1, first)[0])
    if n < 0 or n > 64:
        return None
    fields = [(p[0], endian + p[1]) for p in props[:j]] + [("_n", endian + ctype), ("_v", endian + itype, (n,))]
    fields += [(p[0], endian + p[1]) for p in props[j + 1:]]
    if any(p[2] is not None for p in props[j + 1:]):
        return None
    dt = np.dtype(fields)
    if pos + count * dt.itemsize > len(data):
        return None
    a = np.frombuffer(data, dt, count, pos)
    if not np.all(a["_n"] == n):
        return None
    cols = {p[0]: a[p[0]] for i, p in enumerate(props) if i != j}
    cols[props[j][0]] = a["_v"]
    return cols, pos + count * dt.itemsize


def _ascii(data, pos, elements, name):
    toks = data[pos:].split()
    at = 0
    out = {}
    for el, count, props in elements:
        if count > len(toks) - at:
            raise MeshError(f"{name}: PLY element '{el}' claims {count} items, the file has "
                            f"{len(toks) - at} numbers left (truncated or corrupt)")
        try:
            if all(p[2] is None for p in props):
                k = len(props)
                if count * k > len(toks) - at:
                    raise MeshError(f"{name}: PLY element '{el}' is cut short (truncated file)")
                a = np.array(toks[at:at + count * k], np.float64).reshape(count, k)
                at += count * k
                out[el] = {p[0]: a[:, i] for i, p in enumerate(props)}
                continue
            cols = {p[0]: [] for p in props}
            for _ in range(count):
                for pname, _ctype, itype in props:
                    if at >= len(toks):
                        raise MeshError(f"{name}: PLY element '{el}' is cut short (truncated file)")
                    if itype is None:
                        cols[pname].append(float(toks[at]))
                        at += 1
                        continue
                    n = int(toks[at])
                    if n < 0 or at + 1 + n > len(toks):
                        raise MeshError(f"{name}: PLY element '{el}' has a list of {n} items past the end of the file")
                    cols[pname].append(np.array(toks[at + 1:at + 1 + n], np.float64))
                    at += 1 + n
            out[el] = {k: (v if any(p[0] == k and p[2] for p in props) else np.array(v)) for k, v in cols.items()}
        except ValueError:
            raise MeshError(f"{name}: PLY element '{el}' holds something that is not a number") from None
    return out


def _strips(strips, name):
    """(m, 3) triangles of triangle strips (-1 restarts a strip; degenerate ones dropped)."""
    tris = []
    for s in strips:
        s = np.asarray(s, np.int64)
        cuts = np.flatnonzero(s < 0)
        for seg in np.split(s, cuts):
            seg = seg[seg >= 0]
            if len(seg) < 3:
                continue
            a, b, c = seg[:-2], seg[1:-1], seg[2:]
            odd = (np.arange(len(a)) % 2).astype(bool)
            t = np.stack([a, np.where(odd, c, b), np.where(odd, b, c)], axis=1)
            keep = (t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2])
            tris.append(t[keep])
    return np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)


def _polygons(polys):
    if isinstance(polys, np.ndarray) and polys.ndim == 2:
        P = polys.astype(np.int64)
        return np.concatenate([P[:, [0, j, j + 1]] for j in range(1, P.shape[1] - 1)]) if P.shape[1] >= 3 \
            else np.zeros((0, 3), np.int64)
    tris = []
    for p in polys:
        p = np.asarray(p, np.int64)
        tris.extend((p[0], p[j], p[j + 1]) for j in range(1, len(p) - 1))
    return np.array(tris, np.int64).reshape(-1, 3)


def _pick(cols, *names):
    for n in names:
        if n in cols:
            return np.asarray(cols[n], np.float64)
    return None


def read_ply(path, name):
    """Scene of one part from a PLY file (see the module docstring)."""
    data = read_mesh_bytes(path, name)
    fmt, elements, body = _header(data, name)
    if fmt == "ascii":
        els = _ascii(data, body, elements, name)
    else:
        els, _ = _binary(data, body, elements, "<" if fmt == "binary_little_endian" else ">", name)
    vert = els.get("vertex")
    if not vert or not all(k in vert for k in "xyz"):
        raise MeshError(f"{name}: no triangles could be read (the PLY has no vertex x, y, z)")
    V = np.stack([np.asarray(vert[k], np.float64) for k in "xyz"], axis=1)
    F = np.zeros((0, 3), np.int64)
    if "face" in els:
        key = next((k for k in ("vertex_indices", "vertex_index") if k in els["face"]), None)
        if key is not None:
            F = _polygons(els["face"][key])
    if "tristrips" in els and "vertex_indices" in els["tristrips"]:
        F = np.concatenate([F, _strips(els["tristrips"]["vertex_indices"], name)])
    if len(F) == 0:
        raise MeshError(f"{name}: no triangles could be read (the PLY has no 'face' or 'tristrips' element)")
    if F.min() < 0 or F.max() >= len(V):
        raise MeshError(f"{name}: a triangle uses vertex {int(F.max() if F.max() >= len(V) else F.min())}, "
                        f"the file has {len(V)}")
    part = Part("mesh", V, F, ids=np.arange(len(V)))
    n = [_pick(vert, k) for k in ("nx", "ny", "nz")]
    if all(x is not None for x in n):
        part.normals = np.stack(n, axis=1)
    u, v = _pick(vert, "u", "s", "texture_u"), _pick(vert, "v", "t", "texture_v")
    if u is not None and v is not None:
        part.uv = np.stack([u, v], axis=1)
    keys = [next((k for k in (c, "diffuse_" + c, c[0]) if k in vert), None) for c in ("red", "green", "blue")]
    if all(keys):
        C = np.stack([np.asarray(vert[k], np.float64) for k in keys], axis=1)
        integer = np.issubdtype(np.asarray(vert[keys[0]]).dtype, np.integer)
        part.colors = C / 255.0 if integer or C.max() > 1.0 else C
    return Scene(str(path), "ply", [part])


READERS = {".ply": read_ply}
