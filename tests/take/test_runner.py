"""`o3dface retarget` choosing its performer (issue 20): --face ID from `o3dface faces`, and a
camera (a video looped as one) with the same choice from its first seconds."""

import csv

import pytest

from o3dface import cli


@pytest.fixture(scope="module")
def turns(videos, tmp_path_factory):
    """turns.avi of 45 frames (the astronaut on the left, Grace Hopper on the right; a close-up
    of Hopper in frames 15-26) and the first 30 frames (the two-shot: the astronaut talks)."""
    pytest.importorskip("matplotlib")
    import people_clips as pc

    folder = tmp_path_factory.mktemp("turns")
    video, truth = pc.make_people_clip("turns", 45, [videos.sample_colour_frames(frames=1)[0]])
    videos.write_video(folder / "turns.avi", video)
    videos.write_video(folder / "two-shot.avi", video[:15] * 2)
    return folder, truth


def _frames(out):
    with open(out / "frames.csv") as f:
        return list(csv.DictReader(f))


def test_face_id_follows_the_person_o3dface_faces_lists(turns, tmp_path, capsys):
    import json

    folder, truth = turns
    assert cli.main(["faces", str(folder / "turns.avi"), "--json", "--preview", str(tmp_path / "people.png")]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert [p["id"] for p in listed] == ["P1", "P2"] and (tmp_path / "people.png").stat().st_size > 1000
    left = next(p["id"] for p in listed if p["shots"] == [0, 2])       # the astronaut: not in the close-up
    out = tmp_path / "run"
    assert cli.main(["retarget", "--recording", str(folder / "turns.avi"), "--target", "target-a", "--out", str(out),
                     "--formats", "csv", "--face", left, "--quiet"]) == 0
    rows = _frames(out)
    hers = [r for r, t in zip(rows, truth) if any(L["who"] == "astronaut" for L in t["layers"])]
    others = [r for r, t in zip(rows, truth) if all(L["who"] != "astronaut" for L in t["layers"])]
    assert sum(r["ok"] == "1" for r in hers) >= 0.95 * len(hers)
    assert all(float(r["tx_mm"]) < 0 for r in hers if r["ok"] == "1")       # on the left: never Hopper
    assert others and all(r["ok"] == "0" and r["reason"] == "performer not in view (1 other face)" for r in others)


def test_a_camera_chooses_the_performer_from_its_first_seconds(turns, tmp_path):
    folder, _ = turns
    out = tmp_path / "cam"
    assert cli.main(["retarget", "--camera", str(folder / "two-shot.avi"), "--seconds", "2", "--target", "target-a",
                     "--out", str(out), "--formats", "csv", "--quiet"]) == 0
    rows = _frames(out)
    assert len(rows) == 60 and [int(r["frame"]) for r in rows] == list(range(60))    # looped: 2 s at 30 fps
    assert sum(r["ok"] == "1" for r in rows) >= 57
    assert all(float(r["tx_mm"]) < 0 for r in rows if r["ok"] == "1")      # the one who talks, on the left


def test_no_camera_is_exit_2_with_one_line(tmp_path, capsys):
    assert cli.main(["retarget", "--camera", "97", "--seconds", "1", "--target", "target-a",
                     "--out", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["o3dface retarget: error: camera:97: no camera 97 (OpenCV could not open or read it: connect a "
                   "webcam, check /dev/video97 and its permissions, or try another number; --camera FILE plays a "
                   "video file as a camera)"]
    assert not (tmp_path / "none").exists()
