"""The initial view of a target: which way its face looks, and the markers' size."""

import numpy as np
import pytest

from o3dface.app.framing import face_axes, marker_radius
from o3dface.app.sources import source_mesh
from o3dface.app.views import OrbitCamera, project
from o3dface import sample

# y -> z, z -> -y: a Z-up bust facing -Y (as many real assets are)
Z_UP = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])


@pytest.fixture(scope="module", params=["target-a", "target-b", "source"])
def head(request):
    if request.param == "source":
        return source_mesh()
    t = sample.load_target(request.param)
    return t.V, t.F


def test_the_sample_heads_face_plus_z_with_y_up(head):
    V, F = head
    right, up, fwd = face_axes(V, F)
    assert np.allclose(right, [1, 0, 0]) and np.allclose(up, [0, 1, 0]) and np.allclose(fwd, [0, 0, 1])


@pytest.mark.parametrize("seed", [0, 1])
def test_a_turned_head_is_found_turned(head, seed):
    V, F = head
    rng = np.random.default_rng(seed)
    small = np.linalg.qr(np.eye(3) + 0.08 * rng.standard_normal((3, 3)))[0]   # a few degrees off the axes
    R = small @ Z_UP if np.linalg.det(small) > 0 else Z_UP
    right, up, fwd = face_axes((V - V.mean(0)) @ R.T + [100.0, -40.0, 7.0], F)
    assert np.dot(up, R @ [0, 1, 0]) > 0.97 and np.dot(fwd, R @ [0, 0, 1]) > 0.97
    assert np.allclose(np.cross(up, fwd), right)


def test_known_axes_win_and_are_made_orthonormal(head):
    V, F = head
    right, up, fwd = face_axes(V, F, forward=[0, -2.0, 0], up=[0.1, 0, 1.0])
    assert np.allclose(fwd, [0, -1, 0]) and abs(np.dot(up, fwd)) < 1e-12 and np.isclose(np.linalg.norm(up), 1)
    assert np.allclose(right, np.cross(up, fwd))
    with pytest.raises(ValueError, match="must not be zero"):
        face_axes(V, F, forward=[0, 0, 0], up=[0, 1, 0])


def test_the_camera_looks_at_the_face_with_its_up_on_top():
    t = sample.load_target("target-a")
    V = (t.V - t.V.mean(0)) @ Z_UP.T
    axes = face_axes(V, t.F)
    cam = OrbitCamera.framing(V, 0.8, axes=axes)
    w, h = 320, 400
    uv, z = project(cam.intrinsic(w, h), cam.extrinsic(), V)
    assert (z > 0).all() and uv.min() >= 0 and (uv[:, 0] < w).all() and (uv[:, 1] < h).all()
    nose = int(np.argmax(V @ axes[2]))             # the point furthest forward faces the camera
    assert z[nose] == pytest.approx(z.min(), abs=1.0)
    top = int(np.argmax(V @ axes[1]))
    chin = int(np.argmin(V @ axes[1]))
    assert uv[top, 1] < uv[chin, 1]                 # the top of the head is up on screen


def test_marker_size_follows_the_head_not_the_units():
    t = sample.load_target("target-a")
    r = marker_radius(t.V)
    assert 2.0 < r < 8.0                            # mm on a ~300 mm head
    assert marker_radius(t.V / 1000.0) == pytest.approx(r / 1000.0)
