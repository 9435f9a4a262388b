import numpy as np
import pytest

from o3dface.mesh import MeshError, load_mesh


def test_off_polygons(tmp_path):
    p = tmp_path / "q.off"
    p.write_text("OFF\n# c\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n")
    V, F = load_mesh(p)
    assert F.tolist() == [[0, 1, 2], [0, 2, 3]] and V.shape == (4, 3)
    p.write_text("OFF\n400 1 0\n0 0 0\n")
    with pytest.raises(MeshError, match="OFF claims 400 vertices and 1 faces, the file has 1 lines"):
        load_mesh(p)


def test_binary_and_ascii_stl_merge_corners(tmp_path):
    tri = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 0], [0, 1, 0]]], np.float32)
    rec = np.zeros(2, [("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = tri
    p = tmp_path / "b.stl"
    p.write_bytes(b"\0" * 80 + np.array([2], "<u4").tobytes() + rec.tobytes())
    V, F = load_mesh(p)
    assert len(V) == 4 and np.allclose(V[F], tri)
    a = tmp_path / "a.stl"
    a.write_text("solid x\n" + "".join("facet normal 0 0 1\nouter loop\n" + "".join(
        f"vertex {x} {y} {z}\n" for x, y, z in t) + "endloop\nendfacet\n" for t in tri) + "endsolid\n")
    V2, F2 = load_mesh(a)
    assert np.allclose(V2[F2], tri)
    p.write_bytes(b"\0" * 80 + np.array([2000], "<u4").tobytes() + rec.tobytes())
    with pytest.raises(MeshError, match="not an STL file"):
        load_mesh(p)
