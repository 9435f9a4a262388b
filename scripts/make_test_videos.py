"""Test videos for the colour-only tracker, made from the sample recording's colour frames.

    python scripts/make_test_videos.py --out videos/ [--frames N] [--recording R]
    python scripts/make_test_videos.py --small-recording small/ [--scale 0.26]
    python scripts/make_test_videos.py --measure

Writes four short 640x360 MJPG .avi clips and truth.json beside them:
  small.avi        the sample performer composited small (face about 48 px: the larger side
                   of its landmark box) on a busy scene, drifting slowly across it;
  two.avi          two copies of the performer side by side: the larger (face ~110 px) on the
                   left, a smaller one (~63 px) on the right playing the recording backwards;
  cut.avi          shot 1 the performer at ~160 px; cut to shot 2, another person (scikit-image's
                   astronaut photograph) alone; cut to shot 3, the performer small (~63 px) in
                   another place on another background (a zoom and position jump);
  other_first.avi  the other person alone first, then the performer joins beside them, larger.
  stage.avi, turns.avi  real photographs (scikit-image's astronaut, matplotlib's Grace Hopper)
                   with their mouths opening and closing, cut as a stage recording is, and two
                   people talking in turns: scripts/people_clips.py (issue 20).
truth.json holds, per clip and frame, the shot number and where each face was pasted
(`layers`: who, the sample frame shown, scale, x, y of the pasted frame's top-left corner), so a
test maps the sample's own landmarks into the clip.

--small-recording writes the whole sample recording composited small (face ~48 px in 640x360)
as a recording folder with ground truth: its depth pasted the same way and the intrinsics of
the camera that such an image is (focal length times the scale, principal point moved), so
`o3dface evaluate tracking --recording small/ --color-only` measures a small face as it does
the sample. --measure prints the figures of .notes/issue-13.md: detection rate and time by
face size with and without tiles, and the shape offset a cut to another framing leaves.

The functions (`make_clip(name, frames, other)`, `composite`, ...) build the same clips in
memory for the tests (tests/conftest.py), from any list of sample colour frames.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))   # this checkout's o3dface, not an installed one
sys.path.insert(0, str(ROOT / "scripts"))   # people_clips.py beside this file

W, H = 640, 360
# the sample's face (landmark box ~186 px, its larger side) -> faces of ~48, 112, 63, 158 px
SMALL, LARGE, MEDIUM, SHOT = 0.26, 0.6, 0.34, 0.85
OTHER_BOX = (120, 10, 340, 250)   # x0, y0, x1, y1 of the astronaut's head in her 512x512 photo


def background(seed, width=W, height=H):
    """(height, width, 3) uint8 RGB: a seeded 'scene' (a colour gradient, blocks, noise)."""
    rng = np.random.default_rng(seed)
    c0, c1 = rng.integers(40, 220, 3), rng.integers(40, 220, 3)
    t = np.linspace(0, 1, width)[None, :, None]
    img = (c0 * (1 - t) + c1 * t) * np.ones((height, 1, 1))
    for _ in range(12):
        x, y = rng.integers(0, width), rng.integers(0, height)
        w, h = rng.integers(20, 160), rng.integers(20, 120)
        img[y:y + h, x:x + w] = rng.integers(0, 256, 3)
    img += rng.normal(0, 6, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def paste(canvas, img, scale, x, y, key=True):
    """Paste `img` ((h, w, 3) uint8) resized by `scale` into `canvas` (in place) with its
    top-left corner at (x, y) pixels (clipped at the canvas edges); returns canvas. key: leave
    out the sample's flat light-grey backdrop (the scene shows through)."""
    import cv2

    h, w = img.shape[:2]
    nw, nh = max(1, int(round(w * scale))), max(1, int(round(h * scale)))
    small = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    X0, Y0 = max(0, x), max(0, y)
    X1, Y1 = min(canvas.shape[1], x + nw), min(canvas.shape[0], y + nh)
    if X1 > X0 and Y1 > Y0:
        part = small[Y0 - y:Y1 - y, X0 - x:X1 - x]
        # the sample's flat grey backdrop is replaced by the scene: keep only the rendered head
        grey = np.zeros(part.shape[:2], bool)
        if key:
            grey = (np.abs(part.astype(np.int16) - part.mean(2, keepdims=True)).max(2) < 6) & (part.mean(2) > 150)
        region = canvas[Y0:Y1, X0:X1]
        region[~grey] = part[~grey]
    return canvas


