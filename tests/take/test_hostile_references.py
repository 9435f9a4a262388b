"""Issue 21: `o3dface retarget` on targets and manifests that point elsewhere, run as a user
would (a subprocess under `ulimit -v 4 GiB` and a timeout), with an audit hook recording every
file opened: exit 0 or 2 with one line, no traceback, nothing read outside the input's folder,
nothing written outside --out."""

import json
import os
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from o3dface.sample import correspondences_path, load_target
from test_take import make_stream

ROOT = Path(__file__).resolve().parents[2]
HOOK = r"""
import json, os, sys
log = []
def hook(event, args):
    if event == "open" and args and isinstance(args[0], (str, bytes)):
        log.append([os.path.abspath(os.fsdecode(args[0])), str(args[1]), int(args[2] or 0)])
sys.addaudithook(hook)
from o3dface import cli
try:
    rc = cli.main(sys.argv[2:])
finally:
    done = list(log)
    with open(sys.argv[1], "w") as fh:
        json.dump(done, fh)
sys.exit(rc)
"""
_WRITE = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC


def _limit():
    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))


def retarget(tmp_path, argv, timeout=240):
    """(exit code, stderr lines, [(path, mode, flags)] opened) of `o3dface retarget ARGV` in a
    subprocess under a 4 GiB address-space cap."""
    log = tmp_path / "opened.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.run([sys.executable, "-c", HOOK, str(log), "retarget", *argv, "--quiet"], capture_output=True,
                       text=True, timeout=timeout, preexec_fn=_limit, env=env, cwd=tmp_path / "in")
    assert "Traceback" not in p.stderr, p.stderr
    return p.returncode, [ln for ln in p.stderr.splitlines() if ln.strip()], json.loads(log.read_text())


def _under(path, folder):
    return path == str(folder) or path.startswith(str(folder) + os.sep)


def assert_contained(opened, tmp_path):
    """Nothing under tmp_path outside in/ is read, nothing outside out/ written; no device read."""
    assert any(_under(p, tmp_path / "in") for p, _, _ in opened)       # the hook saw the inputs opened
    for path, mode, flags in opened:
        writes = any(c in mode for c in "wax+") or bool(flags & _WRITE)
        if writes:
            assert _under(path, tmp_path / "out") or path.startswith("/dev/null"), f"wrote {path}"
        elif _under(path, tmp_path):
            assert _under(path, tmp_path / "in") or _under(path, tmp_path / "out"), f"read {path}"
        assert not path.startswith(("/dev/zero", "/dev/urandom", "/etc/passwd")), f"opened {path}"


def _png(w, h, rgb):
    import struct
    import zlib

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d))
    raw = b"".join(b"\x00" + bytes(rgb) * w for _ in range(h))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


@pytest.fixture
def place(tmp_path):
    (tmp_path / "in").mkdir()
    (tmp_path / "secret").mkdir()
    (tmp_path / "secret" / "key.png").write_bytes(_png(2, 2, (1, 2, 3)) + b"SECRET-BYTES")
    (tmp_path / "secret" / "secret.mtl").write_text("newmtl stolen\nmap_Kd key.png\n")
    (tmp_path / "secret" / "data.bin").write_bytes(b"SECRET-BYTES" * 10)
    make_stream(tmp_path / "in" / "take.npz", T=4)
    return tmp_path


MATERIALS = {"up": "../secret/key.png", "abs": None, "link": "link.png", "sparse": "sparse.png", "fifo": "fifo.png",
             "url": "http://example.com/a.png", "good": "ok.png"}
WHY = {"up": "leaves the folder", "abs": "is an absolute path", "link": "leaves the folder",
       "sparse": "over the 64 MB limit for a texture", "fifo": "is a named pipe", "url": "is a http: URL"}


def _hostile_obj(tmp_path):
    d = tmp_path / "in"
    t = load_target("target-a")
    MATERIALS["abs"] = str(tmp_path / "secret" / "key.png")
    os.symlink(tmp_path / "secret" / "key.png", d / "link.png")
    os.mkfifo(d / "fifo.png")
    os.mkfifo(d / "fifo.mtl")
    os.symlink("/dev/zero", d / "zero.mtl")
    with open(d / "sparse.png", "wb") as fh:
        fh.truncate(2 << 30)
    (d / "ok.png").write_bytes(_png(4, 4, (200, 120, 90)))
    (d / "good.mtl").write_text("".join(f"newmtl {m}\nKd 0.5 0.5 0.5\nmap_Kd {ref}\n" for m, ref in MATERIALS.items()))
    lines = ["mtllib good.mtl ../secret/secret.mtl zero.mtl fifo.mtl"] + [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in t.V]
    groups = np.array_split(np.arange(len(t.F)), len(MATERIALS))
    for m, g in zip(MATERIALS, groups):
        lines.append(f"usemtl {m}")
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in t.F[g]]
    (d / "head.obj").write_text("\n".join(lines) + "\n")
    return d / "head.obj"


