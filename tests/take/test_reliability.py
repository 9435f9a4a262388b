"""Faults around takes: locks, resume after SIGKILL, batches whose takes fail alone."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from o3dface import cli
from o3dface.export import load_animation
from o3dface.take import lock, manifest, runner, spec as take_spec
from test_take import _manifest, make_stream

ROOT = Path(__file__).parents[2]


def run_cli(argv, capsys):
    rc = cli.main(["retarget"] + argv)
    out, err = capsys.readouterr()
    return rc, out, err


def _dead_pid():
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_a_second_run_into_a_locked_folder_is_refused_naming_the_first(tmp_path, capsys):
    import socket

    rec, _ = make_stream(tmp_path / "take.npz", T=14)
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / lock.LOCK_NAME).write_text(f"{holder.pid} {socket.gethostname()}\n")
        rc, text, err = run_cli(["--recording", str(rec), "--target", "target-a", "--out", str(out), "--quiet"], capsys)
        assert rc == 2
        assert err.strip() == (f"o3dface retarget: error: {out}: is being written by another run (process "
                               f"{holder.pid}); wait for it to finish, or remove {out / lock.LOCK_NAME} if that run is gone")
        assert sorted(p.name for p in out.iterdir()) == [lock.LOCK_NAME]      # nothing written
    finally:
        holder.kill()
        holder.wait()
    # the holder is gone: its lock is stale and taken over, and released at the end
    rc, text, err = run_cli(["--recording", str(rec), "--target", "target-a", "--out", str(out), "--quiet"], capsys)
    assert rc == 0, err
    assert (out / "run.json").is_file() and not (out / lock.LOCK_NAME).exists()


def test_a_stale_lock_of_a_dead_process_is_taken_over(tmp_path):
    import socket

    (tmp_path / lock.LOCK_NAME).write_text(f"{_dead_pid()} {socket.gethostname()}\n")
    with lock.folder_lock(tmp_path) as p:
        assert p.read_text().split()[0] == str(os.getpid())
    assert not p.exists()


def test_two_takes_resolving_to_one_folder_are_refused(tmp_path, capsys):
    p, doc = _manifest(tmp_path)
    doc["takes"][0]["out"] = "o"
    doc["takes"][1]["out"] = "x/../o"
    p.write_text(json.dumps(doc))
    rc, text, err = run_cli(["--manifest", str(p), "--out", str(tmp_path / "out"), "--quiet"], capsys)
    assert rc == 2
    o = tmp_path / "out"
    assert f"takes 0 and 1 write to one folder ({o / 'o'} and {o / 'x/../o'} are both {o / 'o'})" in err
    assert not (o / "o").exists()


def test_nothing_readable_leaves_nothing_in_out(tmp_path, capsys):
    rec, _ = make_stream(tmp_path / "take.npz", T=3, bad=(0, 1, 2))
    out = tmp_path / "out"
    rc, text, err = run_cli(["--recording", str(rec), "--target", "target-a", "--out", str(out), "--quiet"], capsys)
    assert rc == 2
    assert err.strip().endswith("no frame could be read (3 skipped: non-finite points: 3); nothing written"), err
    assert not out.exists()


class _DieWithSignal:
    """Unpickling this in a worker kills the worker (as a native crash would)."""

    def __reduce__(self):
        return (os.abort, ())


def test_a_worker_that_dies_fails_its_take_alone(tmp_path):
    p, doc = _manifest(tmp_path)
    specs = manifest.load_manifest(p, tmp_path / "out")
    docs = [s.to_dict() for s in specs]
    docs.insert(1, {"name": "crash", "bomb": _DieWithSignal()})
    results = list(manifest._run_local(docs, jobs=2))
    assert len(results) == 3
    by_name = {r["name"]: r for r in results}
    assert by_name["crash"]["error"] == "its worker process died (signal SIGABRT); the other takes went on"
    assert all("error" not in by_name[s.name] for s in specs)


def test_a_manifest_with_a_bad_take_on_two_jobs_reports_each_and_exits_2(tmp_path, capsys):
    p, doc = _manifest(tmp_path)
    doc["takes"].insert(0, {"recording": "recs/missing.npz"})
    (tmp_path / "recs" / "bad.json").write_text('{"frames": ' + "[" * 100 + "]" * 100 + "}")
    doc["takes"].insert(2, {"recording": "recs/bad.json"})
    p.write_text(json.dumps(doc))
    rc, text, err = run_cli(["--manifest", str(p), "--out", str(tmp_path / "out"), "--jobs", "2", "--quiet"], capsys)
    assert rc == 2
    failed = [line for line in text.splitlines() if "FAILED" in line]
    assert len(failed) == 2
    assert any(line.startswith("missing: FAILED: no such file or folder:") for line in failed)
    assert any(line.startswith("bad: FAILED: ") and "JSON nested deeper than 64 levels" in line for line in failed)
    assert "2 of 4 takes failed" in err
    for name in ("take0", "last"):
        assert (tmp_path / "out" / name / "run.json").is_file()


# ------------------------------------------------------------------------- resume after SIGKILL

_RUN = ("import sys, o3dface.take.runner as r; r.CHUNK = 16; from o3dface import cli; "
        "sys.exit(cli.main(['retarget'] + sys.argv[1:]))")


def _retarget(args, **kw):
    return subprocess.Popen([sys.executable, "-c", _RUN] + args, cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, **kw)


def _comparable(out):
    """Every output of a finished take, with what legitimately differs run to run (timings,
    the NPZ's zip time stamps) taken out: everything else must be byte-identical."""
    got = {}
    for p in sorted(out.rglob("*")):
        rel = str(p.relative_to(out))
        if p.is_dir():
            continue
        if p.suffix == ".npz":
            a = load_animation(p)
            got[rel] = {k: (v.tobytes() if isinstance(v, np.ndarray) else v) for k, v in a.items()}
        elif p.name == "frames.csv":
            rows = [r.split(",") for r in p.read_text().splitlines()]
            keep = [i for i, c in enumerate(rows[0]) if not c.startswith("ms_")]
            got[rel] = [[r[i] for i in keep if i < len(r)] for r in rows]
        elif p.name == "run.json":
            s = json.loads(p.read_text())
            got[rel] = {k: v for k, v in s.items() if k not in ("seconds", "ms_median", "deform_ms", "resumed_from_frame")}
        else:
            got[rel] = p.read_bytes()
    return got


def _kill_when(proc, done, timeout=60):
    """SIGKILL `proc` as soon as done() is true (polled every ms); False if it ended first."""
    t = time.perf_counter()
    while proc.poll() is None and time.perf_counter() - t < timeout:
        if done():
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            return True
        time.sleep(0.001)
    return False


def test_resume_after_sigkill_at_random_points_is_identical_to_an_uninterrupted_run(tmp_path):
    rec, _ = make_stream(tmp_path / "take.npz", T=600, seed=3)
    args = lambda out: ["--recording", str(rec), "--target", "target-a", "--formats", "npz,glb,csv",
                        "--out", str(out), "--quiet"]           # the filter on: its state must carry over
    full = _retarget(args(tmp_path / "a" / "take"))
    assert full.wait(120) == 0, full.stderr.read()
    want = _comparable(tmp_path / "a" / "take")
    b = tmp_path / "b" / "take"
    chunks = lambda: len(list((b / take_spec.PARTIAL).glob("track-*.npz")))
    rng = np.random.default_rng(11)
    # killed while tracking, after a random number of saved chunks (600 frames = 38 chunks of 16) ...
    for target in sorted(rng.choice(np.arange(2, 36), 2, replace=False)):
        proc = _retarget(args(b) + (["--resume"] if b.exists() else []))
        assert _kill_when(proc, lambda: chunks() >= target), "the run ended before it could be killed"
        assert not (b / "run.json").exists()
    # ... and once at a random moment after tracking (exporting, or writing run.json)
    proc = _retarget(args(b) + ["--resume"])
    exporting = lambda: chunks() >= 38 or (b / "frames.csv").exists()
    _kill_when(proc, exporting)
    last = _retarget(args(b) + ["--resume"])
    assert last.wait(120) == 0, last.stderr.read()
    assert _comparable(b) == want


def test_resume_of_an_rgbd_recording_restores_the_face_roi_and_filter(short_recording, tmp_path, monkeypatch):
    """The DNN path: the tracker's face ROI (_prev_px) and filter are in the checkpoint."""
    monkeypatch.setattr(runner, "CHUNK", 8)
    spec = take_spec.TakeSpec(str(short_recording), [take_spec.TargetSpec("target-a")], str(tmp_path / "a"),
                             formats=("npz",))
    runner.run_take(spec)

    def stop_at_19(done, total, seconds, what):
        if done == 19:
            raise KeyboardInterrupt

    spec_b = take_spec.TakeSpec(**{**spec.__dict__, "out": str(tmp_path / "b")})
    with pytest.raises(KeyboardInterrupt):
        runner.run_take(spec_b, report=stop_at_19)
    s = runner.run_take(take_spec.TakeSpec(**{**spec_b.__dict__, "resume": True}))
    assert s["resumed_from_frame"] == 19
    A = load_animation(tmp_path / "a" / "target-a" / "target-a.npz")
    B = load_animation(tmp_path / "b" / "target-a" / "target-a.npz")
    assert np.array_equal(A["frame_index"], B["frame_index"]) and np.array_equal(A["frames"], B["frames"])


def test_bad_frames_anywhere_are_counted_and_a_pipe_does_not_hang_retarget(short_recording, tmp_path):
    import shutil

    import cv2

    rec = tmp_path / "rec"
    shutil.copytree(short_recording, rec, ignore=shutil.ignore_patterns("ground_truth*"))
    colors = sorted((rec / "color").iterdir())
    depths = sorted((rec / "depth").iterdir())
    colors[0].write_bytes(b"\xff\xd8 not a jpeg")                  # the first frame
    colors[5].unlink()
    os.mkfifo(colors[5])                                          # the middle: would block an open() forever
    cv2.imwrite(str(depths[7]), np.full((480, 640), 80, np.uint8))  # 8-bit depth
    colors[-1].write_bytes(colors[-1].read_bytes()[:100])         # after the last good one
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "o3dface", "retarget", "--recording", str(rec), "--target", "target-a",
                           "--formats", "npz", "--out", str(out), "--quiet"], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((out / "run.json").read_text())
    assert s["frames"] == len(colors)
    assert s["skipped"] == {"unreadable color image": 2, "color image is a named pipe, not a regular file": 1,
                            "depth image is 8-bit; needs 16-bit single-channel": 1}
    assert s["tracked"] == len(colors) - 4
    assert "skipped: unreadable color image 2, color image is a named pipe, not a regular file 1, " in proc.stdout


