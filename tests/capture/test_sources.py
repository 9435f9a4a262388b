import ctypes

import cv2
import numpy as np
import pytest

from o3dface.capture import SourceError, open_source


def test_video_file_frames_are_rgb_without_depth(tmp_path):
    path = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (64, 48))
    for i in range(5):
        img = np.zeros((48, 64, 3), np.uint8)
        img[..., 2] = 200  # red in BGR
        img[:, : 10 * (i + 1), 1] = 100
        w.write(img)
    w.release()
    src = open_source(path)
    assert src.fps == pytest.approx(20.0) and len(src) == 5
    frames = list(src)
    assert len(frames) == 5 and frames[0].depth is None and frames[0].intrinsics is None
    assert frames[0].color[..., 0].mean() > 150 and frames[0].color[..., 2].mean() < 50  # RGB order
    assert frames[4].timestamp == pytest.approx(4 / 20.0)


@pytest.mark.parametrize("name, message", [
    ("missing.mp4", "no such file or folder: "),
    ("notes.txt", "unknown file ending '.txt' \\(known: a folder, .bag, .mkv"),
    ("broken.mp4", "cannot open .*broken.mp4 with OpenCV"),
    ("broken.bag", "broken.bag: not a readable .bag \\(it does not start with '#ROSBAG V2.0'\\)"),
])
def test_unreadable_sources_are_one_clear_error(tmp_path, name, message):
    if name != "missing.mp4":
        (tmp_path / name).write_bytes(b"\x00garbage" * 10)
    with pytest.raises(SourceError, match=message):
        open_source(tmp_path / name)


def _have(lib):
    try:
        ctypes.CDLL(lib)
        return True
    except OSError:
        return False


@pytest.mark.skipif(_have("libk4a.so"), reason="the Azure Kinect runtime is installed here")
@pytest.mark.parametrize("what", ["azure-kinect", "mkv"])
def test_missing_azure_kinect_runtime_is_a_message_not_a_crash(tmp_path, what):
    target = "azure-kinect"
    if what == "mkv":
        target = tmp_path / "take.mkv"
        doc = b"\x42\x82\x88matroska"                    # a header that passes the check; the runtime is missing
        target.write_bytes(b"\x1aE\xdf\xa3" + bytes([0x80 | len(doc)]) + doc + b"\0" * 64)
    with pytest.raises(SourceError, match=r"libk4a.so not found: the Azure Kinect runtime \(libk4a 1.4\) is needed"):
        open_source(target)


def test_no_realsense_camera_is_a_message():
    import open3d as o3d

    if len(o3d.t.io.RealSenseSensor.enumerate_devices()) > 0:
        pytest.skip("a RealSense camera is connected")
    with pytest.raises(SourceError, match="no RealSense camera found: connect one"):
        open_source("realsense")


def test_missing_webcam_is_a_message():
    with pytest.raises(SourceError, match="cannot open webcam 7 with OpenCV"):
        open_source("webcam:7")


@pytest.mark.parametrize("name", ["webcam:x", "realsense:first", "azure-kinect:", "kinect:-1"])
def test_a_device_number_that_is_not_a_number_is_one_clear_error(name):
    kind = name.partition(":")[0]
    with pytest.raises(SourceError, match=f"^{name}: the device number after ':' must be a whole number \\(e.g. {kind}:0\\)$"):
        open_source(name)


def test_device_names_and_numbers():
    from o3dface.capture import parse_device

    assert parse_device("webcam") == ("webcam", 0) and parse_device("Webcam:2") == ("webcam", 2)
    assert parse_device("kinect:1") == ("kinect", 1) and parse_device("realsense:3") == ("realsense", 3)
    assert parse_device("take1/") is None and parse_device("c:/takes/a.bag") is None


