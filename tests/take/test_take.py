import json
from pathlib import Path

import numpy as np
import pytest

from o3dface import cli
from o3dface.take import runner, spec as take_spec
from o3dface.capture.landmarks import write_landmark_stream
from o3dface.controls import source_vertices
from o3dface.export import load_animation
from o3dface.sample import correspondences_path, load_target
from o3dface.tracking import canonical_mesh

CAM = np.diag([1.0, -1.0, -1.0])      # head (+y up, +z to viewer) -> camera (y down, z away)


def jaw_amounts(T):
    """mm of jaw drop per frame: 12 neutral frames, then a ramp to 8 mm and back."""
    a = np.zeros(T)
    k = np.arange(T - 12)
    a[12:] = 8.0 * np.sin(np.pi * k / max(1, T - 13))
    return a


def make_stream(path, T=30, bad=(), seed=0):
    """A landmark stream: the canonical face opening its jaw (chin and lower lip move down,
    proportionally to how low they sit), with a gentle head turn. Frames in `bad` are NaN."""
    V, _ = canonical_mesh()
    low = np.clip((V[:, 1].max() - V[:, 1]) / np.ptp(V[:, 1]) - 0.55, 0, None) / 0.45   # 0 above the nose
    P = []
    for t, a in enumerate(jaw_amounts(T)):
        head = V.copy()
        head[:, 1] -= a * low
        yaw = 0.05 * np.sin(t / 5.0)
        R = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
        p = head @ R.T @ CAM.T + [10.0, -5.0, 550.0]
        if t in bad:
            p = np.full_like(p, np.nan)
        P.append(p)
    write_landmark_stream(path, np.array(P), fps=30.0)
    return path, low


