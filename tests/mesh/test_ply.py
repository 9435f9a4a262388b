import numpy as np
import pytest

from o3dface.mesh import MeshError, load_scene
from o3dface.mesh.ply import _strips

V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]], np.float64)


def _binary(endian, faces=True, strips=False):
    e = "<" if endian == "binary_little_endian" else ">"
    head = ["ply", f"format {endian} 1.0", f"element vertex {len(V)}", "property float x", "property float y",
            "property float z", "property float s", "property float t", "property uchar red",
            "property uchar green", "property uchar blue"]
    body = b""
    vt = np.zeros(len(V), [("p", e + "f4", 3), ("uv", e + "f4", 2), ("c", "u1", 3)])
    vt["p"], vt["uv"], vt["c"] = V, V[:, :2] / 2, 255
    body += vt.tobytes()
    if faces:
        head += ["element face 2", "property list uchar int vertex_indices"]
        body += b"".join(np.array([3], "u1").tobytes() + np.array(f, e + "i4").tobytes()
                         for f in ([0, 1, 2], [1, 3, 2]))
    if strips:
        head += ["element tristrips 1", "property list int int vertex_indices"]
        s = [1, 3, 4, -1, 0, 1, 2]
        body += np.array([len(s)], e + "i4").tobytes() + np.array(s, e + "i4").tobytes()
    return ("\n".join(head + ["end_header"]) + "\n").encode() + body


@pytest.mark.parametrize("endian", ["binary_little_endian", "binary_big_endian"])
def test_binary_ply_faces_uvs_colours(tmp_path, endian):
    p = tmp_path / "m.ply"
    p.write_bytes(_binary(endian))
    h = load_scene(p).head
    assert np.array_equal(h.V, V) and h.F.tolist() == [[0, 1, 2], [1, 3, 2]]
    assert np.allclose(h.uv, V[:, :2] / 2) and np.allclose(h.colors, 1.0)


def test_tristrips_and_ascii(tmp_path):
    p = tmp_path / "s.ply"
    p.write_bytes(_binary("binary_little_endian", faces=False, strips=True))
    assert load_scene(p).head.F.tolist() == [[1, 3, 4], [0, 1, 2]]
    a = tmp_path / "a.ply"
    a.write_text("ply\nformat ascii 1.0\ncomment hi\nelement vertex 4\nproperty float x\nproperty float y\n"
                 "property float z\nelement face 1\nproperty list uchar int vertex_index\nend_header\n"
                 "0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n")
    assert load_scene(a).head.F.tolist() == [[0, 1, 2], [0, 2, 3]]


def test_strip_winding_alternates_and_drops_degenerates():
    assert _strips([[0, 1, 2, 3, 3, 4]], "x").tolist() == [[0, 1, 2], [1, 3, 2]]


@pytest.mark.parametrize("cut, message", [
    (10, "claims 5 items of 23 bytes"),
    (-3, "cut short|past the end|claims 2 items"),
])
def test_truncated_binary_is_refused_before_allocating(tmp_path, cut, message):
    data = _binary("binary_little_endian")
    end = data.index(b"end_header\n") + 11
    p = tmp_path / "t.ply"
    p.write_bytes(data[:end + cut] if cut > 0 else data[:cut])
    with pytest.raises(MeshError, match=message):
        load_scene(p)


def test_a_huge_claimed_count_is_one_message(tmp_path):
    p = tmp_path / "h.ply"
    p.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty double x\n"
                  b"property double y\nproperty double z\nend_header\n" + b"\0" * 48)
    with pytest.raises(MeshError, match="h.ply: PLY element 'vertex' claims 4000000000 items of 24 bytes, "
                                        "the file has 48 bytes left"):
        load_scene(p)


def test_the_strips_asset_keeps_target_b_triangles_and_winding():
    from pathlib import Path

    from o3dface.sample import load_target

    t = load_target("target-b")
    h = load_scene(Path(__file__).parents[1] / "assets" / "target_b_strips.ply").head

    def canon(F):                       # each triangle rotated to start at its smallest id
        k = F.argmin(axis=1)
        return {tuple(np.roll(f, -i)) for f, i in zip(F.tolist(), k)}

    assert np.array_equal(h.V, t.V.astype(np.float32)) and canon(h.F) == canon(t.F)
    assert h.colors is not None and h.colors.shape == (len(h.V), 3)