def test_an_obj_pointing_everywhere_reads_only_its_own_folder(place):
    obj = _hostile_obj(place)
    out = place / "out"
    rc, err, opened = retarget(place, ["--recording", "take.npz", "--target", str(obj), "--correspondences",
                                       str(correspondences_path("target-a")), "--out", "../out",
                                       "--formats", "obj,glb,npz", "--neutral-frames", "2"])
    assert rc == 0, err
    warnings = [ln for ln in err if ln.startswith("warning: ")]
    for m, why in WHY.items():
        assert sum(f"texture skipped: {MATERIALS[m]!r}" in ln and why in ln for ln in warnings) == 1, (m, warnings)
    for lib, why in (("../secret/secret.mtl", "leaves the folder"), ("zero.mtl", "leaves the folder"),
                     ("fifo.mtl", "is a named pipe")):
        assert sum(f"material skipped: {lib!r}" in ln and why in ln for ln in warnings) == 1, (lib, warnings)
    assert len(warnings) == len(WHY) + 3                       # one line each, no more
    frames = out / "head" / "frames"
    assert sorted(p.name for p in frames.iterdir() if not p.name.startswith("frame_")) == ["materials.mtl", "ok.png"]
    mtl = (frames / "materials.mtl").read_text()
    assert "map_Kd ok.png" in mtl and mtl.count("map_Kd") == 1 and "secret" not in mtl
    glb = (out / "head" / "head.glb").read_bytes()
    assert b"SECRET-BYTES" not in glb and _png(4, 4, (200, 120, 90)) in glb
    assert sorted(p.name for p in place.iterdir()) == ["in", "opened.json", "out", "secret"]
    assert_contained(opened, place)


def test_a_gltf_buffer_outside_its_folder_refuses_the_target_in_one_line(place):
    t = load_target("target-a")
    V = (t.V / 1000.0).astype(np.float32)
    F = t.F.astype(np.uint32)
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
           "buffers": [{"uri": "../secret/data.bin", "byteLength": V.nbytes + F.nbytes}],
           "bufferViews": [{"buffer": 0, "byteLength": V.nbytes}, {"buffer": 0, "byteOffset": V.nbytes,
                                                                      "byteLength": F.nbytes}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(V), "type": "VEC3"},
                         {"bufferView": 1, "componentType": 5125, "count": F.size, "type": "SCALAR"}]}
    (place / "in" / "head.gltf").write_text(json.dumps(doc))
    rc, err, opened = retarget(place, ["--recording", "take.npz", "--target", "head.gltf", "--out", "../out"])
    assert rc == 2 and len(err) == 1, err
    assert "buffer 0 ('../secret/data.bin') is refused: leaves the folder" in err[0]
    assert not (place / "out").exists()
    assert_contained(opened, place)


@pytest.mark.parametrize("take, why", [
    ({"recording": "take.npz", "out": "/tmp/elsewhere"}, "'out' '/tmp/elsewhere' lies outside --out"),
    ({"recording": "webcam:0"}, "recording 'webcam:0' is a device; a manifest may not open a camera"),
    ({"recording": "../secret/data.bin"}, "recording '../secret/data.bin' is refused: leaves the folder"),
    ({"recording": "take.npz", "targets": [{"target": "/etc/passwd"}]},
     "target '/etc/passwd' is refused: is an absolute path"),
])
def test_a_manifest_pointing_elsewhere_is_refused_in_one_line(place, take, why):
    m = {"format": "o3dface.manifest", "version": 1, "defaults": {"targets": ["target-a"]}, "takes": [take]}
    (place / "in" / "takes.json").write_text(json.dumps(m))
    rc, err, opened = retarget(place, ["--manifest", "takes.json", "--out", "../out"])
    assert rc == 2 and len(err) == 1 and why in err[0], err
    assert not (place / "out").exists() and not Path("/tmp/elsewhere").exists()
    assert_contained(opened, place)


@pytest.mark.parametrize("name, data", [
    ("cut.bag", b"#ROSBAG V2.0\n" + (0x7FFFFFFF).to_bytes(4, "little") + b"\0\0\0\0"),     # 21 bytes: was SIGSEGV
    ("ff.bag", b"#ROSBAG V2.0\n" + b"\x10" * 60 + b"\xff" * 4),                          # 77 bytes
    ("cut.mkv", b"\x1a\x45\xdf\xa3\x01\xff\xff\xff"),
])
def test_a_truncated_native_recording_is_one_line(place, name, data):
    (place / "in" / name).write_bytes(data)
    rc, err, opened = retarget(place, ["--recording", name, "--target", "target-a", "--out", "../out"])
    assert rc == 2 and len(err) == 1 and f"{name}: not a readable .{name[-3:]}" in err[0], err
    assert not (place / "out").exists()
    assert_contained(opened, place)
