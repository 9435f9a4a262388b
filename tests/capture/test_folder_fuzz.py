"""Fuzz: an image-folder recording opens or is refused with SourceError (intrinsic.json), and
once open its frames are read or skipped with a reason, never an exception (images)."""

import json
import shutil

import cv2
import pytest
from hypothesis import given, strategies as st

from fuzzing import FUZZ, mutated_bytes, mutated_json, only, regression_cases
from o3dface.capture import SourceError, open_source
from test_folder import make_folder


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec") / "rec"
    make_folder(root, n=2, size=(48, 64))
    cv2.imwrite(str(root / "color" / "000001.jpg"), cv2.imread(str(root / "color" / "000001.png")))
    (root / "color" / "000001.png").unlink()            # one PNG and one JPEG colour frame
    return root


def _copy(folder, tmp_path_factory):
    dst = tmp_path_factory.mktemp("f") / "rec"
    shutil.copytree(folder, dst)
    return dst


def _read_all(root, data):
    def run():
        src = open_source(root)
        frames = list(src)
        assert len(frames) + sum(src.skipped.values()) == len(src)     # every frame read or counted
    return only(SourceError, run, data, "folder")


@FUZZ
@given(data=st.data())
def test_mutated_intrinsic_json_is_read_or_refused(folder, tmp_path_factory, data):
    root = _copy(folder, tmp_path_factory)
    raw = data.draw(mutated_json(json.loads((root / "intrinsic.json").read_text())))
    (root / "intrinsic.json").write_bytes(raw)
    _read_all(root, raw)


@FUZZ
@given(data=st.data())
def test_mutated_images_are_read_or_skipped_with_a_reason(folder, tmp_path_factory, data):
    root = _copy(folder, tmp_path_factory)
    name = data.draw(st.sampled_from(["color/000000.png", "color/000001.jpg", "depth/000000.png", "depth/000001.png"]))
    raw = data.draw(mutated_bytes((root / name).read_bytes()))
    (root / name).write_bytes(raw)
    with _quiet():
        _read_all(root, raw)


def _quiet():
    import warnings

    w = warnings.catch_warnings()
    warnings.simplefilter("ignore")
    return w


@pytest.mark.parametrize("case", regression_cases("folder"), ids=lambda p: p.name)
def test_kept_image_and_intrinsic_cases(folder, tmp_path_factory, case):
    """<name>.intrinsic.json replaces the intrinsic JSON; <name>.<color|depth>.<ending> frame 0."""
    root = _copy(folder, tmp_path_factory)
    kind = case.name.split(".")[1]
    if kind == "intrinsic":
        (root / "intrinsic.json").write_bytes(case.read_bytes())
    else:
        for p in (root / kind).glob("000000.*"):
            p.unlink()
        (root / kind / ("000000" + case.suffix)).write_bytes(case.read_bytes())
    with _quiet():
        _read_all(root, case.read_bytes())
