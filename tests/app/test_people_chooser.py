"""The app's People section (o3dface/app/people_chooser.py, issue 20 item 2), without a window:
the list of `o3dface faces` shows once the tracked source has looked, P1 marked 'performer',
and choosing P2 restarts the tracked source following the other person, from the first frame,
with no second scan."""

import time

import pytest
from test_retarget_app import display

from o3dface.app.people_chooser import PeopleChoice

__all__ = ["display"]        # the Xvfb fixture, shared with test_retarget_app


def _wait(rec, n, limit=300):
    t0 = time.time()
    while rec.available < n and not rec.done and time.time() - t0 < limit:
        time.sleep(0.2)


@pytest.fixture(scope="module")
def two_shot(videos, tmp_path_factory):
    """30 frames of the 'turns' clip's two-shot: the astronaut talks on the left, hopper is
    silent on the right (scripts/people_clips.py)."""
    pytest.importorskip("matplotlib")
    import people_clips as pc

    video, _ = pc.make_people_clip("turns", 90, [videos.sample_colour_frames(frames=1)[0]])
    path = tmp_path_factory.mktemp("people") / "two-shot.avi"
    videos.write_video(path, video[:30])
    return str(path)


def test_the_list_shows_on_open_and_a_click_follows_the_other_person(two_shot, monkeypatch):
    from o3dface.app.people_chooser import has_people
    from o3dface.app.sources import TrackedRecording
    from o3dface.tracking import people

    rec = TrackedRecording(two_shot).start()
    c = PeopleChoice(rec)
    assert has_people(rec)                                  # a video: the panel has a People section
    t0 = time.time()
    while not c.poll() and time.time() - t0 < 300:
        time.sleep(0.2)
    assert c.looked and rec.error is None
    _wait(rec, 30)
    assert rec.done and rec.tracker.performer.centre[0] < 320      # the astronaut, on the left
    # (the tracker's DNN models are shared: one tracker at a time, as in the app)
    # the same list `o3dface faces` prints (people_in), P1 the talking astronaut, followed
    assert [p.summary() for p in c.people] == [p.summary() for p in people.people_in(two_shot)]
    assert [p.id for p in c.people] == ["P1", "P2"] and c.followed == "P1"
    rows = c.rows()
    assert rows[0] == f"P1  {c.people[0].seconds:.1f} s  shots 0  performer" and not rows[1].endswith("performer")
    assert c.label() == "2 people found; click one to follow"
    assert not c.poll()                                     # the list arrives once

    def no_scan(*a, **k):
        raise AssertionError("the people are known: no second scan")
    monkeypatch.setattr(people, "people_in", no_scan)
    new, msg = c.choose(1)
    assert msg == "following P2: tracking restarted from the first frame (the tracker follows one person from the start)"
    assert new is c.player and new is not rec and new.face == "P2" and rec._stop.is_set() and not rec._thread.is_alive()
    _wait(new, 30)
    assert new.error is None and new.available == 30 and new.people == c.people
    assert new.tracker.performer.centre[0] > 320            # hopper, on the right
    assert sum(new.frame(i).head is not None for i in range(30)) >= 28
    assert c.followed == "P2" and c.rows()[1].endswith("performer") and not c.rows()[0].endswith("performer")
    assert c.label() == "following P2, tracked again from the first frame"
    assert c.choose(1) == (None, "P2 is already the performer")
    assert c.choose(2) == (None, "choose a person of the list")
    new.close()


class _Fake:
    path, face, fps, done = "clip.avi", None, 30.0, False

    def __init__(self, people=(), available=0):
        self.people, self.available, self.closed = list(people), available, False

    def close(self):
        self.closed = True


