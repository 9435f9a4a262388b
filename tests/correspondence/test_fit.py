"""The zero-click fit on the sample targets and on heads built from them in other units,
axes, orientations and densities (and MediaPipe's canonical face)."""

import numpy as np
import pytest

from o3dface import controls
from o3dface.correspondence import load_correspondences
from o3dface.correspondence.fit import FitError, fit_correspondences
from o3dface.sample import correspondences_path, load_target


def _rot(axis, deg):
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


@pytest.fixture(scope="module")
def head():
    t = load_target("target-a")
    ref = load_correspondences(correspondences_path("target-a"))
    return t.V, t.F, t.V[ref.target_vertices]


@pytest.fixture(scope="module")
def fitted(head):
    calls = []
    r = fit_correspondences(head[0], head[1], dense=True, progress=lambda *a: calls.append(a))
    return r, calls


def test_sample_target_is_fitted_near_the_hand_picks(head, fitted):
    V, F, picks = head
    r, _ = fitted
    c = r.correspondences
    assert c.complete and c.meta["unplaced"] == []
    d = np.linalg.norm(V[c.target_vertices] - picks, axis=1)
    assert np.median(d) < 5.0 and d.max() < 15.0            # mm
    assert r.forward @ [0, 0, 1] > 0.98 and r.up @ [0, 1, 0] > 0.98
    assert r.confidence.shape == (38,) and np.all((r.confidence >= 0) & (r.confidence <= 1))
    assert len(set(c.target_vertices.tolist())) == 38


def test_dense_pairs_are_distinct_and_include_the_controls(fitted):
    r, _ = fitted
    src = [a for a, _ in r.dense]
    dst = [b for _, b in r.dense]
    assert len(r.dense) > 300 and len(set(src)) == len(src) and len(set(dst)) == len(dst)
    pairs = dict(r.dense)
    c = r.correspondences
    assert all(pairs[int(s)] == int(t) for s, t in zip(c.source_vertices, c.target_vertices))
    assert r.correspondences.dense == tuple(r.dense)


def test_progress_counts_up_to_its_total(fitted):
    _, calls = fitted
    assert calls and all(0 < done <= total for done, total, _ in calls)
    assert calls[-1][0] == calls[-1][1]


def _loop(V, F):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(F))
    m = m.subdivide_loop(1)
    return np.asarray(m.vertices), np.asarray(m.triangles)


def _bust(V, F):
    import open3d as o3d

    box = o3d.geometry.TriangleMesh.create_box(600.0, 450.0, 200.0)          # shoulders, 3x the head
    B = np.asarray(box.vertices) - [300.0, 600.0, 100.0]
    return np.vstack([V, B]), np.vstack([F, np.asarray(box.triangles) + len(V)])


_R = _rot(1, 35) @ _rot(0, -20) @ _rot(2, 25)
_R45 = _rot(1, 45) @ _rot(0, 45)
_WIDE = np.array([1.3, 0.8, 1.0])
VARIANTS = {
    # name: (make (V, F) -> (V', F'), back: V' points -> the original frame in mm)
    "metres, Z-up": (lambda V, F: (V @ _rot(0, 90).T / 1000.0, F), lambda P: P @ _rot(0, 90) * 1000.0),
    "centimetres, facing -Z": (lambda V, F: (V @ _rot(1, 180).T / 10.0, F), lambda P: P @ _rot(1, 180) * 10.0),
    "turned off its axes, moved": (lambda V, F: (V @ _R.T + [500.0, -20.0, 3.0], F), lambda P: (P - [500.0, -20.0, 3.0]) @ _R),
    "turned 45 degrees off two axes (principal axes)": (lambda V, F: (V @ _R45.T, F), lambda P: P @ _R45),
    "Loop-subdivided (4x the vertices)": (_loop, lambda P: P),
    "on a bust 3x its size": (_bust, lambda P: P),
    "stylised: 1.3x wide, 0.8x tall": (lambda V, F: (V * _WIDE, F), lambda P: P / _WIDE),
}


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_varied_heads_are_fitted(head, variant):
    V, F, picks = head
    make, back = VARIANTS[variant]
    W, G = make(V, F)
    r = fit_correspondences(W, G)
    c = r.correspondences
    assert c.n_picked >= 36
    ok = c.picked
    d = np.linalg.norm(back(W[c.target_vertices[ok]]) - picks[ok], axis=1)
    assert np.median(d) < (6.0 if "stylised" in variant else 5.0)
    fwd = back(np.array([r.forward])) - back(np.zeros((1, 3)))
    assert (fwd / np.linalg.norm(fwd))[0] @ [0, 0, 1] > 0.95


def test_canonical_face_finds_its_own_vertices():
    from o3dface.tracking import canonical_mesh

    V, F = canonical_mesh()
    r = fit_correspondences(V, F, dense=True)
    c = r.correspondences
    sv = controls.source_vertices()
    d = np.linalg.norm(V[c.target_vertices[c.picked]] - V[sv[c.picked]], axis=1)
    assert c.n_picked >= 36 and np.median(d) < 1.0
    dd = np.array([np.linalg.norm(V[a] - V[b]) for a, b in r.dense])
    assert np.median(dd) < 1.0


def test_no_face_says_what_to_do():
    import open3d as o3d

    s = o3d.geometry.TriangleMesh.create_sphere(100.0, 30)
    with pytest.raises(FitError, match=r"^no face found on the target mesh \(best detection score 0\.\d\d of 0\.35 "
                                       r"needed\): pick 4 spread points .* then Auto-suggest$"):
        fit_correspondences(np.asarray(s.vertices), np.asarray(s.triangles))


def test_points_on_a_part_the_mesh_lacks_stay_unpicked_and_the_file_says_so(head, tmp_path):
    from o3dface.correspondence import save_correspondences

    V, F, _ = head
    keep = (V[:, 1] > -45.0)[F].all(1)            # no chin: cut below the lower lip
    used = np.unique(F[keep])
    remap = np.full(len(V), -1)
    remap[used] = np.arange(len(used))
    W, G = V[used], remap[F[keep]]
    r = fit_correspondences(W, G)
    c = r.correspondences
    assert {"chin_bottom", "chin_boss"} <= set(c.meta["unplaced"])
    assert all(c.target_vertices[c.index(n)] == -1 and r.confidence[c.index(n)] == 0 for n in c.meta["unplaced"])
    assert c.n_picked == 38 - len(c.meta["unplaced"]) >= 30
    back = load_correspondences(save_correspondences(tmp_path / "c.json", c, target=(W, G)), target=(W, G))
    assert back.meta["unplaced"] == c.meta["unplaced"] and not back.complete
