"""What the tracker made of one frame (TrackResult), and the frame check every entry makes."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["TrackResult"]


@dataclass
class TrackResult:
    """What the tracker made of one frame.

    ok : whether a face was tracked; reason : why not ('no face', 'bad frame', ...) or None.
    landmarks_px : (468, 3) float64 pixels (x, y, relative z), or None.
    points : (468, 3) float64 camera-space mm (x right, y down, z away), or None: the lifted
        landmarks; with the filter on, the filtered head points put back in the camera
        (head @ R.T + t, pose = [R t]).
    pose : (4, 4) float64 camera_from_head, or None.
    head : (468, 3) float64 head-space mm (the source tracking mesh this frame), or None.
    displacement : (468, 3) float64 mm, head - neutral; None until a neutral exists.
    depth_source : 'depth' (sensor depth), 'model' (relative z, no depth), 'landmarks' (stream).
    measured : (468,) bool, landmarks whose depth came from the depth image.
    view_cos : (468,) float64 |cos| of the angle between the face's normal at each landmark
        and its viewing ray (1 facing the camera, ~0 on the silhouette), or None (no depth).
    face_px : the tracked face's size in the image (px, the larger side of its landmark box;
        0 without one).  shot : the shot number (0, +1 at each cut the tracker saw).
    flags : 'cut' (the colours changed: a new shot), 'jump' (the landmarks jumped: detected
        again), 'found' (the performer, after a cut or a loss), 'small face' (under 64 px),
        'others N' (N other faces left alone, on frames that detect), 'shot neutral'.
    ms : {stage: milliseconds}.
    """

    ok: bool
    reason: str | None = None
    index: int = 0
    timestamp: float = 0.0
    landmarks_px: np.ndarray | None = None
    points: np.ndarray | None = None
    pose: np.ndarray | None = None
    head: np.ndarray | None = None
    displacement: np.ndarray | None = None
    depth_source: str | None = None
    measured: np.ndarray | None = None
    view_cos: np.ndarray | None = None
    presence: float = 0.0
    detected: bool = False
    face_px: float = 0.0
    shot: int = 0
    flags: list = field(default_factory=list)
    ms: dict = field(default_factory=dict)


def _check_rgb(rgb):
    if not isinstance(rgb, np.ndarray) or rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError("rgb must be an (H, W, 3) uint8 array")
    if rgb.shape[0] < 32 or rgb.shape[1] < 32:
        raise ValueError("rgb must be at least 32x32 pixels")
    return np.ascontiguousarray(rgb)
