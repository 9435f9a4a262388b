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