def composite(bg, layers, frames, other):
    """One clip frame: copy of `bg` with each layer pasted. layers : list of dicts
    {who: 'performer'|'other', frame: sample frame index, scale, x, y}."""
    out = bg.copy()
    for L in layers:
        img = frames[L["frame"]] if L["who"] == "performer" else other
        paste(out, img, L["scale"], L["x"], L["y"], key=L["who"] == "performer")
    return out


def other_face():
    """(240, 220, 3) uint8 RGB: the astronaut's head and shoulders (scikit-image's photo), on
    a flat grey-free crop (it is pasted whole)."""
    from skimage import data

    x0, y0, x1, y1 = OTHER_BOX
    return np.ascontiguousarray(data.astronaut()[y0:y1, x0:x1])


def _place(scale, cx, cy):
    """Top-left corner that puts the sample frame's face centre (~(322, 220) in 640x480) at (cx, cy)."""
    return int(round(cx - 322 * scale)), int(round(cy - 220 * scale))


def clip_layers(name, T):
    """Per-frame (shot, layers) of clip `name` for a sample of T frames (see the module doc)."""
    out = []
    for i in range(T):
        if name == "small":
            x, y = _place(SMALL, 200 + 200 * i / max(T - 1, 1), 200)
            out.append((0, [dict(who="performer", frame=i, scale=SMALL, x=x, y=y)]))
        elif name == "two":
            xa, ya = _place(LARGE, 190, 180)
            xb, yb = _place(MEDIUM, 470, 200)
            out.append((0, [dict(who="performer", frame=i, scale=LARGE, x=xa, y=ya),
                            dict(who="performer", frame=T - 1 - i, scale=MEDIUM, x=xb, y=yb)]))
        elif name == "cut":
            a, b = T // 2, T // 2 + max(T // 6, 4)
            if i < a:
                x, y = _place(SHOT, 320, 175)
                out.append((0, [dict(who="performer", frame=i, scale=SHOT, x=x, y=y)]))
            elif i < b:
                out.append((1, [dict(who="other", frame=i, scale=0.9, x=220 + (i % 3), y=60)]))
            else:
                x, y = _place(MEDIUM, 150, 220)
                out.append((2, [dict(who="performer", frame=i, scale=MEDIUM, x=x, y=y)]))
        elif name == "other_first":
            k = max(T // 4, 6)
            lay = [dict(who="other", frame=i, scale=0.55, x=470 + (i % 3), y=120)]
            if i >= k:
                x, y = _place(LARGE, 220, 180)
                lay.append(dict(who="performer", frame=i - k, scale=LARGE, x=x, y=y))
            out.append((0, lay))
        else:
            raise ValueError(f"unknown test clip '{name}' (known: {', '.join(CLIPS)})")
    return out


def layer_centre(layer):
    """(x, y) pixels: where the pasted face's centre lies in the clip."""
    if "centre" in layer:
        return tuple(layer["centre"])
    s = layer["scale"]
    if layer["who"] == "performer":
        return layer["x"] + 322 * s, layer["y"] + 220 * s
    return layer["x"] + 105 * s, layer["y"] + 110 * s


def who_is_at(truth_frame, xy):
    """Index of the layer of a truth frame whose face centre is nearest `xy`."""
    d = [np.hypot(*(np.array(layer_centre(L)) - xy)) for L in truth_frame["layers"]]
    return int(np.argmin(d))


CLIPS = ("small", "two", "cut", "other_first")
BACKGROUNDS = {"small": (1,), "two": (2,), "cut": (3, 4, 5), "other_first": (6,)}
PEOPLE_CLIPS = ("stage", "turns")          # real photographs, people.py (issue 20)


def make_clip(name, frames, other=None):
    """(list of (H, W, 3) uint8 RGB frames, truth list of {shot, layers}) of clip `name`
    from the sample colour frames `frames` (list of (480, 640, 3) uint8 RGB)."""
    if name in PEOPLE_CLIPS:
        from people_clips import make_people_clip

        return make_people_clip(name, len(frames), frames)
    other = other_face() if other is None else other
    seeds = BACKGROUNDS[name]
    bgs = {s: background(seed) for s, seed in enumerate(seeds)}
    video, truth = [], []
    for shot, layers in clip_layers(name, len(frames)):
        video.append(composite(bgs[shot], layers, frames, other))
        truth.append({"shot": shot, "layers": layers})
    return video, truth


def sample_colour_frames(recording=None, frames=None):
    """The colour frames of a recording (default: the cached sample) as RGB uint8 arrays."""
    from o3dface.capture import open_source
    from o3dface.sample.recording import ensure_sample_recording

    out = []
    for f in open_source(str(recording or ensure_sample_recording())):
        out.append(f.color)
        if frames and len(out) >= frames:
            break
    return out


def write_video(path, frames, fps=30.0):
    """Write RGB frames as an MJPG .avi (OpenCV)."""
    import cv2

    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (frames[0].shape[1], frames[0].shape[0]))
    if not vw.isOpened():
        raise RuntimeError(f"{path}: OpenCV cannot write MJPG video here")
    for f in frames:
        vw.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    vw.release()


