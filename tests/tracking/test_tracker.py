import numpy as np
import pytest

from o3dface.capture import Frame, open_source
from o3dface.controls import preset, region_labels, source_vertices
from o3dface.sample.recording import load_recording, true_control_displacements
from o3dface.tracking import FaceTracker, canonical_mesh, pose_weights, procrustes_weights


def test_canonical_mesh_is_the_468_vertex_source_topology():
    V, F = canonical_mesh()
    assert V.shape == (468, 3) and V.dtype == np.float64 and F.shape == (898, 3) and F.dtype == np.int64
    assert F.min() == 0 and F.max() == 467
    assert 140 < np.ptp(V[:, 0]) < 170 and 160 < np.ptp(V[:, 1]) < 190  # mm, an adult face
    assert int(np.argmax(V[:, 2])) == 4                               # the nose tip is nearest the viewer
    V[0] = 0
    assert canonical_mesh()[0][0, 1] != 0                             # callers get copies


def test_the_38_control_vertices_sit_where_their_names_say_on_the_canonical_mesh():
    V, _ = canonical_mesh()
    pts = {p.name: V[p.source_vertex] for p in preset()}
    for name, x in pts.items():  # +x is the face's own left
        if name.endswith("_l"):
            mate = pts[name[:-2] + "_r"]
            assert x[0] > 5 and mate[0] < -5, name
            np.testing.assert_allclose(x * [-1, 1, 1], mate, atol=1.0, err_msg=name)  # mirror pairs
    mid = [n for n in pts if not n.endswith(("_l", "_r"))]
    assert all(abs(pts[n][0]) < 1e-6 for n in mid)
    y = np.array([V[v, 1] for v in source_vertices()])
    reg = region_labels()
    assert y[reg == 0].min() > y[reg == 1].max() - 5 and y[reg == 1].min() > y[reg == 2].max() - 5
    order = ["brow_top_l", "upper_eyelid_l", "lower_eyelid_l", "cheekbone_l", "nostril_l",
             "mouth_corner_l", "chin_l"]
    assert all(pts[a][1] > pts[b][1] for a, b in zip(order, order[1:])), "top-to-bottom order"
    assert pts["outer_upper_lip"][1] > pts["inner_upper_lip"][1] >= pts["inner_lower_lip"][1] > pts["outer_lower_lip"][1]
    assert pts["nose_tip"][2] > pts["nose_bridge"][2] and pts["chin_boss"][1] > pts["chin_bottom"][1]
    assert pts["eye_outer_l"][0] > pts["eye_inner_l"][0] and pts["brow_outer_l"][0] > pts["brow_inner_l"][0]


def test_pose_weights():
    w, mp = pose_weights(), procrustes_weights()
    assert w.shape == (468,) and abs(w.sum() - 1) < 1e-12 and np.all(w >= 0)
    assert (mp > 0).sum() == 33 and w[[136, 365, 205, 425]].max() == 0 and mp[136] > 0


@pytest.fixture(scope="module")
def tracked(short_recording):
    rec = load_recording(short_recording)
    tr = FaceTracker(neutral_frames=10)
    results = [tr.process(f) for f in open_source(short_recording)]
    return rec, tr, results


def test_tracks_every_frame_with_neutral_after_n_frames(tracked):
    rec, tr, res = tracked
    assert len(res) == len(rec) and all(r.ok and r.reason is None for r in res)
    assert all(r.displacement is None for r in res[:9]) and all(r.displacement is not None for r in res[9:])
    assert tr.neutral.shape == (468, 3)
    r = res[-1]
    assert r.landmarks_px.shape == r.points.shape == r.head.shape == r.displacement.shape == (468, 3)
    assert r.pose.shape == (4, 4) and r.depth_source == "depth" and r.measured.mean() > 0.9
    np.testing.assert_allclose(r.points, r.head @ r.pose[:3, :3].T + r.pose[:3, 3], atol=1e-9)
    assert {"landmarks", "lift", "pose", "filter", "total"} <= set(r.ms)
    assert res[0].detected and not res[5].detected  # detect once, then track the ROI


def test_lifted_points_lie_on_the_rendered_surface(tracked, short_recording):
    rec, _, res = tracked
    f = next(iter(open_source(short_recording)))
    P = FaceTracker(filter=False).process(f).points
    K = rec.intrinsics
    u = np.round(P[:, 0] / P[:, 2] * K[0, 0] + K[0, 2]).astype(int)
    v = np.round(P[:, 1] / P[:, 2] * K[1, 1] + K[1, 2]).astype(int)
    d = f.depth[v, u]
    ok = d > 0
    assert np.median(np.abs(P[ok, 2] - d[ok])) < 1.0  # mm


