"""The controls that drive a target: its picked file, a fitted one, or dense; and the rule for
when a target is fitted as it is opened.

The fit-on-open rule (`needs_fit`): a target is fitted when it has no correspondence file, or
when dense controls are asked for and its file has no dense list (its 38 are kept, the fit adds
the dense list); `fit=False` (`--no-fit`) turns that off. A fitted file is saved beside the
output (`o3dface.target.fitted.fitted_path`) and used again by the next run while it matches
the mesh: delete it to fit again.

    c = read_controls(t)                           # its file's Correspondences, or None
    c, save_to, message = take_controls(t, out)    # what `retarget` drives it with
"""

from __future__ import annotations

import time
from dataclasses import replace

__all__ = ["read_controls", "needs_fit", "take_controls"]


def read_controls(target, source=None):
    """Correspondences of the target's file checked against its head part, or None when it has
    none; CorrespondenceError when the file cannot be used on it (`source`: (V, F) of the
    source mesh to check its indices against too)."""
    from ..correspondence import load_correspondences

    if target.correspondences is None:
        return None
    return load_correspondences(target.correspondences, target=(target.V, target.F), source=source)


def needs_fit(c, dense=False, fit=True):
    """The fit-on-open rule: True when correspondences c (None: no file) must be fitted."""
    return bool(fit) and (c is None or (dense and not c.dense))


_READ = object()


def take_controls(target, out, dense=False, fit=True, have=_READ):
    """(Correspondences, path to save them to or None, one line for the user or None) for a take.

    A file must be complete (all 38 picked); with none (or none with a dense list when `dense`)
    the fit-on-open rule applies: an earlier fit in `out` is used again, else the target is fitted
    now. `have`: the target's Correspondences already read (`read_controls`). Raises
    CorrespondenceError (FitError when no face is found) with one message.
    """
    from ..correspondence import CorrespondenceError
    from .fitted import fitted_path, load_fitted

    c = read_controls(target) if have is _READ else have
    if c is not None and not c.complete:
        raise CorrespondenceError(f"{target.correspondences}: only {c.n_picked} of {len(c)} points are picked")
    if not needs_fit(c, dense, fit):
        if c is None:
            raise CorrespondenceError(f"{target.name}: no correspondence file and --no-fit: pick the 38 points in "
                                      "`o3dface app` or run `o3dface fit`, then pass it with --correspondences")
        return c, None, None
    name = target.name
    path = fitted_path(out or ".", name)
    earlier = load_fitted(path, target.V, target.F, dense)
    if earlier is not None:
        return earlier, None, f"{name}: using {path} (fitted by an earlier run; delete it to fit again)"
    from ..correspondence.fit import fit_correspondences

    t0 = time.perf_counter()
    r = fit_correspondences(target.V, target.F, dense=True)
    f = r.correspondences
    secs = time.perf_counter() - t0
    if c is not None:
        f = replace(c, dense=f.dense, meta={**c.meta, "dense_made_by": "o3dface fit"})
        return f, path, (f"{name}: its correspondence file has no dense list: fitted {len(f.dense)} dense points "
                         f"in {secs:.1f} s, saved to {path}")
    if not f.complete:
        raise CorrespondenceError(f"{name}: the automatic fit placed only {f.n_picked} of {len(f)} control points "
                                  f"(unplaced: {', '.join(f.meta['unplaced'])}); saved nothing: pick them in "
                                  "`o3dface app` (or run `o3dface fit --out` and complete the file), then pass "
                                  "it with --correspondences")
    return f, path, (f"{name}: no correspondence file: fitted automatically in {secs:.1f} s (38 / 38 points, "
                     f"score {r.score:.2f}), saved to {path}")
