"""Fuzz (issue 21): a glTF document with hostile values either is refused at load with one
MeshError or goes through *every* writer (scene glb, USD, OBJ/PLY frames with their
materials) with no exception: what the writers use is checked once, when the scene is read."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "mesh"))

from fuzzing import FUZZ, mutated_json  # noqa: E402
from gltf_fixtures import make_gltf  # noqa: E402
from o3dface.mesh import MeshError, load_scene  # noqa: E402


@pytest.fixture(scope="module")
def seed(tmp_path_factory):
    d = tmp_path_factory.mktemp("seed")
    p = make_gltf(d)
    return d, json.loads(p.read_text())


def _write_everything(scene, out):
    from o3dface.export.meshes import SCENE_WRITERS
    from o3dface.export.gltf import write_scene_glb
    from o3dface.take.export import _copy_materials

    head = scene.head
    T = 2
    frames = np.stack([head.V + 0.001 * k for k in range(T)])
    moving = {scene.head_index: lambda: iter([frames])}
    write_scene_glb(out / "o.glb", scene, moving, np.arange(T) / 30.0)
    try:
        import pxr  # noqa: F401
    except ImportError:
        pass
    else:
        from o3dface.export.usd import write_usd

        write_usd(out / "o.usdc", scene, moving, np.arange(T) / 30.0)
    mtllib = _copy_materials(scene, out / "frames")
    parts = [{"name": p.name, "V": p.V, "F": p.F, "uv": p.uv, "normals": p.normals,
              "materials": p.source.get("materials") or [p.material]} for p in scene.parts]
    for ending, write in SCENE_WRITERS.items():
        write(out / "frames" / f"frame_000000{ending}", parts, mtllib)
    obj = (out / "frames" / "frame_000000.obj").read_text()
    assert all(ln.split()[0] in ("mtllib", "o", "v", "vt", "vn", "usemtl", "f") for ln in obj.splitlines() if ln)


@FUZZ
@given(data=st.data())
def test_hostile_gltf_values_are_refused_at_load_or_written_by_every_writer(seed, tmp_path_factory, data):
    folder, doc = seed
    raw = data.draw(mutated_json(doc))
    d = tmp_path_factory.mktemp("case")
    for name in ("m.bin", "t.png"):
        (d / name).write_bytes((folder / name).read_bytes())
    p = d / "m.gltf"
    p.write_bytes(raw)
    try:
        scene = load_scene(p)
    except MeshError:
        return
    _write_everything(scene, d / "out")


def test_the_unmutated_document_goes_through_every_writer(seed, tmp_path):
    folder, doc = seed
    for name in ("m.bin", "t.png"):
        (tmp_path / name).write_bytes((folder / name).read_bytes())
    (tmp_path / "m.gltf").write_text(json.dumps(doc))
    _write_everything(load_scene(tmp_path / "m.gltf"), tmp_path / "out")
    assert (tmp_path / "out" / "o.glb").stat().st_size > 0
    assert "map_Kd texture_0.png" in (tmp_path / "out" / "frames" / "materials.mtl").read_text()
