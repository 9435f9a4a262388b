"""`o3dface evaluate quality --family`: the families and the leave-one-family-out choice."""

import csv
import re

import numpy as np
import pytest

from o3dface.evaluate.quality.families import FamilyMissing, load_family, rig_expressions, rig_face
from o3dface.evaluate.quality.family_run import choose, family_table, lofo_table


@pytest.fixture(scope="module")
def rig():
    return rig_face()


def test_rig_face_is_a_scan_like_split_of_mediapipes_face(rig):
    V, F, c = rig
    assert len(V) > 7000 and F.max() == len(V) - 1 and len(c) == 38
    assert np.isfinite(V).all() and np.ptp(V[:, 0]) > 120          # mm, face-sized
    V2, _, _ = rig_face()
    assert np.array_equal(V, V2)                                     # seeded


def test_rig_expressions_move_what_they_name(rig):
    V, F, c = rig
    ex = rig_expressions(V)
    assert set(ex) == {"jaw-open", "smile", "pucker", "brows-up", "smile-jaw"}
    jaw = ex["jaw-open"] - V
    assert jaw[152, 1] < -5.0 and jaw[152, 2] < 0   # the chin goes down and back
    assert np.abs(jaw[10]).max() < 1e-6       # the forehead's top stays
    assert jaw[14, 1] < jaw[13, 1] - 3.0      # the lower lip leaves the upper one
    smile = ex["smile"] - V
    assert smile[61, 1] > 2.0 and smile[291, 1] > 2.0    # both lip corners rise
    assert np.sign(smile[61, 0]) == np.sign(V[61, 0] - V[291, 0])   # ... and move outwards
    pucker = ex["pucker"] - V
    assert pucker[13, 2] > 2.0 and abs(np.linalg.norm(V[61] - V[291]) -
                                       np.linalg.norm(ex["pucker"][61] - ex["pucker"][291])) > 3.0
    assert (ex["brows-up"] - V)[105, 1] > 2.0
    twice = rig_expressions(V, 1.5)
    assert np.abs(twice["smile"] - V).max() > np.abs(ex["smile"] - V).max()


def test_ict_family_skips_with_a_line_saying_how(tmp_path):
    with pytest.raises(FamilyMissing) as e:
        load_family("ict", tmp_path)
    assert str(e.value).startswith("family 'ict' skipped: ") and "--shared DIR" in str(e.value)
    with pytest.raises(ValueError, match="unknown family 'scan'; known: ict, rig, tracked"):
        load_family("scan")


def _rows(table):
    """Synthetic rows: {(family, controls, method): err_mean}."""
    return [{"family": f, "case": f, "controls": cs, "method": m, "expression": "x", "err_mean": v,
             "err_p95": 2 * v} for (f, cs, m), v in table.items()]


def test_leave_one_family_out_chooses_without_the_held_out_family():
    t = {}
    for f in ("a", "b", "c"):
        for cs in ("38", "dense"):
            t[(f, cs, "nearest")] = 2.0
            t[(f, cs, "good")] = 1.0 if f != "c" else 3.0     # loses on c
            t[(f, cs, "steady")] = 1.5
    t[("b", "38", "refused-on-a")] = 0.1                      # built only on b: never chosen
    rows = _rows(t)
    assert choose(rows, ["a", "b"]) == "good"
    assert choose(rows, ["a", "b", "c"]) == "steady"          # mean 1.0/2 ... vs 0.75 vs 0.833
    text = lofo_table(rows, ["a", "b", "c"])
    line_c = next(l for l in text.splitlines() if l.startswith("c "))
    assert "good" in line_c and " 3.00/ 6.00 vs  2.00/ 4.00" in line_c   # chosen without c, scored on c
    assert text.splitlines()[-1] == "chosen on every family: steady"
    table = family_table(rows, ["a", "b", "c"])
    good = next(l for l in table.splitlines() if l.startswith("good "))
    assert " 3.00/ 6.00*" in good and " 1.00/ 2.00 " in good   # '*' where it does not beat nearest
    partial = next(l for l in table.splitlines() if l.startswith("refused-on-a "))
    assert partial.split()[-2:] == ["-", "-"]                # overall: not where it was refused


def test_family_command_prints_the_tables_and_writes_csv(tmp_path, capsys):
    from o3dface.evaluate.quality import main

    rc = main(["--family", "rig", "--methods", "laplacian convex", "--out", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "## per family and overall" in out and "## leave-one-family-out" in out
    line = next(l for l in out.splitlines() if l.startswith("laplacian convex "))
    base = next(l for l in out.splitlines() if l.startswith("nearest "))
    mine = [float(a) for a, _ in re.findall(r"(\d+\.\d+)/\s*(\d+\.\d+)", line)]
    near = [float(a) for a, _ in re.findall(r"(\d+\.\d+)/\s*(\d+\.\d+)", base)]
    assert len(mine) == len(near) == 4                       # rig 38, rig dense, overall 38, dense
    assert all(m < b for m, b in zip(mine, near))          # beats the baseline, 38 and dense
    with open(tmp_path / "families.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["controls"] for r in rows} == {"38", "dense"}
    assert {r["method"] for r in rows} == {"laplacian convex", "nearest"}
    assert len(rows) == 2 * 2 * 5


@pytest.mark.parametrize("splits", [1, 2], ids=["game-head-1.8k", "fused-lips-7k"])
def test_default_turns_no_triangle_and_crosses_no_lips_on_the_rig(splits):
    """Full expressions and 1.5x on the rig's fused-lip face: DEFAULT turns no triangle over
    where the truth does not, and its lips cross in no more vertical slices than the truth's
    (the pucker's truth overlaps its lips in a slice or two); the nearest-control baseline
    turns dozens (the check can fail)."""
    from o3dface.deform import make_default
    from o3dface.deform.mouth import Mouth, mouth_controls
    from o3dface.evaluate.quality.families import lip_crossings, turned_count
    from o3dface.evaluate.quality.metrics import NearestControl

    V, F, c = rig_face(splits=splits)
    d, near = make_default(V, F, c), NearestControl(V, F, c)
    ids = mouth_controls(c)
    cl, cr = V[ids["inner_lip_corner_l"]], V[ids["inner_lip_corner_r"]]
    a, mid = 0.5 * np.linalg.norm(cl - cr), 0.5 * (cl[0] + cr[0])
    sides = Mouth(V, F, ids).sides
    upper, lower = np.flatnonzero(sides > 0), np.flatnonzero(sides < 0)
    baseline = 0
    for amount in (1.0, 1.5):
        for e, truth in rig_expressions(V, amount).items():
            D = truth[c] - V[c]
            out = d(D)
            assert turned_count(V, out, truth, F) == 0, (amount, e)
            x0, x1 = mid - 0.8 * a, mid + 0.8 * a
            assert lip_crossings(out, upper, lower, x0, x1) <= lip_crossings(truth, upper, lower, x0, x1) + 1, (amount, e)
            baseline += turned_count(V, near(D), truth, F)
    assert baseline > 20
