"""o3dface.mesh.gltf_check: what broke the writers (issue 21) is refused, or left out, at load."""

import json

import pytest

from o3dface.mesh import MeshError, load_scene

from .gltf_fixtures import make_gltf


def _case(tmp_path, change):
    p = make_gltf(tmp_path)
    doc = json.loads(p.read_text())
    change(doc)
    p.write_text(json.dumps(doc))
    return p


@pytest.mark.parametrize("change, why", [
    (lambda d: d["meshes"][0]["primitives"].append({"attributes": {"TEXCOORD_0": 1}, "indices": 2}),
     "mesh 0 primitive 2 has no POSITION attribute"),
    (lambda d: d["animations"][0]["channels"][0].update(sampler=7), "animation 0 channel 0 names sampler 7, which does not exist"),
    (lambda d: d["accessors"][6].update(count=1), "animates 1 morph weights over 2 keys but its sampler holds 1 values"),
    (lambda d: d["nodes"][1].update(mesh=5), "nodes[1].mesh is 5, not one of the 1 meshes"),
    (lambda d: d.update(images=[None]), "'images' must be a list of objects"),
    (lambda d: d["images"][0].update(uri=5), "images[0].uri must be a string, got int"),
    (lambda d: d["nodes"][0].update(scale=[1e300] * 3), "coordinates reach 1e+300, past the 1e+09"),
])
def test_what_a_writer_would_trip_on_is_refused_at_load(tmp_path, change, why):
    with pytest.raises(MeshError, match="m.gltf") as e:
        load_scene(_case(tmp_path, change))
    assert why in str(e.value)


def test_a_look_out_of_range_is_left_out_with_one_line(tmp_path, capsys):
    s = load_scene(_case(tmp_path, lambda d: d["textures"][0].update(source=9)))
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "textures[0].source is 9, not one of the 1 images: left out" in err[0]
    assert "source" not in s.extra["document"]["textures"][0]


def test_nulls_are_dropped_and_names_cleaned(tmp_path):
    s = load_scene(_case(tmp_path, lambda d: (d.update(cameras=None), d["nodes"][1].update(name="He\nad\0"))))
    assert "cameras" not in s.extra["document"] and s.head.name == "He_ad_"


def test_an_object_without_what_gltf_requires_is_refused_at_load():
    """Found by the writers' fuzz test: a bufferView whose `buffer` is null (dropped as if left
    out) reached the scene writer as a KeyError; glTF requires it, so the load refuses it."""
    from o3dface.mesh import MeshError
    from o3dface.mesh.gltf_check import validate_document

    doc = {"asset": {"version": "2.0"}, "buffers": [{"byteLength": 8}],
           "bufferViews": [{"buffer": 0, "byteLength": 8}, {"buffer": None, "byteLength": 8}]}
    with pytest.raises(MeshError, match=r"m.gltf: bufferViews\[1\] has no 'buffer' \(glTF requires it\)"):
        validate_document(doc, None, "m.gltf")
    doc = {"asset": {"version": "2.0"}, "accessors": [{"componentType": 5126, "type": "VEC3"}]}
    with pytest.raises(MeshError, match=r"accessors\[0\] has no 'count'"):
        validate_document(doc, None, "m.gltf")
