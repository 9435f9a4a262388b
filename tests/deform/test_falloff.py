"""The principle (docs/methods.md, "Exact inside the controls"): inside the controls' surface
region a common translation of all controls moves every vertex by it (p95 error <= 1% of the
translation) and an affine motion is reproduced within 5% (p95); the fall-off starts only
outside that region and reaches rest before the far side of the surface and unattached parts.
Checked with hypothesis on random meshes of several topologies and random affine maps."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from o3dface.deform import DEFAULT, DeformError, make_deformer
from o3dface.deform.falloff import control_hull, control_spread, falloff_distances

from conftest import grid_mesh

# every method that claims the property (all of them, with their default fall-off)
CLAIMS = [DEFAULT, ("laplacian", {}), ("laplacian", {"weights": "cotan"}), ("laplacian", {"weights": "uniform"}),
          ("laplacian", {"hard": True}), ("rbf", {}), ("rbf", {"affine": True}), ("rbf", {"kernel": "thin-plate"}),
          ("rbf-regions", {})]
IDS = [f"{n}-{','.join(f'{k}={v}' for k, v in o.items()) or 'default'}" for n, o in CLAIMS]


def icosphere(level=3):
    """(V, F) of a unit sphere: an icosahedron Loop-split `level` times, projected."""
    t = (1 + 5 ** 0.5) / 2
    V = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    F = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                  [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                  [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    for _ in range(level):
        E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(E, axis=0, return_inverse=True)
        mid = len(V) + inv.reshape(3, -1).T          # (m, 3): midpoints of edges 01, 12, 20
        V = np.vstack([V, V[uniq].mean(axis=1)])
        a, b, c = F.T
        ab, bc, ca = mid.T
        F = np.concatenate([np.stack(x, 1) for x in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return V / np.linalg.norm(V, axis=1, keepdims=True), F.astype(np.int64)


def tube(n_around=40, n_up=24, radius=70.0, height=220.0):
    """An open tube around +y (a bust's sides, open at the neck and the top), mm."""
    a, y = np.meshgrid(np.linspace(0, 2 * np.pi, n_around, endpoint=False), np.linspace(-height / 2, height / 2, n_up))
    V = np.stack([radius * np.sin(a).ravel(), y.ravel(), radius * np.cos(a).ravel()], 1)
    idx = np.arange(n_around * n_up).reshape(n_up, n_around)
    nxt = np.roll(idx, -1, axis=1)
    p, q, r, s = idx[:-1].ravel(), nxt[:-1].ravel(), idx[1:].ravel(), nxt[1:].ravel()
    return V, np.concatenate([np.stack([p, q, s], 1), np.stack([p, s, r], 1)]).astype(np.int64)


def random_mesh(kind, rng):
    """(V, F, front) of a random mesh of `kind`; front: (n,) bool where controls may go."""
    if kind == "grid":
        V, F = grid_mesh(18 + int(rng.integers(0, 6)), 22 + int(rng.integers(0, 6)))
        V[:, 2] *= rng.uniform(0.5, 1.5)
        front = (np.abs(V[:, 0]) < 60) & (np.abs(V[:, 1]) < 80)
    elif kind == "head":   # a closed ellipsoid head, controls on the front
        V, F = icosphere(3)
        V = V * rng.uniform([70, 90, 80], [85, 110, 100])
        front = V[:, 2] > 0.45 * V[:, 2].max()
    else:                  # a bust: an open tube, controls on its front
        V, F = tube(36 + int(rng.integers(0, 8)), 22 + int(rng.integers(0, 6)))
        front = (V[:, 2] > 30) & (np.abs(V[:, 1]) < 60)
    V = V + rng.normal(0, 0.3, V.shape)            # not a perfectly regular mesh
    return V, F, front


def with_loose_piece(V, F, at):
    """V, F plus a small unattached sphere (an eyeball, teeth) centred at `at` (3,)."""
    S, FS = icosphere(1)
    return np.vstack([V, at + 8.0 * S]), np.vstack([F, FS + len(V)]), np.arange(len(V), len(V) + len(S))


def random_affine(rng, scale):
    A = rng.normal(0, 0.04, (3, 3))
    t = rng.normal(0, 1.0, 3) * scale
    return A, t


@st.composite
def cases(draw):
    kind = draw(st.sampled_from(["grid", "head", "bust"]))
    seed = draw(st.integers(0, 2 ** 31 - 1))
    k = draw(st.integers(10, 40))
    return kind, seed, k


def build(name, opts, V, F, c):
    try:
        return make_deformer(name, V, F, c, **opts)
    except DeformError as e:        # a documented refusal is allowed; it must name the option
        assert str(e).startswith(f"{name}:"), str(e)
        return None


@pytest.mark.parametrize("method", CLAIMS, ids=IDS)
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=cases())
def test_translation_and_affine_motion_are_reproduced_inside_the_controls(method, case):
    kind, seed, k = case
    rng = np.random.default_rng(seed)
    V, F, front = random_mesh(kind, rng)
    c = rng.choice(np.flatnonzero(front), size=min(k, int(front.sum())), replace=False)
    centre = V[c].mean(axis=0) + [0, 0, -30.0]      # a loose piece behind the controls' middle
    V, F, loose = with_loose_piece(V, F, centre)
    d = build(method[0], method[1], V, F, c)
    if d is None:
        return
    inside = d.region
    assert inside is not None and inside[c].all() and not inside[loose].any()
    s = control_spread(V, c)
    # a common translation: everything inside follows exactly
    t = rng.normal(0, 1, 3)
    t *= 0.05 * s / np.linalg.norm(t)
    moved = d(np.tile(t, (len(c), 1))) - V
    err = np.linalg.norm(moved[inside] - t, axis=1) / np.linalg.norm(t)
    assert np.percentile(err, 95) <= 0.01
    # a random affine motion about the controls' centroid
    A, t = random_affine(rng, 0.05 * s)
    m = V[c].mean(axis=0)
    D = (V[c] - m) @ A.T + t
    true = (V - m) @ A.T + t
    moved = d(D) - V
    err = np.linalg.norm(moved[inside] - true[inside], axis=1) / np.linalg.norm(D, axis=1).mean()
    assert np.percentile(err, 95) <= 0.05
    # unattached parts never move; nor does anything beyond the fade's end
    assert np.array_equal(moved[loose], np.zeros((len(loose), 3)))
    dist, d1 = falloff_distances(V, F, c, 1.0, inside)
    far = ~(dist <= d1)
    far[loose] = False
    if kind == "head":
        assert far.sum() > 0.2 * len(V) - len(loose)   # the back of the head
    assert np.abs(moved[far]).max(initial=0.0) == 0.0


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), k=st.integers(6, 30))
def test_region_is_the_controls_convex_hull_on_a_flat_patch(seed, k):
    """On a flat patch the region is the controls' convex hull: checked against scipy's
    Delaunay hull, one edge length of slack either side."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    V, F = grid_mesh(25, 31)
    V[:, 2] = rng.normal(0, 0.05, len(V))
    c = rng.choice(np.flatnonzero((np.abs(V[:, 0]) < 70) & (np.abs(V[:, 1]) < 90)), size=k, replace=False)
    inside = control_hull(V, F, c)
    tri = Delaunay(V[c, :2])
    edge = 200.0 / 24
    P = V[:, :2]

    def signed(P):   # distance to the hull's border, positive inside
        eq = tri.convex_hull
        a, b = V[c][eq[:, 0], :2], V[c][eq[:, 1], :2]
        nrm = np.stack([b[:, 1] - a[:, 1], a[:, 0] - b[:, 0]], 1)
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        ctr = V[c, :2].mean(axis=0)
        nrm *= np.sign(((ctr - a) * nrm).sum(axis=1))[:, None]
        return ((P[:, None] - a[None]) * nrm[None]).sum(axis=2).min(axis=1)

    sd = signed(P)
    assert inside[sd > edge].all()
    assert not inside[sd < -edge].any()


def test_fade_starts_at_the_region_edge_on_the_sample_head():
    """The shipped head: the whole face region follows a translation exactly (the old fall-off
    pulled it back by 13% p95 within 10 mm of a control), the back of the head stays at rest."""
    from o3dface.evaluate.quality.topology import load_topology

    T = load_topology("target-a", "head")
    t, c = T.target, T.controls
    name, opts = DEFAULT
    d = make_deformer(name, t.V, t.F, c, **opts)
    near = np.linalg.norm(t.V[:, None] - t.V[c][None], axis=2).min(axis=1) < 10.0
    assert (near & ~d.region).sum() < 0.5 * near.sum()
    shift = np.array([2.0, -1.0, 3.0])
    moved = d(np.tile(shift, (len(c), 1))) - t.V
    err = np.linalg.norm(moved[d.region] - shift, axis=1) / np.linalg.norm(shift)
    assert np.percentile(err, 95) <= 0.01 and d.region.sum() > 500
    back = t.V[:, 2] < t.V[:, 2].min() + 0.3 * np.ptp(t.V[:, 2])
    assert back.sum() > 300 and np.abs(moved[back]).max() == 0.0
