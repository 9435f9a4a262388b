"""Image-folder RGB-D sequences, the layout Open3D's reconstruction system and its Azure Kinect /
RealSense recorders write:

    take/color/000000.jpg|png ...   (also image/ or rgb/)   8-bit colour
    take/depth/000000.png ...                               16-bit depth, `depth_scale` units/m
    take/intrinsic.json  (or camera_intrinsic.json)         Open3D PinholeCameraIntrinsic JSON:
        {"width": W, "height": H, "intrinsic_matrix": [fx, 0, 0, 0, fy, 0, cx, cy, 1]}
        (column-major, as Open3D writes it); optional "depth_scale" (default 1000 = mm), "fps".

Colour and depth are paired by file stem (000012.jpg with 000012.png); without matching stems,
by sorted position. A folder with colour only is read too (depth None).

Frames are read through o3dface.capture.images: a frame whose file is not a regular file (a
named pipe is never opened), is over 64 Mpx by its header, cannot be decoded, or whose depth is
not 16-bit single-channel is skipped and counted with the reason; the intrinsic JSON is read
through o3dface.safeio (bounded; width and height whole numbers 1..65536).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from o3dface.capture import Frame, Source, SourceError, check_frame_images, depth_to_mm, positive_number
from o3dface.capture.images import read_image

__all__ = ["FolderSource", "read_intrinsic_json", "COLOR_DIRS", "INTRINSIC_NAMES"]

COLOR_DIRS = ("color", "image", "rgb")
INTRINSIC_NAMES = ("intrinsic.json", "camera_intrinsic.json")
IMAGE_ENDINGS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


MAX_SIDE = 65536      # pixels: the largest width or height an intrinsic JSON may claim


def read_intrinsic_json(path):
    """(K (3, 3) float64, (W, H), extras dict) from an Open3D intrinsic JSON; SourceError if bad
    (read through o3dface.safeio: a regular file of at most 1 MB, bounded JSON)."""
    from o3dface.safeio import load_json

    doc = load_json(path, SourceError, max_bytes=2**20, what="intrinsic JSON")
    try:
        m = np.asarray(doc["intrinsic_matrix"], np.float64)
        if m.shape != (9,):
            raise ValueError
        K = m.reshape(3, 3).T  # Open3D writes it column-major
        w, h = doc["width"], doc["height"]
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in (w, h)):
            raise ValueError
    except (ValueError, KeyError, TypeError):
        raise SourceError(f"{path}: not an Open3D intrinsic JSON (needs width, height and a "
                          f"9-number intrinsic_matrix)") from None
    if not (0 < w <= MAX_SIDE and 0 < h <= MAX_SIDE):
        raise SourceError(f"{path}: width and height must be whole numbers from 1 to {MAX_SIDE}, got {w} x {h}")
    if not (K[0, 0] > 0 and K[1, 1] > 0 and K[2, 2] == 1):
        raise SourceError(f"{path}: intrinsic_matrix has no positive focal lengths")
    side = max(w, h)
    if not (side / 100 <= K[0, 0] <= side * 100 and side / 100 <= K[1, 1] <= side * 100):
        raise SourceError(f"{path}: focal lengths {K[0, 0]:.4g}, {K[1, 1]:.4g} px are not a camera's for a {w} x {h} "
                          f"image (expected {side / 100:g} to {side * 100:g} px: a field of view from about 1 to "
                          "179 degrees)")
    if not (-side <= K[0, 2] <= 2 * side and -side <= K[1, 2] <= 2 * side) or K[0, 1] != 0 or \
            np.any(K[2, :2] != 0) or K[1, 0] != 0:
        raise SourceError(f"{path}: intrinsic_matrix is not a pinhole camera's (principal point "
                          f"{K[0, 2]:.4g}, {K[1, 2]:.4g} for a {w} x {h} image, no skew)")
    return K, (w, h), {k: v for k, v in doc.items() if k not in ("intrinsic_matrix", "width", "height")}


def _images(folder):
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_ENDINGS)


class FolderSource(Source):
    """Frames of an image-folder RGB-D sequence (see the module docstring)."""

    kind = "folder"

    def __init__(self, path, depth_scale=None, fps=None):
        super().__init__()
        self.path = Path(path)
        color_dir = next((self.path / d for d in COLOR_DIRS if (self.path / d).is_dir()), None)
        if color_dir is None:
            raise SourceError(f"{self.path}: no color/ (or image/, rgb/) folder of images")
        self.colors = _images(color_dir)
        if not self.colors:
            raise SourceError(f"{color_dir}: no images")
        self.K, self.size, extras = None, None, {}
        ij = next((self.path / n for n in INTRINSIC_NAMES if (self.path / n).is_file()), None)
        if ij is not None:
            self.K, self.size, extras = read_intrinsic_json(ij)
        where = ij or self.path
        self.depth_scale = positive_number(depth_scale or extras.get("depth_scale", 1000.0), "depth_scale", where)
        self.fps = positive_number(fps or extras.get("fps", 30.0), "fps", where)
        depth_dir = self.path / "depth"
        self.depths = None
        if depth_dir.is_dir():
            found = {p.stem: p for p in _images(depth_dir)}
            if all(c.stem in found for c in self.colors) or len(found) != len(self.colors):
                self.depths = [found.get(c.stem, depth_dir / (c.stem + ".png")) for c in self.colors]
            else:
                self.depths = sorted(found.values())

    def __len__(self):
        return len(self.colors)

    def read(self, i):
        """(Frame i, None), or (None, reason) when it is unusable; counts nothing (iteration does)."""
        color, reason = read_image(self.colors[i], "color")
        if reason:
            return None, reason
        depth = None
        if self.depths is not None:
            raw, reason = read_image(self.depths[i], "depth")
            if reason:
                return None, reason
            depth = depth_to_mm(raw, self.depth_scale)
        size = None if self.size is None else (self.size[1], self.size[0])
        reason = check_frame_images(color, depth, size)
        if reason:
            return None, reason
        return Frame(color=color, depth=depth, intrinsics=None if self.K is None else self.K.copy(),
                     timestamp=i / self.fps, index=i,
                     depth_source="sensor" if depth is not None else None), None

    def __iter__(self):
        for i in range(len(self.colors)):
            frame, reason = self.read(i)
            if frame is None:
                self._skip(i, reason)
                continue
            yield frame


def write_intrinsic_json(path, K, width, height, **extras):
    """Write an Open3D intrinsic JSON (column-major matrix) atomically; extras added as keys."""
    from o3dface import atomic

    K = np.asarray(K, np.float64)
    doc = {"width": int(width), "height": int(height), "intrinsic_matrix": K.T.ravel().tolist()}
    doc.update(extras)
    return atomic.write_json(path, doc)