def run_cli(argv, capsys):
    rc = cli.main(["retarget"] + argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_single_take_writes_every_format(tmp_path, capsys):
    rec, low = make_stream(tmp_path / "take.npz", T=30, bad=(20,))
    out = tmp_path / "out"
    rc, text, err = run_cli(["--recording", str(rec), "--target", "target-a", "--target", "target-b",
                             "--method", "rbf", "--formats", "obj,ply,npz,glb,csv", "--out", str(out),
                             "--no-filter", "--quiet"], capsys)
    assert rc == 0, err
    assert "30 frames, 29 tracked, skipped: non-finite points 1" in text
    s = json.loads((out / "run.json").read_text())
    assert s["tracked"] == 29 and s["skipped"] == {"non-finite points": 1} and s["fps"] == 30.0
    assert set(s["ms_median"]) >= {"pose", "total"} and set(s["deform_ms"]) == {"target-a", "target-b"}
    assert not (out / take_spec.PARTIAL).exists()
    rows = (out / "frames.csv").read_text().splitlines()
    head = rows[0].split(",")
    assert head[:4] == ["frame", "timestamp", "ok", "reason"] and "ms_total" in head and "qw" in head
    assert len(rows) == 1 + 29                    # a frame the source skipped has no row
    for name in ("target-a", "target-b"):
        t = load_target(name)
        a = load_animation(out / name / f"{name}.npz")
        assert len(a["frames"]) == 29 and 20 not in a["frame_index"].tolist()
        assert np.allclose(a["times"], a["frame_index"] / 30.0)
        objs = sorted((out / name / "frames").glob("*.obj"))
        assert len(objs) == 29 == len(list((out / name / "frames").glob("*.ply")))
        assert objs[0].name == "frame_000000.obj"
        assert (out / name / f"{name}.glb").stat().st_size > 29 * len(t.V) * 12
        # the neutral frames stay at rest; the open-jaw frame moves the chin down, not the brow
        c = take_spec.load_target_spec(take_spec.TargetSpec(name)).correspondences
        chin = c.target_vertices[c.index(next(n for n in c.names if "chin" in n))]
        brow = c.target_vertices[[i for i, r in enumerate(c.regions) if r == "top"]]
        assert np.abs(a["frames"][:10] - t.V).max() < 0.05
        peak = int(np.argmax(jaw_amounts(30)[a["frame_index"]]))
        drop = a["frames"][peak, chin] - t.V[chin]
        assert drop[1] < -4.0 and abs(drop[0]) < 1.0
        assert np.abs(a["frames"][peak, brow] - t.V[brow]).max() < 0.5


def test_bad_input_one_message_nothing_written(tmp_path, capsys):
    rec, _ = make_stream(tmp_path / "take.npz", T=4)
    out = tmp_path / "out"
    (tmp_path / "notamesh.ply").write_bytes(b"ply\nnonsense\n")
    (tmp_path / "garbage.npz").write_bytes(b"not a zip")
    corr_b = str(correspondences_path("target-b"))
    cases = [
        (["--recording", str(rec), "--target", "target-a", "--correspondences", corr_b],
         "correspondences .*sample-correspondences-target-b.json: made for another target mesh"),
        (["--recording", str(rec), "--target", str(tmp_path / "notamesh.ply"), "--correspondences", corr_b],
         "target .*notamesh.ply: not a PLY file"),
        (["--recording", str(tmp_path / "garbage.npz"), "--target", "target-a"],
         "garbage.npz: not a landmark NPZ"),
        (["--recording", str(tmp_path / "none"), "--target", "target-a"], "no such file or folder"),
        (["--recording", str(rec), "--target", "target-a", "--method", "spline"],
         "unknown method 'spline'; known: laplacian, rbf, rbf-regions"),
        (["--recording", str(rec), "--target", "target-a", "--formats", "fbx"],
         "unknown output format 'fbx'; known: obj, ply, npz, glb, usd, csv, arkit"),
        (["--recording", str(rec), "--target", "target-a", "--method", "rbf", "--option", "sigma=-3"],
         "method 'rbf' on target-a: "),
        (["--recording", str(rec), "--target", "target-a", "--neutral-frames", "-1"],
         r"neutral frames must be an integer >= 0 \(--neutral-frames\), got -1"),
    ]
    import re

    for argv, message in cases:
        rc, text, err = run_cli(argv + ["--out", str(out), "--quiet"], capsys)
        assert rc == 2, (argv, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("o3dface retarget: error: "), err
        assert re.search(message, lines[0]), lines[0]
        assert not out.exists(), argv


def test_interrupted_run_resumes_to_the_same_result(tmp_path, monkeypatch, capsys):
    rec, _ = make_stream(tmp_path / "take.npz", T=40)
    monkeypatch.setattr(runner, "CHUNK", 8)
    # the same take name in two folders (the glb's animation is named after the take)
    spec = take_spec.TakeSpec(str(rec), [take_spec.TargetSpec("target-a")], str(tmp_path / "a" / "take"),
                             formats=("obj", "npz", "glb", "csv"))
    full = runner.run_take(spec)

    def stop_at_21(done, total, seconds, what):
        if done == 21:
            raise KeyboardInterrupt

    spec_b = take_spec.TakeSpec(**{**spec.__dict__, "out": str(tmp_path / "b" / "take")})
    with pytest.raises(KeyboardInterrupt):
        runner.run_take(spec_b, report=stop_at_21)
    b = tmp_path / "b" / "take"
    assert not (b / "run.json").exists() and not (b / "target-a" / "target-a.npz").exists()
    chunks = sorted((b / take_spec.PARTIAL).glob("track-*.npz"))
    assert [c.name for c in chunks] == ["track-0000000.npz", "track-0000008.npz", "track-0000016.npz"]
    assert not [p for p in b.rglob("*") if ".tmp" in p.name]
    rc, text, err = run_cli(["--recording", str(rec), "--target", "target-a", "--formats", "obj,npz,glb,csv",
                             "--out", str(b), "--resume", "--quiet"], capsys)
    assert rc == 0, err
    assert "resumed after 21 saved frames" in text
    s = json.loads((b / "run.json").read_text())
    assert s["resumed_from_frame"] == 21 and s["tracked"] == 40
    A = load_animation(tmp_path / "a" / "take" / "target-a" / "target-a.npz")
    B = load_animation(b / "target-a" / "target-a.npz")
    assert np.array_equal(A["frame_index"], B["frame_index"])
    assert np.array_equal(A["frames"], B["frames"])      # the tracker's filter state was restored
    objs = sorted((tmp_path / "a" / "take" / "target-a" / "frames").glob("*.obj"))
    assert len(objs) == 40
    assert all(p.read_bytes() == (b / "target-a" / "frames" / p.name).read_bytes() for p in objs)
    glb = "target-a/target-a.glb"
    assert (tmp_path / "a" / "take" / glb).read_bytes() == (b / glb).read_bytes()
    assert (tmp_path / "a" / "take" / "frames.csv").read_text().count("\n") == (b / "frames.csv").read_text().count("\n")
    # a finished run resumed again does nothing; other settings refuse to resume
    assert runner.run_take(take_spec.TakeSpec(**{**spec_b.__dict__, "resume": True}))["resumed"] == "already complete"
    spec_c = take_spec.TakeSpec(**{**spec.__dict__, "out": str(tmp_path / "c")})
    with pytest.raises(KeyboardInterrupt):
        runner.run_take(spec_c, report=stop_at_21)
    with pytest.raises(take_spec.PipelineError, match="made with other settings"):
        runner.run_take(take_spec.TakeSpec(**{**spec_c.__dict__, "resume": True, "method": "rbf", "options": {}}))


def _manifest(tmp_path, n=2):
    recs = [make_stream(tmp_path / "recs" / f"take{i}.npz", T=14 + i)[0] for i in range(n)]
    doc = {"format": "o3dface.manifest", "version": 1,
           "defaults": {"targets": ["target-a"], "formats": ["npz", "csv"], "filter": False},
           "takes": [{"recording": f"recs/take{i}.npz"} for i in range(n)]}
    doc["takes"][-1].update({"targets": [{"target": "target-b"}], "method": "laplacian",
                             "options": {"weights": "cotan"}, "name": "last"})
    p = tmp_path / "takes.json"
    p.write_text(json.dumps(doc))
    return p, doc


def test_manifest_matches_schema_and_runs_on_local_processes(tmp_path, capsys):
    jsonschema = pytest.importorskip("jsonschema")
    p, doc = _manifest(tmp_path)
    schema = json.loads((Path(__file__).parents[2] / "data_schema" / "manifest.schema.json").read_text())
    jsonschema.validate(doc, schema)
    for bad in ({**doc, "defaults": {**doc["defaults"], "out": "x"}},
                {**doc, "takes": doc["takes"] + [{"recording": "x.npz", "metod": "rbf"}]}):
        with pytest.raises(jsonschema.ValidationError, match="Unevaluated properties are not allowed"):
            jsonschema.validate(bad, schema)
    rc, text, err = run_cli(["--manifest", str(p), "--out", str(tmp_path / "out"), "--jobs", "2", "--quiet"], capsys)
    assert rc == 0, err
    assert "2 takes on local processes" in err
    a = load_animation(tmp_path / "out" / "take0" / "target-a" / "target-a.npz")
    b = load_animation(tmp_path / "out" / "last" / "target-b" / "target-b.npz")
    assert len(a["frames"]) == 14 and len(b["frames"]) == 15 and b["meta"]["method"] == "laplacian"
    run_schema = json.loads((Path(__file__).parents[2] / "data_schema" / "run.schema.json").read_text())
    jsonschema.validate(json.loads((tmp_path / "out" / "last" / "run.json").read_text()), run_schema)


def test_folder_of_recordings_on_a_local_dask_cluster(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    for i in range(2):
        make_stream(tmp_path / "recs" / f"r{i}.npz", T=13)
    (tmp_path / "recs" / "notes.txt").write_text("not a recording")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp://", host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        rc, text, err = run_cli(["--manifest", str(tmp_path / "recs"), "--target", "target-a", "--formats", "npz",
                                 "--out", str(tmp_path / "out"), "--scheduler", cluster.scheduler_address,
                                 "--no-filter", "--quiet"], capsys)
    assert rc == 0, err
    assert f"2 takes on the Dask scheduler at {cluster.scheduler_address}" in err
    for i in range(2):
        a = load_animation(tmp_path / "out" / f"r{i}" / "target-a" / "target-a.npz")
        assert len(a["frames"]) == 13
    assert sorted(x.name for x in (tmp_path / "out").iterdir()) == ["r0", "r1"]


def test_a_failing_take_is_reported_and_the_others_finish(tmp_path, capsys):
    p, doc = _manifest(tmp_path)
    doc["takes"].append({"recording": "recs/missing.npz"})
    p.write_text(json.dumps(doc))
    rc, text, err = run_cli(["--manifest", str(p), "--out", str(tmp_path / "out"), "--jobs", "1", "--quiet"], capsys)
    assert rc == 2
    assert "missing: FAILED: no such file or folder:" in text and "1 of 3 takes failed" in err
    assert (tmp_path / "out" / "take0" / "run.json").is_file()


def test_a_take_that_cannot_write_is_reported_and_the_next_still_runs(tmp_path, capsys):
    p, doc = _manifest(tmp_path)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "blocker").write_text("a file where a folder should be")
    doc["takes"][0]["out"] = "blocker/take0"                  # a take's out is relative to --out
    p.write_text(json.dumps(doc))
    rc, text, err = run_cli(["--manifest", str(p), "--out", str(tmp_path / "out"), "--jobs", "1", "--quiet"], capsys)
    assert rc == 2
    assert f"take0: FAILED: Not a directory: {tmp_path / 'out' / 'blocker' / 'take0'}" in text
    assert "1 of 2 takes failed" in err
    assert (tmp_path / "out" / "last" / "run.json").is_file()


