"""The `o3dface fit` command."""

import numpy as np

from o3dface.cli import main
from o3dface.correspondence import load_correspondences
from o3dface.mesh import save_mesh
from o3dface.sample import load_target


def test_fit_writes_a_complete_file_and_a_preview(tmp_path, capsys):
    t = load_target("target-b")
    mesh = save_mesh(tmp_path / "head.ply", t.V / 1000.0, t.F)      # a file, in metres
    out, png = tmp_path / "head.correspondences.json", tmp_path / "fit.png"
    assert main(["fit", "--target", str(mesh), "--dense", "--out", str(out), "--preview", str(png), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "face found" in text and "38 / 38 control points placed" in text and "of 468 dense points" in text
    c = load_correspondences(out, target=(t.V / 1000.0, t.F))
    assert c.complete and c.dense and c.meta["made_by"] == "o3dface fit"
    import cv2

    img = cv2.imread(str(png))
    assert img.shape == (640, 640, 3) and img.std() > 10


def test_no_face_is_one_line_and_exit_2(tmp_path, capsys):
    import open3d as o3d

    s = o3d.geometry.TriangleMesh.create_sphere(100.0, 30)
    mesh = save_mesh(tmp_path / "ball.ply", np.asarray(s.vertices), np.asarray(s.triangles))
    out = tmp_path / "ball.json"
    assert main(["fit", "--target", str(mesh), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("o3dface fit: error: no face found") and "Auto-suggest" in err[0]
    assert not out.exists()
