"""Solve ARKit's 52 weights per frame from tracked landmark displacements.

    s = ArkitSolver(neutral)                    # precompute once: the fitted basis, its QR
    w = s.solve(head)                           # (468, 3) head-space mm -> (52,) weights in [0, 1]
    w = s(head, timestamp)                      # the same, through the per-region One Euro filters
    yaw, pitch, roll = head_angles(pose)        # camera_from_head (4, 4) -> radians

The math: with B (3*468, k) the fitted basis's columns for the solved shapes and d the frame's
displacement from the neutral, minimise ||P (B w - d)||^2 + mirror^2 * sum over Left/Right pairs
of (w_L - w_R)^2 + ridge^2 ||w||^2 subject to 0 <= w <= 1 (scipy's bounded least squares).
P weighs each landmark's residual along the face's surface by `tangent` and across it by 1
(P_l = n n^T + tangent (I - n n^T), n the neutral's normal there): a tracked landmark is a
feature (a lip contour, an eyelid edge), not a point of skin, and slides along the surface as the
face moves, while its motion off the surface is real. On the sample this lifts the median
correlation from 0.58 (tangent 1) to 0.84 (0.1) (o3dface evaluate arkit --tangent). The
problem is reduced once to its k x k triangle (QR of the stacked matrix), so a frame costs a
k-variable bounded solve, not a 1404-row one. The mirror term keeps the two halves of a face
consistent where the landmarks cannot tell them apart; it is soft (one side can still smile).

What is not solved: tongueOut (no landmark on the tongue) and, without irises, the eight
eyeLook shapes (eyelids alone do not say where an eye looks); both stay 0 and are named in
`unsolved`. Blinks and squints are solved from the eyelid landmarks like any other shape.

Units: millimetres, head space (+y up, +z to the viewer, +x the face's own left).
Thread role: one solver per stream, used by one thread.
"""

from __future__ import annotations

import numpy as np

from .basis import fit_basis
from .names import ARKIT_NAMES, REGIONS, mirror_pairs, region_of

__all__ = ["ArkitSolver", "head_angles", "FILTER_DEFAULTS", "EYE_LOOK"]

EYE_LOOK = tuple(n for n in ARKIT_NAMES if n.startswith("eyeLook"))
# One Euro per region (min_cutoff Hz, beta): eyes react fastest (a blink is ~100 ms). On the
# sample, beta 3-5 keeps the still-segment jitter of beta 0.5-1 (weight std 0.0014 vs 0.0021
# unfiltered) with less lag on the expressions (o3dface evaluate arkit vs --raw).
FILTER_DEFAULTS = {"eyes": (3.0, 5.0), "brows": (1.5, 3.0), "mouth": (2.0, 3.0)}


class ArkitSolver:
    """Bounded least squares of ARKit weights on one performer's landmarks.

    neutral : (468, 3) float64 mm, the performer's neutral head-space landmarks (the tracker's).
    mirror : weight of the Left = Right prior (mm of landmark motion per unit of difference).
    ridge : weight of the small pull of every weight towards 0 (same units).
    tangent : weight of a landmark's motion along the surface (1 = as across it).
    irises : whether eye look is solved (needs iris landmarks; the 468 have none).
    filter : None (no smoothing) or {region: (min_cutoff, beta)} (FILTER_DEFAULTS when True).
    """

    def __init__(self, neutral, mirror=2.0, ridge=3.0, tangent=0.1, irises=False, filter=True):
        from scipy.linalg import qr

        from ..mesh import vertex_normals
        from ..tracking import canonical_mesh

        if not tangent >= 0:
            raise ValueError(f"tangent must be >= 0, got {tangent!r}")
        self.basis = fit_basis(neutral)
        n = vertex_normals(self.basis.neutral, canonical_mesh()[1], zero=(0.0, 0.0, 1.0))
        nn = np.einsum("li,lj->lij", n, n)
        self._P = nn + float(tangent) * (np.eye(3) - nn)                     # (468, 3, 3)
        skip = {"tongueOut"} | (set() if irises else set(EYE_LOOK))
        self.solved = tuple(n for n in ARKIT_NAMES if n not in skip)
        self.unsolved = tuple(n for n in ARKIT_NAMES if n in skip)
        self._idx = np.array([ARKIT_NAMES.index(n) for n in self.solved])
        A = np.einsum("lij,klj->kli", self._P, self.basis.deltas[self._idx]).reshape(len(self._idx), -1).T  # (1404, k)
        k = A.shape[1]
        rows = []
        for i, j in mirror_pairs(self.solved):
            r = np.zeros(k)
            r[i], r[j] = mirror, -mirror
            rows.append(r)
        M = np.vstack([A] + rows + [ridge * np.eye(k)])
        self._Q, self._R = qr(M, mode="economic")
        self._n = A.shape[0]
        self.filters = None
        if filter:
            from ..tracking.filters import OneEuroFilter

            params = FILTER_DEFAULTS if filter is True else {**FILTER_DEFAULTS, **filter}
            reg = np.array([region_of(n) for n in ARKIT_NAMES])
            self.filters = [(np.flatnonzero(reg == r), OneEuroFilter(*params[r])) for r in REGIONS]

    def solve(self, head):
        """(468, 3) float64 head-space mm -> (52,) float64 ARKit weights in [0, 1] (unfiltered)."""
        from scipy.optimize import lsq_linear

        H = np.asarray(head, np.float64)
        if H.shape != (468, 3):
            raise ValueError(f"head must be (468, 3) landmarks, got {H.shape}")
        d = np.einsum("lij,lj->li", self._P, H - self.basis.neutral).ravel()
        if not np.isfinite(d).all():
            raise ValueError("head landmarks are not finite")
        rhs = self._Q[: self._n].T @ d                   # the stacked rows below A have target 0
        x = lsq_linear(self._R, rhs, bounds=(0.0, 1.0), method="bvls").x
        w = np.zeros(len(ARKIT_NAMES))
        w[self._idx] = np.clip(x, 0.0, 1.0)
        return w

    def __call__(self, head, timestamp):
        """The frame's weights through the per-region filters (`timestamp` in s, increasing)."""
        w = self.solve(head)
        if self.filters is None:
            return w
        out = w.copy()
        for ids, f in self.filters:
            out[ids] = np.clip(f(w[ids], timestamp), 0.0, 1.0)
        return out

    def reset(self):
        """Forget the filters' past (a cut, a new take)."""
        for _, f in self.filters or ():
            f.reset()


_FRONT = np.diag([1.0, -1.0, -1.0])     # head space (+y up, +z to the viewer) -> camera (y down, z away)


def head_angles(pose):
    """(yaw, pitch, roll) radians of a camera_from_head (4, 4) pose, 0 facing the camera.

    yaw > 0: the face turns to its own left; pitch > 0: it looks up; roll > 0: it tilts towards
    its own left shoulder... as seen by the camera (intrinsic Y-X-Z). NaN in, NaN out."""
    P = np.asarray(pose, np.float64)
    if P.shape != (4, 4) or not np.isfinite(P).all():
        return (float("nan"),) * 3
    from scipy.spatial.transform import Rotation

    R = _FRONT @ P[:3, :3]
    yaw, pitch, roll = Rotation.from_matrix(R).as_euler("YXZ")
    return float(yaw), float(pitch), float(roll)
