"""docs/video-people.png: the performer choice on the stage clip (scripts/people_clips.py).

    python scripts/render_people.py [--out docs/video-people.png] [--frames 90]

One frame of each shot, the face the tracker follows (`--face auto`) boxed green, every other
face found boxed red, and under them `o3dface faces --preview`'s sheet of the people found.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))


def render(T=90):
    import cv2

    import make_test_videos as mv
    import people_clips as pc

    from o3dface.capture import Frame
    from o3dface.tracking import FaceTracker, faces, people

    video, truth = pc.make_people_clip("stage", T, mv.sample_colour_frames(frames=1))
    found = people.scan(FaceTracker(), video)
    tr = FaceTracker()
    tr.select_face(identity=people.choose(found))
    res = [tr.process(Frame(color=f, index=i, timestamp=i / 30)) for i, f in enumerate(video)]
    picks = [next(i for i, t in enumerate(truth) if t["shot"] == s) + 4 for s in range(4)]
    tiles = []
    for i in picks:
        img = video[i].copy()
        for _, lm in FaceTracker()._candidates(img, tiles=True):
            followed = res[i].ok and faces.same_place(lm, res[i].landmarks_px)
            (x0, y0), (x1, y1) = lm[:, :2].min(0).astype(int), lm[:, :2].max(0).astype(int)
            cv2.rectangle(img, (x0 - 4, y0 - 4), (x1 + 4, y1 + 4), (40, 220, 60) if followed else (230, 40, 40), 3)
        cv2.putText(img, f"shot {truth[i]['shot']}: " + (f"followed ({res[i].face_px:.0f} px)" if res[i].ok else
                    res[i].reason), (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2, cv2.LINE_AA)
        tiles.append(cv2.resize(img, (320, 180), interpolation=cv2.INTER_AREA))
    strip = np.concatenate([np.concatenate(tiles[:2], 1), np.concatenate(tiles[2:], 1)], 0)
    sheet = people.contact_sheet(found)
    pad = np.full((sheet.shape[0], strip.shape[1], 3), 32, np.uint8)
    pad[:, :sheet.shape[1]] = sheet
    return np.concatenate([strip, pad], 0)


def main(argv=None):
    import cv2

    from o3dface import atomic

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "video-people.png"))
    ap.add_argument("--frames", type=int, default=90)
    args = ap.parse_args(argv)
    ok, png = cv2.imencode(".png", cv2.cvtColor(render(args.frames), cv2.COLOR_RGB2BGR))
    atomic.write_bytes(args.out, png.tobytes())
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
