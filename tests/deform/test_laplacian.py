import numpy as np
import pytest
import scipy.sparse as sp

from o3dface.deform import DeformError, make_deformer
from o3dface.deform.laplacian import edge_weights, laplacian_matrix


def _fan():
    """A centre vertex 0 with a ring of 6 at unit distance (hexagon) in the z=0 plane."""
    ang = np.arange(6) * np.pi / 3
    V = np.vstack([[0, 0, 0], np.stack([np.cos(ang), np.sin(ang), 0 * ang], 1)])
    F = np.array([[0, 1 + i, 1 + (i + 1) % 6] for i in range(6)])
    return V, F


def test_uniform_is_I_minus_Dinv_A():
    V, F = _fan()
    L = laplacian_matrix(V, F, "uniform").toarray()
    assert L[0, 0] == 1 and np.allclose(L[0, 1:], -1 / 6)
    assert np.allclose(L[1, [0, 2, 6]], -1 / 3) and L[1, 1] == 1
    np.testing.assert_allclose(L.sum(axis=1), 0, atol=1e-15)


def test_convex_weights_are_mean_value_weights():
    V, F = _fan()
    W = edge_weights(V, F, "convex").toarray()
    # at the centre: angles of 60 degrees on both sides of each spoke of length 1
    np.testing.assert_allclose(W[0, 1:], 2 * np.tan(np.pi / 6))
    # at a ring vertex the spoke to the centre sees two 60 degree angles too
    np.testing.assert_allclose(W[1, 0], 2 * np.tan(np.pi / 6))
    L = laplacian_matrix(V, F, "convex")
    np.testing.assert_allclose((L @ V)[0], 0, atol=1e-12)  # a flat, symmetric fan: delta = 0


def test_cotan_weights_are_clamped_and_symmetric():
    V, F = _fan()
    V = V.copy()
    V[0] = [0.9, 0, 0]  # pushes obtuse angles into some triangles
    W = edge_weights(V, F, "cotan")
    assert (W.data >= 0).all()
    assert abs(W - W.T).max() < 1e-12


def test_soft_solution_is_the_papers_least_squares(face):
    """R from the Schur complement equals a direct solve of eqs. (4)-(7)'s normal equations."""
    t, c = face
    held = np.setdiff1d(np.arange(0, len(t.V), 7), c)   # some vertices held at rest, nothing else
    d = make_deformer("laplacian", t.V, t.F, c, anchors=held, falloff="none")
    D = (t.expression("sad") - t.V)[c]
    L = laplacian_matrix(t.V, t.F, "convex")
    n, k, w = len(t.V), len(c), d.options["w"]
    S = sp.coo_matrix((np.ones(k), (np.arange(k), c)), shape=(k, n))
    A = (L.T @ L + w * w * S.T @ S).tocsr()
    b = L.T @ (L @ t.V) + w * w * S.T @ (t.V[c] + D)
    free = np.setdiff1d(np.arange(n), held)          # the held vertices are hard: eliminate them
    V_direct = t.V.copy()
    rhs = b[free] - A[free][:, held] @ t.V[held]
    V_direct[free] = sp.linalg.spsolve(A[free][:, free].tocsc(), rhs)
    np.testing.assert_allclose(d(D), V_direct, atol=1e-4)


def test_default_w_lands_controls_within_one_percent_and_w_trades_it(face):
    t, c = face
    D = (t.expression("fear") - t.V)[c]
    soft = make_deformer("laplacian", t.V, t.F, c)
    stiff = make_deformer("laplacian", t.V, t.F, c, w=10 * soft.options["w"])
    hard = make_deformer("laplacian", t.V, t.F, c, hard=True)
    assert 0.009 < soft.control_tolerance <= 0.01
    assert stiff.control_tolerance < soft.control_tolerance / 50
    assert hard.control_tolerance == 0.0 and hard.options["w"] is None
    scale = np.linalg.norm(D, axis=1).max()
    for d in (soft, stiff):
        err = np.linalg.norm(d(D)[c] - t.V[c] - D, axis=1).max()
        assert err <= d.control_tolerance * scale * 1.001
    np.testing.assert_allclose(hard(D)[c], t.V[c] + D, atol=1e-12)
    np.testing.assert_allclose(stiff(D), hard(D), atol=0.05)


