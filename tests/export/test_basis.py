import numpy as np
import pytest

from o3dface.export.gltf import choose_basis, pca_basis


def _chunks(X, size=7):
    return lambda: (X[a:a + size] for a in range(0, len(X), size))


def test_pca_is_exact_on_low_rank_offsets_and_reports_what_it_leaves():
    rng = np.random.default_rng(5)
    T, n, r = 40, 50, 6
    X = (rng.standard_normal((T, r)) @ rng.standard_normal((r, n * 3))).reshape(T, n, 3)
    targets, weights, err = pca_basis(_chunks(X), T, n, n_basis=10)
    assert targets.shape[0] == r and np.abs(weights).max() <= 1.0 + 1e-9
    assert np.abs(weights @ targets.reshape(len(targets), -1) - X.reshape(T, -1)).max() < 1e-4
    assert err["max"] < 1e-4
    targets, weights, err = pca_basis(_chunks(X), T, n, n_basis=2)   # too few: the error says so
    d = np.linalg.norm((X.reshape(T, -1) - weights @ targets.reshape(2, -1)).reshape(T, n, 3), axis=2)
    assert err["max"] == pytest.approx(d.max(), rel=1e-3) and err["mean"] == pytest.approx(d.mean(), rel=1e-3)
    assert err["max"] > 0.1


def test_auto_keeps_frames_for_short_takes_only():
    assert choose_basis("auto", 228) == "frames" and choose_basis("auto", 229) == "pca"    # two targets per component
    assert choose_basis("frames", 3000) == "frames"
    with pytest.raises(ValueError, match="unknown glTF basis 'x'; known: auto, frames, pca"):
        choose_basis("x", 10)
