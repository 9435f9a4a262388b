import json
from dataclasses import replace

import numpy as np
import pytest

from o3dface import correspondence as corr
from o3dface.controls import source_vertices
from o3dface.mesh import mesh_identity
from o3dface.sample import load_target


@pytest.fixture(scope="module")
def target():
    t = load_target("target-a")
    return t.V, t.F


@pytest.fixture(scope="module")
def source():
    # a stand-in source topology: the target itself, so suggest() has an exact answer
    t = load_target("target-b")
    return t.V, t.F


def test_new_is_prefilled_from_the_preset_and_unpicked():
    c = corr.new_correspondences()
    assert len(c) == 38 and c.n_picked == 0 and not c.complete
    assert np.array_equal(c.source_vertices, source_vertices())
    assert c.names[c.index("nose_tip")] == "nose_tip"
    with pytest.raises(corr.CorrespondenceError, match="no control point named 'nose'"):
        c.index("nose")


def test_edits_return_new_objects(target):
    c = corr.new_correspondences(target=target)
    c2 = c.with_target("nose_tip", 17)
    assert c.n_picked == 0 and c2.n_picked == 1
    assert c2.target_vertices[c.index("nose_tip")] == 17
    assert c2.with_target("nose_tip", -1).n_picked == 0


def test_save_load_round_trip_with_positions(tmp_path, target):
    c = corr.new_correspondences(target=target)
    for i in range(5):
        c = c.with_target(i, 100 + i)
    p = corr.save_correspondences(tmp_path / "c.json", c, target=target)
    doc = json.loads(p.read_text())
    assert doc["points"][0]["target_position"] == pytest.approx(target[0][100].tolist(), abs=1e-5)
    assert doc["points"][10]["target_vertex"] is None and "target_position" not in doc["points"][10]
    back = corr.load_correspondences(p, target=target)
    assert back == c and back.target_identity == mesh_identity(*target)
    assert not list(tmp_path.glob(".*tmp*")), "no temp file left behind"


def test_file_for_another_mesh_is_refused(tmp_path, target, source):
    p = corr.save_correspondences(tmp_path / "c.json", corr.new_correspondences(target=target), target=target)
    with pytest.raises(corr.CorrespondenceError, match=r"made for another target mesh \(2994 vertices.*not this one \(3324 vertices"):
        corr.load_correspondences(p, target=source)
    moved = (target[0] + [0, 0, 1.0], target[1])  # same topology, other positions
    with pytest.raises(corr.CorrespondenceError, match="made for another target mesh"):
        corr.load_correspondences(p, target=moved)


@pytest.mark.parametrize("text, message", [
    ("{not json", r"not valid JSON \(line 1, column 2"),
    ('{"format": "x"}', 'not an o3dface correspondence file'),
    ('{"format": "o3dface.correspondences", "version": 7, "points": []}', "unsupported version 7"),
    ('{"format": "o3dface.correspondences", "version": 1, "points": []}', "'points' must be a non-empty list"),
    ('{"format": "o3dface.correspondences", "version": 1, "points": [{"name": "a", "region": "top"}]}',
     "point 0 has no 'source_vertex'"),
    ('{"format": "o3dface.correspondences", "version": 1, "points": [{"name": "a", "region": "up", "source_vertex": 1}]}',
     "region must be one of top, middle, bottom, got 'up'"),
    ('{"format": "o3dface.correspondences", "version": 1, "points": [{"name": "a", "region": "top", "source_vertex": -1}]}',
     "'source_vertex' must be a vertex index >= 0, got -1"),
    ('{"format": "o3dface.correspondences", "version": 1, "points": [{"name": "a", "region": "top", "source_vertex": 1},'
     ' {"name": "a", "region": "top", "source_vertex": 2}]}', "duplicate point names: a"),
    ('{"format": "o3dface.correspondences", "version": 1, "points": [{"name": "a", "region": "top", "source_vertex": 1, "target_vertex": 5},'
     ' {"name": "b", "region": "top", "source_vertex": 2, "target_vertex": 5}]}', "two points share one target vertex"),
    ('{"format": "o3dface.correspondences", "version": 1, "target_mesh": {"vertices": 4, "triangles": 2, "topology": "x"},'
     ' "points": [{"name": "a", "region": "top", "source_vertex": 1, "target_vertex": 9}]}',
     r"a target vertex index \(9\) is out of range for its mesh of 4 vertices"),
])
def test_malformed_files_get_one_exact_message(tmp_path, text, message):
    p = tmp_path / "bad.json"
    p.write_text(text)
    with pytest.raises(corr.CorrespondenceError, match=message):
        corr.load_correspondences(p)


