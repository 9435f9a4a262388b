import numpy as np
import pytest

from o3dface.mesh.graph import farthest_points
from o3dface.sample import load_target


def grid_mesh(nx=16, ny=20, size=200.0):
    """An open, curved face-sized patch in mm: (V (n,3) float64, F (m,3) int64)."""
    x, y = np.meshgrid(np.linspace(-size / 2, size / 2, nx), np.linspace(-size * 0.6, size * 0.6, ny))
    z = 40.0 * np.exp(-(x ** 2 + y ** 2) / (2 * 60.0 ** 2)) + 0.002 * x * y
    V = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    F = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return V, F.astype(np.int64)


@pytest.fixture(scope="session")
def grid():
    V, F = grid_mesh()
    return V, F, farthest_points(V, 12)


@pytest.fixture(scope="session")
def face():
    """target-a and its 38 shipped sample control vertices."""
    from importlib import resources

    from o3dface.correspondence import load_correspondences

    t = load_target("target-a")
    path = resources.files("o3dface").joinpath("data/sample-correspondences-target-a.json")
    return t, load_correspondences(path).target_vertices
