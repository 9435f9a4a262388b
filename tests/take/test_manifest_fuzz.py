"""Fuzz: a manifest loads or is refused with PipelineError, and each take it yields is
prepared (targets, correspondences, method options, recording) or refused the same way."""

import json

import pytest
from hypothesis import given, strategies as st

from fuzzing import FUZZ, mutated_bytes, mutated_json, only, regression_cases
from o3dface.take import PipelineError, load_manifest
from o3dface.take.spec import prepare
from test_take import make_stream

VALID = {"format": "o3dface.manifest", "version": 1,
         "defaults": {"targets": ["target-a"], "method": "rbf", "options": {"sigma": 64}, "formats": ["npz", "csv"]},
         "takes": [{"recording": "take.npz", "name": "one", "neutral_frames": 3},
                   {"recording": "take.npz", "out": "elsewhere/two", "method": "rbf-regions",
                    "options": {"blend": "smooth"}, "filter": False, "targets": [{"target": "target-b"}]}]}


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    d = tmp_path_factory.mktemp("m")
    make_stream(d / "take.npz", T=3)
    return d


def _load_and_prepare(path, base):
    def run():
        for spec in load_manifest(path, base / "out"):
            src = prepare(spec)[3]
            src.close()
    return only(PipelineError, run, path.read_bytes(), "manifest")


@FUZZ
@given(data=st.data())
def test_mutated_manifests_load_or_are_refused(base, data):
    raw = data.draw(mutated_json(VALID) if data.draw(st.booleans()) else mutated_bytes(json.dumps(VALID).encode()))
    p = base / "m.json"
    p.write_bytes(raw)
    _load_and_prepare(p, base)


def test_the_unmutated_manifest_is_valid(base):
    p = base / "valid.json"
    p.write_text(json.dumps(VALID))
    assert _load_and_prepare(p, base) is True


@pytest.mark.parametrize("case", regression_cases("manifest"), ids=lambda p: p.name)
def test_kept_manifest_cases_are_refused(base, case):
    p = base / "case.json"
    p.write_bytes(case.read_bytes())
    assert _load_and_prepare(p, base) is False
