"""PickingSession (undo/redo, suggest, autosave, files) and PlaybackClock, without a window."""

import json
import os
import time
from importlib import resources

import numpy as np
import pytest

from o3dface.app.sources import source_mesh
from o3dface import correspondence as corr, sample
from o3dface.correspondence.session import PickingSession, PlaybackClock, autosave_path_for


@pytest.fixture(scope="module")
def meshes():
    t = sample.load_target("target-a")
    return source_mesh(), (t.V, t.F)


@pytest.fixture(scope="module")
def truth(meshes):
    path = resources.files("o3dface").joinpath("data", "sample-correspondences-target-a.json")
    return corr.load_correspondences(path, target=meshes[1])


@pytest.fixture
def session(meshes, tmp_path):
    src, tgt = meshes
    return PickingSession(corr.new_correspondences(target=tgt, source=src), src, tgt,
                          autosave_path=tmp_path / "work.autosave.json")


def test_pick_progress_status_and_next(session):
    assert session.progress == "0 / 38" and session.status(0) == "unpicked"
    session.select("nose_tip")
    session.pick_target(100)
    assert session.status("nose_tip") == "picked" and session.progress == "1 / 38"
    assert session.c.target_vertices[session.c.index("nose_tip")] == 100
    j = session.select_next_unpicked()
    assert j != session.c.index("nose_tip") and session.status(j) == "unpicked"


def test_a_vertex_moves_from_one_point_to_another(session):
    session.pick_target(7, i=0)
    session.pick_target(7, i=1)
    assert session.c.target_vertices[:2].tolist() == [-1, 7]


def test_undo_redo_and_a_new_edit_drops_the_redo(session):
    session.pick_target(10, i=0)
    session.pick_target(11, i=1)
    session.clear(0)
    assert session.c.target_vertices[:2].tolist() == [-1, 11]
    assert session.undo() and session.c.target_vertices[:2].tolist() == [10, 11]
    assert session.undo() and session.c.target_vertices[:2].tolist() == [10, -1]
    assert session.redo() and session.c.target_vertices[:2].tolist() == [10, 11]
    session.pick_target(12, i=2)
    assert not session.can_redo and not session.redo()
    while session.undo():
        pass
    assert session.c.n_picked == 0 and not session.can_undo


def test_each_undo_and_redo_selects_the_point_it_changes(session):
    session.pick_target(10, i=3)
    session.pick_target(11, i=7)
    session.select(20)                       # the user has moved on
    assert session.changed_by_undo() == [7]
    assert session.undo() and session.selected == 7 and session.status(7) == "unpicked"
    session.select(0)
    assert session.undo() and session.selected == 3 and session.status(3) == "unpicked"
    assert session.redo() and session.selected == 3 and session.c.target_vertices[3] == 10
    assert session.changed_by_undo() == [3]


def test_a_step_that_changes_nothing_is_not_an_undo_step(session):
    session.pick_target(10, i=0)
    assert not session.pick_target(10, i=0)  # the same vertex again
    assert not session.accept(0)             # not a suggestion
    assert session.undo() and not session.can_undo


def test_apply_fit_suggests_the_unpicked_and_keeps_hand_picks(session, truth):
    session.pick_target(int(truth.target_vertices[5]) + 1, i=5)   # a hand pick the fit disagrees with
    fitted = truth.with_target(9, -1)                                # the fit could not place point 9
    n = session.apply_fit(fitted)
    assert n == 36
    assert session.c.target_vertices[5] == truth.target_vertices[5] + 1 and session.status(5) == "picked"
    assert session.status(9) == "unpicked"
    assert all(session.status(i) == "suggested" for i in range(38) if i not in (5, 9))
    assert len(set(session.c.target_vertices[session.c.target_vertices >= 0].tolist())) == 37   # no vertex twice
    assert session.undo() and session.n_picked == 1 and not session.suggested   # one step


def test_apply_fit_refuses_another_preset(session, truth):
    from dataclasses import replace

    other = replace(truth, names=tuple(truth.names[:-1]) + ("x",))
    with pytest.raises(corr.CorrespondenceError, match="other control points"):
        session.apply_fit(other)


def test_pick_source_and_out_of_range(session):
    session.pick_source(5, i=3)
    assert session.c.source_vertices[3] == 5
    with pytest.raises(corr.CorrespondenceError, match=r"target vertex 99999 is out of range \(0..2993\)"):
        session.pick_target(99999)
    with pytest.raises(corr.CorrespondenceError, match=r"source vertex 468 is out of range \(0..467\)"):
        session.pick_source(468)


def test_every_change_autosaves_atomically_and_reopens(session, meshes, tmp_path):
    src, tgt = meshes
    session.pick_target(42, i=0)
    doc = json.loads((tmp_path / "work.autosave.json").read_text())
    assert doc["points"][0]["target_vertex"] == 42
    session.clear(0)
    doc = json.loads((tmp_path / "work.autosave.json").read_text())
    assert doc["points"][0]["target_vertex"] is None
    assert [p.name for p in tmp_path.iterdir()] == ["work.autosave.json"]   # no temp files left


