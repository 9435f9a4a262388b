"""data_schema/manifest.schema.json and o3dface.take.manifest.load_manifest accept exactly the
same documents (issue 21): every value the code accepts (from its own registries) through both,
and values one of them once let through."""

import json
from pathlib import Path

import pytest

from o3dface.deform import DEFORMERS
from o3dface.export.gltf.basis import BASES
from o3dface.take import PipelineError, load_manifest
from o3dface.take.spec import FORMATS

jsonschema = pytest.importorskip("jsonschema")
SCHEMA = json.loads((Path(__file__).parents[2] / "data_schema" / "manifest.schema.json").read_text())
AXES = [s + a for s in ("", "+", "-") for a in "XYZxyz"]

ACCEPTED = ([("formats", [f]) for f in FORMATS] + [("formats", list(FORMATS)), ("formats", "npz,usd")]
            + [("method", m) for m in sorted(DEFORMERS)] + [("glb_basis", b) for b in BASES]
            + [("controls", c) for c in ("38", "dense")] + [("neutral_frames", n) for n in (0, 3)]
            + [("filter", b) for b in (True, False)]
            + [("targets", [{"target": "target-a", key: v}]) for key in ("up", "forward") for v in AXES]
            + [("targets", [{"target": "target-a", "unit": u}]) for u in ("mm", "cm", "m", "in", 2.5)]
            + [("targets", [{"target": "target-a", "correspondences": None, "name": "a", "part": "Head"}])])
REFUSED = [("formats", ["fbx"]), ("formats", "npz,fbx"), ("method", "nearest"), ("glb_basis", "svd"),
           ("controls", "468"), ("neutral_frames", -1), ("filter", "yes"),
           ("targets", [{"target": "target-a", "up": "up"}]), ("targets", [{"target": "target-a", "colour": 1}]),
           ("targets", [])]


def _both(tmp_path, key, value):
    doc = {"format": "o3dface.manifest", "version": 1, "takes": [{"recording": "take.npz", key: value}]}
    if key != "targets":
        doc["takes"][0]["targets"] = ["target-a"]
    try:
        jsonschema.validate(doc, SCHEMA)
        schema_ok = True
    except jsonschema.ValidationError:
        schema_ok = False
    p = tmp_path / "m.json"
    p.write_text(json.dumps(doc))
    try:
        load_manifest(p, tmp_path / "out")
        loader_ok = True
    except PipelineError:
        loader_ok = False
    return schema_ok, loader_ok


@pytest.mark.parametrize("key, value", ACCEPTED, ids=repr)
def test_every_accepted_value_passes_schema_and_loader(tmp_path, key, value):
    assert _both(tmp_path, key, value) == (True, True)


@pytest.mark.parametrize("key, value", REFUSED, ids=repr)
def test_refused_values_fail_schema_and_loader(tmp_path, key, value):
    assert _both(tmp_path, key, value) == (False, False)
