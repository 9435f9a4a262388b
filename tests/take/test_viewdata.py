"""o3dface.take.viewdata: a take with glb also writes the tracked performer and the 38 on every
character, where `o3dface view` finds them (each control on a vertex of its .glb)."""

import json
from pathlib import Path

import numpy as np

from o3dface.mesh import load_scene
from o3dface.view.slim import read_glb

from test_take import make_stream, run_cli  # noqa: E402  (tests/take is on sys.path)

ASSETS = Path(__file__).resolve().parents[1] / "assets"


def test_source_glb_and_controls_on_the_characters(tmp_path, capsys):
    rec, _ = make_stream(tmp_path / "take.npz", T=24, bad=(20,))
    out = tmp_path / "out"
    rc, _, err = run_cli(["--recording", str(rec), "--target", "target-a", "--target", str(ASSETS / "ict_character.glb"),
                          "--correspondences", str(Path(__file__).resolve().parents[2] / "o3dface" / "data" /
                                                   "sample-correspondences-target-a.json"),
                          "--correspondences", str(ASSETS / "ict_character.correspondences.json"),
                          "--out", str(out), "--no-filter", "--quiet"], capsys)
    assert rc == 0, err
    view = json.loads((out / "view.json").read_text())
    assert view["format"] == "o3dface.view" and len(view["control_names"]) == 38
    src = load_scene(out / view["source"]["glb"]).head
    assert src.V.shape == (468, 3)
    doc, _ = read_glb((out / view["source"]["glb"]).read_bytes())
    assert doc["extras"]["o3dface"]["frames"] == 23 and doc["extras"]["o3dface"]["basis"] == "frames"
    assert set(view["targets"]) == {"target-a", "ict_character"}
    for name, glb, P in [("source", view["source"]["glb"], view["source"]["controls"])] + \
            [(n, t["glb"], t["controls"]) for n, t in view["targets"].items()]:
        V = np.concatenate([p.V for p in load_scene(out / glb).parts])      # the .glb's scene coordinates
        d = np.linalg.norm(V[None] - np.asarray(P)[:, None], axis=2).min(axis=1)
        assert d.max() < 1e-6, f"{name}: a control {d.max():.2g} from the nearest vertex"