def test_head_space_motion_follows_the_truth(tracked):
    """The short recording's expression is disgust (the first of the six): the upper lip, mouth
    corners and nostrils rise, the brows come down."""
    rec, _, res = tracked
    ctrl = source_vertices()
    anchors = np.median(np.stack([r.points[ctrl] for r in res[:10]]), axis=0)
    true = true_control_displacements(rec, anchors)
    still = np.stack([r.displacement[ctrl] for r in res[10:20]])
    assert np.median(np.linalg.norm(still, axis=2)) < 0.5          # still neutral: ~no motion
    held = [t for t in range(len(rec)) if rec.amount[t] == 1.0]
    assert set(rec.expression[held]) == {"disgust"}
    # the tracker's head frame -> the performer's model frame (fixed, from the still frames)
    M = sum(rec.pose[t, :3, :3].T @ res[t].pose[:3, :3] for t in range(10, 20))
    U, _, Vt = np.linalg.svd(M)
    D = np.stack([res[t].displacement[ctrl] for t in held]) @ (U @ Vt).T
    names = [p.name for p in preset()]
    for name in ("mouth_corner_l", "mouth_corner_r", "brow_inner_l", "brow_inner_r"):
        i = names.index(name)
        got, want = np.median(D[:, i], 0), np.median(true[held, i], 0)
        assert abs(want[1]) > 3.5, (name, want)                       # a real motion ...
        assert abs(got[1] - want[1]) < 1.5, (name, got, want)         # ... followed, vertically
    err = np.linalg.norm(D - true[held], axis=2)
    mag = np.linalg.norm(true[held], axis=2)
    assert np.median(mag) > 3.0 and np.median(err) < 0.9 * np.median(mag) + 0.5
    cos = (D * true[held]).sum(2) / np.maximum(np.linalg.norm(D, axis=2) * mag, 1e-9)
    assert np.median(cos[mag > 3]) > 0.8                               # same directions


@pytest.fixture(scope="module")
def unfiltered(short_recording):
    """The short recording tracked without the filter, with and without the along-ray shrink."""
    out = {}
    for key, sigma in (("shrink", 3.0), ("plain", None)):
        tr = FaceTracker(filter=False, neutral_frames=10, motion_sigma_mm=sigma)
        out[key] = [tr.process(f) for f in open_source(short_recording)]
    return out


def test_view_cosines_are_low_on_the_silhouette_and_high_facing_the_camera(tracked):
    _, _, res = tracked
    names = [p.name for p in preset()]
    cos = np.median(np.stack([r.view_cos for r in res]), axis=0)
    assert cos.shape == (468,) and np.all((cos > 0) & (cos <= 1))
    ctrl = dict(zip(names, source_vertices()))
    assert cos[ctrl["jaw_l"]] < 0.35 and cos[ctrl["jaw_r"]] < 0.35           # the jaw corners: the silhouette
    assert cos[ctrl["nose_tip"]] > 0.9 and cos[ctrl["upper_eyelid_l"]] > 0.85
    assert cos[[234, 454]].max() < 0.3                                      # the face's sides


def test_slanted_landmarks_move_less_along_their_rays_and_the_same_across(unfiltered):
    """The shrink changes a displacement along the landmark's viewing ray only: by nearly
    nothing where the face looks at the camera, most of it on the silhouette."""
    on, off = unfiltered["shrink"], unfiltered["plain"]
    np.testing.assert_allclose(on[9].displacement, off[9].displacement, atol=1e-12)  # same neutral
    names = [p.name for p in preset()]
    ctrl = dict(zip(names, source_vertices()))
    kept = {n: [] for n in ("jaw_r", "jaw_l", "nose_tip", "outer_upper_lip")}
    for r, q in zip(on[10:], off[10:]):
        np.testing.assert_allclose(r.pose, q.pose, atol=1e-12)              # the shrink comes after the pose
        rays = (r.points / np.linalg.norm(r.points, axis=1, keepdims=True)) @ r.pose[:3, :3]
        a, b = (r.displacement * rays).sum(1), (q.displacement * rays).sum(1)
        np.testing.assert_allclose(r.displacement - a[:, None] * rays, q.displacement - b[:, None] * rays, atol=1e-9)
        assert np.all(np.abs(a) <= np.abs(b) + 1e-12)
        for n in kept:
            if abs(b[ctrl[n]]) > 0.3:
                kept[n].append(a[ctrl[n]] / b[ctrl[n]])
    assert np.median(kept["jaw_r"] + kept["jaw_l"]) < 0.5
    assert np.median(kept["nose_tip"]) > 0.95 and np.median(kept["outer_upper_lip"]) > 0.95


