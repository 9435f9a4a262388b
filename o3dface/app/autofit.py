"""The app's "Auto-fit" button without a window: run the automatic fit off the main thread.

    job = AutoFit(post=lambda fn: app.post_to_main_thread(window, fn))
    job.start(target, on_done=lambda message: refresh())    # main thread; False while one runs
    job.progress_text                                       # "Auto-fit target-a: 3 / 24 views"

The fit is `o3dface.correspondence.fit.fit_correspondences(V, F, dense=..., progress=...)`
(issue 9), imported inside the worker on first use (`FIT` replaces it: tests pass a fake).
Its result is applied on the main thread by `apply_fit_result`: every point not picked by hand
becomes a suggestion to accept or correct, the target's forward / up (where the fit gives them)
turn the initial view to its face, and the dense pairs are kept for the dense controls.
A `FitError` (a ValueError saying what to do) or a missing fit module is one line.

Thread role: `start`, `apply_fit_result` and `on_done` run on the main thread; the fit and its
progress callback run in the worker, which crosses back only through `post`.
"""

from __future__ import annotations

import threading

__all__ = ["AutoFit", "apply_fit_result", "FIT"]

FIT = None     # a replacement fit function (tests); None = issue 9's fit_correspondences


def _fit_function():
    if FIT is not None:
        return FIT
    from o3dface.correspondence.fit import fit_correspondences   # issue 9; lazy: heavy, optional

    return fit_correspondences


def apply_fit_result(target, result):
    """Main thread: put a FitResult on a TargetState; returns one line for the user.

    result : has .correspondences (Correspondences for this target), optional .confidence
    (38,) in [0, 1], .forward / .up (3,) or None, .dense (list of pairs) or None.
    """
    import numpy as np

    n = target.session.apply_fit(result.correspondences)
    placed = int((np.asarray(result.correspondences.target_vertices) >= 0).sum())
    if getattr(result, "forward", None) is not None and getattr(result, "up", None) is not None:
        target.forward = np.asarray(result.forward, np.float64)
        target.up = np.asarray(result.up, np.float64)
    target.dense = getattr(result, "dense", None)
    conf = getattr(result, "confidence", None)
    tail = f", median confidence {float(np.median(conf)):.2f}" if conf is not None and len(conf) else ""
    kept = len(target.session) - placed
    return (f"Auto-fit {target.name}: placed {placed} / {len(target.session)}{tail}; {n} shown as suggestions "
            f"(pale): Accept or re-pick them" + (f"; {kept} left to pick" if kept else ""))


class AutoFit:
    """One automatic fit at a time, in a worker thread. post : callable(fn) that runs fn on the
    main thread (the app: gui.Application.instance.post_to_main_thread(window, fn))."""

    def __init__(self, post):
        self.post = post
        self.running = None            # the target's name while a fit runs
        self.progress_text = ""
        self._lock = threading.Lock()

    def start(self, target, on_done, dense=False):
        """Start fitting `target` (TargetState); on_done(message) runs on the main thread after
        the result is applied. Returns False (and starts nothing) while another fit runs."""
        with self._lock:
            if self.running is not None:
                return False
            self.running = target.name
        self.progress_text = f"Auto-fit {target.name}: starting"
        V, F = target.V.copy(), target.F.copy()

        def progress(done, total, what=""):          # worker thread
            text = f"Auto-fit {target.name}: {done} / {total} {what}".rstrip()
            self.post(lambda: setattr(self, "progress_text", text))

        def work():
            from o3dface.correspondence import CorrespondenceError

            try:
                fit = _fit_function()
                result = fit(V, F, dense=dense, progress=progress)
            except ImportError as exc:
                msg = f"Auto-fit is not available in this build ({exc})"
                self.post(lambda: self._finish(on_done, msg))
            except (CorrespondenceError, ValueError) as exc:    # FitError is a ValueError
                msg = str(exc)
                self.post(lambda: self._finish(on_done, msg))
            except Exception as exc:  # noqa: BLE001 - a bug in the fit must not kill the app; shown
                msg = f"Auto-fit failed: {type(exc).__name__}: {exc}"
                self.post(lambda: self._finish(on_done, msg))
            else:
                self.post(lambda: self._finish(on_done, None, target, result))

        threading.Thread(target=work, name="o3dface-autofit", daemon=True).start()
        return True

    def _finish(self, on_done, message, target=None, result=None):
        """Main thread."""
        from o3dface.correspondence import CorrespondenceError

        if result is not None:
            try:
                message = apply_fit_result(target, result)
            except (CorrespondenceError, ValueError) as exc:
                message = f"Auto-fit {target.name}: {exc}"
        self.running = None
        self.progress_text = ""
        on_done(message)
