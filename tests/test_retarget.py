from importlib import resources

import numpy as np
import pytest

from o3dface.correspondence import load_correspondences
from o3dface.retarget import Retargeter, TargetRig
from o3dface.sample import load_target
from o3dface.tracking import canonical_mesh


def _rot(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def test_retargeter_undoes_scale_and_rotation():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(38, 3)) * 40
    R = _rot(0.4)
    B = 1.7 * A @ R.T + [5, -2, 9]
    rt = Retargeter(A, B)
    assert np.isclose(rt.scale, 1.7) and np.allclose(rt.rotation, R)
    d = rng.normal(size=(38, 3))
    assert np.allclose(rt(d), 1.7 * d @ R.T)          # translation never applies to displacements
    assert np.allclose(Retargeter(A, B, scale=False, rotate=False)(d), d)
    d0 = d.copy()
    rt(d)
    assert np.array_equal(d, d0)


def _rig(name="target-a", method="rbf", **opts):
    t = load_target(name)
    path = resources.files("o3dface").joinpath("data", f"sample-correspondences-{name}.json")
    c = load_correspondences(str(path), target=(t.V, t.F))
    return t, c, TargetRig(name, t.V, t.F, c, canonical_mesh()[0], method=method, options=opts, regions=t.regions)


def test_rig_moves_the_control_vertices_by_the_retargeted_displacement():
    t, c, rig = _rig()
    rng = np.random.default_rng(0)
    src = np.zeros((468, 3))
    src[c.source_vertices] = rng.normal(size=(38, 3))
    V = rig.deform(src)
    want = rig.retargeter(src[c.source_vertices])
    assert np.allclose(V[c.target_vertices] - t.V[c.target_vertices], want, atol=1e-4)
    assert np.allclose(rig.deform(np.zeros((468, 3))), t.V, atol=1e-9)


def test_set_source_neutral_refits_the_similarity_only():
    t, c, rig = _rig(method="laplacian", weights="cotan")
    deformer = rig.deformer
    N = canonical_mesh()[0] * 1.25 @ _rot(0.3).T
    rt = rig.set_source_neutral(N)
    assert rig.deformer is deformer and rig.retargeter is rt
    s0 = Retargeter(canonical_mesh()[0][c.source_vertices], t.V[c.target_vertices]).scale
    assert np.isclose(rt.scale, s0 / 1.25)
    assert np.allclose(rt.rotation @ _rot(0.3), Retargeter(canonical_mesh()[0][c.source_vertices],
                                                           t.V[c.target_vertices]).rotation, atol=1e-9)
    with pytest.raises(ValueError, match=r"source neutral must be a \(468, 3\) array, got \(10, 3\)"):
        rig.set_source_neutral(np.zeros((10, 3)))
    with pytest.raises(ValueError, match=r"target-a: source neutral must be a \(468, 3\) array, got \(468,\)"):
        TargetRig("target-a", t.V, t.F, c, np.zeros(468))


def test_rig_region_labels_reach_rbf_regions():
    t, c, rig = _rig(method="rbf-regions", blend="none")
    assert np.array_equal(rig.deformer.labels, t.regions)
    other = TargetRig("target-a", t.V, t.F, c, canonical_mesh()[0], method="rbf-regions", options={"blend": "none"})
    assert not np.array_equal(other.deformer.labels, t.regions)      # without them: its default split


# ------------------------------------------------------------------------- dense driving

def _canonical_rig(method="rbf", controls="dense", soft=0.0, dense=True, max_dense=None, rim=0, dense_soft=0.0,
                   **opts):
    """The canonical face, 1.1x, as its own target: every source point has its own vertex."""
    from dataclasses import replace

    from o3dface.correspondence import new_correspondences

    Vs, F = canonical_mesh()
    V = 1.1 * Vs
    c = new_correspondences(target=(V, F))
    c = replace(c, target_vertices=c.source_vertices.copy(),
                dense=tuple((i, i) for i in range(468)) if dense else None)
    return V, c, TargetRig("face", V, F, c, Vs, method=method, options=opts, controls=controls, soft=soft,
                           max_dense=max_dense, dense_rim=rim, dense_soft=dense_soft)


@pytest.mark.parametrize("method", ["rbf", "rbf-regions", "laplacian"])
def test_dense_driving_reproduces_a_whole_field_through_every_deformer(method):
    from o3dface.deform import DEFORMERS

    assert set(DEFORMERS) == {"rbf", "rbf-regions", "laplacian"}   # a new deformer: add it above
    V, c, rig = _canonical_rig(method)
    assert rig.deformer.k == 468 and np.array_equal(rig.source_ids[:38], c.source_vertices)
    Vs = canonical_mesh()[0]
    D = 0.03 * np.column_stack([np.sin(Vs[:, 1] / 15.0), np.cos(Vs[:, 0] / 20.0), Vs[:, 0] / 40.0])  # mm
    err_dense = np.abs(rig.deform(D) - (V + 1.1 * D)).max()
    rig.set_controls("38")
    assert rig.deformer.k == 38 and rig.controls == "38"
    err_38 = np.abs(rig.deform(D) - (V + 1.1 * D)).max()
    tol = 0.02 * np.abs(1.1 * D).max()        # laplacian's soft controls land within ~1%
    assert err_dense <= tol < err_38


