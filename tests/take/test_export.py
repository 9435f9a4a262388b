"""End to end on real-looking characters (tests/assets, made by scripts/make_test_assets.py):
load as it comes, retarget a recording, export every format, re-load what was written and
compare it with the input (size within 2%, parts, UVs, materials, textures, skins kept)."""

import importlib.util
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from o3dface.correspondence import load_correspondences, save_correspondences
from o3dface.export import load_animation
from o3dface.mesh import frame_rotation, load_scene
from o3dface.tracking import canonical_mesh

from test_take import make_stream, run_cli  # noqa: E402  (tests/take is on sys.path)

ROOT = Path(__file__).resolve().parents[2]
ASSETS = ROOT / "tests" / "assets"
VALIDATOR = ROOT / "tests" / "node" / "node_modules" / "gltf-validator"


def _assets_script():
    spec = importlib.util.spec_from_file_location("make_test_assets", ROOT / "scripts" / "make_test_assets.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def validate(path):
    """The Khronos validator's report of a .glb (skips where Node or the validator is absent)."""
    if shutil.which("node") is None or not VALIDATOR.is_dir():
        pytest.skip("Node and tests/node's gltf-validator are needed (cd tests/node && npm ci)")
    r = subprocess.run(["node", str(ROOT / "tests" / "node" / "validate_gltf.js"), str(path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def _variant(tmp_path, unit, up, forward):
    """The character as a multi-part OBJ in another unit / frame, with its correspondences."""
    mod = _assets_script()
    p = mod.variant(ASSETS / "ict_character.glb", tmp_path / "assets" / f"ict_{unit}.obj", unit=unit, up=up,
                    forward=forward)
    g = load_scene(ASSETS / "ict_character.glb").head
    c = load_correspondences(ASSETS / "ict_character.correspondences.json", target=(g.V, g.F))
    h = load_scene(p).head
    corr = p.with_suffix(".correspondences.json")
    save_correspondences(corr, c, source=canonical_mesh(), target=(h.V, h.F))
    return p, corr


CASES = {  # name: (unit in the line, up, forward)
    "ict_character.glb": ("metres (glTF)", "Y-up", "faces +Z"),
    "mediapipe_face.obj": ("centimetres (guessed)", "Y-up", "faces +Z"),
    "target_b_strips.ply": ("millimetres (guessed)", "Y-up", "faces +Z"),
    "variant cm": ("centimetres (guessed)", "Y-up", "faces +Z"),
    "variant mm Z-up": ("millimetres (guessed)", "Z-up", "faces -Y"),
    "variant m facing -Z": ("metres (guessed)", "Y-up", "faces -Z"),
}
VARIANTS = {"variant cm": ("cm", "+Y", "+Z"), "variant mm Z-up": ("mm", "+Z", "-Y"),
            "variant m facing -Z": ("m", "+Y", "-Z")}


def _extent_mm(scene, part):
    """Bounding box sides in mm in glTF's frame (+Y up, +Z forward)."""
    return np.ptp(part.V @ frame_rotation(scene.up, scene.forward).T, axis=0) * scene.unit


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if "ict" in c or c in VARIANTS else c
                                  for c in CASES])
def test_character_loads_retargets_and_exports_as_itself(tmp_path, capsys, case):
    if case in VARIANTS:
        target, corr = _variant(tmp_path, *VARIANTS[case])
    else:
        target, corr = ASSETS / case, ASSETS / (case.rsplit(".", 1)[0] + ".correspondences.json")
    rec, _ = make_stream(tmp_path / "take.npz", T=16)
    formats = "npz,glb,usd" if case in VARIANTS else "obj,ply,npz,glb,usd,csv"   # frames: tested on the others
    out = tmp_path / "out"
    rc, text, err = run_cli(["--recording", str(rec), "--target", str(target), "--correspondences", str(corr),
                             "--formats", formats, "--out", str(out), "--no-filter", "--quiet"],
                            capsys)
    assert rc == 0, err
    unit, up, faces = CASES[case]
    assert f"target: {unit}, {up}, {faces}" in text        # the summary says how the target was read
    src = load_scene(target)
    name = target.stem
    d = out / name
    # the animation: the head moved, the npz holds it in the target's own units
    a = load_animation(d / f"{name}.npz")
    assert a["frames"].shape == (16, len(src.head.V), 3)
    moved_mm = np.linalg.norm(a["frames"] - src.head.V, axis=2).max() * src.unit
    assert 1.0 < moved_mm < 30.0
    # the .glb: valid, the same scene, the same size in metres, animated
    report = validate(d / f"{name}.glb")
    assert report["issues"]["numErrors"] == 0, [m for m in report["issues"]["messages"] if m["severity"] == 0]
    assert report["info"]["hasMorphTargets"] and report["info"]["hasTextures"] == bool(
        src.format == "gltf" or src.extra.get("mtllib"))
    g = load_scene(d / f"{name}.glb")
    assert [p.name for p in g.parts] == [p.name for p in src.parts] and g.head.name == src.head.name
    for p, q in zip(src.parts, g.parts):
        assert np.allclose(_extent_mm(g, q), _extent_mm(src, p), rtol=0.02)
    doc = g.extra["document"]
    T = doc["accessors"][doc["animations"][0]["samplers"][0]["input"]]["count"]
    assert doc["animations"][0]["name"] == out.name and T == 16           # first, named after the take
    sd = src.extra.get("document")
    if sd is not None:                       # a glTF source: the same document, plus the animation
        for key in ("nodes", "materials", "textures", "images", "skins"):
            assert len(doc[key]) == len(sd[key]), key
        assert [m["name"] for m in doc["materials"]] == [m["name"] for m in sd["materials"]]
        assert doc["skins"] == sd["skins"] and len(doc["animations"]) == len(sd["animations"]) + 1
        assert np.allclose(g.head.uv, src.head.uv, atol=1e-6)
        assert np.allclose(g.head.V, src.head.V, atol=1e-6)
    elif src.head.corner_uv is not None:     # an OBJ: the same UV at every triangle corner
        UV, Fuv = src.head.corner_uv
        want = UV[Fuv.reshape(-1)] * [1, -1] + [0, 1]
        assert np.allclose(g.head.uv[g.head.F.reshape(-1)], want, atol=1e-6)
        assert g.head.material == src.head.material
    # OBJ / PLY frames: every part, UVs and normals, the materials beside them
    if case in VARIANTS:
        return
    f0 = load_scene(sorted((d / "frames").glob("*.obj"))[0])
    assert len(f0.parts) == len(src.parts) and f0.head.normals is not None
    assert (f0.head.uv is not None) == (src.head.uv is not None)
    if f0.extra["mtllib"]:
        assert all((d / "frames" / m).is_file() for m in f0.extra["mtllib"])
    p0 = load_scene(sorted((d / "frames").glob("*.ply"))[0]).head
    assert len(p0.V) == sum(len(p.V) for p in src.parts) and p0.normals is not None
    # USD: opens, one time sample per frame, the extent of the head in metres
    pxr = pytest.importorskip("pxr")
    stage = pxr.Usd.Stage.Open(str(d / f"{name}.usdc"))
    mesh = next(pxr.UsdGeom.Mesh(p) for p in stage.Traverse() if p.GetName() == src.head.name.replace(".", "_"))
    assert len(mesh.GetPointsAttr().GetTimeSamples()) == 16
    assert stage.GetTimeCodesPerSecond() == 30.0
    lo, hi = (np.array(v) for v in mesh.GetExtentAttr().Get(0))
    assert np.allclose((hi - lo) * 1000.0, _extent_mm(src, src.head), rtol=0.02)


def test_a_long_take_gets_the_pca_basis_and_its_error(tmp_path, capsys):
    rec, _ = make_stream(tmp_path / "take.npz", T=130)
    out = tmp_path / "out"
    rc, text, err = run_cli(["--recording", str(rec), "--target", str(ASSETS / "mediapipe_face.obj"),
                             "--correspondences", str(ASSETS / "mediapipe_face.correspondences.json"),
                             "--formats", "glb", "--glb-basis", "pca", "--out", str(out), "--no-filter", "--quiet"],
                            capsys)
    assert rc == 0, err
    s = json.loads((out / "run.json").read_text())["targets"]["mediapipe_face"]["glb"]
    assert s["basis"] == "pca" and s["targets"]["face"] <= 2 * 114         # a positive and a negative per component
    assert s["error_mm"]["face"]["max"] < 0.01             # linear deformers: rank <= 114, exact
    assert "mediapipe_face.glb: pca basis" in text and "error left (mm): face" in text
    report = validate(out / "mediapipe_face" / "mediapipe_face.glb")
    assert report["issues"]["numErrors"] == 0, [m for m in report["issues"]["messages"] if m["severity"] == 0]


def test_part_unit_and_axes_can_be_given(tmp_path, capsys):
    rec, _ = make_stream(tmp_path / "take.npz", T=14)
    base = ["--recording", str(rec), "--target", str(ASSETS / "mediapipe_face.obj"), "--correspondences",
            str(ASSETS / "mediapipe_face.correspondences.json"), "--formats", "npz", "--no-filter", "--quiet"]
    rc, text, err = run_cli(base + ["--out", str(tmp_path / "a"), "--unit", "mm", "--up=+Y", "--forward=-X"], capsys)
    assert rc == 0, err
    assert "target: millimetres (given), Y-up, faces -X (given), head part 'face' (of 1, found)" in text
    rc, text, err = run_cli(base + ["--out", str(tmp_path / "b"), "--part", "nose"], capsys)
    assert rc == 2 and err.strip().splitlines() == [
        f"o3dface retarget: error: target {ASSETS / 'mediapipe_face.obj'}: no part named 'nose'; parts: face"]
    rc, text, err = run_cli(base + ["--out", str(tmp_path / "c"), "--up", "W"], capsys)
    assert rc == 2 and "up must be one of +X, -X, +Y, -Y, +Z, -Z, got 'W'" in err
    assert not (tmp_path / "b").exists() and not (tmp_path / "c").exists()


def test_the_other_parts_follow_the_face_by_their_rules(tmp_path, capsys):
    """Jaw-open on the multi-part character: the tongue (jaw rule) and the lashes (surface rule)
    move and get morph targets; eyes, teeth, scalp stay rigid with the head (none)."""
    rec, _ = make_stream(tmp_path / "take.npz", T=12)
    out = tmp_path / "out"
    rc, text, err = run_cli(["--recording", str(rec), "--target", str(ASSETS / "ict_character.glb"),
                             "--correspondences", str(ASSETS / "ict_character.correspondences.json"),
                             "--formats", "glb", "--out", str(out), "--no-filter", "--quiet"], capsys)
    assert rc == 0, err
    doc = load_scene(out / "ict_character" / "ict_character.glb").extra["document"]
    animated = {m["name"] for m in doc["meshes"] if any("targets" in p for p in m["primitives"])}
    assert animated == {"face", "gums_and_tongue", "teeth", "eyelashes_left", "eyelashes_right"}  # lower teeth: the jaw
    summary = json.loads((out / "run.json").read_text())
    assert set(summary["targets"]["ict_character"]["glb"]["error_mm"]) == animated
