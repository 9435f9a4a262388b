"""MediaPipe's canonical face, the topology of the source tracking mesh, and the landmark facts
o3dface relies on, in one place.

    V, F = canonical_mesh()      # (468, 3) float64 mm, head space (+x the performer's left,
                                 # +y up, +z forward); (898, 3) int64. Vertex i is landmark i.

Landmark ids are MediaPipe's 468-point face mesh (o3dface/data/mediapipe, Apache-2.0). Left and
right are the performer's own. Light: numpy, and scipy for mirror_index only; no model is
loaded.
"""

from __future__ import annotations

import re
from functools import lru_cache

import numpy as np

from .models import model_path

__all__ = ["NUM_LANDMARKS", "STABLE_LANDMARKS", "MOUTH_MOVED_LANDMARKS", "SKIN_LANDMARKS", "INNER_LIP_UPPER",
           "INNER_LIP_LOWER", "EYE_CONTOURS", "IBUG_TO_MEDIAPIPE", "parse_canonical_obj", "canonical_mesh",
           "canonical_normals", "procrustes_weights", "pose_weights", "mirror_index", "face_oval"]

NUM_LANDMARKS = 468

# Landmarks that expressions hardly move: forehead, temples, nose bridge and tip, eye corners.
STABLE_LANDMARKS = (10, 151, 9, 8, 168, 6, 197, 195, 5, 4, 3, 248, 33, 133, 362, 263, 103, 67, 109,
                    338, 297, 332, 127, 356, 234, 454, 162, 389, 21, 251, 71, 301, 193, 417, 122, 351,
                    196, 419)
# jaw and cheek landmarks with a Procrustes weight that the mouth moves (kept out of the pose fit)
MOUTH_MOVED_LANDMARKS = (136, 365, 205, 425)
# skin: forehead, cheeks, nose, chin (a point above the forehead, for the hair, fell on the
# background of small faces: more change for the same face than between two people)
SKIN_LANDMARKS = (10, 151, 9, 50, 280, 205, 425, 117, 346, 4, 195, 152, 199, 101, 330)
# the inner lip contours, right corner -> left (both start at 78 and end at 308)
INNER_LIP_UPPER = (78, 191, 80, 81, 82, 13, 312, 311, 310, 415, 308)
INNER_LIP_LOWER = (78, 95, 88, 178, 87, 14, 317, 402, 318, 324, 308)
# the eye contours (both eyes)
EYE_CONTOURS = (7, 33, 133, 144, 145, 153, 154, 155, 157, 158, 159, 160, 161, 163, 173, 246,
                249, 263, 362, 373, 374, 380, 381, 382, 384, 385, 386, 387, 388, 390, 398, 466)
# iBUG-68 landmark (0-based) -> MediaPipe vertex, for the points both define the same way
IBUG_TO_MEDIAPIPE = {36: 33, 39: 133, 42: 362, 45: 263, 30: 4, 48: 61, 54: 291, 8: 152,
                     51: 0, 57: 17, 27: 168, 17: 70, 21: 107, 22: 336, 26: 300, 33: 2}


def parse_canonical_obj(text):
    """(V (468, 3) float64 mm, F (898, 3) int64) of the text of canonical_face_model.obj (in cm)."""
    V, F = [], []
    for line in text.splitlines():
        if line.startswith("v "):
            V.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            F.append([int(tok.split("/")[0]) - 1 for tok in line.split()[1:4]])
    return np.array(V, np.float64) * 10.0, np.array(F, np.int64)   # cm -> mm


@lru_cache(maxsize=None)
def _canonical():
    """The shared read-only (V, F); callers that keep or change them take canonical_mesh()."""
    V, F = parse_canonical_obj(model_path("canonical_face_model.obj").read_text())
    V.setflags(write=False)
    F.setflags(write=False)
    return V, F


def canonical_mesh():
    """MediaPipe's canonical face: (V (468, 3) float64 mm, head space; F (898, 3) int64).

    Vertex i is landmark i: this is the topology of the source tracking mesh.
    """
    V, F = _canonical()
    return V.copy(), F.copy()


@lru_cache(maxsize=None)
def canonical_normals():
    """(468, 3) float64 unit vertex normals of the canonical face (read-only)."""
    from ..mesh import vertex_normals

    N = vertex_normals(*_canonical())
    N.setflags(write=False)
    return N


@lru_cache(maxsize=None)
def _procrustes():
    text = model_path("geometry_pipeline_metadata_landmarks.pbtxt").read_text()
    w = np.zeros(NUM_LANDMARKS)
    for i, x in re.findall(r"landmark_id:\s*(\d+)\s+weight:\s*([0-9.eE+-]+)", text):
        w[int(i)] = float(x)
    return w


def procrustes_weights():
    """(468,) float64: MediaPipe's Procrustes landmark weights (head pose), 0 elsewhere."""
    return _procrustes().copy()


def pose_weights():
    """(468,) float64 weights of the head-pose fit (sum 1): 2/3 spread evenly over
    STABLE_LANDMARKS, 1/3 MediaPipe's Procrustes weights without the jaw and cheek landmarks
    (MOUTH_MOVED_LANDMARKS) that the mouth moves. On the sample this halves the pose's share of
    the control-point error against MediaPipe's weights alone (`o3dface evaluate tracking`)."""
    w = procrustes_weights()
    w[list(MOUTH_MOVED_LANDMARKS)] = 0.0
    s = np.zeros(NUM_LANDMARKS)
    s[list(STABLE_LANDMARKS)] = 1.0
    return (2.0 / 3.0) * s / s.sum() + (1.0 / 3.0) * w / w.sum()


@lru_cache(maxsize=None)
def _mirror():
    from scipy.spatial import cKDTree

    C = _canonical()[0]
    m = cKDTree(C).query(C * [-1.0, 1.0, 1.0])[1]
    m.setflags(write=False)
    return m


def mirror_index():
    """(468,) int: the landmark that mirrors each one about the canonical's x = 0 plane."""
    return _mirror().copy()


def face_oval():
    """(36,) int64 sorted: the canonical mesh's open boundary, MediaPipe's face oval."""
    from ..mesh.graph import boundary_vertices

    return boundary_vertices(_canonical()[1], NUM_LANDMARKS)
