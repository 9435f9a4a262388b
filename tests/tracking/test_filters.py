import numpy as np
import pytest

from o3dface.tracking.filters import OneEuroFilter


def run(f, xs, fps=30.0):
    return np.array([f(x, i / fps) for i, x in enumerate(xs)])


def test_first_value_passes_and_constant_stays():
    f = OneEuroFilter()
    out = run(f, [np.full((4, 3), 5.0)] * 10)
    np.testing.assert_allclose(out, 5.0)


def test_jitter_on_a_still_signal_is_reduced():
    rng = np.random.default_rng(3)
    xs = 10.0 + rng.normal(0, 0.3, (300, 50))
    raw = xs[30:].std(0).mean()
    out = run(OneEuroFilter(min_cutoff=1.0, beta=0.5), xs)      # the tracker's default
    assert out[30:].std(0).mean() < 0.6 * raw
    assert abs(out[30:].mean() - 10.0) < 0.05
    still = run(OneEuroFilter(min_cutoff=1.0, beta=0.0), xs)    # no speed term: a 1 Hz low-pass
    assert still[30:].std(0).mean() < 0.3 * raw


def _lag_on_ramp(beta):
    xs = np.concatenate([np.zeros(30), np.linspace(0, 100, 30), np.full(30, 100.0)])  # mm, 30 fps
    out = run(OneEuroFilter(min_cutoff=1.0, beta=beta), xs)
    return (xs - out)[30:60].mean()  # how far behind the ramp the output stays, mm


def test_beta_trades_lag_for_smoothing():
    slow, fast = _lag_on_ramp(0.0), _lag_on_ramp(1.0)
    assert slow > 5.0          # a plain 1 Hz low-pass lags a 100 mm/s ramp by several mm
    assert fast < 0.3 * slow   # speed raises the cutoff: much less lag
    xs = np.concatenate([np.zeros(30), np.linspace(0, 100, 30), np.full(60, 100.0)])
    assert run(OneEuroFilter(beta=1.0), xs)[-1] == pytest.approx(100.0, abs=0.5)  # settles


def test_reset_and_bad_parameters():
    f = OneEuroFilter()
    f(np.zeros(3), 0.0)
    f.reset()
    np.testing.assert_allclose(f(np.ones(3), 1.0), 1.0)
    with pytest.raises(ValueError, match="One Euro filter needs min_cutoff > 0, d_cutoff > 0 and beta >= 0"):
        OneEuroFilter(min_cutoff=0)
