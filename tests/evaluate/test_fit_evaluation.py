"""`o3dface evaluate fit`: fit accuracy rows and 38 vs dense driving with perfect controls."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from o3dface.evaluate import fit as ef
from o3dface.evaluate.quality import sample_correspondences
from o3dface.sample import load_target


def test_fit_accuracy_of_the_shipped_picks_themselves_is_zero_and_a_shift_shows():
    t = load_target("target-a")
    c = sample_correspondences("target-a", t.V, t.F)
    same = SimpleNamespace(correspondences=c, ms={"total": 1000.0})
    rows = ef.fit_accuracy("target-a", same, c)
    assert [r["region"] for r in rows] == ["all", "top", "middle", "bottom", "anchored"]
    assert all(r["median_mm"] == 0.0 and r["max_mm"] == 0.0 for r in rows)
    assert rows[0]["points"] == 38 and rows[-1]["points"] == 14 and rows[0]["fit_s"] == 1.0
    assert np.isnan(rows[0]["surface_mm"])                                  # no surface points given
    P = np.zeros((468, 3))
    P[c.source_vertices] = t.V[c.target_vertices] + [0.0, 0.0, 2.0]         # 2 mm in front of each
    rows = ef.fit_accuracy("target-a", SimpleNamespace(correspondences=c, ms={"total": 0}, points=P), c)
    assert np.allclose([r["surface_mm"] for r in rows], 2.0) and rows[0]["median_mm"] == 0.0
    i = c.index("nose_tip")
    moved = c.with_target(i, int(np.argsort(np.linalg.norm(t.V - t.V[c.target_vertices[i]], axis=1))[1]))
    rows = ef.fit_accuracy("target-a", SimpleNamespace(correspondences=moved.with_target(0, -1), ms={"total": 0}), c)
    mid = next(r for r in rows if r["region"] == "middle")
    assert rows[0]["points"] == 37 and 0 < mid["max_mm"] < 10
    metres = SimpleNamespace(correspondences=moved, ms={"total": 0}, points=P / 1000.0)  # the head in metres
    rows_m = ef.fit_accuracy("head", metres, c, V=t.V / 1000.0, unit=1000.0)
    rows_mm = ef.fit_accuracy("target-a", SimpleNamespace(correspondences=moved, ms={"total": 0}, points=P), c)
    assert [r["median_mm"] for r in rows_m] == pytest.approx([r["median_mm"] for r in rows_mm])
    assert [r["surface_mm"] for r in rows_m] == pytest.approx([r["surface_mm"] for r in rows_mm])
    assert max(r["max_mm"] for r in rows_m) > 0


def test_dense_driving_beats_38_with_perfect_controls():
    t = load_target("target-a")
    c = sample_correspondences("target-a", t.V, t.F)
    rng = np.random.default_rng(5)
    face = np.flatnonzero(t.V[:, 2] > np.percentile(t.V[:, 2], 40))        # the front of the head
    extra = [v for v in rng.permutation(face) if v not in set(c.target_vertices.tolist())][:300]
    free = [i for i in range(468) if i not in set(c.source_vertices.tolist())]
    dense = tuple((free[k], int(v)) for k, v in enumerate(extra))           # source ids do not matter here
    rows = ef.driving_rows("target-a", c, replace(c, dense=dense), methods=("rbf",))
    by = {(r["method"], r["controls"]): r for r in rows}
    from o3dface.retarget import rim_vertices

    inside = sum(a not in set(rim_vertices().tolist()) for a, _ in dense)  # the outline rings: left out
    assert by[("rbf", "dense, every point")]["k"] == 338 and by[("rbf", "38")]["k"] == 38
    assert by[("rbf", "dense")]["k"] == 38 + inside < 338
    assert by[("rbf", "dense")]["held_out_mm"] < 0.8 * by[("rbf", "38")]["held_out_mm"]
    assert by[("rest", "dense")]["mean_mm"] == by[("rest", "38")]["mean_mm"] > by[("rbf", "38")]["mean_mm"]


def test_extra_targets_are_checked_before_any_work(tmp_path):
    from o3dface.cli import UserError

    with pytest.raises(UserError, match=r"^evaluate fit --extra: .*nope\.glb"):
        ef.main(["--extra", str(tmp_path / "nope.glb"), "x.json", "--out", str(tmp_path)])
    mp = "tests/assets/mediapipe_face.correspondences.json"
    with pytest.raises(UserError, match=r"^evaluate fit --extra: tests/assets/mediapipe_face.correspondences.json: "
                                        r"not a complete correspondence file for the head part of "
                                        r"tests/assets/ict_character.glb \(9409 vertices\)$"):
        ef.main(["--extra", "tests/assets/ict_character.glb", mp, "--out", str(tmp_path)])
    assert not any(tmp_path.iterdir())
