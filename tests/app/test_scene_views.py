"""CPU Gouraud shading for the scene views: lit as documented, two-sided, any mesh."""

import numpy as np

from o3dface.app.scene_views import shade
from o3dface.app.views import OrbitCamera
from o3dface.mesh import vertex_normals
from o3dface.sample import load_target


def _reference(V, F, cam, color):
    """The documented model in float64: area-weighted normals turned to the camera, a key light
    and a fill fixed to the camera."""
    N = vertex_normals(V, F)
    N = np.where((np.einsum("ij,ij->i", N, cam.eye() - V) < 0)[:, None], -N, N)
    R = cam.extrinsic()[:3, :3]
    key, fill = R.T @ np.array([-0.35, -0.55, -0.75]), R.T @ np.array([0.5, 0.1, -0.85])
    key, fill = key / np.linalg.norm(key), fill / np.linalg.norm(fill)
    s = 0.22 + 0.68 * np.clip(N @ key, 0, 1) + 0.18 * np.clip(N @ fill, 0, 1)
    return np.clip(np.outer(s, color), 0, 1)


def test_shading_matches_the_lighting_model_on_a_real_face():
    t = load_target("target-a")
    cam = OrbitCamera.framing(t.V, 1.2, axes=None)
    C = shade(t.V, t.F, cam, (0.8, 0.7, 0.6))
    assert C.dtype == np.float32 and C.shape == t.V.shape
    np.testing.assert_allclose(C, _reference(t.V, t.F, cam, (0.8, 0.7, 0.6)), atol=1e-4)
    V2 = t.V + 5.0 * np.sin(t.V[:, [1, 2, 0]] / 20.0)           # a new pose, same triangles
    np.testing.assert_allclose(shade(V2, t.F, cam, (1, 1, 1)), _reference(V2, t.F, cam, (1, 1, 1)), atol=1e-4)


def test_shading_is_two_sided_and_new_triangles_are_not_confused_with_old():
    t = load_target("target-b")
    cam = OrbitCamera.framing(t.V, 1.0)
    a = shade(t.V, t.F, cam, (1, 1, 1))
    flipped = np.ascontiguousarray(t.F[:, ::-1])
    np.testing.assert_allclose(shade(t.V, flipped, cam, (1, 1, 1)), a, atol=1e-5)
    half = np.ascontiguousarray(t.F[: len(t.F) // 2])                 # fewer triangles: other normals
    np.testing.assert_allclose(shade(t.V, half, cam, (1, 1, 1)), _reference(t.V, half, cam, (1, 1, 1)), atol=1e-4)
