import csv

import numpy as np
import pytest

from o3dface import cli
from o3dface.evaluate import quality as q
from o3dface.sample import load_target


@pytest.fixture(scope="module")
def geo_a():
    t = load_target("target-a")
    c = q.sample_correspondences("target-a", t.V, t.F)
    return t, q.TargetGeometry.build("target-a", t.V, t.F, t.regions, c.target_vertices)


def test_metrics_of_known_errors(geo_a):
    t, geo = geo_a
    V_true = t.expression("happy")
    m, err = q.frame_metrics(geo, V_true.copy(), V_true)
    from o3dface.evaluate.quality.figures import FIGURES

    assert all(abs(v) < 1e-4 for k, v in m["all"].items() if k not in FIGURES) and not err.any()
    assert m["all"]["turned"] == 0 and m["all"]["lip_follow_pct"] == 0 and m["all"]["lip_open_mm"] > 0.5
    # a rigid shift: every vertex off by 2 mm, normals and Laplacian detail untouched, no seam jump
    m, err = q.frame_metrics(geo, V_true + [0, 2.0, 0], V_true)
    a = m["all"]
    assert np.allclose([a["err_mean"], a["err_p95"], a["err_max"]], 2.0)
    assert a["normal_deg_mean"] < 1e-5 and a["detail_mean"] < 1e-9 and a["seam_mean"] < 1e-9
    # the top region alone shifted by 3 mm: the error there, a 3 mm jump on every top/other seam
    top = t.regions == 0
    m, _ = q.frame_metrics(geo, V_true + np.where(top[:, None], [0, 0, 3.0], 0), V_true)
    assert np.isclose(m["top"]["err_mean"], 3.0) and m["bottom"]["err_mean"] == 0
    assert np.isclose(m["all"]["err_mean"], 3.0 * top.mean())
    E = geo.seams
    crosses_top = top[E[:, 0]] != top[E[:, 1]]
    assert np.isclose(m["all"]["seam_mean"], 3.0 * crosses_top.mean())
    assert m["all"]["detail_mean"] > 0 and m["middle"]["seam_mean"] > 0


def test_region_edges_are_the_borders(geo_a):
    t, geo = geo_a
    E = geo.seams
    assert len(E) > 50 and np.all(t.regions[E[:, 0]] != t.regions[E[:, 1]])
    assert set(map(tuple, np.sort(t.regions[E], axis=1))) <= {(0, 1), (1, 2), (0, 2)}


def test_nearest_baseline_moves_each_vertex_with_its_nearest_control(geo_a):
    t, geo = geo_a
    base = q.NearestControl(t.V, t.F, geo.controls)
    d = np.random.default_rng(1).normal(size=(len(geo.controls), 3))
    V = base(d)
    dist = np.linalg.norm(t.V[:, None] - t.V[geo.controls][None], axis=2)
    assert np.allclose(V - t.V, d[dist.argmin(axis=1)])
    assert np.allclose(q.RestPose(t.V, t.F, geo.controls)(d), t.V)


def test_every_method_beats_the_nearest_baseline_where_it_should(geo_a):
    t, geo = geo_a
    case = q.true_target_cases(t, geo.controls)
    rows, errors, failed = q.evaluate([case], {"target-a": geo})
    assert failed == []
    s = {r["method"]: r for r in q.summarize(rows)}
    assert set(s) == {m[0] for m in q.METHODS} | {"nearest", "rest"}
    for label, _, _ in q.METHODS:
        assert s[label]["err_moving"] < s["nearest"]["err_moving"], label
        assert s[label]["normal_deg_mean"] < s["nearest"]["normal_deg_mean"], label
        assert s[label]["detail_mean"] < s["nearest"]["detail_mean"], label
        assert s[label]["err_moving"] < s["rest"]["err_moving"], label
    # the paper's per-region RBF deficiency: hard region borders jump; the smooth blend does not
    assert s["rbf-regions none (paper)"]["seam_mean"] > 2 * s["rbf-regions smooth"]["seam_mean"]
    # the controls themselves are met: the error at control vertices is ~0 for the exact methods
    assert errors[("target-a", "true-target", "rbf")][:, geo.controls].max() < 0.05
    assert errors[("target-a", "true-target", "rest")].shape == (6, len(t.V))


def test_cross_target_case_retargets_by_the_size_ratio(geo_a):
    t, geo = geo_a
    b = load_target("target-b")
    cb = q.sample_correspondences("target-b", b.V, b.F).target_vertices
    case = q.cross_target_cases(t, geo.controls, b, cb, ["surprise"])
    raw = b.expression("surprise")[cb] - b.V[cb]
    assert case.source == "cross-target" and case.displacements.shape == (1, 38, 3)
    ratio = np.linalg.norm(case.displacements[0]) / np.linalg.norm(raw)
    assert 0.9 < ratio < 1.0                     # target-a is the smaller face (s = 0.95)
    raw = q.cross_target_cases(t, geo.controls, b, cb, ["surprise"], adjust=False)
    assert raw.source == "cross-target-raw" and np.allclose(raw.displacements[0], b.expression("surprise")[cb] - b.V[cb])