def test_missing_file(tmp_path):
    with pytest.raises(corr.CorrespondenceError, match="no such file"):
        corr.load_correspondences(tmp_path / "nope.json")


def test_suggest_recovers_a_known_similarity(target):
    # source = the target rotated, scaled and moved: suggest must find the identity matching
    V, F = target
    a = 0.4
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    Vs = 0.1 * V @ R.T + [5, -3, 2]
    rng = np.random.default_rng(3)
    truth = rng.choice(len(V), 38, replace=False)
    c = corr.new_correspondences()
    c = replace(c, source_vertices=truth.copy())
    for i in (0, 1, 8, 9, 22, 23):               # two picks in each region
        c = c.with_target(i, truth[i])
    out = corr.suggest(c, source=(Vs, F), target=(V, F))
    assert out.complete
    assert np.array_equal(out.target_vertices, truth)


@pytest.mark.parametrize("picks, message", [
    (["chin_bottom", "inner_upper_lip", "mouth_corner_l", "mouth_corner_r", "chin_l"],
     r"pick at least one point in the top \(eyes, brows\) and middle \(nose, cheeks\) regions too \(picked: 5 in bottom\)"),
    (["eye_outer_l", "eye_outer_r", "nose_tip", "cheek_l"],
     r"pick at least one point in the bottom \(mouth, chin\) region too \(picked: 2 in top, 2 in middle\)"),
])
def test_suggest_from_one_part_of_the_face_names_the_regions_that_need_a_pick(target, picks, message):
    from o3dface.tracking import canonical_mesh

    c = corr.new_correspondences()
    for k, name in enumerate(picks):
        c = c.with_target(name, 100 + 37 * k)
    with pytest.raises(corr.CorrespondenceError, match="^auto-suggest needs picks spread over the face: " + message + "$"):
        corr.suggest(c, source=canonical_mesh(), target=target)


def test_suggest_accepts_top_and_bottom_picks_and_interpolates_the_middle(target):
    from o3dface.correspondence.suggest import regions_needing_a_pick

    c = corr.new_correspondences()
    for k, name in enumerate(["eye_outer_l", "eye_outer_r", "mouth_corner_l", "mouth_corner_r"]):
        c = c.with_target(name, 100 + 37 * k)
    assert regions_needing_a_pick(c) == []
    assert regions_needing_a_pick(c.with_target("eye_outer_l", -1).with_target("eye_outer_r", -1)) == ["top", "middle"]


def test_suggest_needs_four_pairs(target):
    c = corr.new_correspondences().with_target(0, 1).with_target(1, 2)
    with pytest.raises(corr.CorrespondenceError, match="at least 4 picked pairs, have 2"):
        corr.suggest(c, source=target, target=target)


