import json
import struct

import numpy as np
import pytest

from o3dface.mesh import MeshError, load_scene

from .gltf_fixtures import QUAD, make_gltf

def test_node_transforms_shared_positions_and_local_map(tmp_path):
    s = load_scene(make_gltf(tmp_path))
    h = s.head
    assert s.describe().startswith("target: metres (glTF), Y-up, faces +Z (glTF), head part 'Head' (of 1")
    want = QUAD[:, [1, 0, 2]] * [-2, 2, 2] + [10, 0, 0]         # rotate 90 about z, scale 2, move
    assert np.allclose(h.V, want, atol=1e-6) and len(h.V) == 4
    assert h.F.tolist() == [[0, 1, 2], [0, 2, 3]] and np.allclose(h.uv, QUAD[:, :2])
    D = np.array([[1.0, 0, 0]])
    assert np.allclose(D @ h.source["to_local"].T, [[0, -0.5, 0]], atol=1e-9)   # back into mesh space


def _glb(doc, binary):
    js = json.dumps(doc).encode()
    js += b" " * ((-len(js)) % 4)
    return (struct.pack("<4sII", b"glTF", 2, 28 + len(js) + len(binary)) + struct.pack("<I4s", len(js), b"JSON") + js
            + struct.pack("<I4s", len(binary), b"BIN\0") + binary)


def test_glb_chunk_lengths_and_accessor_bounds_are_checked(tmp_path):
    doc = json.loads(make_gltf(tmp_path).read_text())
    binary = (tmp_path / "m.bin").read_bytes()
    del doc["buffers"][0]["uri"]
    del doc["images"]
    p = tmp_path / "a.glb"
    data = _glb(doc, binary)
    p.write_bytes(data)
    assert len(load_scene(p).head.V) == 4
    p.write_bytes(data[:-40])
    with pytest.raises(MeshError, match="GLB header claims .* bytes, the file has"):
        load_scene(p)
    bad = bytearray(data)
    n = struct.unpack_from("<I", data, 12)[0]
    struct.pack_into("<I", bad, 20 + n, 10 ** 6)
    struct.pack_into("<I", bad, 8, len(bad))
    p.write_bytes(bytes(bad))
    with pytest.raises(MeshError, match="GLB chunk b'BIN\\\\x00' claims 1000000 bytes past the end"):
        load_scene(p)
    doc["accessors"][0]["count"] = 4000
    p.write_bytes(_glb(doc, binary))
    with pytest.raises(MeshError, match="accessor 0 reads 4000 items past the end of buffer view 0"):
        load_scene(p)


def test_meshopt_compressed_meshes_are_refused_by_name_with_the_command(tmp_path):
    p = tmp_path / "d.gltf"
    p.write_text(json.dumps({"asset": {"version": "2.0"}, "extensionsRequired": ["EXT_meshopt_compression"]}))
    with pytest.raises(MeshError, match=r"uses EXT_meshopt_compression, which o3dface cannot read \(no meshopt "
                                        r"decoder is installed\); remove it with `npx @gltf-transform/cli cp "):
        load_scene(p)


def test_sparse_accessors_and_default_weights_shape_the_rest(tmp_path):
    p = make_gltf(tmp_path)
    doc = json.loads(p.read_text())
    binary = (tmp_path / "m.bin").read_bytes()
    extra = np.array([2], np.uint16).tobytes() + b"\0\0" + np.array([[0, 0, 0.25]], np.float32).tobytes()
    doc["bufferViews"] += [{"buffer": 0, "byteOffset": len(binary), "byteLength": 4},
                           {"buffer": 0, "byteOffset": len(binary) + 4, "byteLength": 12}]
    (tmp_path / "m.bin").write_bytes(binary + extra)
    doc["buffers"][0]["byteLength"] = len(binary) + len(extra)
    n = len(doc["bufferViews"])
    doc["accessors"][4] = {"componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [0, 0, 0.25],
                           "sparse": {"count": 1, "indices": {"bufferView": n - 2, "componentType": 5123},
                                      "values": {"bufferView": n - 1}}}
    doc["meshes"][0]["weights"] = [1.0]                    # the target applied at rest
    p.write_text(json.dumps(doc))
    h = load_scene(p).head
    assert np.allclose(h.V[2], [10 - 2, 2, 0.5]) and np.allclose(h.V[1], [10, 2, 0])
