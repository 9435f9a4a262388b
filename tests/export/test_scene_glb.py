import sys
from pathlib import Path

import numpy as np
import pytest

from o3dface.export.gltf import write_scene_glb
from o3dface.mesh import load_scene

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "mesh"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "take"))
from gltf_fixtures import make_gltf  # noqa: E402
from test_export import validate  # noqa: E402


def _frames(V, T):
    bumps = np.zeros((T, len(V), 3))
    bumps[:, 1, 2] = np.linspace(0, 1.0, T)                 # vertex 1 rises out of the plane
    bumps[:, 3, 0] = np.sin(np.arange(T))
    return V + bumps


def _evaluate(scene, key):
    """Scene-space head positions at animation key `key` of the 'o3dface' animation."""
    doc, acc, h = scene.extra["document"], scene.extra["accessors"], scene.head
    anim = next(a for a in doc["animations"] if a["name"] == "o3dface")
    prim = doc["meshes"][h.source["mesh"]]["primitives"][0]
    K = len(prim["targets"])
    W = acc(anim["samplers"][0]["output"]).reshape(-1, K)[key]
    D = sum(w * acc(t["POSITION"]) for w, t in zip(W, prim["targets"]))
    return h.V + D @ np.linalg.inv(h.source["to_local"]).T


@pytest.mark.parametrize("basis", ["frames", "pca"])
def test_a_gltf_source_keeps_its_document_and_plays_the_frames(tmp_path, basis):
    src = load_scene(make_gltf(tmp_path))
    T = 6
    F = _frames(src.head.V, T)
    info = write_scene_glb(tmp_path / "out" / "o.glb", src, {0: lambda: iter([F[:4], F[4:]])}, np.arange(T) / 30.0,
                           basis=basis)
    assert info["basis"] == basis and info["error_mm"]["Head"]["max"] < 1e-3
    report = validate(tmp_path / "out" / "o.glb")
    assert report["issues"]["numErrors"] == 0, [m for m in report["issues"]["messages"] if m["severity"] == 0]
    g = load_scene(tmp_path / "out" / "o.glb")
    doc = g.extra["document"]
    assert "uri" not in doc["images"][0] and doc["images"][0]["mimeType"] == "image/png"   # embedded
    assert [a["name"] for a in doc["animations"]] == ["o3dface", "blink"]      # ours first (Blender plays the first)
    K = len(doc["meshes"][0]["primitives"][0]["targets"])
    assert K == 1 + info["targets"]["Head"] == len(doc["meshes"][0]["primitives"][1]["targets"])
    blink = g.extra["accessors"](doc["animations"][1]["samplers"][0]["output"]).reshape(2, K)
    assert blink[:, 0].tolist() == [0.0, 1.0] and not blink[:, 1:].any()   # the old clip: padded with zeros
    assert np.allclose(g.head.V, src.head.V, atol=1e-6)
    for key in range(T):
        assert np.allclose(_evaluate(g, key), F[key], atol=1e-5)
