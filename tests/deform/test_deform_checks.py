"""Bad arguments get one exact message (o3dface/deform/_checks.py and the constructors)."""

import numpy as np
import pytest

from o3dface.deform import DEFORMERS, DeformError, make_deformer
from o3dface.mesh import MeshError


@pytest.fixture(scope="module")
def mesh(grid):
    return grid


def _msg(exc_info):
    return str(exc_info.value)


@pytest.mark.parametrize("name", list(DEFORMERS))
@pytest.mark.parametrize("controls, message", [
    ([0, 1, 2], "need at least 4 controls, got 3"),
    ([0, 1, 2, 320], "control vertex id 320 out of range [0, 320)"),
    ([0, 1, 2, -1], "control vertex id -1 out of range [0, 320)"),
    ([0, 5, 5, 7], "control vertex 5 given more than once"),
    ([[0, 1], [2, 3]], "controls must be a 1-D array of vertex ids, got shape (2, 2)"),
    ([0.5, 1, 2, 3], "controls must be integer vertex ids"),
])
def test_bad_controls(name, mesh, controls, message):
    V, F, _ = mesh
    with pytest.raises(DeformError) as e:
        make_deformer(name, V, F, controls)
    assert _msg(e) == message


@pytest.mark.parametrize("name", list(DEFORMERS))
def test_bad_displacements(name, mesh):
    V, F, c = mesh
    d = make_deformer(name, V, F, c)
    with pytest.raises(DeformError) as e:
        d(np.zeros((len(c), 2)))
    assert _msg(e) == f"displacements must have shape ({len(c)}, 3), got ({len(c)}, 2)"
    with pytest.raises(DeformError) as e:
        d(np.zeros((len(c) + 1, 3)))
    assert _msg(e) == f"displacements must have shape ({len(c)}, 3), got ({len(c) + 1}, 3)"
    D = np.zeros((len(c), 3))
    D[2, 1] = np.nan
    with pytest.raises(DeformError) as e:
        d(D)
    assert _msg(e) == "displacements contain NaN or infinite values"


@pytest.mark.parametrize("name", list(DEFORMERS))
def test_nan_and_misshapen_meshes(name, mesh):
    V, F, c = mesh
    Vn = V.copy()
    Vn[7] = np.nan
    with pytest.raises(MeshError) as e:
        make_deformer(name, Vn, F, c)
    assert _msg(e) == f"{name}: 1 vertices have NaN or infinite coordinates"
    with pytest.raises(MeshError) as e:
        make_deformer(name, V[:, :2], F, c)
    assert _msg(e) == f"{name}: vertices must have shape (n, 3), got ({len(V)}, 2)"
    with pytest.raises(MeshError) as e:
        make_deformer(name, V, F[:, :2], c)
    assert _msg(e) == f"{name}: triangles must have shape (m, 3), got ({len(F)}, 2)"


@pytest.mark.parametrize("name, option, message", [
    ("rbf", {"kernal": "exp"},
     "rbf: unknown option 'kernal'; known: kernel, sigma, affine, unit, falloff, mouth, control_names"),
    ("rbf", {"kernel": "cubic"},
     "rbf: kernel must be one of 'exp', 'gaussian', 'thin-plate', 'multiquadric', got 'cubic'"),
    ("rbf", {"sigma": -1}, "rbf: sigma must be a positive number, got -1"),
    ("rbf", {"sigma": "wide"}, "rbf: sigma must be a positive number, got 'wide'"),
    ("rbf", {"affine": "yes"}, "rbf: affine must be True or False, got 'yes'"),
    ("rbf", {"kernel": "thin-plate", "affine": False},
     "rbf: kernel 'thin-plate' needs affine=True (it is only conditionally positive definite: without the "
     "affine term the interpolant is ill-posed)"),
    ("rbf", {"kernel": "multiquadric", "affine": False},
     "rbf: kernel 'multiquadric' needs affine=True (it is only conditionally positive definite: without the "
     "affine term the interpolant is ill-posed)"),
    ("rbf", {"affine": True, "falloff": "none"},
     "rbf: affine=True needs a fall-off: with falloff='none' the affine term carries the forehead, scalp and "
     "neck along with the face (worse than the nearest-control baseline, measured); use falloff='auto'"),
    ("rbf", {"falloff": 0}, "rbf: falloff must be 'auto', 'none' or a positive number (fade end in units of "
                            "the controls' spread), got 0"),
    ("rbf", {"falloff": "far"}, "rbf: falloff must be 'auto', 'none' or a positive number (fade end in units "
                                "of the controls' spread), got 'far'"),
    ("rbf", {"mouth": "cut"}, "rbf: mouth must be 'auto', 'none' or {name: vertex id} for inner_lip_corner_l, "
                              "inner_lip_corner_r, inner_upper_lip, inner_lower_lip, got 'cut'"),
    ("laplacian", {"falloff": "none"},
     "laplacian: falloff='none' with no anchors holds nothing but the controls, so the whole mesh follows them "
     "with no fall-off (worse than the nearest-control baseline on whole heads, measured); use falloff='auto' "
     "or give anchors"),
    ("rbf", {"unit": "inch"}, "rbf: unit must be mm per mesh unit or one of 'mm', 'cm', 'm', got 'inch'"),
    ("rbf", {"unit": 0}, "rbf: unit must be a positive number, got 0"),
    ("rbf-regions", {"blend": "soft"}, "rbf-regions: blend must be one of 'smooth', 'none', got 'soft'"),
    ("rbf-regions", {"overlap": 0}, "rbf-regions: overlap must be a positive number, got 0"),
    ("laplacian", {"weights": "mvc"},
     "laplacian: weights must be one of 'convex', 'uniform', 'cotan', got 'mvc'"),
    ("laplacian", {"w": 0}, "laplacian: w must be a positive number, got 0"),
    ("laplacian", {"hard": 1}, "laplacian: hard must be True or False, got 1"),
    ("laplacian", {"sigma": 3}, "laplacian: unknown option 'sigma'; known: weights, anchors, falloff, mouth, "
                                "control_names, w, hard, unit, slivers"),
    ("laplacian", {"slivers": "fix"}, "laplacian: slivers must be one of 'free', 'hold', got 'fix'"),
])
def test_bad_options(mesh, name, option, message):
    V, F, c = mesh
    with pytest.raises(DeformError) as e:
        make_deformer(name, V, F, c, **option)
    assert _msg(e) == message


def test_errors_are_value_errors():
    assert issubclass(DeformError, ValueError) and issubclass(MeshError, ValueError)
