"""Face tracking: frame -> 468 landmarks -> 3D (depth) -> head space -> filtered source mesh.

    from o3dface.tracking import FaceTracker, canonical_mesh
    V, F = canonical_mesh()        # (468, 3) float64 mm, (898, 3) int64: the source topology
    tr = FaceTracker(filter=True, neutral_frames=10)
    lm = tr.detect(rgb)            # (468, 3) pixels (z relative) or None
    r = tr.process(frame)          # TrackResult: ok, reason, landmarks_px, points, pose, head,
                                   # displacement (head - neutral), view_cos, face_px, shot, flags, ms
    tr.select_face(point=(x, y))   # several faces: the one under a click (or face=N, 'largest',
                                   # identity=people.find_performer(tr, frames))

With depth, a landmark on a surface seen at a slant (jaw, temples, brow ends) is unreliable
along its viewing ray: it weighs cos^2(view angle) in the head-pose fit and its along-ray
displacement is shrunk to its MAP estimate (FaceTracker's view_weights / motion_sigma_mm).

Video (o3dface.tracking.faces): small faces are found by a second detection pass over tiles,
the performer is kept among several faces by its identity (landmark shape and skin colour), and
a shot cut (the frame's colours jump) makes the tracker look for the same performer again.
Colour only, the head pose is a weighted PnP fit of the neutral (or canonical) face with the
frame's intrinsics or a guess from the image size (geometry.lift_by_pose).

MediaPipe's BlazeFace detector and face-mesh model run through OpenCV's DNN module (imported
on first use, so `import o3dface.tracking` stays light).
"""

from o3dface.tracking.tracker import (NUM_LANDMARKS, STABLE_LANDMARKS, FaceTracker, TrackResult, canonical_mesh,
                                     pose_weights, procrustes_weights)

__all__ = ["FaceTracker", "TrackResult", "canonical_mesh", "procrustes_weights", "pose_weights",
           "STABLE_LANDMARKS", "NUM_LANDMARKS"]
