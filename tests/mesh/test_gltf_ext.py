"""o3dface.mesh.gltf_ext: glTF as real assets come (issue 20 item 6): quantized, Draco and
meshopt-compressed meshes, KTX2 textures, VRM 0.x and 1.0. Fixtures are made here, small."""

import json
import struct

import numpy as np
import pytest

from o3dface.mesh import MeshError, load_scene
from o3dface.mesh.gltf_ext import vrm_expressions

V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0.4]], np.float64)
F = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]], np.int64)


def _glb(doc, binary):
    js = json.dumps(doc).encode()
    js += b" " * ((-len(js)) % 4)
    binary = binary + b"\0" * ((-len(binary)) % 4)
    body = struct.pack("<I4s", len(js), b"JSON") + js + struct.pack("<I4s", len(binary), b"BIN\0") + binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def _doc(blobs, accessors, prim, **extra):
    views, off = [], 0
    for b in blobs:
        views.append({"buffer": 0, "byteOffset": off, "byteLength": len(b)})
        off += len(b) + (-len(b)) % 4
    binary = b"".join(b + b"\0" * ((-len(b)) % 4) for b in blobs)
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [{"name": "Head", "mesh": 0}], "meshes": [{"name": "Head", "primitives": [prim]}],
           "buffers": [{"byteLength": len(binary)}], "bufferViews": views, "accessors": accessors, **extra}
    return doc, binary


def _plain():
    P, I = V.astype(np.float32), F.astype(np.uint16).reshape(-1)
    return _doc([P.tobytes(), I.tobytes()],
                [{"bufferView": 0, "componentType": 5126, "count": 5, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, .4]},
                 {"bufferView": 1, "componentType": 5123, "count": I.size, "type": "SCALAR"}],
                {"attributes": {"POSITION": 0}, "indices": 1})


def test_quantized_positions_are_dequantized_by_the_node(tmp_path):
    q = np.round(V * 1000).astype(np.int16)                      # KHR_mesh_quantization: SHORT positions
    pad = np.zeros((5, 1), np.int16)
    doc, binary = _doc([np.hstack([q, pad]).tobytes(), F.astype(np.uint16).reshape(-1).tobytes()],
                       [{"bufferView": 0, "componentType": 5122, "count": 5, "type": "VEC3", "min": [0, 0, 0],
                         "max": [1000, 1000, 400]},
                        {"bufferView": 1, "componentType": 5123, "count": F.size, "type": "SCALAR"}],
                       {"attributes": {"POSITION": 0}, "indices": 1},
                       extensionsUsed=["KHR_mesh_quantization"], extensionsRequired=["KHR_mesh_quantization"])
    doc["bufferViews"][0]["byteStride"] = 8
    doc["nodes"][0]["scale"] = [0.001] * 3
    (tmp_path / "q.glb").write_bytes(_glb(doc, binary))
    s = load_scene(tmp_path / "q.glb")
    assert np.allclose(s.head.V, V) and np.array_equal(s.head.F, F)


def test_draco_meshes_are_decoded(tmp_path):
    DracoPy = pytest.importorskip("DracoPy", reason="DracoPy is optional (pip install DracoPy)")
    data = DracoPy.encode(V.astype(np.float32), F.astype(np.uint32), preserve_order=True, quantization_bits=14)
    uid = DracoPy.decode(data).attributes[0]["unique_id"]
    doc, binary = _doc([data],
                       [{"componentType": 5126, "count": 5, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, .4]},
                        {"componentType": 5123, "count": F.size, "type": "SCALAR"}],
                       {"attributes": {"POSITION": 0}, "indices": 1,
                        "extensions": {"KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": uid}}}},
                       extensionsUsed=["KHR_draco_mesh_compression"], extensionsRequired=["KHR_draco_mesh_compression"])
    (tmp_path / "d.glb").write_bytes(_glb(doc, binary))
    s = load_scene(tmp_path / "d.glb")
    got = s.head.V[s.head.F]                                     # Draco may reorder: compare the triangles
    want = V[F]
    key = lambda T: sorted(map(lambda t: tuple(np.round(np.sort(t, axis=0).ravel(), 3)), T))   # noqa: E731
    assert key(got) == key(want)
    assert "KHR_draco_mesh_compression" not in json.dumps(s.extra["document"])


def test_meshopt_with_a_fallback_buffer_is_read_from_it(tmp_path):
    doc, binary = _plain()
    doc["bufferViews"][0]["extensions"] = {"EXT_meshopt_compression": {"buffer": 0, "byteLength": 8, "count": 5,
                                                                       "byteStride": 12, "mode": "ATTRIBUTES"}}
    doc["extensionsUsed"] = ["EXT_meshopt_compression"]          # used, not required: the fallback is there
    (tmp_path / "m.glb").write_bytes(_glb(doc, binary))
    assert np.allclose(load_scene(tmp_path / "m.glb").head.V, V)


