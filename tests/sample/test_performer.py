import numpy as np
import pytest

from o3dface.sample import EXPRESSIONS, TARGET_NAMES, load_target
from o3dface.sample.performer import load_performer


def test_performer_is_a_new_identity_with_the_head_parts_the_models_need():
    p = load_performer()
    assert p.identity_seed not in (11, 22)  # the sample targets' seeds
    names = set(p.part_names[i] for i in np.unique(p.parts))
    assert {"face", "head_and_neck", "eyeball_left", "eyeball_right", "mouth_socket"} <= names
    assert p.V.shape[1] == 3 and p.F.max() < len(p.V) and p.colors.shape == (len(p.V), 3)
    assert 150 < np.ptp(p.V[:, 0]) < 300  # mm, a head
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(p.V.astype(np.float32), p.F.astype(np.uint32))
    for t in TARGET_NAMES:  # a different face: the targets' vertices (on their own ICT surface,
        T = load_target(t)  # same frame and units) do not lie on the performer's surface
        d = scene.compute_distance(o3d.core.Tensor(T.V.astype(np.float32))).numpy()
        assert np.median(d) > 1.0, t


def test_expressions_move_the_performer_and_neutral_does_not():
    p = load_performer()
    zero = np.zeros(len(p.all_blendshape_names))
    np.testing.assert_array_equal(p.shape(zero), p.V)
    lm = p.landmarks68
    for expr in EXPRESSIONS:
        moved = np.linalg.norm(p.shape(p.weights(expr)) - p.V, axis=1)
        assert moved.max() > 3.0, expr
        assert np.all(moved[lm[[0, 16]]] < 2.0), expr  # the ears' level of the jaw line barely moves
    jaw = p.shape(p.weights({"jawOpen": 1.0}))
    assert jaw[lm[8], 1] < p.V[lm[8], 1] - 15  # the chin drops
    jaw[0] = 0.0                               # a shape is the caller's own copy ...
    with pytest.raises(ValueError, match="read-only"):
        p.V[0] = 0.0                           # ... the cached performer is shared, so read-only


def test_colours_paint_lips_brows_and_irises_darker_than_skin():
    p = load_performer()
    lm = p.landmarks68
    lum = p.colors.astype(float) @ [0.3, 0.59, 0.11]
    skin = np.median(lum[p.parts == 0])
    near = lambda q: np.argsort(np.linalg.norm(p.V - p.V[q], axis=1))[:20]  # noqa: E731
    assert np.median(lum[near(lm[51])]) < skin - 30   # upper lip
    assert np.median(lum[near(lm[19])]) < skin - 60   # brow
    eye = [i for i, n in enumerate(p.part_names) if n == "eyeball_left"][0]
    ev = np.nonzero(p.parts == eye)[0]
    front = ev[np.argmax(p.V[ev, 2])]
    assert lum[front] < 40                            # the pupil