def test_bad_and_faceless_frames_give_reasons_not_errors():
    tr = FaceTracker()
    assert tr.process(Frame(color=np.zeros((480, 640), np.uint8))).reason == "bad frame"
    assert tr.process(Frame(color=None)).reason == "bad frame"
    r = tr.process(Frame(color=np.full((480, 640, 3), 90, np.uint8), index=3))
    assert not r.ok and r.reason == "no face" and r.index == 3
    r = tr.process(Frame(landmarks=np.zeros((121, 3))))
    assert r.reason == "landmark stream has 121 points; this tracker needs 468"
    P = canonical_mesh()[0] * [1, -1, -1] + [0, 0, 600]
    P[7] = np.nan
    r = tr.process(Frame(landmarks=P))
    assert not r.ok and r.reason == "non-finite landmarks"


def test_468_point_landmark_streams_skip_the_models():
    V, _ = canonical_mesh()
    cam = V * [1, -1, -1] + [0, 0, 600]  # the canonical face, facing the camera
    tr = FaceTracker(neutral_frames=2, filter=False)
    res = [tr.process(Frame(landmarks=cam + [0, 0, 5 * i], timestamp=i / 30, index=i)) for i in range(4)]
    assert all(r.ok and r.depth_source == "landmarks" for r in res)
    np.testing.assert_allclose(res[3].displacement, 0, atol=1e-6)    # pure head motion: no expression
    np.testing.assert_allclose(res[3].pose[:3, 3] - res[1].pose[:3, 3], [0, 0, 10], atol=1e-6)


def test_colour_only_frames_are_lifted_from_the_model_and_flagged(short_recording):
    f = next(iter(open_source(short_recording)))
    r = FaceTracker().process(Frame(color=f.color, intrinsics=f.intrinsics))
    assert r.ok and r.depth_source == "model" and not r.measured.any() and r.view_cos is None
    assert 400 < np.median(r.points[:, 2]) < 650  # from the canonical face's size


def test_set_neutral_checks_its_input():
    tr = FaceTracker()
    with pytest.raises(ValueError, match=r"neutral must be a finite \(468, 3\) array"):
        tr.set_neutral(np.zeros((10, 3)))
    with pytest.raises(ValueError, match="neutral_frames must be >= 0"):
        FaceTracker(neutral_frames=-1)
    with pytest.raises(ValueError, match=r"pose_weights must be \(468,\) non-negative with a positive sum"):
        FaceTracker(pose_weights=np.zeros(468))
    with pytest.raises(ValueError, match=r"motion_sigma_mm must be > 0 \(or None: no shrinking along the rays\)"):
        FaceTracker(motion_sigma_mm=0)
    with pytest.raises(ValueError, match="landmark_sigma_px must be >= 0"):
        FaceTracker(landmark_sigma_px=-1)
    with pytest.raises(ValueError, match="color_depth must be 'pose\\+z', 'pose', 'model-z' or 'spread', not 'z'"):
        FaceTracker(color_depth="z")
    with pytest.raises(ValueError, match=r"depth_radius must be >= 0 \(pixels around each landmark\)"):
        FaceTracker(depth_radius=-1)  # an empty window: every frame would silently lose its depth


# -- video: small and several faces, cuts (the clips of scripts/make_test_videos.py) -------------

def _track_clip(clip, videos, **options):
    """Track a test clip colour-only: (tracker, results, who each tracked face is: 'layer i' or None)."""
    frames, truth = clip
    tr = FaceTracker(neutral_frames=10, **options)
    res = [tr.process(Frame(color=f, index=i, timestamp=i / 30)) for i, f in enumerate(frames)]
    who = [videos.who_is_at(t, r.landmarks_px[:, :2].mean(0)) if r.ok else None for r, t in zip(res, truth)]
    return tr, res, who


def test_a_small_face_is_tracked_in_every_frame_with_its_size(clips, videos, short_recording):
    from o3dface.tracking.faces import face_px

    tr, res, who = _track_clip(clips["small"], videos)
    assert all(r.ok for r in res) and all(w == 0 for w in who) and tr.neutral is not None
    full_size = face_px(FaceTracker().detect(videos.sample_colour_frames(short_recording, 1)[0]))
    want = full_size * clips["small"][1][0]["layers"][0]["scale"]                # ~47 px
    size = np.array([r.face_px for r in res])
    assert 40 < want < 56 and np.all(np.abs(size - want) < 0.15 * want)
    assert all("small face" in r.flags for r in res)


def test_of_two_faces_the_largest_is_kept_or_the_one_asked_for(clips, videos):
    _, res, who = _track_clip(clips["two"], videos)
    assert all(r.ok for r in res) and set(who) == {0}              # the larger, left, every frame
    assert "others 1" in res[0].flags
    _, res2, who2 = _track_clip(clips["two"], videos, face=2)       # the second from the left
    assert all(r.ok for r in res2) and set(who2) == {1}
    assert np.median([r.face_px for r in res2]) < 0.7 * np.median([r.face_px for r in res])
    tr, res3, who3 = _track_clip(clips["two"], videos, face=3)
    assert not any(r.ok for r in res3) and res3[0].reason == "face 3 asked for; 2 found"


