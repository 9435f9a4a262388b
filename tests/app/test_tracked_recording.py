"""The app's tracked source (o3dface/app/sources.py): a camera (a video looped as one) with the same
performer choice as `retarget` (o3dface.tracking.people.follow)."""

import time

import numpy as np
import pytest


def test_a_camera_in_the_app_follows_the_talking_person(videos, tmp_path):
    pytest.importorskip("matplotlib")
    import people_clips as pc

    from o3dface.app.sources import TrackedRecording

    video, _ = pc.make_people_clip("turns", 45, [videos.sample_colour_frames(frames=1)[0]])
    videos.write_video(tmp_path / "two-shot.avi", video[:15])       # the astronaut talks, on the left
    rec = TrackedRecording(f"camera:{tmp_path / 'two-shot.avi'}").start()
    t0 = time.time()
    while rec.available < 100 and not rec.done and time.time() - t0 < 300:
        time.sleep(0.2)
    rec.stop()
    assert rec.error is None and rec.available >= 100       # a live camera: past the look-ahead, looping
    assert [p.id for p in rec.people] == ["P1", "P2"] and rec.people[0].talk > 3 * rec.people[1].talk
    assert rec.tracker.performer.centre[0] < 320 and sum(rec.frame(i).head is not None for i in range(100)) >= 95
    assert np.isfinite(rec.frame(99).head).all()


def test_no_camera_in_the_app_is_one_clear_error():
    from o3dface.app.sources import TrackedRecording
    from o3dface.capture import SourceError

    with pytest.raises(SourceError, match=r"^camera:97: no camera 97 \("):
        TrackedRecording("camera:97")


def test_app_camera_and_face_arguments():
    from argparse import Namespace

    from o3dface.app.retarget_app import _open_player
    from o3dface.cli import UserError

    args = dict(synthetic=False, recording=None, camera="97", face=None)
    with pytest.raises(UserError, match=r"^camera:97: no camera 97 \("):
        _open_player(Namespace(**args), UserError)
    with pytest.raises(UserError, match=r"^give --recording or --camera, not both$"):
        _open_player(Namespace(**{**args, "recording": "x.avi"}), UserError)
    with pytest.raises(UserError, match=r"^--face must be auto or a person P1, P2, \.\.\. \(o3dface faces lists them\), "
                                        r"got 'left'$"):
        _open_player(Namespace(**{**args, "face": "left"}), UserError)
