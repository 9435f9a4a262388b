"""o3dface.view.html: the single-file viewer, its size cap, and the command's messages."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from o3dface.view.html import write_html
from o3dface.view.take import TakeError

ROOT = Path(__file__).resolve().parents[2]


def test_one_file_with_everything_in_it(take, tmp_path):
    out = tmp_path / "t.html"
    size, dropped = write_html(take, out)
    text = out.read_text()
    glbs = sum((take / p).stat().st_size for p in ("source/source.glb", "face/face.glb"))
    assert dropped == [] and size == out.stat().st_size
    assert 4 / 3 * glbs < size < 4 / 3 * glbs + 1.2e6             # base64 glb files + three.js + the page
    assert text.count('<script type="text/plain" data-glb="') == 2 and 'id="o3d-take"' in text and "window.O3DTHREE" in text
    assert "Permission is hereby granted" in text                  # three.js's licence travels with it
    assert "connect-src blob: data:" in text and "'self'" not in text.split("</head>")[0].split("Content-Security")[1][:300]


def test_cap_drops_normals_then_frames_and_says_so(take, tmp_path):
    full, _ = write_html(take, tmp_path / "a.html")
    size, dropped = write_html(take, tmp_path / "b.html", max_mb=(full - 0.2 * (full - 1e6)) / 1e6)
    assert size < full and dropped[0] == f"the whole take would be {full / 1e6:.1f} MB, over --max-mb " \
        f"{(full - 0.2 * (full - 1e6)) / 1e6:g}; dropped to fit:"
    assert len(dropped) == 3 and all("normals" in d for d in dropped[1:])
    size2, dropped2 = write_html(take, tmp_path / "c.html", max_mb=(size - 1) / 1e6)
    assert size2 < size and "face/face.glb: mesh 'face': 5 of 11 morph targets (frames" in " ".join(dropped2)
    size3, dropped3 = write_html(take, tmp_path / "d.html", max_mb=0.5)          # three.js alone is 0.75 MB
    assert size3 <= size2 and dropped3[-1].endswith("over --max-mb 0.5 even so")


def test_a_running_take_is_refused(tmp_path):
    (tmp_path / "t" / ".o3dface-partial").mkdir(parents=True)
    with pytest.raises(TakeError, match="still being written"):
        write_html(tmp_path / "t", tmp_path / "t.html")


def test_cli_html(take, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = lambda *a: subprocess.run([sys.executable, "-m", "o3dface", "view", *a], capture_output=True, text=True,
                                    env=env, timeout=120)
    r = run(str(take), "--html", str(tmp_path / "t.html"), "--max-mb", "1")
    assert r.returncode == 0 and r.stdout.startswith(f"{tmp_path / 't.html'}: ") and "MB" in r.stdout
    assert "warning: source/source.glb: the morph targets' normals" in r.stderr
    r = run(str(take), "--max-mb", "3")
    assert r.returncode == 2 and "--max-mb is for --html" in r.stderr
