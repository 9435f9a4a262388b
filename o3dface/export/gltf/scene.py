"""The target as it came, animated: a .glb of the whole scene plus morph targets and an
animation on each part that moves.

    info = write_scene_glb("take.glb", scene, {scene.head_index: frames}, times, basis="auto")

- A glTF source keeps its document: the same nodes, meshes, materials, textures, UVs, skins
  and animations (buffers merged into the GLB's one buffer, image files embedded); the moving
  parts' meshes get new morph targets (after any they had; animations that play their old
  targets are padded with zero weights) and one new animation 'o3dface' plays them.
- Any other source (OBJ, PLY, o3dface .npz) becomes a clean glTF scene: a node and mesh per
  part, in metres, +Y up, +Z forward (the scene's unit / up / forward), UVs (split at OBJ
  seams), normals, vertex colours, the OBJ's materials with their map_Kd textures.

frames : {part index: callable} each returning a fresh iterator of (c, n, 3) float64 chunks of
that part's vertex positions (the scene's units and frame), all T frames in order; it is
called once per pass (the frame basis needs one, 'pca' three), so frames are never all held.
"""

from __future__ import annotations

import base64
import copy
from pathlib import Path

import numpy as np

from ...mesh import frame_rotation, vertex_normals
from .basis import choose_basis, pca_basis
from .container import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, FLOAT, UINT16, UINT32, GlbBuilder

__all__ = ["write_scene_glb"]

_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}
# a 1x1 grey PNG: stands in for an image the resolver refused (the glb never points outside itself)
_BLANK_PNG = base64.b64decode("iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAIAAACQd1PeAAAADElEQVR4nGPYsmULAAQ8Ah36QelnAAAAAElFTkSuQmCC")


def write_scene_glb(path, scene, frames, times, basis="auto", n_basis=114, name="o3dface", normals=True,
                    target_names=None, animate=True, morph_weights=None):
    """Write the animated scene (see the module docstring); returns an info dict:
    {'basis': 'frames' | 'pca', 'targets': {part: K}, 'error_mm': {part: {'max', 'mean'}}}.
    normals=False: a built (non-glTF) scene gets no normals and its morph targets none.
    target_names : (T,) str, basis 'frames' only: the new targets' names (default frame_000000, ...).
    animate=False: the new targets are written at weight 0 with no animation (a rig: `o3dface rig`).
    morph_weights : {part index: (T, K) float weights} an animation of the targets that part's
    mesh already has (K of them; a part in `frames` too gets its new targets' weights after)."""
    times = np.asarray(times, np.float64)
    T = len(times)
    if T < 1:
        raise ValueError("a glTF animation needs at least one frame")
    if not np.isfinite(times).all() or (T > 1 and not np.all(np.diff(times) > 0)):
        raise ValueError("frame times must be finite and increase strictly")
    chosen = choose_basis(basis, T, n_basis)
    if target_names is not None and (chosen != "frames" or len(target_names) != T):
        raise ValueError(f"target_names needs basis 'frames' and one name per frame ({T})")
    morph_weights = {int(k): np.asarray(v, np.float64) for k, v in (morph_weights or {}).items()}
    for k, W in morph_weights.items():
        if W.ndim != 2 or len(W) != T or not np.isfinite(W).all():
            raise ValueError(f"morph_weights of part {k} must be finite ({T}, K), got {W.shape}")
    folder = Path(path).parent
    folder.mkdir(parents=True, exist_ok=True)
    if scene.format == "gltf":
        b, groups = _from_gltf(scene, folder)
    else:
        b, groups = _built(scene, name, folder, normals)
    doc = b.doc
    try:
        t_in = b.accessor((times - times[0]).astype(np.float32), FLOAT, "SCALAR", minmax=True) if animate else None
        samplers, channels, info = [], [], {"basis": chosen, "targets": {}, "error_mm": {}}
        for pi, part_frames in frames.items():
            part = scene.parts[pi]
            g = groups[pi]

            def offsets(part_frames=part_frames, V=part.V):
                for c in part_frames():
                    yield np.asarray(c, np.float64) - V

            if chosen == "frames":
                weights = np.eye(T)
                old, K = _add_targets(b, doc, g, (D for c in offsets() for D in c),
                                      list(target_names) if target_names is not None else
                                      [f"frame_{i:06d}" for i in range(T)])
                err = {"max": 0.0, "mean": 0.0}
            else:
                targets, signed, err = pca_basis(offsets, T, len(part.V), n_basis)
                weights, signs, names = _unsigned(signed)
                old, K = _add_targets(b, doc, g, (s * targets[k] for k, s in signs), names)
            # the channel drives every target of the mesh: its old ones stay at 0 (or play morph_weights)
            weights = np.concatenate([_old_weights(morph_weights.pop(pi, None), T, old, part.name), weights], axis=1)
            _channel(b, samplers, channels, t_in, weights, g["node"])
            info["targets"][part.name] = K
            info["error_mm"][part.name] = {k: round(v * scene.unit, 4) for k, v in err.items()}
        for pi, W in morph_weights.items():          # parts whose own targets play, none added
            g = groups[pi]
            prims = doc["meshes"][g["mesh"]]["primitives"]
            _channel(b, samplers, channels, t_in, _old_weights(W, T, len(prims[0].get("targets", [])) if prims else 0,
                                                                 scene.parts[pi].name), g["node"])
        # ours first: Blender's importer makes only the file's first animation active
        if animate and channels:
            doc["animations"] = [{"name": name, "samplers": samplers, "channels": channels}] + doc.get("animations", [])
        if isinstance(doc.get("extras", {}), dict):
            doc.setdefault("extras", {})["o3dface"] = {"basis": chosen, "frames": T,
                                                       "start_time_s": float(times[0]),
                                                       "error_mm": info["error_mm"]}
        b.write(path)
    finally:
        b.close()
    return info


