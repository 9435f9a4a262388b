"""The one interface every deformer shares: build once, then one cheap call per frame.

A linear deformer precomputes, in its constructor, a response matrix R (n, k) with

    V_new = rest + R @ displacements

so a frame is one blocked float32 matrix product plus the rest shape: no solve, and no
allocation beyond the output and one block-sized buffer. The product reads R once per frame
(the memory floor is reading R).

Dense driving on big meshes (n x k above SPARSE_ENTRIES, e.g. 468 controls on 186k vertices:
350 MB of float32) stores R sparse instead: entries below SPARSE_TOL (R is dimensionless: a
fraction of a control's displacement) are dropped, which moves no vertex by more than
info['sparse_error'] x the largest control displacement (the largest row sum of what was
dropped, reported), and a frame is a sparse product over what is left.
"""

from __future__ import annotations

import numpy as np

from ._checks import check_displacements, check_inputs

__all__ = ["LinearDeformer"]

_BLOCK = 4096  # vertices per block of the frame product: keeps the float32 partial in L1/L2
SPARSE_ENTRIES = 8_000_000
SPARSE_TOL = 1e-4


class LinearDeformer:
    """Base of the registered deformers: V_new = rest + R @ displacements.

    Attributes (all read-only arrays):
      rest : (n, 3) float64 rest vertices.      controls : (k,) int64 control vertex ids.
      F : (m, 3) int64 triangles.               response : (n, k) float32, R above.
      name : registry name.                     options : dict of the resolved options (incl. unit).
      info : dict of diagnostics (condition numbers, tolerances).
      control_tolerance : float, controls land within this fraction of the largest control
        displacement (0.0: exactly, up to float64 rounding).
      region : (n,) bool or None, the controls' surface region (o3dface.deform.falloff.control_hull)
        where a translation or affine motion of all controls is reproduced (docs/methods.md,
        "Exact inside the controls"); None without a fall-off.

    Class attributes for option choosers: OPTIONS (names), DEFAULTS ({name: default}, None =
    decided from the mesh), CHOICES ({name: allowed values}) for the options that are a choice.

    Thread role: building runs on any one thread; a built deformer is immutable, and
    `__call__` touches only its own locals, so it may be called from several threads at once.
    """

    name = None
    OPTIONS, DEFAULTS, CHOICES = (), {}, {}
    exact_controls = True  # subclasses where the controls do not land exactly set False
    region = None

    def __init__(self, V, F, controls, options, response, info=None, control_tolerance=0.0):
        self.rest = _frozen(np.array(V, np.float64, order="C"))
        self.F = _frozen(np.array(F, np.int64))
        self.controls = _frozen(np.array(controls, np.int64))
        self.options = dict(options)
        self.info = dict(info or {})
        self.control_tolerance = float(control_tolerance)
        R = np.asarray(response, np.float64)
        if R.shape != (len(self.rest), len(self.controls)) or not np.isfinite(R).all():
            from ._checks import DeformError

            raise DeformError(f"{self.name}: the deformation could not be computed for this mesh "
                              "(non-finite response); check for degenerate geometry")
        if self.exact_controls:
            R = R.copy()
            R[self.controls] = np.eye(len(self.controls))
        self._RS = None
        if R.size > SPARSE_ENTRIES:
            import scipy.sparse as sp

            small = np.abs(R) < SPARSE_TOL
            self.info["sparse_error"] = float(np.where(small, np.abs(R), 0.0).sum(axis=1).max())
            R = np.where(small, 0.0, R)
            self._RS = sp.csr_matrix(R.astype(np.float32))
            self.info["sparse_fill"] = self._RS.nnz / R.size
            self._RT = None
            return
        # stored transposed (k, n): in the frame product the long axis is innermost for BLAS,
        # which OpenBLAS runs 1.4-2.5x faster than R (n, k) C-order @ D (measured: o3dface bench deform).
        self._RT = _frozen(np.ascontiguousarray(R.T, dtype=np.float32))

    @property
    def response(self):
        """(n, k) float32 read-only: V_new = rest + response @ displacements (a dense copy
        when the response is stored sparse, see the module docstring)."""
        if self._RS is not None:
            return _frozen(self._RS.toarray())
        return self._RT.T

    @property
    def n(self):
        return len(self.rest)

    @property
    def k(self):
        return len(self.controls)

    def __call__(self, displacements):
        """(n, 3) float64 deformed vertices for (k, 3) control displacements (mesh units).

        Safe to call from a worker thread (see the class docstring). `displacements` is not
        modified.
        """
        D = check_displacements(displacements, self.k)
        if self._RS is not None:
            out = self.rest + self._RS @ D.astype(np.float32)
            if self.exact_controls:
                out[self.controls] = self.rest[self.controls] + D
            return out
        D32 = np.ascontiguousarray(D.T, dtype=np.float32).T  # (k, 3) Fortran order
        RT, rest, n = self._RT, self.rest, self.n
        out = np.empty((n, 3), np.float64)
        tmp = np.empty((min(n, _BLOCK), 3), np.float32)
        for s in range(0, n, _BLOCK):
            e = min(n, s + _BLOCK)
            t = tmp[: e - s]
            np.matmul(RT[:, s:e].T, D32, out=t)  # BLAS sees (3, k) @ (k, b): long axis innermost
            np.add(rest[s:e], t, out=out[s:e])
        if self.exact_controls:
            out[self.controls] = rest[self.controls] + D
        return out

    def __repr__(self):
        opts = ", ".join(f"{k}={v!r}" for k, v in self.options.items())
        return f"<{type(self).__name__} {self.name!r} n={self.n} k={self.k} {opts}>"


def _frozen(a):
    a.setflags(write=False)
    return a


def _frozen_or_none(a):
    return None if a is None else _frozen(np.array(a, bool))


def prepare(V, F, controls, name):
    """Checked (V, F, controls) for a deformer's constructor."""
    return check_inputs(V, F, controls, name)
