"""Frames in: one `Frame` type and one `open_source` for every kind of input.

    from o3dface.capture import open_source, Frame
    src = open_source("take1/")          # image folder, .bag, .mkv, video, landmark file,
    for frame in src: ...                # "webcam:0", "camera:0", "realsense", "azure-kinect"
    src.fps, len(src), src.skipped       # skipped: {reason: count}, bad frames never abort

Sources (one module per family, a dict from ending to opener, like trimesh's loaders):
  folder        color/ (or image/, rgb/) + depth/ 16-bit images + Open3D intrinsic JSON
  .bag          RealSense recordings (open3d.t.io.RSBagReader), depth aligned to colour
  .mkv          Azure Kinect recordings (open3d.io.AzureKinectMKVReader)
  video/webcam  OpenCV (colour only; depth comes from the model's relative z, flagged)
  .csv .json .npz  landmark streams: per-frame 3D points from another tracker
                (data_schema/landmark_stream.schema.json)
  realsense, azure-kinect   live sensors (a clear SourceError where device/runtime missing)

Bad frames (truncated image, wrong size, missing depth file, all-zero depth) are skipped,
counted in `src.skipped` and warned about; iteration never raises half-way.
Thread role: a source is read by one thread (the tracker's worker); not thread-safe.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import O3DFaceError

__all__ = ["Frame", "Source", "SourceError", "open_source", "VIDEO_ENDINGS", "LANDMARK_ENDINGS"]


class SourceError(O3DFaceError):
    """A source that cannot be opened or read; the message says what and how to fix it."""


@dataclass
class Frame:
    """One frame of any source.

    color : (H, W, 3) uint8 RGB, or None (landmark streams).
    depth : (H, W) float32 millimetres along the camera axis, 0 = no data; or None.
    intrinsics : (3, 3) float64 pinhole matrix of the colour camera (depth aligned to it), or None.
    timestamp : seconds from the start.     index : frame number in the source.
    landmarks : (N, 3) float64 points from another tracker (mm, camera space), or None.
    depth_source : 'sensor' where depth came from a camera or recording, else None.
    """

    color: np.ndarray | None = None
    depth: np.ndarray | None = None
    intrinsics: np.ndarray | None = None
    timestamp: float = 0.0
    index: int = 0
    landmarks: np.ndarray | None = None
    depth_source: str | None = None


class Source:
    """Base of every reader: iterate for Frames; `fps`, `len()` where known, `skipped`."""

    fps: float = 30.0
    kind: str = "source"

    def __init__(self):
        self.skipped = {}

    def _skip(self, index, reason):
        self.skipped[reason] = self.skipped.get(reason, 0) + 1
        warnings.warn(f"{self.kind}: skipped frame {index}: {reason}", stacklevel=3)

    def __iter__(self):  # pragma: no cover - overridden
        raise NotImplementedError

    def close(self):
        """Release files and devices (safe to call twice)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


DEVICES = ("webcam", "realsense", "azure-kinect", "kinect")
VIDEO_ENDINGS = (".mp4", ".avi", ".mov", ".m4v", ".webm", ".mpg", ".mpeg", ".wmv")
LANDMARK_ENDINGS = (".csv", ".json", ".npz")


def open_source(path, **options):
    """Open any frame source by path or device name; SourceError (a ValueError) if unreadable.

    path : a folder (image-folder RGB-D), a file ending in .bag / .mkv / a video ending /
        .csv .json .npz (landmark stream), or a device, optionally with its number N:
        'webcam[:N]', 'realsense[:N]', 'azure-kinect[:N]' (or 'kinect[:N]'); 'camera:N' a live
        webcam (o3dface.capture.camera: wall-clock timestamps, a clear error when there is none),
        'camera:FILE' a video file played as a live camera, looped.
    options : passed to the reader (e.g. depth_scale=1000.0, fps=30.0 for folders).
    """
    name = str(path)
    if name.lower().startswith("camera:"):      # camera:N (a webcam) or camera:FILE (a video looped as one)
        from o3dface.capture.camera import open_camera

        return open_camera(name[len("camera:"):], **options)
    device = parse_device(name)
    if device is not None and device[0] == "webcam":
        from o3dface.capture.video import VideoSource

        return VideoSource(device[1], **options)
    if device is not None:
        from o3dface.capture import sensors

        return sensors.open_sensor(name, **options)
    p = Path(path)
    if not p.exists():
        raise SourceError(f"no such file or folder: {name}")
    if p.is_dir():
        from o3dface.capture.folder import FolderSource

        return FolderSource(p, **options)
    from o3dface.safeio import check_regular

    check_regular(p, SourceError)     # a named pipe or a device would block a reader forever
    ending = p.suffix.lower()
    if ending in (".bag", ".mkv"):          # native readers: header checked here, read in a child process
        from o3dface.capture import isolated

        (isolated.check_bag_header if ending == ".bag" else isolated.check_mkv_header)(p)
        return isolated.IsolatedRecording(ending[1:], p, options)
    if ending in LANDMARK_ENDINGS:
        from o3dface.capture.landmarks import LandmarkSource

        return LandmarkSource(p, **options)
    if ending in VIDEO_ENDINGS:
        from o3dface.capture.video import VideoSource

        return VideoSource(p, **options)
    known = ", ".join((".bag", ".mkv") + LANDMARK_ENDINGS + VIDEO_ENDINGS)
    raise SourceError(f"cannot read {name}: unknown file ending {ending!r} (known: a folder, {known})")


def parse_device(name):
    """(kind, number) for a device name 'webcam', 'realsense', 'azure-kinect' or 'kinect',
    optionally ':N'; None for anything else (a path). SourceError when N is not a number."""
    kind, colon, num = str(name).lower().partition(":")
    if kind not in DEVICES:
        return None
    if colon and not num.isdigit():
        raise SourceError(f"{name}: the device number after ':' must be a whole number (e.g. {kind}:0)")
    return kind, int(num or 0)


def depth_to_mm(depth, scale):
    """(H, W) float32 mm from raw depth units (`scale` units per metre, 1000 = mm)."""
    return (np.asarray(depth, np.float32) * np.float32(1000.0 / scale)).astype(np.float32)


def positive_number(value, name, where):
    """float(value) if it is a positive finite number, else SourceError "<where>: <name> must be
    a positive number, got <value>" (fps, depth scales read from files)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = float("nan")
    if not (np.isfinite(x) and x > 0):
        raise SourceError(f"{where}: {name} must be a positive number, got {value!r}")
    return x


def check_frame_images(color, depth, size=None):
    """Reason string a colour/depth pair is unusable, or None. size: (H, W) expected."""
    if color is None:
        return "unreadable color image"
    if color.ndim != 3 or color.shape[2] != 3 or color.dtype != np.uint8:
        return "color image is not 8-bit RGB"
    if size is not None and color.shape[:2] != tuple(size):
        return "wrong size"
    if depth is not None:
        if depth.shape != color.shape[:2]:
            return "wrong size"
        if not np.any(depth > 0):
            return "all-zero depth"
    return None


def intrinsic_matrix(fx, fy, cx, cy):
    """(3, 3) float64 pinhole matrix."""
    return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], np.float64)