def test_no_list_where_nothing_was_looked_for_and_a_failed_restart_keeps_the_player():
    from o3dface.app.people_chooser import has_people
    from o3dface.app.sources import ExpressionSource

    still = ExpressionSource.__new__(ExpressionSource)
    assert PeopleChoice(still).label() == "no tracked recording" and not has_people(still)
    fake = _Fake()
    assert not has_people(fake)                              # not a video, no --face: no section
    fake.face = "P2"
    assert has_people(fake)
    fake.face = None
    c = PeopleChoice(fake)
    assert not c.poll() and c.label() == "looking for the people in the clip ..."
    fake.available = 3                                       # frames came and nobody was listed
    assert c.poll() and c.rows() == [] and c.followed is None
    assert c.label() == "no list here (not a video, or no face found)"

    class P:
        def __init__(self, i):
            self.id, self.seconds, self.shots = f"P{i}", 1.0, [0]

    def fails(path, face, found):
        raise ValueError("clip.avi: cannot be opened\nmore")
    fake = _Fake([P(1), P(2)], 0)
    c = PeopleChoice(fake, make=fails)
    assert c.poll() and c.rows() == ["P1  1.0 s  shots 0  performer", "P2  1.0 s  shots 0"]
    assert c.choose(1) == (None, "cannot follow P2: clip.avi: cannot be opened") and c.player is fake and fake.closed


@pytest.mark.gui
def test_the_window_lists_the_people_and_a_click_follows_p2(display, two_shot, tmp_path):
    """The real window under Xvfb: the People section lists P1 (performer) and P2 on open; a
    click on P2's row restarts the tracked source following P2. Screenshots in artifacts/gui/."""
    import os
    import subprocess
    import sys

    from o3dface.app.people_chooser import ROWS
    from test_retarget_app import _click_until, _pythonpath, _shot, _stop, _wait, _window_origin

    state = tmp_path / "state.json"
    env = {**os.environ, "PYTHONPATH": _pythonpath(), "DISPLAY": display, "O3DFACE_APP_STATE": str(state),
           "O3DFACE_CACHE": str(tmp_path / "cache"), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    log = open(tmp_path / "app.log", "w")
    app = subprocess.Popen([sys.executable, "-m", "o3dface", "app", "--recording", two_shot, "--paused",
                            "--size", "1280x800", "--out", str(tmp_path / "out")],
                           env=env, cwd=tmp_path, stdout=log, stderr=log)
    try:
        s = _wait(state, lambda s: s["frames_shown"] >= 1 and len(s["people"]["rows"]) == 2, 180, "the people list")
        p = s["people"]
        assert p["followed"] == "P1" and p["face"] is None and p["label"] == "2 people found; click one to follow"
        assert p["rows"][0].startswith("P1  ") and p["rows"][0].endswith("  performer")
        assert p["rows"][1].startswith("P2  ") and "performer" not in p["rows"][1]
        assert p["performer_x"] < 320                         # the astronaut, on the left
        ox, oy = _window_origin(display)
        time.sleep(2.0)
        _shot(display, "50-people-on-open.png")
        x, y, w, h = p["rect"]
        row_h = h / ROWS                    # the list is ROWS rows high, P2 the second
        s = _click_until(display, ox + x + w / 3, oy + y + row_h * 1.5, state,
                         lambda s: s["people"]["followed"] == "P2", "P2 followed")
        assert s["people"]["face"] == "P2" and s["people"]["rows"][1].endswith("  performer")
        assert s["people"]["label"] == "following P2, tracked again from the first frame"
        assert s["message"].startswith("following P2: tracking restarted from the first frame"), s["message"]
        x, y, w, h = s["widgets"]["play"]                    # play: the state follows the shown frames
        s = _click_until(display, ox + x + w / 2, oy + y + h / 2, state, lambda s: s["frames_shown"] > 3, "playing")
        s = _wait(state, lambda s: s["available"] == 30 and s["people"]["performer_x"] is not None, 120,
                  "the clip tracked again")
        assert s["people"]["performer_x"] > 320, "not following P2 (hopper, on the right)"
        time.sleep(2.0)
        _shot(display, "51-people-p2-followed.png")
    finally:
        _stop(app, log)
    print((tmp_path / "app.log").read_text()[-2000:])
