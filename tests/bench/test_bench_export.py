import pytest

from o3dface.bench import export as bench


@pytest.mark.parametrize("writer", ["glb", "glb-frames", "legacy-glb", "npz", "usd", "obj"])
def test_each_writer_cell_reports_time_memory_and_size(tmp_path, writer):
    if writer == "usd":
        pytest.importorskip("pxr")
    r = bench.cell("3k", 12, writer, tmp_path)
    assert r["vertices"] == 3324 and r["frames"] == 12 and r["writer"] == writer
    assert r["seconds"] > 0 and r["peak_rss_mb"] >= r["rss_before_mb"] > 0 and r["file_mb"] > 0
    if writer == "glb":
        assert r["basis"] == "frames" and r["error_max_mm"] == 0.0      # 12 frames: auto keeps one per frame
    assert "| 3k | 3324 | 12 | " + writer + " |" in bench.format_table([r])


def test_motion_is_smooth_and_bounded():
    D = bench.motion(90)
    assert D.shape == (90, 38, 3) and abs(D).max() <= 5.0
    # four sines of 1.25 mm at <= 2 Hz move at most 4 * 1.25 * 2 pi * 2 / 30 = 2.09 mm per frame
    assert 0.1 < abs(D[1:] - D[:-1]).max() <= 2.1