def test_command_writes_table_csv_and_pictures(tmp_path, capsys):
    rc = cli.main(["evaluate", "quality", "--targets", "target-a", "--expressions", "happy", "surprise",
                   "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "rbf-regions none (paper)" in out and "nearest" in out and "err_moving" in out
    rows = list(csv.DictReader((tmp_path / "quality.csv").read_text().splitlines()))
    assert {r["expression"] for r in rows} == {"happy", "surprise"}
    assert {r["region"] for r in rows} == {"all", "top", "middle", "bottom"}
    assert {r["source"] for r in rows} == {"true-target", "cross-target"}
    summary = list(csv.DictReader((tmp_path / "summary.csv").read_text().splitlines()))
    assert len(summary) == 4 * 2 * (len(q.METHODS) + 2)            # regions x sources x methods
    assert {r["region"] for r in summary} == {"all", "top", "middle", "bottom"}
    import matplotlib.image as mpimg

    for name in ("heatmap-target-a-true-target.png", "heatmap-target-a-cross-target.png", "bars-target-a.png"):
        img = mpimg.imread(tmp_path / name)
        assert img.shape[0] > 300 and img[..., :3].std() > 0.05
    assert not [p for p in tmp_path.iterdir() if ".tmp" in p.name]


@pytest.mark.parametrize("argv, message", [
    (["--targets", "bunny"], "unknown sample target 'bunny'; known: target-a, target-b"),
    (["--methods", "spline"], "unknown method 'spline'; known: "),
    (["--sources", "tracked"], "source 'tracked' needs --recording"),
    (["--expressions", "bored"], "unknown expression 'bored'; known: disgust, happy"),
])
def test_command_bad_input(tmp_path, capsys, argv, message):
    rc = cli.main(["evaluate", "quality", "--out", str(tmp_path / "q")] + argv)
    err = capsys.readouterr().err
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "q").exists()


def test_recording_sources_true_and_tracked(short_recording, geo_a):
    t, geo = geo_a
    cases = q.recording_cases(str(short_recording), {"target-a": t}, {"target-a": geo.controls},
                              ["true-source", "tracked"])
    assert [c.source for c in cases] == ["true-source", "tracked"]
    for c in cases:
        assert c.labels == ["disgust"] * 9 and c.frames == list(range(27, 36))   # ramp end + hold
        assert np.allclose(c.V_true, t.expression("disgust"), atol=1e-3)
    rows, errors, failed = q.evaluate(cases, {"target-a": geo}, methods=["rbf"])
    s = {(r["method"], r["source"]): r for r in q.summarize(rows)}
    # the chain must do better than no deformation where the face moves, truth or tracked
    # (tracked disgust is the sample's hardest case: about 15 % better than rest, 4.2 vs 4.9 mm)
    assert s[("rbf", "true-source")]["err_moving"] < 0.6 * s[("rest", "true-source")]["err_moving"]
    assert s[("rbf", "tracked")]["err_moving"] < 0.95 * s[("rest", "tracked")]["err_moving"]
    assert s[("rbf", "true-source")]["err_moving"] < s[("rbf", "tracked")]["err_moving"]


def test_tracked_source_is_skipped_with_a_message_when_every_held_frame_is_lost(short_recording, geo_a,
                                                                              monkeypatch):
    t, geo = geo_a
    lost = lambda rec, log=None: (np.full((len(rec), 468, 3), np.nan), np.full((468, 3), np.nan),  # noqa: E731
                                  np.zeros(len(rec), bool))
    monkeypatch.setattr(q.cases, "track_recording", lost)
    said = []
    cases = q.recording_cases(str(short_recording), {"target-a": t}, {"target-a": geo.controls},
                              ["true-source", "tracked"], said.append)
    assert [c.source for c in cases] == ["true-source"]
    assert said == ["tracked: skipped, the tracker lost all 9 frames that hold an expression (0/36 frames tracked)"]


def test_umbrella_laplacian_ignores_a_degenerate_triangles_self_edge():
    L = q.umbrella_laplacian(5, np.array([[0, 1, 2], [2, 2, 3]])).toarray()   # vertex 4 in no triangle
    np.testing.assert_allclose(L[2], [-1 / 3, -1 / 3, 1.0, -1 / 3, 0.0])
    np.testing.assert_allclose(L[3], [0, 0, -1.0, 1.0, 0])
    assert not L[4].any()


def test_true_source_needs_a_readable_first_colour_frame(short_recording, geo_a, tmp_path):
    import shutil

    from o3dface.cli import UserError

    t, geo = geo_a
    rec = tmp_path / "rec"
    shutil.copytree(short_recording, rec, ignore=shutil.ignore_patterns("color"))
    (rec / "color").mkdir()
    with pytest.raises(UserError) as e:
        q.recording_cases(str(rec), {"target-a": t}, {"target-a": geo.controls}, ["true-source"])
    assert str(e.value) == f"{rec}: no colour frames in color/ (needed to anchor the true controls)"
    (rec / "color" / "000000.png").write_bytes(b"not a png")
    with pytest.raises(UserError) as e:
        q.recording_cases(str(rec), {"target-a": t}, {"target-a": geo.controls}, ["true-source"])
    assert str(e.value) == (f"{rec / 'color' / '000000.png'}: frame 0's colour image cannot be read "
                            "(needed to anchor the true controls)")
