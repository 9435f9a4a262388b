"""`rbf`: radial basis function deformation, the paper's eqs. (1)-(3).

For control rest positions x_k and displacements d_k, solve Phi p = d with
Phi_kl = phi(|x_k - x_l|), then move every vertex by sum_k p_k phi(|x - x_k|) (+ an affine
term a0 + A x when `affine`). All of it is linear in d, so the constructor folds it into one
(n, k) response matrix R = [Psi | Q] A^-1 and a frame is V = rest + R @ d.

Distances are in millimetres (the mesh's unit times `unit`), so sigma means the same on a mesh
in mm, cm or m. Without `mouth` and `falloff` the triangles are checked but not used: RBF is
meshless, so degenerate triangles and isolated vertices do not matter to it.

Surface-aware options (o3dface.deform.mouth, o3dface.deform.falloff): `mouth='auto'` measures
distances on the mouth-cut surface (a path across the lips goes round a lip corner), so
upper-lip controls do not pull the lower lip; `falloff='auto'` makes the response affine-exact
inside the controls' region and fades it to rest with the surface distance from that region,
over the controls' spread (o3dface.deform.falloff).

Ill-posed set-ups are refused, never returned: thin-plate and multiquadric are only
conditionally positive definite and need the affine term (the default for them; affine=False
is an error); a kernel whose interpolant amplifies the control motion more than
`AMPLIFY_LIMIT` times near the controls (max_x sum_k |R_xk|, the Lebesgue constant, over the
vertices within half the controls' spread of a control; multiquadric at sigma 64 mm on 38
face points reaches 81x) is an error naming the factor and what to change; the gaussian
kernel is refused outright (REFUSED_KERNELS says why: no width worked on faces). The
affine term needs the fall-off (without it, it drags the scalp and neck: refused).
"""

from __future__ import annotations

import numpy as np

from ._checks import DeformError, check_choice, check_options, check_positive
from .base import LinearDeformer, _frozen_or_none, prepare
from .units import resolve_unit

__all__ = ["KERNELS", "kernel_values", "rbf_response", "RBFDeformer"]

KERNELS = ("exp", "gaussian", "thin-plate", "multiquadric")
RBF_OPTIONS = ("kernel", "sigma", "affine", "unit", "falloff", "mouth", "control_names")
COND_LIMIT = 1e12
AMPLIFY_LIMIT = 6.5      # exp on the sample faces 1.4-1.5, + affine 2.8-3.3, thin-plate 5.0-6.0
REFUSED_KERNELS = {"gaussian": "on face controls it either amplifies their motion (sigma >= 20 mm: 7x to "
                               "235x) or dips to rest between them and turns triangles over (sigma <= 15 mm: "
                               "24 to 62 near the mouth, more than the nearest-control baseline), measured by "
                               "`o3dface evaluate quality`; use kernel 'exp'"}
NEEDS_AFFINE = ("thin-plate", "multiquadric")
CHOOSABLE_KERNELS = ("exp", "thin-plate")   # for choosers: those that work at the default sigma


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


def rbf_response(X, C, kernel="exp", sigma=64.0, affine=False, name="rbf", mouth=None, sides=None):
    """(R (n, k) float64, cond float): displacement at X of RBF interpolation from C.

    X : (n, 3) float64 evaluation points, mm.   C : (k, 3) float64 control positions, mm.
    mouth, sides : a Mouth (in mm) and the lip sides (sX (n,), sC (k,)) of X and C: distances
    on the mouth-cut surface (Mouth.cut_distances); None: Euclidean.
    R @ d gives, at every point of X, the RBF interpolant of displacements d (k, 3).
    Raises DeformError when two controls coincide or the system is singular.
    """
    from scipy.spatial.distance import cdist

    X = np.asarray(X, np.float64)
    C = np.asarray(C, np.float64)
    if mouth is None:
        def distance(A, B, sa, sb):
            return cdist(A, B)
        sides = (None, None)
    else:
        distance = mouth.cut_distances
    k = len(C)
    dCC = distance(C, C, sides[1], sides[1])
    iu = np.triu_indices(k, 1)
    close = dCC[iu] <= 1e-9 * max(float(dCC.max()), 1e-300)
    if np.any(close):
        i, j = iu[0][close][0], iu[1][close][0]
        raise DeformError(f"{name}: controls {i} and {j} are at the same position")
    Phi = kernel_values(dCC, kernel, sigma)
    Psi = kernel_values(distance(X, C, sides[0], sides[1]), kernel, sigma)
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
    """dict of checked rbf options; affine=None -> True for thin-plate and multiquadric."""
    kernel = check_choice(name, "kernel", kernel, KERNELS)
    if kernel in REFUSED_KERNELS:
        raise DeformError(f"{name}: kernel {kernel!r} is refused: {REFUSED_KERNELS[kernel]}")
    sigma = check_positive(name, "sigma", sigma)
    if affine is None:
        affine = kernel in NEEDS_AFFINE
    if not isinstance(affine, (bool, np.bool_)):
        raise DeformError(f"{name}: affine must be True or False, got {affine!r}")
    if kernel in NEEDS_AFFINE and not affine:
        raise DeformError(f"{name}: kernel {kernel!r} needs affine=True (it is only conditionally "
                          "positive definite: without the affine term the interpolant is ill-posed)")
    return {"kernel": kernel, "sigma": sigma, "affine": bool(affine), "unit": resolve_unit(name, V, unit)}


