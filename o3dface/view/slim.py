"""Make a take's .glb smaller for the single-file viewer: drop what costs most and shows least.

    data, what = slim_glb(glb_bytes, normals=False)           # morph targets without NORMAL
    data, what = slim_glb(glb_bytes, keep=0.5)                # half of o3dface's morph targets

`normals=False` drops every morph target's NORMAL offsets (about half a take's morph data;
moving parts are lit with their rest normals). `keep` (0, 1] keeps that share of the morph
targets o3dface added (named frame_* or pc_*): of a frame basis every k-th frame (the
animation then blends between the kept frames), of a principal-component basis the leading
components (the error the dropped ones leave is not measured here). The glTF's own morph
targets, nodes, materials and textures stay. `what` lists what was dropped, for the warning.
Raises ValueError when the file is not a GLB this understands.
"""

from __future__ import annotations

import json
import struct

import numpy as np

__all__ = ["read_glb", "write_glb_bytes", "slim_glb"]


def read_glb(data):
    """(doc dict, binary bytes) of a GLB; ValueError if it is not one."""
    if len(data) < 20 or data[:4] != b"glTF":
        raise ValueError("not a GLB (no glTF header)")
    n, kind = struct.unpack("<I4s", data[12:20])
    if kind != b"JSON" or 20 + n > len(data):
        raise ValueError("not a GLB (no JSON chunk)")
    doc = json.loads(data[20:20 + n])
    pos = 20 + n
    binary = b""
    if pos + 8 <= len(data):
        m, kind = struct.unpack("<I4s", data[pos:pos + 8])
        if kind == b"BIN\0":
            binary = data[pos + 8:pos + 8 + m]
    return doc, binary


def write_glb_bytes(doc, binary):
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * ((-len(js)) % 4)
    binary = binary + b"\0" * ((-len(binary)) % 4)
    total = 12 + 8 + len(js) + (8 + len(binary) if binary else 0)
    out = [struct.pack("<4sII", b"glTF", 2, total), struct.pack("<I4s", len(js), b"JSON"), js]
    if binary:
        out += [struct.pack("<I4s", len(binary), b"BIN\0"), binary]
    return b"".join(out)


class _Glb:
    def __init__(self, data):
        self.doc, self.bin = read_glb(data)
        self.new = []                  # (bufferView index, bytes) appended

    def floats(self, i):
        a = self.doc["accessors"][i]
        if a.get("componentType") != 5126 or "sparse" in a or "bufferView" not in a:
            raise ValueError(f"accessor {i}: not plain float data")
        v = self.doc["bufferViews"][a["bufferView"]]
        if v.get("byteStride") not in (None, 4) or a.get("type") != "SCALAR":
            raise ValueError(f"accessor {i}: not tightly packed scalars")
        start = v.get("byteOffset", 0) + a.get("byteOffset", 0)
        return np.frombuffer(self.bin, "<f4", a["count"], start).copy()

    def add_floats(self, x):
        x = np.ascontiguousarray(x, "<f4").reshape(-1)
        self.doc["bufferViews"].append({"buffer": 0, "byteLength": x.nbytes})
        self.new.append((len(self.doc["bufferViews"]) - 1, x.tobytes()))
        self.doc["accessors"].append({"bufferView": len(self.doc["bufferViews"]) - 1, "componentType": 5126,
                                      "count": int(x.size), "type": "SCALAR",
                                      "min": [float(x.min())], "max": [float(x.max())]})
        return len(self.doc["accessors"]) - 1

    def pack(self):
        """The GLB with unreferenced accessors emptied and unreferenced buffer views removed."""
        doc = self.doc
        used = set()
        for m in doc.get("meshes", []):
            for p in m.get("primitives", []):
                used.update(p.get("attributes", {}).values())
                if "indices" in p:
                    used.add(p["indices"])
                for t in p.get("targets", []):
                    used.update(t.values())
        for a in doc.get("animations", []):
            for s in a.get("samplers", []):
                used.update((s["input"], s["output"]))
        for s in doc.get("skins", []):
            if "inverseBindMatrices" in s:
                used.add(s["inverseBindMatrices"])
        for i, a in enumerate(doc.get("accessors", [])):
            if i not in used:                              # no data: zeros, never loaded
                a.pop("bufferView", None), a.pop("byteOffset", None), a.pop("sparse", None)
        views = set()
        for a in doc.get("accessors", []):
            if "bufferView" in a:
                views.add(a["bufferView"])
            for k in ("indices", "values"):
                if k in a.get("sparse", {}):
                    views.add(a["sparse"][k]["bufferView"])
        views.update(img["bufferView"] for img in doc.get("images", []) if "bufferView" in img)
        new = dict(self.new)
        remap, out_views, chunks, size = {}, [], [], 0
        for i, v in enumerate(doc.get("bufferViews", [])):
            if i not in views:
                continue
            data = new[i] if i in new else self.bin[v.get("byteOffset", 0):v.get("byteOffset", 0) + v["byteLength"]]
            remap[i] = len(out_views)
            out_views.append({**v, "buffer": 0, "byteOffset": size, "byteLength": len(data)})
            chunks.append(data + b"\0" * ((-len(data)) % 4))
            size += len(chunks[-1])
        for a in doc.get("accessors", []):
            if "bufferView" in a:
                a["bufferView"] = remap[a["bufferView"]]
            for k in ("indices", "values"):
                if k in a.get("sparse", {}):
                    a["sparse"][k]["bufferView"] = remap[a["sparse"][k]["bufferView"]]
        for img in doc.get("images", []):
            if "bufferView" in img:
                img["bufferView"] = remap[img["bufferView"]]
        doc["bufferViews"] = out_views
        doc["buffers"] = [{"byteLength": size}]
        return write_glb_bytes(doc, b"".join(chunks))