@pytest.mark.parametrize("weights", ["convex", "uniform", "cotan"])
def test_degenerate_geometry_is_repaired_not_nan(grid, weights):
    V, F, c = grid
    n = len(V)
    # a duplicate of vertex 20 (zero-length edge), a sliver with a zero angle, an isolated
    # vertex, and a separate triangle with no control
    extra = np.array([V[20], (V[0] + V[1]) / 2, [999.0, 0, 0], [0, 0, 300], [10, 0, 300], [0, 10, 300]])
    Vd = np.vstack([V, extra])
    Fd = np.vstack([F, [[20, 21, n]], [[0, 1, n + 1]], [[n + 3, n + 4, n + 5]]])
    for hard in (False, True):
        d = make_deformer("laplacian", Vd, Fd, c, weights=weights, hard=hard, unit=1.0)
        D = np.random.default_rng(4).normal(0, 4, (len(c), 3))
        out = d(D)
        assert np.isfinite(out).all()
        assert np.array_equal(out[n + 2:], Vd[n + 2:])  # isolated vertex, control-free piece: at rest
        assert np.linalg.norm(out[n] - out[20]) < 1.0  # the duplicate follows its twin
        assert d.info["fixed"] == 4


def test_a_control_on_an_isolated_vertex_moves_alone(grid):
    V, F, c = grid
    Vd = np.vstack([V, [[999.0, 0, 0]]])
    cc = np.r_[c, len(V)]
    d = make_deformer("laplacian", Vd, F, cc, unit=1.0)
    D = np.zeros((len(cc), 3))
    D[-1] = [1.0, 2.0, 3.0]
    out = d(D)
    np.testing.assert_allclose(out[-1], Vd[-1] + D[-1], atol=1e-6)
    np.testing.assert_allclose(out[:-1], V, atol=1e-6)


def test_boundary_anchors_are_refused_where_the_rim_moves_with_the_face(face, grid):
    t, controls = face   # the sample's rim includes the open eyes and mouth, next to controls
    with pytest.raises(DeformError) as e:
        make_deformer("laplacian", t.V, t.F, controls, anchors="boundary")
    assert str(e.value).startswith("laplacian: anchors='boundary' would hold the mesh's open rim at rest where "
                                   "it runs ") and str(e.value).endswith("use falloff='auto'")
    # a rim far from every control is held (a patch with the controls in its middle)
    V, F, _ = grid
    mid = np.flatnonzero(np.linalg.norm(V[:, :2], axis=1) < 25)[::3]
    held = make_deformer("laplacian", V, F, mid, anchors="boundary", falloff="none")
    from o3dface.mesh.graph import boundary_vertices

    rim = boundary_vertices(F, len(V))
    out = held(np.ones((len(mid), 3)))
    assert held.options["anchors"] == "boundary" and np.array_equal(out[rim], V[rim])


