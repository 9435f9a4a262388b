"""The app's logic without a window: the correspondence picking session and the playback clock.

`PickingSession` edits one target's `Correspondences` (o3dface.correspondence): select a
point, pick its source and/or target vertex, clear, undo / redo, auto-suggest the rest from a
few picked pairs (suggestions stay marked until accepted or re-picked), save / load JSON,
import / export MeshLab .pp. Every change is written atomically to an autosave file, so a
crash or kill loses no pick.

    s = PickingSession(c, source=(Vs, Fs), target=(Vt, Ft), autosave_path=p)
    s.select("nose_tip"); s.pick_target(1234); s.undo(); s.redo()
    s.suggest(); s.accept_all(); s.save("mine.json")

`PlaybackClock` turns wall-clock time into a frame index: play / pause / step / seek / loop
at the recording's rate. Time comes from an injectable clock so tests drive it exactly.

Thread role: both are plain objects for the main (GUI) thread; neither touches widgets.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from . import files as corr
from .suggest import suggest as _suggest

__all__ = ["PickingSession", "PlaybackClock", "autosave_path_for", "suggested_from_meta", "STATUS"]

STATUS = ("unpicked", "picked", "suggested")
MAX_UNDO = 500


def autosave_path_for(path):
    """The autosave file that belongs to a correspondence file: <stem>.autosave.json beside it."""
    path = Path(path)
    return path.with_name(path.stem + ".autosave.json")


class PickingSession:
    """Editing state for one target's 38 correspondences.

    c : Correspondences.  source, target : (V, F) meshes (V (n, 3) float, F (m, 3) int) used
    for positions in saved files, for auto-suggest and for .pp import/export.
    autosave_path : file written (atomically) after every change, or None.
    on_change : callable(session) called after every change (e.g. to refresh the view).
    """

    def __init__(self, c, source, target, autosave_path=None, on_change=None, suggested=()):
        self.source = (np.asarray(source[0], np.float64), np.asarray(source[1], np.int64))
        self.target = (np.asarray(target[0], np.float64), np.asarray(target[1], np.int64))
        corr.check_target(c, self.target)
        self.c = c
        self.suggested = frozenset(int(i) for i in suggested)
        self.selected = 0
        self.autosave_path = Path(autosave_path) if autosave_path else None
        self.on_change = on_change
        self._undo, self._redo = [], []
        self.dirty = False

    # ---- reading -------------------------------------------------------------------------
    def __len__(self):
        return len(self.c)

    @property
    def names(self):
        return self.c.names

    @property
    def n_picked(self):
        """Points with a target vertex that is not an unaccepted suggestion."""
        return int(self.c.picked.sum()) - len(self.suggested)

    @property
    def progress(self):
        """'N / 38' (suggestions not yet accepted do not count)."""
        return f"{self.n_picked} / {len(self.c)}"

    def status(self, i):
        """'unpicked' | 'picked' | 'suggested' for point i (index or name)."""
        i = self._index(i)
        if self.c.target_vertices[i] < 0:
            return "unpicked"
        return "suggested" if i in self.suggested else "picked"

    def _index(self, i):
        if isinstance(i, str):
            return self.c.index(i)
        i = int(i)
        if not 0 <= i < len(self.c):
            raise corr.CorrespondenceError(f"no control point {i} (there are {len(self.c)})")
        return i

    # ---- editing -------------------------------------------------------------------------
    def _push(self, c, suggested=None):
        """Make one undoable step; a step that changes nothing is not recorded (returns False)."""
        suggested = self.suggested if suggested is None else frozenset(suggested)
        if c == self.c and suggested == self.suggested:
            return False
        self._undo.append((self.c, self.suggested))
        del self._undo[:-MAX_UNDO]
        self._redo.clear()
        self.c, self.suggested = c, suggested
        self._changed()
        return True

    def _step(self, frm, to):
        """Move from one stack to the other, selecting the first point the step changes
        (so each undo / redo shows its change on the selected marker)."""
        before = (self.c, self.suggested)
        self.c, self.suggested = frm.pop()
        to.append(before)
        changed = _changed_points(before, (self.c, self.suggested))
        if changed:
            self.selected = changed[0]
        self._changed()
        return True

    def changed_by_undo(self):
        """Indices of the points the next undo would change ([] when there is nothing to undo)."""
        return _changed_points((self.c, self.suggested), self._undo[-1]) if self._undo else []

    def _changed(self):
        self.dirty = True
        if self.autosave_path is not None:
            self._write(self.autosave_path)
        if self.on_change is not None:
            self.on_change(self)

    def select(self, i):
        self.selected = self._index(i)
        return self.selected

    def select_next_unpicked(self):
        """Move the selection to the next point with no target (wrapping); returns it or None."""
        n = len(self.c)
        for k in range(1, n + 1):
            j = (self.selected + k) % n
            if self.status(j) != "picked":
                self.selected = j
                return j
        return None

    def pick_target(self, vertex, i=None):
        """Match point i (default: the selected one) to target vertex `vertex`.

        A vertex already used by another point is taken from it (that point becomes unpicked).
        """
        i = self.selected if i is None else self._index(i)
        vertex = int(vertex)
        if not 0 <= vertex < len(self.target[0]):
            raise corr.CorrespondenceError(f"target vertex {vertex} is out of range (0..{len(self.target[0]) - 1})")
        c = self.c
        for j in np.flatnonzero(c.target_vertices == vertex):
            if j != i:
                c = c.with_target(int(j), -1)
        return self._push(c.with_target(i, vertex), self.suggested - {i})

    def pick_source(self, vertex, i=None):
        """Move point i's source vertex (on the 468-vertex tracking mesh)."""
        i = self.selected if i is None else self._index(i)
        vertex = int(vertex)
        if not 0 <= vertex < len(self.source[0]):
            raise corr.CorrespondenceError(f"source vertex {vertex} is out of range (0..{len(self.source[0]) - 1})")
        return self._push(self.c.with_source(i, vertex))

    def clear(self, i=None):
        """Unpick point i's target (default: the selected one)."""
        i = self.selected if i is None else self._index(i)
        return self._push(self.c.with_target(i, -1), self.suggested - {i})

    def clear_all(self):
        """Unpick every target."""
        return self._push(_with_targets(self.c, np.full(len(self.c), -1, np.int64)), ())

    def suggest(self, min_pairs=4):
        """Fill the unpicked points from the picked ones (marked 'suggested'); returns how many."""
        fixed = np.flatnonzero(self.c.picked)
        fixed = [int(i) for i in fixed if int(i) not in self.suggested]
        base = _with_targets(self.c, np.where(np.isin(np.arange(len(self.c)), fixed), self.c.target_vertices, -1))
        new = _suggest(base, source=self.source, target=self.target, min_pairs=min_pairs)
        proposed = {i for i in range(len(self.c)) if i not in fixed}
        self._push(new, proposed)
        return len(proposed)

    def apply_fit(self, fitted):
        """Take an automatic fit's target vertices as suggestions for every point that is not
        picked by hand (points the fit could not place, target -1, stay as they are); one
        undoable step; a dense list in the fit (where Correspondences has one) comes along.
        fitted : Correspondences for this target. Returns how many were suggested.
        """
        if fitted.names != self.c.names:
            raise corr.CorrespondenceError(f"the fit has other control points ({len(fitted)}) than this session "
                                           f"({len(self.c)})")
        tv = self.c.target_vertices.copy()
        hand = {i for i in range(len(tv)) if tv[i] >= 0 and i not in self.suggested}
        new = set()
        for i in range(len(tv)):
            v = int(fitted.target_vertices[i])
            if i in hand or v < 0 or not 0 <= v < len(self.target[0]):
                continue
            tv[i] = v
            new.add(i)
        used = {}
        for i in sorted(range(len(tv)), key=lambda i: i not in hand):   # a vertex once: hand picks win
            if tv[i] < 0:
                continue
            if tv[i] in used:
                tv[i] = -1
                new.discard(i)
            else:
                used[tv[i]] = i
        c = _with_targets(self.c, tv)
        if getattr(fitted, "dense", None) and hasattr(c, "dense"):     # dense driving (issue 9)
            from dataclasses import replace

            c = replace(c, dense=fitted.dense)
        self._push(c, (self.suggested - hand) | new)
        return len(new)

    def accept(self, i=None):
        i = self.selected if i is None else self._index(i)
        return self._push(self.c, self.suggested - {i})

    def accept_all(self):
        return self._push(self.c, ())

    def undo(self):
        """Undo the last step (selecting the point it changed); False if there is none."""
        return self._step(self._undo, self._redo) if self._undo else False

    def redo(self):
        """Redo the last undone step (selecting the point it changes); False if there is none."""
        return self._step(self._redo, self._undo) if self._redo else False

    @property
    def can_undo(self):
        return bool(self._undo)

    @property
    def can_redo(self):
        return bool(self._redo)

    # ---- files ---------------------------------------------------------------------------
    def _doc_c(self):
        meta = dict(self.c.meta)
        meta["suggested"] = [self.c.names[i] for i in sorted(self.suggested)]
        return _with_meta(self.c, meta)

    def _write(self, path):
        return corr.save_correspondences(path, self._doc_c(), source=self.source, target=self.target)

    def save(self, path):
        """Write the correspondences as JSON (atomic); the autosave then follows this file."""
        out = self._write(path)
        self.autosave_path = autosave_path_for(path)
        self._write(self.autosave_path)
        self.dirty = False
        return out

    def load(self, path):
        """Replace the points with a file's (refused if made for another target); undoable."""
        c = corr.load_correspondences(path, target=self.target, source=self.source)
        self._check_names(c, path)
        return self._push(c, suggested_from_meta(c))

    def _check_names(self, c, path):
        if c.names != self.c.names:
            raise corr.CorrespondenceError(f"{path}: has other control points ({len(c)}) than this session ({len(self.c)})")

    def import_pp(self, path, side="target"):
        from . import pp as meshlab_pp

        mesh = self.target if side == "target" else self.source
        c = meshlab_pp.import_pp(path, self.c, mesh, side=side)
        changed = {i for i in range(len(c)) if c.target_vertices[i] != self.c.target_vertices[i]}
        return self._push(c, self.suggested - changed)

    def export_pp(self, path, side="target", mesh_name=""):
        from . import pp as meshlab_pp

        return meshlab_pp.export_pp(path, self.c, self.target if side == "target" else self.source,
                                    side=side, mesh_name=mesh_name)

    @classmethod
    def open(cls, path, source, target, on_change=None):
        """A session for a correspondence file, restoring its autosave when that is newer.

        Returns (session, note): note is a sentence for the user, or None.
        """
        path = Path(path)
        auto = autosave_path_for(path)
        note = None
        target_mesh = (np.asarray(target[0], np.float64), np.asarray(target[1], np.int64))
        c = corr.load_correspondences(path, target=target_mesh, source=source)
        if auto.exists() and auto.stat().st_mtime > path.stat().st_mtime:
            try:
                ca = corr.load_correspondences(auto, target=target_mesh, source=source)
            except corr.CorrespondenceError as exc:
                note = f"ignored an unreadable autosave ({exc})"
            else:
                if ca != c or suggested_from_meta(ca) != suggested_from_meta(c):
                    note = f"restored unsaved picks from {auto.name} ({ca.n_picked} / {len(ca)} picked)"
                c = ca
        s = cls(c, source, target, autosave_path=auto, on_change=on_change, suggested=suggested_from_meta(c))
        s.dirty = note is not None
        return s, note


