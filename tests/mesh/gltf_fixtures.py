"""A small hand-made glTF for the reader and exporter tests (not a test module)."""

import json

import numpy as np

QUAD = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)


def make_gltf(folder, morph=True):
    """A .gltf with a side-by-side .bin and .png: a parent node (translation, scale 2) over a
    child (90 degrees about +Z) holding a mesh of two triangle primitives sharing one POSITION
    accessor, one morph target and an animation of its weight."""
    idx0 = np.array([0, 1, 2], np.uint16)
    idx1 = np.array([0, 2, 3, 0], np.uint16)                  # padded to 4 bytes; count 3
    uv = QUAD[:, :2].copy()
    delta = np.zeros_like(QUAD)
    delta[2, 2] = 0.5
    keys = np.array([0.0, 1.0], np.float32)
    w = np.array([0.0, 1.0], np.float32)
    blobs = [QUAD.tobytes(), uv.tobytes(), idx0.tobytes() + b"\0\0", idx1.tobytes(), delta.tobytes(),
             keys.tobytes(), w.tobytes()]
    views, off = [], 0
    for b in blobs:
        views.append({"buffer": 0, "byteOffset": off, "byteLength": len(b)})
        off += len(b)
    (folder / "m.bin").write_bytes(b"".join(blobs))
    import cv2

    ok, png = cv2.imencode(".png", np.full((4, 4, 3), 200, np.uint8))
    (folder / "t.png").write_bytes(png.tobytes())
    acc = [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
           {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
           {"bufferView": 2, "componentType": 5123, "count": 3, "type": "SCALAR"},
           {"bufferView": 3, "componentType": 5123, "count": 3, "type": "SCALAR"},
           {"bufferView": 4, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [0, 0, 0.5]},
           {"bufferView": 5, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0], "max": [1]},
           {"bufferView": 6, "componentType": 5126, "count": 2, "type": "SCALAR"}]
    prim = {"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "material": 0}
    mesh = {"name": "Head", "primitives": [dict(prim, indices=2), dict(prim, indices=3)]}
    if morph:
        for p in mesh["primitives"]:
            p["targets"] = [{"POSITION": 4}]
        mesh["weights"] = [0.0]
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [{"name": "root", "translation": [10, 0, 0], "scale": [2, 2, 2], "children": [1]},
                     {"name": "Head", "mesh": 0, "rotation": [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)]}],
           "meshes": [mesh], "materials": [{"name": "skin", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
           "textures": [{"source": 0}], "images": [{"uri": "t.png"}],
           "buffers": [{"uri": "m.bin", "byteLength": off}], "bufferViews": views, "accessors": acc}
    if morph:
        doc["animations"] = [{"name": "blink", "samplers": [{"input": 5, "output": 6}],
                              "channels": [{"sampler": 0, "target": {"node": 1, "path": "weights"}}]}]
    p = folder / "m.gltf"
    p.write_text(json.dumps(doc))
    return p
