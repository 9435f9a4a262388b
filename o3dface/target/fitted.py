"""A fitted state saved and reloaded: the correspondence file the zero-click fit makes for a
target that has none, kept beside the output so the next run uses it (and the user may correct it).

    path = fitted_path(out, "newhead")           # <out>/newhead/newhead.correspondences.json
    c = load_fitted(path, V, F, dense=False)      # None: no usable earlier fit (fit again)
    r, path = fit_and_save(V, F, out_file)        # `o3dface fit`: fit, write atomically
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["fitted_path", "load_fitted", "save_fitted", "fit_and_save"]


def fitted_path(out, name):
    """Where a take keeps a target's fitted file: <out>/<name>/<name>.correspondences.json."""
    return Path(out) / name / f"{name}.correspondences.json"


def load_fitted(path, V, F, dense=False):
    """The Correspondences an earlier run saved at `path`, when it matches the mesh (V (n, 3),
    F (m, 3)), is complete and has a dense list if `dense`; else None (it is fitted again)."""
    from ..correspondence import CorrespondenceError, load_correspondences

    if not Path(path).is_file():
        return None
    try:
        c = load_correspondences(path, target=(V, F))
    except CorrespondenceError:
        return None
    return c if c.complete and (c.dense or not dense) else None


def save_fitted(path, c, V, F):
    """Write Correspondences c for the head (V, F) atomically (source: the 468-point mesh)."""
    from ..correspondence import save_correspondences
    from ..tracking import canonical_mesh

    return save_correspondences(path, c, source=canonical_mesh(), target=(V, F))


def fit_and_save(V, F, out, dense=False, progress=None):
    """Fit (o3dface.correspondence.fit), then write the file atomically; (FitResult, path)."""
    from ..correspondence.fit import fit_correspondences

    r = fit_correspondences(V, F, dense=dense, progress=progress)
    return r, save_fitted(out, r.correspondences, V, F)