def _with_targets(c, tv):
    from dataclasses import replace

    return replace(c, target_vertices=np.asarray(tv, np.int64).copy())


def _with_meta(c, meta):
    from dataclasses import replace

    return replace(c, meta=meta)


def _changed_points(a, b):
    """Indices whose target, source or suggested status differ between two (c, suggested) states."""
    (ca, sa), (cb, sb) = a, b
    diff = (np.asarray(ca.target_vertices) != np.asarray(cb.target_vertices)) | \
        (np.asarray(ca.source_vertices) != np.asarray(cb.source_vertices))
    return sorted(set(np.flatnonzero(diff).tolist()) | set(sa ^ sb))


def suggested_from_meta(c):
    """frozenset of point indices marked as unaccepted suggestions in a file's meta."""
    names = (c.meta or {}).get("suggested") or []
    return frozenset(c.names.index(n) for n in names if n in c.names and c.target_vertices[c.names.index(n)] >= 0)


class PlaybackClock:
    """Frame index of a recording played at `fps`: play / pause / step / seek / loop.

    n_frames : frames available (may grow with `set_available` while a recording is read).
    clock : callable returning seconds (default time.monotonic), injectable for tests.
    """

    def __init__(self, n_frames, fps, loop=True, clock=time.monotonic):
        if fps <= 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        self.fps = float(fps)
        self.n_frames = max(int(n_frames), 0)
        self.loop = bool(loop)
        self._clock = clock
        self._playing = False
        self._origin_frame = 0.0
        self._origin_time = clock()

    @property
    def playing(self):
        return self._playing

    def _raw(self, now=None):
        if not self._playing:
            return self._origin_frame
        now = self._clock() if now is None else now
        return self._origin_frame + (now - self._origin_time) * self.fps

    @property
    def frame(self):
        """The current frame index (0 when there are no frames)."""
        if self.n_frames == 0:
            return 0
        f = int(np.floor(self._raw() + 1e-9))
        if f < self.n_frames:
            return max(f, 0)
        if self.loop:
            return f % self.n_frames
        self._set(self.n_frames - 1, playing=False)
        return self.n_frames - 1

    def _set(self, frame, playing):
        self._origin_frame = float(frame)
        self._origin_time = self._clock()
        self._playing = playing

    def play(self):
        if not self._playing:
            f = self.frame
            if not self.loop and f >= self.n_frames - 1:
                f = 0
            self._set(f, True)

    def pause(self):
        self._set(self.frame, False)

    def toggle(self):
        self.pause() if self._playing else self.play()
        return self._playing

    def step(self, k=1):
        """Pause and move k frames (wrapping when looping, else clamped)."""
        f = self.frame + int(k)
        if self.n_frames:
            f = f % self.n_frames if self.loop else min(max(f, 0), self.n_frames - 1)
        self._set(f, False)
        return self.frame

    def seek(self, frame):
        """Jump to a frame (clamped); keeps playing if it was."""
        f = min(max(int(frame), 0), max(self.n_frames - 1, 0))
        self._set(f, self._playing)
        return self.frame

    def set_available(self, n_frames):
        """More (or fewer) frames are now available; the position is kept."""
        f = self.frame
        self.n_frames = max(int(n_frames), 0)
        if f >= self.n_frames:
            self._set(max(self.n_frames - 1, 0), self._playing)
