"""The panel's actions without a window: .pp import errors, which buttons are live, the
status line, the memory report."""

import numpy as np
import pytest

from o3dface.app.actions import button_states, import_pp, memory_report, wrap_status
from o3dface.app.sources import source_mesh
from o3dface import correspondence as corr, sample
from o3dface.correspondence.session import PickingSession


@pytest.fixture
def session(tmp_path):
    t = sample.load_target("target-a")
    src = source_mesh()
    return PickingSession(corr.new_correspondences(target=(t.V, t.F), source=src), src, (t.V, t.F))


def test_pp_import_problems_are_one_line(session, tmp_path):
    missing = tmp_path / "nope.pp"
    assert import_pp(session, missing) == f"{missing}: no such file"
    bad = tmp_path / "bad.pp"
    bad.write_text("<PickedPoints><point x='1'")
    msg = import_pp(session, bad)
    assert msg.startswith(f"{bad}: not valid XML") and "\n" not in msg
    folder = tmp_path / "dir.pp"
    folder.mkdir()
    msg = import_pp(session, folder)
    assert msg.startswith(str(folder)) and "\n" not in msg
    assert session.n_picked == 0 and not session.can_undo


def test_pp_import_round_trip_says_imported(session, tmp_path):
    from importlib import resources

    t = session.target
    truth = corr.load_correspondences(resources.files("o3dface").joinpath("data", "sample-correspondences-target-a.json"),
                                      target=t)
    other = PickingSession(truth, session.source, t)
    other.export_pp(tmp_path / "a.pp")
    assert import_pp(session, tmp_path / "a.pp") == "imported a.pp"
    assert (session.c.target_vertices == truth.target_vertices).all()
    assert import_pp(session, tmp_path / "a.pp") == "imported a.pp (no change)"


def test_every_enabled_button_can_act(session):
    b = button_states(session)
    assert not any(b[k] for k in ("undo", "redo", "clear", "clear_all", "suggest", "accept", "accept_all"))
    assert b["autofit"] and not button_states(session, autofit_running=True)["autofit"]
    for i, v in zip((0, 10, 24, 29), (10, 500, 1000, 1500)):   # bottom, top, middle, bottom: spread
        session.pick_target(v, i=i)
    session.select(0)
    b = button_states(session)
    assert b["undo"] and b["clear"] and b["clear_all"] and b["suggest"] and not b["accept"]
    session.suggest()
    session.select(20)
    b = button_states(session)
    assert b["accept"] and b["accept_all"] and session.status(20) == "suggested"


def test_status_wraps_and_ends_with_dots():
    text = "auto-suggest needs picks spread over the face: pick one in the top region (brows, eyes) " \
           "and one in the middle region (nose, cheeks); " * 3
    out = wrap_status(text, width=40, lines=3)
    lines = out.split("\n")
    assert len(lines) == 3 and all(len(x) <= 40 for x in lines) and lines[-1].endswith("...")
    assert wrap_status("short") == "short"


def test_memory_report_counts_growth_after_warmup():
    samples = [(t, 400.0 + (t if t < 60 else 60) + 0.01 * max(t - 60, 0)) for t in np.arange(0, 600.1, 5.0)]
    r = memory_report(samples, warmup_s=60)
    assert r["warmup_s"] == 60.0 and r["after_warmup_mb"] == 460.0
    assert r["growth_mb"] == pytest.approx(5.4, abs=0.05) and r["growth_mb_per_min"] == pytest.approx(0.6, abs=0.01)
    short = memory_report([(0.0, 1.0), (5.0, 2.0), (10.0, 4.0)], warmup_s=60)
    assert short["warmup_s"] == 5.0 and short["growth_mb"] == 2.0
    assert memory_report([]) == {"samples": []}
