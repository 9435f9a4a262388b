"""`rbf`: radial basis function deformation, the paper's eqs. (1)-(3).

For control rest positions x_k and displacements d_k, solve Phi p = d with
Phi_kl = phi(|x_k - x_l|), then move every vertex by sum_k p_k phi(|x - x_k|) (+ an affine
term a0 + A x when `affine`). All of it is linear in d, so the constructor folds it into one
(n, k) response matrix R = [Psi | Q] A^-1 and a frame is V = rest + R @ d.

Distances are in millimetres (the mesh's unit times `unit`), so sigma means the same on a mesh
in mm, cm or m. The triangles are checked but not used: RBF is meshless, so degenerate
triangles and isolated vertices do not matter to it (isolated vertices move with the field).
"""

from __future__ import annotations

import numpy as np

from ._checks import DeformError, check_choice, check_options, check_positive
from .base import LinearDeformer, prepare
from .units import resolve_unit

__all__ = ["KERNELS", "kernel_values", "rbf_response", "RBFDeformer"]

KERNELS = ("exp", "gaussian", "thin-plate", "multiquadric")
RBF_OPTIONS = ("kernel", "sigma", "affine", "unit")
COND_LIMIT = 1e12


def kernel_values(r, kernel="exp", sigma=64.0):
    """phi(r) elementwise; r : array of distances (mm), sigma : kernel width (mm).

    exp: exp(-r/s) (the paper's);  gaussian: exp(-(r/s)^2);
    thin-plate: (r/s)^2 log(r/s) (0 at r=0);  multiquadric: sqrt(1 + (r/s)^2).
    """
    q = np.asarray(r, np.float64) / sigma
    if kernel == "exp":
        return np.exp(-q)
    if kernel == "gaussian":
        return np.exp(-q * q)
    if kernel == "thin-plate":
        pos = q > 0
        return np.where(pos, q * q * np.log(np.where(pos, q, 1.0)), 0.0)
    if kernel == "multiquadric":
        return np.sqrt(1.0 + q * q)
    raise DeformError(f"unknown kernel {kernel!r}; known: {', '.join(KERNELS)}")


def rbf_response(X, C, kernel="exp", sigma=64.0, affine=False, name="rbf"):
    """(R (n, k) float64, cond float): displacement at X of RBF interpolation from C.

    X : (n, 3) float64 evaluation points, mm.   C : (k, 3) float64 control positions, mm.
    R @ d gives, at every point of X, the RBF interpolant of displacements d (k, 3).
    Raises DeformError when two controls coincide or the system is singular.
    """
    from scipy.spatial.distance import cdist

    X = np.asarray(X, np.float64)
    C = np.asarray(C, np.float64)
    k = len(C)
    dCC = cdist(C, C)
    iu = np.triu_indices(k, 1)
    close = dCC[iu] <= 1e-9 * max(float(dCC.max()), 1e-300)
    if np.any(close):
        i, j = iu[0][close][0], iu[1][close][0]
        raise DeformError(f"{name}: controls {i} and {j} are at the same position")
    Phi = kernel_values(dCC, kernel, sigma)
    Psi = kernel_values(cdist(X, C), kernel, sigma)
    if affine:
        # scale-free affine columns: centred and in units of sigma, for conditioning
        c0 = C.mean(axis=0)
        P = np.hstack([np.ones((k, 1)), (C - c0) / sigma])
        if np.linalg.matrix_rank(P, tol=1e-8 * max(1.0, np.abs(P).max())) < 4:
            raise DeformError(f"{name}: affine=True needs 4 controls that are not on one plane")
        A = np.zeros((k + 4, k + 4))
        A[:k, :k], A[:k, k:], A[k:, :k] = Phi, P, P.T
        B = np.hstack([Psi, np.ones((len(X), 1)), (X - c0) / sigma])
    else:
        A, B = Phi, Psi
    cond = float(np.linalg.cond(A))
    if not np.isfinite(cond) or cond > COND_LIMIT:
        raise DeformError(f"{name}: the RBF system is singular for these controls "
                          f"(condition number {cond:.3g}); try another kernel or sigma")
    Ainv = np.linalg.solve(A, np.eye(len(A))[:, :k])  # (k(+4), k): coefficients per unit control
    return B @ Ainv, cond


def resolve_rbf_options(name, V, kernel="exp", sigma=64.0, affine=None, unit=None):
    """dict of checked rbf options; affine=None -> True for thin-plate, else False."""
    kernel = check_choice(name, "kernel", kernel, KERNELS)
    sigma = check_positive(name, "sigma", sigma)
    if affine is None:
        affine = kernel == "thin-plate"
    if not isinstance(affine, (bool, np.bool_)):
        raise DeformError(f"{name}: affine must be True or False, got {affine!r}")
    if kernel == "thin-plate" and not affine:
        raise DeformError(f"{name}: kernel 'thin-plate' needs affine=True")
    return {"kernel": kernel, "sigma": sigma, "affine": bool(affine), "unit": resolve_unit(name, V, unit)}


class RBFDeformer(LinearDeformer):
    """Global RBF deformation (the paper's eqs. 1-3).

    V : (n, 3) float rest vertices.  F : (m, 3) int triangles.  controls : (k,) int vertex ids.
    Options: kernel ('exp' default: exp(-r/sigma); 'gaussian', 'thin-plate', 'multiquadric'),
    sigma (mm, default 64), affine (add a0 + A x so a rigid translation of all controls moves
    the whole mesh exactly; default True only for thin-plate, which needs it), unit (mm per mesh
    unit; None = guessed from the face size, see o3dface.deform.units).
    Controls land exactly on their targets.
    """

    name = "rbf"
    OPTIONS = RBF_OPTIONS
    DEFAULTS = {"kernel": "exp", "sigma": 64.0, "affine": None, "unit": None}
    CHOICES = {"kernel": KERNELS}

    def __init__(self, V, F, controls, **options):
        check_options(self.name, options, RBF_OPTIONS)
        V, F, controls = prepare(V, F, controls, self.name)
        opts = resolve_rbf_options(self.name, V, **options)
        Xmm = V * opts["unit"]
        R, cond = rbf_response(Xmm, Xmm[controls], opts["kernel"], opts["sigma"], opts["affine"], self.name)
        super().__init__(V, F, controls, opts, R, info={"cond": cond})
