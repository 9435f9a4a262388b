"""What the app's panel does, without a window: small functions the tests call directly.

    msg = import_pp(session, path)            # one line, whatever the file's problem
    button_states(session)                    # {"undo": True, "accept": False, ...}
    wrap_status(text)                         # the status label's lines
    rss_mb(); memory_report(samples)          # the --report-memory figures

Thread role: main thread (pure functions of their arguments, except rss_mb).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["import_pp", "button_states", "wrap_status", "rss_mb", "memory_report"]


def rss_mb():
    """This process's resident memory in MB (Linux /proc; 0 where unavailable)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20
    except (OSError, ValueError):
        return 0.0


def memory_report(samples, warmup_s=60.0):
    """{'samples': [(s, MB)...], 'warmup_s', 'after_warmup_mb', 'end_mb', 'growth_mb',
    'growth_mb_per_min'} from (seconds, RSS MB) samples; growth counts from the first sample at
    or after warmup_s (or the middle sample of a shorter run)."""
    if not samples:
        return {"samples": []}
    t = np.array([s[0] for s in samples], float)
    m = np.array([s[1] for s in samples], float)
    k = int(np.searchsorted(t, warmup_s)) if t[-1] > warmup_s else len(t) // 2
    k = min(k, len(t) - 1)
    span = t[-1] - t[k]
    return {"samples": [list(s) for s in samples], "warmup_s": float(t[k]), "after_warmup_mb": float(m[k]),
            "end_mb": float(m[-1]), "growth_mb": round(float(m[-1] - m[k]), 1),
            "growth_mb_per_min": round(float((m[-1] - m[k]) / span * 60), 1) if span > 0 else None}


def import_pp(session, path):
    """Import a MeshLab .pp file into a PickingSession; returns one line for the user (the
    loader's documented errors, MeshlabPPError, CorrespondenceError and OSError, included)."""
    from o3dface.correspondence import CorrespondenceError
    from o3dface.correspondence.pp import MeshlabPPError

    try:
        changed = session.import_pp(path)
    except (MeshlabPPError, CorrespondenceError) as exc:
        return str(exc).splitlines()[0] if str(exc) else f"{path}: cannot be imported"
    except OSError as exc:
        return f"{path}: cannot be read ({exc.strerror or exc})"
    return f"imported {Path(path).name}" + ("" if changed else " (no change)")


def button_states(s, autofit_running=False):
    """{widget key: enabled} for the picking buttons, so that every enabled button does what it
    says. s : PickingSession."""
    picked = s.status(s.selected)
    hand = s.n_picked
    return {"undo": s.can_undo, "redo": s.can_redo, "clear": picked != "unpicked",
            "clear_all": bool((s.c.target_vertices >= 0).any()), "suggest": hand >= 4 and hand < len(s),
            "accept": picked == "suggested", "accept_all": bool(s.suggested), "autofit": not autofit_running}


def wrap_status(text, width=52, lines=4):
    """A status message wrapped onto at most `lines` lines of `width` characters."""
    import textwrap

    out = textwrap.wrap(text, width) or [""]
    if len(out) > lines:
        out = out[:lines]
        out[-1] = out[-1][: width - 3] + "..."
    return "\n".join(out)
