"""Fuzz: a landmark stream opens or is refused with SourceError; once open, iterating it and
tracking every frame never raises."""

import io
import json
import zipfile
from functools import lru_cache

import numpy as np
import pytest
from hypothesis import given, strategies as st

from fuzzing import FUZZ, mutated_bytes, mutated_json, only, regression_cases
from o3dface.capture import SourceError, open_source
from o3dface.capture.landmarks import write_landmark_stream
from o3dface.take.runner import _track
from o3dface.tracking import FaceTracker, canonical_mesh

CAM = np.diag([1.0, -1.0, -1.0])
NUMBERS = ["nan", "inf", "-inf", "1e400", "1e300", "-1e300", "", "x", "99999999999999999999", "-1", "0", "1e-320"]


@lru_cache(maxsize=None)
def _stream(ending, tmp):
    V, _ = canonical_mesh()
    P = np.stack([V @ CAM.T + [0, 0, 600.0 + i] for i in range(3)])
    return write_landmark_stream(tmp / f"s{ending}", P, fps=30.0).read_bytes()


@pytest.fixture(scope="module")
def tmp(tmp_path_factory):
    return tmp_path_factory.mktemp("streams")


def _open_and_track(path):
    def run():
        src = open_source(path)
        tr = FaceTracker(neutral_frames=2)
        for frame in src:           # never raises: bad frames are skipped and counted
            _track(tr, frame, tr.checkpoint())  # as the take runner tracks: a frame the tracker cannot fit fails alone
    return only(SourceError, run, path.read_bytes(), "landmarks")


@st.composite
def mutated_csv(draw, data):
    lines = data.decode().splitlines()
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(1, len(lines) - 1))
        kind = draw(st.sampled_from(["cell", "swap", "dup", "drop"]))
        if kind == "cell":
            cells = lines[i].split(",")
            cells[draw(st.integers(0, len(cells) - 1))] = draw(st.sampled_from(NUMBERS) | st.text(max_size=4))
            lines[i] = ",".join(cells)
        elif kind == "swap":
            j = draw(st.integers(1, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif kind == "dup":
            lines.insert(draw(st.integers(1, len(lines))), lines[i])
        else:
            del lines[i]
    return ("\n".join(lines) + "\n").encode(errors="surrogateescape")


def _npy(shape, dtype="<f8", data=b""):
    b = io.BytesIO()
    np.lib.format.write_array_header_1_0(b, {"descr": dtype, "fortran_order": False, "shape": shape})
    return b.getvalue() + data


@st.composite
def mutated_npz(draw):
    """An NPZ built from hostile members: odd shapes, dtypes, headers that lie about sizes."""
    members = {}
    T = draw(st.sampled_from([0, 1, 3, 2**40]))
    N = draw(st.sampled_from([0, 1, 468, 2**31]))
    shape = draw(st.sampled_from([(T, N, 3), (T, N), (T,), (), (T, N, 4)]))
    dtype = draw(st.sampled_from(["<f8", "<f4", "<i8", "|b1", "<U3", "|O", "<c16", "|V8"]))
    real = all(n < 10**4 for n in shape)
    if real and dtype not in ("|O", "|V8"):
        arr = np.zeros(shape, np.dtype(dtype))
        if dtype in ("<f8", "<f4") and arr.size:
            arr.flat[draw(st.integers(0, arr.size - 1))] = draw(st.sampled_from([np.nan, np.inf, 1e300, -1.0]))
        b = io.BytesIO()
        np.save(b, arr)
        members["points.npy"] = b.getvalue()
    else:
        members["points.npy"] = _npy(shape, dtype, draw(st.binary(max_size=64)))
    if draw(st.booleans()):
        members["timestamps.npy"] = _npy(draw(st.sampled_from([(T,), (3,), (3, 2), ()])), "<f8", b"\x00" * 24)
    if draw(st.booleans()):
        b = io.BytesIO()
        np.save(b, np.array(draw(st.sampled_from([30.0, -1.0, np.nan, 0.0]))))
        members["fps.npy"] = b.getvalue()
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", compression=draw(st.sampled_from([zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED]))) as zf:
        for k, v in members.items():
            zf.writestr(k, v)
    data = out.getvalue()
    return draw(mutated_bytes(data, max_edits=1)) if draw(st.booleans()) else data


@FUZZ
@given(data=st.data())
def test_mutated_json_streams_open_or_are_refused(tmp, tmp_path_factory, data):
    p = tmp_path_factory.mktemp("j") / "s.json"
    p.write_bytes(data.draw(mutated_json(json.loads(_stream(".json", tmp)))))
    _open_and_track(p)


@FUZZ
@given(data=st.data())
def test_mutated_csv_streams_open_or_are_refused(tmp, tmp_path_factory, data):
    base = _stream(".csv", tmp)
    p = tmp_path_factory.mktemp("c") / "s.csv"
    p.write_bytes(data.draw(mutated_csv(base) if data.draw(st.booleans()) else mutated_bytes(base)))
    _open_and_track(p)


@FUZZ
@given(data=st.data())
def test_mutated_npz_streams_open_or_are_refused(tmp, tmp_path_factory, data):
    p = tmp_path_factory.mktemp("n") / "s.npz"
    p.write_bytes(data.draw(mutated_npz() if data.draw(st.booleans()) else mutated_bytes(_stream(".npz", tmp))))
    _open_and_track(p)


@FUZZ
@given(data=st.data())
def test_streams_with_hostile_coordinates_are_tracked_without_an_error(tmp_path_factory, data):
    V, _ = canonical_mesh()
    P = np.stack([V @ CAM.T + [0, 0, 600.0 + i] for i in range(4)])
    for _ in range(data.draw(st.integers(1, 3))):
        f, k = data.draw(st.integers(0, 3)), data.draw(st.integers(0, 467))
        v = data.draw(st.sampled_from([1e300, -1e300, 1e200, 1e12, 0.0, 1e-300, np.nan, np.inf]))
        if data.draw(st.booleans()):
            P[f, k, data.draw(st.integers(0, 2))] = v
        else:
            P[f] = v if data.draw(st.booleans()) else P[f] * (v if np.isfinite(v) else 1.0)
    p = tmp_path_factory.mktemp("h") / "s.npz"
    np.savez(p, points=P)
    assert _open_and_track(p)


@pytest.mark.parametrize("case", regression_cases("landmarks"), ids=lambda p: p.name)
def test_kept_landmark_cases_are_refused_or_skip_their_frames(case, tmp_path):
    p = tmp_path / case.name                       # the file ending picks the reader
    p.write_bytes(case.read_bytes())
    _open_and_track(p)
