"""Deformation engine: 38 (k) control displacements -> new positions for every vertex.

    from o3dface.deform import DEFORMERS, make_deformer
    d = make_deformer("rbf", V, F, controls, sigma=64)   # all heavy work happens here
    V_new = d(displacements)                              # (k, 3) -> (n, 3) float64, per frame

Backends (the registry `o3dface.deform.registry`: `METHODS` name -> class, options, what it
refuses; `DEFORMERS` name -> class; `resolve(name, options)` checks a name and resolves DEFAULT):
  'rbf'          global RBF, the paper's eqs. (1)-(3)                       (o3dface.deform.rbf)
  'rbf-regions'  RBF per top / middle / bottom region, seam-free blend      (o3dface.deform.regions)
  'laplacian'    Laplacian deformation, the paper's eqs. (4)-(7)            (o3dface.deform.laplacian)
Every one is linear in the displacements: `d.response` (n, k) float32 gives
V_new = d.rest + d.response @ displacements, and a frame call is that product (no solve).

Units: sigma and overlap are millimetres; `unit=` is mm per mesh unit, guessed from the face size
when not given (o3dface.deform.units). Bad input raises `DeformError` (a ValueError).

Every backend, with its default fall-off, reproduces the controls' motion inside their surface
region (a common translation exactly, an affine motion exactly) and fades only outside it
(o3dface.deform.falloff; docs/methods.md, "Exact inside the controls"); `d.region` (n,) bool
is that region.

DEFAULT = (method name, options) is what the app and retargeting use unless told otherwise:
the convex-weight Laplacian with the surface fall-off and its slivers held to their edges.
Chosen by the leave-one-family-out table of `o3dface evaluate quality --family all` (ICT-FaceKit
identities, MediaPipe's face posed by an analytic rig, tracked MediaPipe frames; 38 and dense
controls; docs/methods.md has the table) and, on the sample, `--topology all`: no mouth
triangle turned over on the five topologies, the back of the head at rest.
Other parts of a target follow by o3dface.deform.parts.
"""

from __future__ import annotations

from ._checks import DeformError
from .base import LinearDeformer
from .laplacian import LaplacianDeformer
from .rbf import RBFDeformer
from .regions import RegionRBFDeformer
from .registry import DEFORMERS, METHODS, resolve

__all__ = ["DEFORMERS", "METHODS", "DEFAULT", "resolve", "make_deformer", "make_default", "DeformError", "LinearDeformer",
           "RBFDeformer", "RegionRBFDeformer", "LaplacianDeformer"]

DEFAULT = ("laplacian", {"weights": "convex", "falloff": "auto", "slivers": "hold"})

# the registry (name -> class, options, what it refuses) is o3dface.deform.registry


def make_deformer(name, V, F, controls, **options):
    """Build the deformer registered as `name` for rest mesh (V, F) and control vertex ids.

    V : (n, 3) float rest vertices.  F : (m, 3) int triangles.  controls : (k,) int, k >= 4.
    options : the backend's options (see each class). Returns a callable deformer.
    Raises DeformError (ValueError) for an unknown name, bad arguments or a mesh it cannot use.
    """
    from .registry import method

    return method(name).cls(V, F, controls, **options)


def make_default(V, F, controls, **overrides):
    """The DEFAULT deformer for (V, F, controls); `overrides` replace DEFAULT's options
    (e.g. control_names=, unit=)."""
    name, options = DEFAULT
    return make_deformer(name, V, F, controls, **{**options, **overrides})
