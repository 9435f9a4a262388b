"""Mesh files that are not regular files are refused without being opened (a pipe cannot hang a loader)."""

import json
import os

import pytest

from o3dface.mesh import MeshError, load_scene


@pytest.mark.parametrize("ending", [".ply", ".obj", ".off", ".stl", ".glb", ".gltf"])
def test_a_named_pipe_as_a_mesh_is_refused(tmp_path, ending):
    path = tmp_path / f"pipe{ending}"
    os.mkfifo(path)
    with pytest.raises(MeshError, match="pipe"):
        load_scene(path)


def test_a_gltf_whose_buffer_file_is_a_named_pipe_is_refused(tmp_path):
    os.mkfifo(tmp_path / "data.bin")
    doc = {"asset": {"version": "2.0"}, "buffers": [{"uri": "data.bin", "byteLength": 36}],
           "bufferViews": [{"buffer": 0, "byteLength": 36}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                          "min": [0, 0, 0], "max": [1, 1, 0]}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
           "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}], "scene": 0}
    (tmp_path / "head.gltf").write_text(json.dumps(doc))
    with pytest.raises(MeshError, match=r"buffer 0 \('data.bin'\) is refused: is a named pipe, not a regular file"):
        load_scene(tmp_path / "head.gltf")