def make_small_recording(out, recording=None, scale=SMALL, centre=(320, 200), seed=1):
    """Write the sample recording composited small as a recording folder (see the module doc)."""
    import cv2

    from o3dface.capture.folder import read_intrinsic_json, write_intrinsic_json
    from o3dface.sample.recording import ensure_sample_recording

    rec = Path(recording or ensure_sample_recording())
    out = Path(out)
    (out / "color").mkdir(parents=True, exist_ok=True)
    (out / "depth").mkdir(exist_ok=True)
    K, (w, h), extras = read_intrinsic_json(rec / "intrinsic.json")
    x, y = _place(scale, *centre)
    bg = background(seed)
    for c in sorted((rec / "color").glob("*.jpg")):
        rgb = cv2.cvtColor(cv2.imread(str(c)), cv2.COLOR_BGR2RGB)
        img = paste(bg.copy(), rgb, scale, x, y)
        depth = cv2.imread(str(rec / "depth" / (c.stem + ".png")), cv2.IMREAD_UNCHANGED)
        d = cv2.resize(depth, (int(round(w * scale)), int(round(h * scale))), interpolation=cv2.INTER_NEAREST)
        D = np.zeros((H, W), np.uint16)
        X0, Y0, X1, Y1 = max(0, x), max(0, y), min(W, x + d.shape[1]), min(H, y + d.shape[0])
        D[Y0:Y1, X0:X1] = d[Y0 - y:Y1 - y, X0 - x:X1 - x]
        cv2.imwrite(str(out / "color" / c.name), cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 95])
        cv2.imwrite(str(out / "depth" / (c.stem + ".png")), D)
    # the camera this image is: pixel centres map as x' = (x + 0.5) s - 0.5 + offset
    K2 = K.copy()
    K2[0, 0], K2[1, 1] = K[0, 0] * scale, K[1, 1] * scale
    K2[0, 2], K2[1, 2] = (K[0, 2] + 0.5) * scale - 0.5 + x, (K[1, 2] + 0.5) * scale - 0.5 + y
    write_intrinsic_json(out / "intrinsic.json", K2, W, H, **extras)
    with np.load(rec / "ground_truth.npz") as gt:
        np.savez(out / "ground_truth.npz", **{k: (K2 if k == "intrinsics" else gt[k]) for k in gt.files})
    return out


