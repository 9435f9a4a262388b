"""The topologies with ground truth, the mouth / back-of-head figures, and the rule that every
documented method beats the nearest-control baseline on every topology (or is refused)."""

import numpy as np
import pytest

from o3dface.deform import DeformError, make_deformer
from o3dface.mesh.graph import boundary_vertices
from o3dface.deform.falloff import control_spread, surface_distance
from o3dface.evaluate import quality as q
from o3dface.evaluate.quality.figures import frame_figures
from o3dface.evaluate.quality.topology import MASK_REACH, TOPOLOGIES, dense_controls, load_topology


@pytest.fixture(scope="module")
def topo():
    return {k: load_topology("target-a", k) for k in TOPOLOGIES}


@pytest.fixture(scope="module")
def geos(topo):
    return {k: q.TargetGeometry.build(T.target.name, T.target.V, T.target.F, T.target.regions, T.controls)
            for k, T in topo.items()}


def test_topologies(topo):
    face, mask, closed, head = (topo[k].target for k in ("face", "mask", "closed-mouth", "head"))
    assert face.name == "target-a" and mask.name == "target-a/mask" and head.name == "target-a/head"
    # the mask's rim runs through the face: within the crop reach of a control, everywhere
    rim = boundary_vertices(mask.F, len(mask.V))
    d = surface_distance(mask.V, mask.F, topo["mask"].controls)
    assert len(mask.V) < 0.6 * len(face.V)
    assert d[rim].max() <= MASK_REACH * control_spread(mask.V, topo["mask"].controls) + 1e-9
    # the stitched mouth: the face's triangles plus a strip, and one boundary loop fewer round the lips
    assert np.array_equal(closed.F[:len(face.F)], face.F) and 8 <= len(closed.F) - len(face.F) <= 30
    assert len(boundary_vertices(closed.F, len(closed.V))) < len(boundary_vertices(face.F, len(face.V))) - 8
    # the head: bigger, same truth at the same controls (same identity, same surface points)
    assert len(head.V) > len(face.V) and len(np.unique(topo["head"].controls)) == 38
    for k in ("mask", "head"):
        D = topo[k].target.expression("happy")[topo[k].controls] - topo[k].target.V[topo[k].controls]
        D0 = face.expression("happy")[topo["face"].controls] - face.V[topo["face"].controls]
        assert np.abs(D - D0).max() < (0.01 if k == "mask" else 1.5)


def test_figures(topo, geos):
    head, geo = topo["head"].target, geos["head"]
    assert len(geo.figures.back) > 1000 and len(geos["mask"].figures.back) == 0
    truth = head.expression("surprise")
    f = frame_figures(geo.figures, head.V, truth, truth)
    assert f["turned"] == 0 and f["lip_follow_pct"] == 0 and f["lip_open_mm"] > 10
    assert 0 < f["back_pct"] < 2   # ICT's brow raise pulls the scalp a little, even at the back
    # the upper lip dragged down with the lower one: ~100 %
    drag = truth.copy()
    d = truth - head.V
    drag[geo.figures.upper] = head.V[geo.figures.upper] + d[geo.figures.lower].mean(axis=0)
    assert 80 < frame_figures(geo.figures, head.V, drag, truth)["lip_follow_pct"] < 120
    # the whole head carried 1 mm: back of the head 1 mm over the eye-corner distance
    f = frame_figures(geo.figures, head.V, head.V + [0, 1.0, 0], truth)
    assert np.isclose(f["back_pct"], 100.0 / geo.figures.eye_mm)
    # a triangle near the mouth turned over counts, one the truth turns too does not
    flip = truth.copy()
    tri = geo.figures.F[geo.figures.mouth_tris[0]]
    flip[tri[0]], flip[tri[1]] = truth[tri[1]], truth[tri[0]]
    assert frame_figures(geo.figures, head.V, flip, truth)["turned"] >= 1
    assert frame_figures(geo.figures, head.V, flip, flip)["turned"] == 0


