"""MeshLab .pp / .pptpl: round trips, snapping imported coordinates, refusing other meshes."""

from importlib import resources

import numpy as np
import pytest

from o3dface import controls, correspondence as corr, sample
from o3dface.correspondence import pp as meshlab_pp
from o3dface.correspondence.pp import MeshlabPPError


@pytest.fixture(scope="module")
def target():
    t = sample.load_target("target-a")
    return t.V, t.F


@pytest.fixture(scope="module")
def sample_c(target):
    path = resources.files("o3dface").joinpath("data", "sample-correspondences-target-a.json")
    return corr.load_correspondences(path, target=target)


def test_pp_round_trip_keeps_names_positions_and_active(tmp_path):
    P = np.array([[1.5, -2.25, 3.0], [0.0, 1e-3, -7.125]])
    meshlab_pp.write_pp(tmp_path / "a.pp", ["nose_tip", "chin <&> 'x'"], P, active=[True, False],
                        mesh_name="face.obj")
    names, Q, active = meshlab_pp.read_pp(tmp_path / "a.pp")
    assert names == ["nose_tip", "chin <&> 'x'"]
    np.testing.assert_allclose(Q, P, atol=1e-6)
    assert active.tolist() == [True, False]
    text = (tmp_path / "a.pp").read_text()
    assert text.startswith("<!DOCTYPE PickedPoints>") and 'DataFileName name="face.obj"' in text


def test_pptpl_round_trip_of_the_38_names(tmp_path):
    meshlab_pp.write_pptpl(tmp_path / "t.pptpl", controls.names())
    assert meshlab_pp.read_pptpl(tmp_path / "t.pptpl") == controls.names()
    assert (tmp_path / "t.pptpl").read_text().startswith("<!DOCTYPE PickPointTemplate>")


def test_reads_a_file_written_by_meshlab():
    text = """<!DOCTYPE PickedPoints>
<PickedPoints>
 <DocumentData>
  <DateTime time="10:11:12" date="2024-01-02"/>
  <User name="someone"/>
  <DataFileName name="head.ply"/>
  <templateName name=""/>
 </DocumentData>
 <point x="-1.5" y="2" z="3e1" active="1" name="1"/>
 <point x="4" y="5" z="6" active="0" name="2"/>
</PickedPoints>
"""
    import tempfile, pathlib
    with tempfile.TemporaryDirectory() as d:
        p = pathlib.Path(d) / "m.pp"
        p.write_text(text)
        names, P, active = meshlab_pp.read_pp(p)
    assert names == ["1", "2"]
    np.testing.assert_array_equal(P, [[-1.5, 2, 30], [4, 5, 6]])
    assert active.tolist() == [True, False]


@pytest.mark.parametrize("body, message", [
    ("not xml at all <", "not valid XML"),
    ("<PickPointTemplate/>", "not a MeshLab PickedPoints file (root element is <PickPointTemplate>)"),
    ('<PickedPoints><point x="1" y="2" name="a"/></PickedPoints>', "point 0 has no 'z' attribute"),
    ('<PickedPoints><point x="1" y="b" z="2" name="a"/></PickedPoints>', "point 0 has a coordinate that is not a number"),
    ('<PickedPoints><point x="1" y="nan" z="2" name="a"/></PickedPoints>', "point 0 has a coordinate that is not finite"),
    ('<PickedPoints><point x="1" y="1" z="2" name="a"/><point x="1" y="1" z="2" name="a"/></PickedPoints>',
     "duplicate point names: a"),
])
def test_malformed_pp_gives_one_clear_error(tmp_path, body, message):
    p = tmp_path / "bad.pp"
    p.write_text(body)
    with pytest.raises(MeshlabPPError) as e:
        meshlab_pp.read_pp(p)
    assert str(e.value).startswith(f"{p}: {message}")


def test_missing_file(tmp_path):
    with pytest.raises(MeshlabPPError, match="no such file"):
        meshlab_pp.read_pp(tmp_path / "nope.pp")


def test_export_then_import_restores_vertex_ids(tmp_path, target, sample_c):
    meshlab_pp.export_pp(tmp_path / "t.pp", sample_c, target)
    empty = corr.new_correspondences(target=target)
    back = meshlab_pp.import_pp(tmp_path / "t.pp", empty, target)
    np.testing.assert_array_equal(back.target_vertices, sample_c.target_vertices)
    assert empty.n_picked == 0                      # input not mutated


def test_import_snaps_noisy_coordinates_to_the_nearest_vertex_of_the_hit_triangle(tmp_path, target, sample_c):
    V, F = target
    rng = np.random.default_rng(3)
    ids = sample_c.target_vertices[:5]
    # move each point a little along the surface normal direction and sideways (< 0.2 mm)
    P = V[ids] + rng.normal(scale=0.05, size=(5, 3))
    meshlab_pp.write_pp(tmp_path / "n.pp", list(sample_c.names[:5]), P)
    back = meshlab_pp.import_pp(tmp_path / "n.pp", corr.new_correspondences(target=target), target)
    np.testing.assert_array_equal(back.target_vertices[:5], ids)
    assert back.n_picked == 5


def test_import_refuses_a_file_made_for_another_mesh(tmp_path, target, sample_c):
    other = sample.load_target("target-b")
    meshlab_pp.export_pp(tmp_path / "b.pp", sample_c, target)      # target-a's points ...
    Vb = other.V + np.array([0.0, 0.0, 40.0])                        # ... onto a moved target-b
    with pytest.raises(MeshlabPPError, match=r"points lie more than .* from this target mesh \(3324 vertices\): made for another mesh\?"):
        meshlab_pp.import_pp(tmp_path / "b.pp", corr.new_correspondences(target=(Vb, other.F)), (Vb, other.F))


def test_import_refuses_unknown_names(tmp_path, target):
    meshlab_pp.write_pp(tmp_path / "u.pp", ["1", "2"], target[0][:2])
    with pytest.raises(MeshlabPPError, match=r"2 point name\(s\) are not control points: 1, 2"):
        meshlab_pp.import_pp(tmp_path / "u.pp", corr.new_correspondences(target=target), target)