def test_a_frame_the_tracker_cannot_fit_fails_alone(tmp_path, capsys):
    from o3dface.capture.landmarks import write_landmark_stream
    from o3dface.tracking import canonical_mesh

    V, _ = canonical_mesh()
    P = np.stack([V @ np.diag([1.0, -1.0, -1.0]) + [0, 0, 600.0 + i] for i in range(14)])
    P[0] = 0.0                                   # every point at the camera: the similarity fit raises
    rec = write_landmark_stream(tmp_path / "s.npz", P)
    out = tmp_path / "out"
    rc, text, err = run_cli(["--recording", str(rec), "--target", "target-a", "--out", str(out), "--quiet"], capsys)
    assert rc == 0, err
    s = json.loads((out / "run.json").read_text())
    assert s["tracked"] == 13 and list(s["skipped"]) == ["tracking error (ValueError: similarity_fit: the source points all coincide)"]


def test_resume_with_damaged_saved_state_is_one_message(tmp_path, monkeypatch, capsys):
    rec, _ = make_stream(tmp_path / "take.npz", T=20)
    monkeypatch.setattr(runner, "CHUNK", 8)
    out = tmp_path / "out"
    argv = ["--recording", str(rec), "--target", "target-a", "--out", str(out), "--quiet"]

    def stop_at_17(done, total, seconds, what):
        if done == 17:
            raise KeyboardInterrupt

    spec = take_spec.TakeSpec(str(rec), [take_spec.TargetSpec("target-a")], str(out))
    with pytest.raises(KeyboardInterrupt):
        runner.run_take(spec, report=stop_at_17)
    chunk = out / take_spec.PARTIAL / "track-0000008.npz"
    chunk.write_bytes(chunk.read_bytes()[:200])
    rc, text, err = run_cli(argv + ["--resume"], capsys)
    assert rc == 2 and err.count("\n") == 1
    assert "the interrupted run's saved state is damaged" in err and "run without --resume to start over" in err
    (out / take_spec.PARTIAL / "track-0000000.npz").unlink()         # a missing chunk is damage too
    rc, text, err = run_cli(argv + ["--resume"], capsys)
    assert rc == 2 and "chunk track-0000008.npz does not follow frame 0" in err
    rc, text, err = run_cli(argv, capsys)                             # starting over works
    assert rc == 0, err
    (out / "run.json").write_text("{not json")
    rc, text, err = run_cli(argv + ["--resume"], capsys)
    assert rc == 2 and "run.json: not valid JSON" in err


def test_a_lock_naming_this_pid_is_stale_unless_this_process_holds_it(tmp_path):
    import socket

    (tmp_path / lock.LOCK_NAME).write_text(f"{os.getpid()} {socket.gethostname()}\n")   # a reused PID
    with lock.folder_lock(tmp_path):
        with pytest.raises(take_spec.PipelineError, match="is being written by another run in this process"):
            with lock.folder_lock(tmp_path):
                pass
        assert (tmp_path / lock.LOCK_NAME).exists()
    assert not (tmp_path / lock.LOCK_NAME).exists()