def measure(log=print, parts=("detection", "framing", "camera")):
    """The detection and shot-offset figures (see the module doc); prints tables."""
    import time

    import cv2

    from o3dface.capture import Frame
    from o3dface.controls import source_vertices
    from o3dface.tracking import FaceTracker, faces
    from o3dface.tracking.models import FaceDetector

    cv2.setNumThreads(1)
    fr = sample_colour_frames(frames=80)
    side = faces.face_px(FaceTracker().detect(fr[0]))
    det = FaceDetector(0.5)
    rng = np.random.default_rng(0)
    modes = ("full", 128, 192, 256, 320) if "detection" in parts else ()
    log("detection, sample frames pasted at random places on 10 scenes, 640x360: found / 10, median ms")
    log("face px | " + " | ".join(f"{m} px tiles" if m != "full" else "whole frame" for m in modes))
    for size in (30, 40, 50, 60, 80, 120) if modes else ():
        sc = size / side
        cells = []
        for mode in modes:
            hit, ms = 0, []
            for j in range(10):
                cx, cy = rng.uniform(80, 560), rng.uniform(80, 280)
                x, y = _place(sc, cx, cy)
                img = composite(background(10 + j), [dict(who="performer", frame=6 * j, scale=sc, x=x, y=y)], fr, None)
                t = time.perf_counter()
                d = det(img) if mode == "full" else faces.find_faces(det, img, mode, full=False)
                ms.append((time.perf_counter() - t) * 1e3)
                hit += any(np.hypot((b[0] + b[2]) / 2 - cx, (b[1] + b[3]) / 2 - cy) < 0.5 * size for _, b, _ in d)
            cells.append(f"{hit}/10 {np.median(ms):.1f} ms")
        log(f"{size} | " + " | ".join(cells))
    log("\nshot offset: the sample's frames 0-79 centred (face ~160 px), cut to frames 24-79 in another framing;")
    log("median |displacement in shot 2 - displacement of the same frame in shot 1| over frames 40-79, mm")
    ctrl = source_vertices()
    for sc_b, cx in ((0.26, 150), (0.6, 500), (0.85, 320)) if "framing" in parts else ():
        v = []
        for i in range(80):
            x, y = _place(SHOT, 320, 175)
            v.append(composite(background(3), [dict(who="performer", frame=i, scale=SHOT, x=x, y=y)], fr, None))
        for i in range(24, 80):
            x, y = _place(sc_b, cx, 200)
            v.append(composite(background(4), [dict(who="performer", frame=i, scale=sc_b, x=x, y=y)], fr, None))
        cells = []
        for mode in ("keep", "refit"):
            tr = FaceTracker(neutral_frames=10, shot_neutral=mode)
            res = [tr.process(Frame(color=f, index=i, timestamp=i / 30)) for i, f in enumerate(v)]
            A = np.stack([res[k].displacement[ctrl] for k in range(40, 80)])
            B = np.stack([res[80 + k - 24].displacement[ctrl] for k in range(40, 80)])
            cells.append(f"{mode} {np.median(np.linalg.norm(B - A, axis=2)):.2f}")
        log(f"shot 2 face ~{side * sc_b:.0f} px at x={cx}: " + ", ".join(cells))
    log("the same, shot 2 rendered by another camera (turned about the head, another focal length), both")
    log("shots on scenes (640x480), intrinsics guessed from the image size / given:")
    from o3dface.sample.recording import INTRINSICS

    src = other_camera_frames(range(24, 80)) if "camera" in parts else {}
    bg1, bg2 = background(3, 640, 480), background(4, 640, 480)
    for (yaw, f), shot2 in src.items():
        v = [paste(bg1.copy(), c, 1.0, 0, 0) for c in fr[:80]] + [paste(bg2.copy(), c, 1.0, 0, 0) for c in shot2]
        K2 = INTRINSICS.copy()
        K2[0, 0] = K2[1, 1] = f
        cells = []
        for given in (False, True):
            for mode in ("keep", "refit"):
                tr = FaceTracker(neutral_frames=10, shot_neutral=mode)
                res = [tr.process(Frame(color=c, index=i, timestamp=i / 30,
                                        intrinsics=(INTRINSICS if i < 80 else K2) if given else None))
                       for i, c in enumerate(v)]
                ok = [k for k in range(40, 80) if res[k].ok and res[80 + k - 24].ok]
                A = np.stack([res[k].displacement[ctrl] for k in ok])
                B = np.stack([res[80 + k - 24].displacement[ctrl] for k in ok])
                cells.append(f"{mode} {np.median(np.linalg.norm(B - A, axis=2)):.2f}")
        log(f"camera turned {yaw} deg, focal {f} px (cut seen: {res[80].shot == 1}): guessed " + ", ".join(cells[:2])
            + "; given " + ", ".join(cells[2:]))


