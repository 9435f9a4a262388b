"""Cameras: a colour webcam through OpenCV, a video file played as one, and a look-ahead.

    src = open_camera(0)                    # /dev/video0 (any OpenCV backend); SourceError if none
    src = open_camera("clip.mp4")           # the clip, looped, as a live camera (tests, demos)
    src = limit_seconds(src, 10)            # stop after 10 s of frames (timestamps)
    ahead = Lookahead(src); first = ahead.head(90)   # read ahead, then iterate from the start

A camera is live: `len()` raises TypeError, frames come until `close()` (or the time limit).
Webcam frames carry the wall-clock time since the first frame; a looped video its frame
number / fps (deterministic), counting on across loops. Thread role: read by one thread.
"""

from __future__ import annotations

import time

from o3dface.capture import Frame, Source, SourceError

__all__ = ["CameraSource", "LoopedVideo", "Lookahead", "open_camera", "limit_seconds"]


class CameraSource(Source):
    """A colour webcam (device number) via cv2.VideoCapture; SourceError when there is none
    or it gives no first frame."""

    kind = "webcam"
    is_webcam = True

    def __init__(self, device=0, fps=None):
        import cv2

        super().__init__()
        self.device = int(device)
        log = cv2.utils.logging
        level = log.getLogLevel()
        log.setLogLevel(log.LOG_LEVEL_ERROR)        # a missing device: our one message, not OpenCV's warnings
        try:
            self.cap = cv2.VideoCapture(self.device)
            ok, bgr = (self.cap.read() if self.cap.isOpened() else (False, None))
        finally:
            log.setLogLevel(level)
        if not ok or bgr is None:
            self.cap.release()
            raise SourceError(f"camera:{self.device}: no camera {self.device} (OpenCV could not open or read it: "
                              f"connect a webcam, check /dev/video{self.device} and its permissions, or try another "
                              "number; --camera FILE plays a video file as a camera)")
        self._first = bgr
        got = self.cap.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps or (got if got and got > 0 else 30.0))
        self.intrinsics = None

    def __len__(self):
        raise TypeError("length unknown for a live source")

    def __iter__(self):
        import cv2

        t0, i, bgr = time.perf_counter(), 0, self._first
        self._first = None
        while self.cap.isOpened():
            if bgr is None:
                ok, bgr = self.cap.read()
                if not ok:
                    break
            if bgr.ndim == 3:
                yield Frame(color=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), timestamp=time.perf_counter() - t0, index=i)
            else:
                self._skip(i, "unreadable camera frame")
            i, bgr = i + 1, None

    def close(self):
        self.cap.release()


class LoopedVideo(Source):
    """A video file played as a live camera: looped, no length (a stand-in for a device)."""

    kind = "webcam"
    is_webcam = True

    def __init__(self, path, fps=None):
        from o3dface.capture.video import VideoSource

        super().__init__()
        self.path = path
        self._video = VideoSource(path, fps=fps)
        self.fps, self.intrinsics = self._video.fps, self._video.intrinsics
        self._video.close()
        self._open = True

    def __len__(self):
        raise TypeError("length unknown for a live source")

    def __iter__(self):
        from o3dface.capture.video import VideoSource

        i = 0
        while self._open:
            video = VideoSource(self.path, fps=self.fps)
            n = 0
            try:
                for f in video:
                    if not self._open:
                        return
                    yield Frame(color=f.color, timestamp=i / self.fps, index=i, intrinsics=f.intrinsics)
                    i, n = i + 1, n + 1
            finally:
                video.close()
            if n == 0:
                raise SourceError(f"{self.path}: no frame could be read to play as a camera")

    def close(self):
        self._open = False


def open_camera(which=0, fps=None):
    """A live camera: a device number (int or digits) -> CameraSource, a video file ->
    LoopedVideo. SourceError when there is no such camera or file."""
    from pathlib import Path

    text = str(which)
    if text.isdigit():
        return CameraSource(int(text), fps=fps)
    if not Path(text).is_file():
        raise SourceError(f"camera:{text}: not a camera number (0, 1, ...) nor a video file")
    return LoopedVideo(text, fps=fps)


class _Limited(Source):
    def __init__(self, src, seconds):
        super().__init__()
        self.src, self.seconds = src, float(seconds)
        self.skipped = src.skipped
        for k in ("fps", "kind", "is_webcam", "intrinsics", "path"):
            if hasattr(src, k):
                setattr(self, k, getattr(src, k))

    def __len__(self):
        import math

        return min(len(self.src), max(1, math.ceil(self.seconds * self.fps)))

    def __iter__(self):
        for f in self.src:
            if f.timestamp >= self.seconds:
                return
            yield f

    def close(self):
        self.src.close()


def limit_seconds(src, seconds):
    """`src` that stops at the first frame whose timestamp is >= `seconds` (> 0)."""
    import math

    if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
        raise SourceError(f"seconds must be a positive number, got {seconds!r}")
    return _Limited(src, seconds)


class Lookahead(Source):
    """A source read ahead: `head(n)` reads (at most) its first n frames into memory; iterating
    yields them, then the rest. For choosing the performer of a live source before tracking."""

    def __init__(self, src):
        super().__init__()
        self.src, self._buf, self._it = src, [], None
        self.skipped = src.skipped
        for k in ("fps", "kind", "is_webcam", "intrinsics", "path"):
            if hasattr(src, k):
                setattr(self, k, getattr(src, k))

    def __len__(self):
        return len(self.src)

    def head(self, n):
        """The first n frames (fewer where the source ends), kept for the iteration."""
        if self._it is None:
            self._it = iter(self.src)
        while len(self._buf) < n:
            try:
                self._buf.append(next(self._it))
            except StopIteration:
                break
        return list(self._buf)

    def __iter__(self):
        if self._it is None:
            self._it = iter(self.src)
        while self._buf:
            yield self._buf.pop(0)
        yield from self._it

    def close(self):
        self.src.close()