def check_amplification(name, R, kernel, sigma, X, C, mouth=False):
    """Raise DeformError when max_x sum_k |R_xk| > AMPLIFY_LIMIT over the points X (n, 3)
    within half the controls' spread of a control C (k, 3) (where the interpolation is; farther
    out an affine term grows by design, and the fall-off takes it to rest)."""
    from scipy.spatial import cKDTree

    spread = np.sqrt(((C - C.mean(axis=0)) ** 2).sum(axis=1).mean())
    near = cKDTree(C).query(X)[0] <= 0.5 * spread
    amp = float(np.abs(R[near]).sum(axis=1).max())
    if not np.isfinite(amp) or amp > AMPLIFY_LIMIT:
        fix = "a smaller sigma" if kernel == "exp" else "a smaller sigma or kernel 'exp'"
        if mouth:
            fix += ", or mouth='none' (the cut makes the system stiffer)"
        raise DeformError(f"{name}: kernel {kernel!r} at sigma {sigma:g} mm is ill-conditioned on these "
                          f"controls: it amplifies their motion {amp:.3g}x near them (limit "
                          f"{AMPLIFY_LIMIT:g}x); use {fix}")
    return amp


def surface_response(name, V, F, controls, opts, options):
    """(R (n, k), info) of the rbf with the surface-aware options applied (shared with regions)."""
    from ._surface import resolve_surface

    surf = resolve_surface(name, V, F, controls, options, default_falloff="auto")
    if opts["affine"] and surf.falloff is None:
        raise DeformError(f"{name}: affine=True needs a fall-off: with falloff='none' the affine term "
                          "carries the forehead, scalp and neck along with the face (worse than the "
                          "nearest-control baseline, measured); use falloff='auto'")
    return surf, V * opts["unit"], surf.mouth.scaled(opts["unit"]) if surf.mouth is not None else None


class RBFDeformer(LinearDeformer):
    """Global RBF deformation (the paper's eqs. 1-3).

    V : (n, 3) float rest vertices.  F : (m, 3) int triangles.  controls : (k,) int vertex ids.
    Options: kernel ('exp' default: exp(-r/sigma); 'gaussian', 'thin-plate', 'multiquadric'),
    sigma (mm, default 64), affine (add a0 + A x so a rigid translation of all controls moves
    the whole mesh exactly; default True only for thin-plate, which needs it), unit (mm per mesh
    unit; None = guessed from the face size, see o3dface.deform.units), falloff ('auto'
    default, 'none' = the paper's, or the fade end in controls' spreads; affine=True needs one), mouth ('none' default, 'auto' = cut
    the mouth found from the control names, or {name: vertex id}), control_names (k names; by
    default the mpeg4-38 order for k = 38, MediaPipe's vertex order for k = 468).
    Controls land exactly on their targets.
    """

    name = "rbf"
    OPTIONS = RBF_OPTIONS
    DEFAULTS = {"kernel": "exp", "sigma": 64.0, "affine": None, "unit": None, "falloff": "auto",
                "mouth": "none", "control_names": None}
    CHOICES = {"kernel": CHOOSABLE_KERNELS, "falloff": ("auto", "none"), "mouth": ("none", "auto")}

    def __init__(self, V, F, controls, **options):
        check_options(self.name, options, RBF_OPTIONS)
        V, F, controls = prepare(V, F, controls, self.name)
        opts = resolve_rbf_options(self.name, V, **{k: v for k, v in options.items()
                                                     if k in ("kernel", "sigma", "affine", "unit")})
        surf, Xmm, mouth = surface_response(self.name, V, F, controls, opts, options)
        sides = None if mouth is None else (mouth.sides, mouth.sides[controls])
        R, cond = rbf_response(Xmm, Xmm[controls], opts["kernel"], opts["sigma"], opts["affine"], self.name,
                               mouth=mouth, sides=sides)
        amp = check_amplification(self.name, R, opts["kernel"], opts["sigma"], Xmm, Xmm[controls], mouth is not None)
        R = surf.finish(R, V, controls)
        super().__init__(V, F, controls, {**opts, **surf.options()}, R,
                         info={"cond": cond, "amplification": amp, **surf.info()})
        self.region = _frozen_or_none(surf.hull)
