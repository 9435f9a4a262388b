import json
import struct

import numpy as np
import pygltflib
import pytest

from o3dface.export import write_glb
from o3dface.export.gltf import glb_bytes, vertex_normals
from o3dface.sample import load_target

_DTYPES = {5126: np.float32, 5123: np.uint16, 5125: np.uint32}
_WIDTH = {"SCALAR": 1, "VEC3": 3}


def _read(path):
    """Accessor -> numpy array through pygltflib's own parsing of the file."""
    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()

    def acc(i):
        a = g.accessors[i]
        v = g.bufferViews[a.bufferView]
        assert (v.byteOffset + (a.byteOffset or 0)) % 4 == 0          # spec: aligned to 4
        n = a.count * _WIDTH[a.type]
        arr = np.frombuffer(blob, _DTYPES[a.componentType], n, v.byteOffset + (a.byteOffset or 0))
        assert v.byteLength >= arr.nbytes
        return arr.reshape(a.count, -1) if a.type != "SCALAR" else arr
    return g, acc


def _take(n_frames=5):
    t = load_target("target-a")
    exprs = ["happy", "surprise", "sad", "fear", "anger", "disgust"]
    frames = np.stack([t.expression(exprs[i % 6], 0.3 + 0.7 * i / max(1, n_frames - 1)) for i in range(n_frames)])
    return t, frames, np.arange(n_frames) / 30.0 + 2.0


def test_glb_frames_round_trip_through_pygltflib(tmp_path):
    t, frames, times = _take(5)
    p = write_glb(tmp_path / "a.glb", t.V, t.F, frames, times, name="target-a")
    g, acc = _read(p)
    assert g.asset.version == "2.0"
    prim = g.meshes[0].primitives[0]
    assert np.array_equal(acc(prim.indices).reshape(-1, 3), t.F)
    rest = acc(prim.attributes.POSITION)
    assert np.allclose(rest, t.V * 1e-3, atol=1e-7)
    a = g.accessors[prim.attributes.POSITION]
    assert np.allclose(a.min, rest.min(axis=0)) and np.allclose(a.max, rest.max(axis=0))
    assert len(prim.targets) == 5 == len(g.meshes[0].extras["targetNames"])
    for k, tg in enumerate(prim.targets):
        d = acc(tg["POSITION"])
        assert np.allclose(rest + d, frames[k] * 1e-3, atol=1e-6)
        a = g.accessors[tg["POSITION"]]
        assert np.allclose(a.min, d.min(axis=0)) and np.allclose(a.max, d.max(axis=0))
        n = acc(prim.attributes.NORMAL) + acc(tg["NORMAL"])
        assert np.allclose(n, vertex_normals(frames[k], t.F), atol=1e-5)
    anim = g.animations[0]
    s = anim.samplers[anim.channels[0].sampler]
    assert anim.channels[0].target.path == "weights" and anim.channels[0].target.node == 0
    assert g.nodes[0].mesh == 0 and s.interpolation == "LINEAR"
    key_t = acc(s.input)
    assert np.allclose(key_t, times - times[0], atol=1e-6)
    assert g.accessors[s.input].min == [0.0] and np.isclose(g.accessors[s.input].max[0], 4 / 30)
    w = acc(s.output).reshape(5, 5)
    assert np.array_equal(w, np.eye(5))


def test_glb_layout_is_valid_binary_gltf(tmp_path):
    t, frames, times = _take(3)
    data = glb_bytes(t.V, t.F, frames, times)
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert (magic, version, length) == (b"glTF", 2, len(data))
    jlen, jtype = struct.unpack_from("<I4s", data, 12)
    assert jtype == b"JSON" and jlen % 4 == 0
    doc = json.loads(data[20:20 + jlen])
    blen, btype = struct.unpack_from("<I4s", data, 20 + jlen)
    assert btype == b"BIN\0" and blen % 4 == 0 and 28 + jlen + blen == len(data)
    assert doc["buffers"][0]["byteLength"] == blen
    for v in doc["bufferViews"]:
        assert v["byteOffset"] + v["byteLength"] <= blen


