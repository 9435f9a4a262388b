import numpy as np
import pytest

from o3dface.deform import DeformError, make_deformer
from o3dface.mesh.graph import unique_edges
from o3dface.deform.regions import blend_weights, default_regions
from o3dface.sample import EXPRESSIONS, TARGET_NAMES, load_target


def _border_strain(V, F, labels, U):
    """max over edges joining two regions of |u_i - u_j| / |v_i - v_j|."""
    E = unique_edges(F, len(V))
    B = E[labels[E[:, 0]] != labels[E[:, 1]]]
    return (np.linalg.norm(U[B[:, 0]] - U[B[:, 1]], axis=1) / np.linalg.norm(V[B[:, 0]] - V[B[:, 1]], axis=1)).max()


@pytest.mark.parametrize("target", TARGET_NAMES)
def test_smooth_blend_has_no_seam_and_hard_split_tears(target):
    from importlib import resources

    from o3dface.correspondence import load_correspondences

    t = load_target(target)
    c = load_correspondences(resources.files("o3dface").joinpath(f"data/sample-correspondences-{target}.json")).target_vertices
    glob = make_deformer("rbf", t.V, t.F, c)
    smooth = make_deformer("rbf-regions", t.V, t.F, c, regions=t.regions)
    hard = make_deformer("rbf-regions", t.V, t.F, c, regions=t.regions, blend="none")
    for expr in EXPRESSIONS:
        D = (t.expression(expr) - t.V)[c]
        g, s, h = (_border_strain(t.V, t.F, t.regions, d(D) - t.V) for d in (glob, smooth, hard))
        assert s <= g, (expr, s, g)
        assert h >= 2 * g, (expr, h, g)


def test_blend_weights_are_a_smooth_partition_of_unity(face):
    t, _ = face
    W = blend_weights(t.V, t.F, t.regions, overlap=25.0)
    assert W.shape == (len(t.V), 3)
    np.testing.assert_allclose(W.sum(axis=1), 1.0)
    assert (W >= 0).all()
    own = W[np.arange(len(t.V)), t.regions]
    assert np.median(own) == 1.0 and own.min() >= 1 / 3  # far from borders: own region only
    # Lipschitz across every edge: slope at most the smoothstep's 1.5 / overlap (hard split: a step of 1)
    E = unique_edges(t.F, len(t.V))
    slope = np.abs(W[E[:, 0]] - W[E[:, 1]]).max(axis=1) / np.linalg.norm(t.V[E[:, 0]] - t.V[E[:, 1]], axis=1)
    assert slope.max() <= 1.5 / 25.0
    wide = blend_weights(t.V, t.F, t.regions, overlap=50.0)
    assert (wide[np.arange(len(t.V)), t.regions] < 1).sum() > (own < 1).sum()


def test_default_regions_split_the_controls_into_height_thirds(face):
    t, c = face
    lab = default_regions(t.V, c)
    counts = np.bincount(lab[c], minlength=3)
    assert counts.tolist() == [12, 13, 13]
    y = t.V[:, 1]
    assert y[lab == 0].min() > y[lab == 1].max() > y[lab == 1].min() > y[lab == 2].max()
    d = make_deformer("rbf-regions", t.V, t.F, c)
    assert d.options["regions"] == "height split" and np.array_equal(d.labels, lab)


def test_regions_that_cannot_be_used(face):
    t, c = face
    with pytest.raises(DeformError) as e:
        make_deformer("rbf-regions", t.V, t.F, c, regions=t.regions[:-1])
    assert str(e.value) == f"rbf-regions: regions must have shape ({len(t.V)},), one label per vertex, got ({len(t.V) - 1},)"
    with pytest.raises(DeformError) as e:
        make_deformer("rbf-regions", t.V, t.F, c, regions=t.regions + 1)
    assert str(e.value) == "rbf-regions: regions must be 0 top, 1 middle or 2 bottom, got labels 1..3"
    lab = t.regions.copy()
    lab[c[lab[c] == 1]] = 0  # no control left in the middle region
    with pytest.raises(DeformError) as e:
        make_deformer("rbf-regions", t.V, t.F, c, regions=lab)
    assert str(e.value) == "rbf-regions: region 'middle' has no controls"


def test_hard_split_moves_each_region_by_its_own_controls_only(face):
    t, c = face
    d = make_deformer("rbf-regions", t.V, t.F, c, regions=t.regions, blend="none")
    D = np.zeros((len(c), 3))
    D[t.regions[c] == 0] = [0, 5.0, 0]  # move only the top controls
    U = d(D) - t.V
    assert np.abs(U[t.regions != 0]).max() == 0.0
    assert np.abs(U[t.regions == 0]).max() > 1.0
