import numpy as np
import pytest

from o3dface.deform import DeformError, make_deformer
from o3dface.deform.units import guess_unit, resolve_unit


@pytest.mark.parametrize("scale, unit", [(1.0, 1.0), (0.1, 10.0), (0.001, 1000.0)])
def test_guess_unit_for_a_face_in_mm_cm_m(face, scale, unit):
    t, _ = face
    assert guess_unit(t.V * scale) == unit


@pytest.mark.parametrize("size, unit", [(63.3, 1.0), (63.1, 10.0), (2.01, 10.0), (1.99, 1000.0), (350.0, 1.0)])
def test_guess_unit_thresholds(size, unit):
    V = np.array([[0, 0, 0], [size, 0, 0], [0, size / 2, 0.0]])
    assert guess_unit(V) == unit


def test_resolve_unit_names_and_numbers():
    V = np.eye(3)
    assert resolve_unit("rbf", V, "cm") == 10.0
    assert resolve_unit("rbf", V, 25.4) == 25.4


def test_flat_point_mesh_needs_a_unit():
    with pytest.raises(DeformError) as e:
        guess_unit(np.zeros((4, 3)))
    assert str(e.value) == "cannot guess the mesh unit: the mesh has no extent; pass unit="


def test_wrong_unit_changes_the_rbf(face):
    """The issue's observation: sigma=64 read as metres is a different, more global field."""
    t, c = face
    D = (t.expression("surprise") - t.V)[c]
    right = make_deformer("rbf", t.V / 1000, t.F, c)
    wrong = make_deformer("rbf", t.V / 1000, t.F, c, unit=1.0)
    assert wrong.info["cond"] > 100 * right.info["cond"]
    diff = np.abs(wrong(D / 1000) - right(D / 1000)).max() * 1000
    assert diff > 1.0  # mm
