"""Several faces: finding small ones, telling the performer from other people, shot cuts.

- `find_faces(detector, rgb, tile)`: MediaPipe's short-range detector (its input is 128x128)
  sees a face only when it is >= ~80 px in a 640x360 frame. A second pass over overlapping
  square tiles (default 256 px, 40% overlap, each letterboxed to 128) finds faces down to
  ~35 px; 320 px tiles miss faces under ~45 px, 128 px (upscaled) crops find them all but
  take 40 detector runs instead of 8 (`python scripts/make_test_videos.py --measure`).
- `Identity`: the performer's landmark shape (similarity-invariant, lips and jaw left out: an
  expression moves them) and appearance (skin chromaticity and lightness pattern at fixed
  landmarks), compared with a face found in a new frame (`Identity.distance`).
- `frame_signature` / `cut_distance`: a hue-saturation histogram of a thumbnail of the frame;
  a shot cut changes it (Bhattacharyya distance), a moving face in one shot hardly does.

Who the performer of a clip is (the people in it, their screen time, frontality and mouth
motion) is o3dface.tracking.people's.

Pure functions over arrays, plus the small picklable Identity (the tracker's checkpoint keeps it).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from o3dface.tracking.canonical import SKIN_LANDMARKS, canonical_mesh

__all__ = ["candidates", "parse_choice", "choose_face", "continues", "same_place", "find_faces",
           "tile_origins", "face_px", "shape_distance", "appearance", "Identity", "frame_signature",
           "cut_distance", "TILE_PX"]

TILE_PX = 256


def tile_origins(width, height, tile, overlap=0.4):
    """Top-left corners (x, y) of square tiles of side `tile` covering a width x height image,
    neighbours overlapping by `overlap` of a tile (the last row/column flush with the edge)."""
    step = max(int(tile * (1 - overlap)), 1)

    def starts(n):
        s = list(range(0, max(n - tile, 0) + 1, step))
        if s[-1] != max(n - tile, 0):
            s.append(max(n - tile, 0))
        return s

    return [(x, y) for y in starts(height) for x in starts(width)]


def _nms(dets, iou_max=0.3):
    """Detections merged across passes: the best-scoring of each overlapping group."""
    dets = sorted(dets, key=lambda d: -d[0])
    keep = []
    for d in dets:
        b = d[1]
        if all(_iou(b, k[1]) <= iou_max for k in keep):
            keep.append(d)
    return keep


def _iou(a, b):
    x0, y0, x1, y1 = max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3])
    inter = max(x1 - x0, 0.0) * max(y1 - y0, 0.0)
    area = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / max(area, 1e-9)


def find_faces(detector, rgb, tile=TILE_PX, overlap=0.4, full=True):
    """Faces in `rgb` ((H, W, 3) uint8): the detector on the whole frame (if `full`), then on
    tiles of side `tile` px (0/None: no tiles; skipped when the frame is under 1.25 tiles).
    Returns detections as the detector's: list of (score, box (4,) x0 y0 x1 y1, keypoints
    (6, 2)), image pixels, overlapping ones merged, best first."""
    H, W = rgb.shape[:2]
    dets = list(detector(rgb)) if full else []
    if tile and max(H, W) > 1.25 * tile:
        for x, y in tile_origins(W, H, int(tile), overlap):
            off = np.array([x, y, x, y], np.float64)
            for s, b, k in detector(np.ascontiguousarray(rgb[y:y + tile, x:x + tile])):
                dets.append((s, b + off, k + off[:2]))
    return _nms(dets)


def candidates(detector, landmarker, rgb, tile=TILE_PX, min_presence=0.5, full=True, most=8):
    """[(presence, (468, 3) landmarks px)] of the faces find_faces finds (at most `most`),
    each refined once on its landmark ROI; one face found twice is kept once."""
    out = []
    for d in find_faces(detector, rgb, tile, full=full)[:most]:
        presence, lm = landmarker(rgb, detector.roi(d))
        if presence >= min_presence:
            p2, lm2 = landmarker(rgb, landmarker.roi(lm))
            if p2 >= min_presence:
                presence, lm = p2, lm2
            if not any(same_place(lm, o) for _, o in out):
                out.append((presence, lm))
    return out


def face_px(landmarks_px):
    """The face's size in the image: the larger side (px) of its landmarks' bounding box."""
    p = np.asarray(landmarks_px)[:, :2]
    return float(np.ptp(p, axis=0).max())


@lru_cache(maxsize=None)
def _shape_ids():
    """Landmarks of the identity shape: all but the lips, mouth and lower jaw (canonical y
    below the nose's base, within 55 mm of the midline), which an expression moves most."""
    V, _ = canonical_mesh()
    ids = np.nonzero((V[:, 1] > V[2, 1]) | (np.abs(V[:, 0]) > 55))[0]
    ids.setflags(write=False)
    return ids


def shape_distance(A, B):
    """Shape difference of two landmark sets A, B ((468, 3) float64 pixels, relative z): RMS
    residual of the best 3D similarity fit of A onto B over the identity landmarks, over B's
    RMS size (0 = the same shape; pose, position and scale do not count)."""
    from o3dface.transform import similarity_fit

    ids = _shape_ids()
    X, Y = np.asarray(A, np.float64)[ids], np.asarray(B, np.float64)[ids]
    s, R, t = similarity_fit(X, Y)
    r = s * X @ R.T + t - Y
    return float(np.sqrt((r ** 2).sum(1).mean() / max(((Y - Y.mean(0)) ** 2).sum(1).mean(), 1e-12)))


def appearance(rgb, landmarks_px):
    """(15, 3) float64 appearance of a face: at 15 skin landmarks, the median colour of a small
    window as (r, g) chromaticity and lightness over the face's mean lightness. Lighting level
    cancels; hue and the light/dark pattern stay."""
    H, W = rgb.shape[:2]
    P = np.asarray(landmarks_px, np.float64)[:, :2]
    pts = P[list(SKIN_LANDMARKS)]
    r = max(1, int(round(face_px(landmarks_px) / 40)))
    out = []
    for x, y in pts:
        x0, x1 = int(np.clip(round(x) - r, 0, W - 1)), int(np.clip(round(x) + r + 1, 1, W))
        y0, y1 = int(np.clip(round(y) - r, 0, H - 1)), int(np.clip(round(y) + r + 1, 1, H))
        c = np.median(rgb[y0:y1, x0:x1].reshape(-1, 3).astype(np.float64), axis=0) + 1.0
        out.append([c[0] / c.sum(), c[1] / c.sum(), c.sum()])
    a = np.array(out)
    a[:, 2] /= a[:, 2].mean()
    return a


def _appearance_distance(a, b):
    return float(np.sqrt((((a - b) * [4.0, 4.0, 1.0]) ** 2).sum(1).mean()))


@dataclass
class Identity:
    """Who the performer is: shape ((468, 3) landmarks of a reference frame), colour ((15, 3)
    appearance), size (face px), centre ((2,) px), seen (last frame index), n (frames folded in).

    distance(landmarks, colour) = shape_distance / 0.03 + appearance distance / 0.05: 1-4 for
    the sample performer in another expression, size or shot, 8 and more for the astronaut
    photograph (the test clips of scripts/make_test_videos.py); `MATCH` = 5 is the threshold.
    """

    shape: np.ndarray
    colour: np.ndarray
    size: float
    centre: np.ndarray
    seen: int = 0
    n: int = 1

    MATCH = 5.0

    @classmethod
    def of(cls, rgb, landmarks_px, index=0):
        lm = np.asarray(landmarks_px, np.float64)
        return cls(lm.copy(), appearance(rgb, lm), face_px(lm), lm[:, :2].mean(0), int(index))

    def distance(self, landmarks_px, colour):
        return shape_distance(landmarks_px, self.shape) / 0.03 + _appearance_distance(colour, self.colour) / 0.05

    def update(self, rgb, landmarks_px, index, learn=30):
        """Fold a tracked frame in: position and size always; appearance as a running mean over
        the first `learn` frames (then fixed, so a slow drift to another face cannot teach it)."""
        lm = np.asarray(landmarks_px, np.float64)
        self.size, self.centre, self.seen = face_px(lm), lm[:, :2].mean(0), int(index)
        if self.n < learn:
            self.n += 1
            self.colour = self.colour + (appearance(rgb, lm) - self.colour) / self.n


def continues(prev, lm):
    """Whether landmarks lm ((468, 3) px) tracked from the ROI of `prev` (or None) are the same
    face, not a jump: the centre moved under half a face, the size changed under 1.5x."""
    if prev is None:
        return True
    size0, size1 = face_px(prev), face_px(lm)
    jump = np.linalg.norm(lm[:, :2].mean(0) - prev[:, :2].mean(0))
    return jump < 0.5 * size0 and 0.67 < size1 / max(size0, 1e-9) < 1.5


def same_place(a, b):
    """Whether two landmark sets are one face found twice (centres within 0.3 of b's size,
    sizes within 2x)."""
    return (face_px(a) >= 0.5 * face_px(b) and
            np.linalg.norm(a[:, :2].mean(0) - b[:, :2].mean(0)) <= 0.3 * face_px(b))


def parse_choice(face=None, point=None, identity=None):
    """The tracker's choice of performer (see FaceTracker.select_face) as a tuple:
    ('point', x, y), ('identity', Identity), ('largest',) or ('index', N)."""
    if point is not None:
        x, y = (float(v) for v in point)
        return ("point", x, y)
    if identity is not None:
        if not isinstance(identity, Identity):
            raise ValueError("identity must be a faces.Identity")
        return ("identity", identity)
    if face is None or face == "largest":
        return ("largest",)
    if isinstance(face, (int, np.integer)) and not isinstance(face, bool) and face >= 1:
        return ("index", int(face))
    raise ValueError(f"face must be 'largest' or a number >= 1 (the N-th face from the left), not {face!r}")


def choose_face(rgb, landmarks, choice, performer=None, recent=False):
    """Index into `landmarks` (list of (468, 3) px) of the performer, or None.

    performer : an Identity: the face nearest it, if under Identity.MATCH (never another); with
    `recent` (the performer was tracked a moment ago, in this shot) a face where it was, of its
    size (centre within half a face, size within 1.5x), is allowed up to 2 MATCH: continuity
    of position and size vouches for a face an expression or a turn made look less like itself.
    Without one, choice (the tracker's): ('largest',), ('index', N) the N-th from the left
    (None if fewer), ('point', x, y) the face whose landmark box holds the point, else the
    nearest; ('identity', Identity) as performer.
    """
    if not landmarks:
        return None
    if performer is None and choice[0] == "identity":
        performer = choice[1]
    if performer is not None:
        d = np.array([performer.distance(lm, appearance(rgb, lm)) for lm in landmarks])
        if recent:
            near = np.array([np.linalg.norm(lm[:, :2].mean(0) - performer.centre) < 0.5 * performer.size
                             and 0.67 < face_px(lm) / max(performer.size, 1e-9) < 1.5 for lm in landmarks])
            d = np.where(near, d / 2, d)
        best = int(np.argmin(d))
        return best if d[best] < Identity.MATCH else None
    size = [face_px(lm) for lm in landmarks]
    centre = [lm[:, :2].mean(0) for lm in landmarks]
    if choice[0] == "largest":
        return int(np.argmax(size))
    if choice[0] == "index":
        order = np.argsort([c[0] for c in centre])
        return int(order[choice[1] - 1]) if choice[1] <= len(order) else None
    q = np.array(choice[1:], np.float64)
    inside = [i for i, lm in enumerate(landmarks) if np.all(lm[:, :2].min(0) <= q) and np.all(q <= lm[:, :2].max(0))]
    return min(inside or range(len(landmarks)), key=lambda i: np.linalg.norm(centre[i] - q))


def frame_signature(rgb):
    """(16 * 8,) float32 normalised hue-saturation histogram of a 64-px-wide thumbnail."""
    import cv2

    h, w = rgb.shape[:2]
    small = cv2.resize(rgb, (64, max(1, int(round(64 * h / w)))), interpolation=cv2.INTER_AREA)
    hsv = cv2.cvtColor(small, cv2.COLOR_RGB2HSV)
    hist = cv2.calcHist([hsv], [0, 1], None, [16, 8], [0, 180, 0, 256]).ravel()
    return (hist / max(hist.sum(), 1e-9)).astype(np.float32)


def cut_distance(a, b):
    """Bhattacharyya distance in [0, 1] between two frame signatures (0 = the same colours)."""
    return float(np.sqrt(max(0.0, 1.0 - np.sqrt(np.asarray(a, np.float64) * np.asarray(b, np.float64)).sum())))
