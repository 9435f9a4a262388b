"""Plain video files and webcams through OpenCV: colour only.

Frames carry no depth and no intrinsics; the tracker then lifts landmarks with the face
model's relative z and an assumed focal length, and flags its output `depth_source='model'`.
"""

from __future__ import annotations

from o3dface.capture import Frame, Source, SourceError

__all__ = ["VideoSource"]


class VideoSource(Source):
    """Frames of a video file (path) or webcam (int device number) via cv2.VideoCapture."""

    kind = "video"

    def __init__(self, path, fps=None):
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
                yield Frame(color=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), timestamp=i / self.fps, index=i)
            i += 1

    def close(self):
        self.cap.release()