@pytest.mark.parametrize("text, message", [
    ("{", "not valid JSON"),
    ('{"format": "x"}', 'not an o3dface manifest'),
    ('{"format": "o3dface.manifest", "version": 1, "takes": []}', "'takes' must be a non-empty list"),
    ('{"format": "o3dface.manifest", "version": 1, "takes": [{"targets": ["target-a"]}]}', "take 0: has no 'recording'"),
    ('{"format": "o3dface.manifest", "version": 1, "takes": [{"recording": "a.npz"}]}',
     "take 0: 'targets' must be a non-empty list"),
    ('{"format": "o3dface.manifest", "version": 1, "defaults": ["target-a"], "takes": [{"recording": "a.npz"}]}',
     "'defaults' must be an object"),
    ('{"format": "o3dface.manifest", "version": 1, "takes": [{"recording": "a.npz", "targets": ["target-a"], '
     '"metod": "laplacian"}]}', "take 0: unknown key 'metod'; known: recording, name, out, targets, method, "),
    ('{"format": "o3dface.manifest", "version": 1, "defaults": {"out": "x"}, "takes": [{"recording": "a.npz"}]}',
     "defaults: unknown key 'out'; known: targets, method, options, formats, neutral_frames, filter, glb_basis"),
    ('{"format": "o3dface.manifest", "version": 1, "takes": [{"recording": 5, "targets": ["target-a"]}]}',
     "take 0: 'recording' must be a string, got 5"),
    ('{"format": "o3dface.manifest", "version": 1, "takes": [{"recording": "a.npz", "targets": [{"target": 5}]}]}',
     "take 0: target 0 must be a name, a path or an object with 'target'"),
    ('{"format": "o3dface.manifest", "version": 1, "defaults": {"neutral_frames": "ten"}, '
     '"takes": [{"recording": "a.npz", "targets": ["target-a"]}]}',
     "take 0: 'neutral_frames' must be an integer >= 0, got 'ten'"),
    ('{"format": "o3dface.manifest", "version": 1, "takes": [{"recording": "a.npz", "targets": ["target-a"], '
     '"options": "sigma=3"}]}', "take 0: 'options' must be an object, got 'sigma=3'"),
    ('{"format": "o3dface.manifest", "version": 1, "takes": [{"recording": "a.npz", "targets": ["target-a"], '
     '"filter": "no"}]}', "take 0: 'filter' must be true or false, got 'no'"),
    ('{"format": "o3dface.manifest", "version": 1, "takes": [{"recording": "a.npz", "targets": ["target-a"], '
     '"formats": 5}]}', "take 0: 'formats' must be a list of formats, got 5"),
])
def test_manifest_errors(tmp_path, capsys, text, message):
    p = tmp_path / "m.json"
    p.write_text(text)
    rc, out, err = run_cli(["--manifest", str(p), "--out", str(tmp_path / "out")], capsys)
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_a_fresh_run_in_an_old_folder_leaves_nothing_stale(tmp_path, capsys):
    out = tmp_path / "out"
    long_rec, _ = make_stream(tmp_path / "long.npz", T=16)
    short_rec, _ = make_stream(tmp_path / "short.npz", T=13)
    base = ["--target", "target-a", "--formats", "obj,csv", "--out", str(out), "--quiet"]
    assert run_cli(["--recording", str(long_rec)] + base, capsys)[0] == 0
    (out / "target-a" / "frames" / ".frame_000001.abc.tmp.obj").write_text("torn")
    (out / ".frames.xyz.tmp.csv").write_text("torn")
    (out / "notes").mkdir()
    (out / "notes" / ".draft.1.tmp.txt").write_text("not ours: --out may hold other things")
    rc, _, err = run_cli(["--recording", str(short_rec)] + base, capsys)
    assert rc == 2 and "holds a finished take (run.json); pass --force" in err     # not overwritten unasked
    assert run_cli(["--recording", str(short_rec), "--force"] + base, capsys)[0] == 0
    names = sorted(p.name for p in (out / "target-a" / "frames").iterdir())
    assert names == [f"frame_{i:06d}.obj" for i in range(13)]
    assert not (out / ".frames.xyz.tmp.csv").exists() and (out / "notes" / ".draft.1.tmp.txt").is_file()
    assert json.loads((out / "run.json").read_text())["tracked"] == 13


