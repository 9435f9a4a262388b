"""One contract test over every registered deformer (and its main variants)."""

import threading

import numpy as np
import pytest

from o3dface.deform import DEFORMERS, DeformError, make_deformer

# (name, options, reproduces a rigid translation of all controls exactly: everywhere without
# fall-off, where the fall-off leaves the field whole with it)
VARIANTS = [
    ("rbf", {}, False), ("rbf-regions", {}, False), ("laplacian", {}, False),
    ("rbf", {"falloff": "none"}, False), ("rbf", {"affine": True}, True),
    ("rbf", {"kernel": "thin-plate"}, True), ("rbf", {"kernel": "multiquadric", "sigma": 10.0}, True),
    ("rbf", {"sigma": 30.0, "mouth": "auto"}, False),
    ("rbf-regions", {"blend": "none"}, False), ("rbf-regions", {"falloff": "none"}, False),
    ("laplacian", {"hard": True}, False), ("laplacian", {"weights": "uniform"}, False),
    ("laplacian", {"weights": "cotan"}, False), ("laplacian", {"mouth": "auto"}, False),
    ("laplacian", {"falloff": "none", "anchors": np.array([0, 1, 2])}, False),
]
IDS = [f"{n}-{','.join(f'{k}={v}' for k, v in o.items()) or 'default'}" for n, o, _ in VARIANTS]


def test_every_registered_name_is_covered():
    assert {v[0] for v in VARIANTS} == set(DEFORMERS)


def test_registry_names_exactly():
    assert list(DEFORMERS) == ["rbf", "rbf-regions", "laplacian"]


def test_unknown_name_lists_known():
    with pytest.raises(ValueError) as e:
        make_deformer("arap", np.eye(3), [[0, 1, 2]], [0, 1, 2, 3])
    assert str(e.value) == "unknown method 'arap'; known: laplacian, rbf, rbf-regions"
    assert isinstance(e.value, DeformError)


def _motion(face, seed=0):
    t, c = face
    D = (t.expression("happy") - t.V)[c]
    return D + np.random.default_rng(seed).normal(0, 0.5, D.shape)


@pytest.fixture(scope="module", params=VARIANTS, ids=IDS)
def built(request, face):
    t, c = face
    name, opts, translates = request.param
    d = make_deformer(name, t.V, t.F, c, **opts)
    d.translates = translates
    return name, opts, d


def test_attributes(built, face):
    t, c = face
    name, opts, d = built
    assert d.name == name
    assert np.array_equal(d.rest, t.V) and np.array_equal(d.controls, c)
    assert d.response.shape == (len(t.V), len(c)) and d.response.dtype == np.float32
    assert d.options["unit"] == 1.0
    for key, value in opts.items():
        if key == "anchors" and not isinstance(value, str):
            assert d.options[key] == f"{len(value)} vertices"
        else:
            assert d.options[key] == value
    assert not d.rest.flags.writeable and not d.response.flags.writeable


def test_zero_displacement_is_rest(built, face):
    t, c = face
    out = built[2](np.zeros((len(c), 3)))
    assert out.shape == t.V.shape and out.dtype == np.float64
    assert np.array_equal(out, t.V)


def test_controls_land_on_targets(built, face):
    t, c = face
    d = built[2]
    D = _motion(face)
    D_before = D.copy()
    out = d(D)
    assert np.array_equal(D, D_before)  # input not mutated
    err = np.linalg.norm(out[c] - (t.V[c] + D), axis=1).max()
    scale = np.linalg.norm(D, axis=1).max()
    if d.control_tolerance == 0.0:
        assert err <= 1e-9 * scale
    else:
        assert 0 < d.control_tolerance <= 0.01
        assert err <= d.control_tolerance * scale + 1e-5 * scale
    assert np.isfinite(out).all()


def test_frame_equals_response_product(built, face):
    t, c = face
    d = built[2]
    D = _motion(face, 1)
    R = d.response.astype(np.float64)
    expected = t.V + R @ D
    # float32 product: rounding error bounded by a few ulps of sum_j |R_ij| |d_j|
    bound = 4 * np.finfo(np.float32).eps * (np.abs(R) @ np.abs(D)).max() + 1e-9
    assert np.abs(d(D) - expected).max() <= bound


