"""Test clips of real people (issue 20): photographs whose mouths open and close, cut together.

    python scripts/make_test_videos.py --out videos/      # writes stage.avi and turns.avi too

The people (both photographs are in the public domain; see tests/PROVENANCE.md):
  astronaut  scikit-image's `data.astronaut()` (Eileen Collins, NASA photograph);
  hopper     matplotlib's sample `grace_hopper.jpg` (US Navy photograph);
  profile    the sample performer rendered turned 70 degrees (a render, not a photograph:
             no public-domain profile photograph ships with our dependencies);
  render     the sample performer's first frame, facing the camera, still.
A talking photograph has its lower lip, chin and jaw pulled down by a smooth warp (`open_mouth`),
the gap filled dark: the landmarks see the mouth open and close as in speech.

Clips (640x360, T frames; truth per frame: shot, and per face its `who`, `talking` and `centre`):
  stage  a stage recording as in issue 20: shot 0 wide, the performer (astronaut) small (face
         ~45 px) talking; shot 1 another person in profile; shot 2 the performer facing the
         camera (~95 px) talking; shot 3 the audience, larger (hopper ~170 px and the render
         ~130 px), silent. By size the audience wins; by a person's judgement the astronaut.
  turns  two people talking in turns: a two-shot, astronaut talking, hopper silent; a close-up
         of hopper talking; the two-shot again, hopper then astronaut talking.
"""

from __future__ import annotations

import os
from functools import lru_cache

import numpy as np

W, H = 640, 360

# per photograph: crop (x0, y0, x1, y1) of the source image, and in the crop: face centre, the
# lip line's middle, the mouth's half width and the chin (px), measured once with FaceTracker
PHOTOS = {
    "astronaut": dict(crop=(120, 10, 340, 250), centre=(103.8, 113.5), lip=(102.3, 136.2), half=23.0,
                      chin=166.6, face=107.0),
    "hopper": dict(crop=(100, 40, 440, 440), centre=(166.3, 191.9), lip=(168.5, 236.6), half=36.0,
                   chin=293.4, face=201.0),
}


@lru_cache(maxsize=None)
def photo(name):
    """(h, w, 3) uint8 RGB crop of a photograph (see PHOTOS), read-only."""
    if name == "astronaut":
        from skimage import data

        img = data.astronaut()
    elif name == "hopper":
        import cv2
        import matplotlib

        path = os.path.join(matplotlib.get_data_path(), "sample_data", "grace_hopper.jpg")
        img = cv2.cvtColor(cv2.imread(path), cv2.COLOR_BGR2RGB)
    else:
        raise ValueError(f"unknown photograph {name!r} (known: {', '.join(PHOTOS)})")
    x0, y0, x1, y1 = PHOTOS[name]["crop"]
    out = np.ascontiguousarray(img[y0:y1, x0:x1])
    out.setflags(write=False)
    return out


