"""What the app plays: the source mesh, frame sources and the per-frame tracking step.

`source_mesh()` is the 468-vertex tracking topology (MediaPipe's canonical face, mm).
`open_recording(path)` gives a `Player`: random-access frames of a recording with their tracked
head-space points, read and tracked in a worker thread (so scrubbing works on what has been
read so far). With no path the app plays the embedded sample recording.

`ExpressionSource` is a stand-in that needs no tracker: the paper's six expressions played on
the canonical mesh (displacements carried over from a sample target). The app uses it only
when asked (`--synthetic`) or when the recording/tracker modules are unavailable.

Thread role: `Player.run()` runs in the worker; the main thread calls `get(i)` / `available`.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = ["source_mesh", "FrameData", "ExpressionSource", "TrackedRecording"]


@lru_cache(maxsize=None)
def source_mesh():
    """(V (468, 3) float64 mm, F (898, 3) int64): the source tracking mesh at rest."""
    from o3dface.tracking.canonical import canonical_mesh

    return canonical_mesh()


@dataclass
class FrameData:
    """One frame as the app shows it.

    index : frame number.  head : (468, 3) float64 head-space source points (mm) or None (no face).
    color : (h, w, 3) uint8 RGB thumbnail or None.  cloud : (p, 3) float32 head-space points of
    the depth image (subsampled) or None.  track_ms : tracking time.  reason : why no face.
    pose : (4, 4) camera_from_head of the tracked face or None (the ARKit stream's head angles).
    """

    index: int
    head: np.ndarray | None
    color: np.ndarray | None = None
    cloud: np.ndarray | None = None
    track_ms: float = 0.0
    reason: str = ""
    pose: np.ndarray | None = None


class ExpressionSource:
    """The six sample expressions, each eased in and out, on the canonical source mesh.

    The per-vertex motion comes from target-a's ground-truth expressions, carried to the 468
    source vertices by nearest neighbour after a similarity fit of the 38 sample
    correspondences, and scaled back to the source's size. fps : playback rate.
    """

    def __init__(self, frames_per_expression=30, fps=30.0):
        from o3dface import correspondence as corr, sample
        from o3dface.transform import apply, similarity_fit

        Vs, Fs = source_mesh()
        t = sample.load_target("target-a")
        c = corr.load_correspondences(sample.correspondences_path("target-a"))
        s, R, tr = similarity_fit(Vs[c.source_vertices], t.V[c.target_vertices])
        P = apply(s, R, tr, Vs)
        from scipy.spatial import cKDTree

        _, nn = cKDTree(t.V).query(P)
        self.neutral = Vs
        self.disp = {}
        for expr in sample.EXPRESSIONS:
            d = (t.expression(expr) - t.V)[nn]
            self.disp[expr] = (d @ R) / s        # back into source space: R^T d / s
        self.fps = float(fps)
        self.expressions = list(sample.EXPRESSIONS)
        self.n = frames_per_expression * len(self.expressions)
        self.k = frames_per_expression

    def __len__(self):
        return self.n

    def frame(self, i):
        i = int(i) % self.n
        expr = self.expressions[i // self.k]
        a = np.sin(np.pi * ((i % self.k) + 0.5) / self.k) ** 2
        return FrameData(i, self.neutral + a * self.disp[expr], reason=expr)


class TrackedRecording:
    """A recording read and tracked in a worker thread, kept for random access.

    path : anything `o3dface.capture.open_source` reads ('camera:0': a webcam). face : the
    performer (o3dface.tracking.people.follow: None = auto for a video or camera, 'auto', 'Pn');
    `people` lists who was found, once the worker has looked; given (a list a scan of the same clip
    made, e.g. the app's earlier player), the worker follows `face` among them without scanning
    again. Frames arrive in order; `available`
    says how many are ready; `frame(i)` gives FrameData for i < available. `error` holds a
    one-line reason if reading stopped. Thread role: `start()` spawns the worker; every other
    method is for the main thread (guarded by a lock).
    """

    def __init__(self, path, thumb_width=200, cloud_points=6000, face=None, people=None):
        from o3dface.capture import open_source

        self.path, self.face = path, face
        self._known = None if people is None else list(people)
        self.people = []
        self.source = open_source(path)
        self.fps = float(getattr(self.source, "fps", 30.0) or 30.0)
        try:
            self.expected = len(self.source)
        except TypeError:
            self.expected = None
        self.thumb_width = thumb_width
        self.cloud_points = cloud_points
        self._frames = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.error = None
        self.done = False
        self.neutral = None
        self._thread = None
        self.tracker = None

    def start(self):
        self._thread = threading.Thread(target=self._run, name="o3dface-tracking", daemon=True)
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()

    def close(self, timeout=5.0):
        """Stop the worker, wait up to `timeout` s for it, and close the source (main thread)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        if self._thread is None or not self._thread.is_alive():
            close = getattr(self.source, "close", None)
            if close is not None:
                close()

    @property
    def available(self):
        with self._lock:
            return len(self._frames)

    def __len__(self):
        return self.available

    def frame(self, i):
        with self._lock:
            return self._frames[int(i)]

    def _run(self):
        import time

        from o3dface.tracking import FaceTracker

        try:
            from o3dface.tracking.people import follow

            self.tracker = tr = FaceTracker(filter=True)
            if self._known is not None:            # the people are known: follow the one chosen
                from o3dface.tracking.people import choose

                tr.select_face(identity=choose(self._known, self.face))
                source, self.people = self.source, self._known
            else:
                source, self.people = follow(tr, self.source, self.face, self.path)
            for frame in source:
                if self._stop.is_set():
                    break
                t0 = time.perf_counter()
                r = tr.process(frame)
                ms = (time.perf_counter() - t0) * 1e3
                fd = FrameData(len(self._frames), None, track_ms=ms, reason=getattr(r, "reason", "") or "")
                if r.ok:
                    fd.head = np.asarray(r.head, np.float64)
                    fd.pose = getattr(r, "pose", None)
                    fd.cloud = self._cloud(frame, r)
                if frame.color is not None:
                    fd.color = _thumbnail(frame.color, self.thumb_width)
                with self._lock:
                    self._frames.append(fd)
        except Exception as exc:   # the worker must not die silently: the panel shows this line
            self.error = f"{type(exc).__name__}: {exc}"
        finally:
            self.done = True

    def _cloud(self, frame, r):
        """(p, 3) float32 head-space points of the frame's depth image, subsampled, or None."""
        if frame.depth is None or frame.intrinsics is None or r.pose is None:
            return None
        D = np.asarray(frame.depth, np.float32)
        K = np.asarray(frame.intrinsics, np.float64)
        v, u = np.nonzero(D > 0)
        if len(v) == 0:
            return None
        z = D[v, u].astype(np.float64)
        P = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], axis=1)
        head_from_cam = np.linalg.inv(np.asarray(r.pose, np.float64))
        Q = P @ head_from_cam[:3, :3].T + head_from_cam[:3, 3]
        Q = Q[np.linalg.norm(Q, axis=1) < 150.0]            # keep the head, drop the background
        step = max(1, len(Q) // self.cloud_points)
        return Q[::step].astype(np.float32)


def _thumbnail(rgb, width):
    import cv2

    h, w = rgb.shape[:2]
    if w <= width:
        return np.ascontiguousarray(rgb)
    return cv2.resize(rgb, (width, int(round(h * width / w))), interpolation=cv2.INTER_AREA)
