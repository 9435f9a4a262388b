"""MediaPipe's face detector (BlazeFace short range) and 468-point face mesh, run by cv2.dnn.

The pre- and post-processing follows MediaPipe's graph configs (google-ai-edge/mediapipe):
`face_detection_short_range.pbtxt` (128x128 letterboxed input in [-1, 1], SSD anchors,
sigmoid scores, weighted non-maximum suppression), `face_detection_front_detection_to_roi.pbtxt`
(ROI from the two eye keypoints, rotated so the eyes are level, 1.5x, square) and
`face_landmark_cpu.pbtxt` / `face_landmark_landmarks_to_roi.pbtxt` (192x192 crop in [0, 1],
landmarks projected back through the ROI, the next ROI from landmarks 33 and 263).

Thread role: a model object is not shared between threads; each FaceTracker owns its own.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

__all__ = ["Roi", "FaceDetector", "FaceLandmarker", "model_path"]


def model_path(name):
    """Path of a shipped MediaPipe file (o3dface/data/mediapipe/<name>)."""
    return resources.files("o3dface").joinpath("data", "mediapipe", name)


@lru_cache(maxsize=None)

def _load_net(name):
    import cv2

    path = str(model_path(name))
    try:
        return cv2.dnn.readNetFromTFLite(path)
    except cv2.error as exc:  # pragma: no cover - depends on the OpenCV build
        raise RuntimeError(f"cannot load {name} with cv2.dnn.readNetFromTFLite (OpenCV >= 4.8 "
                           f"with TFLite import is needed): {exc}") from None


@dataclass(frozen=True)
class Roi:
    """A rotated square region in image pixels: centre (cx, cy), side `size`, angle `rotation`
    (radians; the region's x axis is (cos r, sin r) in image pixels, y down)."""

    cx: float
    cy: float
    size: float
    rotation: float

    def corners(self):
        """(3, 2) float32: top-left, top-right, bottom-left corners in image pixels."""
        c, s = np.cos(self.rotation), np.sin(self.rotation)
        ax, ay = np.array([c, s]), np.array([-s, c])
        h = 0.5 * self.size
        o = np.array([self.cx, self.cy])
        return np.array([o - h * ax - h * ay, o + h * ax - h * ay, o - h * ax + h * ay], np.float32)


def _normalize_radians(a):
    return a - 2 * np.pi * np.floor((a + np.pi) / (2 * np.pi))


def roi_from_points(p0, p1, xmin, ymin, xmax, ymax, scale=1.5):
    """The ROI MediaPipe makes from a box and two keypoints (rotation from p0 -> p1)."""
    rotation = _normalize_radians(0.0 - np.arctan2(-(p1[1] - p0[1]), p1[0] - p0[0]))
    w, h = xmax - xmin, ymax - ymin
    return Roi(0.5 * (xmin + xmax), 0.5 * (ymin + ymax), max(w, h) * scale, float(rotation))


def _ssd_anchors():
    """(896, 2) float32 anchor centres (normalised) of the short-range face detector."""
    strides, out = [8, 16, 16, 16], []
    i = 0
    while i < len(strides):
        j, n = i, 0
        while j < len(strides) and strides[j] == strides[i]:
            n += 2  # aspect ratio 1.0 + the interpolated scale, both fixed size
            j += 1
        fm = int(np.ceil(128 / strides[i]))
        yy, xx = np.mgrid[0:fm, 0:fm]
        c = np.stack([(xx + 0.5) / fm, (yy + 0.5) / fm], -1).reshape(-1, 1, 2)
        out.append(np.repeat(c, n, axis=1).reshape(-1, 2))
        i = j
    return np.concatenate(out).astype(np.float32)


class FaceDetector:
    """BlazeFace short range: faces in an RGB image as boxes + 6 keypoints, in pixels.

    Keypoints: right eye, left eye, nose tip, mouth centre, right ear, left ear (the person's).
    """

    def __init__(self, min_score=0.5, nms_iou=0.3):
        self.net = _load_net("face_detection_short_range.tflite")
        self.anchors = _ssd_anchors()
        self.min_score = float(min_score)
        self.nms_iou = float(nms_iou)

    def __call__(self, rgb):
        """Detections in `rgb` : (H, W, 3) uint8, best first: list of (score, box (4,) x0 y0 x1
        y1 pixels, keypoints (6, 2) pixels)."""
        import cv2

        H, W = rgb.shape[:2]
        s = 128.0 / max(H, W)
        nw, nh = int(round(W * s)), int(round(H * s))
        px, py = (128 - nw) // 2, (128 - nh) // 2
        canvas = np.zeros((128, 128, 3), np.float32)
        canvas[py:py + nh, px:px + nw] = cv2.resize(rgb, (nw, nh), interpolation=cv2.INTER_AREA)
        blob = (canvas.transpose(2, 0, 1)[None] / 127.5 - 1.0).astype(np.float32)
        self.net.setInput(blob)
        reg, cls = self.net.forward(["regressors", "classificators"])
        reg, logit = reg[0], np.clip(cls[0, :, 0].astype(np.float64), -100, 100)
        score = 1.0 / (1.0 + np.exp(-logit))
        keep = np.nonzero(score >= self.min_score)[0]
        if len(keep) == 0:
            return []
        a = self.anchors[keep]
        r = reg[keep] / 128.0
        cx, cy = r[:, 0] + a[:, 0], r[:, 1] + a[:, 1]
        w, h = r[:, 2], r[:, 3]
        boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], 1)
        kps = r[:, 4:16].reshape(-1, 6, 2) + a[:, None, :]
        # letterbox removal, then to pixels
        to_px = lambda x, y: ((x * 128 - px) / s, (y * 128 - py) / s)  # noqa: E731
        bx0, by0 = to_px(boxes[:, 0], boxes[:, 1])
        bx1, by1 = to_px(boxes[:, 2], boxes[:, 3])
        boxes = np.stack([bx0, by0, bx1, by1], 1)
        kx, ky = to_px(kps[..., 0], kps[..., 1])
        kps = np.stack([kx, ky], -1)
        return self._weighted_nms(score[keep], boxes, kps)

    def _weighted_nms(self, score, boxes, kps):
        order = np.argsort(-score)
        out = []
        while len(order):
            b = boxes[order]
            x0 = np.maximum(b[0, 0], b[:, 0]); y0 = np.maximum(b[0, 1], b[:, 1])  # noqa: E702
            x1 = np.minimum(b[0, 2], b[:, 2]); y1 = np.minimum(b[0, 3], b[:, 3])  # noqa: E702
            inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
            area = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
            iou = inter / np.maximum(area[0] + area - inter, 1e-9)
            group = order[iou > self.nms_iou]
            wts = score[group][:, None]
            box = (boxes[group] * wts).sum(0) / wts.sum()
            kp = (kps[group] * wts[:, :, None]).sum(0) / wts.sum()
            out.append((float(score[order[0]]), box, kp))
            order = order[iou <= self.nms_iou]
        return out

    @staticmethod
    def roi(detection):
        """The landmark model's ROI for one detection (MediaPipe's detection-to-ROI)."""
        _, box, kp = detection
        return roi_from_points(kp[0], kp[1], *box)


