import os
import struct
import zlib

import cv2
import numpy as np
import pytest

from o3dface.capture import open_source
from o3dface.capture.images import MAX_PIXELS, image_header, read_image
from test_folder import make_folder


def _png_claiming(width, height, bits=16, ctype=0):
    """A tiny PNG whose IHDR claims width x height (a decompression bomb's header)."""
    ihdr = struct.pack(">IIBBBBB", width, height, bits, ctype, 0, 0, 0)
    chunk = lambda tag, data: struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\x00" * 1000)) + chunk(b"IEND", b"")


@pytest.mark.parametrize("ending, img", [(".png", np.zeros((30, 40), np.uint16)), (".jpg", np.zeros((30, 40, 3), np.uint8)),
                                         (".bmp", np.zeros((30, 40, 3), np.uint8)), (".tif", np.zeros((30, 40), np.uint16))])
def test_header_sizes_are_read_without_decoding(tmp_path, ending, img):
    p = tmp_path / f"i{ending}"
    cv2.imwrite(str(p), img)
    w, h, channels, bits = image_header(p.read_bytes())
    assert (w, h) == (40, 30) and channels == (1 if img.ndim == 2 else 3)


def test_an_image_over_the_pixel_limit_is_refused_before_decoding(tmp_path):
    p = tmp_path / "bomb.png"
    p.write_bytes(_png_claiming(20000, 20000))
    assert 20000 * 20000 > MAX_PIXELS
    assert read_image(p, "depth") == (None, "depth image over 64 Mpx")


@pytest.mark.parametrize("img, reason", [
    (np.full((240, 320), 100, np.uint8), "depth image is 8-bit; needs 16-bit single-channel"),
    (np.full((240, 320, 3), 900, np.uint16), "depth image is uint16, 3 channels; needs 16-bit single-channel"),
    (np.full((240, 320), 0.9, np.float32), "depth image is float; needs 16-bit single-channel"),
])
def test_depth_of_the_wrong_type_is_refused_with_the_reason(tmp_path, img, reason):
    make_folder(tmp_path, n=3)
    ending = ".tif" if img.dtype == np.float32 else ".png"
    (tmp_path / "depth" / "000001.png").unlink()
    cv2.imwrite(str(tmp_path / "depth" / f"000001{ending}"), img)
    src = open_source(tmp_path)
    with pytest.warns(UserWarning, match=f"skipped frame 1: {reason}"):
        frames = list(src)
    assert [f.index for f in frames] == [0, 2] and src.skipped == {reason: 1}


def test_a_named_pipe_among_the_frames_is_skipped_not_waited_on(tmp_path):
    make_folder(tmp_path, n=3)
    (tmp_path / "color" / "000001.png").unlink()
    os.mkfifo(tmp_path / "color" / "000001.png")      # opening it would block forever
    os.mkdir(tmp_path / "color" / "000003.png")       # a folder with an image's name
    src = open_source(tmp_path)
    with pytest.warns(UserWarning):
        frames = list(src)
    assert [f.index for f in frames] == [0, 2]
    assert src.skipped == {"color image is a named pipe, not a regular file": 1,
                           "color image is a folder, not a regular file": 1}


def test_bad_frames_are_counted_at_the_start_the_middle_and_the_end(tmp_path):
    make_folder(tmp_path, n=6)
    for i in (0, 3, 5):        # first, middle, after the last good one
        (tmp_path / "color" / f"{i:06d}.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    src = open_source(tmp_path)
    with pytest.warns(UserWarning):
        frames = list(src)
    assert [f.index for f in frames] == [1, 2, 4] and src.skipped == {"unreadable color image": 3}


@pytest.mark.parametrize("doc, message", [
    ('{"width": 1e400, "height": 240, "intrinsic_matrix": [1,0,0,0,1,0,0,0,1]}', "the number 1e400 overflows to infinity"),
    ('{"width": 1e300, "height": 240, "intrinsic_matrix": [1,0,0,0,1,0,0,0,1]}', "not an Open3D intrinsic JSON"),
    ('{"width": 10000000, "height": 240, "intrinsic_matrix": [1,0,0,0,1,0,0,0,1]}',
     "width and height must be whole numbers from 1 to 65536, got 10000000 x 240"),
    ('{"width": 320, "height": 240, "intrinsic_matrix": [1,0,0,0,1,0,0,0,NaN]}', "NaN is not allowed"),
    ('[' * 100 + ']' * 100, "JSON nested deeper than 64 levels"),
])
def test_hostile_intrinsic_json_is_one_clear_error(tmp_path, doc, message):
    from o3dface.capture import SourceError

    make_folder(tmp_path, n=1)
    (tmp_path / "intrinsic.json").write_text(doc)
    with pytest.raises(SourceError, match=f"intrinsic.json: {message}"):
        open_source(tmp_path)
