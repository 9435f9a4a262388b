"""glTF extensions as real assets use them, undone at load so the reader and writers see plain glTF.

    KHR_mesh_quantization        read as is: integer / normalised attributes (the accessor
                                 reader handles every component type), the node transform
                                 dequantises; nothing to undo.
    KHR_draco_mesh_compression   decoded with DracoPy (optional: `pip install DracoPy`) into a
                                 new buffer; the accessors point at the decoded data and the
                                 extension is removed from the document.
    EXT_meshopt_compression      read from its fallback buffer where the file has one; else one
                                 MeshError naming it and the command that removes it.
    KHR_texture_basisu           KTX2 textures are not decoded: the part is drawn untextured, said
                                 in one warning line (a PNG/JPEG fallback `source` is used where
                                 the file has one).
    VRM (0.x `VRM`, 1.0 `VRMC_vrm`)  a VRM is glTF: its meshes and textures load as any glTF;
                                 `vrm_expressions` names its expressions (morph targets by name).

    doc, buffers = undo_extensions(doc, buffers, name)     # after the buffers are read
"""

from __future__ import annotations

import numpy as np

from .core import MeshError

__all__ = ["check_required", "undo_extensions", "vrm_expressions", "REMOVE_COMMAND", "READ"]

READ = {"KHR_mesh_quantization", "KHR_draco_mesh_compression", "KHR_texture_basisu", "KHR_materials_unlit",
        "KHR_texture_transform", "KHR_materials_emissive_strength", "KHR_lights_punctual", "VRM", "VRMC_vrm",
        "VRMC_springBone", "VRMC_materials_mtoon", "VRMC_node_constraint", "KHR_materials_variants",
        "KHR_materials_specular", "KHR_materials_ior", "KHR_materials_clearcoat", "KHR_materials_sheen",
        "KHR_materials_transmission", "KHR_materials_volume", "EXT_texture_webp"}
REMOVE_COMMAND = "npx @gltf-transform/cli cp {file} plain.glb"
_DTYPE = {np.dtype("float32"): 5126, np.dtype("uint8"): 5121, np.dtype("int8"): 5120, np.dtype("uint16"): 5123,
          np.dtype("int16"): 5122, np.dtype("uint32"): 5125}
_WIDTH = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}


def _unsupported(name, ext, why=""):
    return MeshError(f"{name}: uses {ext}, which o3dface cannot read{why}; remove it with "
                     f"`{REMOVE_COMMAND.format(file=name)}` (glTF Transform decodes it on reading)")


def check_required(doc, name):
    """MeshError for a required extension o3dface cannot read (before any buffer is read)."""
    required = [e for e in doc.get("extensionsRequired") or [] if isinstance(e, str)]
    if "EXT_meshopt_compression" in required or "KHR_meshopt_compression" in required:
        raise _unsupported(name, next(e for e in required if "meshopt" in e), " (no meshopt decoder is installed)")
    for e in required:
        if e not in READ:
            raise _unsupported(name, e)


def undo_extensions(doc, buffers, name):
    """(doc, buffers) with Draco decoded and meshopt views taken from their fallbacks; warns once
    for KTX2 textures without a fallback. `doc` is changed in place; buffers gains one entry."""
    _basisu(doc, name)
    _meshopt_fallback(doc)
    prims = [(mi, pi, p) for mi, m in enumerate(doc.get("meshes") or []) if isinstance(m, dict)
             for pi, p in enumerate(m.get("primitives") or []) if isinstance(p, dict)
             and isinstance(p.get("extensions"), dict) and "KHR_draco_mesh_compression" in p["extensions"]]
    if not prims:
        return doc, buffers
    try:
        import DracoPy
    except ImportError:
        raise _unsupported(name, "KHR_draco_mesh_compression", " without DracoPy (pip install DracoPy)") from None
    out = bytearray()
    views = doc.setdefault("bufferViews", [])
    new_buffer = len(buffers)

    def add(a):
        a = np.ascontiguousarray(a)
        views.append({"buffer": new_buffer, "byteOffset": len(out), "byteLength": a.nbytes})
        out.extend(a.tobytes())
        out.extend(b"\0" * ((-len(out)) % 4))
        return len(views) - 1

    accessors = doc.get("accessors") or []
    for mi, pi, prim in prims:
        ext = prim["extensions"].pop("KHR_draco_mesh_compression")
        where = f"mesh {mi} primitive {pi} (Draco)"
        data = _view_bytes(doc, buffers, ext.get("bufferView") if isinstance(ext, dict) else None, name, where)
        try:
            mesh = DracoPy.decode(bytes(data))
        except Exception as exc:      # DracoPy raises its own types for a corrupt stream
            raise MeshError(f"{name}: {where} does not decode ({type(exc).__name__})") from None
        attrs = ext.get("attributes") if isinstance(ext.get("attributes"), dict) else {}
        for key, uid in attrs.items():
            acc_id = (prim.get("attributes") or {}).get(key)
            att = mesh.get_attribute_by_unique_id(uid) if isinstance(uid, int) else None
            if att is None or not isinstance(acc_id, int) or not 0 <= acc_id < len(accessors):
                raise MeshError(f"{name}: {where}: attribute {key} (id {uid!r}) is not in the Draco data")
            a = np.asarray(att["data"])
            a = a.reshape(len(a), -1)
            if a.dtype not in _DTYPE:
                a = a.astype(np.float32)
            acc = accessors[acc_id]
            acc.update({"bufferView": add(a), "byteOffset": 0, "componentType": _DTYPE[a.dtype], "count": len(a),
                        "type": _WIDTH.get(a.shape[1], acc.get("type"))})
            acc.pop("sparse", None)
            if a.dtype == np.float32:
                acc.pop("normalized", None)       # Draco hands back dequantised floats
            if len(a) and ("min" in acc or "max" in acc or key == "POSITION"):   # bounds of the decoded data
                acc["min"], acc["max"] = a.min(axis=0).tolist(), a.max(axis=0).tolist()
        faces = np.asarray(mesh.faces, np.uint32).reshape(-1)
        if isinstance(prim.get("indices"), int) and 0 <= prim["indices"] < len(accessors):
            accessors[prim["indices"]].update({"bufferView": add(faces), "byteOffset": 0, "componentType": 5125,
                                               "count": len(faces), "type": "SCALAR"})
    for key in ("extensionsUsed", "extensionsRequired"):
        if isinstance(doc.get(key), list):
            doc[key] = [e for e in doc[key] if e != "KHR_draco_mesh_compression"] or None
            if doc[key] is None:
                del doc[key]
    doc.setdefault("buffers", []).append({"byteLength": len(out)})
    return doc, list(buffers) + [bytes(out)]


