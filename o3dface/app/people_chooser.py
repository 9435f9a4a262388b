"""The People section (issue 20): who was found in the clip, and a click to follow another.

`PeopleChoice` is the plain logic (tests drive it without a window): once the app's tracked
source (o3dface.app.sources.TrackedRecording) has looked, it holds the same list `o3dface faces`
prints (P1, P2, ... by o3dface.tracking.people.scan: P1 the performer chosen as a person
would), the rows the panel shows (ID, seconds on screen, shots, 'performer' on the followed
one) and, on a choice, the new source. The tracker follows one person from the first frame
(its identity is checked from the start, its filter and neutral are that person's), so choosing
another restarts the tracked source with face=Pn from the first frame, with the list already
found (no second scan); the status line says so.

`PeopleChooser` is mixed into the window (o3dface.app.retarget_app.RetargetApp); the window
provides `window`, `w` (the panel's widgets: `people`, `people_label`, `scrub`, `loop`), `player`,
`people_choice`, `clock`, `model`, `_message`, `_requested`.

Thread role: main thread.
"""

from __future__ import annotations

__all__ = ["PeopleChoice", "PeopleChooser", "person_row", "has_people", "ROWS"]

ROWS = 4          # the list's visible rows (more people: it scrolls)


def person_row(person, followed=False):
    """One line of the list: 'P1  4.2 s  shots 0,2  performer'."""
    shots = ",".join(str(s) for s in person.shots)
    return f"{person.id}  {person.seconds:.1f} s  shots {shots}" + ("  performer" if followed else "")


def has_people(player):
    """Whether `player` lists people: a tracked video or camera, or one given --face auto / Pn
    (the condition of o3dface.tracking.people.follow); the panel has a People section only then."""
    if not hasattr(player, "people"):
        return False
    from o3dface.tracking.people import parse_person

    face = getattr(player, "face", None)
    kind = getattr(getattr(player, "source", None), "kind", "")
    return kind in ("video", "webcam") if face is None else bool(face == "auto" or parse_person(face))


def _restart(path, face, people):
    from .sources import TrackedRecording

    return TrackedRecording(path, face=face, people=people).start()


class PeopleChoice:
    """Who was found, who is followed, and the switch to another person.

    player : the app's player; only one with `people` (a TrackedRecording) has a list.
    make : callable(path, face 'Pn', people) -> a started player (default: a TrackedRecording).
    """

    def __init__(self, player, make=_restart):
        self.player = player
        self.make = make
        self.people = []
        self.looked = False        # the player has looked (its list is final)
        self.switched = False      # another person was chosen (the source restarted)

    @property
    def followed(self):
        """The id of the person the tracker follows ('P1' for auto), or None (nobody listed)."""
        if not self.people:
            return None
        from o3dface.tracking.people import parse_person

        face = getattr(self.player, "face", None)
        return f"P{parse_person(face) or 1}"

    def poll(self):
        """True once, when the player's list has arrived (or it is known there is none)."""
        p = self.player
        if self.looked or not hasattr(p, "people"):
            return False
        if p.people:
            self.people = list(p.people)
        elif not (p.available or p.done):       # follow() runs before the first frame is read
            return False
        self.looked = True
        return True

    def rows(self):
        f = self.followed
        return [person_row(p, p.id == f) for p in self.people]

    def label(self):
        if not hasattr(self.player, "people"):
            return "no tracked recording"
        if not self.looked:
            return "looking for the people in the clip ..."
        if not self.people:
            return "no list here (not a video, or no face found)"
        if self.switched:
            return f"following {self.followed}, tracked again from the first frame"
        n = len(self.people)
        return f"{n} {'person' if n == 1 else 'people'} found; click one to follow"

    def choose(self, index):
        """Follow person `index` of the list: (the new started player, or None when nothing
        changes, and one line for the status)."""
        if not 0 <= int(index) < len(self.people):
            return None, "choose a person of the list"
        pid = self.people[int(index)].id
        if pid == self.followed:
            return None, f"{pid} is already the performer"
        old = self.player
        old.close()              # a camera cannot be opened twice: the old reader goes first
        try:
            new = self.make(old.path, pid, self.people)
        except ValueError as exc:             # SourceError: the clip cannot be read again
            return None, f"cannot follow {pid}: {str(exc).splitlines()[0]}"
        self.player, self.switched = new, True
        return new, f"following {pid}: tracking restarted from the first frame (the tracker follows one person from the start)"


class PeopleChooser:
    """The People section's window side: fill the list when it arrives, swap the player on a click."""

    def _poll_people(self):
        w = self.w
        if "people" not in w or not self.people_choice.poll():
            return
        self._show_people()

    def _show_people(self):
        c, w = self.people_choice, self.w
        w["people"].set_items(c.rows() or ["-"])
        if c.followed is not None:
            w["people"].selected_index = int(c.followed[1:]) - 1
        w["people_label"].text = c.label()
        self.window.set_needs_layout()      # the list's rows changed

    def _on_person(self, value, double_click):
        """A row was clicked (main thread, through `later`)."""
        c = self.people_choice
        index = self.w["people"].selected_index
        player, msg = c.choose(index)
        self._message = msg
        if player is not None:
            self._swap_player(player)
        self._show_people()

    def _swap_player(self, player):
        """Play `player` from its first frame, at the old play state."""
        from o3dface.correspondence.session import PlaybackClock

        playing = self.clock.playing
        self.player = player
        self.clock = PlaybackClock(0, player.fps, loop=self.w["loop"].checked)
        if playing:
            self.clock.play()
        self.w["scrub"].set_limits(0, 1)
        self._requested = (None, None, None)
        self.model.neutral = None           # the neutral was the other person's: the new tracker's comes
        self._neutral_frame = None

    def _people_state(self, rect):
        """The test hook's view of the section (rows, who is followed, the list's rectangle)."""
        c = self.people_choice
        performer = getattr(getattr(self.player, "tracker", None), "performer", None)
        return {"rows": c.rows(), "followed": c.followed, "label": c.label(),
                "face": getattr(self.player, "face", None),
                "performer_x": None if performer is None else float(performer.centre[0]),
                **({"rect": rect(self.w["people"])} if "people" in self.w else {})}