def test_suggest_from_a_few_pairs_then_accept(session, truth):
    anchors = ["nose_tip", "eye_outer_l", "eye_outer_r", "mouth_corner_l", "mouth_corner_r", "chin_bottom"]
    anchors = [a for a in anchors if a in truth.names]
    assert len(anchors) >= 5, truth.names
    for a in anchors:
        session.pick_target(truth.target_vertices[truth.index(a)], i=a)
    with pytest.raises(corr.CorrespondenceError):
        PickingSession(corr.new_correspondences(), session.source, session.target).suggest()
    n = session.suggest()
    assert n == 38 - len(anchors)
    assert session.c.complete and session.progress == f"{len(anchors)} / 38"
    assert all(session.status(a) == "picked" for a in anchors)
    others = [i for i in range(38) if session.c.names[i] not in anchors]
    assert all(session.status(i) == "suggested" for i in others)
    # suggestions land near the hand-made sample picks (median under 8 mm on a 150 mm face)
    V = session.target[0]
    err = np.linalg.norm(V[session.c.target_vertices[others]] - V[truth.target_vertices[others]], axis=1)
    assert np.median(err) < 8.0, np.median(err)
    session.accept(others[0])
    assert session.status(others[0]) == "picked"
    session.pick_target(truth.target_vertices[others[1]], i=others[1])
    assert session.status(others[1]) == "picked"
    session.accept_all()
    assert session.progress == "38 / 38"
    session.undo()
    assert session.status(others[2]) == "suggested"


def test_save_load_round_trip_keeps_suggestions(session, meshes, truth, tmp_path):
    src, tgt = meshes
    for a in ("chin_bottom", "mouth_corner_l", "nose_tip", "cheek_r", "eye_outer_l", "brow_top_r"):  # spread
        session.pick_target(truth.target_vertices[truth.index(a)], i=a)
    session.suggest()
    session.save(tmp_path / "mine.json")
    assert session.autosave_path == tmp_path / "mine.autosave.json" and not session.dirty
    s2, note = PickingSession.open(tmp_path / "mine.json", src, tgt)
    assert note is None
    assert s2.c == session.c and s2.suggested == session.suggested
    doc = json.loads((tmp_path / "mine.json").read_text())
    assert doc["points"][0]["target_position"] == pytest.approx(tgt[0][session.c.target_vertices[0]].tolist(), abs=1e-5)


def test_open_restores_a_newer_autosave_and_says_so(meshes, truth, tmp_path):
    src, tgt = meshes
    path = tmp_path / "picks.json"
    corr.save_correspondences(path, truth, source=src, target=tgt)
    s, note = PickingSession.open(path, src, tgt)
    s.clear(0)                                       # an unsaved edit: only in the autosave
    past = time.time() - 60
    os.utime(path, (past, past))
    s2, note = PickingSession.open(path, src, tgt)
    assert note == "restored unsaved picks from picks.autosave.json (37 / 38 picked)"
    assert s2.c.target_vertices[0] == -1 and s2.dirty
    # an older autosave is ignored
    os.utime(autosave_path_for(path), (past - 60, past - 60))
    s3, note = PickingSession.open(path, src, tgt)
    assert note is None and s3.c == truth


def test_load_refuses_a_file_for_another_target(session, meshes, tmp_path):
    src, _ = meshes
    b = sample.load_target("target-b")
    path = resources.files("o3dface").joinpath("data", "sample-correspondences-target-b.json")
    with pytest.raises(corr.CorrespondenceError, match="made for another target mesh"):
        session.load(path)
    assert session.c.n_picked == 0


def test_pp_import_export_through_the_session(session, truth, tmp_path):
    for a in truth.names[:3]:
        session.pick_target(truth.target_vertices[truth.index(a)], i=a)
    session.export_pp(tmp_path / "t.pp")
    session.clear_all()
    assert session.c.n_picked == 0
    session.import_pp(tmp_path / "t.pp")
    np.testing.assert_array_equal(session.c.target_vertices[:3], truth.target_vertices[[truth.index(a) for a in truth.names[:3]]])


class FakeTime:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_clock_plays_at_the_recording_rate_and_loops():
    ft = FakeTime()
    c = PlaybackClock(10, fps=20, loop=True, clock=ft)
    assert c.frame == 0 and not c.playing
    c.play()
    ft.t += 0.26                      # 5.2 frames at 20 fps
    assert c.frame == 5
    ft.t += 0.5                       # 15.2 -> wraps to 5
    assert c.frame == 5
    c.pause()
    ft.t += 10
    assert c.frame == 5 and not c.playing


def test_clock_step_seek_clamp_and_stop_at_end():
    ft = FakeTime()
    c = PlaybackClock(10, fps=10, loop=False, clock=ft)
    assert c.step(3) == 3 and c.step(-5) == 0 and c.seek(42) == 9
    c.play()                          # at the end with no loop: starts over
    assert c.frame == 0
    ft.t += 5.0
    assert c.frame == 9 and not c.playing
    c.loop = True
    assert c.step(1) == 0
    c.seek(4)
    c.set_available(3)                # fewer frames now: clamp
    assert c.frame == 2
    with pytest.raises(ValueError, match="fps must be > 0, got 0"):
        PlaybackClock(3, 0)