def slim_glb(data, normals=True, keep=1.0):
    """(smaller GLB bytes, [what was dropped]); see the module docstring."""
    g = _Glb(data)
    doc, what = g.doc, []
    if not normals:
        n = 0
        for m in doc.get("meshes", []):
            for p in m.get("primitives", []):
                for t in p.get("targets", []):
                    n += t.pop("NORMAL", None) is not None
        if n:
            what.append("the morph targets' normals (moving parts are lit as at rest)")
    if keep < 1.0:
        for mi, m in enumerate(doc.get("meshes", [])):
            names = (m.get("extras") or {}).get("targetNames") or []
            ours = [j for j, s in enumerate(names) if str(s).startswith(("frame_", "pc_"))]
            if not ours:
                continue
            frames = str(names[ours[0]]).startswith("frame_")
            # a signed principal component is two targets (pc_003+ and pc_003-): kept or dropped together
            units = list(dict.fromkeys(str(names[j]).rstrip("+-") for j in ours))
            k = max(1, round(len(units) * keep))
            keep_units = set(units[::int(np.ceil(len(units) / k))] if frames else units[:k])
            drop = {j for j in ours if str(names[j]).rstrip("+-") not in keep_units}
            if not drop:
                continue
            kept = [j for j in range(len(names)) if j not in drop]
            _filter_weights(g, mi, len(names), kept, frames)
            for p in m["primitives"]:
                if p.get("targets"):
                    p["targets"] = [p["targets"][j] for j in kept]
            if m.get("weights"):
                m["weights"] = [m["weights"][j] for j in kept]
            m["extras"]["targetNames"] = [names[j] for j in kept]
            basis = "frames (the animation blends between the kept ones)" if frames else "principal components"
            what.append(f"mesh {m.get('name', mi)!r}: {len(units) - len(keep_units)} of {len(units)} "
                        f"{'morph targets' if frames else 'components'} ({basis}), {len(keep_units)} kept")
    return g.pack(), what


def _filter_weights(g, mi, n, kept, frames):
    """Every `weights` animation of mesh mi's nodes keeps the columns `kept` of n; a frame
    basis also keeps only the keys of the kept frames (one-hot rows)."""
    doc = g.doc
    nodes = {i for i, nd in enumerate(doc.get("nodes", [])) if nd.get("mesh") == mi}
    done = set()
    for ai, a in enumerate(doc.get("animations", [])):
        for ch in a.get("channels", []):
            if (ch.get("target", {}).get("path") != "weights" or ch["target"].get("node") not in nodes
                    or (ai, ch["sampler"]) in done):
                continue
            done.add((ai, ch["sampler"]))
            s = a["samplers"][ch["sampler"]]
            if s.get("interpolation", "LINEAR") == "CUBICSPLINE":
                raise ValueError("cubic-spline weight animations are not slimmed")
            t = g.floats(s["input"])
            W = g.floats(s["output"]).reshape(len(t), n)[:, kept]
            if frames:
                rows = np.flatnonzero(np.abs(W).sum(axis=1) > 0)
                rows = rows if len(rows) else np.arange(len(t))
                t, W = t[rows], W[rows]
            s["input"], s["output"] = g.add_floats(t), g.add_floats(W)