def test_uniform_weights_are_refused_on_joined_lips(face):
    """On lips stitched shut uniform weights hold the lower lip to the upper one (MediaPipe's
    face: more lip triangles turned than the nearest-control baseline): refused unless the mouth
    is cut; on the sample's open slit, with the cut, or with no names for the mouth, they build."""
    from o3dface.evaluate.quality.topology import stitch_mouth

    t, controls = face
    closed, c = stitch_mouth(t, controls)
    with pytest.raises(DeformError) as e:
        make_deformer("laplacian", closed.V, closed.F, c, weights="uniform")
    msg = str(e.value)
    assert msg.startswith("laplacian: weights='uniform' on lips that are joined (") and \
        msg.endswith("use mouth='auto' to cut the lips apart, or weights='convex'")
    from o3dface.deform.mouth import Mouth, mouth_controls

    bridges = int(Mouth(closed.V, closed.F, mouth_controls(c)).cut_triangles(closed.F).sum())
    assert bridges >= 5 and f"({bridges} triangles bridge them)" in msg
    for V, F, kw in ((closed.V, closed.F, {"mouth": "auto"}), (t.V, t.F, {}), (closed.V, closed.F, {"weights": "convex"})):
        make_deformer("laplacian", V, F, c, **{"weights": "uniform", **kw})
    make_deformer("laplacian", closed.V, closed.F, c[:37], weights="uniform")   # 37 controls: no mouth known
    # 38 controls that are not the preset's points (every n-th vertex): no plausible mouth, built
    make_deformer("laplacian", closed.V, closed.F, np.arange(0, len(t.V), len(t.V) // 38)[:38], weights="uniform")


def test_sliver_rows_hold_a_thin_corner_to_its_edge():
    from o3dface.deform.laplacian import SLIVER_HEIGHT, SLIVER_WEIGHT, sliver_rows

    V = np.array([[0, 0, 0], [10, 0, 0], [5, 0.5, 0], [5, 8, 0]], float)   # corner 2: 0.5 over edge 0-1
    F = np.array([[0, 1, 2], [1, 3, 2]])
    S = sliver_rows(V, F).toarray()
    edges = np.sort([10, np.hypot(5, 0.5), np.hypot(5, 0.5), np.hypot(5, 8), 7.5])
    w = SLIVER_WEIGHT * SLIVER_HEIGHT * np.median(edges) / 0.5
    np.testing.assert_allclose(S, [[-w / 2, -w / 2, w, 0]])
    assert sliver_rows(V * 1000, F).shape == (1, 4) and sliver_rows(V[[0, 1, 3]], [[0, 1, 2]]) is None
    # on displacements: a translation, or the corner sliding with its edge, costs nothing;
    # the corner pushed 1 mm across its edge costs w
    U = np.zeros((4, 3))
    U[[0, 1, 2]] = [[1, 0, 0], [3, 0, 0], [2, 0, 0]]
    assert np.abs(S @ (U + [4, 5, 6])).max() < 1e-12
    U[2] += [0, -1, 0]
    np.testing.assert_allclose(S @ U, [[0, -w, 0]])


def test_extra_rows_give_the_normal_equations_response(grid):
    """hard_response with L stacked on sliver-like rows solves min |L U|^2 + |S U|^2."""
    import scipy.sparse as sp

    from o3dface.deform.laplacian import hard_response

    V, F, c = grid
    L = laplacian_matrix(V, F, "convex")
    rng = np.random.default_rng(3)
    S = sp.random(7, len(V), density=0.01, random_state=4, data_rvs=rng.standard_normal).tocsr()
    A = sp.vstack([L, S]).tocsr()
    free = np.setdiff1d(np.arange(len(V)), c)
    Rh, _, _, _ = hard_response(A, free, c)
    K = (A.T @ A).toarray()
    X = -np.linalg.solve(K[np.ix_(free, free)], K[np.ix_(free, c)])
    np.testing.assert_allclose(Rh[free], X, atol=1e-8)
    assert Rh.shape == (len(V), len(c))


def test_falloff_holds_the_far_head_at_rest_and_beats_the_papers_free_solve():
    from o3dface.evaluate.quality.topology import load_topology

    T = load_topology("target-a", "head")
    t, c = T.target, T.controls
    d = make_deformer("laplacian", t.V, t.F, c)               # falloff='auto', the default
    paper = make_deformer("laplacian", t.V, t.F, c, falloff="none", anchors=np.array([0]))
    truth = t.expression("surprise")
    D = truth[c] - t.V[c]
    out = d(D)
    from o3dface.deform.falloff import falloff_distances

    dist, d1 = falloff_distances(t.V, t.F, c, 1.0)
    far = dist > d1
    assert far.sum() > 1000 and np.array_equal(out[far], t.V[far])    # the back of the head stays
    err = np.linalg.norm(out - truth, axis=1).mean()
    err_paper = np.linalg.norm(paper(D) - truth, axis=1).mean()
    assert err < 0.5 * err_paper


def test_anchor_ids_and_their_errors(grid):
    V, F, c = grid
    ids = np.setdiff1d(np.arange(len(V)), c)[:3]
    d = make_deformer("laplacian", V, F, c, anchors=ids)
    assert d.options["anchors"] == "3 vertices"
    moved = d(np.ones((len(c), 3)))
    np.testing.assert_allclose(moved[ids], V[ids], atol=1e-9)
    assert np.abs(moved - V).max() > 0.5  # the rest still follows the controls
    with pytest.raises(ValueError, match=r"laplacian: anchor vertex id 9999 out of range \[0, 320\)"):
        make_deformer("laplacian", V, F, c, anchors=[9999])
    with pytest.raises(ValueError, match="laplacian: anchors must be one of 'none', 'boundary', got 'rim'"):
        make_deformer("laplacian", V, F, c, anchors="rim")


def test_superlu_fallback_gives_the_cholmod_response(face, monkeypatch):
    import sys

    t, c = face
    first = make_deformer("laplacian", t.V, t.F, c)
    monkeypatch.setitem(sys.modules, "sksparse", None)
    monkeypatch.setitem(sys.modules, "sksparse.cholmod", None)
    fallback = make_deformer("laplacian", t.V, t.F, c)
    assert fallback.info["solver"] == "superlu"
    np.testing.assert_allclose(fallback.response, first.response, atol=1e-5)


def test_eliminated_setup_gives_the_full_systems_response(face):
    """The fast set-up (held vertices never assembled, L's free columns only) gives the response
    of the full n x n system K = L^T L sliced afterwards, to 1e-9 relative, and the DEFAULT's
    stored response is that one's soft response (float32); L with the DEFAULT's sliver rows."""
    import scipy.sparse as sp

    from o3dface.deform import DEFAULT
    from o3dface.deform.falloff import control_spread, surface_distance
    from o3dface.deform.laplacian import hard_response, sliver_rows

    t, c = face
    n, k = len(t.V), len(c)
    L = laplacian_matrix(t.V, t.F, "convex")
    assert DEFAULT[1]["slivers"] == "hold"
    S = sliver_rows(t.V, t.F)
    if S is not None:
        L = sp.vstack([L, S]).tocsr()
    from o3dface.deform.falloff import affine_precise, control_hull, fade_weights

    hull = control_hull(t.V, t.F, c)
    dist = surface_distance(t.V, t.F, np.flatnonzero(hull))
    from o3dface.deform.falloff import AUTO_FALLOFF

    d1 = AUTO_FALLOFF * control_spread(t.V, c)
    Fs = t.F[np.all(dist[t.F] <= d1, axis=1)]          # the faded part, with a free edge
    L = laplacian_matrix(t.V, Fs, "convex")
    S = sliver_rows(t.V, Fs)
    if S is not None:
        L = sp.vstack([L, S]).tocsr()
    far = np.bincount(Fs.ravel(), minlength=n) == 0     # beyond the fade end: not in the system
    assert far.sum() > 100
    free = np.setdiff1d(np.flatnonzero(~far), c)
    K = (L.T @ L).toarray()
    X = -np.linalg.solve(K[np.ix_(free, free)], K[np.ix_(free, c)])
    Rh_ref = np.zeros((n, k))
    Rh_ref[c, np.arange(k)] = 1.0
    Rh_ref[free] = X
    Kc_ref = K[c] @ Rh_ref
    Rh, Kc, _, _ = hard_response(L, free, c)
    assert np.abs(Rh - Rh_ref).max() <= 1e-9 * np.abs(Rh_ref).max()
    assert np.abs(Kc - Kc_ref).max() <= 1e-9 * np.abs(Kc_ref).max()
    d = make_deformer(DEFAULT[0], t.V, t.F, c, **DEFAULT[1])
    w2 = d.options["w"] ** 2
    R_ref = Rh_ref @ (w2 * np.linalg.inv(Kc_ref + w2 * np.eye(k)))
    R_ref = affine_precise(R_ref, t.V, t.F, c, fade_weights(dist, d1))
    assert d.info["free"] == len(free)
    np.testing.assert_allclose(d.response, R_ref, rtol=0, atol=2e-6 * np.abs(R_ref).max())
