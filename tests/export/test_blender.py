"""The glb plays in Blender as in the take: Blender's own glTF importer (bpy 4.5, default
options) imports what `retarget` wrote, and the head it evaluates at three frames matches the
take's head within 1% of the head's size, with no shape key clamped and our animation active
(also on a character that has an animation of its own)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from o3dface import cli
from o3dface.export import load_animation
from o3dface.mesh import load_scene

HERE = Path(__file__).parent
ASSETS = HERE.parent / "assets"
sys.path.insert(0, str(HERE.parent / "take"))
from test_take import make_stream  # noqa: E402


def _bpy_python():
    """A Python that imports bpy: this one, $O3DFACE_BPY_PYTHON, or the venv .ci/run makes for it
    (~/.cache/o3dface/bpy-venv: bpy 4.5 pins numpy 1.26, so it cannot share the project's
    environment); None when there is none."""
    venv = Path.home() / ".cache" / "o3dface" / "bpy-venv" / "bin" / "python"
    for exe in (sys.executable, os.environ.get("O3DFACE_BPY_PYTHON"), str(venv)):
        if exe and Path(exe).is_file():
            r = subprocess.run([exe, "-c", "import bpy"], capture_output=True, timeout=120)
            if r.returncode == 0:
                return exe
    return None


BPY = _bpy_python()
pytestmark = pytest.mark.skipif(BPY is None, reason="bpy (Blender 4.5 as a Python module) cannot be imported here: "
                                                    "pip install 'bpy==4.5.*' or set O3DFACE_BPY_PYTHON")


def _play(glb, mesh, times):
    r = subprocess.run([BPY, str(HERE / "blender_play.py"), str(glb), mesh] + [f"{t:.9f}" for t in times],
                       capture_output=True, text=True, timeout=300)
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("O3DFACE-JSON ")]
    assert r.returncode == 0 and line, r.stderr[-2000:]
    return json.loads(line[-1][len("O3DFACE-JSON "):])


def _take(tmp_path, target, corr, T=40):
    rec, _ = make_stream(tmp_path / "take.npz", T=T)
    out = tmp_path / "my_take"
    argv = ["retarget", "--recording", str(rec), "--target", str(target), "--out", str(out), "--formats", "glb,npz",
            "--glb-basis", "pca", "--no-filter", "--quiet"] + (["--correspondences", str(corr)] if corr else [])
    assert cli.main(argv) == 0
    name = Path(str(target)).stem
    return out, out / name / f"{name}.glb", load_animation(out / name / f"{name}.npz")


@pytest.mark.slow
@pytest.mark.parametrize("target, corr, mesh", [
    ("target-a", None, "face"),                                                      # one mesh, millimetres
    (ASSETS / "ict_character.glb", ASSETS / "ict_character.correspondences.json", "face"),  # 17 parts, its own clip
])
def test_blender_plays_the_take(tmp_path, capsys, target, corr, mesh):
    out, glb, a = _take(tmp_path, target, corr)
    capsys.readouterr()
    src = load_scene(glb)                             # the file's own frame: metres, +Y up, +Z forward
    M = load_scene(ASSETS / "ict_character.glb").to_y_up_metres() if corr else np.diag([1e-3, 1e-3, 1e-3, 1.0])
    to_gltf = lambda V: V @ M[:3, :3].T + M[:3, 3]  # noqa: E731
    move = np.linalg.norm(a["frames"] - a["V"], axis=2).max(axis=1)
    keys = sorted({0, int(np.argmax(move)), len(move) // 3})
    times = a["times"][keys] - a["times"][0]
    got = _play(glb, src.head.name if corr else mesh, times)
    (name, m), = [(k, v) for k, v in got["meshes"].items() if v["keys"]]       # the head mesh that has our targets
    assert m["action"] == out.name, (m["action"], got["actions"])               # our animation is the active one
    assert got["actions"][0] == out.name or out.name in got["actions"]
    lo, hi = m["keyed"]
    assert 0.0 <= lo and hi <= 1.0 and all(s == [0.0, 1.0] for s in m["sliders"])   # nothing clamped
    rest = to_gltf(a["V"])
    size = float(np.ptp(rest, axis=0).max())
    d, near = cKDTree(rest).query(np.array(m["rest"]))
    assert d.max() < 1e-6 * max(size, 1.0) * 10                                  # Blender's vertices are ours
    for j, k in enumerate(keys):
        want = to_gltf(a["frames"][k])[near]
        err = np.linalg.norm(np.array(m["frames"][j]) - want, axis=1).max()
        assert err < 0.01 * size, (k, err / size)
    assert move[keys].max() > 0.01 * size                                        # the frames checked do move
