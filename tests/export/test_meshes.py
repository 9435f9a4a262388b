import numpy as np
import pytest

from o3dface.export import load_animation, save_animation, write_csv, write_mesh
from o3dface.mesh import load_mesh
from o3dface.sample import load_target


@pytest.mark.parametrize("ending", [".obj", ".ply"])
def test_frame_mesh_round_trip_through_open3d(tmp_path, ending):
    t = load_target("target-b")
    V = t.expression("surprise")
    p = write_mesh(tmp_path / f"f{ending}", V, t.F, comment="o3dface test\nframe 3")
    V2, F2 = load_mesh(p)
    assert np.array_equal(F2, t.F)
    assert np.abs(V2 - V).max() < (1e-5 if ending == ".obj" else 1e-4 * np.abs(V).max())
    assert sorted(x.name for x in tmp_path.iterdir()) == [f"f{ending}"]


def test_write_mesh_unknown_ending(tmp_path):
    t = load_target("target-a")
    with pytest.raises(ValueError, match=r"cannot write '.stl' meshes; known: .obj, .ply"):
        write_mesh(tmp_path / "x.stl", t.V, t.F)


def test_animation_npz_round_trip(tmp_path):
    t = load_target("target-a")
    frames = np.stack([t.expression(e) for e in ("happy", "sad", "fear")])
    p = save_animation(tmp_path / "a.npz", t.V, t.F, frames, [0.0, 0.1, 0.2], frame_index=[0, 3, 4],
                       meta={"target": "target-a"})
    a = load_animation(p)
    assert np.array_equal(a["F"], t.F) and a["frame_index"].tolist() == [0, 3, 4]
    assert np.abs(a["frames"] - frames).max() < 0.02           # float16 offsets, mm
    assert a["meta"] == {"target": "target-a"}
    with pytest.raises(ValueError, match=r"frames must have shape \(T, 2994, 3\)"):
        save_animation(tmp_path / "b.npz", t.V, t.F, frames[:, :10], [0, 1, 2])


def test_load_animation_refuses_other_files_with_one_message(tmp_path):
    import zipfile

    t = load_target("target-a")
    good = save_animation(tmp_path / "a.npz", t.V, t.F, t.V[None], [0.0]).read_bytes()
    (tmp_path / "text.npz").write_bytes(b"not a zip")
    (tmp_path / "torn.npz").write_bytes(good[: len(good) // 2])
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with zipfile.ZipFile(tmp_path / "keyless.npz", "w") as z:  # the format key, nothing else
        z.writestr("format.npy", _npy(np.array("o3dface.animation")))
    for name in ("text.npz", "torn.npz", "other.npz", "keyless.npz"):
        with pytest.raises(ValueError) as e:
            load_animation(tmp_path / name)
        assert str(e.value) == f"{tmp_path / name}: not an o3dface animation .npz"


def _npy(a):
    import io

    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def test_csv_writer(tmp_path):
    p = write_csv(tmp_path / "t.csv", [{"frame": 0, "ok": True, "ms": 1.23456789}, {"frame": 1, "ok": False,
                                                                                  "reason": "no face"}],
                  ["frame", "ok", "reason", "ms"])
    assert p.read_text() == "frame,ok,reason,ms\n0,1,,1.23457\n1,0,no face,\n"


def test_written_files_get_the_umask_mode_not_mkstemp_0600(tmp_path):
    import os
    import stat

    mask = os.umask(0o022)
    os.umask(mask)
    t = load_target("target-a")
    p = write_mesh(tmp_path / "f.ply", t.V, t.F)
    assert stat.S_IMODE(os.stat(p).st_mode) == 0o666 & ~mask
