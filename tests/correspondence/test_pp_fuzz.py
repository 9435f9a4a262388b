"""Fuzz: a MeshLab .pp / .pptpl file is imported or refused with MeshlabPPError, nothing else."""

import re
from functools import lru_cache

import pytest
from hypothesis import given, strategies as st

from fuzzing import FUZZ, mutated_bytes, only, regression_cases
from o3dface.correspondence import load_correspondences
from o3dface.correspondence.pp import MeshlabPPError, export_pp, import_pp, read_pptpl, write_pptpl
from o3dface.sample import correspondences_path, load_target

VALUES = ["1e30", "-1e30", "nan", "inf", "-inf", "1e400", "", "x", "0x10", "1_0", "  3 ", "1e308", "-0",
          "&amp;", "&#0;", "\u00e9", "1" * 400]


@lru_cache(maxsize=None)
def _valid(tmp):
    t = load_target("target-a")
    mesh = (t.V, t.F)
    c = load_correspondences(correspondences_path("target-a"), target=mesh)
    p = export_pp(tmp / "valid.pp", c, mesh)
    write_pptpl(tmp / "valid.pptpl", c.names)
    return mesh, c, p.read_bytes(), (tmp / "valid.pptpl").read_bytes()


@pytest.fixture(scope="module")
def valid(tmp_path_factory):
    return _valid(tmp_path_factory.mktemp("pp"))


def _import(path, valid):
    mesh, c, _, _ = valid
    data = path.read_bytes()
    a = only(MeshlabPPError, lambda: import_pp(path, c, mesh), data, "pp")
    b = only(MeshlabPPError, lambda: read_pptpl(path), data, "pp")
    return a or b


@st.composite
def mutated_xml(draw, text):
    """Attribute values swapped for hostile ones, elements nested or repeated, entities."""
    text = text.decode()
    attrs = list(re.finditer(r'(\w+)="([^"]*)"', text))
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["value", "nest", "entity", "drop"]))
        if kind == "value" and attrs:
            m = draw(st.sampled_from(attrs))
            v = draw(st.sampled_from(VALUES) | st.text(max_size=6).map(lambda s: s.replace('"', "")))
            text = text.replace(m.group(0), f'{m.group(1)}="{v}"', 1)
        elif kind == "nest":
            n = draw(st.integers(1, 3000))
            text = text.replace("</PickedPoints>", "<a>" * n + "</a>" * n + "</PickedPoints>")
        elif kind == "entity":
            text = ('<!DOCTYPE PickedPoints [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;">]>'
                    + text.replace("<!DOCTYPE PickedPoints>", "").replace('name="nose_tip"', 'name="&b;"'))
        elif kind == "drop":
            text = re.sub(draw(st.sampled_from([r' x="[^"]*"', r' name="[^"]*"', r"<point [^>]*/>"])), "", text, count=1)
    return text.encode()


@FUZZ
@given(data=st.data())
def test_mutated_pp_files_are_imported_or_refused(valid, tmp_path_factory, data):
    p = tmp_path_factory.mktemp("pp") / "f.pp"
    base = valid[2] if data.draw(st.booleans()) else valid[3]
    p.write_bytes(data.draw(mutated_xml(base) if data.draw(st.booleans()) else mutated_bytes(base)))
    _import(p, valid)


@pytest.mark.parametrize("case", regression_cases("pp"), ids=lambda p: p.name)
def test_kept_pp_cases_are_refused(valid, case):
    mesh, c, _, _ = valid
    assert only(MeshlabPPError, lambda: import_pp(case, c, mesh), case.read_bytes(), "pp") is False
