"""A fitted state saved beside the output and reloaded."""

from dataclasses import replace
from pathlib import Path

import numpy as np

from o3dface.correspondence import load_correspondences
from o3dface.sample import correspondences_path, load_target
from o3dface.target import fitted_path, load_fitted
from o3dface.target.fitted import save_fitted


def test_the_fitted_file_lives_beside_the_output():
    assert fitted_path("out", "head") == Path("out/head/head.correspondences.json")


def test_saved_and_reloaded_only_on_its_own_mesh(tmp_path):
    t = load_target("target-a")
    c = load_correspondences(correspondences_path("target-a"))
    p = save_fitted(tmp_path / "a" / "a.correspondences.json", c, t.V, t.F)
    back = load_fitted(p, t.V, t.F)
    assert np.array_equal(back.target_vertices, c.target_vertices)
    assert load_fitted(p, t.V, t.F, dense=True) is None                  # no dense list: fit again
    assert load_fitted(p, t.V * 1.01, t.F) is None                       # another mesh: fit again
    assert load_fitted(tmp_path / "none.json", t.V, t.F) is None
    tv = c.target_vertices.copy()
    tv[0] = -1
    p2 = save_fitted(tmp_path / "b.json", replace(c, target_vertices=tv), t.V, t.F)
    assert load_fitted(p2, t.V, t.F) is None                             # incomplete: fit again