# ------------------------------------------------------------------------- morph targets

def _old_weights(W, T, old, part):
    """(T, old) weights of a mesh's existing targets: W where given (checked), else zeros."""
    if W is None:
        return np.zeros((T, old))
    if W.shape[1] != old:
        raise ValueError(f"morph_weights of part {part!r}: {W.shape[1]} weights for its {old} morph targets")
    return W


def _channel(b, samplers, channels, t_in, weights, node):
    """One LINEAR weights channel (T, K) on `node` (nothing when not animated: t_in None)."""
    if t_in is None:
        return
    samplers.append({"input": t_in, "output": b.accessor(weights.astype(np.float32).reshape(-1), FLOAT, "SCALAR"),
                     "interpolation": "LINEAR"})
    channels.append({"sampler": len(samplers) - 1, "target": {"node": node, "path": "weights"}})


def _unsigned(W):
    """Signed PCA weights W (T, K) in [-1, 1] as weights in [0, 1] (T, J): each component k
    becomes a positive target (+D_k, weight max(w, 0)) and a negative one (-D_k, weight
    max(-w, 0)) where its weights take that sign. Returns (weights, [(k, +1 | -1)] per target,
    names 'pc_003+' / 'pc_003-'). The blend is the same at every time, between keys too: LINEAR
    keys interpolate each weight, and max(w, 0) - max(-w, 0) = w is linear in the pair.
    Viewers that clamp weights to [0, 1] (Blender's importer) then play the take as written."""
    cols, signs, names = [], [], []
    for k in range(W.shape[1]):
        for sgn, mark in ((1.0, "+"), (-1.0, "-")):
            w = np.maximum(sgn * W[:, k], 0.0)
            if w.max() > 0:
                cols.append(w)
                signs.append((k, sgn))
                names.append(f"pc_{k:03d}{mark}")
    if not cols:                           # no motion at all: one still target
        return np.zeros((len(W), 1)), [(0, 1.0)], ["pc_000+"]
    return np.stack(cols, axis=1), signs, names


def _add_targets(b, doc, g, target_iter, new_names):
    """Append one morph target per offset (n, 3) from `target_iter` to the group's mesh, named
    `new_names` (mesh.extras.targetNames); returns (targets it had, targets added)."""
    mesh = doc["meshes"][g["mesh"]]
    prims = mesh["primitives"]
    old = len(prims[0].get("targets", [])) if prims else 0
    K = 0
    for D in target_iter:
        per_prim = {}
        for grp in g["groups"]:
            L = grp["to_local"]
            Dv = D[grp["vmap"]]
            Dl = Dv @ L.T if L.ndim == 2 else np.einsum("nij,nj->ni", L, Dv)
            t = {"POSITION": b.accessor(Dl.astype(np.float32), FLOAT, "VEC3", ARRAY_BUFFER, minmax=True)}
            if grp["normals"]:
                P = grp["local_V"]
                dn = vertex_normals(P + Dl, grp["F"], zero=(0.0, 0.0, 1.0)) - grp["rest_normals"]
                t["NORMAL"] = b.accessor(dn.astype(np.float32), FLOAT, "VEC3", ARRAY_BUFFER)
            for p in grp["primitives"]:
                per_prim[p] = t
        for j, prim in enumerate(prims):
            t = per_prim.get(j)
            if t is None:                      # lines/points or untouched primitives: zero offsets
                n = doc["accessors"][prim["attributes"]["POSITION"]]["count"]
                t = {"POSITION": b.zeros(n)}
            prim.setdefault("targets", []).append(t)
        K += 1
    weights = list(mesh.get("weights") or [0.0] * old)
    mesh["weights"] = weights + [0.0] * K
    extras = mesh.get("extras")
    if extras is None or isinstance(extras, dict):
        mesh["extras"] = extras = extras or {}
        names = list(extras.get("targetNames") or [f"target_{i}" for i in range(old)])
        extras["targetNames"] = names + list(new_names[:K])
    if old:
        _pad_old_weight_animations(b, doc, g, old, K)
    return old, K