def test_translation_moves_the_whole_mesh(built, face):
    t, c = face
    name, opts, d = built
    shift = np.array([3.0, -2.0, 5.0])
    out = d(np.tile(shift, (len(c), 1)))
    if d.options["falloff"] == "none":
        whole = np.ones(len(t.V), bool)
    else:   # the far mesh fades to rest exactly; inside the controls' region the field is whole
        from o3dface.deform.falloff import falloff_distances

        dist, d1 = falloff_distances(t.V, t.F, c, 1.0)
        assert (dist > d1).sum() > 50 and np.array_equal(out[dist > d1], t.V[dist > d1])
        whole = dist <= 0
        assert whole.sum() > 1000
        if d.region is not None:
            assert np.array_equal(d.region, whole)
    moved = np.abs(out[whole] - (t.V[whole] + shift)).max()
    if d.translates or d.region is not None:
        assert moved < 1e-4
    elif name == "rbf" and opts == {"falloff": "none"}:  # the paper's RBF without affine term does not translate
        assert moved > 0.1


def test_same_result_in_mm_and_m(built, face):
    t, c = face
    name, opts, _ = built
    if name == "rbf-regions":
        opts = {**opts, "regions": t.regions}
    d_mm = make_deformer(name, t.V, t.F, c, **opts)
    d_m = make_deformer(name, t.V / 1000.0, t.F, c, **opts)
    assert d_m.options["unit"] == 1000.0
    D = _motion(face, 2)
    scale = (np.abs(d_mm.response.astype(np.float64)) @ np.abs(D)).max()  # float32 rounding scale
    assert np.abs(d_m(D / 1000.0) * 1000.0 - d_mm(D)).max() <= 2e-6 * scale + 1e-9


def test_thread_calls_match_serial(built, face):
    d = built[2]
    Ds = [_motion(face, s) for s in range(8)]
    serial = [d(D) for D in Ds]
    results = [None] * len(Ds)

    def work(i):
        for _ in range(5):
            results[i] = d(Ds[i])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(Ds))]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for a, b in zip(results, serial):
        assert np.array_equal(a, b)


def test_open_boundary_behaves(built, grid):
    V, F, c = grid
    name, opts, _ = built
    d = make_deformer(name, V, F, c, **opts)
    D = np.random.default_rng(3).normal(0, 5.0, (len(c), 3))
    out = d(D)
    assert np.isfinite(out).all()
    # no collapse: the deformed patch keeps most of its extent
    assert np.ptp(out[:, 0]) > 0.8 * np.ptp(V[:, 0]) and np.ptp(out[:, 1]) > 0.8 * np.ptp(V[:, 1])


@pytest.mark.parametrize("name", list(DEFORMERS))
def test_option_tables_for_choosers_match_what_is_accepted(name, grid):
    V, F, c = grid
    cls = DEFORMERS[name]
    assert set(cls.DEFAULTS) == set(cls.OPTIONS)
    d = make_deformer(name, V, F, c, **{k: v for k, v in cls.DEFAULTS.items() if v is not None})
    for option, choices in cls.CHOICES.items():
        assert d.options[option] == cls.DEFAULTS[option] and cls.DEFAULTS[option] in choices
        for value in choices:
            make_deformer(name, V, F, c, **{option: value})


@pytest.mark.parametrize("name", list(DEFORMERS))
def test_degenerate_triangles_and_isolated_vertices_never_give_nan(name, grid):
    V, F, c = grid
    n = len(V)
    Vd = np.vstack([V, V[20], (V[0] + V[1]) / 2, [[999.0, 0, 0]]])  # duplicate, collinear, isolated
    Fd = np.vstack([F, [[20, 21, n]], [[0, 1, n + 1]], [[5, 5, 6]]])  # zero-length edges, zero angles
    d = make_deformer(name, Vd, Fd, c, unit=1.0)
    D = np.random.default_rng(5).normal(0, 4, (len(c), 3))
    out = d(D)
    assert np.isfinite(out).all() and np.isfinite(d.response).all()
    np.testing.assert_allclose(out[c], Vd[c] + D, atol=d.control_tolerance * np.abs(D).max() * 2 + 1e-9)


def test_default_is_a_registered_method_with_accepted_options(face):
    from o3dface.deform import DEFAULT, make_default

    name, options = DEFAULT
    assert name in DEFORMERS and set(options) <= set(DEFORMERS[name].OPTIONS)
    t, c = face
    d = make_default(t.V, t.F, c)
    assert d.name == name and all(d.options[k] == v for k, v in options.items())
