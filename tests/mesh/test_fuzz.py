"""Every reader on corrupted files: a MeshError or a mesh, never another exception or a crash.

Hypothesis mutates a valid file of each format (bytes flipped, cut, spliced, numbers made
huge); cases it once found are kept under tests/mesh/fuzz_cases/ and replayed. A longer
hunt: O3DFACE_FUZZ_EXAMPLES=3000 python -m pytest tests/mesh/test_fuzz.py
"""

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from o3dface.mesh import MeshError, load_scene

from .test_ply import _binary

CASES = Path(__file__).parent / "fuzz_cases"


def _glb():
    from o3dface.export.gltf import glb_bytes

    V = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]], np.float64)
    F = np.array([[0, 1, 2], [1, 3, 2]])
    return glb_bytes(V, F, V[None] + 1.0, np.array([0.0]))


SEEDS = {
    ".obj": b"o a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nusemtl m\nf 1/1/1 2/1/1 3/1/1 -1/1/1\n",
    ".ply": _binary("binary_little_endian", strips=True),
    ".off": b"OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n",
    ".stl": b"\0" * 80 + np.array([1], "<u4").tobytes() + np.arange(12, dtype="<f4").tobytes() + b"\0\0",
    ".glb": _glb(),
}


def _gltf(glb):
    """The same document as a .gltf with its buffer in a data URI."""
    import base64
    import json

    n = int(np.frombuffer(glb, "<u4", 1, 12)[0])
    doc = json.loads(glb[20:20 + n])
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(glb[28 + n:]).decode()
    return json.dumps(doc).encode()


SEEDS[".gltf"] = _gltf(SEEDS[".glb"])
ASCII_PLY = (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
             b"element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")


def _load(tmp_path, ending, data):
    p = tmp_path / f"f{ending}"
    p.write_bytes(data)
    try:
        s = load_scene(p)
    except MeshError as exc:
        assert str(p) in str(exc)
        return None
    assert all(np.isfinite(q.V).all() and q.F.min() >= 0 and q.F.max() < len(q.V) for q in s.parts)
    return s


@pytest.mark.parametrize("ending", sorted(SEEDS))
def test_the_seed_files_load(tmp_path, ending):
    assert _load(tmp_path, ending, SEEDS[ending]) is not None


def _mutations(seed):
    n = len(seed)
    flip = st.tuples(st.just("flip"), st.integers(0, n - 1), st.integers(0, 255))
    cut = st.tuples(st.just("cut"), st.integers(0, n - 1), st.just(0))
    splice = st.tuples(st.just("splice"), st.integers(0, n - 1), st.sampled_from(
        [b"\xff\xff\xff\x7f", b"-1", b"4000000000", b"nan", b" ", b"\n", b"1e308", b"\0\0\0\0"]))
    return st.lists(st.one_of(flip, cut, splice), min_size=1, max_size=4)


def _apply(seed, muts):
    b = bytearray(seed)
    for kind, at, what in muts:
        at = min(at, max(len(b) - 1, 0))
        if kind == "flip" and b:
            b[at] = what
        elif kind == "cut":
            del b[at:]
        elif kind == "splice":
            b[at:at + len(what)] = what
    return bytes(b)


@pytest.mark.parametrize("ending", sorted(SEEDS) + ["ascii.ply"])
def test_corrupted_files_give_mesh_error_only(tmp_path, ending):
    seed = ASCII_PLY if ending == "ascii.ply" else SEEDS[ending]
    suffix = ".ply" if ending == "ascii.ply" else ending

    @settings(max_examples=int(os.environ.get("O3DFACE_FUZZ_EXAMPLES", 80)), deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(_mutations(seed))
    def run(muts):
        _load(tmp_path, suffix, _apply(seed, muts))

    run()


@pytest.mark.parametrize("path", sorted(CASES.glob("*")) if CASES.is_dir() else [], ids=lambda p: p.name)
def test_found_cases_stay_fixed(tmp_path, path):
    """Each kept case is a broken file: one MeshError, no crash, no huge allocation."""
    assert _load(tmp_path, path.suffix, path.read_bytes()) is None


def _paths(obj, at=()):
    """Every (path, value) inside a JSON document."""
    yield at, obj
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    for k, v in items:
        yield from _paths(v, at + (k,))


def test_gltf_documents_with_wrong_values_give_mesh_error_only(tmp_path):
    """Values of the wrong kind or size anywhere in a glTF document (what a JSON fuzzer finds)."""
    import json

    doc = json.loads(SEEDS[".gltf"])
    places = [p for p, _ in _paths(doc) if p and p[0] != "buffers"]
    junk = [-1, 0, 2 ** 31, 10 ** 12, 1.5, float("nan"), "x", None, [], {}, [1, 2], {"a": 1}, True]

    @settings(max_examples=int(os.environ.get("O3DFACE_FUZZ_EXAMPLES", 150)), deadline=None, derandomize=True,
              database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(st.lists(st.tuples(st.sampled_from(places), st.sampled_from(junk)), min_size=1, max_size=3))
    def run(edits):
        d = json.loads(SEEDS[".gltf"])
        for path, value in edits:
            node = d
            try:
                for k in path[:-1]:
                    node = node[k]
                node[path[-1]] = value
            except (KeyError, IndexError, TypeError):
                continue
        _load(tmp_path, ".gltf", json.dumps(d).encode())

    run()
