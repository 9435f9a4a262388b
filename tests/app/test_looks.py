"""A target's looks (o3dface.app.looks): its parts split by material, with their base colours, decoded
textures and UVs, on the textured test character and on OBJs; textures read safely."""

import shutil
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from o3dface.app.looks import MAX_SIDE, SRGB_ENCODE, read_texture, scene_pieces
from o3dface.mesh import load_scene

ROOT = Path(__file__).resolve().parents[2]
ASSETS = ROOT / "tests" / "assets"


def _scripts():
    sys.path.insert(0, str(ROOT / "scripts"))
    import make_test_assets

    return make_test_assets


def test_every_part_of_the_character_gets_its_material_texture_and_uvs():
    mk = _scripts()
    s = load_scene(ASSETS / "ict_character.glb")
    pieces, notes = scene_pieces(s)
    assert notes == []
    assert [p.part for p in pieces] == [q.name for q in s.parts]        # one material per part here; face first
    png = {k: cv2.imdecode(np.frombuffer(v, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1] for k, v in mk.textures().items()}
    others = [q for i, q in enumerate(s.parts) if i != s.head_index]
    drawn = np.concatenate([s.head.V] + [q.V for q in others])          # the views' vertex order
    for p in pieces:
        part = s.part(p.part)
        want = mk.part_material(p.part)
        rgba, tex, alpha = mk.MATERIALS[want]
        assert p.look.name == want and p.look.color == pytest.approx(rgba[:3])
        assert p.look.hidden == (alpha == "BLEND" and rgba[3] < 0.5), p.part
        np.testing.assert_array_equal(drawn[p.index[p.F]], part.V[part.F])   # the same triangles, in place
        if tex:
            np.testing.assert_array_equal(p.look.image, png[tex])
            np.testing.assert_allclose(p.uv, part.uv, atol=1e-6)
        else:
            assert p.look.image is None and p.uv is None
    assert {p.part for p in pieces if p.look.hidden} == {q.name for q in s.parts if q.material == "eye_wet"}


def test_an_obj_with_two_materials_and_a_texture_beside_it(tmp_path):
    cv2.imwrite(str(tmp_path / "red.png"), np.tile(np.uint8([0, 0, 255]), (4, 4, 1)))   # BGR red
    (tmp_path / "m.mtl").write_text("newmtl a\nKd 1 1 1\nmap_Kd red.png\nnewmtl b\nKd 0.2 0.4 0.6\n")
    (tmp_path / "m.obj").write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\n"
                                    "vt 0 1\nusemtl a\nf 1/1 2/2 3/3\nusemtl b\nf 1/1 3/3 4/4\n")
    pieces, notes = scene_pieces(load_scene(tmp_path / "m.obj"))
    assert notes == [] and [p.look.name for p in pieces] == ["a", "b"]
    a, b = pieces
    assert a.look.image.shape == (4, 4, 3) and tuple(a.look.image[0, 0]) == (255, 0, 0)
    np.testing.assert_allclose(a.uv[a.F[0]], [[0, 1], [1, 1], [1, 0]])   # OBJ's v up becomes glTF's v down
    assert b.look.color == pytest.approx((0.2, 0.4, 0.6)) and b.look.image is None and b.uv is None
    np.testing.assert_array_equal(b.index[b.F[0]], [0, 2, 3])


def test_a_texture_outside_the_assets_folder_is_not_read(tmp_path, capsys):
    shutil.copy(ASSETS / "mediapipe_face.png", tmp_path / "secret.png")
    sub = tmp_path / "asset"
    sub.mkdir()
    (sub / "face.mtl").write_text("newmtl skin\nKd 0.9 0.8 0.7\nmap_Kd ../secret.png\n")
    src = (ASSETS / "mediapipe_face.obj").read_text().replace("mtllib mediapipe_face.mtl", "mtllib face.mtl")
    (sub / "face.obj").write_text(src)
    pieces, notes = scene_pieces(load_scene(sub / "face.obj"))
    err = capsys.readouterr().err              # refused where it is read (o3dface.resolve), said once
    assert "texture skipped: '../secret.png'" in err and "leaves the folder" in err, err
    assert pieces[0].look.image is None and pieces[0].look.color == pytest.approx((0.9, 0.8, 0.7))


def test_a_mesh_without_materials_has_no_pieces():
    assert scene_pieces(load_scene(ASSETS / "target_b_strips.ply")) == ([], [])
    assert scene_pieces(None) == ([], [])