def test_rendered_rgbd_recording_end_to_end(short_recording, tmp_path, capsys):
    pygltflib = pytest.importorskip("pygltflib")
    out = tmp_path / "out"
    rc, text, err = run_cli(["--recording", str(short_recording), "--target", "target-b", "--method",
                             "laplacian", "--option", "weights=cotan", "--formats", "npz,glb,csv",
                             "--glb-basis", "pca", "--out", str(out), "--quiet"], capsys)
    assert rc == 0, err
    s = json.loads((out / "run.json").read_text())
    assert s["tracked"] == 36 and s["options"] == {"weights": "cotan"}
    assert {"detect", "landmarks", "lift", "pose", "total"} <= set(s["ms_median"])
    a = load_animation(out / "target-b" / "target-b.npz")
    t = load_target("target-b")
    # held disgust: the upper lip pulls the mouth corners up ~7-8 mm (ground truth), tracked too
    c = take_spec.load_target_spec(take_spec.TargetSpec("target-b")).correspondences
    corners = c.target_vertices[[c.index("mouth_corner_l"), c.index("mouth_corner_r")]]
    held = a["frames"][-4:].mean(axis=0)
    true = t.expression("disgust")
    assert np.all(held[corners, 1] - t.V[corners, 1] > 4.0)
    assert np.abs(held[corners, 1] - true[corners, 1]).max() < 3.0
    still = np.linalg.norm(a["frames"][:18] - t.V, axis=2)         # the still neutral frames stay put,
    assert still.mean() < 0.5 and still.max() < 4.0                 # up to the tracker's jitter
    g = pygltflib.GLTF2().load(str(out / "target-b" / "target-b.glb"))
    assert 1 <= len(g.meshes[0].primitives[0].targets) <= 2 * 36           # a + and a - target per component
    assert g.meshes[0].extras["targetNames"][0] in ("pc_000+", "pc_000-")
    rows = (out / "frames.csv").read_text().splitlines()
    assert len(rows) == 37 and all(r.split(",")[2] == "1" for r in rows[1:])


