import numpy as np

import o3dface.deform.base as base
from o3dface.deform import make_deformer


def test_a_big_response_is_stored_sparse_within_its_reported_error(face, monkeypatch):
    t, c = face
    D = (t.expression("surprise") - t.V)[c]
    dense = make_deformer("laplacian", t.V, t.F, c)
    monkeypatch.setattr(base, "SPARSE_ENTRIES", 1000)
    sparse = make_deformer("laplacian", t.V, t.F, c)
    assert sparse._RS is not None and dense._RS is None and 0 < sparse.info["sparse_fill"] < 1
    err = np.abs(sparse(D) - dense(D)).max()
    assert 0 < err <= sparse.info["sparse_error"] * np.abs(D).max() * np.sqrt(3) + 1e-4
    assert sparse.response.shape == dense.response.shape
    assert np.array_equal(sparse(np.zeros_like(D)), t.V)