def test_read_texture_gives_rgb_bytes_of_any_picture(tmp_path):
    grey = cv2.imencode(".png", np.full((3, 5), 77, np.uint8))[1].tobytes()
    assert read_texture(grey).shape == (3, 5, 3) and read_texture(grey).max() == 77
    bgra = cv2.imencode(".png", np.tile(np.uint8([10, 20, 30, 40]), (2, 2, 1)))[1].tobytes()
    assert tuple(read_texture(bgra)[0, 0]) == (30, 20, 10)
    deep = cv2.imencode(".png", np.full((2, 2, 3), 65535, np.uint16))[1].tobytes()
    assert read_texture(deep).dtype == np.uint8 and read_texture(deep).max() == 255
    big = cv2.imencode(".png", np.zeros((10, MAX_SIDE * 2, 3), np.uint8))[1].tobytes()
    assert max(read_texture(big).shape[:2]) == MAX_SIDE
    with pytest.raises(ValueError, match="^skin.png: not a picture OpenCV can decode$"):
        read_texture(b"not a png", "skin.png")


def test_the_srgb_table_inverts_srgb_decoding():
    x = np.arange(256) / 255.0
    dec = np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)
    assert np.abs(dec[SRGB_ENCODE] * 255 - np.arange(256)).max() < 1.6      # decode(encode(v)) = v


def test_a_specular_glossiness_material_gives_its_diffuse_colour():
    from types import SimpleNamespace

    from o3dface.app.looks import _gltf_looks

    doc = {"materials": [{"name": "old", "extensions": {"KHR_materials_pbrSpecularGlossiness": {
        "diffuseFactor": [0.3, 0.6, 0.9, 1.0]}}}, {"name": "film", "alphaMode": "BLEND",
                                                 "pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 0.2]}}]}
    looks = _gltf_looks(SimpleNamespace(extra={"document": doc}, path="x.glb"), [])
    assert looks[0].color == pytest.approx((0.3, 0.6, 0.9)) and not looks[0].hidden
    assert looks[1].hidden and looks[1].image is None


def test_a_gltf_mesh_of_two_primitives_gets_a_piece_per_material(tmp_path, capsys):
    """One node, one mesh, two primitives with their own materials: a texture in a data URI on
    one (v runs down in glTF: kept), a plain colour on the other, and a texture file outside."""
    import base64

    from o3dface.export.gltf.container import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, FLOAT, UINT16, GlbBuilder

    b = GlbBuilder()
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]], np.float32)
    UV = np.array([[0, 1], [1, 1], [1, 0], [0, 0], [1, 1], [1, 0]], np.float32)
    pos = b.accessor(V, FLOAT, "VEC3", ARRAY_BUFFER, minmax=True)
    uv = b.accessor(UV, FLOAT, "VEC2", ARRAY_BUFFER)
    prims = [{"attributes": {"POSITION": pos, "TEXCOORD_0": uv}, "mode": 4, "material": m,
              "indices": b.accessor(np.array(f, np.uint16), UINT16, "SCALAR", ELEMENT_ARRAY_BUFFER)}
             for m, f in ((0, [0, 1, 2, 0, 2, 3]), (1, [1, 4, 5, 1, 5, 2]))]
    png = cv2.imencode(".png", np.tile(np.uint8([255, 0, 0]), (2, 2, 1)))[1].tobytes()      # BGR blue
    b.doc.update({"meshes": [{"name": "m", "primitives": prims}], "nodes": [{"name": "face", "mesh": 0}],
                  "scenes": [{"nodes": [0]}], "scene": 0,
                  "images": [{"uri": "data:image/png;base64," + base64.b64encode(png).decode()}],
                  "textures": [{"source": 0}],
                  "materials": [{"name": "tex", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}},
                                {"name": "plain", "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.25, 1, 1]}}]})
    b.write(tmp_path / "two.glb")
    pieces, notes = scene_pieces(load_scene(tmp_path / "two.glb"))
    assert notes == [] and [p.look.name for p in pieces] == ["tex", "plain"]
    tex, plain = pieces
    assert tuple(tex.look.image[0, 0]) == (0, 0, 255) and len(tex.F) == 2
    np.testing.assert_allclose(tex.uv[tex.F[0]], UV[[0, 1, 2]])
    assert plain.look.color == pytest.approx((0.5, 0.25, 1.0)) and plain.uv is None
    np.testing.assert_array_equal(plain.index[plain.F], [[1, 4, 5], [1, 5, 2]])
    (tmp_path / "secret.png").write_bytes(png)
    sub = tmp_path / "sub"
    sub.mkdir()
    shutil.copy(tmp_path / "two.glb", sub / "two.glb")
    s = load_scene(sub / "two.glb")
    s.extra["document"]["images"][0] = {"uri": "../secret.png"}        # a name leading out of its folder
    pieces, notes = scene_pieces(s)
    assert pieces[0].look.image is None and len(notes) == 1 and "('../secret.png') was not read" in notes[0], notes
    assert "leaves the folder" in capsys.readouterr().err          # o3dface.resolve said why