def test_open3d_rgbd_images_become_frames_in_mm():
    """What the .bag / .mkv / sensor readers hand over (legacy and tensor RGBDImage)."""
    import open3d as o3d

    from o3dface.capture import Source
    from o3dface.capture.sensors import _make_frame

    color = np.zeros((48, 64, 3), np.uint8)
    color[..., 0] = 200
    raw = np.full((48, 64), 4000, np.uint16)  # 4000 units at 4000 per metre = 1 m
    K = np.array([[50.0, 0, 32], [0, 50.0, 24], [0, 0, 1]])
    legacy = o3d.geometry.RGBDImage()
    legacy.color, legacy.depth = o3d.geometry.Image(color), o3d.geometry.Image(raw)
    tensor = o3d.t.geometry.RGBDImage(o3d.t.geometry.Image(color), o3d.t.geometry.Image(raw))
    src = Source()
    for rgbd in (legacy, tensor):
        f = _make_frame(src, 3, rgbd, 4000.0, K, 0.1)
        assert f.index == 3 and f.timestamp == 0.1 and f.depth_source == "sensor"
        np.testing.assert_array_equal(f.color, color)
        np.testing.assert_allclose(f.depth, 1000.0)
        np.testing.assert_allclose(f.intrinsics, K)
    assert _make_frame(src, 5, tensor, 4000.0, None, 0.2).intrinsics is None  # the live Azure Kinect's
    empty = o3d.t.geometry.RGBDImage(o3d.t.geometry.Image(color), o3d.t.geometry.Image(np.zeros_like(raw)))
    src.kind = "bag"
    with pytest.warns(UserWarning, match="bag: skipped frame 4: all-zero depth"):
        assert _make_frame(src, 4, empty, 1000.0, K, 0.0) is None
    assert src.skipped == {"all-zero depth": 1}


@pytest.mark.parametrize("name", ["take.mp4", "take.bag", "take.mkv", "take.npz", "take.csv"])
def test_a_named_pipe_as_a_recording_is_refused_without_opening_it(tmp_path, name):
    import os

    os.mkfifo(tmp_path / name)
    with pytest.raises(SourceError, match=f"{name}: is a named pipe, not a regular file$"):
        open_source(tmp_path / name)


def test_recording_depth_that_is_not_16_bit_single_channel_is_skipped_with_the_reason():
    from o3dface.capture.sensors import _make_frame

    class Img:
        def __init__(self, a):
            self.a = a

        def __array__(self, dtype=None, copy=None):
            return self.a

    class RGBD:
        def __init__(self, depth):
            self.color, self.depth = Img(np.zeros((40, 40, 3), np.uint8)), Img(depth)

    from o3dface.capture import Source

    src = Source()
    assert _make_frame(src, 0, RGBD(np.full((40, 40), 0.8, np.float32)), 1000.0, None, 0.0) is None
    assert _make_frame(src, 1, RGBD(np.full((40, 40, 3), 800, np.uint16)), 1000.0, None, 0.0) is None
    assert _make_frame(src, 2, RGBD(np.full((40, 40), 800, np.uint16)), 1000.0, None, 0.0) is not None
    assert src.skipped == {"depth image is float32; needs 16-bit single-channel": 1,
                           "depth image is uint16, 3 channels; needs 16-bit single-channel": 1}


def test_video_intrinsics_given_beside_or_by_argument_scaled_to_the_frames(tmp_path):
    from o3dface.capture.folder import write_intrinsic_json
    from o3dface.capture.video import VideoSource

    path = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (64, 48))
    for _ in range(2):
        w.write(np.full((48, 64, 3), 120, np.uint8))
    w.release()
    K = np.array([[100.0, 0, 63.5], [0, 100.0, 47.5], [0, 0, 1]])
    write_intrinsic_json(tmp_path / "clip.intrinsic.json", K, 128, 96)       # calibrated at twice the size
    frames = list(open_source(path))
    np.testing.assert_allclose(frames[0].intrinsics, [[50, 0, 31.5], [0, 50, 23.5], [0, 0, 1]])
    np.testing.assert_allclose(next(iter(VideoSource(path, intrinsics=np.diag([80.0, 80, 1])))).intrinsics[0, 0], 80)
    write_intrinsic_json(tmp_path / "wide.json", K, 160, 90)
    with pytest.raises(SourceError, match=r"wide.json: made for 160x90 frames, the video's are 64x48 \(another aspect ratio\)"):
        VideoSource(path, intrinsics=tmp_path / "wide.json")
    with pytest.raises(SourceError, match=r"intrinsics must be a finite \(3, 3\) matrix with positive focal lengths"):
        VideoSource(path, intrinsics=np.zeros((3, 3)))
