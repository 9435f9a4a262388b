"""o3dface.arkit.rig: `o3dface rig` gives a head ARKit's 52 shapes as named glTF morph targets,
and `retarget --drive morphs` plays them (issue 18, items 6 and 7)."""

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from o3dface.arkit.names import ARKIT_NAMES
from o3dface.arkit.rig import _load, arkit_morphs, morph_weights, rig_checks, rig_shapes
from o3dface.cli import main as cli
from o3dface.mesh import load_scene

ROOT = Path(__file__).resolve().parents[2]
CHARACTER = ROOT / "tests" / "assets" / "ict_character.glb"
VALIDATOR = ROOT / "tests" / "node" / "node_modules" / "gltf-validator"
TARGETS = ["target-a", "target-b", str(CHARACTER)]


def validate(path):
    if shutil.which("node") is None or not VALIDATOR.is_dir():
        pytest.skip("Node and tests/node's gltf-validator are needed (cd tests/node && npm ci)")
    r = subprocess.run(["node", str(ROOT / "tests" / "node" / "validate_gltf.js"), str(path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


@pytest.fixture(scope="module", params=TARGETS, ids=["target-a", "target-b", "ict_character"])
def rigged(request, tmp_path_factory):
    t, c, rig = _load(request.param, tmp_path_factory.mktemp("fit"), "dense")
    S = rig_shapes(rig)
    return t, c, rig, S, rig_checks(t.V, t.F, c, S, t.unit)


def test_shapes_move_the_face_the_way_their_names_say(rigged):
    t, c, rig, S, r = rigged
    assert rig.controls == "dense" and S.shape == (52, len(t.V), 3)
    assert r["jawOpen"]["lip_gap_mm"] > 20                      # the lower lip drops below the upper
    assert r["eyeBlinkLeft"]["eye_l_mm"] < -6 and abs(r["eyeBlinkLeft"]["eye_r_mm"]) < 0.2
    assert r["eyeBlinkRight"]["eye_r_mm"] < -6 and abs(r["eyeBlinkRight"]["eye_l_mm"]) < 0.2
    moved = np.linalg.norm(S - t.V, axis=2).max(axis=1) * t.unit
    assert (moved[[ARKIT_NAMES.index(n) for n in ARKIT_NAMES if n != "tongueOut"]] > 0.3).all()


# ICT's own shapes that push the closed lips through each other when played alone (on the
# sample heads: mouthClose -31 / -30 mm, mouthRollLower -2.2 / -4.2, mouthShrugLower -1.5 / -1.5 mm
# of midline gap): ARKit's mouthClose closes the lips against jawOpen, the other two roll / push a lip
PRESSING = ("mouthClose", "mouthRollLower", "mouthShrugLower")


def test_the_lips_never_cross_at_the_midline(rigged):
    """Every shape leaves the inner upper lip above the inner lower one but ICT's own pressing ones;
    those with the jaw open bring the lips together, less deep than ICT's own do."""
    t, c, rig, S, r = rigged
    at = dict(zip(c.names, c.target_vertices))
    from o3dface.target import face_axes

    up = face_axes(t.V, c)[1]

    def gap(V):
        return float((V[at["inner_upper_lip"]] - V[at["inner_lower_lip"]]) @ up) * t.unit

    assert gap(t.V) > 0
    for name, V in zip(ARKIT_NAMES, S):
        if name not in PRESSING:
            assert gap(V) > 0, name
    j = ARKIT_NAMES.index("jawOpen")
    for name in PRESSING:   # with the jaw open they meet: jawOpen + mouthClose -0.4 / -1.7 / -1.6 mm
        assert gap(S[j] + S[ARKIT_NAMES.index(name)] - t.V) > -2.5, name    # ICT's own: -2.6 / -3.0 mm


@pytest.mark.parametrize("name", ["target-a", "target-b"])
def test_sample_targets_match_their_own_ict_shapes(name, tmp_path):
    """The sample heads are ICT identities: their own ICT shapes are the truth (scripts/check_rig.py;
    measured: median over 51 shapes 0.10 / 0.11 mm mean per vertex, jawOpen 1.53 / 1.71 mm, its lip
    gap 28.9 / 27.3 mm against ICT's 28.4 / 27.0). The eyes and brows turn at most one triangle
    ICT's own shape does not, and jawOpen crosses at most one 1 mm slice of the lips."""
    from o3dface.arkit.names import normalise_name
    from o3dface.evaluate.quality.families import turned_count
    from o3dface.sample import load_target

    t, c, rig = _load(name, tmp_path, "dense")
    S = rig_shapes(rig)
    s = load_target(name)
    err, truth = {}, np.repeat(t.V[None], 52, axis=0)
    for k, nm in enumerate(ARKIT_NAMES):
        idx = [j for j, n in enumerate(s.names) if nm in (normalise_name(str(n)), normalise_name(str(n)[:-2]))]
        if idx:
            truth[k] = t.V + sum(s.deltas[j] for j in idx)
            err[nm] = np.linalg.norm(S[k] - truth[k], axis=1).mean()
    assert len(err) == 51 and np.median(list(err.values())) < 0.15 and err["jawOpen"] < 2.0
    r, rt = rig_checks(t.V, t.F, c, S, t.unit), rig_checks(t.V, t.F, c, truth, t.unit)
    j = "jawOpen"
    assert abs(r[j]["lip_gap_mm"] - rt[j]["lip_gap_mm"]) < 0.1 * rt[j]["lip_gap_mm"] and r[j]["crossed"] <= 1
    assert abs(r["eyeBlinkLeft"]["eye_l_mm"] - rt["eyeBlinkLeft"]["eye_l_mm"]) < 1.0
    for k, n in enumerate(ARKIT_NAMES):
        if n.startswith(("eye", "brow")):
            assert turned_count(t.V, S[k], truth[k], t.F) <= 1 and r[n]["crossed"] == 0, n


def test_rig_command_writes_a_valid_glb_with_the_52_names(tmp_path, capsys):
    out = tmp_path / "rigged.glb"
    assert cli(["rig", "--target", str(CHARACTER), "--out", str(out)]) == 0
    assert "52 ARKit morph targets" in capsys.readouterr().out
    report = validate(out)
    assert report["issues"]["numErrors"] == 0, [m for m in report["issues"]["messages"] if m["severity"] == 0]
    s = load_scene(out)
    src = load_scene(CHARACTER)
    assert [p.name for p in s.parts] == [p.name for p in src.parts]
    doc, sdoc = s.extra["document"], src.extra["document"]
    assert len(doc["materials"]) == len(sdoc["materials"]) and len(doc.get("skins", [])) == len(sdoc.get("skins", []))
    assert [a["name"] for a in doc.get("animations", [])] == [a["name"] for a in sdoc.get("animations", [])]
    face = doc["meshes"][s.head.source["mesh"]]
    assert face["extras"]["targetNames"][-52:] == list(ARKIT_NAMES)
    assert len(face["primitives"][0]["targets"]) == len(face["extras"]["targetNames"])
    m = arkit_morphs(s)
    assert s.head_index in m and sorted(m[s.head_index][m[s.head_index] >= 0]) == list(range(52))
    moving = {s.parts[i].name for i in m}
    assert {"teeth", "gums_and_tongue"} <= moving                    # the jaw-bound parts follow


def test_rig_refuses_a_bad_out(tmp_path, capsys):
    assert cli(["rig", "--target", "target-a", "--out", str(tmp_path / "x.obj")]) == 2
    assert "must end in .glb" in capsys.readouterr().err


def test_morph_weights_map_and_clip():
    cols = np.array([-1, ARKIT_NAMES.index("jawOpen"), ARKIT_NAMES.index("eyeBlinkLeft")])
    W = np.zeros((2, 52))
    W[0, ARKIT_NAMES.index("jawOpen")] = 1.4
    W[1, ARKIT_NAMES.index("eyeBlinkLeft")] = 0.25
    M = morph_weights({0: cols}, W)[0]
    assert np.allclose(M, [[0, 1, 0], [0, 0, 0.25]])


def test_retarget_drive_morphs_plays_the_rigged_targets(tmp_path, short_recording):
    rigged = tmp_path / "a.glb"
    assert cli(["rig", "--target", "target-a", "--out", str(rigged)]) == 0
    out = tmp_path / "take"
    assert cli(["retarget", "--recording", str(short_recording), "--target", str(rigged), "--out", str(out),
                "--formats", "glb", "--drive", "morphs", "--quiet"]) == 0
    glb = out / "a" / "a.glb"
    report = validate(glb)
    assert report["issues"]["numErrors"] == 0
    s = load_scene(glb)
    doc = s.extra["document"]
    face = doc["meshes"][s.head.source["mesh"]]
    assert face["extras"]["targetNames"] == list(ARKIT_NAMES)          # no new targets: its own 52
    anim = doc["animations"][0]
    ch = [c for c in anim["channels"] if c["target"]["path"] == "weights"]
    assert len(ch) == 1 and ch[0]["target"]["node"] == s.head.source["node"]
    acc = s.extra["accessors"]
    smp = anim["samplers"][ch[0]["sampler"]]
    W = acc(smp["output"]).reshape(-1, 52)
    assert len(W) == acc(smp["input"]).size > 1
    assert W.min() >= 0 and W.max() <= 1 and W.max() > 0.2
    run = json.loads((out / "run.json").read_text())
    assert run["targets"]["a"]["glb"]["drive"] == "morphs"


def test_a_weights_file_drives_the_morphs_with_its_own_weights(tmp_path):
    """A Live Link CSV as --recording onto a rigged head: the glb plays the file's weights as they are."""
    from o3dface.arkit.livelink import write_livelink_csv

    rigged = tmp_path / "a.glb"
    assert cli(["rig", "--target", "target-a", "--out", str(rigged)]) == 0
    W = np.zeros((6, 52))
    W[:, ARKIT_NAMES.index("jawOpen")] = np.linspace(0, 1, 6)
    W[3, ARKIT_NAMES.index("eyeBlinkLeft")] = 0.5
    write_livelink_csv(tmp_path / "take.csv", W, np.zeros((6, 9)), 30.0)
    out = tmp_path / "take"
    assert cli(["retarget", "--recording", str(tmp_path / "take.csv"), "--target", str(rigged), "--out", str(out),
                "--formats", "glb", "--quiet"]) == 0                # auto: it has the morphs
    s = load_scene(out / "a" / "a.glb")
    anim = s.extra["document"]["animations"][0]
    got = s.extra["accessors"](anim["samplers"][anim["channels"][0]["sampler"]]["output"]).reshape(-1, 52)
    assert np.allclose(got, W, atol=1e-3)


def test_retarget_drive_morphs_needs_arkit_morphs(tmp_path, short_recording, capsys):
    assert cli(["retarget", "--recording", str(short_recording), "--target", "target-a", "--out",
                str(tmp_path / "t"), "--formats", "glb", "--drive", "morphs", "--quiet"]) == 2
    assert "has no morph targets named for the 52 ARKit shapes" in capsys.readouterr().err