def _pad_old_weight_animations(b, doc, g, old, K):
    """Existing animations of this mesh's old targets: K zero weights appended to each key."""
    acc = g["accessors"]
    nodes = {i for i, n in enumerate(doc.get("nodes", [])) if n.get("mesh") == g["mesh"]}
    done = set()
    for ai, anim in enumerate(doc.get("animations", [])):
        for ch in anim.get("channels", []):
            tgt = ch.get("target", {})
            if tgt.get("path") != "weights" or tgt.get("node") not in nodes or (ai, ch["sampler"]) in done:
                continue
            done.add((ai, ch["sampler"]))             # a sampler two channels share is padded once
            s = anim["samplers"][ch["sampler"]]
            W = acc(s["output"]).reshape(-1, old)
            s["output"] = b.accessor(np.concatenate([W, np.zeros((len(W), K))], axis=1).astype(np.float32).reshape(-1),
                                     FLOAT, "SCALAR")


# ------------------------------------------------------------------------- a glTF source

def _from_gltf(scene, folder):
    doc = copy.deepcopy(scene.extra["document"])
    buffers = scene.extra["buffers"]
    declared = doc.get("buffers") or []
    if len(declared) == 1 and "uri" not in declared[0]:
        binary = buffers[0]
    else:                                    # one GLB buffer: concatenate, views shifted
        offsets, parts, size = [], [], 0
        for data in buffers:
            offsets.append(size)
            parts.append(data + b"\0" * ((-len(data)) % 4))
            size += len(parts[-1])
        binary = b"".join(parts)
        for v in doc.get("bufferViews", []):
            v["byteOffset"] = v.get("byteOffset", 0) + offsets[v["buffer"]]
            v["buffer"] = 0
    doc["buffers"] = [{"byteLength": len(binary)}]
    b = GlbBuilder(doc, binary, folder=folder)
    for img in doc.get("images", []):
        uri = img.get("uri")
        if uri is None:
            continue
        data = _image_data(uri, scene.extra["base"]) if isinstance(uri, str) else None
        if data is None:                     # refused (one warning said why): never a reference out
            img.pop("uri")
            img["bufferView"], img["mimeType"] = b.view(_BLANK_PNG), "image/png"
        else:
            img["bufferView"] = b.view(data)
            img["mimeType"] = img.get("mimeType") or _MIME.get(Path(uri.split(";")[0]).suffix.lower(), "image/png")
            del img["uri"]
    groups = {}
    for pi, part in enumerate(scene.parts):
        src = part.source
        grps = []
        for pr in src["primitives"]:
            s, c = pr["start"], pr["count"]
            inside = (part.F >= s).all(axis=1) & (part.F < s + c).all(axis=1)
            F = part.F[inside] - s
            L = src["to_local"]
            prim_ids = [j for j, p in enumerate(doc["meshes"][src["mesh"]]["primitives"])
                        if p.get("attributes", {}).get("POSITION") == pr["position"] and p.get("mode", 4) in (4, 5, 6)]
            has_n = all("NORMAL" in doc["meshes"][src["mesh"]]["primitives"][j]["attributes"] for j in prim_ids)
            P = src["local_V"][s:s + c]
            grps.append({"primitives": prim_ids, "vmap": np.arange(s, s + c), "local_V": P, "F": F,
                         "to_local": L if L.ndim == 2 else L[s:s + c], "normals": has_n,
                         "rest_normals": vertex_normals(P, F, zero=(0.0, 0.0, 1.0)) if has_n else None})
        groups[pi] = {"mesh": src["mesh"], "node": src["node"], "groups": grps, "accessors": scene.extra["accessors"]}
    return b, groups


def _image_data(uri, base):
    """An image's bytes through o3dface.resolve (beside the glTF, capped), or None (one warning)."""
    from ...resolve import Resolver

    return Resolver(base, uri=True, folder=True).read_or_skip(uri, "texture")


# ------------------------------------------------------------------------- any other source

def _materials(scene):
    """{name: (Kd (3,), texture path or None)} from the OBJ's mtllib files (read and checked
    at load: o3dface.mesh.obj.read_materials)."""
    return {k: [m["Kd"], m["texture"]] for k, m in (scene.extra.get("materials") or {}).items()}