def test_dense_leaves_out_the_outline_by_default_and_smooths():
    from o3dface.controls import source_vertices
    from o3dface.retarget import DENSE_RIM, DENSE_SOFT, TargetRig, rim_vertices

    Fs = canonical_mesh()[1]
    oval = rim_vertices(1)
    E = np.sort(np.concatenate([Fs[:, [0, 1]], Fs[:, [1, 2]], Fs[:, [2, 0]]]), axis=1)
    edges, count = np.unique(E, axis=0, return_counts=True)
    assert len(oval) == 36 and {10, 152, 234, 454} <= set(oval.tolist())     # forehead, chin, sides
    assert set(oval.tolist()) == set(edges[count == 1].ravel().tolist())
    ring2 = rim_vertices(2)
    nb = set(edges[np.isin(edges, oval).any(axis=1)].ravel().tolist())
    assert set(ring2.tolist()) == nb and len(rim_vertices(0)) == 0
    V, c, every = _canonical_rig(controls="38")
    rig = TargetRig("face", V, Fs, c, canonical_mesh()[0], controls="dense")
    assert (rig.dense_rim, rig.dense_soft) == (DENSE_RIM, DENSE_SOFT) and DENSE_RIM > 0
    kept = set(rig.source_ids.tolist())
    sv = set(source_vertices().tolist())
    assert sv <= kept                                                       # the 38 (chin, jaw too)
    assert not (kept - sv) & set(rim_vertices(DENSE_RIM).tolist())
    assert len(kept) == 468 - len(set(rim_vertices(DENSE_RIM).tolist()) - sv)
    assert rig.soft is None and rig.soft_in_use == DENSE_SOFT            # dense's own default
    rig.set_soft(0)
    assert rig.soft_in_use == 0 and rig._smooth is None                  # an explicit 0 is off, dense too
    rig.set_soft(2.0)
    assert rig.soft_in_use == 2.0
    rig.set_controls("38")
    assert rig.deformer.k == 38 and rig.soft_in_use == 2.0
    rig.set_soft(None)
    assert rig.soft_in_use == 0 and rig._smooth is None                  # the 38's default: no smoothing


def test_dense_pairs_skip_a_target_vertex_already_used():
    from dataclasses import replace

    from o3dface.retarget import control_pairs

    V, c, _ = _canonical_rig(controls="38")
    taken = int(c.target_vertices[0])
    c2 = replace(c, dense=((1, taken), (2, 2), (int(c.source_vertices[0]), 3)))
    src, dst = control_pairs(c2, "dense")
    assert len(src) == 39 and (src[-1], dst[-1]) == (2, 2)
    assert len(set(dst.tolist())) == len(dst) and len(set(src.tolist())) == len(src)


def test_dense_needs_a_dense_list_and_controls_are_checked():
    with pytest.raises(ValueError, match=r"face: dense driving needs a correspondence file with a 'dense' list "
                                         r"\(make one with `o3dface fit --dense`\)"):
        _canonical_rig(dense=False)
    _, _, rig = _canonical_rig(controls="38")
    with pytest.raises(ValueError, match=r"face: unknown controls '100'; known: '38', 'dense'"):
        rig.set_controls("100")
    assert rig.controls == "38" and rig.deformer.k == 38


def test_soft_keeps_a_uniform_motion_and_averages_noise():
    _, c, rig = _canonical_rig(soft=2.0)
    src = np.tile([0.5, -1.0, 2.0], (468, 1))
    assert np.allclose(rig.target_displacements(src), 1.1 * src[rig.source_ids], atol=1e-9)
    rng = np.random.default_rng(1)
    noise = rng.normal(size=(468, 3))
    assert np.std(rig.target_displacements(noise)) < 0.5 * 1.1 * np.std(noise)
    with pytest.raises(ValueError, match="face: soft must be >= 0, got -1.0"):
        rig.set_soft(-1)


def test_dense_controls_are_capped_on_a_large_target_and_well_spread():
    from o3dface.retarget import DENSE_BUDGET, control_pairs, dense_limit

    assert dense_limit(3000) == DENSE_BUDGET // 3000 > 468 and dense_limit(186_000) == 43
    assert dense_limit(10 ** 9) == 38
    V, c, rig = _canonical_rig(max_dense=100)
    assert rig.deformer.k == 100 and np.array_equal(rig.source_ids[:38], c.source_vertices)
    src, dst = control_pairs(c, "dense", V, 100, rim=0)
    assert np.array_equal(src, rig.source_ids)
    rng = np.random.default_rng(2)
    rand = rng.choice(np.setdiff1d(np.arange(468), c.source_vertices), 62, replace=False)

    def gap(ids):     # the largest distance from a vertex to its nearest control
        return np.min(np.linalg.norm(V[:, None] - V[ids][None], axis=2), axis=1).max()

    assert gap(dst) < gap(np.concatenate([c.target_vertices, rand]))
