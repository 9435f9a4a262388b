"""o3dface.view.take: what the page is told about a take folder."""

import json

import numpy as np
import pytest

from o3dface.view.take import TakeError, describe_take

from .conftest import CUT, SKIPPED, T


def test_describe_fixture_take(take):
    info = describe_take(take)
    assert info["complete"] and info["name"] == "fixture" and info["fps"] == 30.0
    assert info["source"]["glb"] == "source/source.glb" and len(info["source"]["controls"]) == 38
    assert [t["name"] for t in info["targets"]] == ["face"] and len(info["targets"][0]["controls"]) == 38
    f = info["frames"]
    assert len(f["frame"]) == T and f["ok"].count(False) == 1 and f["reason"][SKIPPED] == "no face"
    assert f["flags"][CUT] == "cut" and f["shot"][CUT] == 1 and f["shot"][0] == 0
    # the skipped frame holds the last retargeted one; the rest keep their own key times
    t = np.array(f["anim_t"])
    assert t[SKIPPED] == t[SKIPPED - 1]
    assert np.allclose(t[SKIPPED + 1:], np.arange(SKIPPED + 1, T) / 30.0)
    assert info["control_names"][0] == "chin_bottom" and len(info["control_names"]) == 38
    assert info["notes"] == []


def test_missing_take_and_not_a_take(tmp_path):
    with pytest.raises(TakeError, match="no such take folder"):
        describe_take(tmp_path / "nope")
    with pytest.raises(TakeError, match="not a take"):
        describe_take(tmp_path)


def test_corrupt_run_json(take):
    (take / "run.json").write_text("{not json")
    with pytest.raises(TakeError, match="run.json: not readable JSON"):
        describe_take(take)


def test_a_glb_path_outside_the_take_is_not_offered(take, tmp_path):
    (tmp_path / "outside.glb").write_bytes(b"glTF")
    run = json.loads((take / "run.json").read_text())
    run["targets"] = {"a": {"outputs": ["../outside.glb"]}, "b": {"outputs": ["/etc/passwd.glb"]},
                      "face": {"outputs": ["face/face.glb"]}}
    (take / "run.json").write_text(json.dumps(run))
    info = describe_take(take)
    assert [t["name"] for t in info["targets"]] == ["face"]
    assert any("a: ../outside.glb is missing or outside the take" in n for n in info["notes"])


def test_a_take_still_being_written(tmp_path):
    """A running retarget: no run.json yet, its frames from the saved tracking chunks."""
    part = tmp_path / "t" / ".o3dface-partial"
    part.mkdir(parents=True)
    np.savez(part / "track-0000000.npz", index=np.arange(3), timestamp=np.arange(3) / 30.0,
             ok=np.array([True, False, True]), reason=np.array(["", "no face", ""]),
             video=np.array(json.dumps([{"face_px": 100, "shot": 0, "flags": ""}] * 3)))
    info = describe_take(tmp_path / "t")
    assert not info["complete"] and info["targets"] == [] and info["source"] is None
    assert info["frames"]["ok"] == [True, False, True] and info["frames"]["reason"][1] == "no face"
    assert "still being written" in info["notes"][0]
    np.savez(part / "track-0000003.npz", index=np.arange(3, 5), timestamp=np.arange(3, 5) / 30.0,
             ok=np.array([True, True]), reason=np.array(["", ""]), video=np.array("[]"))
    assert len(describe_take(tmp_path / "t")["frames"]["frame"]) == 5           # new frames appear


def test_an_older_take_without_source(take):
    (take / "view.json").unlink()
    info = describe_take(take)
    assert info["source"] is None and info["targets"][0]["controls"] is None
    assert any("no source/source.glb" in n for n in info["notes"])


def test_frames_the_recording_could_not_give_are_noted(take):
    run = json.loads((take / "run.json").read_text())
    run["frames"] = T + 2                                   # two unreadable frames never reached the tracker
    (take / "run.json").write_text(json.dumps(run))
    assert "2 frames of the recording could not be read" in " ".join(describe_take(take)["notes"])
