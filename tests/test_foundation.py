import os
import subprocess
import sys

import numpy as np
import pytest

from o3dface import atomic, controls, transform
from o3dface.mesh import MeshError, check_mesh, load_mesh, mesh_identity, save_mesh
from o3dface.sample import EXPRESSIONS, TARGET_NAMES, expression_weights, load_target

TRI = (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]), np.array([[0, 1, 2]]))


def test_atomic_write_leaves_old_file_on_error(tmp_path):
    p = tmp_path / "x.json"
    atomic.write_json(p, {"a": 1})
    with pytest.raises(RuntimeError):
        with atomic.atomic_path(p) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed")
    assert p.read_text().strip() == '{\n  "a": 1\n}'
    assert sorted(x.name for x in tmp_path.iterdir()) == ["x.json"]


def test_atomic_npz_round_trip(tmp_path):
    p = atomic.save_npz(tmp_path / "a.npz", x=np.arange(5))
    assert np.load(p)["x"].tolist() == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("V, F, message", [
    (np.zeros((3, 2)), [[0, 1, 2]], r"vertices must have shape \(n, 3\), got \(3, 2\)"),
    (np.zeros((3, 3)), [[0, 1]], r"triangles must have shape \(m, 3\), got \(1, 2\)"),
    ([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], "1 vertices have NaN or infinite coordinates"),
    (np.zeros((3, 3)), [[0, 1, 3]], r"triangle index out of range \[0, 3\): min 0, max 3"),
])
def test_check_mesh_messages(V, F, message):
    with pytest.raises(MeshError, match=message):
        check_mesh(V, F)


def test_load_mesh_errors_and_round_trip(tmp_path):
    with pytest.raises(MeshError, match="no such file"):
        load_mesh(tmp_path / "none.ply")
    (tmp_path / "a.txt").write_text("hi")
    with pytest.raises(MeshError, match="not a mesh file"):
        load_mesh(tmp_path / "a.txt")
    (tmp_path / "broken.ply").write_bytes(b"ply\nformat garbage\n")
    with pytest.raises(MeshError, match="broken.ply: not a PLY file"):
        load_mesh(tmp_path / "broken.ply")
    t = load_target("target-a")
    p = save_mesh(tmp_path / "t.ply", t.V, t.F)
    V, F = load_mesh(p)
    assert np.array_equal(F, t.F) and np.allclose(V, t.V, atol=1e-3)
    assert mesh_identity(V, F) == mesh_identity(t.V, t.F)


def test_controls_preset():
    pts = controls.preset()
    assert len(pts) == 38 and len({p.source_vertex for p in pts}) == 38
    assert {p.region for p in pts} == set(controls.REGIONS)
    assert [p.fdp for p in pts][:3] == ["2.1", "2.2", "2.3"]
    with pytest.raises(ValueError, match="unknown control preset 'x'"):
        controls.preset("x")


def test_similarity_fit_recovers_transform():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(20, 3))
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R = q * np.sign(np.linalg.det(q))
    B = 2.5 * A @ R.T + [1, 2, 3]
    s, R2, t = transform.similarity_fit(A, B)
    assert s == pytest.approx(2.5) and np.allclose(R2, R) and np.allclose(t, [1, 2, 3])
    with pytest.raises(ValueError, match="at least 3 point pairs, got 2"):
        transform.similarity_fit(A[:2], B[:2])


def test_sample_targets_and_expressions():
    for name in TARGET_NAMES:
        t = load_target(name)
        assert t.deltas.shape == (53, len(t.V), 3) and set(np.unique(t.regions)) == {0, 1, 2}
        for expr in EXPRESSIONS:
            moved = np.linalg.norm(t.expression(expr) - t.V, axis=1)
            assert 3.0 < moved.max() < 40.0, (name, expr)   # mm: visible, not broken
    w = expression_weights("happy", load_target("target-a").names)
    assert w.max() == pytest.approx(0.9) and (w > 0).sum() == 9
    with pytest.raises(ValueError, match="no blendshape named 'smile'"):
        expression_weights({"smile": 1}, ["a"])


def test_import_is_light_and_cli_help():
    modules = ("o3dface, o3dface.cli, o3dface.correspondence, o3dface.retarget, o3dface.deform, o3dface.capture, "
               "o3dface.tracking, o3dface.take, o3dface.export, o3dface.evaluate.quality, "
               "o3dface.evaluate.tracking, o3dface.sample.recording, o3dface.correspondence.session, o3dface.correspondence.pp, "
               "o3dface.bench.deform, o3dface.app.retarget_app")
    code = (f"import sys, {modules}; "
            "heavy = [m for m in ('open3d', 'cv2', 'matplotlib', 'dask') if m in sys.modules]; "
            "print(heavy); sys.exit(1 if heavy else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    r = subprocess.run([sys.executable, "-m", "o3dface", "nonsense"], capture_output=True, text=True)
    assert r.returncode == 2 and "unknown command 'nonsense'" in r.stderr
    r = subprocess.run([sys.executable, "-m", "o3dface", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "bench deform" in r.stdout


def test_obj_reader_keeps_file_vertex_order(tmp_path):
    p = tmp_path / "quad.obj"
    p.write_text("# quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\n")
    V, F = load_mesh(p)
    assert V[:, :2].tolist() == [[0, 0], [1, 0], [1, 1], [0, 1]]
    assert F.tolist() == [[0, 1, 2], [0, 2, 3]]
    p.write_text("v 0 0 0\nv 1 0 x\nf 1 2 3\n")
    with pytest.raises(MeshError, match="malformed OBJ at line 2"):
        load_mesh(p)


def test_an_unwritable_output_is_one_line_not_a_traceback(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = subprocess.run([sys.executable, "-m", "o3dface", "bench", "deform", "--quick", "--out", str(blocker / "out")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [f"o3dface bench deform: error: Not a directory: {blocker / 'out'}"]
