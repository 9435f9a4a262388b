"""glTF 2.0 (.gltf with data-URI or side-by-side buffers, and .glb): the whole scene.

The document is parsed with pygltflib (pure Python, keeps the document as the file has it:
extensions, extras, skins, animations), so the exporter can put back the same document with
morph targets added. The bytes behind the accessors are read here with numpy, every offset
and length checked against the buffer it points into (a corrupt file is one MeshError).

Each node that holds a mesh is a part: its triangle primitives (modes 4, 5, 6) merged, with
positions in scene coordinates (node transforms applied; a skinned mesh posed by its joints'
rest transforms), TEXCOORD_0, NORMAL and the material's name. `part.source` keeps what the
exporter needs: node and mesh ids, per primitive the POSITION accessor and its vertex range,
and `to_local`, the (3, 3) or (n, 3, 3) map from a scene-space offset back to the mesh's own
space (where morph targets live).
"""

from __future__ import annotations

import json
import os
import struct
import warnings
from pathlib import Path

import numpy as np

from .core import MeshError, read_mesh_bytes
from .gltf_check import validate_document
from .scene import Part, Scene

__all__ = ["read_gltf", "read_container", "Accessors", "READERS"]

_COMPONENT = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_NORMALIZE = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def read_container(data, name):
    """(JSON document dict, BIN chunk bytes or None) of a .glb or .gltf file's bytes."""
    if data[:4] == b"glTF":
        if len(data) < 20:
            raise MeshError(f"{name}: GLB header is cut short ({len(data)} bytes)")
        _, version, total = struct.unpack_from("<4sII", data, 0)
        if version != 2:
            raise MeshError(f"{name}: GLB version {version}; only glTF 2.0 is read")
        if total > len(data):
            raise MeshError(f"{name}: GLB header claims {total} bytes, the file has {len(data)} (truncated)")
        pos, js, binary = 12, None, None
        while pos + 8 <= total:
            length, kind = struct.unpack_from("<I4s", data, pos)
            if pos + 8 + length > total:
                raise MeshError(f"{name}: GLB chunk {kind!r} claims {length} bytes past the end of the file")
            chunk = data[pos + 8:pos + 8 + length]
            if kind == b"JSON" and js is None:
                js = chunk
            elif kind == b"BIN\0" and binary is None:
                binary = chunk
            pos += 8 + length + ((-length) % 4 if pos + 8 + length < total else 0)
        if js is None:
            raise MeshError(f"{name}: GLB without a JSON chunk")
    else:
        js, binary = data, None
    try:
        doc = json.loads(js.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise MeshError(f"{name}: not a glTF file (its JSON does not parse)") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("asset"), dict):
        raise MeshError(f"{name}: not a glTF file (no 'asset' object)")
    if str(doc["asset"].get("version", ""))[:1] != "2":
        raise MeshError(f"{name}: glTF version {doc['asset'].get('version')!r}; only glTF 2.0 is read")
    return doc, binary


def _parse(doc, name):
    import pygltflib

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return pygltflib.GLTF2.from_dict(doc)
    except Exception as exc:  # dataclasses_json raises whatever the bad value provokes
        raise MeshError(f"{name}: not a glTF document pygltflib can read ({type(exc).__name__})") from None


def _buffers(gltf, binary, path, name):
    from ..resolve import RefusedReference, Resolver

    out = []
    resolver = Resolver(path, uri=True)
    for i, b in enumerate(gltf.buffers or []):
        uri = b.uri
        if uri is None:
            if binary is None:
                raise MeshError(f"{name}: buffer {i} has no uri and the file has no BIN chunk")
            data = binary
        else:
            try:
                data = resolver.read(uri, "buffer")
            except RefusedReference as exc:
                raise MeshError(f"{name}: buffer {i} ({exc.ref!r:.60}) is refused: {exc.why}") from None
        if not isinstance(b.byteLength, int) or b.byteLength > len(data):
            raise MeshError(f"{name}: buffer {i} claims {b.byteLength} bytes, holds {len(data)}")
        out.append(data)
    return out


