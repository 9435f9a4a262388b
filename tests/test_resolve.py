"""o3dface.resolve: every class of hostile reference is refused with its reason; good ones are read."""

import base64
import os
import struct
import zlib

import pytest

from o3dface import atomic, resolve
from o3dface.resolve import RefusedReference, Resolver


def _png(w, h):
    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IEND", b""))


@pytest.fixture
def tree(tmp_path):
    (tmp_path / "in" / "tex").mkdir(parents=True)
    (tmp_path / "secret").mkdir()
    (tmp_path / "secret" / "key.png").write_bytes(_png(2, 2))
    (tmp_path / "in" / "tex" / "skin.png").write_bytes(_png(4, 4))
    (tmp_path / "in" / "my skin.png").write_bytes(_png(4, 4))
    (tmp_path / "in" / "model.obj").write_text("v 0 0 0\n")
    os.symlink(tmp_path / "secret" / "key.png", tmp_path / "in" / "link.png")
    os.mkfifo(tmp_path / "in" / "fifo.png")
    with open(tmp_path / "in" / "sparse.png", "wb") as fh:       # 2 GiB, no disk used
        fh.truncate(2 << 30)
    return tmp_path


def test_a_file_beside_the_referrer_is_read(tree):
    r = Resolver(tree / "in" / "model.obj")
    assert r.read("tex/skin.png", "texture") == _png(4, 4)
    assert r.read("tex\\skin.png", "texture") == _png(4, 4)             # a Windows separator
    assert r.path("tex/../tex/skin.png", "texture") == (tree / "in" / "tex" / "skin.png").resolve()
    assert Resolver(tree / "in" / "model.obj", uri=True).read("my%20skin.png", "texture") == _png(4, 4)
    data = base64.b64encode(b"abc").decode()
    assert r.read(f"data:application/octet-stream;base64,{data}", "buffer") == b"abc"


@pytest.mark.parametrize("ref, why", [
    ("../secret/key.png", "leaves the folder"),
    ("link.png", "leaves the folder"),                       # a symlink out
    ("/etc/passwd", "is an absolute path"),
    ("C:/Windows/win.ini", "is an absolute path"),
    ("http://example.com/a.png", "is a http: URL"),
    ("file:///etc/passwd", "is a file: URL"),
    ("fifo.png", "is a named pipe, not a regular file"),
    ("sparse.png", "is 2048.0 MB, over the 64 MB limit for a texture"),
    ("tex", "is a folder, not a regular file"),
    ("nothere.png", "no such file"),
    ("a\0b.png", "holds a NUL character"),
    ("", "is not a file name"),
])
def test_hostile_references_are_refused_with_their_reason(tree, ref, why):
    r = Resolver(tree / "in" / "model.obj")
    with pytest.raises(RefusedReference) as e:
        r.read(ref, "texture")
    assert why in e.value.why and str(tree / "in" / "model.obj") in str(e.value)
    assert e.value.ref == ref


def test_devices_are_refused_even_when_a_root_allows_their_folder(tree):
    with resolve.allow_roots(["/dev"]):
        for dev in ("/dev/zero", "/dev/urandom"):
            link = tree / "in" / f"{os.path.basename(dev)}.mtl"
            os.symlink(dev, link)
            with pytest.raises(RefusedReference, match="is a character device, not a regular file"):
                Resolver(tree / "in" / "model.obj").read(link.name, "material")


def test_allow_root_lets_a_named_folder_be_reached_and_no_other(tree):
    r = Resolver(tree / "in" / "model.obj")
    with resolve.allow_roots([tree / "secret"]):
        assert r.read("../secret/key.png", "texture") == _png(2, 2)
        assert r.read("link.png", "texture") == _png(2, 2)
        with pytest.raises(RefusedReference, match="leaves the folder"):
            r.read("../../x.png", "texture")
    with pytest.raises(RefusedReference, match="allow with --allow-root DIR"):
        r.read("link.png", "texture")


def test_size_caps_come_from_one_table_and_pixels_from_the_header(tree, monkeypatch):
    r = Resolver(tree / "in" / "model.obj")
    (tree / "in" / "big.mtl").write_bytes(b"#" * (resolve.CAPS["material"] + 1))
    with pytest.raises(RefusedReference, match="over the 1 MB limit for a material"):
        r.read("big.mtl", "material")
    (tree / "in" / "huge.png").write_bytes(_png(20000, 20000))
    with pytest.raises(RefusedReference, match="400-megapixel image, over the 67-megapixel limit"):
        r.read("huge.png", "texture")
    monkeypatch.setitem(resolve.CAPS, "texture", 10)
    with pytest.raises(RefusedReference, match="over the 0 MB limit for a texture"):
        r.read("tex/skin.png", "texture")


def test_read_or_skip_warns_once_and_returns_none(tree, capsys):
    r = Resolver(tree / "in" / "model.obj")
    assert r.read_or_skip("../secret/key.png", "texture") is None
    assert r.read_or_skip("../secret/key.png", "texture") is None
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("warning: texture skipped: '../secret/key.png' in ")


def test_writes_are_confined_to_the_output_folder(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    os.symlink(tmp_path, out / "up")
    with atomic.confine_writes(out):
        atomic.write_text(out / "a" / "ok.txt", "x")
        for bad in (tmp_path / "x.txt", out / ".." / "x.txt", out / "up" / "x.txt"):
            with pytest.raises(atomic.OutsideOutput, match="outside the output folder"):
                atomic.write_text(bad, "x")
    assert (out / "a" / "ok.txt").read_text() == "x"
    assert not (tmp_path / "x.txt").exists()


@pytest.mark.parametrize("name, safe", [("../../x", "_.._x"), ("a/b", "a_b"), ("..", "unnamed"), (".hidden", "hidden"),
                                        ("CON", "_CON"), ("nul\0x", "nul_x"), ("\udcff", "_"), ("skin.png", "skin.png"),
                                        ("tête", "tête")])
def test_safe_name_is_one_path_component(name, safe):
    assert atomic.safe_name(name) == safe
    assert os.sep not in atomic.safe_name(name) and atomic.safe_name(name) not in (".", "..")
