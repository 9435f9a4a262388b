"""Every valid sample file loads under `ulimit -v 4 GiB` (issue 21: every PLY, OFF, glTF and
GLB was "malformed (MemoryError)" there: a 4 GiB cap read as read(4 GiB + 1))."""

import os
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
ASSETS = ROOT / "tests" / "assets"


def test_every_sample_file_loads_under_a_4_gib_address_space_cap(tmp_path):
    from o3dface.mesh import save_mesh
    from o3dface.sample import load_target

    t = load_target("target-a")
    made = [save_mesh(tmp_path / f"a{e}", t.V, t.F) for e in (".ply", ".off", ".stl", ".obj")]
    files = sorted(str(p) for p in ASSETS.iterdir() if p.suffix in (".obj", ".ply", ".glb", ".gltf")) + \
        [str(p) for p in made]
    script = ("import sys\nfrom o3dface.mesh import load_scene\n"
              "for p in sys.argv[1:]:\n    s = load_scene(p)\n    print(p, len(s.head.V))\n")

    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))
    p = subprocess.run([sys.executable, "-c", script, *files], capture_output=True, text=True, timeout=300,
                       preexec_fn=cap, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert p.returncode == 0, p.stderr[-2000:]
    counts = dict(line.rsplit(" ", 1) for line in p.stdout.splitlines())
    assert set(counts) == set(files) and all(int(n) > 100 for n in counts.values())
    assert int(counts[str(made[0])]) == len(t.V) and np.all(t.V.shape)
