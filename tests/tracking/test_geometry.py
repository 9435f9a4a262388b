import numpy as np

from o3dface.tracking.geometry import (lift_landmarks, lift_without_depth, rigid_fit, shrink_along_rays,
                                      similarity_fit, vertex_normals, view_cosines)

K = np.array([[500.0, 0, 160], [0, 500.0, 120], [0, 0, 1]])


def _scene():
    """A tilted plane z = 600 + 0.1 x (mm) seen by K, and landmarks on it."""
    H, W = 240, 320
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    # depth of the plane along each pixel's ray: z = 600 + 0.1 * (u - cx) * z / f
    z = 600.0 / (1 - 0.1 * (u - K[0, 2]) / K[0, 0])
    rng = np.random.default_rng(0)
    px = np.column_stack([rng.uniform(60, 260, 40), rng.uniform(40, 200, 40), np.zeros(40)])
    zt = 600.0 / (1 - 0.1 * (px[:, 0] - K[0, 2]) / K[0, 0])
    px[:, 2] = (zt - 600.0) * K[0, 0] / 600.0  # the model's relative z, pixel units
    truth = np.column_stack([(px[:, 0] - K[0, 2]) * zt / K[0, 0], (px[:, 1] - K[1, 2]) * zt / K[1, 1], zt])
    return z.astype(np.float32), px, truth


def test_lift_on_clean_depth_is_exact():
    depth, px, truth = _scene()
    P, measured = lift_landmarks(px, depth, K)
    assert measured.all()
    np.testing.assert_allclose(P, truth, atol=0.6)


def test_lift_is_robust_to_holes_and_edges():
    depth, px, truth = _scene()
    u, v = np.round(px[:, 0]).astype(int), np.round(px[:, 1]).astype(int)
    depth[v[0] - 3: v[0] + 4, u[0] - 3: u[0] + 4] = 0           # a hole under landmark 0
    depth[v[1] - 3: v[1] + 4, u[1]: u[1] + 4] = 1500.0           # background on one side of 1
    depth[v[2], u[2]] = 0                                        # a dropped pixel under 2
    P, measured = lift_landmarks(px, depth, K)
    assert not measured[0] and measured[1] and measured[2]
    err = np.linalg.norm(P - truth, axis=1)
    assert err[1:].max() < 0.8
    assert err[0] < 3.0  # from the line fit of depth against the model's relative z


def test_lift_gives_none_without_depth():
    depth, px, _ = _scene()
    assert lift_landmarks(px, np.zeros_like(depth), K) is None


def test_lift_without_depth_matches_the_reference_size():
    depth, px, truth = _scene()
    P = lift_without_depth(px, K, truth)
    spread = lambda X: np.sqrt(((X - X.mean(0)) ** 2).sum(1).mean())  # noqa: E731
    assert abs(spread(P) - spread(truth)) < 0.03 * spread(truth)
    assert abs(P[:, 2].mean() - truth[:, 2].mean()) < 30


def test_rigid_and_similarity_fits_recover_the_transform():
    rng = np.random.default_rng(5)
    A = rng.normal(0, 50, (30, 3))
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    t = np.array([10.0, -5.0, 600.0])
    B = 1.2 * A @ R.T + t
    s, R2, t2 = similarity_fit(A, B)
    assert abs(s - 1.2) < 1e-9
    np.testing.assert_allclose(R2, R, atol=1e-9)
    np.testing.assert_allclose(t2, t, atol=1e-6)
    B[0] += 200  # an outlier with zero weight changes nothing
    wts = np.ones(30)
    wts[0] = 0
    R3, t3 = rigid_fit(A * 1.2, B, wts)
    np.testing.assert_allclose(R3, R, atol=1e-9)
    A0 = A.copy()
    rigid_fit(A, B)
    np.testing.assert_array_equal(A, A0)  # inputs not mutated


def test_vertex_normals_and_view_cosines_of_a_tilted_plane():
    """A square in the plane through (0, 0, 600) tilted 60 deg about the y axis, seen from the
    origin: every vertex normal is the plane's, and the ray along the axis meets it at 60 deg."""
    n = np.array([np.sin(np.radians(60)), 0.0, -np.cos(np.radians(60))])
    e1, e2 = np.cross(n, [0, 1.0, 0]), np.array([0, 1.0, 0])
    V = np.array([600.0 * np.array([0, 0, 1]) + a * e1 + b * e2 for a, b in [(-20, -20), (20, -20), (20, 20), (-20, 20)]])
    F = np.array([[0, 1, 2], [0, 2, 3]])
    N = vertex_normals(V, F)
    np.testing.assert_allclose(np.abs(N @ n), 1.0, atol=1e-12)
    assert np.isclose(view_cosines(N[:1], np.array([[0, 0, 600.0]]))[0], 0.5)
    assert np.isclose(view_cosines(-N[:1], np.array([[0, 0, 600.0]]))[0], 0.5)    # either side
    assert view_cosines(np.array([[1.0, 0, 0]]), np.array([[0, 0, 600.0]]))[0] == 0.02  # grazing: the floor


