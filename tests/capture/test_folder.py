import json

import cv2
import numpy as np
import pytest

from o3dface.capture import Frame, SourceError, open_source
from o3dface.capture.folder import read_intrinsic_json, write_intrinsic_json

K = np.array([[500.0, 0, 160.0], [0, 510.0, 120.0], [0, 0, 1]])


def make_folder(root, n=4, depth_scale=1000.0, size=(240, 320)):
    (root / "color").mkdir(parents=True)
    (root / "depth").mkdir()
    rng = np.random.default_rng(0)
    colors, depths = [], []
    for i in range(n):
        c = rng.integers(0, 255, size + (3,), dtype=np.uint8)
        d = np.full(size, 800 + 10 * i, np.uint16)
        d[:5, :5] = 0
        cv2.imwrite(str(root / "color" / f"{i:06d}.png"), cv2.cvtColor(c, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(root / "depth" / f"{i:06d}.png"), (d * (depth_scale / 1000.0)).astype(np.uint16))
        colors.append(c)
        depths.append(d)
    write_intrinsic_json(root / "intrinsic.json", K, size[1], size[0], depth_scale=depth_scale, fps=15.0)
    return colors, depths


def test_folder_frames_carry_rgb_depth_mm_intrinsics_and_time(tmp_path):
    colors, depths = make_folder(tmp_path, depth_scale=5000.0)
    src = open_source(tmp_path)
    assert len(src) == 4 and src.fps == 15.0
    frames = list(src)
    assert [f.index for f in frames] == [0, 1, 2, 3]
    assert src.skipped == {}
    for f, c, d in zip(frames, colors, depths):
        assert isinstance(f, Frame)
        assert f.color.dtype == np.uint8 and np.array_equal(f.color, c)  # RGB, not BGR
        assert f.depth.dtype == np.float32
        np.testing.assert_allclose(f.depth, d.astype(np.float32), atol=0.2)  # mm from scale 5000
        np.testing.assert_allclose(f.intrinsics, K)
        assert f.depth_source == "sensor" and f.landmarks is None
    assert frames[2].timestamp == pytest.approx(2 / 15.0)


def test_intrinsic_json_is_open3d_column_major(tmp_path):
    import open3d as o3d

    intr = o3d.camera.PinholeCameraIntrinsic(640, 480, 525.0, 526.0, 319.5, 239.5)
    o3d.io.write_pinhole_camera_intrinsic(str(tmp_path / "i.json"), intr)
    got, size, _ = read_intrinsic_json(tmp_path / "i.json")
    np.testing.assert_allclose(got, intr.intrinsic_matrix)
    assert size == (640, 480)


def test_bad_frames_are_skipped_counted_and_warned(tmp_path):
    make_folder(tmp_path, n=6)
    good = (tmp_path / "color" / "000001.png").read_bytes()
    (tmp_path / "color" / "000001.png").write_bytes(good[: len(good) // 3])     # truncated
    cv2.imwrite(str(tmp_path / "color" / "000002.png"), np.zeros((100, 100, 3), np.uint8))  # wrong size
    (tmp_path / "depth" / "000003.png").unlink()                                 # missing depth
    cv2.imwrite(str(tmp_path / "depth" / "000004.png"), np.zeros((240, 320), np.uint16))  # all zero
    src = open_source(tmp_path)
    with pytest.warns(UserWarning, match="skipped frame"):
        frames = list(src)
    assert [f.index for f in frames] == [0, 5]
    assert src.skipped == {"unreadable color image": 1, "wrong size": 1, "missing depth file": 1,
                           "all-zero depth": 1}


def test_a_truncated_jpeg_is_skipped_not_read_half_grey(tmp_path):
    make_folder(tmp_path, n=3)
    for i in range(3):  # JPEG colour, as the sample recording and Open3D's recorders write it
        c = tmp_path / "color" / f"{i:06d}.png"
        cv2.imwrite(str(c.with_suffix(".jpg")), cv2.imread(str(c)))
        c.unlink()
    jpg = tmp_path / "color" / "000001.jpg"
    jpg.write_bytes(jpg.read_bytes()[:-200])  # OpenCV would decode this, greying the bottom
    src = open_source(tmp_path)
    with pytest.warns(UserWarning, match="folder: skipped frame 1: unreadable color image"):
        frames = list(src)
    assert [f.index for f in frames] == [0, 2] and src.skipped == {"unreadable color image": 1}


def test_colour_only_folder_reads_without_depth(tmp_path):
    make_folder(tmp_path, n=2)
    for p in (tmp_path / "depth").iterdir():
        p.unlink()
    (tmp_path / "depth").rmdir()
    frames = list(open_source(tmp_path))
    assert len(frames) == 2 and frames[0].depth is None and frames[0].depth_source is None


@pytest.mark.parametrize("setup, message", [
    (lambda p: None, r"no color/ \(or image/, rgb/\) folder of images"),
    (lambda p: (p / "color").mkdir(), "no images"),
])
def test_folder_errors(tmp_path, setup, message):
    setup(tmp_path)
    with pytest.raises(SourceError, match=message):
        open_source(tmp_path)


def test_malformed_intrinsic_json_is_one_clear_error(tmp_path):
    make_folder(tmp_path, n=1)
    (tmp_path / "intrinsic.json").write_text(json.dumps({"width": 320, "height": 240, "intrinsic_matrix": [1, 2]}))
    with pytest.raises(SourceError, match=r"not an Open3D intrinsic JSON \(needs width, height and a 9-number"):
        open_source(tmp_path)
    (tmp_path / "intrinsic.json").write_text("{truncated")
    with pytest.raises(SourceError, match=r"intrinsic.json: not valid JSON \(line 1, column 2"):
        open_source(tmp_path)


@pytest.mark.parametrize("key, value", [("fps", 0), ("fps", -15.0), ("fps", None), ("depth_scale", 0),
                                        ("depth_scale", "mm")])
def test_bad_fps_or_depth_scale_in_the_intrinsic_json_is_one_clear_error(tmp_path, key, value):
    make_folder(tmp_path, n=1)
    doc = json.loads((tmp_path / "intrinsic.json").read_text())
    doc[key] = value
    (tmp_path / "intrinsic.json").write_text(json.dumps(doc))
    with pytest.raises(SourceError, match=f"intrinsic.json: {key} must be a positive number, got {value!r}$"):
        open_source(tmp_path)


@pytest.mark.parametrize("fx, cx, why", [
    (1e-300, 160, "focal lengths 1e-300, 500 px are not a camera's for a 320 x 240 image (expected 3.2 to 32000 px"),
    (1e9, 160, "focal lengths 1e+09, 500 px are not a camera's"),
    (500, 1e12, "is not a pinhole camera's (principal point 1e+12, 120 for a 320 x 240 image"),
])
def test_intrinsics_outside_physical_ranges_are_one_error(tmp_path, fx, cx, why):
    m = [fx, 0, 0, 0, 500, 0, cx, 120, 1]                     # column-major, as Open3D writes it
    (tmp_path / "i.json").write_text(json.dumps({"width": 320, "height": 240, "intrinsic_matrix": m}))
    with pytest.raises(SourceError) as e:
        read_intrinsic_json(tmp_path / "i.json")
    assert why in str(e.value)
