"""FaceTracker: frames -> 468 landmarks -> 3D (depth) -> head pose -> filtered source mesh.

Thread role: a FaceTracker is used by one thread at a time (the app runs it in a worker
thread); it holds the ROI, filter and neutral state of one performer.
"""

from __future__ import annotations

import copy
import time

import numpy as np

from o3dface.tracking import faces, geometry
# the canonical face and its landmark facts live in o3dface.tracking.canonical (re-exported here)
from o3dface.tracking.canonical import (NUM_LANDMARKS, STABLE_LANDMARKS, _canonical, canonical_mesh,
                                        pose_weights, procrustes_weights)
from o3dface.tracking.canonical import canonical_normals as _canonical_normals
from o3dface.tracking.filters import OneEuroFilter
from o3dface.tracking.result import TrackResult, _check_rgb

__all__ = ["FaceTracker", "TrackResult", "canonical_mesh", "procrustes_weights", "pose_weights",
           "STABLE_LANDMARKS", "NUM_LANDMARKS"]


default_pose_weights = pose_weights


class FaceTracker:
    """The source-side face tracker (MediaPipe models through cv2.dnn, no mediapipe package).

        tr = FaceTracker()                 # filter=True: One Euro on head-space points
        lm = tr.detect(rgb)                # (468, 3) pixels or None: one image, no state
        for frame in open_source(path):
            r = tr.process(frame)          # TrackResult: ROI tracking, lifting, pose, filter
            if r.ok and r.displacement is not None: ...

    Options: filter (bool), min_cutoff / beta / d_cutoff (One Euro, Hz and mm/s),
    neutral_frames N (the neutral is the median head shape of the first N tracked frames;
    0 = only set_neutral), min_presence (face-presence threshold), depth_radius (pixels of the
    depth window around each landmark), pose_weights ((468,) weights of the head-pose fit;
    default `pose_weights()`: stable upper-face landmarks plus MediaPipe's Procrustes weights).

    Depth-lifted landmarks on surfaces seen at a slant (the jaw, temples, cheekbones and brow
    ends near the silhouette) are ill-conditioned along their viewing ray: a landmark error of
    e pixels in the image slides the lifted point along the surface, by e * depth / f * tan(theta)
    along the ray (theta: the angle between the face's normal and the ray, from the neutral or
    canonical mesh at the current pose). So, for frames lifted from a depth image (a landmark in a
    depth hole gets a depth predicted from the model, no better along the ray):
      view_weights (bool, default True): each landmark's head-pose weight is multiplied by
        cos^2(theta), the share of its error that is not that slide;
      motion_sigma_mm (default 3.0; None = off): the along-ray part of each displacement from the
        neutral is shrunk to its MAP estimate under a zero-mean prior of this spread (mm), with
        landmark_sigma_px (default 1.5) the landmark error in the image (geometry.shrink_along_rays).
        A landmark facing the camera keeps its motion; one on the silhouette keeps its motion in
        the image plane only.

    Colour only (no depth; the frame's intrinsics or a guess from the image size), color_depth:
    'pose+z' (default) the model's z mapped to mm by a weighted PnP pose of the neutral (or
    canonical) face (geometry.lift_by_pose), the pose fitted to those points, each landmark's
    depth the reference's at that pose; 'pose' PnP alone; 'model-z'; 'spread' (the old guess).
    mm are then the canonical face's (its size is unknown; a retarget's scale fit absorbs it).
    Several faces and cuts (o3dface.tracking.faces): face ('largest' or N >= 1, from the left)
    or select_face chooses the performer, kept by its Identity (a frame without it is not
    tracked, never another person); tile_px (256; 0 = off): the small-face detection pass;
    cut_threshold (0.3; None = off): the colour change that is a shot cut; shot_neutral.
    """

    def __init__(self, filter=True, min_cutoff=1.0, beta=0.5, d_cutoff=1.0, neutral_frames=10,
                 min_presence=0.5, min_detection=0.5, depth_radius=2, pose_weights=None,
                 view_weights=True, motion_sigma_mm=3.0, landmark_sigma_px=1.5, face=None,
                 tile_px=faces.TILE_PX, cut_threshold=0.3, color_depth="pose+z",
                 shot_neutral="keep"):
        if int(neutral_frames) < 0:
            raise ValueError("neutral_frames must be >= 0")
        self.filter_on = bool(filter)
        self.filter = OneEuroFilter(min_cutoff, beta, d_cutoff)
        self.neutral_frames = int(neutral_frames)
        self.min_presence, self.min_detection = float(min_presence), float(min_detection)
        if int(depth_radius) < 0:
            raise ValueError("depth_radius must be >= 0 (pixels around each landmark)")
        self.depth_radius = int(depth_radius)
        w = default_pose_weights() if pose_weights is None else np.asarray(pose_weights, np.float64)
        if w.shape != (NUM_LANDMARKS,) or np.any(w < 0) or w.sum() <= 0:
            raise ValueError("pose_weights must be (468,) non-negative with a positive sum")
        self.pose_weights = w
        if motion_sigma_mm is not None and not float(motion_sigma_mm) > 0:
            raise ValueError("motion_sigma_mm must be > 0 (or None: no shrinking along the rays)")
        if not float(landmark_sigma_px) >= 0:
            raise ValueError("landmark_sigma_px must be >= 0")
        self.view_weights = bool(view_weights)
        self.motion_sigma = None if motion_sigma_mm is None else float(motion_sigma_mm)
        self.landmark_sigma_px = float(landmark_sigma_px)
        if color_depth not in ("pose", "model-z", "spread", "pose+z"):
            raise ValueError(f"color_depth must be 'pose+z', 'pose', 'model-z' or 'spread', not {color_depth!r}")
        self.color_depth = color_depth
        if shot_neutral not in ("keep", "refit"):
            raise ValueError(f"shot_neutral must be 'keep' or 'refit', not {shot_neutral!r}")
        self.shot_neutral = shot_neutral
        self.tile_px = int(tile_px or 0)
        self.cut_threshold = None if cut_threshold is None else float(cut_threshold)
        self._detector = self._landmarker = None
        self.performer = None
        self.select_face(face)
        self.reset()

    # -- models ---------------------------------------------------------------------------
    def _models(self):
        if self._detector is None:
            from o3dface.tracking.models import FaceDetector, FaceLandmarker

            self._detector = FaceDetector(self.min_detection)
            self._landmarker = FaceLandmarker(self.min_presence)
        return self._detector, self._landmarker

    def reset(self, keep_neutral=False):
        """Forget the ROI, the filter and (unless keep_neutral) the neutral."""
        self._prev_px = None
        self._prev_sig = None
        self._pnp = None
        self.shot = 0
        self._shot_calib = None
        self.shot_offset = None
        self.filter.reset()
        if not keep_neutral:
            self.neutral = None
            self._neutral_normals = None
            self._scale = None
            self._calib = []
            self.performer = copy.deepcopy(self._choice[1]) if self._choice[0] == "identity" else None

    def detect(self, rgb):
        """(468, 3) float64 landmarks of the most confident face in `rgb` ((H, W, 3) uint8 RGB):
        x, y in pixels, z relative (pixel scale, smaller = nearer); None when there is no face.
        Stateless: runs the detector, then the landmark model twice (the second time on the
        ROI from the first landmarks, as tracking would)."""
        rgb = _check_rgb(rgb)
        det, lmk = self._models()
        found = det(rgb)
        if not found:
            return None
        presence, lm = lmk(rgb, det.roi(found[0]))
        if presence < self.min_presence:
            return None
        presence, lm2 = lmk(rgb, lmk.roi(lm))
        return lm2 if presence >= self.min_presence else lm

    def select_face(self, face=None, point=None, identity=None, keep_neutral=False):
        """Choose the performer among the faces in view (the app's click, `--face N`).

        face : None / 'largest' (the default: the largest face found), or N >= 1: the N-th face
            from the left.  point : (x, y) image pixels, e.g. a click: the face under it, else
            the nearest.  identity : a faces.Identity (`people.choose`, `people.find_performer`):
            only a face that matches it, from the first frame on (and after every cut).
        Takes effect at the next frame (which detects again); the old performer and, unless
        keep_neutral, its neutral are forgotten (the neutral is the performer's own face).
        """
        self._choice = faces.parse_choice(face, point, identity)
        self.performer = copy.deepcopy(identity)
        self._prev_px = None
        if hasattr(self, "neutral") and not keep_neutral:
            self.reset()

    def _candidates(self, rgb, tiles, full=True):
        """(presence, landmarks) of each face found (faces.candidates)."""
        det, lmk = self._models()
        return faces.candidates(det, lmk, rgb, self.tile_px if tiles else 0, self.min_presence, full)

    def _landmarks(self, rgb, ms, res=None):
        """Track from the previous ROI; detect when there is none, the face was lost or it
        jumped; among several faces keep the performer (`select_face`, faces.Identity)."""
        det, lmk = self._models()
        res = res if res is not None else TrackResult(ok=False)
        if self._prev_px is not None:
            t = time.perf_counter()
            presence, lm = lmk(rgb, lmk.roi(self._prev_px))
            ms["landmarks"] = (time.perf_counter() - t) * 1e3
            if presence >= self.min_presence and faces.continues(self._prev_px, lm):
                if self.performer is not None:
                    self.performer.update(rgb, lm, res.index)
                return presence, lm, False
            if presence >= self.min_presence:
                res.flags.append("jump")
        t = time.perf_counter()
        known = self.performer is not None
        # a known performer or 'the largest' can be found in one full-frame pass; the tiles
        # (small faces) only when that fails, or to see every face for 'N-th' / a click
        cands = self._candidates(rgb, tiles=self._choice[0] in ("index", "point") and not known)
        recent = known and "cut" not in res.flags and res.index - self.performer.seen <= 5
        pick = faces.choose_face(rgb, [lm for _, lm in cands], self._choice, self.performer, recent)
        if (pick is None or (not known and self._choice[0] == "largest")) and self.tile_px:
            more = self._candidates(rgb, tiles=True, full=False)
            cands += [c for c in more if not any(faces.same_place(c[1], o) for _, o in cands)]
            pick = faces.choose_face(rgb, [lm for _, lm in cands], self._choice, self.performer, recent)
        ms["detect"] = (time.perf_counter() - t) * 1e3
        others = len(cands) - (pick is not None)
        if others:
            res.flags.append(f"others {others}")
        if pick is None:
            if cands and self._choice[0] == "index" and not known:
                res.reason = f"face {self._choice[1]} asked for; {len(cands)} found"
            elif cands:
                res.reason = f"performer not in view ({len(cands)} other face{'s' * (len(cands) > 1)})"
            return 0.0, None, True
        presence, lm = cands[pick]
        if self.performer is None:
            self.performer = faces.Identity.of(rgb, lm, res.index)
        else:
            if res.index - self.performer.seen > 1 or "cut" in res.flags:
                res.flags.append("found")
            self.performer.update(rgb, lm, res.index)
        return presence, lm, True

    def _cut(self, rgb):
        """Whether `rgb` starts a new shot (its colours differ from the last frame's); then
        the ROI and filter are dropped and the shot count goes up."""
        if self.cut_threshold is None:
            return False
        sig = faces.frame_signature(rgb)
        cut = self._prev_sig is not None and faces.cut_distance(sig, self._prev_sig) > self.cut_threshold
        self._prev_sig = sig
        if cut:
            self._prev_px = self._pnp = None
            self.filter.reset()
            self.shot += 1
            self._calib = []   # a neutral is made of one shot's frames
            if self.neutral is not None and self.shot_neutral != "keep":
                self._shot_calib = []
        return cut

    # -- per frame ------------------------------------------------------------------------
    def process(self, frame):
        """TrackResult for one capture Frame (colour [+ depth, intrinsics], or landmarks)."""
        t0 = time.perf_counter()
        ms = {}
        res = TrackResult(ok=False, index=int(getattr(frame, "index", 0)),
                          timestamp=float(getattr(frame, "timestamp", 0.0)), ms=ms)
        if getattr(frame, "landmarks", None) is not None and getattr(frame, "color", None) is None:
            P = np.asarray(frame.landmarks, np.float64)
            if P.shape != (NUM_LANDMARKS, 3):
                res.reason = f"landmark stream has {len(P)} points; this tracker needs 468"
                return res
            if not np.all(np.isfinite(P)):
                res.reason = "non-finite landmarks"
                return res
            res.points, res.depth_source = P.copy(), "landmarks"
            K = None
        else:
            try:
                rgb = _check_rgb(frame.color)
            except (ValueError, AttributeError):
                res.reason = "bad frame"
                return res
            t = time.perf_counter()
            if self._cut(rgb):
                res.flags.append("cut")
            ms["cut"] = (time.perf_counter() - t) * 1e3
            res.shot = self.shot
            res.presence, lm, res.detected = self._landmarks(rgb, ms, res)
            if lm is None:
                self._prev_px = self._pnp = None
                res.reason = res.reason or "no face"
                ms["total"] = (time.perf_counter() - t0) * 1e3
                return res
            self._prev_px = lm
            res.landmarks_px = lm
            res.face_px = faces.face_px(lm)
            if res.face_px < 64:
                res.flags.append("small face")
            t = time.perf_counter()
            H, W = rgb.shape[:2]
            K = frame.intrinsics if frame.intrinsics is not None else geometry.default_intrinsics(W, H)
            lifted = None
            depth = getattr(frame, "depth", None)
            if depth is not None and depth.shape == (H, W):
                lifted = geometry.lift_landmarks(lm, depth, K, self.depth_radius)
            if lifted is not None:
                res.points, res.measured = lifted
                res.depth_source = "depth"
            else:
                ref = self.neutral if self.neutral is not None else _canonical()[0] * (self._scale or 1.0)
                if self.color_depth == "spread":
                    res.points = geometry.lift_without_depth(lm, K, ref)
                else:
                    res.points, R, tt = geometry.lift_by_pose(lm, K, ref, self.pose_weights, self._pnp,
                                                              model_z=self.color_depth in ("model-z", "pose+z"))
                    self._pnp = (R, tt)
                res.measured = np.zeros(NUM_LANDMARKS, bool)
                res.depth_source = "model"
            ms["lift"] = (time.perf_counter() - t) * 1e3
        t = time.perf_counter()
        from_depth = res.depth_source == "depth"
        res.pose, head, res.view_cos = self._pose(res.points, from_depth)
        if from_depth and self.neutral is not None and self.motion_sigma is not None:
            head = self._shrink(res.points, head, res.pose[:3, :3], res.view_cos, K)
        if res.depth_source == "model" and self.color_depth == "pose+z":
            # the pose from the model-z points; each landmark's depth from the reference at that pose
            R, tt = res.pose[:3, :3], res.pose[:3, 3]
            ref = self.neutral if self.neutral is not None else _canonical()[0] * (self._scale or 1.0)
            res.points = geometry._backproject(res.landmarks_px, ref @ R[2] + tt[2], K)
            head = (res.points - tt) @ R
        ms["pose"] = (time.perf_counter() - t) * 1e3
        t = time.perf_counter()
        res.head = self.filter(head, res.timestamp) if self.filter_on else head
        R, tr = res.pose[:3, :3], res.pose[:3, 3]
        res.points = res.head @ R.T + tr if self.filter_on else res.points
        ms["filter"] = (time.perf_counter() - t) * 1e3
        if self._shot_fit(res):
            ms["total"] = (time.perf_counter() - t0) * 1e3
            return res
        if self.shot_offset is not None:
            res.head = res.head - self.shot_offset
        if self.neutral is None and self.neutral_frames > 0:
            self._calib.append(res.head)
            if len(self._calib) >= self.neutral_frames:
                self.set_neutral(np.median(np.stack(self._calib), axis=0))
        if self.neutral is not None:
            res.displacement = res.head - self.neutral
        res.ok = True
        ms["total"] = (time.perf_counter() - t0) * 1e3
        return res

    def _shot_fit(self, res):
        """Colour only, after a cut, with shot_neutral='refit': the new shot's first
        neutral_frames frames make its own neutral (they wait: not ok, with a reason); later
        head points move by (that neutral - the first one), the shape change of a new framing
        (0.5-3 mm, `scripts/make_test_videos.py --measure`). Right only if the shot starts
        neutral (else worse than 'keep'). Returns whether this frame waits."""
        if self._shot_calib is None or res.depth_source != "model":
            self._shot_calib = None
            return False
        self._shot_calib.append(res.head)
        n = max(self.neutral_frames, 1)
        res.flags.append("shot neutral")
        if len(self._shot_calib) < n:
            res.reason = f"new shot: fitting its neutral ({len(self._shot_calib)}/{n})"
            return True
        self.shot_offset = np.median(np.stack(self._shot_calib), axis=0) - self.neutral
        self._shot_calib = None
        return False

    def _pose(self, P, from_depth=False):
        """(camera_from_head (4, 4), head points (468, 3), view cosines (468,) or None) for
        camera-space points P (468, 3) mm. from_depth: P was lifted from a depth image, so each
        landmark's pose weight is scaled by cos^2 of its view angle (view_weights)."""
        w = self.pose_weights
        if self.neutral is not None:
            ref, N = self.neutral, self._neutral_normals
        else:
            C = _canonical()[0]
            if self._scale is None:  # the performer's size, from the first frame
                self._scale = geometry.similarity_fit(C, P, w)[0]
            ref, N = C * self._scale, _canonical_normals()
        R, t = geometry.rigid_fit(ref, P, w)
        cos = None
        for _ in range(3):  # reweight landmarks that moved (expression) out of the pose fit
            base = w
            if from_depth:
                cos = geometry.view_cosines(N @ R.T, P)
                if self.view_weights:
                    base = w * cos ** 2
            r = np.linalg.norm(ref @ R.T + t - P, axis=1)
            R, t = geometry.rigid_fit(ref, P, base / (1.0 + (r / 3.0) ** 2))
        if from_depth:
            cos = geometry.view_cosines(N @ R.T, P)      # at the final pose
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, t
        return T, (P - t) @ R, cos

    def _shrink(self, P, head, R, cos, K):
        """Head points (468, 3) with each landmark's along-ray displacement from the neutral
        shrunk by its view angle (geometry.shrink_along_rays). P : (468, 3) camera-space points
        lifted from depth (measured or, in a hole, predicted: no better along the ray)."""
        rays = (P / np.linalg.norm(P, axis=1, keepdims=True)) @ R       # head frame
        sigma_plane = self.landmark_sigma_px * P[:, 2] / K[0, 0]
        D = head - self.neutral
        return self.neutral + geometry.shrink_along_rays(D, rays, cos, sigma_plane, self.motion_sigma)

    def set_neutral(self, head_points):
        """Use `head_points` ((468, 3) mm, head space, e.g. a chosen frame's TrackResult.head)
        as the neutral face: displacements are measured from it and the pose is fitted to it."""
        N = np.asarray(head_points, np.float64)
        if N.shape != (NUM_LANDMARKS, 3) or not np.all(np.isfinite(N)):
            raise ValueError("neutral must be a finite (468, 3) array")
        self.neutral = N.copy()
        self._neutral_normals = geometry.vertex_normals(self.neutral, _canonical()[1])
        self._calib = []

    # -- checkpoints (--resume) -------------------------------------------------------------
    _NOT_STATE = ("_detector", "_landmarker")    # the DNN models: stateless, loaded again on use

    def checkpoint(self):
        """Everything this tracker remembers (face ROI, filter, neutral, calibration frames,
        scale, options) as a dict of copies, without the DNN models. `restore` it into a
        FaceTracker to continue exactly where this one stopped (the next `process` gives
        bit-identical results). Generic over the tracker's attributes and those of the objects
        it holds (o3dface.tracking.checkpoint), so state added later is included."""
        from o3dface.tracking.checkpoint import snapshot

        return snapshot(self, skip=self._NOT_STATE)

    def restore(self, state):
        """Continue from a `checkpoint()` dict (models are kept). CheckpointError (a
        ValueError) when it is not one."""
        from o3dface.tracking.checkpoint import restore_into

        restore_into(self, state, skip=self._NOT_STATE)
        return self
