"""Fit on open: a target file with no correspondences is fitted when the app opens it, so the
character moves with no clicks (`o3dface app --no-fit` turns this off; Auto-fit stays a button).

    queue = targets_to_fit(model, out)      # main thread, before the window's first frame:
                                            #   a file fitted by an earlier run is used again
    ... AutoFit.start(t, on_done, dense=True) for each queued target, one after another ...
    line = keep_fit(t, out, message)        # after the fit's result is applied (main thread)

The fitted file goes where `retarget` keeps it, beside the output and never beside the user's
own file: <out>/<name>/<name>.correspondences.json (`o3dface.target.fitted.fitted_path`),
so `retarget --out` with the same folder uses it too, and the app's Save writes there. A fit
that places all 38 points is accepted (the markers show in their region colours, the rig is
built, the face moves) and saved; one that places fewer leaves them as suggestions to complete
by hand. Clicking a point re-picks it as before.

Thread role: main thread (the fit itself runs in apps.autofit's worker).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["needs_fit", "targets_to_fit", "keep_fit"]


def needs_fit(t):
    """True for a target from a user's file with nothing picked, no suggestions and no
    correspondence file (nor autosave) of its own. t : apps.model.TargetState."""
    from o3dface.correspondence.session import autosave_path_for

    return (t.file is not None and t.session.n_picked == 0 and not t.session.suggested
            and not Path(t.path).exists() and not autosave_path_for(t.path).exists())


def targets_to_fit(model, out):
    """([TargetState to fit], [line for the user]): every target that needs a fit, less those
    whose file fitted by an earlier run in `out` loads complete (taken). Every one of them saves
    and autosaves to that file from now on, or to the file --correspondences named for it (a
    file to be made: the user chose where)."""
    from o3dface.correspondence import CorrespondenceError
    from o3dface.target.fitted import fitted_path
    from o3dface.correspondence.session import autosave_path_for

    queue, lines = [], []
    for t in model.targets:
        if not needs_fit(t):
            continue
        if Path(t.path) != Path(t.file).with_suffix(".correspondences.json"):
            queue.append(t)                         # --correspondences named a file still to make: there
            continue
        path = fitted_path(out, t.name)
        if path.is_file():
            try:
                t.session.load(path)
            except CorrespondenceError as exc:
                lines.append(f"{t.name}: {path} is not for this mesh ({exc}): fitting again")
            else:
                if t.session.c.complete:
                    t.path = path
                    t.session.autosave_path = autosave_path_for(path)
                    lines.append(f"{t.name}: using {path} (fitted when it was first opened; delete it to fit again)")
                    continue
        t.path = path                               # Save and the autosave go beside the output too,
        t.session.autosave_path = autosave_path_for(path)   # never beside the user's file
        queue.append(t)
    return queue, lines


def keep_fit(t, out, message):
    """After a fit on open was applied to t (o3dface.app.autofit.apply_fit_result gave `message`):
    accept and save it where retarget keeps fitted files when all points were placed; returns
    the line for the status bar."""
    s = t.session
    if not s.suggested or not s.c.complete:
        if s.suggested:
            return (f"{t.name}: no correspondence file: the automatic fit placed {s.c.n_picked} / {len(s)}; "
                    "accept or re-pick the pale suggestions and pick the rest")
        return message                      # the fit failed: its own line says why
    s.accept_all()
    path = Path(t.path)                             # targets_to_fit chose it: beside the output, or given
    try:
        s.save(path)
    except OSError as exc:
        return f"{t.name}: fitted automatically ({len(s)} / {len(s)}), but cannot save {path}: {exc}"
    t.path = path
    return (f"{t.name}: no correspondence file: fitted automatically ({len(s)} / {len(s)}), saved to {path}; "
            "click a point to correct it")
