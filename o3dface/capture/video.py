"""Plain video files and webcams through OpenCV: colour only.

Frames carry no depth. Their intrinsics are the camera's when given (`intrinsics=`: a (3, 3)
matrix or an Open3D intrinsic JSON; for a file, else a `<video>.intrinsic.json` beside it),
scaled to the frame size when it was calibrated at another of the same aspect; otherwise None,
and the tracker guesses them from the image size. The tracker fits the head pose by PnP and
flags its output `depth_source='model'`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from o3dface.capture import Frame, Source, SourceError

__all__ = ["VideoSource"]


class VideoSource(Source):
    """Frames of a video file (path) or webcam (int device number) via cv2.VideoCapture."""

    kind = "video"

    def __init__(self, path, fps=None, intrinsics=None):
        import cv2

        super().__init__()
        self.path = path
        self.is_webcam = isinstance(path, int)
        self.cap = cv2.VideoCapture(path if self.is_webcam else str(path))
        if not self.cap.isOpened():
            self.cap.release()
            what = f"webcam {path}" if self.is_webcam else str(path)
            raise SourceError(f"cannot open {what} with OpenCV (no such device, or a codec/backend "
                              f"this OpenCV build lacks)")
        got = self.cap.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps or (got if got and got > 0 else 30.0))
        n = int(self.cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        self._len = n if n > 0 and not self.is_webcam else None
        size = (int(self.cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(self.cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        if intrinsics is None and not self.is_webcam:
            side = Path(str(path)).with_suffix(".intrinsic.json")
            intrinsics = side if side.is_file() else None
        try:
            self.intrinsics = None if intrinsics is None else _intrinsics(intrinsics, size)
        except SourceError:
            self.cap.release()
            raise

    def __len__(self):
        if self._len is None:
            raise TypeError("length unknown for a live source")
        return self._len

    def __iter__(self):
        import cv2

        i, misses = 0, 0
        while self.cap.isOpened():
            ok, bgr = self.cap.read()
            if not ok:
                if self._len is not None and i < self._len and misses < 10:
                    self._skip(i, "unreadable video frame")
                    i, misses = i + 1, misses + 1
                    continue
                break
            misses = 0
            if bgr is None or bgr.ndim != 3:
                self._skip(i, "unreadable video frame")
            else:
                yield Frame(color=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), timestamp=i / self.fps, index=i,
                            intrinsics=self.intrinsics)
            i += 1

    def close(self):
        self.cap.release()


def _intrinsics(given, size):
    """(3, 3) float64 K for frames of `size` (W, H) from a matrix or an intrinsic JSON path."""
    if isinstance(given, (str, Path)):
        from o3dface.capture.folder import read_intrinsic_json

        K, (w, h), _ = read_intrinsic_json(given)
        what = str(given)
    else:
        K, what = np.asarray(given, np.float64), "intrinsics"
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or not (K[0, 0] > 0 and K[1, 1] > 0):
            raise SourceError("intrinsics must be a finite (3, 3) matrix with positive focal lengths")
        w, h = size
    W, H = size
    if (w, h) != (W, H) and W and H:
        if abs(w / h - W / H) > 0.01:
            raise SourceError(f"{what}: made for {w}x{h} frames, the video's are {W}x{H} (another aspect ratio)")
        K, s = K.copy(), W / w  # the same camera, scaled (pixel centres: c' = (c + 0.5) s - 0.5)
        K[0, 0], K[1, 1] = K[0, 0] * s, K[1, 1] * s
        K[0, 2], K[1, 2] = (K[0, 2] + 0.5) * s - 0.5, (K[1, 2] + 0.5) * s - 0.5
    return K
