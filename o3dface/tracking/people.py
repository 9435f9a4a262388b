"""The people in a clip, and which one performs: chosen as a person would choose.

A person watching a clip calls the performer the one who faces the camera, talks and holds the
screen longest, not the largest face of the first shot (issue 20: an audience, larger, in the
last shot took a stage performer's place). `scan` looks at every `every`-th frame, finds every
face (the small-face tiles included), groups them by identity (faces.Identity: landmark shape +
skin appearance; never by size or place) and measures per person:

  seconds  screen time: frames seen x every / fps;
  frontal  median frontality in [0, 1]: where the nose tip lies between the outer eye corners
           (1 centred: facing the camera; 0 at an eye corner: in profile);
  talk     mouth motion: the RMS, within each shot, of the inner-lip gap (landmarks 13-14) over
           the eye-corner distance about its shot mean (a still face ~0.005, speech 0.03-0.1);
  score    seconds x frontal x talk / (talk + TALK): a silent face counts a fraction of a
           talking one (at TALK = 0.01: 0.3 at 0.005, 0.8 at 0.04), a face in profile ~0.

People are numbered P1, P2, ... by score (P1 is the performer `--face auto` takes); the same
clip scanned with the same `every` numbers them the same. `people_in(recording)` is the plain
call the app and `o3dface faces` make; `choose(people, face)` gives the Identity a FaceTracker
follows (`select_face(identity=...)`), re-identified after every cut.

Thread role: a scan runs in one thread with its own FaceTracker (the app's worker).
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass, field

import numpy as np

from o3dface.tracking.faces import Identity, appearance, cut_distance, face_px, frame_signature

__all__ = ["Person", "scan", "follow", "find_performer", "people_in", "choose", "frontality", "mouth_gap", "contact_sheet",
           "parse_person", "TALK"]

TALK = 0.01
THUMB = 96
LOOK_SECONDS = 3.0   # a live source (a camera) is watched this long to choose its performer


def frontality(landmarks_px):
    """Frontality in [0, 1] of a face ((468, 3) px): 1 - 2 |r - 1/2|, r the nose tip's (1)
    position between the outer eye corners (33, 263) along the eye line."""
    P = np.asarray(landmarks_px, np.float64)[:, :2]
    e = P[263] - P[33]
    r = float((P[1] - P[33]) @ e / max(e @ e, 1e-9))
    return float(np.clip(1.0 - 2.0 * abs(r - 0.5), 0.0, 1.0))


def mouth_gap(landmarks_px):
    """The inner-lip gap (landmarks 13-14) over the outer-eye-corner distance (33-263)."""
    P = np.asarray(landmarks_px, np.float64)[:, :2]
    return float(np.linalg.norm(P[13] - P[14]) / max(np.linalg.norm(P[263] - P[33]), 1e-9))


@dataclass
class Person:
    """One person found in a clip (see the module doc for the measures).

    id : 'P1', 'P2', ... by score.  identity : the faces.Identity the tracker follows (from the
    person's largest frontal face).  frames : sampled frame indices where seen.  shots : the
    shots seen in.  face_px : median face size (px).  thumb : (96, 96, 3) uint8 RGB face crop.
    """

    id: str
    identity: Identity
    frames: list
    shots: list
    seconds: float
    frontal: float
    talk: float
    score: float
    face_px: float
    thumb: np.ndarray = field(repr=False)
    sizes: list = field(default_factory=list, repr=False)

    def summary(self):
        """Plain dict (JSON-ready) without the identity and thumbnail."""
        return {"id": self.id, "seconds": round(self.seconds, 2), "frames_seen": len(self.frames),
                "shots": list(self.shots), "first_frame": int(self.frames[0]), "frontal": round(self.frontal, 3),
                "talk": round(self.talk, 4), "score": round(self.score, 3), "face_px": round(self.face_px, 1)}


class _Group:
    def __init__(self, rgb, lm, index, shot):
        self.ref = Identity.of(rgb, lm, index)
        self.best = -1.0
        self.samples = []          # (index, shot, frontal, gap, px)
        self.add(rgb, lm, index, shot)

    def add(self, rgb, lm, index, shot):
        f, px = frontality(lm), face_px(lm)
        self.samples.append((index, shot, f, mouth_gap(lm), px))
        if px * f > self.best:     # the reference: the largest frontal view
            self.best = px * f
            n, colour = self.ref.n, self.ref.colour
            self.ref = Identity.of(rgb, lm, index)
            self.ref.n, self.ref.colour = n, colour
            self.thumb = _crop(rgb, lm)
        self.ref.update(rgb, lm, self.ref.seen)     # appearance: a running mean


def _crop(rgb, lm):
    import cv2

    P = np.asarray(lm)[:, :2]
    c, side = P.mean(0), 1.4 * face_px(lm)
    x0, y0 = c - side / 2
    M = np.array([[THUMB / side, 0, -x0 * THUMB / side], [0, THUMB / side, -y0 * THUMB / side]], np.float64)
    return cv2.warpAffine(rgb, M, (THUMB, THUMB), flags=cv2.INTER_AREA, borderMode=cv2.BORDER_CONSTANT)


def _talk(samples):
    by_shot = {}
    for _, shot, _, gap, _ in samples:
        by_shot.setdefault(shot, []).append(gap)
    dev = [g - np.mean(v) for v in by_shot.values() if len(v) >= 2 for g in v]
    return float(np.sqrt(np.mean(np.square(dev)))) if dev else 0.0


def scan(tracker, frames, every=5, fps=30.0, cut_threshold=0.3):
    """[Person] of a clip, best score first (P1 = the performer).

    tracker : a FaceTracker (its models find the faces; its state is not touched).
    frames : iterable of (H, W, 3) uint8 RGB; every frame's colours count for the cuts, every
    `every`-th is searched for faces. Each face joins the group whose Identity is nearest, if
    under Identity.MATCH (a group at most once per frame), else starts a new one."""
    every = max(int(every), 1)
    groups, shot, prev = [], 0, None
    for i, rgb in enumerate(frames):
        sig = frame_signature(rgb)
        if prev is not None and cut_threshold is not None and cut_distance(sig, prev) > cut_threshold:
            shot += 1
        prev = sig
        if i % every:
            continue
        taken = set()
        found = [lm for _, lm in tracker._candidates(rgb, tiles=True)]
        for lm in sorted(found, key=lambda lm: -face_px(lm)):
            a = appearance(rgb, lm)
            d = [np.inf if k in taken else g.ref.distance(lm, a) for k, g in enumerate(groups)]
            k = int(np.argmin(d)) if d else -1
            if k >= 0 and d[k] < Identity.MATCH:
                groups[k].add(rgb, lm, i, shot)
            else:
                groups.append(_Group(rgb, lm, i, shot))
                k = len(groups) - 1
            taken.add(k)
    people = []
    for g in groups:
        idx = [s[0] for s in g.samples]
        seconds = len(idx) * every / float(fps or 30.0)
        frontal = float(np.median([s[2] for s in g.samples]))
        talk = _talk(g.samples)
        score = seconds * frontal * talk / (talk + TALK)
        people.append(Person("", g.ref, idx, sorted({s[1] for s in g.samples}), seconds, frontal, talk, score,
                             float(np.median([s[4] for s in g.samples])), g.thumb, [s[4] for s in g.samples]))
    people.sort(key=lambda p: (-p.score, -p.seconds, p.frames[0]))
    for n, p in enumerate(people, 1):
        p.id = f"P{n}"
    return people


def find_performer(tracker, frames, every=5, fps=30.0):
    """The performer's Identity (P1 of `scan`), or None when the frames show no face."""
    people = scan(tracker, frames, every, fps)
    return choose(people) if people else None


def people_in(recording, every=5, tracker=None, seconds=None):
    """[Person] of a recording (a path, source name or opened Source): the plain call behind
    `o3dface faces` and the app's list. A live source (a camera) is watched for `seconds`
    (default 3) and scanned from that; SourceError (ValueError) when it cannot be opened."""
    from o3dface.capture import Source, open_source

    if tracker is None:
        from o3dface.tracking import FaceTracker

        tracker = FaceTracker()
    src = recording if isinstance(recording, Source) else open_source(recording)
    try:
        try:
            len(src)
            live = False
        except TypeError:
            live = True
        fps = float(getattr(src, "fps", 30.0) or 30.0)
        limit = (3.0 if seconds is None else float(seconds)) if live else seconds
        colour = (f.color for f in _until(src, limit) if f.color is not None)
        return scan(tracker, colour, every, fps)
    finally:
        if not isinstance(recording, Source):
            src.close()


def follow(tracker, src, face=None, recording=None, seconds=None, every=5):
    """Point `tracker` at the performer of source `src` (before it is read), the one decision
    `retarget` and the app share. face : 'auto' (P1), a person 'Pn', or None: auto for a video
    or a camera (src.kind 'video' / 'webcam'), else nothing is chosen here ('largest', N: the
    tracker's own). A file is scanned through `recording` (its name, opened once more; with
    `seconds`, its first seconds); a live source is read ahead LOOK_SECONDS and scanned.
    Returns (the source to read: src, or a camera's look-ahead that replays those frames,
    [Person]). ValueError when 'Pn' names nobody."""
    auto = face is None and getattr(src, "kind", "") in ("video", "webcam")
    if not (auto or face == "auto" or parse_person(face)):
        return src, []
    try:
        len(src)
        found = people_in(recording, every, tracker, seconds)
    except TypeError:                       # live: the first seconds, then tracked from their start
        from o3dface.capture.camera import Lookahead

        src = Lookahead(src)
        fps = float(getattr(src, "fps", 30.0) or 30.0)
        first = src.head(int(round(LOOK_SECONDS * fps)))
        found = scan(tracker, [f.color for f in first if f.color is not None], every, fps)
    if found or parse_person(face):
        tracker.select_face(identity=choose(found, face))
    return src, found


def _until(src, seconds):
    for f in src:
        if seconds is not None and f.timestamp >= seconds:
            return
        yield f


_ID = re.compile(r"^[Pp]([1-9][0-9]*)$")


def parse_person(text):
    """The person number of an id 'P3' (or 'p3'), else None."""
    m = _ID.match(str(text))
    return int(m.group(1)) if m else None


def choose(people, face="auto"):
    """The Identity to follow (a copy): face 'auto' (or None) P1; an id 'Pn'. ValueError
    naming the people found when there is no such person (or none at all)."""
    if not people:
        raise ValueError("no face was found in the clip: nobody to follow")
    n = 1 if face in (None, "auto") else parse_person(face)
    if n is None:
        raise ValueError(f"a person is chosen by an id P1, P2, ... (o3dface faces lists them), not {face!r}")
    if n > len(people):
        raise ValueError(f"no person {face}: the clip has {', '.join(p.id for p in people)} (o3dface faces lists them)")
    ident = copy.deepcopy(people[n - 1].identity)
    ident.seen = -(10 ** 9)      # not 'recent': the tracker checks identity from its first frame
    return ident


def contact_sheet(people, cols=6):
    """(H, W, 3) uint8 RGB: each person's thumbnail with its id, screen time and score."""
    import cv2

    n = max(len(people), 1)
    cols = min(cols, n)
    rows = (n + cols - 1) // cols
    cell_h = THUMB + 34
    sheet = np.full((rows * cell_h, cols * THUMB, 3), 32, np.uint8)
    for k, p in enumerate(people):
        r, c = divmod(k, cols)
        y, x = r * cell_h, c * THUMB
        sheet[y:y + THUMB, x:x + THUMB] = p.thumb
        for j, text in enumerate((f"{p.id}  {p.seconds:.1f} s", f"shots {','.join(map(str, p.shots))}")):
            cv2.putText(sheet, text, (x + 3, y + THUMB + 13 + 15 * j), cv2.FONT_HERSHEY_SIMPLEX, 0.38,
                        (255, 255, 255), 1, cv2.LINE_AA)
    return sheet