class Accessors:
    """Reads accessors into numpy arrays with every offset checked."""

    def __init__(self, gltf, buffers, name):
        self.gltf, self.buffers, self.name = gltf, buffers, name
        self.limit = 16 * sum(len(b) for b in buffers) + (1 << 20)

    def _fail(self, i, msg):
        raise MeshError(f"{self.name}: accessor {i} {msg}")

    def view(self, v):
        views = self.gltf.bufferViews or []
        if not isinstance(v, int) or not 0 <= v < len(views):
            raise MeshError(f"{self.name}: buffer view {v!r} does not exist")
        bv = views[v]
        if not isinstance(bv.buffer, int) or not 0 <= bv.buffer < len(self.buffers):
            raise MeshError(f"{self.name}: buffer view {v} names buffer {bv.buffer!r}, which does not exist")
        off, length = bv.byteOffset or 0, bv.byteLength
        if not isinstance(off, int) or not isinstance(length, int) or off < 0 or length < 0 or \
                off + length > len(self.buffers[bv.buffer]):
            raise MeshError(f"{self.name}: buffer view {v} reaches past the end of its buffer")
        return self.buffers[bv.buffer], off, length, bv.byteStride

    def _raw(self, i, view, offset, count, ctype, width):
        dt = np.dtype(_COMPONENT[ctype])
        elem = dt.itemsize * width
        buf, voff, vlen, stride = self.view(view)
        stride = stride or elem
        offset = offset or 0
        if not isinstance(offset, int) or offset < 0 or not isinstance(stride, int) or stride < elem:
            self._fail(i, "has a bad byte offset or stride")
        if count and offset + (count - 1) * stride + elem > vlen:
            self._fail(i, f"reads {count} items past the end of buffer view {view}")
        if count == 0:
            return np.zeros((0, width), dt)
        a = np.lib.stride_tricks.as_strided(np.frombuffer(buf, dt, offset=voff + offset,
                                                          count=((count - 1) * stride + elem) // dt.itemsize),
                                            shape=(count, width), strides=(stride, dt.itemsize))
        return np.array(a)

    def __call__(self, i, float_out=True):
        accs = self.gltf.accessors or []
        if not isinstance(i, int) or not 0 <= i < len(accs):
            raise MeshError(f"{self.name}: accessor {i!r} does not exist")
        a = accs[i]
        if a.componentType not in _COMPONENT or a.type not in _WIDTH:
            self._fail(i, f"has an unknown component type {a.componentType!r} or type {a.type!r}")
        width, count = _WIDTH[a.type], a.count
        if not isinstance(count, int) or count < 0 or count * width > self.limit:
            self._fail(i, f"claims {count!r} items, more than the file can hold")
        if a.bufferView is None:
            out = np.zeros((count, width), _COMPONENT[a.componentType])
        else:
            out = self._raw(i, a.bufferView, a.byteOffset, count, a.componentType, width)
        if a.sparse is not None:
            s = a.sparse
            n = _get(s, "count")
            si, sv = _get(s, "indices"), _get(s, "values")
            if not isinstance(n, int) or n < 0 or n > count or si is None or sv is None:
                self._fail(i, "has a bad sparse count")
            if _get(si, "componentType") not in (5121, 5123, 5125):
                self._fail(i, "has sparse indices that are not unsigned integers")
            idx = self._raw(i, _get(si, "bufferView"), _get(si, "byteOffset"), n, _get(si, "componentType"), 1)[:, 0]
            if n and idx.max() >= count:
                self._fail(i, "has a sparse index out of range")
            vals = self._raw(i, _get(sv, "bufferView"), _get(sv, "byteOffset"), n, a.componentType, width)
            out = out.copy()
            out[idx.astype(np.int64)] = vals
        if float_out:
            out = out.astype(np.float64)
            if a.normalized and a.componentType in _NORMALIZE:
                out = np.maximum(out / _NORMALIZE[a.componentType], -1.0)
        return out


def _local(node, name, i):
    M = np.eye(4)
    if node.matrix is not None:
        m = np.asarray(node.matrix, np.float64)
        if m.shape != (16,) or not np.isfinite(m).all():
            raise MeshError(f"{name}: node {i} has a matrix that is not 16 finite numbers")
        return m.reshape(4, 4).T           # glTF matrices are column-major
    T = np.asarray(node.translation if node.translation is not None else [0, 0, 0], np.float64)
    R = np.asarray(node.rotation if node.rotation is not None else [0, 0, 0, 1], np.float64)
    S = np.asarray(node.scale if node.scale is not None else [1, 1, 1], np.float64)
    if T.shape != (3,) or R.shape != (4,) or S.shape != (3,) or not all(np.isfinite(x).all() for x in (T, R, S)):
        raise MeshError(f"{name}: node {i} has a translation, rotation or scale of the wrong size")
    x, y, z, w = R / (np.linalg.norm(R) or 1.0)
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    M[:3, :3] = rot * S
    M[:3, 3] = T
    return M


def _world_matrices(gltf, name):
    nodes = gltf.nodes or []
    world = [None] * len(nodes)
    parent = [-1] * len(nodes)
    for i, n in enumerate(nodes):
        for c in n.children or []:
            if not isinstance(c, int) or not 0 <= c < len(nodes) or parent[c] != -1 or c == i:
                raise MeshError(f"{name}: node {i} has a bad child {c!r} (missing, or with two parents)")
            parent[c] = i
    for i in range(len(nodes)):
        chain, j = [], i
        while j != -1 and world[j] is None:
            chain.append(j)
            j = parent[j]
            if len(chain) > len(nodes):
                raise MeshError(f"{name}: the node hierarchy has a cycle")
        M = np.eye(4) if j == -1 else world[j]
        for k in reversed(chain):
            M = M @ _local(nodes[k], name, k)
            world[k] = M
    return world, parent


def _scene_nodes(gltf, parent, name):
    """The nodes drawn by the default scene (all nodes when there is no scene)."""
    nodes = gltf.nodes or []
    scenes = gltf.scenes or []
    if not scenes:
        return list(range(len(nodes)))
    s = gltf.scene if isinstance(gltf.scene, int) and 0 <= gltf.scene < len(scenes) else 0
    roots = [r for r in scenes[s].nodes or [] if isinstance(r, int) and 0 <= r < len(nodes)]
    out, stack = [], list(roots)
    while stack:
        i = stack.pop()
        out.append(i)
        stack.extend(c for c in nodes[i].children or [])
    return sorted(set(out))


def _get(obj, key):
    """obj.key or obj[key] (pygltflib leaves some nested objects as dicts), else None."""
    if isinstance(obj, dict):
        return obj.get(key)
    return getattr(obj, key, None)


def _triangles(mode, idx):
    if mode == 4:
        return idx[: len(idx) // 3 * 3].reshape(-1, 3)
    if mode == 5 and len(idx) >= 3:
        a, b, c = idx[:-2], idx[1:-1], idx[2:]
        odd = (np.arange(len(a)) % 2).astype(bool)
        return np.stack([a, np.where(odd, c, b), np.where(odd, b, c)], axis=1)
    if mode == 6 and len(idx) >= 3:
        return np.stack([np.full(len(idx) - 2, idx[0]), idx[1:-1], idx[2:]], axis=1)
    return np.zeros((0, 3), np.int64)


def _skin_matrices(gltf, acc, world, skin_id, name):
    skins = gltf.skins or []
    if not isinstance(skin_id, int) or not 0 <= skin_id < len(skins):
        raise MeshError(f"{name}: skin {skin_id!r} does not exist")
    skin = skins[skin_id]
    joints = skin.joints or []
    if any(not isinstance(j, int) or not 0 <= j < len(world) for j in joints):
        raise MeshError(f"{name}: skin {skin_id} names a joint node that does not exist")
    if skin.inverseBindMatrices is not None:
        ibm = acc(skin.inverseBindMatrices)
        if ibm.shape != (len(joints), 16):
            raise MeshError(f"{name}: skin {skin_id} has {len(ibm)} inverse bind matrices for {len(joints)} joints")
        ibm = ibm.reshape(-1, 4, 4).transpose(0, 2, 1)
    else:
        ibm = np.repeat(np.eye(4)[None], len(joints), axis=0)
    return np.stack([world[j] @ ibm[k] for k, j in enumerate(joints)]) if joints else np.zeros((0, 4, 4))


def _material_name(gltf, m):
    mats = gltf.materials or []
    if isinstance(m, int) and 0 <= m < len(mats):
        return mats[m].name or f"material_{m}"
    return None


def read_gltf(path, name):
    """Scene of a .gltf / .glb file (see the module docstring)."""
    data = read_mesh_bytes(path, name)
    doc, binary = read_container(data, name)
    from .gltf_ext import check_required, undo_extensions, vrm_expressions

    if not isinstance(doc.get("extensionsRequired") or [], list):
        raise MeshError(f"{name}: 'extensionsRequired' must be a list")
    check_required(doc, name)
    gltf = _parse(doc, name)
    buffers = _buffers(gltf, binary, path, name)
    n_buffers = len(buffers)
    doc, buffers = undo_extensions(doc, buffers, name)
    if len(buffers) != n_buffers:                 # Draco decoded: read the document it became
        gltf = _parse(doc, name)
    acc = Accessors(gltf, buffers, name)
    validate_document(doc, acc, name)
    world, parent = _world_matrices(gltf, name)
    meshes = gltf.meshes or []
    parts = []
    for ni in _scene_nodes(gltf, parent, name):
        node = gltf.nodes[ni]
        if node.mesh is None:
            continue
        if not isinstance(node.mesh, int) or not 0 <= node.mesh < len(meshes):
            raise MeshError(f"{name}: node {ni} names mesh {node.mesh!r}, which does not exist")
        part = _part(gltf, acc, world, ni, node, meshes[node.mesh], name)
        if part is not None:
            parts.append(part)
    if not parts:
        raise MeshError(f"{name}: no triangles could be read (the glTF scene has no triangle meshes)")
    seen = {}
    for p in parts:                        # unique names: 'Body', 'Body.1', ...
        k = seen.get(p.name, 0)
        seen[p.name] = k + 1
        if k:
            p.name = f"{p.name}.{k}"
    ext = doc.get("extensions") if isinstance(doc.get("extensions"), dict) else {}
    vrm = "1.0" if "VRMC_vrm" in ext else "0.x" if "VRM" in ext else None
    return Scene(str(path), "gltf", parts, extra={"document": doc, "buffers": buffers, "binary": binary,
                                                  "vrm": vrm, "expressions": vrm_expressions(doc),
                                                  "forward": "-Z" if vrm == "0.x" else "+Z",   # VRM 0.x looks down -Z
                                                  "base": os.path.dirname(os.path.realpath(path)),
                                                  "accessors": acc})


def _part(gltf, acc, world, ni, node, mesh, name):
    Vs, Fs, UVs, Ns, prims, mats, fmat = [], [], [], [], [], [], []
    by_accessor = {}
    n = 0
    for pi, prim in enumerate(mesh.primitives or []):
        mode = 4 if prim.mode is None else prim.mode
        if mode not in (4, 5, 6):
            continue
        attrs = prim.attributes
        pos_id = _get(attrs, "POSITION")
        if pos_id is None:
            continue
        if pos_id in by_accessor:
            start, count = by_accessor[pos_id]
        else:
            P = acc(pos_id)
            if P.shape[1] != 3:
                raise MeshError(f"{name}: mesh {node.mesh} primitive {pi} POSITION is not VEC3")
            start, count = n, len(P)
            by_accessor[pos_id] = (start, count)
            Vs.append(P)
            uv = acc(_get(attrs, "TEXCOORD_0")) if _get(attrs, "TEXCOORD_0") is not None else None
            UVs.append(uv[:, :2] if uv is not None and len(uv) == count else None)
            nn = acc(_get(attrs, "NORMAL")) if _get(attrs, "NORMAL") is not None else None
            Ns.append(nn if nn is not None and nn.shape == (count, 3) else None)
            prims.append({"primitive": pi, "position": pos_id, "start": start, "count": count,
                          "joints": _get(attrs, "JOINTS_0"), "weights": _get(attrs, "WEIGHTS_0")})
            n += count
        idx = (acc(prim.indices, float_out=False)[:, 0].astype(np.int64) if prim.indices is not None
               else np.arange(count))
        if len(idx) and (idx.min() < 0 or idx.max() >= count):
            raise MeshError(f"{name}: mesh {node.mesh} primitive {pi} has an index past its {count} vertices")
        T = _triangles(mode, idx) + start
        Fs.append(T)
        mats.append(_material_name(gltf, prim.material))
        fmat.append(np.full(len(T), prim.material if isinstance(prim.material, int) else -1, np.int64))
    if not Vs or not sum(len(f) for f in Fs):
        return None
    V = np.concatenate(Vs)
    F = np.concatenate(Fs).astype(np.int64)
    # default morph weights of the mesh change its rest shape
    weights = np.asarray(mesh.weights or [], np.float64)
    if weights.size and np.any(weights):
        for pr in prims:
            targets = (mesh.primitives[pr["primitive"]].targets or [])
            for w, t in zip(weights, targets):
                d = _get(t, "POSITION")
                if w and d is not None:
                    D = acc(d)
                    if D.shape == (pr["count"], 3):
                        V[pr["start"]:pr["start"] + pr["count"]] += w * D
    if node.skin is not None:
        J = _skin_matrices(gltf, acc, world, node.skin, name)
        M = np.zeros((len(V), 4, 4))
        for pr in prims:
            s, c = pr["start"], pr["count"]
            if pr["joints"] is None or pr["weights"] is None or len(J) == 0:
                M[s:s + c] = world[ni]
                continue
            jj = acc(pr["joints"], float_out=False).astype(np.int64)
            ww = acc(pr["weights"])
            if jj.shape != (c, 4) or ww.shape != (c, 4) or jj.min() < 0 or jj.max() >= len(J):
                raise MeshError(f"{name}: mesh {node.mesh} skin joints or weights do not match its vertices")
            ww = ww / np.maximum(ww.sum(axis=1, keepdims=True), 1e-12)
            M[s:s + c] = np.einsum("nk,nkij->nij", ww, J[jj])
        Vw = np.einsum("nij,nj->ni", M[:, :3, :3], V) + M[:, :3, 3]
        L = M[:, :3, :3]
        to_local = np.linalg.inv(L) if np.all(np.abs(np.linalg.det(L)) > 1e-12) else None
    else:
        W = world[ni]
        Vw = V @ W[:3, :3].T + W[:3, 3]
        L = W[:3, :3]
        to_local = np.linalg.inv(L) if abs(np.linalg.det(L)) > 1e-12 else None
    if to_local is None:
        raise MeshError(f"{name}: node {ni} has a transform that flattens its mesh (zero scale)")
    uv = np.concatenate(UVs) if all(u is not None for u in UVs) else None
    nn = np.concatenate(Ns) if all(x is not None for x in Ns) else None
    if nn is not None:
        nn = np.einsum("...ij,...j->...i", np.swapaxes(to_local, -1, -2), nn)
        nn /= np.maximum(np.linalg.norm(nn, axis=1, keepdims=True), 1e-12)
    pname = node.name or mesh.name or f"node_{ni}"
    return Part(pname, Vw, F, uv=uv, normals=nn, material=next((m for m in mats if m), None),
                ids=np.arange(len(Vw)),
                source={"node": ni, "mesh": node.mesh, "primitives": prims, "to_local": to_local,
                        "local_V": V, "skinned": node.skin is not None,
                        "face_material": np.concatenate(fmat)})      # (m,) glTF material index, -1: none


READERS = {".gltf": read_gltf, ".glb": read_gltf, ".vrm": read_gltf}     # a VRM is a glb
