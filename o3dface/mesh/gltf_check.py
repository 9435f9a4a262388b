"""A glTF document checked once at load for what the writers will use (issue 21 item 5).

    validate_document(doc, acc, name)   # MeshError with the reason; JSON nulls dropped in place

`acc` is the reader's o3dface.mesh.gltf.Accessors (animation samplers are read through it).
"""

from __future__ import annotations

from .core import MeshError

__all__ = ["validate_document"]

_ARRAYS = ("accessors", "animations", "buffers", "bufferViews", "cameras", "images", "materials", "meshes",
           "nodes", "samplers", "scenes", "skins", "textures")
# key -> the top-level array it indexes, for every index the writers follow
_INDEX = {"mesh": "meshes", "skin": "skins", "source": "images", "bufferView": "bufferViews", "buffer": "buffers",
          "material": "materials", "indices": "accessors", "input": "accessors", "output": "accessors",
          "inverseBindMatrices": "accessors", "node": "nodes", "camera": "cameras"}
_SOFT = ("source", "material", "camera")
_OBJECTS = ("pbrMetallicRoughness", "baseColorTexture", "normalTexture", "occlusionTexture", "emissiveTexture",
            "metallicRoughnessTexture", "attributes", "sparse", "extensions")   # not "target": an int in bufferViews
_LISTS = ("children", "primitives", "channels", "samplers", "targets", "weights", "joints", "nodes")
_STRINGS = ("name", "uri", "mimeType", "path", "interpolation")
# what glTF 2.0 requires of an object the writers follow (a missing one would be a KeyError there)
_REQUIRED = {"bufferViews": ("buffer", "byteLength"), "accessors": ("componentType", "count", "type"),
             "buffers": ("byteLength",)}


def _check_object(obj, where, doc, name, depth=0):
    """Types of the keys the writers read, and every index in range (MeshError naming where)."""
    for k, v in list(obj.items()):
        if v is None:
            del obj[k]                         # a JSON null is the same as the key left out
            continue
        at = f"{where}.{k}"
        if k in _INDEX and not (k == "indices" and isinstance(v, dict)):     # a sparse accessor's indices object
            n = len(doc.get(_INDEX[k]) or [])
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < n:
                if k in _SOFT:                     # a look, not the geometry: drawn without it
                    from ..resolve import warn_once

                    warn_once(f"{name}: {at} is {v!r}, not one of the {n} {_INDEX[k]}: left out")
                    del obj[k]
                    continue
                raise MeshError(f"{name}: {at} is {v!r}, not one of the {n} {_INDEX[k]}")
        elif k in _OBJECTS and not isinstance(v, dict):
            raise MeshError(f"{name}: {at} must be an object, got {type(v).__name__}")
        elif k in _LISTS and not isinstance(v, list):
            raise MeshError(f"{name}: {at} must be a list, got {type(v).__name__}")
        elif k in _STRINGS and not isinstance(v, str):
            raise MeshError(f"{name}: {at} must be a string, got {type(v).__name__}")
        if depth < 4 and k != "extras" and k != "extensions":
            for i, x in enumerate(v if isinstance(v, list) else [v]):
                if isinstance(x, dict):
                    _check_object(x, f"{at}[{i}]" if isinstance(v, list) else at, doc, name, depth + 1)
        if k.endswith("Texture") and isinstance(v, dict):
            n = len(doc.get("textures") or [])
            if isinstance(v.get("index"), bool) or not isinstance(v.get("index"), int) or not 0 <= v["index"] < n:
                from ..resolve import warn_once

                warn_once(f"{name}: {at}.index is {v.get('index')!r}, not one of the {n} textures: left out")
                del obj[k]


def validate_document(doc, acc, name):
    """What the writers will use, checked once at load (MeshError with the reason): the
    top-level arrays are lists of objects, the keys the writers read have their types and
    every index they follow is in range (JSON nulls dropped), every triangle primitive has a
    POSITION, every animation channel an existing sampler whose input and output are
    accessors, and a weights channel's output holds one weight per morph target per key."""
    for key in _ARRAYS:
        if key in doc and doc[key] is None:
            del doc[key]
        elif key in doc and (not isinstance(doc[key], list) or not all(isinstance(x, dict) for x in doc[key])):
            raise MeshError(f"{name}: '{key}' must be a list of objects")
    for key in _ARRAYS:
        for i, obj in enumerate(doc.get(key) or []):
            _check_object(obj, f"{key}[{i}]", doc, name)
            missing = [k for k in _REQUIRED.get(key, ()) if k not in obj]     # (a null was dropped above)
            if missing:
                raise MeshError(f"{name}: {key}[{i}] has no {missing[0]!r} (glTF requires it)")
    meshes = doc.get("meshes") or []
    for mi, mesh in enumerate(meshes):
        for pi, prim in enumerate(_dicts(mesh, "primitives")):
            if not isinstance(prim.get("attributes"), dict) or "POSITION" not in prim["attributes"]:
                raise MeshError(f"{name}: mesh {mi} primitive {pi} has no POSITION attribute (nothing to draw or "
                                "animate); remove the primitive")
    nodes = doc.get("nodes") or []
    for ai, anim in enumerate(doc.get("animations") or []):
        samplers = _dicts(anim, "samplers")
        for ci, ch in enumerate(_dicts(anim, "channels")):
            si = ch.get("sampler")
            if not isinstance(si, int) or isinstance(si, bool) or not 0 <= si < len(samplers):
                raise MeshError(f"{name}: animation {ai} channel {ci} names sampler {si!r}, which does not exist")
            sm = samplers[si]
            keys, vals = acc(sm.get("input")), acc(sm.get("output"))
            tgt = ch.get("target") if isinstance(ch.get("target"), dict) else {}
            node = tgt.get("node")
            if tgt.get("path") == "weights" and isinstance(node, int) and 0 <= node < len(nodes):
                m = nodes[node].get("mesh") if isinstance(nodes[node], dict) else None
                prims = _dicts(meshes[m], "primitives") if isinstance(m, int) and 0 <= m < len(meshes) else []
                n = len(prims[0].get("targets") or []) if prims else 0
                if vals.size != len(keys) * n:
                    raise MeshError(f"{name}: animation {ai} channel {ci} animates {n} morph weights over "
                                    f"{len(keys)} keys but its sampler holds {vals.size} values")


def _dicts(obj, key):
    """obj[key] when it is a list of objects (pygltflib has checked the types), else []."""
    v = obj.get(key) if isinstance(obj, dict) else None
    return [x for x in v if isinstance(x, dict)] if isinstance(v, list) else []