def open_mouth(img, lip, half, chin, amount):
    """`img` with the mouth opened by `amount` px: below the lip line (lip: (x, y) px), the
    lower lip and chin move down by amount * (1 - (dx / half)^2) (a lens between the mouth's
    corners), falling off linearly to 0 at 1.6x the lip-chin distance below the lip line; the
    gap is the mouth's dark inside."""
    import cv2

    if amount <= 0:
        return img
    h, w = img.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    lx, ly = lip
    L = 1.6 * (chin - ly)
    a = amount * np.clip(1 - ((xs - lx) / half) ** 2, 0, 1)
    src = ys.copy()
    below = (ys >= ly + a) & (ys < ly + L)
    src[below] = ly + (ys[below] - ly - a[below]) / (1 - a[below] / L)
    out = cv2.remap(img, xs, src, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    gap = (ys >= ly) & (ys < ly + a) & (a > 0.5)
    inside = np.array([45, 18, 22], np.float32)
    t = np.clip(a - 0.5, 0, 1.5)[..., None] / 1.5      # soft corners
    out = np.where(gap[..., None], (1 - t) * out + t * inside, out).astype(np.uint8)
    return out


def speech(i, phase=0.0):
    """Mouth opening in [0, 1] at frame i of someone talking: syllables of 6-9 frames."""
    return float(abs(np.sin(np.pi * (i + phase) / 7.3)) * (0.55 + 0.45 * np.sin((i + phase) / 4.1) ** 2))


def _paste_photo(canvas, name, face_px, cx, cy, amount):
    """Paste photograph `name` with its face `face_px` px large, face centre at (cx, cy),
    mouth opened by `amount` (share of the face size), an elliptic feathered edge."""
    import cv2

    P = PHOTOS[name]
    img = open_mouth(photo(name), P["lip"], P["half"], P["chin"], amount * P["face"] * 0.16)
    s = face_px / P["face"]
    small = cv2.resize(img, None, fx=s, fy=s, interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
    h, w = small.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w]
    r = np.hypot((xx - w / 2) / (w / 2), (yy - h / 2) / (h / 2))
    alpha = np.clip((1.0 - r) / 0.15, 0, 1)[..., None]
    x, y = int(round(cx - P["centre"][0] * s)), int(round(cy - P["centre"][1] * s))
    _blend(canvas, small, alpha, x, y)


def _blend(canvas, img, alpha, x, y):
    h, w = img.shape[:2]
    X0, Y0, X1, Y1 = max(0, x), max(0, y), min(canvas.shape[1], x + w), min(canvas.shape[0], y + h)
    if X1 > X0 and Y1 > Y0:
        part, a = img[Y0 - y:Y1 - y, X0 - x:X1 - x], alpha[Y0 - y:Y1 - y, X0 - x:X1 - x]
        canvas[Y0:Y1, X0:X1] = (a * part + (1 - a) * canvas[Y0:Y1, X0:X1]).astype(np.uint8)


@lru_cache(maxsize=None)
def _profile():
    """The sample performer rendered turned 70 degrees (640x480 RGB), once."""
    import make_test_videos as mv

    return mv.other_camera_frames([0], views=((70, 525),))[(70, 525)][0]


def _paste_render(canvas, img, face_px, cx, cy):
    """Paste a sample render (640x480, face ~186 px centred near (322, 220); its grey backdrop
    keyed out) with its face `face_px` large at (cx, cy)."""
    import make_test_videos as mv

    s = face_px / 186.0
    mv.paste(canvas, img, s, int(round(cx - 322 * s)), int(round(cy - 220 * s)))


def people_layers(name, T):
    """Per frame (shot, layers) of clip `name` over T frames (see the module doc); each layer
    {who, face (px), centre [x, y], talking (0-1 mouth opening), and for photographs the frame}."""
    out = []
    f = lambda who, face, cx, cy, talk=0.0: dict(who=who, face=face, centre=[cx, cy], talking=talk)  # noqa: E731
    for i in range(T):
        u = i / T
        if name == "stage":
            if u < 1 / 6:
                out.append((0, [f("astronaut", 45, 250 + 40 * u, 230, speech(i))]))
            elif u < 0.3:
                out.append((1, [f("profile", 150, 330, 170)]))
            elif u < 0.69:
                out.append((2, [f("astronaut", 95, 300, 160, speech(i))]))
            else:
                j = i % 3
                out.append((3, [f("hopper", 170, 190 + j, 180), f("render", 130, 470 - j, 190)]))
        elif name == "turns":
            if u < 1 / 3:
                out.append((0, [f("astronaut", 100, 200, 170, speech(i)), f("hopper", 100, 450, 170)]))
            elif u < 0.6:
                out.append((1, [f("hopper", 150, 320, 170, speech(i, 2.0))]))
            else:
                a_talks = u >= 0.8
                out.append((2, [f("astronaut", 100, 200, 170, speech(i) if a_talks else 0.0),
                                f("hopper", 100, 450, 170, 0.0 if a_talks else speech(i, 2.0))]))
        else:
            raise ValueError(f"unknown people clip '{name}' (known: stage, turns)")
    return out


SEEDS = {"stage": (11, 12, 13, 14), "turns": (21, 22, 23)}


def make_people_clip(name, T, frames=None):
    """(list of (360, 640, 3) uint8 RGB frames, truth list of {shot, layers}) of clip `name`;
    `frames` (sample colour frames) gives the 'render' its face (default: a still render)."""
    import make_test_videos as mv

    layers = people_layers(name, T)
    bgs = {k: mv.background(seed) for k, seed in enumerate(SEEDS[name])}
    if name == "turns":
        bgs[2] = bgs[0]                 # the two-shot again: the same set
    still = frames[0] if frames else mv.sample_colour_frames(frames=1)[0]
    video, truth = [], []
    for shot, lay in layers:
        img = bgs[shot].copy()
        for L in lay:
            cx, cy = L["centre"]
            if L["who"] in PHOTOS:
                _paste_photo(img, L["who"], L["face"], cx, cy, L["talking"])
            else:
                _paste_render(img, _profile() if L["who"] == "profile" else still, L["face"] * 186 / 160, cx, cy)
        video.append(img)
        truth.append({"shot": shot, "layers": lay})
    return video, truth


def who(truth_frame, landmarks_px):
    """The `who` of the truth layer whose face centre is nearest the landmarks' centre."""
    import make_test_videos as mv

    return truth_frame["layers"][mv.who_is_at(truth_frame, np.asarray(landmarks_px)[:, :2].mean(0))]["who"]


def choice_results(results, truth, performer):
    """Per-clip performer-choice figures from TrackResults (one per clip frame): performer
    frames (the truth has `performer` in view), of those retargeted (tracked on the performer),
    and wrong-person frames (tracked on anyone else)."""
    seen = [any(L["who"] == performer for L in t["layers"]) for t in truth]
    on = [r.ok and who(t, r.landmarks_px) == performer for r, t in zip(results, truth)]
    wrong = [r.ok and who(t, r.landmarks_px) != performer for r, t in zip(results, truth)]
    return {"performer": performer, "performer_frames": int(sum(seen)),
            "retargeted": int(sum(o and s for o, s in zip(on, seen))), "wrong_person_frames": int(sum(wrong))}


def measure_people(out, T=90, log=print):
    """Write stage.avi and turns.avi to `out`, run `o3dface retarget` on each (--face auto, and
    each person `o3dface faces` lists), and print per run: the person followed, frames
    retargeted / that person's frames, wrong-person frames (frames.csv: the head's position
    projected into the image, nearest face of the truth)."""
    import csv
    import json
    import subprocess
    import sys
    from pathlib import Path

    import make_test_videos as mv

    from o3dface.tracking.geometry import default_intrinsics

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    K = default_intrinsics(W, H)
    log("clip | --face | followed | retargeted / its frames | wrong-person frames")
    for name in ("stage", "turns"):
        video, truth = make_people_clip(name, T)
        mv.write_video(out / f"{name}.avi", video)
        listed = json.loads(subprocess.run([sys.executable, "-m", "o3dface", "faces", str(out / f"{name}.avi"), "--json"],
                                           capture_output=True, text=True, check=True).stdout)
        for face in ["auto"] + [p["id"] for p in listed]:
            run = out / f"{name}-{face}"
            done = subprocess.run([sys.executable, "-m", "o3dface", "retarget", "--recording", str(out / f"{name}.avi"),
                                   "--target", "target-a", "--out", str(run), "--formats", "csv", "--face", face,
                                   "--quiet"], capture_output=True, text=True)
            if done.returncode:
                log(f"{name} | {face} | - | 0 (retarget: {done.stderr.strip().splitlines()[-1][:120]}) | 0")
                continue
            rows = list(csv.DictReader(open(run / "frames.csv")))
            whos = []
            for r, t in zip(rows, truth):
                if r["ok"] not in ("1", "True"):
                    whos.append(None)
                    continue
                X = np.array([float(r["tx_mm"]), float(r["ty_mm"]), float(r["tz_mm"])])
                xy = (K @ X)[:2] / X[2]
                whos.append(t["layers"][mv.who_is_at(t, xy)]["who"])
            followed = max(set(w for w in whos if w), key=whos.count) if any(whos) else None
            seen = sum(any(L["who"] == followed for L in t["layers"]) for t in truth)
            got = sum(w == followed for w in whos)
            wrong = sum(w is not None and w != followed for w in whos)
            log(f"{name} | {face} | {followed} | {got} / {seen} | {wrong}")
