"""The methods, in one place: which deformer a name is, its documented options, its defaults,
what it refuses, and the DEFAULT resolved. Every command asks here (`retarget`, the take
runner, `TargetRig`, `make_deformer`); nothing else checks a method name.

    m = method("laplacian")          # Method: m.cls, m.options, m.defaults, m.choices, m.refuses
    name, options = resolve(None, {"unit": 10.0})   # DEFAULT with its options, overridden
    name, options = resolve("rbf", {"sigma": 40})   # checked: the name and the option names

An unknown name or option is a DeformError (a ValueError) listing the known ones.
"""

from __future__ import annotations

from dataclasses import dataclass

from ._checks import DeformError, check_options
from .laplacian import LaplacianDeformer
from .rbf import RBFDeformer
from .regions import RegionRBFDeformer

__all__ = ["Method", "METHODS", "DEFORMERS", "method", "resolve", "known"]


@dataclass(frozen=True)
class Method:
    """A registered method: name, its class, and what it refuses (each a sentence; the class
    raises DeformError saying which when asked for it)."""

    name: str
    cls: type
    refuses: tuple = ()

    @property
    def options(self):
        """The option names the class takes (its OPTIONS)."""
        return tuple(self.cls.OPTIONS)

    @property
    def defaults(self):
        """{option: default} as documented by the class (its DEFAULTS)."""
        return dict(self.cls.DEFAULTS)

    @property
    def choices(self):
        """{option: values that work on any face} for choosers (its CHOICES)."""
        return dict(self.cls.CHOICES)

    @property
    def doc(self):
        """The first line of the class docstring."""
        return (self.cls.__doc__ or "").strip().splitlines()[0]


METHODS = {
    "rbf": Method("rbf", RBFDeformer, refuses=(
        "the gaussian kernel (no width worked on faces: rbf.REFUSED_KERNELS)",
        "thin-plate and multiquadric kernels without the affine term",
        "the affine term without the fall-off (it drags the scalp and neck)",
        "a set-up whose conditioning or amplification is past its limits (COND_LIMIT, AMPLIFY_LIMIT)")),
    "rbf-regions": Method("rbf-regions", RegionRBFDeformer, refuses=(
        "a region with no control (4 off one plane with affine)",
        "everything rbf refuses, per region")),
    "laplacian": Method("laplacian", LaplacianDeformer, refuses=(
        "falloff='none' without anchors (a translation of all controls would not translate the mesh)",
        "anchors='boundary' where the rim runs near the controls",
        "weights='uniform' on a closed mouth without a mouth cut (it bridges the lips)")),
}

DEFORMERS = {name: m.cls for name, m in METHODS.items()}     # name -> class, in registry order


def known():
    """The method names, sorted, for messages."""
    return ", ".join(sorted(METHODS))


def method(name):
    """The Method registered as `name`; DeformError listing the known names otherwise."""
    try:
        return METHODS[name]
    except (KeyError, TypeError):
        raise DeformError(f"unknown method {name!r}; known: {known()}") from None


def resolve(name=None, options=None):
    """(name, options) checked: None is o3dface.deform.DEFAULT with its options (`options`
    override them); a named method takes `options` as given. DeformError for an unknown name,
    options that are not a dict of name: value, or an option name the method does not take."""
    if options is None:
        options = {}
    if not isinstance(options, dict):
        raise DeformError("method options must be an object of name: value")
    if name is None:
        from . import DEFAULT

        name, options = DEFAULT[0], {**DEFAULT[1], **options}
    m = method(name)
    check_options(m.name, options, m.options)
    return m.name, dict(options)
