import numpy as np
import pytest

from o3dface.deform import DeformError, make_deformer
from o3dface.deform.rbf import kernel_values, rbf_response


def test_kernels_against_their_formulas():
    r = np.array([0.0, 32.0, 64.0, 128.0])
    np.testing.assert_allclose(kernel_values(r, "exp", 64), np.exp(-r / 64))
    np.testing.assert_allclose(kernel_values(r, "gaussian", 64), [1, np.exp(-0.25), np.exp(-1), np.exp(-4)])
    np.testing.assert_allclose(kernel_values(r, "thin-plate", 64), [0, 0.25 * np.log(0.5), 0, 4 * np.log(2)])
    np.testing.assert_allclose(kernel_values(r, "multiquadric", 64), np.sqrt(1 + (r / 64) ** 2))
    for kernel in ("exp", "gaussian", "thin-plate", "multiquadric"):  # a single distance too
        assert kernel_values(32.0, kernel, 64) == kernel_values(r, kernel, 64)[1]
    assert kernel_values(0.0, "thin-plate", 64) == 0.0


def test_response_is_the_papers_interpolant():
    """Eqs. (1)-(3) solved directly: Phi p = d, then u(x) = sum_k p_k phi(|x - x_k|)."""
    rng = np.random.default_rng(0)
    C = rng.uniform(-100, 100, (6, 3))
    X = rng.uniform(-100, 100, (50, 3))
    d = rng.normal(0, 5, (6, 3))
    R, _ = rbf_response(X, C, "exp", 64.0)
    Phi = np.exp(-np.linalg.norm(C[:, None] - C[None], axis=2) / 64)
    p = np.linalg.solve(Phi, d)
    u = np.exp(-np.linalg.norm(X[:, None] - C[None], axis=2) / 64) @ p
    np.testing.assert_allclose(R @ d, u, atol=1e-9)


def test_affine_term_reproduces_an_affine_motion(face):
    t, c = face
    A = np.array([[0.02, 0.01, 0.0], [0.0, -0.03, 0.01], [0.01, 0.0, 0.02]])
    D = t.V[c] @ A.T + [1.0, 2.0, -1.0]
    d = make_deformer("rbf", t.V, t.F, c, affine=True)
    # exactly where the fall-off leaves the field whole (near the controls), faded beyond
    from o3dface.deform.falloff import INNER, falloff_distances

    dist, d1 = falloff_distances(t.V, t.F, c, 1.0)
    inner, far = dist <= INNER * d1, dist > d1
    assert inner.sum() > 300 and far.sum() > 50
    np.testing.assert_allclose(d(D)[inner], (t.V + t.V @ A.T + [1.0, 2.0, -1.0])[inner], atol=1e-3)
    assert np.array_equal(d(D)[far], t.V[far])


def test_sigma_controls_how_far_motion_reaches(face):
    t, c = face
    D = np.zeros((len(c), 3))
    D[0] = [0, 0, 10.0]
    far = np.linalg.norm(t.V - t.V[c[0]], axis=1) > 60
    # the kernel alone (falloff='none'): the default's affine correction spreads a lone control's
    # least-squares affine share over the controls' region whatever the sigma
    near = make_deformer("rbf", t.V, t.F, c, sigma=16, falloff="none")(D)
    wide = make_deformer("rbf", t.V, t.F, c, sigma=128, falloff="none")(D)
    assert np.abs(near - t.V)[far].mean() < np.abs(wide - t.V)[far].mean()


def test_coincident_controls_are_refused(grid):
    V, F, c = grid
    V2 = np.vstack([V, V[c[3]]])  # an isolated duplicate of a control vertex
    with pytest.raises(DeformError) as e:
        make_deformer("rbf", V2, F, np.r_[c, len(V)])
    assert str(e.value) == f"rbf: controls 3 and {len(c)} are at the same position"


def test_coplanar_controls_with_affine_are_refused(grid):
    V, F, _ = grid
    Vf = V.copy()
    Vf[:, 2] = 0.0
    with pytest.raises(DeformError) as e:
        make_deformer("rbf", Vf, F, [0, 5, 40, 200, 300], affine=True)
    assert str(e.value) == "rbf: affine=True needs 4 controls that are not on one plane"


def test_degenerate_triangles_and_isolated_vertices_do_not_matter(grid):
    V, F, c = grid
    Vd = np.vstack([V, [[500.0, 0, 0]]])       # an isolated vertex
    Fd = np.vstack([F, [[0, 0, 1], [2, 3, 4]]])  # zero-length edge, sliver
    D = np.random.default_rng(1).normal(0, 3, (len(c), 3))
    a = make_deformer("rbf", V, F, c)(D)
    b = make_deformer("rbf", Vd, Fd, c, unit=1.0)(D)
    assert np.isfinite(b).all()
    np.testing.assert_allclose(b[: len(V)], a)