def _view_bytes(doc, buffers, v, name, where):
    views = doc.get("bufferViews") or []
    if not isinstance(v, int) or not 0 <= v < len(views) or not isinstance(views[v], dict):
        raise MeshError(f"{name}: {where} names buffer view {v!r}, which does not exist")
    bv = views[v]
    b, off, n = bv.get("buffer"), bv.get("byteOffset", 0), bv.get("byteLength")
    if not isinstance(b, int) or not 0 <= b < len(buffers) or not isinstance(off, int) or not isinstance(n, int) \
            or off < 0 or n < 0 or off + n > len(buffers[b]):
        raise MeshError(f"{name}: {where}: buffer view {v} reaches past the end of its buffer")
    return memoryview(buffers[b])[off:off + n]


def _meshopt_fallback(doc):
    """A view compressed with (optional) EXT_meshopt_compression keeps its uncompressed fallback
    in its own buffer/byteOffset: drop the extension so the view is read as it is."""
    for bv in doc.get("bufferViews") or []:
        if isinstance(bv, dict) and isinstance(bv.get("extensions"), dict):
            for e in ("EXT_meshopt_compression", "KHR_meshopt_compression"):
                bv["extensions"].pop(e, None)


def _basisu(doc, name):
    from ..resolve import warn_once

    images = doc.get("images") or []
    for ti, t in enumerate(doc.get("textures") or []):
        ext = (t.get("extensions") or {}).get("KHR_texture_basisu") if isinstance(t, dict) else None
        if not isinstance(ext, dict):
            continue
        src = t.get("source")
        if not isinstance(src, int) or not 0 <= src < len(images) or \
                (isinstance(images[src], dict) and images[src].get("mimeType") == "image/ktx2"):
            t.pop("source", None)
            warn_once(f"{name}: texture {ti} is KTX2 (KHR_texture_basisu), which o3dface does not decode: "
                      "drawn untextured (re-export with PNG or JPEG textures to see it)")


def vrm_expressions(doc):
    """{expression name: [(mesh index, morph target index, weight)]} of a VRM 0.x
    (`VRM.blendShapeMaster`) or 1.0 (`VRMC_vrm.expressions`) document; {} for plain glTF."""
    ext = doc.get("extensions") if isinstance(doc.get("extensions"), dict) else {}
    nodes = doc.get("nodes") or []
    out = {}
    v1 = ext.get("VRMC_vrm")
    if isinstance(v1, dict) and isinstance(v1.get("expressions"), dict):
        for group in ("preset", "custom"):
            for ename, e in (v1["expressions"].get(group) or {}).items():
                binds = []
                for b in (e.get("morphTargetBinds") or []) if isinstance(e, dict) else []:
                    n = b.get("node") if isinstance(b, dict) else None
                    m = nodes[n].get("mesh") if isinstance(n, int) and 0 <= n < len(nodes) and \
                        isinstance(nodes[n], dict) else None
                    if isinstance(m, int) and isinstance(b.get("index"), int):
                        binds.append((m, b["index"], float(b.get("weight", 1.0))))
                out[str(ename)] = binds
    v0 = ext.get("VRM")
    if isinstance(v0, dict) and isinstance(v0.get("blendShapeMaster"), dict):
        for g in v0["blendShapeMaster"].get("blendShapeGroups") or []:
            if not isinstance(g, dict):
                continue
            ename = g.get("presetName") if g.get("presetName") not in (None, "", "unknown") else g.get("name")
            binds = [(b["mesh"], b["index"], float(b.get("weight", 100.0)) / 100.0)
                     for b in g.get("binds") or [] if isinstance(b, dict) and isinstance(b.get("mesh"), int)
                     and isinstance(b.get("index"), int)]
            out[str(ename)] = binds
    return out