def test_an_unknown_required_extension_is_named(tmp_path):
    doc, binary = _plain()
    doc["extensionsRequired"] = ["EXT_something_new"]
    (tmp_path / "x.glb").write_bytes(_glb(doc, binary))
    with pytest.raises(MeshError, match=r"x.glb: uses EXT_something_new, which o3dface cannot read; remove it with "
                                        r"`npx @gltf-transform/cli cp .*x.glb plain.glb`"):
        load_scene(tmp_path / "x.glb")


def test_ktx2_textures_are_drawn_untextured_with_one_line(tmp_path, capsys):
    doc, binary = _plain()
    doc.update({"materials": [{"name": "skin", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
                "textures": [{"extensions": {"KHR_texture_basisu": {"source": 0}}}],
                "images": [{"uri": "skin.ktx2", "mimeType": "image/ktx2"}],
                "extensionsUsed": ["KHR_texture_basisu"], "extensionsRequired": ["KHR_texture_basisu"]})
    doc["meshes"][0]["primitives"][0]["material"] = 0
    (tmp_path / "k.glb").write_bytes(_glb(doc, binary))
    s = load_scene(tmp_path / "k.glb")
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "texture 0 is KTX2 (KHR_texture_basisu), which o3dface does not decode: drawn untextured" in err[0]
    from o3dface.export.usd import _textures

    assert _textures(s, tmp_path) == {"skin": ([1.0, 1.0, 1.0], None)}


def _vrm(tmp_path, version):
    doc, binary = _plain()
    D = np.zeros((5, 3), np.float32)
    D[4, 2] = 0.1
    doc["bufferViews"].append({"buffer": 0, "byteOffset": len(binary), "byteLength": D.nbytes})
    doc["accessors"].append({"bufferView": 2, "componentType": 5126, "count": 5, "type": "VEC3",
                             "min": [0, 0, 0], "max": [0, 0, .1]})
    binary += D.tobytes()
    doc["buffers"][0]["byteLength"] = len(binary)
    doc["meshes"][0]["primitives"][0]["targets"] = [{"POSITION": 2}]
    doc["meshes"][0]["extras"] = {"targetNames": ["Fcl_MTH_A"]}
    if version == "1.0":
        doc["extensions"] = {"VRMC_vrm": {"specVersion": "1.0", "expressions": {
            "preset": {"aa": {"morphTargetBinds": [{"node": 0, "index": 0, "weight": 1.0}]}},
            "custom": {"smirk": {"morphTargetBinds": []}}}}}
        doc["extensionsUsed"] = ["VRMC_vrm"]
    else:
        doc["extensions"] = {"VRM": {"specVersion": "0.0", "blendShapeMaster": {"blendShapeGroups": [
            {"name": "A", "presetName": "a", "binds": [{"mesh": 0, "index": 0, "weight": 100}]}]}}}
        doc["extensionsUsed"] = ["VRM"]
    p = tmp_path / f"avatar{version}.vrm"
    p.write_bytes(_glb(doc, binary))
    return p


@pytest.mark.parametrize("version, forward, expressions", [
    ("1.0", "+Z", {"aa": [(0, 0, 1.0)], "smirk": []}),
    ("0.x", "-Z", {"a": [(0, 0, 1.0)]}),
])
def test_vrm_loads_with_its_expressions_as_named_morph_targets(tmp_path, version, forward, expressions):
    s = load_scene(_vrm(tmp_path, version))
    assert np.allclose(s.head.V, V) and s.extra["vrm"] == version and s.forward == forward
    assert s.extra["expressions"] == expressions == vrm_expressions(s.extra["document"])


def _validate(path):
    import shutil
    import subprocess
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    if shutil.which("node") is None or not (root / "tests" / "node" / "node_modules" / "gltf-validator").is_dir():
        pytest.skip("Node and tests/node's gltf-validator are needed (cd tests/node && npm ci)")
    r = subprocess.run(["node", str(root / "tests" / "node" / "validate_gltf.js"), str(path)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


@pytest.mark.parametrize("make", ["draco", "vrm"])
def test_a_decoded_asset_exports_a_valid_glb(tmp_path, make):
    from o3dface.export.gltf import write_scene_glb

    if make == "draco":
        pytest.importorskip("DracoPy")
        test_draco_meshes_are_decoded(tmp_path)
        p = tmp_path / "d.glb"
    else:
        p = _vrm(tmp_path, "1.0")
    s = load_scene(p)
    frames = np.stack([s.head.V, s.head.V + [0, 0, 0.01]])
    write_scene_glb(tmp_path / "out.glb", s, {s.head_index: lambda: iter([frames])}, np.arange(2) / 30.0)
    report = _validate(tmp_path / "out.glb")
    assert report["issues"]["numErrors"] == 0, report["issues"]["messages"][:5]