def test_shrink_along_rays_keeps_the_image_plane_and_shrinks_the_ray_by_the_map_share():
    rng = np.random.default_rng(2)
    D = rng.normal(0, 3, (5, 3))
    rays = rng.normal(size=(5, 3))
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    cos = np.array([1.0, 0.8, 0.5, 0.2, 0.02])
    D0 = D.copy()
    S = shrink_along_rays(D, rays, cos, 1.2, 3.0)
    assert np.array_equal(D, D0)                                                  # inputs untouched
    a, a_s = (D * rays).sum(1), (S * rays).sum(1)
    np.testing.assert_allclose(S - a_s[:, None] * rays, D - a[:, None] * rays, atol=1e-12)  # in-plane kept
    tan2 = (1 - cos ** 2) / cos ** 2
    np.testing.assert_allclose(a_s, a * 9.0 / (9.0 + 1.44 * tan2), atol=1e-12)
    assert np.isclose(a_s[0], a[0]) and abs(a_s[-1]) < 0.01 * abs(a[-1])         # facing kept, grazing gone
    np.testing.assert_allclose(shrink_along_rays(D, rays, cos, 0.0, 3.0), D)      # no landmark error: no shrink


def test_weighted_pnp_recovers_a_pose_and_ignores_moved_points():
    from o3dface.tracking import canonical_mesh, pose_weights
    from o3dface.tracking.geometry import _rodrigues, default_intrinsics, fit_pose_pnp

    V, _ = canonical_mesh()
    K = default_intrinsics(640, 480)
    R = _rodrigues(np.array([np.pi + 0.2, 0.3, 0.1]))
    t = np.array([20.0, -10.0, 600.0])
    Y = V @ R.T + t
    uv = Y[:, :2] / Y[:, 2:] * [K[0, 0], K[1, 1]] + K[:2, 2]
    w = pose_weights()
    R1, t1 = fit_pose_pnp(V, uv, K, w)
    np.testing.assert_allclose(R1, R, atol=1e-9)
    np.testing.assert_allclose(t1, t, atol=1e-6)
    moved = uv.copy()
    ids = np.nonzero(w > 0)[0][:6]
    moved[ids] += 15.0                                       # six weighted points moved (an expression)
    R2, t2 = fit_pose_pnp(V, moved, K, w, guess=(np.diag([1.0, -1, -1]), np.array([0, 0, 500.0])), robust_px=1.0)
    R3, t3 = fit_pose_pnp(V, moved, K, w, guess=(np.diag([1.0, -1, -1]), np.array([0, 0, 500.0])))
    assert np.abs(t2 - t).max() < 0.5 * np.abs(t3 - t).max()  # the robust fit is pulled less


def test_lift_by_pose_puts_the_reference_at_its_distance():
    from o3dface.tracking import canonical_mesh, pose_weights
    from o3dface.tracking.geometry import default_intrinsics, lift_by_pose

    V, _ = canonical_mesh()
    K = default_intrinsics(640, 480)
    Y = V * [1, -1, -1] + [10, 0, 700]                      # facing the camera, 0.7 m away
    px = np.column_stack([Y[:, :2] / Y[:, 2:] * K[0, 0] + K[:2, 2], (Y[:, 2] - 700) * K[0, 0] / 700])
    for model_z in (False, True):
        P, R, t = lift_by_pose(px, K, V, pose_weights(), model_z=model_z)
        np.testing.assert_allclose(P, Y, atol=1e-6)
        np.testing.assert_allclose(t, [10, 0, 700], atol=1e-6)
    open_mouth = px.copy()
    open_mouth[V[:, 1] < V[2, 1] - 25, 1] += 12                 # the jaw drops 12 px: the spread grows
    P, _, t = lift_by_pose(open_mouth, K, V, pose_weights())
    assert abs(t[2] - 700) < 5                                  # the distance hardly moves
