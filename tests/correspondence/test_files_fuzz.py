"""Fuzz: a correspondence JSON is read or refused with CorrespondenceError, nothing else."""

import json
from functools import lru_cache

import pytest
from hypothesis import given

from fuzzing import FUZZ, mutated_bytes, mutated_json, only, regression_cases
from o3dface.correspondence import CorrespondenceError, load_correspondences
from o3dface.sample import correspondences_path, load_target


@lru_cache(maxsize=None)
def _valid():
    t = load_target("target-a")
    return (t.V, t.F), correspondences_path("target-a").read_bytes()


def _load(path):
    mesh, _ = _valid()
    return only(CorrespondenceError, lambda: load_correspondences(path, target=mesh), path.read_bytes(),
                "correspondences")


@FUZZ
@given(data=mutated_json(json.loads(_valid()[1])))
def test_mutated_correspondence_json_is_read_or_refused(tmp_path_factory, data):
    p = tmp_path_factory.mktemp("c") / "c.json"
    p.write_bytes(data)
    _load(p)


@FUZZ
@given(data=mutated_bytes(_valid()[1]))
def test_byte_mutated_correspondence_json_is_read_or_refused(tmp_path_factory, data):
    p = tmp_path_factory.mktemp("c") / "c.json"
    p.write_bytes(data)
    _load(p)


@pytest.mark.parametrize("case", regression_cases("correspondences"), ids=lambda p: p.name)
def test_kept_correspondence_cases_are_refused(case):
    assert _load(case) is False