class FaceLandmarker:
    """MediaPipe's face mesh model: 468 landmarks of the face inside a ROI."""

    SIZE = 192

    def __init__(self, min_presence=0.5):
        self.net = _load_net("face_landmark.tflite")
        self.min_presence = float(min_presence)

    def __call__(self, rgb, roi):
        """Landmarks of the face in `roi` of `rgb` : (H, W, 3) uint8.

        Returns (presence score, (468, 3) float64 pixels: x, y in the image, z relative, in
        the same pixel scale as x, smaller = nearer the camera).
        """
        import cv2

        S = self.SIZE
        src = roi.corners()
        dst = np.array([[0, 0], [S, 0], [0, S]], np.float32)
        M = cv2.getAffineTransform(src, dst)
        crop = cv2.warpAffine(rgb, M, (S, S), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        blob = (crop.astype(np.float32).transpose(2, 0, 1)[None] / 255.0)
        self.net.setInput(blob)
        lm, flag = self.net.forward(["conv2d_21", "conv2d_31"])
        presence = float(1.0 / (1.0 + np.exp(-np.clip(flag.ravel()[0], -100, 100))))
        lm = lm.reshape(468, 3).astype(np.float64)
        Minv = cv2.invertAffineTransform(M).astype(np.float64)
        xy = lm[:, :2] @ Minv[:, :2].T + Minv[:, 2]
        z = lm[:, 2] * (roi.size / S)
        return presence, np.column_stack([xy, z])

    @staticmethod
    def roi(landmarks):
        """The next frame's ROI from (468, 3) landmarks (MediaPipe's landmarks-to-ROI)."""
        p = landmarks[:, :2]
        (x0, y0), (x1, y1) = p.min(0), p.max(0)
        return roi_from_points(p[33], p[263], x0, y0, x1, y1)
