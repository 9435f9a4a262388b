"""Several faces, small faces and shot cuts, on the test clips of scripts/make_test_videos.py
(the short sample recording composited; the other person is scikit-image's astronaut)."""

import numpy as np
import pytest

from o3dface.tracking import FaceTracker, canonical_mesh, faces
from o3dface.tracking.models import FaceDetector


def test_tiles_cover_the_image_with_overlap():
    tiles = faces.tile_origins(640, 360, 256, 0.4)
    xs, ys = sorted({x for x, _ in tiles}), sorted({y for _, y in tiles})
    assert xs[0] == 0 and xs[-1] == 640 - 256 and ys == [0, 360 - 256]
    assert max(np.diff(xs)) <= 256 * 0.6 + 1 and len(tiles) == len(xs) * len(ys)
    assert faces.tile_origins(200, 100, 256) == [(0, 0)]  # smaller than a tile: one


def test_a_small_face_needs_the_tiles(clips, videos):
    frames, truth = clips["small"]
    det = FaceDetector(0.5)
    found_full = found_tiles = 0
    for img, t in zip(frames[::5], truth[::5]):
        want = np.array(videos.layer_centre(t["layers"][0]))
        hit = lambda dets: any(np.hypot(*((d[1][:2] + d[1][2:]) / 2 - want)) < 20 for d in dets)  # noqa: E731
        found_full += hit(det(img))
        found_tiles += hit(faces.find_faces(det, img))
    assert found_full == 0 and found_tiles == len(frames[::5])


def test_face_px_is_the_landmark_box_side():
    P = np.zeros((468, 3))
    P[:, :2] = np.random.default_rng(0).uniform([100, 50], [140, 110], (468, 2))
    P[0, :2], P[1, :2] = [100, 50], [140, 110]
    assert faces.face_px(P) == pytest.approx(60.0)


def test_shape_distance_ignores_pose_and_scale_not_shape():
    V, _ = canonical_mesh()
    c, s = np.cos(0.4), np.sin(0.4)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    assert faces.shape_distance(2.5 * V @ R.T + [30, 5, 1], V) < 1e-9
    W = V.copy()
    W[:, 0] *= 1.15  # a wider face
    assert faces.shape_distance(W, V) > 0.03


def _landmarks(tracker, img):
    return [lm for _, lm in tracker._candidates(img, tiles=True)]


def test_identity_tells_the_performer_from_another_person(clips, videos):
    frames, truth = clips["cut"]
    tr = FaceTracker()
    ref = _landmarks(tr, frames[0])
    assert len(ref) == 1
    me = faces.Identity.of(frames[0], ref[0])
    later = [(i, lm) for i in (20, 30, 35) for lm in _landmarks(tr, frames[i])]  # the other person, then me small
    assert [truth[i]["layers"][0]["who"] for i, _ in later] == ["other", "performer", "performer"]
    d = [me.distance(lm, faces.appearance(frames[i], lm)) for i, lm in later]
    assert d[0] > 1.5 * faces.Identity.MATCH and max(d[1:]) < faces.Identity.MATCH


def test_cut_distance_is_small_within_a_shot_and_large_across_a_cut(clips):
    frames, truth = clips["cut"]
    sig = [faces.frame_signature(f) for f in frames]
    d = np.array([faces.cut_distance(a, b) for a, b in zip(sig, sig[1:])])
    cuts = np.nonzero([truth[i + 1]["shot"] != truth[i]["shot"] for i in range(len(d))])[0]
    assert len(cuts) == 2 and d[cuts].min() > 0.5
    assert np.delete(d, cuts).max() < 0.15
    assert faces.cut_distance(sig[0], sig[0]) == pytest.approx(0.0, abs=1e-3)


def test_a_face_where_the_performer_just_was_may_look_less_like_it(clips):
    frames, _ = clips["cut"]
    tr = FaceTracker()
    (lm,) = _landmarks(tr, frames[0])
    me = faces.Identity.of(frames[0], lm)
    other = faces.Identity.of(frames[20], _landmarks(tr, frames[20])[0])   # the astronaut's look
    me.colour = other.colour                    # ... the same place and size, but another colour
    d = me.distance(lm, faces.appearance(frames[0], lm))
    assert faces.Identity.MATCH < d < 2 * faces.Identity.MATCH
    assert faces.choose_face(frames[0], [lm], ("largest",), me) is None
    assert faces.choose_face(frames[0], [lm], ("largest",), me, recent=True) == 0
    me.centre = me.centre + me.size                                         # but not elsewhere
    assert faces.choose_face(frames[0], [lm], ("largest",), me, recent=True) is None
