"""Fit on open without a window (o3dface.app.fit_on_open): which targets are fitted, where the fit is
saved (beside the output, as retarget keeps it; never beside the user's file), and that a
file fitted earlier is used again."""

import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from o3dface.app.autofit import apply_fit_result
from o3dface.app.fit_on_open import keep_fit, needs_fit, targets_to_fit
from o3dface.app.model import AppModel
from o3dface import correspondence as corr
from o3dface.target.fitted import fitted_path

ASSETS = Path(__file__).resolve().parents[1] / "assets"


def _model(folder, with_file=False):
    shutil.copy(ASSETS / "ict_character.glb", folder / "ict_character.glb")
    if with_file:
        shutil.copy(ASSETS / "ict_character.correspondences.json", folder / "ict_character.correspondences.json")
    return AppModel.from_args([folder / "ict_character.glb"])


def _fit_of(t, drop=()):
    """A FitResult-like object: the shipped picks as the 'fit', points in `drop` unplaced."""
    c = corr.load_correspondences(ASSETS / "ict_character.correspondences.json", target=(t.V, t.F))
    tv = np.asarray(c.target_vertices).copy()
    tv[list(drop)] = -1
    fitted = corr.new_correspondences(target=(t.V, t.F), source=t.session.source)
    for i, v in enumerate(tv):
        if v >= 0:
            fitted = fitted.with_target(i, int(v))
    return SimpleNamespace(correspondences=fitted, confidence=np.full(38, 0.9), forward=np.array([0, 0, 1.0]),
                           up=np.array([0, 1.0, 0]), dense=None)


def test_a_file_without_correspondences_is_fitted_and_saved_beside_the_output(tmp_path):
    m = _model(tmp_path)
    out = tmp_path / "out"
    t = m.targets[0]
    assert needs_fit(t)
    queue, lines = targets_to_fit(m, out)
    assert queue == [t] and lines == []
    want = fitted_path(out, "ict_character")
    assert t.path == want and t.session.autosave_path.parent == want.parent     # no file beside the input
    apply_fit_result(t, _fit_of(t))
    line = keep_fit(t, out, "ignored")
    assert line.startswith("ict_character: no correspondence file: fitted automatically (38 / 38), saved to "
                           f"{want};"), line
    assert t.session.n_picked == 38 and not t.session.suggested                  # accepted: the rig builds
    saved = corr.load_correspondences(want, target=(t.V, t.F))
    assert saved.complete and list(saved.target_vertices) == list(t.session.c.target_vertices)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ict_character.glb", "out"]
    # retarget with the same --out takes the app's fit (and the app takes retarget's): one place
    from o3dface.target import load_target, take_controls

    c, again, msg = take_controls(load_target(tmp_path / "ict_character.glb"), out)
    assert again is None and msg == f"ict_character: using {want} (fitted by an earlier run; delete it to fit again)"
    assert list(c.target_vertices) == list(saved.target_vertices)
    # opened again: the fitted file is used, nothing is queued
    m2 = AppModel.from_args([tmp_path / "ict_character.glb"])
    queue, lines = targets_to_fit(m2, out)
    assert queue == [] and lines == [f"ict_character: using {want} (fitted when it was first opened; delete it "
                                     "to fit again)"]
    assert m2.targets[0].session.n_picked == 38 and m2.targets[0].path == want


def test_an_incomplete_fit_stays_suggestions_and_is_not_saved(tmp_path):
    m = _model(tmp_path)
    out = tmp_path / "out"
    t = m.targets[0]
    targets_to_fit(m, out)
    apply_fit_result(t, _fit_of(t, drop=(3, 7)))
    line = keep_fit(t, out, "ignored")
    assert "placed 36 / 38" in line and "pick the rest" in line, line
    assert len(t.session.suggested) == 36 and not fitted_path(out, "ict_character").exists()
    assert keep_fit(t, out, "Auto-fit failed: no face") == "ict_character: no correspondence file: the automatic " \
        "fit placed 36 / 38; accept or re-pick the pale suggestions and pick the rest"


def test_a_failed_fit_says_its_own_line(tmp_path):
    m = _model(tmp_path)
    t = m.targets[0]
    targets_to_fit(m, tmp_path / "out")
    assert keep_fit(t, tmp_path / "out", "no face found: pick 4 points") == "no face found: pick 4 points"


def test_targets_with_their_own_file_or_samples_are_not_fitted(tmp_path):
    m = _model(tmp_path, with_file=True)
    assert not needs_fit(m.targets[0]) and targets_to_fit(m, tmp_path / "out") == ([], [])
    samples = AppModel.from_args([], picks_dir=tmp_path / "picks")
    assert targets_to_fit(samples, tmp_path / "out") == ([], [])


def test_a_stale_fitted_file_for_another_mesh_is_fitted_again(tmp_path):
    m = _model(tmp_path)
    out = tmp_path / "out"
    want = fitted_path(out, "ict_character")
    want.parent.mkdir(parents=True)
    shutil.copy(ASSETS / "target_b_strips.correspondences.json", want)          # made for another mesh
    queue, lines = targets_to_fit(m, out)
    assert queue == [m.targets[0]] and len(lines) == 1 and "is not for this mesh" in lines[0], lines


def test_a_correspondence_file_named_but_missing_is_where_the_fit_goes(tmp_path):
    shutil.copy(ASSETS / "ict_character.glb", tmp_path / "ict_character.glb")
    mine = tmp_path / "picks" / "mine.json"
    m = AppModel.from_args([tmp_path / "ict_character.glb"], [mine])
    t = m.targets[0]
    queue, _ = targets_to_fit(m, tmp_path / "out")
    assert queue == [t] and t.path == mine
    apply_fit_result(t, _fit_of(t))
    assert f"saved to {mine};" in keep_fit(t, tmp_path / "out", "ignored")
    assert corr.load_correspondences(mine, target=(t.V, t.F)).complete and not (tmp_path / "out").exists()