def test_the_recording_is_closed_when_a_take_fails_before_tracking(tmp_path, monkeypatch):
    rec, _ = make_stream(tmp_path / "take.npz", T=4)
    opened = []
    real_open = take_spec.open_recording

    def spy(path):
        src = real_open(path)
        real_close = src.close
        src.closes = 0

        def close():
            src.closes += 1
            real_close()
        src.close = close
        opened.append(src)
        return src

    def full_disk(out, targets):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(take_spec, "open_recording", spy)
    monkeypatch.setattr(runner, "_start_over", full_disk)
    spec = take_spec.TakeSpec(str(rec), [take_spec.TargetSpec("target-a")], str(tmp_path / "out"), filter=False)
    with pytest.raises(OSError, match="No space left"):
        runner.run_take(spec)
    assert len(opened) == 1 and opened[0].closes == 1


def test_frames_csv_keeps_clock_time_stamps_to_the_microsecond(tmp_path, capsys):
    P = np.stack([canonical_mesh()[0] @ CAM.T + [0, 0, 550.0]] * 12)
    stamps = 1_765_000_000.0 + np.arange(12) / 30.0          # a tracker's wall-clock seconds
    rec = write_landmark_stream(tmp_path / "clock.npz", P, timestamps=stamps, fps=30.0)
    out = tmp_path / "out"
    rc, text, err = run_cli(["--recording", str(rec), "--target", "target-a", "--formats", "csv",
                             "--out", str(out), "--no-filter", "--quiet"], capsys)
    assert rc == 0, err
    import csv

    got = [float(r["timestamp"]) for r in csv.DictReader((out / "frames.csv").read_text().splitlines())]
    np.testing.assert_allclose(got, stamps, rtol=0, atol=1e-6)


