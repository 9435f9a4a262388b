import numpy as np
import pytest

from o3dface.arkit.basis import arkit_matrix, fit_basis, ict_to_arkit, load_basis
from o3dface.arkit.names import ARKIT_NAMES, mirror_pairs
from o3dface.arkit.solve import EYE_LOOK, ArkitSolver, head_angles
from o3dface.arkit.take import EXACT


def _performer(seed=0):
    """A performer's neutral: the basis's own, turned 10 degrees, scaled and moved."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_euler("xyz", [10, -5, 3], degrees=True).as_matrix()
    return 1.1 * load_basis().neutral @ R.T + np.array([3.0, -2.0, 40.0]), R


def test_the_basis_is_ictfacekits_with_arkit_names():
    B = load_basis()
    assert B.neutral.shape == (468, 3) and B.deltas.shape == (53, 468, 3)
    M = arkit_matrix(B.ict_names)
    assert M.shape == (52, 53) and M.sum() == 53 and M[ARKIT_NAMES.index("tongueOut")].sum() == 0
    assert M[ARKIT_NAMES.index("browInnerUp")].sum() == 2 and M[ARKIT_NAMES.index("cheekPuff")].sum() == 2
    w = np.zeros(53)
    w[list(B.ict_names).index("browInnerUp_L")] = w[list(B.ict_names).index("browInnerUp_R")] = 0.6
    assert ict_to_arkit(w, B.ict_names)[ARKIT_NAMES.index("browInnerUp")] == pytest.approx(0.6)
    # eyeBlink_L moves the face's own left (+x) eyelid
    D = B.deltas[list(B.ict_names).index("eyeBlink_L")]
    moved = np.linalg.norm(D, axis=1) > 1.0
    assert (B.neutral[moved, 0] > B.neutral[:, 0].mean()).all()


def test_fit_follows_the_performers_pose_and_scale():
    N, R = _performer()
    fb = fit_basis(N)
    assert fb.scale == pytest.approx(1.1, abs=1e-6) and fb.rms_mm < 1e-6
    B = load_basis()
    jaw = ARKIT_NAMES.index("jawOpen")
    assert np.allclose(fb.deltas[jaw], 1.1 * B.deltas[list(B.ict_names).index("jawOpen")] @ R.T)
    with pytest.raises(ValueError, match=r"finite \(468, 3\) landmarks"):
        fit_basis(np.zeros((10, 3)))


def test_exact_landmarks_give_back_the_weights():
    rng = np.random.default_rng(3)
    N, _ = _performer()
    s = ArkitSolver(N, **EXACT)
    fb = s.basis
    for _ in range(5):
        w = rng.uniform(0, 1, 52) * (rng.uniform(size=52) < 0.3)
        w[ARKIT_NAMES.index("tongueOut")] = 0
        got = s.solve(N + fb.displacements(w))
        assert np.abs(got - w).max() < 0.02


def test_bounds_mirror_and_what_is_not_solved():
    rng = np.random.default_rng(4)
    N, _ = _performer()
    s = ArkitSolver(N, filter=False)
    fb = s.basis
    w = np.zeros(52)
    w[ARKIT_NAMES.index("jawOpen")] = 1.0
    got = s.solve(N + 2.0 * fb.displacements(w))                 # twice the full shape: clamped to 1
    assert got.max() <= 1.0 and got[ARKIT_NAMES.index("jawOpen")] == pytest.approx(1.0)
    assert set(s.unsolved) == set(EYE_LOOK) | {"tongueOut"}
    assert all(got[ARKIT_NAMES.index(n)] == 0 for n in s.unsolved)
    # a symmetric smile plus landmark noise: the mirror prior keeps the halves closer
    w = np.zeros(52)
    w[[ARKIT_NAMES.index("mouthSmileLeft"), ARKIT_NAMES.index("mouthSmileRight")]] = 0.7
    H = [N + fb.displacements(w) + rng.normal(0, 0.6, (468, 3)) for _ in range(8)]
    pairs = mirror_pairs()
    gap = {m: np.mean([np.abs(np.diff(ArkitSolver(N, mirror=m, ridge=0.5, filter=False).solve(h)[np.array(pairs)],
                                      axis=1)).mean() for h in H]) for m in (0.0, 20.0)}
    assert gap[20.0] < 0.5 * gap[0.0]
    with pytest.raises(ValueError, match=r"head must be \(468, 3\)"):
        s.solve(np.zeros((38, 3)))


def test_the_filter_smooths_per_region():
    rng = np.random.default_rng(5)
    N, _ = _performer()
    raw, flt = ArkitSolver(N, filter=False), ArkitSolver(N)
    w = np.zeros(52)
    w[ARKIT_NAMES.index("jawOpen")] = 0.5
    H = [N + raw.basis.displacements(w) + rng.normal(0, 0.5, (468, 3)) for _ in range(30)]
    a = np.array([raw(h, k / 30) for k, h in enumerate(H)])[10:, ARKIT_NAMES.index("jawOpen")]
    b = np.array([flt(h, k / 30) for k, h in enumerate(H)])[10:, ARKIT_NAMES.index("jawOpen")]
    assert b.std() < 0.7 * a.std()
    assert abs(b.mean() - 0.5) < 0.1


def test_head_angles():
    from scipy.spatial.transform import Rotation

    front = np.eye(4)
    front[:3, :3] = np.diag([1.0, -1.0, -1.0])
    assert np.allclose(head_angles(front), 0, atol=1e-12)
    P = front.copy()
    P[:3, :3] = front[:3, :3] @ Rotation.from_euler("YXZ", [0.3, 0.0, 0.0]).as_matrix()
    assert head_angles(P) == pytest.approx((0.3, 0.0, 0.0), abs=1e-9)
    assert np.isnan(head_angles(np.full((4, 4), np.nan))).all()


def test_sliding_along_the_surface_counts_less():
    from o3dface.mesh import vertex_normals
    from o3dface.tracking import canonical_mesh

    rng = np.random.default_rng(6)
    N, _ = _performer()
    n = vertex_normals(N, canonical_mesh()[1])
    fb = fit_basis(N)
    err = {}
    for tangent in (1.0, 0.1):
        s = ArkitSolver(N, tangent=tangent, mirror=0.0, ridge=0.05, filter=False)
        e = []
        for _ in range(6):
            w = rng.uniform(0, 0.8, 52) * (rng.uniform(size=52) < 0.3)
            w[[ARKIT_NAMES.index(x) for x in s.unsolved]] = 0
            slide = rng.normal(0, 3.0, (468, 3))
            slide -= np.einsum("li,li->l", slide, n)[:, None] * n          # along the surface only
            e.append(np.abs(s.solve(N + fb.displacements(w) + slide) - w).mean())
        err[tangent] = np.mean(e)
    assert err[0.1] < 0.6 * err[1.0]
    with pytest.raises(ValueError, match="tangent must be >= 0"):
        ArkitSolver(N, tangent=-1)
