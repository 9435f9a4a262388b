"""Per-channel profiles: gain, offset, clamp and smoothing per ARKit shape, and a neutral.

    p = load_profile("me.json")                 # data_schema/arkit_profile.schema.json
    p = Profile.calibrated(weights[:30])        # --calibrate-neutral 30: those frames read as 0
    W2 = p.apply(W, times)                      # (T, 52) -> (T, 52)

Per shape (any name style; unnamed shapes keep the defaults):
    w' = clamp(gain * (w - neutral) + offset, min, max), then a One Euro filter when
    `smoothing` (its min_cutoff, Hz; smaller = smoother) is given.
`neutral` is what the performer's resting face reads (their resting smile is not a smile);
--calibrate-neutral N sets it to the median of the take's first N frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .names import ARKIT_NAMES, normalise_name

__all__ = ["Profile", "ProfileError", "load_profile", "save_profile", "FORMAT"]

FORMAT = "o3dface.arkit-profile"
_KEYS = {"gain", "offset", "min", "max", "smoothing", "neutral"}


class ProfileError(ValueError):
    """A profile that cannot be used, with the reason."""


@dataclass
class Profile:
    """(52,) float64 arrays in ARKIT_NAMES order; smoothing NaN = no filter."""

    gain: np.ndarray = field(default_factory=lambda: np.ones(52))
    offset: np.ndarray = field(default_factory=lambda: np.zeros(52))
    lo: np.ndarray = field(default_factory=lambda: np.zeros(52))
    hi: np.ndarray = field(default_factory=lambda: np.ones(52))
    smoothing: np.ndarray = field(default_factory=lambda: np.full(52, np.nan))
    neutral: np.ndarray = field(default_factory=lambda: np.zeros(52))

    @classmethod
    def calibrated(cls, weights, base=None):
        """`base` (or a default profile) with its neutral the median of `weights` (N, 52)."""
        W = np.asarray(weights, np.float64)
        if W.ndim != 2 or W.shape[1] != 52 or not len(W):
            raise ProfileError(f"calibration needs (N >= 1, 52) weights, got {W.shape}")
        p = base or cls()
        return Profile(p.gain.copy(), p.offset.copy(), p.lo.copy(), p.hi.copy(), p.smoothing.copy(),
                       np.median(W, axis=0))

    def apply(self, weights, times=None):
        """(T, 52) weights through the profile; `times` (T,) s for the smoothing (else 60 fps)."""
        W = np.asarray(weights, np.float64)
        out = np.clip(self.gain * (W - self.neutral) + self.offset, self.lo, self.hi)
        smooth = np.flatnonzero(np.isfinite(self.smoothing))
        if len(smooth) and len(out) > 1:
            from ..tracking.filters import OneEuroFilter

            t = np.arange(len(out)) / 60.0 if times is None else np.asarray(times, np.float64)
            for i in smooth:
                f = OneEuroFilter(min_cutoff=float(self.smoothing[i]), beta=0.0)
                out[:, i] = [f(x, tt) for x, tt in zip(out[:, i], t)]
        return out

    def to_doc(self):
        ch = {}
        for i, n in enumerate(ARKIT_NAMES):
            c = {}
            for key, arr, default in (("gain", self.gain, 1.0), ("offset", self.offset, 0.0), ("min", self.lo, 0.0),
                                      ("max", self.hi, 1.0), ("neutral", self.neutral, 0.0)):
                if arr[i] != default:
                    c[key] = round(float(arr[i]), 6)
            if np.isfinite(self.smoothing[i]):
                c["smoothing"] = float(self.smoothing[i])
            if c:
                ch[n] = c
        return {"format": FORMAT, "version": 1, "channels": ch}


def _number(v, where):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise ProfileError(f"{where}: must be a finite number, got {v!r}")
    return float(v)


def profile_from_doc(doc, where="profile"):
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("version") != 1:
        raise ProfileError(f"{where}: not an ARKit profile (want format {FORMAT!r}, version 1)")
    ch = doc.get("channels", {})
    if not isinstance(ch, dict):
        raise ProfileError(f"{where}: 'channels' must be an object of shape name: settings")
    p = Profile()
    arrays = {"gain": p.gain, "offset": p.offset, "min": p.lo, "max": p.hi, "smoothing": p.smoothing,
              "neutral": p.neutral}
    for name, c in ch.items():
        a = normalise_name(name)
        if a is None:
            raise ProfileError(f"{where}: {name!r} is not one of ARKit's 52 blendshape names")
        if not isinstance(c, dict) or set(c) - _KEYS:
            bad = sorted(set(c) - _KEYS) if isinstance(c, dict) else c
            raise ProfileError(f"{where}: {name}: unknown settings {bad}; known: {', '.join(sorted(_KEYS))}")
        i = ARKIT_NAMES.index(a)
        for key, v in c.items():
            arrays[key][i] = _number(v, f"{where}: {name}.{key}")
        if p.lo[i] > p.hi[i]:
            raise ProfileError(f"{where}: {name}: min {p.lo[i]} is above max {p.hi[i]}")
        if "smoothing" in c and not p.smoothing[i] > 0:
            raise ProfileError(f"{where}: {name}.smoothing must be > 0 (Hz)")
    return p


def load_profile(path):
    from ..safeio import load_json

    return profile_from_doc(load_json(path, ProfileError, what="profile"), str(path))


def save_profile(path, profile):
    from .. import atomic

    return atomic.write_json(path, profile.to_doc())