def _texture_bytes(scene, tex):
    from ...resolve import Resolver

    return Resolver(scene.path).read_or_skip(tex, "texture")


def _built(scene, name, folder, normals=True):
    b = GlbBuilder(folder=folder)
    doc = b.doc
    doc.update({"scene": 0, "scenes": [{"name": name, "nodes": []}], "nodes": [], "meshes": [], "materials": []})
    R = frame_rotation(scene.up, scene.forward)
    s = scene.unit / 1000.0
    L = R * s
    mtl = _materials(scene)
    mat_index = {}

    def material(mname):
        key = mname or "default"
        if key in mat_index:
            return mat_index[key]
        kd, tex = mtl.get(mname, [np.array([0.8, 0.62, 0.52]), None])
        pbr = {"baseColorFactor": [float(x) for x in kd] + [1.0], "metallicFactor": 0.0, "roughnessFactor": 0.7}
        data = _texture_bytes(scene, tex) if tex is not None and tex.suffix.lower() in _MIME else None
        if data is not None:
            doc.setdefault("images", []).append({"name": tex.stem, "mimeType": _MIME[tex.suffix.lower()],
                                                 "bufferView": b.view(data)})
            doc.setdefault("samplers", [{"magFilter": 9729, "minFilter": 9987}])
            doc.setdefault("textures", []).append({"sampler": 0, "source": len(doc["images"]) - 1})
            pbr["baseColorTexture"] = {"index": len(doc["textures"]) - 1}
            pbr["baseColorFactor"] = [1.0, 1.0, 1.0, 1.0]
        doc["materials"].append({"name": key, "pbrMetallicRoughness": pbr})
        mat_index[key] = len(doc["materials"]) - 1
        return mat_index[key]

    groups = {}
    for pi, part in enumerate(scene.parts):
        if part.corner_uv is not None:
            UV, Fuv = part.corner_uv
            pairs = np.stack([part.F.reshape(-1), Fuv.reshape(-1)], axis=1)
            uniq, inverse = np.unique(pairs, axis=0, return_inverse=True)
            vmap, F = uniq[:, 0], inverse.reshape(-1, 3)
            uv = UV[uniq[:, 1]]
        else:
            vmap, F, uv = np.arange(len(part.V)), part.F, part.uv
        P = part.V[vmap] @ L.T
        N0 = vertex_normals(P, F, zero=(0.0, 0.0, 1.0))
        N = N0.copy()
        if part.normals is not None:
            given = part.normals[vmap] @ R.T
            ok = np.linalg.norm(given, axis=1) > 1e-9
            N[ok] = given[ok] / np.linalg.norm(given[ok], axis=1, keepdims=True)
        attrs = {"POSITION": b.accessor(P.astype(np.float32), FLOAT, "VEC3", ARRAY_BUFFER, minmax=True)}
        if normals:
            attrs["NORMAL"] = b.accessor(N.astype(np.float32), FLOAT, "VEC3", ARRAY_BUFFER)
        if uv is not None:
            attrs["TEXCOORD_0"] = b.accessor(np.stack([uv[:, 0], 1.0 - uv[:, 1]], 1).astype(np.float32), FLOAT,
                                             "VEC2", ARRAY_BUFFER)
        if part.colors is not None:
            attrs["COLOR_0"] = b.accessor(np.clip(part.colors[vmap], 0, 1).astype(np.float32), FLOAT, "VEC3",
                                          ARRAY_BUFFER)
        names = part.source.get("materials") or [part.material]
        fm = part.source.get("face_material")
        fm = np.zeros(len(F), np.int64) if fm is None or len(fm) != len(F) else fm
        prims = []
        itype, dt = (UINT16, np.uint16) if len(P) < 65535 else (UINT32, np.uint32)
        for k, mname in enumerate(names):
            sel = F[fm == k]
            if not len(sel):
                continue
            prims.append({"attributes": dict(attrs), "mode": 4, "material": material(mname),
                          "indices": b.accessor(sel.reshape(-1).astype(dt), itype, "SCALAR", ELEMENT_ARRAY_BUFFER)})
        doc["meshes"].append({"name": part.name, "primitives": prims})
        doc["nodes"].append({"name": part.name, "mesh": len(doc["meshes"]) - 1})
        doc["scenes"][0]["nodes"].append(len(doc["nodes"]) - 1)
        groups[pi] = {"mesh": len(doc["meshes"]) - 1, "node": len(doc["nodes"]) - 1, "accessors": None,
                      "groups": [{"primitives": list(range(len(prims))), "vmap": vmap, "local_V": P, "F": F,
                                  "to_local": L, "normals": normals, "rest_normals": N0}]}
    return b, groups
