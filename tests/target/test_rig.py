"""The controls a target is driven with, and the fit-on-open rule."""

from dataclasses import replace

import numpy as np
import pytest

from o3dface.correspondence import CorrespondenceError, load_correspondences, save_correspondences
from o3dface.mesh import save_mesh
from o3dface.sample import correspondences_path, load_target as load_sample
from o3dface.target import fitted_path, load_target, needs_fit, read_controls, take_controls
from o3dface.target.fitted import save_fitted


def test_the_fit_on_open_rule():
    c = load_correspondences(correspondences_path("target-a"))
    assert needs_fit(None) and needs_fit(None, dense=True)
    assert not needs_fit(c) and needs_fit(c, dense=True)            # the shipped file has no dense list
    assert not needs_fit(replace(c, dense=((0, 1),)), dense=True)
    assert not needs_fit(None, fit=False) and not needs_fit(c, dense=True, fit=False)


def test_a_picked_file_drives_as_it_is(tmp_path):
    t = load_target("target-a")
    c = read_controls(t)
    got, save_to, message = take_controls(t, tmp_path)
    assert got.complete and np.array_equal(got.target_vertices, c.target_vertices)
    assert save_to is None and message is None


def test_an_incomplete_file_and_no_fit_are_refused(tmp_path):
    s = load_sample("target-b")
    path = save_mesh(tmp_path / "head.ply", s.V, s.F)
    c = load_correspondences(correspondences_path("target-b"))
    tv = c.target_vertices.copy()
    tv[:3] = -1
    save_correspondences(tmp_path / "head.correspondences.json", replace(c, target_vertices=tv), target=(s.V, s.F))
    t = load_target(path)
    with pytest.raises(CorrespondenceError, match=r"head\.correspondences\.json: only 35 of 38 points are picked"):
        take_controls(t, tmp_path / "out")
    (tmp_path / "head.correspondences.json").unlink()
    t = load_target(path)
    with pytest.raises(CorrespondenceError, match="head: no correspondence file and --no-fit"):
        take_controls(t, tmp_path / "out", fit=False)


def test_an_earlier_fit_is_used_again_while_it_matches_the_mesh(tmp_path):
    s = load_sample("target-b")
    path = save_mesh(tmp_path / "head.ply", s.V, s.F)
    t = load_target(path)
    assert t.correspondences is None
    saved = fitted_path(tmp_path / "out", "head")
    save_fitted(saved, load_correspondences(correspondences_path("target-b")), t.V, t.F)
    c, save_to, message = take_controls(t, tmp_path / "out")
    assert c.complete and save_to is None and message.startswith(f"head: using {saved} (fitted by an earlier run")
