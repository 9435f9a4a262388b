"""Mesh graph helpers: edges, boundaries, rings, connected pieces, the edge-length graph, surface
(graph) distances and farthest-point sampling.

Pure functions of arrays, inputs never mutated:

    V : (n, 3) float64 vertex positions.   F : (m, 3) int64 triangle vertex ids.

Every caller in o3dface (the deformers' fall-off, mouth cut and region blend, the rig's dense
controls, the benchmarks' and the quality evaluation's controls, the app's wireframe) asks here,
so an edge or a distance means the same thing everywhere.
"""

from __future__ import annotations

import numpy as np

__all__ = ["unique_edges", "boundary_edges", "boundary_vertices", "boundary_loops", "grow_rings", "components", "adjacency", "edge_graph",
           "surface_distance", "farthest_points"]


def _triangle_edges(F):
    """(3m, 2) int64 the triangles' edges (0-1, 1-2, 2-0), a degenerate corner's self-edge dropped."""
    F = np.asarray(F, np.int64)
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    return E[E[:, 0] != E[:, 1]]


def unique_edges(F, n):
    """(e, 2) int64 undirected edges i < j of triangles F over n vertices, sorted by (i, j)."""
    E = _triangle_edges(F)
    lo, hi = E.min(axis=1), E.max(axis=1)
    key = np.sort(lo * n + hi)   # sort + neighbour test: 10-20x faster than np.unique's hashing here
    key = key[np.r_[True, key[1:] != key[:-1]]] if len(key) else key
    return np.stack([key // n, key % n], axis=1)


def boundary_edges(F, n):
    """(b, 2) int64 edges i < j used by exactly one triangle (an open rim), sorted by (i, j)."""
    E = _triangle_edges(F)
    key = np.minimum(E[:, 0], E[:, 1]) * n + np.maximum(E[:, 0], E[:, 1])
    uniq, counts = np.unique(key, return_counts=True)
    once = uniq[counts == 1]
    return np.stack([once // n, once % n], axis=1)


def boundary_vertices(F, n):
    """(b,) int64 sorted ids of vertices on an open boundary (edges used by one triangle)."""
    return np.unique(boundary_edges(F, n))


def boundary_loops(F, n):
    """[[vertex id, ...], ...] the open boundary's loops, each in the triangles' half-edge order
    (a -> b as a triangle lists them), walked from its smallest unvisited vertex."""
    E = _triangle_edges(F)
    once = {int(a) * n + int(b) for a, b in boundary_edges(F, n)}
    nxt = {int(a): int(b) for a, b in E if min(a, b) * n + max(a, b) in once}
    loops, seen = [], set()
    for start in sorted(nxt):
        loop, v = [], start
        while v not in seen and v in nxt:
            seen.add(v)
            loop.append(v)
            v = nxt[v]
        if loop:
            loops.append(loop)
    return loops


def grow_rings(F, n, seeds, rings):
    """(r,) int64 sorted ids of the vertices within `rings` - 1 edge steps of `seeds` (rings=1:
    the seeds themselves, each further ring adds their edge neighbours; rings=0: none)."""
    if rings <= 0:
        return np.zeros(0, np.int64)
    E = unique_edges(F, n)
    out = np.unique(np.asarray(seeds, np.int64))
    for _ in range(int(rings) - 1):
        out = np.unique(E[np.isin(E, out).any(axis=1)])
    return out.astype(np.int64)


def components(F, n):
    """(n,) int32 label of each vertex's connected piece (through the triangles' edges; a vertex
    in no triangle is a piece of its own)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    F = np.asarray(F, np.int64)
    A = sp.coo_matrix((np.ones(F.size), (F.ravel(), F[:, [1, 2, 0]].ravel())), shape=(n, n))
    return connected_components(A, directed=False)[1]


def adjacency(F, n):
    """(n, n) scipy.sparse CSR float64: 1 where two vertices share an edge of F (both ways), else 0."""
    import scipy.sparse as sp

    E = unique_edges(F, n)
    return sp.coo_matrix((np.ones(2 * len(E)), (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])),
                         shape=(n, n)).tocsr()


def edge_graph(V, F, scale=1.0):
    """(n, n) scipy.sparse CSR symmetric graph of the unique edges of F weighted by their length
    x `scale` (zero-length edges weigh 1e-12: coincident vertices are at distance ~0)."""
    import scipy.sparse as sp

    V = np.asarray(V, np.float64)
    n = len(V)
    E = unique_edges(F, n)
    w = np.maximum(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1) * scale, 1e-12)
    G = sp.coo_matrix((np.r_[w, w], (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])), shape=(n, n))
    return G.tocsr()


def surface_distance(V, F, sources, limit=np.inf, scale=1.0):
    """(n,) float64 graph distance along the edges of F from the nearest of `sources`.

    sources : (s,) int.  scale : distance units per mesh unit.  Unreached vertices (other mesh
    pieces, or beyond `limit`, in the scaled units) are inf.
    """
    from scipy.sparse.csgraph import dijkstra

    G = edge_graph(V, F, scale)
    return dijkstra(G, directed=False, indices=np.asarray(sources, np.int64), min_only=True, limit=limit)


def farthest_points(V, k, fixed=None, candidates=None, seed=0, return_distances=False):
    """(k',) int64 indices into `candidates`, in the order picked: each the candidate farthest
    (Euclidean) from `fixed` and from the ones picked before it; k' = min(k, len(candidates)).

    V : (n, 3) float.  fixed : (f,) int vertex ids already chosen (none: the first pick is a
    candidate drawn by np.random.default_rng(seed)).  candidates : (c,) int vertex ids (default:
    every vertex).  A candidate is never picked twice.  return_distances: also the (k',) float64
    distance of each pick from those before it (0 once only duplicates of picked points are left).
    """
    V = np.asarray(V, np.float64)
    cand = np.arange(len(V)) if candidates is None else np.asarray(candidates, np.int64)
    P = V[cand]
    k = min(int(k), len(cand))
    out, dist = [], []
    if fixed is None or len(fixed) == 0:
        d = np.full(len(cand), np.inf)
        if k > 0:
            i = int(np.random.default_rng(seed).integers(len(cand)))
            out.append(i)
            dist.append(np.inf)
            d = np.minimum(d, np.linalg.norm(P - P[i], axis=1))
            d[i] = -1.0
    else:
        d = np.min(np.linalg.norm(P[:, None] - V[np.asarray(fixed, np.int64)][None], axis=2), axis=1)
    while len(out) < k:
        i = int(np.argmax(d))
        out.append(i)
        dist.append(float(d[i]))
        d = np.minimum(d, np.linalg.norm(P - P[i], axis=1))
        d[i] = -1.0
    ids = np.array(out, np.int64)
    return (ids, np.array(dist, np.float64)) if return_distances else ids
