"""The One Euro filter (Casiez, Roussel, Vogel, CHI 2012): an adaptive low-pass per value.

Its cutoff rises with speed: `min_cutoff` (Hz) sets the smoothing of still values (jitter),
`beta` how fast the cutoff grows with speed (lag on fast motion), `d_cutoff` (Hz) smooths the
speed estimate. Works on arrays of any shape, each element filtered on its own.
"""

from __future__ import annotations

import numpy as np

__all__ = ["OneEuroFilter"]


def _alpha(cutoff, dt):
    tau = 1.0 / (2 * np.pi * cutoff)
    return 1.0 / (1.0 + tau / dt)


class OneEuroFilter:
    """One Euro filter over arrays of a fixed shape; call with (x, timestamp in s).

    Thread role: one filter per stream, used by one thread.
    """

    def __init__(self, min_cutoff=1.0, beta=0.05, d_cutoff=1.0):
        if min_cutoff <= 0 or d_cutoff <= 0 or beta < 0:
            raise ValueError("One Euro filter needs min_cutoff > 0, d_cutoff > 0 and beta >= 0")
        self.min_cutoff, self.beta, self.d_cutoff = float(min_cutoff), float(beta), float(d_cutoff)
        self.reset()

    def reset(self):
        """Forget the past: the next value passes through unchanged."""
        self.x = self.dx = self.t = None

    def __call__(self, x, t):
        """Filtered copy of `x` (any shape, float64) at time `t` (s, increasing)."""
        x = np.asarray(x, np.float64)
        if self.x is None or self.x.shape != x.shape:
            self.x, self.dx, self.t = x.copy(), np.zeros_like(x), float(t)
            return x.copy()
        dt = float(t) - self.t
        if dt <= 0:
            dt = 1e-3  # repeated or out-of-order timestamps: treat as a very short step
        dx = (x - self.x) / dt
        a_d = _alpha(self.d_cutoff, dt)
        self.dx = self.dx + a_d * (dx - self.dx)
        cutoff = self.min_cutoff + self.beta * np.abs(self.dx)
        a = _alpha(cutoff, dt)
        self.x = self.x + a * (x - self.x)
        self.t = float(t)
        return self.x.copy()