@pytest.mark.parametrize("name", ["target-a", "target-b"])
def test_sample_correspondences_are_complete_and_plausible(name):
    from importlib import resources

    t = load_target(name)
    path = resources.files("o3dface").joinpath(f"data/sample-correspondences-{name}.json")
    c = corr.load_correspondences(path, target=(t.V, t.F))
    assert c.complete and len(set(c.target_vertices.tolist())) == 38
    P = t.V[c.target_vertices]
    # performer's left is +x: every *_l point lies left of its *_r twin, at the same height
    for i, n in enumerate(c.names):
        if n.endswith("_l"):
            j = c.index(n[:-2] + "_r")
            assert P[i, 0] > P[j, 0] + 5 and abs(P[i, 1] - P[j, 1]) < 8, n
    # vertical order: brows above eyes above nose tip above mouth above chin
    y = {n: P[c.index(n), 1] for n in ("brow_top_l", "upper_eyelid_l", "nose_tip", "outer_upper_lip", "chin_bottom")}
    assert list(y.values()) == sorted(y.values(), reverse=True)
    # each control sits in its own region of the target's region labels, but for a few near borders
    labels = {"top": 0, "middle": 1, "bottom": 2}
    agree = np.mean([t.regions[v] == labels[r] for v, r in zip(c.target_vertices, c.regions)])
    assert agree >= 0.85


def test_same_mesh_resaved_as_obj_is_accepted(tmp_path, target):
    from o3dface.mesh import load_mesh, save_mesh

    p = corr.save_correspondences(tmp_path / "c.json", corr.new_correspondences(target=target).with_target(0, 5),
                                  target=target)
    resaved = load_mesh(save_mesh(tmp_path / "t.obj", *target))   # text round trip: rounded positions
    assert corr.load_correspondences(p, target=resaved).target_vertices[0] == 5


# ------------------------------------------------------------------------- the dense list

def _schema():
    from pathlib import Path

    return json.loads((Path(__file__).parents[2] / "data_schema" / "correspondences.schema.json").read_text())


def test_dense_list_round_trips_and_matches_the_schema(tmp_path, target):
    import jsonschema

    c = corr.new_correspondences(target=target).with_target(0, 5)
    c = replace(c, dense=((152, 5), (1, 40), (2, 41)))
    from o3dface.tracking import canonical_mesh

    p = corr.save_correspondences(tmp_path / "c.json", c, source=canonical_mesh(), target=target)
    doc = json.loads(p.read_text())
    jsonschema.validate(doc, _schema())
    assert doc["dense"][1] == {"source_vertex": 1, "target_vertex": 40}
    back = corr.load_correspondences(p, target=target)
    assert back.dense == ((152, 5), (1, 40), (2, 41))


@pytest.mark.parametrize("name", ["target-a", "target-b"])
def test_old_files_without_dense_still_validate_and_load(name):
    import jsonschema

    from o3dface.sample import correspondences_path

    doc = json.loads(correspondences_path(name).read_text())
    assert "dense" not in doc
    jsonschema.validate(doc, _schema())
    c = corr.load_correspondences(correspondences_path(name))
    assert c.dense is None and c.complete
    assert "dense" not in corr.to_dict(c)


@pytest.mark.parametrize("dense, message", [
    ({"a": 1}, "'dense' must be a list"),
    ([{"source_vertex": 1}], "dense pair 0 must be an object with 'source_vertex' and 'target_vertex'"),
    ([{"source_vertex": 1, "target_vertex": -3}], "dense pair 0: 'target_vertex' must be a vertex index >= 0, got -3"),
    ([{"source_vertex": 1, "target_vertex": 4}, {"source_vertex": 1, "target_vertex": 5}], "two dense pairs share one source vertex"),
    ([{"source_vertex": 1, "target_vertex": 4}, {"source_vertex": 2, "target_vertex": 4}], "two dense pairs share one target vertex"),
    ([{"source_vertex": 1, "target_vertex": 99999}], r"a dense target vertex index \(99999\) is out of range for its mesh of 2994 vertices"),
])
def test_malformed_dense_lists_get_one_exact_message(tmp_path, target, dense, message):
    doc = corr.to_dict(corr.new_correspondences(target=target), target=target)
    doc["dense"] = dense
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(corr.CorrespondenceError, match=f"{p}: {message}"):
        corr.load_correspondences(p)
