"""The `o3dface faces` command: the people in a clip, as `retarget --face` numbers them."""

from __future__ import annotations

import argparse
import json
import sys


def _parser():
    ap = argparse.ArgumentParser(prog="o3dface faces", description="list the people in a clip (ID, screen time, "
                                 "shots, frontality, mouth motion); P1 is the performer `--face auto` follows")
    ap.add_argument("clip", nargs="?", help="a video file, image folder or recording (o3dface.capture)")
    ap.add_argument("--camera", metavar="N|FILE", help="a webcam (0, 1, ...) or a video played as one: its first --seconds")
    ap.add_argument("--seconds", type=float, default=None, metavar="S", help="look at the first S seconds only "
                    "(a camera: default 3)")
    ap.add_argument("--every", type=int, default=5, metavar="K", help="search every K-th frame for faces (default 5; "
                    "give retarget's default to get its numbering)")
    ap.add_argument("--preview", metavar="PNG", help="write a thumbnail sheet of the people found")
    ap.add_argument("--json", action="store_true", help="print the list as JSON")
    return ap


def main(argv=None):
    from o3dface.cli import UserError

    args = _parser().parse_args(argv)
    if (args.clip is None) == (args.camera is None):
        raise UserError("give a clip or --camera (one of them)")
    if args.every < 1:
        raise UserError(f"--every must be >= 1, got {args.every}")
    if args.seconds is not None and not 0 < args.seconds < float("inf"):
        raise UserError(f"--seconds must be a positive number, got {args.seconds}")
    from o3dface.tracking.people import contact_sheet, people_in

    name = args.clip if args.camera is None else f"camera:{args.camera}"
    try:
        found = people_in(name, every=args.every, seconds=args.seconds)
    except ValueError as exc:               # SourceError: a missing file, no camera
        raise UserError(str(exc)) from None
    if args.preview:
        import cv2

        from o3dface import atomic

        if not found:
            raise UserError(f"{name}: no face found; no preview written")
        ok, png = cv2.imencode(".png", cv2.cvtColor(contact_sheet(found), cv2.COLOR_RGB2BGR))
        atomic.write_bytes(args.preview, png.tobytes())
    rows = [p.summary() for p in found]
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        if not rows:
            print(f"{name}: no face found")
        else:
            print(f"{'ID':<4} {'seconds':>7} {'shots':<10} {'frontal':>7} {'talk':>7} {'score':>6}  first frame")
            for r in rows:
                print(f"{r['id']:<4} {r['seconds']:>7.2f} {','.join(map(str, r['shots'])):<10} {r['frontal']:>7.2f} "
                      f"{r['talk']:>7.3f} {r['score']:>6.2f}  {r['first_frame']}")
            print("P1 is the performer `retarget --face auto` follows; choose another with --face ID", file=sys.stderr)
    if args.preview:
        print(f"preview: {args.preview}", file=sys.stderr)
    return 0
