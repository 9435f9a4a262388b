"""The 38 MPEG-4 control points and their face regions.

The preset lives in `o3dface/data/controls_mpeg4.json`: for each point its MPEG-4 facial
definition point id (`fdp`, e.g. "8.3"), a short `name`, a description, a `region`
(top / middle / bottom) and its vertex on MediaPipe's 468-vertex canonical mesh.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

__all__ = ["REGIONS", "ControlPoint", "preset", "source_vertices", "region_labels", "names"]

REGIONS = ("top", "middle", "bottom")
REGION_COLORS = {"top": (0.25, 0.55, 1.0), "middle": (0.2, 0.8, 0.3), "bottom": (1.0, 0.45, 0.2)}


@dataclass(frozen=True)
class ControlPoint:
    fdp: str
    name: str
    description: str
    region: str
    source_vertex: int


@lru_cache(maxsize=None)
def preset(name="mpeg4-38"):
    """The control points of a named preset, in their fixed order, as a tuple."""
    if name != "mpeg4-38":
        raise ValueError(f"unknown control preset {name!r}; known: 'mpeg4-38'")
    doc = json.loads(resources.files("o3dface").joinpath("data/controls_mpeg4.json").read_text())
    return tuple(ControlPoint(**p) for p in doc["points"])


def names(name="mpeg4-38"):
    """(38,) list of point names, in preset order."""
    return [p.name for p in preset(name)]


def source_vertices(name="mpeg4-38"):
    """(38,) int64: the control points' vertex ids on the 468-vertex source mesh."""
    return np.array([p.source_vertex for p in preset(name)], np.int64)


def region_labels(name="mpeg4-38"):
    """(38,) int64: region index (0 top, 1 middle, 2 bottom) of each control point."""
    return np.array([REGIONS.index(p.region) for p in preset(name)], np.int64)