def test_select_face_by_a_point_and_its_errors(clips, videos):
    frames, truth = clips["two"]
    tr = FaceTracker()
    tr.select_face(point=videos.layer_centre(truth[0]["layers"][1]))
    r = tr.process(Frame(color=frames[0]))
    assert r.ok and videos.who_is_at(truth[0], r.landmarks_px[:, :2].mean(0)) == 1
    for bad in (0, -1, "biggest", 1.5, True):
        with pytest.raises(ValueError, match=r"face must be 'largest' or a number >= 1 "
                                             r"\(the N-th face from the left\)"):
            tr.select_face(bad)
    with pytest.raises(ValueError, match="identity must be a faces.Identity"):
        tr.select_face(identity="me")


def test_a_cut_to_another_person_is_not_followed_and_the_performer_is_found_after_the_next(clips, videos):
    frames, truth = clips["cut"]
    shots = [t["shot"] for t in truth]
    tr, res, who = _track_clip(clips["cut"], videos)
    assert [r.shot for r in res] == shots
    cuts = [i for i in range(1, len(shots)) if shots[i] != shots[i - 1]]
    assert [i for i, r in enumerate(res) if "cut" in r.flags] == cuts
    other = [r for r, s in zip(res, shots) if s == 1]
    assert all(not r.ok and r.reason == "performer not in view (1 other face)" for r in other)
    after = [(r, w) for r, s, w in zip(res, shots, who) if s == 2]
    assert all(r.ok and w == 0 for r, w in after) and "found" in after[0][0].flags
    neutral_frames = [r.head for r in res[:10]]
    np.testing.assert_allclose(tr.neutral, np.median(np.stack(neutral_frames), axis=0))  # the performer's, shot 1
    assert np.median([r.face_px for r, _ in after]) < 0.5 * np.median([r.face_px for r in res[:10]])


def test_the_neutral_is_the_performers_when_someone_else_comes_first(clips, videos):
    from o3dface.tracking.people import find_performer

    frames, truth = clips["other_first"]
    _, res, who = _track_clip(clips["other_first"], videos)              # 'the largest' of the first frame
    assert truth[0]["layers"][who[0]]["who"] == "other"          # the other person: one pass cannot know
    tr = FaceTracker(neutral_frames=10)
    tr.select_face(identity=find_performer(tr, frames, every=3))
    res = [tr.process(Frame(color=f, index=i, timestamp=i / 30)) for i, f in enumerate(frames)]
    joins = next(i for i, t in enumerate(truth) if len(t["layers"]) == 2)
    assert not any(r.ok for r in res[:joins]) and all(r.ok for r in res[joins:])
    assert all(truth[i]["layers"][videos.who_is_at(truth[i], r.landmarks_px[:, :2].mean(0))]["who"] == "performer"
               for i, r in enumerate(res) if r.ok)
    np.testing.assert_allclose(tr.neutral, np.median(np.stack([r.head for r in res[joins:joins + 10]]), axis=0))


def test_a_new_framing_after_a_cut_can_refit_the_neutral(videos, short_recording):
    """The sample's still neutral frames, then a cut to another framing (smaller, off centre):
    with the first shot's neutral the face seems to move (the shape a new framing gives with
    guessed intrinsics); shot_neutral='refit' fits the new shot's own neutral first."""
    from o3dface.controls import source_vertices

    src = videos.sample_colour_frames(short_recording, 18)
    clip = []
    for shot, (scale, cx, seed) in enumerate(((0.85, 320, 3), (0.6, 480, 4))):
        x, y = videos._place(scale, cx, 180)
        bg = videos.background(seed)
        clip += [videos.composite(bg, [dict(who="performer", frame=i, scale=scale, x=x, y=y)], src, None)
                 for i in range(len(src))]
    ctrl = source_vertices()
    moved = {}
    for mode in ("keep", "refit"):
        tr = FaceTracker(neutral_frames=8, shot_neutral=mode)
        res = [tr.process(Frame(color=f, index=i, timestamp=i / 30)) for i, f in enumerate(clip)]
        assert [r.shot for r in res] == [0] * 18 + [1] * 18 and "cut" in res[18].flags
        if mode == "refit":
            assert [r.reason for r in res[18:25]] == [f"new shot: fitting its neutral ({k}/8)" for k in range(1, 8)]
            assert res[25].ok and "shot neutral" in res[25].flags
        moved[mode] = np.median(np.linalg.norm(np.stack([r.displacement[ctrl] for r in res[28:]]), axis=2))
    assert moved["keep"] > 0.8 and moved["refit"] < 0.3
    with pytest.raises(ValueError, match="shot_neutral must be 'keep' or 'refit', not 'x'"):
        FaceTracker(shot_neutral="x")
