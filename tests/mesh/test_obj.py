import numpy as np
import pytest

from o3dface.mesh import MeshError, load_mesh, load_scene


def test_any_whitespace_polygons_negative_indices_and_uvs(tmp_path):
    p = tmp_path / "quad.obj"
    p.write_text("mtllib skin.mtl\n\tv 0 0 0\n  v 1 0 0\nv\t1 1 0\nv 0 1 0 \\\n\n"
                 "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n"
                 "usemtl skin\n   f\t-4/1/1 -3/2/1  -2/3/1 -1/4/1\n")
    s = load_scene(p)
    h = s.head
    assert h.V[:, :2].tolist() == [[0, 0], [1, 0], [1, 1], [0, 1]]
    assert h.F.tolist() == [[0, 1, 2], [0, 2, 3]]
    assert h.uv.tolist() == [[0, 0], [1, 0], [1, 1], [0, 1]]
    assert np.allclose(h.normals, [0, 0, 1]) and h.material == "skin"
    assert s.extra["mtllib"] == ["skin.mtl"]


def test_parts_by_o_keep_file_order_and_seams(tmp_path):
    p = tmp_path / "two.obj"
    p.write_text("o eye\nv 5 5 5\nv 6 5 5\nv 5 6 5\nf 1 2 3\n"
                 "o Face\nv 0 0 0\nv 9 0 0\nv 0 9 0\nv 9 9 0\nvt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\nvt 0.5 0.5\n"
                 "f 4/1 5/2 6/3\nf 5/5 7/4 6/3\n")
    s = load_scene(p)
    assert [q.name for q in s.parts] == ["eye", "Face"]
    face = s.part("Face")
    assert face.ids.tolist() == [3, 4, 5, 6] and face.F.tolist() == [[0, 1, 2], [1, 3, 2]]
    UV, Ft = face.corner_uv
    assert Ft.tolist() == [[0, 1, 2], [4, 3, 2]]         # the seam at vertex 5 is kept per corner
    assert s.head.name == "Face"
    with pytest.raises(MeshError, match="no part named 'nose'; parts: eye, Face"):
        load_scene(p, part="nose")
    assert load_scene(p, part="eye").head.name == "eye"


@pytest.mark.parametrize("text, message", [
    ("v 0 0 0\nv 1 0 x\nf 1 2 3\n", "malformed OBJ at line 2"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", "vertex index 0"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "a face uses vertex 9, the file has 3"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", "a face needs 3 or more vertices"),
    ("# nothing\n", "no triangles could be read"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/2 3/1\n", "texture coordinate"),
])
def test_broken_obj_messages(tmp_path, text, message):
    p = tmp_path / "bad.obj"
    p.write_text(text)
    with pytest.raises(MeshError, match=message):
        load_mesh(p)


def test_faces_keep_file_order_where_groups_interleave(tmp_path):
    p = tmp_path / "g.obj"
    p.write_text("o one\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\ng a\nf 1 2 3\ng b\nusemtl m2\nf 2 4 3\ng a\nf 3 2 1\n")
    s = load_scene(p)
    assert len(s.parts) == 1 and s.head.F.tolist() == [[0, 1, 2], [1, 3, 2], [2, 1, 0]]
    assert s.head.source["materials"] == [None, "m2"] and s.head.source["face_material"].tolist() == [0, 1, 1]