def test_a_colour_video_with_cuts_says_so_in_frames_csv_and_run_json(tmp_path, capsys, clips, videos):
    import csv

    frames, truth = clips["cut"]
    video = tmp_path / "cut.avi"
    videos.write_video(video, frames)
    out = tmp_path / "out"
    rc, text, err = run_cli(["--recording", str(video), "--target", "target-a", "--formats", "csv",
                             "--out", str(out), "--quiet"], capsys)
    assert rc == 0, err
    rows = list(csv.DictReader((out / "frames.csv").read_text().splitlines()))
    assert len(rows) == len(frames) and {"face_px", "shot", "flags"} <= set(rows[0])
    shots = [t["shot"] for t in truth]
    assert [int(r["shot"]) for r in rows] == shots
    other = [r for r, s in zip(rows, shots) if s == 1]
    assert all(r["ok"] == "0" and r["reason"] == "performer not in view (1 other face)" for r in other)
    assert all(float(r["face_px"]) > 100 for r, s in zip(rows, shots) if s == 0)
    v = json.loads((out / "run.json").read_text())["video"]
    assert v["shots"] == 3 and v["performer_not_in_view"] == len(other)
    assert v["cuts_at_frames"] == [i for i in range(1, len(shots)) if shots[i] != shots[i - 1]]


def test_face_auto_takes_the_performer_not_whoever_comes_first(tmp_path, capsys, clips, videos):
    import csv

    frames, truth = clips["other_first"]
    video = tmp_path / "other_first.avi"
    videos.write_video(video, frames)
    joins = next(i for i, t in enumerate(truth) if len(t["layers"]) == 2)
    rows = {}
    for face in ("largest", "auto", None):                        # None: the default, auto for a video file
        out = tmp_path / str(face)
        rc, text, err = run_cli(["--recording", str(video), "--target", "target-a", "--formats", "csv",
                                 "--out", str(out), "--quiet"] + (["--face", face] if face else []), capsys)
        assert rc == 0, err
        rows[face] = list(csv.DictReader((out / "frames.csv").read_text().splitlines()))
    assert all(r["ok"] == "1" for r in rows["largest"])          # the other person, from frame 0
    auto = rows["auto"]
    assert [r["ok"] for r in rows[None]] == [r["ok"] for r in auto]
    assert all(r["ok"] == "0" and r["reason"] == "performer not in view (1 other face)" for r in auto[:joins])
    assert all(r["ok"] == "1" and float(r["face_px"]) > 90 for r in auto[joins:])   # the performer, larger
    with pytest.raises(SystemExit) as exc:
        run_cli(["--recording", str(video), "--target", "target-a", "--out", str(tmp_path / "x"),
                 "--face", "first"], capsys)
    assert exc.value.code == 2
    assert ("argument --face: 'first' is not 'largest', 'auto', a number >= 1 or a person P1, P2, ... "
            "(o3dface faces CLIP lists them)") in capsys.readouterr().err
