"""Reading one frame's image file safely: regular files only, the pixel count read from the
header (PNG, JPEG, BMP, TIFF) and checked before anything is decoded, depth type checked.

    img, reason = read_image(path, "color")     # (H, W, 3) uint8 RGB, or (None, reason)
    raw, reason = read_image(path, "depth")     # (H, W) uint16, or (None, reason)

A reason is a short phrase without the file name ("color image is a named pipe"): sources
count frames by reason. Limits: MAX_PIXELS (64 Mpx, 8192 x 8192) and MAX_IMAGE_BYTES.
Depth must be 16-bit unsigned single-channel (PNG/TIFF, `depth_scale` units per metre); 8-bit,
multi-channel or float depth is refused, never guessed at.
"""

from __future__ import annotations

import struct

import numpy as np

__all__ = ["read_image", "image_header", "MAX_PIXELS", "MAX_IMAGE_BYTES"]

MAX_PIXELS = 8192 * 8192
MAX_IMAGE_BYTES = 512 * 2**20


def _png(b):
    if len(b) < 29 or b[12:16] != b"IHDR":
        return None
    w, h = struct.unpack(">II", b[16:24])
    bits, ctype = b[24], b[25]
    channels = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}.get(ctype)
    return w, h, channels, bits


def _jpeg(b):
    i = 2
    while i + 4 <= len(b):
        if b[i] != 0xFF:
            return None
        marker = b[i + 1]
        if marker == 0xFF:           # fill byte
            i += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            i += 2
            continue
        (length,) = struct.unpack(">H", b[i + 2:i + 4])
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if i + 10 > len(b):
                return None
            bits, h, w, comps = struct.unpack(">BHHB", b[i + 4:i + 10])
            return w, h, comps, bits
        if length < 2:
            return None
        i += 2 + length
    return None


def _bmp(b):
    if len(b) < 30:
        return None
    w, h = struct.unpack("<ii", b[18:26])
    bits = struct.unpack("<H", b[28:30])[0]
    return abs(w), abs(h), max(1, bits // 8), 8


def _tiff(b):
    end = "<" if b[:2] == b"II" else ">"
    try:
        (off,) = struct.unpack(end + "I", b[4:8])
        (n,) = struct.unpack(end + "H", b[off:off + 2])
        tags = {}
        for k in range(min(n, 4096)):
            e = b[off + 2 + 12 * k: off + 14 + 12 * k]
            tag, typ, count = struct.unpack(end + "HHI", e[:8])
            val = struct.unpack(end + ("H" if typ == 3 else "I"), e[8:10] if typ == 3 else e[8:12])[0]
            tags[tag] = (val, count)
    except struct.error:
        return None
    if 256 not in tags or 257 not in tags:
        return None
    bits = tags.get(258, (1, 1))[0] if tags.get(258, (1, 1))[1] == 1 else None
    return tags[256][0], tags[257][0], tags.get(277, (1, 1))[0], bits


def image_header(data):
    """(width, height, channels or None, bits or None) from an image file's first bytes, or
    None when the format is not PNG, JPEG, BMP or TIFF or its header is cut short."""
    if bytes(data[:4]) in (b"II*\x00", b"MM\x00*"):
        return _tiff(bytes(data))              # the first IFD may sit at the end of the file
    b = bytes(data[:65536])
    if b[:8] == b"\x89PNG\r\n\x1a\n":
        return _png(b)
    if b[:2] == b"\xff\xd8":
        return _jpeg(b)
    if b[:2] == b"BM":
        return _bmp(b)
    return None


def read_image(path, kind):
    """(image, None) or (None, reason) for the colour or depth image file `path`.

    kind : 'color' -> (H, W, 3) uint8 RGB; 'depth' -> (H, W) uint16 raw units.
    Never blocks on a pipe and never decodes more than MAX_PIXELS pixels.
    """
    import cv2

    from o3dface.safeio import read_regular

    class _Refused(ValueError):
        pass

    try:
        data = read_regular(path, MAX_IMAGE_BYTES, _Refused, what=f"{kind} image")
    except _Refused as exc:
        msg = str(exc)
        if "no such file" in msg:
            return None, f"missing {kind} file"
        if "not a regular file" in msg:
            return None, f"{kind} image is {msg.split(': is ', 1)[1].split(',')[0]}, not a regular file"
        if "limit" in msg:
            return None, f"{kind} image file too large"
        return None, f"unreadable {kind} image"
    head = image_header(data)
    if head is None:
        return None, f"unreadable {kind} image"
    w, h, channels, bits = head
    if w <= 0 or h <= 0:
        return None, f"unreadable {kind} image"
    if w * h > MAX_PIXELS:
        return None, f"{kind} image over {MAX_PIXELS // 2**20} Mpx"
    if data[:2] == b"\xff\xd8" and data.rstrip(b"\x00")[-2:] != b"\xff\xd9":
        return None, f"unreadable {kind} image"      # truncated JPEG: OpenCV would grey the rest
    flags = cv2.IMREAD_COLOR if kind == "color" else cv2.IMREAD_UNCHANGED
    try:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    except cv2.error:
        img = None
    if img is None:
        return None, f"unreadable {kind} image"
    if kind == "color":
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            return None, "color image is not 8-bit RGB"
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB), None
    if img.ndim != 2 or img.dtype != np.uint16:
        chans = 1 if img.ndim == 2 else img.shape[2]
        what = {np.dtype(np.uint8): "8-bit", np.dtype(np.float32): "float"}.get(img.dtype, str(img.dtype))
        return None, f"depth image is {what}{'' if chans == 1 else f', {chans} channels'}; needs 16-bit single-channel"
    return img, None
