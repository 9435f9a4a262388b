"""Cameras (o3dface.capture.camera): a missing webcam's one message, a video looped as a live
camera, the time limit and the look-ahead the performer choice reads."""

import numpy as np
import pytest

from o3dface.capture import SourceError, open_source
from o3dface.capture.camera import CameraSource, Lookahead, LoopedVideo, limit_seconds, open_camera


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """A 12-frame MJPG clip whose frame k is a flat grey of 20 k (readable back from its colour)."""
    import cv2

    path = tmp_path_factory.mktemp("camera") / "clip.avi"
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (64, 48))
    for k in range(12):
        vw.write(np.full((48, 64, 3), 20 * k, np.uint8))
    vw.release()
    return path


def test_no_camera_is_one_clear_error():
    with pytest.raises(SourceError, match=r"^camera:97: no camera 97 \(OpenCV could not open or read it: connect a "
                                          r"webcam, check /dev/video97 and its permissions, or try another number; "
                                          r"--camera FILE plays a video file as a camera\)$"):
        CameraSource(97)
    with pytest.raises(SourceError, match=r"^camera:nothing\.avi: not a camera number \(0, 1, \.\.\.\) nor a video file$"):
        open_source("camera:nothing.avi")


def test_a_video_plays_as_a_live_camera_looped(clip):
    src = open_source(f"camera:{clip}")
    assert isinstance(src, LoopedVideo) and src.is_webcam and src.fps == pytest.approx(30.0)
    with pytest.raises(TypeError):
        len(src)
    frames = []
    for f in src:
        frames.append(f)
        if len(frames) == 30:
            src.close()
    assert len(frames) == 30
    assert [f.index for f in frames] == list(range(30))
    np.testing.assert_allclose([f.timestamp for f in frames], np.arange(30) / 30.0)
    grey = [int(round(f.color.mean() / 20)) for f in frames]
    assert grey == [k % 12 for k in range(30)]          # frame 12 is the clip's first again


def test_limit_seconds_stops_a_live_source_and_shortens_a_file(clip):
    frames = list(limit_seconds(open_camera(str(clip)), 0.5))
    assert len(frames) == 15 and frames[-1].timestamp < 0.5
    short = limit_seconds(open_source(str(clip)), 0.2)
    assert len(short) == 6 and len(list(short)) == 6
    with pytest.raises(SourceError, match=r"^seconds must be a positive number, got -1$"):
        limit_seconds(open_source(str(clip)), -1)


def test_lookahead_reads_ahead_then_gives_every_frame_once(clip):
    src = Lookahead(limit_seconds(open_camera(str(clip)), 1.0))
    first = src.head(20)
    assert [f.index for f in first] == list(range(20)) and src.is_webcam
    assert [f.index for f in src] == list(range(30))
