"""o3dface.view.slim: a smaller .glb that plays the kept frames exactly and stays valid glTF."""

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from o3dface.view.slim import read_glb, slim_glb

from .conftest import T

ROOT = Path(__file__).resolve().parents[2]
VALIDATOR = ROOT / "tests" / "node" / "node_modules" / "gltf-validator"


def _acc(doc, binary, i, width):
    a = doc["accessors"][i]
    if "bufferView" not in a:
        return np.zeros((a["count"], width), np.float32)
    v = doc["bufferViews"][a["bufferView"]]
    return np.frombuffer(binary, "<f4", a["count"] * width, v.get("byteOffset", 0) + a.get("byteOffset", 0)).reshape(-1, width)


def played(data):
    """{key time: (n, 3) positions} the file's first animation plays on mesh 0 at its keys."""
    doc, binary = read_glb(data)
    prim = doc["meshes"][0]["primitives"][0]
    base = _acc(doc, binary, prim["attributes"]["POSITION"], 3)
    D = np.stack([_acc(doc, binary, t["POSITION"], 3) for t in prim["targets"]])
    s = doc["animations"][0]["samplers"][0]
    t = _acc(doc, binary, s["input"], 1)[:, 0]
    W = _acc(doc, binary, s["output"], 1).reshape(len(t), len(D))
    return {round(float(x), 5): base + np.tensordot(w, D, 1) for x, w in zip(t, W)}


def test_drop_normals_then_frames(take):
    data = (take / "face" / "face.glb").read_bytes()
    before = played(data)
    assert len(before) == T - 1                             # the skipped frame has no key
    thin, what = slim_glb(data, normals=False)
    doc, _ = read_glb(thin)
    assert len(thin) < 0.6 * len(data) and what == ["the morph targets' normals (moving parts are lit as at rest)"]
    assert all("NORMAL" not in t for t in doc["meshes"][0]["primitives"][0]["targets"])
    assert all(np.allclose(played(thin)[k], before[k]) for k in before)
    half, what = slim_glb(data, normals=False, keep=0.5)
    after = played(half)
    assert 0.2 * len(data) < len(half) < 0.4 * len(data)
    assert len(after) == 6 and "5 of 11 morph targets (frames" in what[-1]
    assert all(np.allclose(after[k], before[k], atol=1e-6) for k in after)    # a kept frame plays as before
    assert set(after) == set(sorted(before)[::2])


def test_pca_keeps_leading_components(tmp_path):
    from o3dface.export.gltf import write_glb
    from o3dface.tracking import canonical_mesh

    V, F = canonical_mesh()
    rng = np.random.default_rng(0)
    frames = V + rng.normal(0, 1, (30,) + V.shape)
    data = write_glb(tmp_path / "p.glb", V, F, frames, np.arange(30) / 30, basis="pca", n_basis=20).read_bytes()
    small, what = slim_glb(data, keep=0.25)
    doc, _ = read_glb(small)
    # each signed component is a + and a - target (weights in [0, 1]): the pairs stay together
    assert doc["meshes"][0]["extras"]["targetNames"] == [f"pc_{i:03d}{s}" for i in range(5) for s in "+-"]
    assert len(doc["meshes"][0]["primitives"][0]["targets"]) == 10 and "15 of 20" in what[0]
    assert len(played(small)) == 30                          # every key is kept, with 5 weights each


def test_slimmed_files_validate(take, tmp_path):
    if shutil.which("node") is None or not VALIDATOR.is_dir():
        pytest.skip("Node and tests/node's gltf-validator are needed (cd tests/node && npm ci)")
    p = tmp_path / "slim.glb"
    p.write_bytes(slim_glb((take / "face" / "face.glb").read_bytes(), normals=False, keep=0.5)[0])
    r = subprocess.run(["node", str(ROOT / "tests" / "node" / "validate_gltf.js"), str(p)], capture_output=True,
                       text=True, timeout=120)
    report = json.loads(r.stdout)
    assert report["issues"]["numErrors"] == 0, report["issues"]["messages"][:5]


def test_not_a_glb():
    with pytest.raises(ValueError, match="not a GLB"):
        slim_glb(b"nope" * 10)
