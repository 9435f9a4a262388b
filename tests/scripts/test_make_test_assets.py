"""tests/assets is what scripts/make_test_assets.py makes from ../shared/data (skipped without it)."""

import filecmp
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared" / "data"
ASSETS = ROOT / "tests" / "assets"


@pytest.mark.skipif(not (SHARED / "ict-facekit" / "ict_facekit.npz").is_file(),
                    reason="../shared/data (ICT-FaceKit, MediaPipe) is not beside this checkout")
def test_the_script_reproduces_the_test_assets_byte_for_byte(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "make_test_assets.py"), "--shared", str(SHARED),
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    made = sorted(p.name for p in tmp_path.iterdir())
    assert made == sorted(p.name for p in ASSETS.iterdir())
    for name in made:
        assert filecmp.cmp(tmp_path / name, ASSETS / name, shallow=False), name
