"""`o3dface faces` (o3dface/tracking/cli.py): the list as text, and its clear errors."""

import numpy as np

from o3dface import cli


def test_faces_lists_nobody_in_a_clip_without_faces_and_refuses_a_preview(videos, tmp_path, capsys):
    videos.write_video(tmp_path / "empty.avi", [np.full((120, 160, 3), 90, np.uint8)] * 6)
    assert cli.main(["faces", str(tmp_path / "empty.avi")]) == 0
    assert capsys.readouterr().out.strip() == f"{tmp_path / 'empty.avi'}: no face found"
    assert cli.main(["faces", str(tmp_path / "empty.avi"), "--preview", str(tmp_path / "p.png")]) == 2
    assert capsys.readouterr().err.strip() == (f"o3dface faces: error: {tmp_path / 'empty.avi'}: no face found; "
                                              "no preview written")
    assert not (tmp_path / "p.png").exists()


def test_faces_errors_are_one_line(tmp_path, capsys):
    assert cli.main(["faces"]) == 2
    assert capsys.readouterr().err.strip() == "o3dface faces: error: give a clip or --camera (one of them)"
    assert cli.main(["faces", str(tmp_path / "nothing.avi")]) == 2
    assert capsys.readouterr().err.strip() == f"o3dface faces: error: no such file or folder: {tmp_path / 'nothing.avi'}"
    assert cli.main(["faces", "--camera", "97"]) == 2
    assert capsys.readouterr().err.strip().startswith("o3dface faces: error: camera:97: no camera 97 (")
    assert cli.main(["faces", str(tmp_path), "--every", "0"]) == 2
    assert capsys.readouterr().err.strip() == "o3dface faces: error: --every must be >= 1, got 0"