@pytest.mark.parametrize("name", ["target-a", "target-b"])
def test_every_method_beats_the_baseline_on_every_topology(name):
    """Both identities, all six expressions (uniform weights lost on MediaPipe's face only on
    target-b's jaw-open before they were refused there)."""
    topo = {k: load_topology(name, k) for k in TOPOLOGIES}
    geos = {T.target.name: q.TargetGeometry.build(T.target.name, T.target.V, T.target.F, T.target.regions, T.controls)
            for T in topo.values()}
    cases = [q.true_target_cases(T.target, T.controls) for T in topo.values()]
    rows, _, failed = q.evaluate(cases, geos)
    # uniform weights are refused on joined lips (the stitched mouth, MediaPipe's closed-over one)
    refused = {(target, label) for target, label, _ in failed}
    assert refused == {(f"{name}/closed-mouth", "laplacian uniform"), (f"{name}/mediapipe", "laplacian uniform")}
    assert all("use mouth='auto'" in msg for _, _, msg in failed)
    for k, T in topo.items():
        s = {r["method"]: r for r in q.summarize([r for r in rows if r["target"] == T.target.name])}
        for label, _, _ in q.METHODS:
            if (T.target.name, label) in refused:
                continue
            for m in ("err_mean", "err_p95", "turned"):
                assert s[label][m] < s["nearest"][m], (k, label, m)
    head = {r["method"]: r for r in q.summarize([r for r in rows if r["target"] == f"{name}/head"])}
    assert head["rbf (paper)"]["back_pct"] > 3 and head["laplacian convex"]["back_pct"] < 1
    assert head["laplacian convex"]["lip_follow_pct"] < 35


@pytest.mark.parametrize("label, name, options", q.REFUSED, ids=[r[0] for r in q.REFUSED])
def test_refused_options_say_why(topo, label, name, options):
    T = topo["face"]
    with pytest.raises(DeformError) as e:
        make_deformer(name, T.target.V, T.target.F, T.controls, **options)
    msg = str(e.value)
    assert msg.startswith(f"{name}: ") and ("use" in msg or "needs" in msg), msg


def test_dense_controls(topo):
    T = topo["head"]
    ids, names = dense_controls(T.target.V, T.target.F, T.controls)
    assert len(ids) == 468 == len(set(ids.tolist())) and np.array_equal(ids[:38], T.controls)
    assert names[:2] == ["chin_bottom", "inner_upper_lip"] and names[38:] == [None] * 430
    d = surface_distance(T.target.V, T.target.F, T.controls)
    assert d[ids].max() <= MASK_REACH * control_spread(T.target.V, T.controls) + 1e-9


def test_command_with_topologies(tmp_path, capsys):
    import csv

    from o3dface import cli

    rc = cli.main(["evaluate", "quality", "--targets", "target-a", "--topology", "mask", "head", "--expressions",
                   "surprise", "--sources", "true-target", "--methods", "laplacian convex", "--no-plots",
                   "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "## topology mask" in out and "## topology head" in out and "## every topology" in out
    rows = list(csv.DictReader((tmp_path / "summary.csv").read_text().splitlines()))
    assert {r["topology"] for r in rows} == {"mask", "head"}
    head = [r for r in rows if r["topology"] == "head" and r["method"] == "laplacian convex" and r["region"] == "all"]
    assert len(head) == 1 and float(head[0]["back_pct"]) < 1 and float(head[0]["lip_follow_pct"]) < 35
    rc = cli.main(["evaluate", "quality", "--controls", "468", "--recording", "sample", "--sources", "tracked",
                   "--out", str(tmp_path / "q")])
    err = capsys.readouterr().err
    assert rc == 2 and "drives the 38 controls only; use --controls 38" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("name", ["target-a", "target-b"])
def test_default_turns_no_mouth_triangle_over(name):
    """The DEFAULT turns no mouth triangle over on any topology, at any of the six expressions,
    from the target's own or the other identity's controls. Without slivers='hold' (the
    DEFAULT before) two turn, both slivers the meshes' triangulations made, folding over a
    speck: head-a's smile at the right mouth corner (0.40 mm high, 162 degrees at the
    mouth-corner control), MediaPipe-a's jaw-open at the left lip corner (0.62 mm high).
    "Sliver": rest height under 10% of the mesh's median edge; "speck": the area turned over
    under 10% of its median triangle's (at most 1.7 mm² of 24 mm²)."""
    from o3dface.deform import DEFAULT, make_default
    from o3dface.evaluate.quality.cases import cross_target_cases, true_target_cases
    from o3dface.evaluate.quality.figures import FigureSets, turned_triangles

    assert DEFAULT[1].get("slivers") == "hold"
    other = "target-b" if name == "target-a" else "target-a"
    seen = []
    for kind in TOPOLOGIES:
        top, perf = load_topology(name, kind), load_topology(other, kind)
        t, c = top.target, top.controls
        d, sets = make_default(t.V, t.F, c), FigureSets.build(t.V, t.F, c)
        free = make_default(t.V, t.F, c, slivers="free")
        for case in (true_target_cases(t, c), cross_target_cases(t, c, perf.target, perf.controls)):
            for label, D, Vt in zip(case.labels, case.displacements, case.V_true):
                assert len(turned_triangles(sets, t.V, d(D), Vt)) == 0, (kind, case.source, label)
                V = free(D)
                turned = turned_triangles(sets, t.V, V, Vt)
                # since the fall-off starts at the controls' region's edge (issue 22), free slivers
                # also let one 1.0 mm-high triangle at head-a's mouth turn on 'happy': at most 2
                assert len(turned) <= 2, (kind, case.source, label, turned)
                seen += [(kind, int(tri)) for tri in turned]
    if name == "target-a":       # what the sliver rows are for: without them slivers do turn there
        assert {kind for kind, _ in seen} >= {"head"}, seen


def test_a_zero_area_triangle_is_never_counted_as_turned():
    """A triangle of (near) zero rest area has no normal to turn: a mirror turns both of these
    over, only the well-shaped one counts."""
    from o3dface.evaluate.quality.figures import FigureSets, turned_triangles

    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0], [0.5, 1e-9, 0]], float)
    F = np.array([[0, 1, 2], [0, 3, 4]])            # the second: 1e-9 high
    e = np.zeros(0, np.int64)
    sets = FigureSets(F, np.array([0, 1]), e, e, e, 1.0)
    assert list(turned_triangles(sets, V, V * [1, -1, 1], V)) == [0]
    assert list(turned_triangles(sets, V, V, V)) == []


