"""A small fixture take for the viewer's tests: 12 frames, frame 5 skipped ('no face'), a cut
at frame 8, the source and one target (the canonical face, its mouth opening wide), written
with o3dface's own writers as `o3dface retarget` writes them."""

import csv
import json

import numpy as np
import pytest

SKIPPED, CUT, T = 5, 8, 12


def make_take(out):
    from o3dface.controls import source_vertices
    from o3dface.export.gltf import write_glb
    from o3dface.take.viewdata import write_view_data
    from o3dface.tracking import canonical_mesh

    V, F = canonical_mesh()
    V = np.asarray(V, np.float64)
    ok = np.array([i != SKIPPED for i in range(T)])
    times = np.arange(T) / 30.0
    low = np.clip((np.median(V[:, 1]) - V[:, 1]) / 60.0, 0, None)           # 0 above the mouth, ~1 at the chin
    heads = np.stack([V + np.outer(low, [0.0, -40.0 * np.sin(np.pi * i / (T - 1)), 0.0]) for i in range(T)])
    out.mkdir(parents=True, exist_ok=True)
    write_view_data(out, V, heads[ok], times[ok], [])
    write_glb(out / "face" / "face.glb", V * 1.1, F, heads[ok] * 1.1, times[ok], name="face", unit=0.001)
    view = json.loads((out / "view.json").read_text())
    view["targets"]["face"] = {"glb": "face/face.glb", "controls": (V[source_vertices()] * 1.1e-3).tolist()}
    (out / "view.json").write_text(json.dumps(view))
    run = {"format": "o3dface.run", "version": 1, "name": "fixture", "frames": T, "tracked": int(ok.sum()),
           "skipped": {"no face": 1}, "fps": 30.0, "targets": {"face": {"outputs": ["face/face.glb"]}}}
    (out / "run.json").write_text(json.dumps(run))
    with open(out / "frames.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frame", "timestamp", "ok", "reason", "face_px", "shot", "flags"])
        for i in range(T):
            w.writerow([i, times[i], int(ok[i]), "" if ok[i] else "no face", 180.0, int(i >= CUT),
                        "cut" if i == CUT else ""])
    return out


@pytest.fixture
def take(tmp_path):
    return make_take(tmp_path / "take")
