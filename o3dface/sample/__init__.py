"""The embedded sample: two target faces, a performer, the paper's six expressions.

All of it is derived from ICT-FaceKit (MIT, see NOTICE) by `scripts/derive_sample_data.py`
and shipped small in `o3dface/data/`. Units are millimetres, +y up, +z towards the viewer.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

__all__ = ["EXPRESSIONS", "TARGET_NAMES", "SampleTarget", "load_target", "target_path",
           "correspondences_path", "expression_weights"]

TARGET_NAMES = ("target-a", "target-b")

# The paper's six expressions as mixes of ARKit blendshapes (ICT-FaceKit names, _L/_R both
# sides unless a side is named). Weights are in [0, 1].
EXPRESSIONS = {
    "disgust": {"noseSneer": 0.9, "mouthUpperUp": 0.7, "browDown": 0.4, "cheekSquint": 0.4,
                "mouthFrown": 0.3, "mouthShrugLower": 0.3, "eyeSquint": 0.3},
    "happy": {"mouthSmile": 0.9, "cheekSquint": 0.5, "eyeSquint": 0.3, "jawOpen": 0.15,
              "mouthDimple": 0.3},
    "surprise": {"browInnerUp": 0.9, "browOuterUp": 0.9, "eyeWide": 0.8, "jawOpen": 0.55,
                 "mouthFunnel": 0.2},
    "sad": {"browInnerUp": 0.8, "mouthFrown": 0.8, "mouthShrugLower": 0.5, "eyeSquint": 0.2,
            "mouthPress": 0.2, "mouthLowerDown": 0.1},
    "fear": {"browInnerUp": 0.8, "eyeWide": 0.7, "mouthStretch": 0.7, "jawOpen": 0.25,
             "browOuterUp": 0.3},
    "anger": {"browDown": 0.9, "eyeSquint": 0.5, "noseSneer": 0.4, "mouthPress": 0.4,
              "mouthShrugUpper": 0.3, "jawForward": 0.1},
}


def expression_weights(expression, blendshape_names):
    """(len(blendshape_names),) float64 weights of a named expression (or a {name: w} mix)."""
    mix = EXPRESSIONS[expression] if isinstance(expression, str) else expression
    names = [str(n) for n in blendshape_names]
    w = np.zeros(len(names))
    for key, value in mix.items():
        hits = [i for i, n in enumerate(names) if n == key or n in (key + "_L", key + "_R")]
        if not hits:
            raise ValueError(f"no blendshape named {key!r} (or {key}_L/_R)")
        w[hits] = value
    return w


def _data(name):
    return resources.files("o3dface").joinpath("data", name)


def target_path(name):
    """Path of a shipped sample target (.npz with vertices, triangles, expression deltas)."""
    if name not in TARGET_NAMES:
        raise ValueError(f"unknown sample target {name!r}; known: {', '.join(TARGET_NAMES)}")
    return _data(f"{name}.npz")


def correspondences_path(name):
    """Path of a sample target's shipped 38-point correspondence file (JSON)."""
    if name not in TARGET_NAMES:
        raise ValueError(f"unknown sample target {name!r}; known: {', '.join(TARGET_NAMES)}")
    return _data(f"sample-correspondences-{name}.json")


@dataclass(frozen=True)
class SampleTarget:
    """A sample target face and what is needed to make its ground-truth expressions.

    V : (n, 3) float64 neutral vertices, mm.       F : (m, 3) int64 triangles.
    deltas : (53, n, 3) float32 ARKit blendshape deltas at these vertices, mm.
    names : (53,) blendshape names.               regions : (n,) int64 0 top, 1 middle, 2 bottom.
    """

    name: str
    V: np.ndarray
    F: np.ndarray
    deltas: np.ndarray
    names: tuple
    regions: np.ndarray

    def expression(self, expression, amount=1.0):
        """(n, 3) float64: this face performing a named expression (or a weight mix)."""
        w = expression_weights(expression, self.names) * amount
        return self.V + np.tensordot(w, self.deltas.astype(np.float64), axes=1)


@lru_cache(maxsize=None)
def load_target(name):
    with np.load(target_path(name)) as d:
        return SampleTarget(name, d["vertices"].astype(np.float64), d["triangles"].astype(np.int64),
                            d["expression_deltas"].astype(np.float32),
                            tuple(str(s) for s in d["expression_names"]),
                            d["regions"].astype(np.int64))
