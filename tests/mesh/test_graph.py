import numpy as np
import pytest

from o3dface.mesh.graph import (adjacency, boundary_edges, boundary_loops, boundary_vertices, components, edge_graph,
                                farthest_points, grow_rings, surface_distance, unique_edges)


def grid(nx=4, ny=3, step=10.0):
    """A flat nx x ny grid of unit squares `step` mm wide, each split in two triangles."""
    x, y = np.meshgrid(np.arange(nx) * step, np.arange(ny) * step)
    V = np.stack([x.ravel(), y.ravel(), np.zeros(nx * ny)], axis=1)
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    F = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]).astype(np.int64)
    return V, F


def test_unique_edges_of_a_quad_drop_duplicates_and_a_degenerate_corner():
    F = np.array([[0, 1, 2], [0, 2, 3], [3, 3, 0]])
    assert unique_edges(F, 4).tolist() == [[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]]
    assert boundary_edges(F[:2], 4).tolist() == [[0, 1], [0, 3], [1, 2], [2, 3]]


def test_boundary_of_a_grid_is_its_rim_walked_as_one_loop():
    V, F = grid()
    rim = [0, 1, 2, 3, 4, 7, 8, 9, 10, 11]
    assert boundary_vertices(F, len(V)).tolist() == rim
    (loop,) = boundary_loops(F, len(V))
    assert sorted(loop) == rim and loop[0] == 0
    steps = {tuple(sorted(p)) for p in zip(loop, loop[1:] + loop[:1])}
    assert steps == {tuple(e) for e in boundary_edges(F, len(V)).tolist()}


def test_grow_rings_adds_edge_neighbours():
    V, F = grid()
    assert grow_rings(F, len(V), [0], 0).tolist() == []
    assert grow_rings(F, len(V), [0], 1).tolist() == [0]
    assert grow_rings(F, len(V), [0], 2).tolist() == [0, 1, 4, 5]   # 5: the diagonal 0-5


def test_adjacency_is_symmetric_ones_on_the_edges():
    F = np.array([[0, 1, 2], [0, 2, 3], [3, 3, 0]])
    A = adjacency(F, 5).toarray()
    assert (A == A.T).all() and A.diagonal().sum() == 0 and A[4].sum() == 0
    assert A.sum() == 2 * len(unique_edges(F, 5)) and A[0, 3] == 1 and A[1, 3] == 0


def test_components_label_separate_pieces():
    F = np.array([[0, 1, 2], [3, 4, 5], [4, 5, 6]])
    comp = components(F, 8)
    assert comp[0] == comp[1] == comp[2] and comp[3] == comp[4] == comp[5] == comp[6]
    assert len({comp[0], comp[3], comp[7]}) == 3


def test_surface_distance_goes_along_the_edges():
    V, F = grid()
    d = surface_distance(V, F, [0])
    assert d[3] == pytest.approx(30.0) and d[5] == pytest.approx(10 * np.sqrt(2))
    assert d[11] == pytest.approx(10 * np.sqrt(2) * 2 + 10.0)
    assert np.isinf(surface_distance(V, F, [0], limit=15.0)[3])
    assert surface_distance(V, F, [0], scale=0.1)[3] == pytest.approx(3.0)
    G = edge_graph(V, F)
    assert G.shape == (12, 12) and (G != G.T).nnz == 0 and G[0, 1] == pytest.approx(10.0)


def brute_force(V, k, fixed, candidates):
    chosen, out = list(fixed), []
    for _ in range(k):
        d = [min(np.linalg.norm(V[c] - V[f]) for f in chosen) if i not in out else -1.0
             for i, c in enumerate(candidates)]
        out.append(int(np.argmax(d)))
        chosen.append(candidates[out[-1]])
    return out


def test_farthest_points_from_fixed_match_the_definition():
    V = np.random.default_rng(3).normal(size=(200, 3))
    cand = np.arange(20, 200, 3)
    got = farthest_points(V, 15, fixed=[0, 5, 9], candidates=cand)
    assert got.tolist() == brute_force(V, 15, [0, 5, 9], cand)


def test_farthest_points_seeded_start_and_spread():
    V = np.random.default_rng(4).normal(size=(300, 3))
    a, b = farthest_points(V, 10, seed=1), farthest_points(V, 10, seed=1)
    assert a.tolist() == b.tolist() and len(set(a.tolist())) == 10
    assert a[0] == np.random.default_rng(1).integers(300)
    assert a[1:].tolist() == brute_force(V, 9, [a[0]], np.arange(300))


def test_farthest_points_never_repeat_and_report_duplicates():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0]])
    ids, dist = farthest_points(V, 10, fixed=[0], candidates=[1, 2, 3], return_distances=True)
    assert sorted(ids.tolist()) == [0, 1, 2] and dist.tolist() == [1.0, 0.0, 0.0]
    assert farthest_points(V, 0).tolist() == []