def test_glb_pca_basis_reproduces_frames(tmp_path):
    t, frames, times = _take(12)
    p = write_glb(tmp_path / "p.glb", t.V, t.F, frames, times, basis="pca", n_basis=114, normals=False)
    g, acc = _read(p)
    prim = g.meshes[0].primitives[0]
    rest = acc(prim.attributes.POSITION).astype(np.float64)
    D = np.stack([acc(tg["POSITION"]) for tg in prim.targets]).astype(np.float64)
    s = g.animations[0].samplers[0]
    W = acc(s.output).reshape(12, len(D)).astype(np.float64)
    assert len(D) <= 2 * 12 and W.min() >= 0.0 and W.max() <= 1.0 + 1e-6     # + and - targets: weights in [0, 1]
    names = g.meshes[0].extras["targetNames"]
    assert all(n[:3] == "pc_" and n[-1] in "+-" for n in names) and len(set(names)) == len(names)
    rebuilt = (rest + np.tensordot(W, D, 1)) * 1e3
    assert np.abs(rebuilt - frames).max() < 1e-3   # mm
    assert "NORMAL" not in prim.targets[0]


@pytest.mark.parametrize("kw, message", [
    (dict(times=[0.0, 0.0, 1.0]), "frame times must increase strictly"),
    (dict(times=[0.0, 1.0]), r"times must have shape \(3,\), got \(2,\)"),
    (dict(basis="dct"), "unknown glTF basis 'dct'; known: auto, frames, pca"),
])
def test_glb_bad_input_messages(tmp_path, kw, message):
    t, frames, times = _take(3)
    args = dict(times=times)
    args.update(kw)
    with pytest.raises(ValueError, match=message):
        write_glb(tmp_path / "x.glb", t.V, t.F, frames, **args)
    assert list(tmp_path.iterdir()) == []


def test_glb_refuses_non_finite_values_and_bad_triangles(tmp_path):
    t, frames, times = _take(3)
    bad = frames.copy()
    bad[1, 7, 2] = np.nan
    with pytest.raises(ValueError) as e:
        write_glb(tmp_path / "x.glb", t.V, t.F, bad, times)
    assert str(e.value) == "vertices, frames and times must be finite (no NaN or infinite values)"
    F = t.F.copy()
    F[0, 0] = len(t.V)
    with pytest.raises(ValueError) as e:
        write_glb(tmp_path / "x.glb", t.V, F, frames, times)
    assert str(e.value) == f"triangle index out of range [0, {len(t.V)})"
    assert list(tmp_path.iterdir()) == []


def test_the_unit_is_guessed_so_a_metre_face_stays_metres(tmp_path):
    t = load_target("target-a")
    for scale in (1.0, 0.1, 0.001):                                     # the face in mm, cm, m
        V = t.V * scale
        p = write_glb(tmp_path / "f.glb", V, t.F, V[None] + 0.0, [0.0])
        data = p.read_bytes()
        n = struct.unpack_from("<I", data, 12)[0]
        doc = json.loads(data[20:20 + n])
        pos = doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
        size_m = max(b - a for a, b in zip(doc["accessors"][pos]["min"], doc["accessors"][pos]["max"]))
        assert abs(size_m - np.ptp(t.V, axis=0).max() / 1000.0) < 1e-4        # ~0.28 m whatever the unit


def test_one_writer_writes_the_one_mesh_as_a_one_part_scene(tmp_path):
    """write_glb is the scene writer on a one-part scene: the same bytes as write_scene_glb."""
    from o3dface.export.gltf import write_scene_glb
    from o3dface.mesh import Part, Scene

    t, frames, times = _take(4)
    a = write_glb(tmp_path / "a.glb", t.V, t.F, frames, times, name="head").read_bytes()
    scene = Scene("head", "npz", [Part("head", t.V, t.F)], unit=1.0)
    write_scene_glb(tmp_path / "b.glb", scene, {0: lambda: iter([frames])}, times, basis="frames", name="head")
    assert a == (tmp_path / "b.glb").read_bytes()