def _derive_script():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "scripts" / "derive_mediapipe_topology.py"
    spec = importlib.util.spec_from_file_location("derive_mediapipe_topology", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("name", ["target-a", "target-b"])
def test_mediapipe_topology(name):
    """MediaPipe's canonical face on the sample target: its own triangles, every vertex on the
    target's surface, the truth the target's own interpolated, controls at the preset's own
    MediaPipe vertices, lips on their own lips and (nearly) no folds."""
    from importlib import resources

    import open3d as o3d

    from o3dface.controls import source_vertices
    from o3dface.deform.mouth import Mouth, mouth_controls
    from o3dface.evaluate.quality.topology import MEDIAPIPE
    from o3dface.sample import load_target
    from o3dface.tracking import canonical_mesh

    T = load_topology(name, "mediapipe")
    mp, ict = T.target, load_target(name)
    assert mp.name == f"{name}/mediapipe" and mp.V.shape == (468, 3) and mp.deltas.shape == (53, 468, 3)
    assert np.array_equal(mp.F, canonical_mesh()[1])
    assert np.array_equal(T.controls, source_vertices()) and len(set(T.controls.tolist())) == 38
    # the neutral lies on the target's surface
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(ict.V.astype(np.float32), ict.F.astype(np.uint32))
    assert scene.compute_distance(mp.V.astype(np.float32)).numpy().max() < 1e-3
    # the truth: the target's own expression at the same surface points (interpolated)
    with np.load(str(resources.files("o3dface").joinpath("data", f"{MEDIAPIPE[name]}.npz"))) as d:
        corners, bary = ict.F[d["anchor_triangles"]], d["anchor_barycentric"]
    assert np.allclose(bary.sum(axis=1), 1) and bary.min() >= -1e-6
    assert np.abs(mp.V - np.einsum("nk,nkc->nc", bary, ict.V[corners])).max() < 1e-9
    for expr in ("surprise", "happy"):
        truth = np.einsum("nk,nkc->nc", bary, ict.expression(expr)[corners])
        assert np.abs(mp.expression(expr) - truth).max() < 2e-3
        assert np.abs(mp.expression(expr) - mp.V).max() > 5
    # the controls near the sample's hand picks (the fit: ~3-4 mm median)
    picks = ict.V[load_topology(name, "face").controls]
    gap = np.linalg.norm(mp.V[T.controls] - picks, axis=1)
    assert np.median(gap) < 3.5 and gap.max() < 11   # the farthest: the inner lower lip, on the slit's rim
    # lips where they belong: MediaPipe's upper inner lip on the target's upper lip, lower on lower
    sides = Mouth(ict.V, ict.F, mouth_controls(load_topology(name, "face").controls)).sides
    side = np.einsum("nk,nk->n", bary, sides[corners])
    mod = _derive_script()
    assert (side[list(mod.UPPER)] >= 0).all() and (side[list(mod.LOWER)] <= 0).all()
    assert side[13] > 0.5 and side[14] < -0.5
    # a plausible wrap: at most one fold (target-a's: a sub-millimetre sliver at a mouth corner)
    Vc, _ = canonical_mesh()
    assert len(mod.folds(ict, mp.V, mp.F, Vc)) <= (1 if name == "target-a" else 0)


def test_mediapipe_folds_are_found():
    """The derivation's fold count sees a wrap turned inside out, and a vertex pushed across its
    neighbours."""
    from o3dface.sample import load_target
    from o3dface.tracking import canonical_mesh

    mod = _derive_script()
    T, ict = load_topology("target-b", "mediapipe"), load_target("target-b")
    Vc, Fc = canonical_mesh()
    assert len(mod.folds(ict, T.target.V, Fc, Vc)) == 0
    assert len(mod.folds(ict, T.target.V, Fc[:, ::-1], Vc)) > 0.9 * len(Fc)
    W = T.target.V.copy()
    W[4] += 3 * (W[1] - W[4])    # the nose tip pushed past a neighbour
    assert len(mod.folds(ict, W, Fc, Vc)) > 0


def test_mediapipe_with_dense_controls_is_skipped(tmp_path, capsys):
    from o3dface import cli

    rc = cli.main(["evaluate", "quality", "--targets", "target-a", "--topology", "face", "mediapipe", "--controls",
                   "468", "--expressions", "happy", "--sources", "true-target", "--methods", "laplacian convex",
                   "--no-plots", "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "## topology face" in out and "## topology mediapipe" not in out
    assert "mediapipe: skipped with --controls 468" in err
    rc = cli.main(["evaluate", "quality", "--topology", "mediapipe", "--controls", "468", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "--topology mediapipe with --controls 468: its 468 vertices are MediaPipe's landmarks" in err


def test_command_plots_around_a_refused_method(tmp_path, capsys):
    """A method refused on one topology (uniform weights on the stitched mouth) is reported and
    left out of that topology's plots; the others are drawn."""
    from o3dface import cli

    rc = cli.main(["evaluate", "quality", "--targets", "target-a", "--topology", "closed-mouth", "--expressions",
                   "surprise", "--sources", "true-target", "--methods", "laplacian uniform", "laplacian convex",
                   "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "target-a/closed-mouth: laplacian uniform skipped: DeformError: laplacian: weights='uniform'" in err
    assert (tmp_path / "heatmap-target-a-closed-mouth-true-target.png").stat().st_size > 1000
    table = out.split("## topology closed-mouth")[1]
    assert "laplacian convex" in table and "laplacian uniform" not in table


def test_dense_counterparts_pair_the_same_face_points_across_identities():
    """The performer's dense points are the ones matching the target's (not its own farthest-
    point samples, which pair unrelated points by index): on the same mesh they are the same
    vertices, and across identities the retargeting scale is the 38's (before: 0.06)."""
    from o3dface.evaluate.quality.topology import dense_controls, dense_counterpart
    from o3dface.retarget import Retargeter

    a, b = load_topology("target-a", "face"), load_topology("target-b", "face")
    ids, _ = dense_controls(a.target.V, a.target.F, a.controls)
    same = dense_counterpart(a.target.V, ids, len(a.controls), a.target.V, a.target.F, a.controls)
    np.testing.assert_array_equal(same, ids)
    other = dense_counterpart(a.target.V, ids, len(a.controls), b.target.V, b.target.F, b.controls)
    assert len(other) == len(ids) and (other[:38] == b.controls).all()
    s38 = Retargeter(b.target.V[b.controls], a.target.V[a.controls]).scale
    s_dense = Retargeter(b.target.V[other], a.target.V[ids]).scale
    assert abs(s_dense / s38 - 1) < 0.05, (s_dense, s38)
    d = np.linalg.norm(b.target.V[other] - b.target.V[other].mean(0), axis=1)
    assert np.unique(other).size > 0.9 * len(other) and d.std() > 10      # spread over the face, few repeats
