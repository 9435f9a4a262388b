import csv

import numpy as np
import pytest

from o3dface.bench import deform as bench
from o3dface.cli import UserError


@pytest.fixture
def one_thread(monkeypatch):
    for v in bench.THREAD_VARS:
        monkeypatch.setenv(v, "1")


def test_quick_run_writes_csv_and_png(tmp_path, one_thread, capsys):
    out = tmp_path / "b"
    assert bench.main(["--quick", "--frames", "3", "--max-subdiv", "0", "--budget", "0.01", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["bench-deform.csv", "bench-deform.png"]
    assert (out / "bench-deform.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader((out / "bench-deform.csv").read_text().splitlines()))
    methods = [label for label, _, _ in bench.METHODS]
    for mesh in ("target-a", "target-b"):
        got = [r["method"] for r in rows if r["mesh"] == mesh]
        assert got == ["floor: read n x 38 float32"] + methods
    for r in rows:
        assert float(r["frame_ms"]) > 0 and np.isfinite(float(r["x_floor"]))
        assert int(r["frames"]) >= (0 if r["kind"] == "floor" else 1)
    assert "x floor" in capsys.readouterr().out


def test_bad_arguments_are_one_line_errors(one_thread):
    for argv in (["--frames", "2"], ["--frames", "0"], ["--max-subdiv", "5"]):
        with pytest.raises(UserError) as e:
            bench.main(argv)
        assert str(e.value) == "--frames must be at least 3 and --max-subdiv in 0..4"
    with pytest.raises(UserError) as e:
        bench.main(["--budget", "0"])
    assert str(e.value) == "--budget must be a positive number of seconds, got 0.0"
