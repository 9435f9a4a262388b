import numpy as np

from o3dface.tracking import canonical as cn


def test_canonical_mesh_is_the_468_landmark_topology_in_mm():
    V, F = cn.canonical_mesh()
    assert V.shape == (cn.NUM_LANDMARKS, 3) and F.shape == (898, 3) and V.dtype == np.float64
    assert np.unique(F).tolist() == list(range(468))
    width = V[:, 0].max() - V[:, 0].min()
    assert 120 < width < 180                      # a face in mm (the OBJ is in cm)
    V[0] = 1e9                                    # a copy: the shared one is untouched
    assert cn.canonical_mesh()[0][0, 0] < 1e3


def test_every_landmark_list_names_canonical_vertices():
    for ids in (cn.STABLE_LANDMARKS, cn.MOUTH_MOVED_LANDMARKS, cn.SKIN_LANDMARKS, cn.INNER_LIP_UPPER,
                cn.INNER_LIP_LOWER, cn.EYE_CONTOURS, tuple(cn.IBUG_TO_MEDIAPIPE.values())):
        assert len(set(ids)) == len(ids) and 0 <= min(ids) and max(ids) < cn.NUM_LANDMARKS
    assert cn.INNER_LIP_UPPER[0] == cn.INNER_LIP_LOWER[0] == 78 and cn.INNER_LIP_UPPER[-1] == cn.INNER_LIP_LOWER[-1] == 308
    V, _ = cn.canonical_mesh()
    assert V[list(cn.INNER_LIP_UPPER[1:-1]), 1].mean() > V[list(cn.INNER_LIP_LOWER[1:-1]), 1].mean()   # upper is up


def test_mirror_index_swaps_left_and_right():
    m = cn.mirror_index()
    V, _ = cn.canonical_mesh()
    assert m[33] == 263 and m[263] == 33 and m[133] == 362 and m[4] == 4   # eye corners, nose tip
    assert (m[m] == np.arange(468)).mean() > 0.95
    np.testing.assert_allclose(V[m][:, 0], -V[:, 0], atol=3.0)


def test_face_oval_is_the_open_boundary():
    oval = cn.face_oval()
    assert len(oval) == 36 and oval.tolist() == sorted(oval.tolist())
    V, _ = cn.canonical_mesh()
    r = np.linalg.norm(V[:, :2] - V[:, :2].mean(0), axis=1)
    assert r[oval].min() > np.median(r)            # on the outside of the face
    assert 152 in oval and 10 in oval                                   # chin, forehead top
    assert not {33, 133, 263, 362, 4, 13, 14} & set(oval.tolist())     # eye corners, nose tip, lips


def test_pose_weights_leave_out_what_the_mouth_moves():
    w = cn.pose_weights()
    assert w.shape == (468,) and abs(w.sum() - 1.0) < 1e-12 and (w >= 0).all()
    assert (w[list(cn.MOUTH_MOVED_LANDMARKS)] == 0).all() and (cn.procrustes_weights()[list(cn.MOUTH_MOVED_LANDMARKS)] > 0).all()
    assert (w[list(cn.STABLE_LANDMARKS)] > 0).all()


def test_the_tracker_uses_these_facts():
    from o3dface.tracking import faces, tracker

    assert tracker.canonical_mesh is cn.canonical_mesh and tracker.STABLE_LANDMARKS is cn.STABLE_LANDMARKS
    assert faces.SKIN_LANDMARKS is cn.SKIN_LANDMARKS