def other_camera_frames(frames, views=((25, 525), (0, 900), (-15, 350))):
    """{(yaw deg, focal px): list of 640x480 RGB frames} of the sample's `frames` (indices of
    its script) rendered by other cameras: turned by yaw about the head's centre, at the same
    distance, with another focal length (the sample's is 525 px: 900 shows the face larger)."""
    from o3dface.sample import recording as R
    from o3dface.sample.performer import load_performer

    perf = load_performer()
    script = R.sequence()
    out = {}
    for yaw, f in views:
        K = R.INTRINSICS.copy()
        K[0, 0] = K[1, 1] = f
        c = np.array([0.0, 0.0, R.DISTANCE])
        Ry = R._rot(1, np.radians(yaw))
        rng = np.random.default_rng(1)
        imgs = []
        for i in frames:
            expr, amount, pose, _ = script[i]
            w = perf.weights(expr, amount) if expr != "neutral" else np.zeros(len(perf.all_blendshape_names))
            V = perf.shape(w) @ pose[:3, :3].T + pose[:3, 3]
            imgs.append(R.render_frame((V - c) @ Ry.T + c, perf.F, perf.colors, rng, K=K)[0])
        out[(yaw, f)] = imgs
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="folder for the clips and truth.json")
    ap.add_argument("--frames", type=int, help="use only the first N sample frames")
    ap.add_argument("--recording", help="a recording folder (default: the cached sample)")
    ap.add_argument("--small-recording", metavar="DIR", help="write the sample composited small as a recording")
    ap.add_argument("--scale", type=float, default=SMALL, help="with --small-recording (default %(default)s)")
    ap.add_argument("--measure", nargs="*", choices=("detection", "framing", "camera", "people"),
                    help="print the detection and shot-offset figures (all, or the parts named); people: the "
                         "performer choice of `o3dface retarget` on stage.avi and turns.avi (written to --out)")
    args = ap.parse_args(argv)
    if args.measure is not None and "people" in args.measure:
        from people_clips import measure_people

        measure_people(args.out or "people-clips")
        args.measure.remove("people")
        if not args.measure:
            return 0
    if args.measure is not None:
        measure(parts=args.measure or ("detection", "framing", "camera"))
        return 0
    if args.small_recording:
        print(make_small_recording(args.small_recording, args.recording, args.scale))
        return 0
    if not args.out:
        ap.error("give --out, --small-recording or --measure")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    frames = sample_colour_frames(args.recording, args.frames)
    other = other_face()
    truth = {}
    for name in CLIPS + PEOPLE_CLIPS:
        video, t = make_clip(name, frames, other)
        write_video(out / f"{name}.avi", video)
        truth[name] = t
        print(f"{out / name}.avi: {len(video)} frames {W}x{H}")
    (out / "truth.json").write_text(json.dumps(truth))
    return 0


if __name__ == "__main__":
    sys.exit(main())
