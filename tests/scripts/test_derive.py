"""The shipped sample data is what the scripts in scripts/ derive from ../shared/data.

Runs where the source material is (developers and CI, which have ../shared); skipped elsewhere.
"""

import filecmp
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared" / "data"
DATA = ROOT / "o3dface" / "data"

pytestmark = pytest.mark.skipif(not (SHARED / "ict-facekit" / "ict_facekit.npz").is_file(),
                                reason="../shared/data (ICT-FaceKit, MediaPipe) is not beside this checkout")


@pytest.mark.parametrize("script, outputs", [
    ("derive_sample_data.py", ["target-a.npz", "target-b.npz", "sample-correspondences-target-a.json",
                               "sample-correspondences-target-b.json"]),
    ("derive_performer.py", ["performer.npz", "mediapipe/face_landmark.tflite",
                             "mediapipe/face_detection_short_range.tflite", "mediapipe/canonical_face_model.obj"]),
    ("derive_head_sample.py", ["head-a.npz", "head-b.npz"]),
])
def test_scripts_reproduce_the_shipped_files_byte_for_byte(tmp_path, script, outputs):
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / script), "--shared", str(SHARED), "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    for name in outputs:
        assert filecmp.cmp(tmp_path / name, DATA / name, shallow=False), f"{name} differs from the shipped file"


def test_mediapipe_topology_is_what_its_script_derives(tmp_path):
    """scripts/derive_mediapipe_topology.py runs the fit (the landmark model on CPU renders):
    byte for byte on one machine, so the comparison allows for another CPU's float rounding
    (the same triangles and controls, the vertices within 0.05 mm on the target)."""
    import numpy as np

    from o3dface.sample import load_target

    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "derive_mediapipe_topology.py"), "--shared", str(SHARED),
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    for name, target in (("mediapipe-a.npz", "target-a"), ("mediapipe-b.npz", "target-b")):
        t = load_target(target)
        with np.load(tmp_path / name) as new, np.load(DATA / name) as old:
            assert set(new.files) == set(old.files)
            for k in ("triangles", "controls", "control_names"):
                assert np.array_equal(new[k], old[k]), (name, k)
            pos = [np.einsum("nk,nkc->nc", d["anchor_barycentric"], t.V[t.F[d["anchor_triangles"]]]) for d in (new, old)]
            assert np.abs(pos[0] - pos[1]).max() < 0.05, name
