"""The figures a deformation must pass on a real head, per frame (see the package docstring):

  turned          triangles near the mouth (centroid within MOUTH_REACH x the mouth's
                  half-width of its centre) that the deformation turns over: the deformed
                  normal points against the rest normal where the true one does not
  back_pct        95th percentile of the motion of the back of the head (vertices farther than
                  the controls' spread from every control and BACK x spread behind their
                  centroid, against the face's forward direction), % of the eye-corner distance
  lip_open_mm     how far the lower lip truly moves away from the upper lip (mean motion of the
                  lower lip's vertices minus the upper lip's, o3dface.deform.mouth's lip sides)
  lip_follow_pct  how far the upper lip wrongly follows it: the upper lip's mean error along
                  that opening, % of the opening (0: lips part as they should; 100: the upper
                  lip goes down with the lower one; < 0: it stays too high)

Summaries: the worst frame for turned and back_pct, the most open frame for lip_follow_pct.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FIGURES", "FigureSets", "frame_figures", "turned_triangles"]

FIGURES = ("turned", "back_pct", "lip_open_mm", "lip_follow_pct")
MOUTH_REACH = 1.5
BACK = 0.3
MIN_BACK = 20


@dataclass
class FigureSets:
    """Vertex / triangle sets of one rest mesh. F : (m, 3) int64.  mouth_tris, back, upper,
    lower : int64 ids.  eye_mm : eye-corner distance (mesh units)."""

    F: np.ndarray
    mouth_tris: np.ndarray
    back: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    eye_mm: float

    @classmethod
    def build(cls, V, F, controls, control_names=None):
        from scipy.spatial import cKDTree

        from ...deform.falloff import control_spread
        from ...deform.mouth import Mouth, control_names_for, mouth_controls
        from ...mesh import vertex_normals

        V = np.asarray(V, np.float64)
        F = np.asarray(F, np.int64)
        controls = np.asarray(controls, np.int64)
        names = control_names_for(len(controls), control_names)
        at = dict(zip(names, controls))
        eye = float(np.linalg.norm(V[at["eye_outer_l"]] - V[at["eye_outer_r"]]))
        mouth = Mouth(V, F, mouth_controls(controls, names))
        half = 0.5 * float(np.linalg.norm(V[at["mouth_corner_l"]] - V[at["mouth_corner_r"]]))
        centre = V[[at[n] for n in ("mouth_corner_l", "mouth_corner_r", "inner_upper_lip", "inner_lower_lip")]].mean(axis=0)
        near = np.linalg.norm(V[F].mean(axis=1) - centre, axis=1) < MOUTH_REACH * half
        spread = control_spread(V, controls)
        C = V[controls]
        forward = vertex_normals(V, F)[controls].sum(axis=0)
        forward /= max(np.linalg.norm(forward), 1e-12)
        far = cKDTree(C).query(V)[0] > spread
        behind = (V - C.mean(axis=0)) @ forward < -BACK * spread
        back = np.flatnonzero(far & behind)
        return cls(F, np.flatnonzero(near), back if len(back) >= MIN_BACK else back[:0],
                   np.flatnonzero(mouth.sides > 0), np.flatnonzero(mouth.sides < 0), eye)


def _face_normals(V, F):
    return np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])


def turned_triangles(sets, rest, V_pred, V_true):
    """(t,) int64 ids (into sets.F) of the mouth triangles the deformation turns over: deformed
    normal against the rest normal where the true one is not; triangles of (near) zero rest
    area (2 area <= 1e-6 x the largest) have no normal to turn and are never counted.
    rest, V_pred, V_true : (n, 3) float64."""
    T = sets.F[sets.mouth_tris]
    n0, npred, ntrue = _face_normals(rest, T), _face_normals(V_pred, T), _face_normals(V_true, T)
    area = np.linalg.norm(n0, axis=1)
    ok = area > 1e-6 * max(float(area.max()), 1e-300) if len(area) else area > 0
    flipped = np.einsum("ij,ij->i", npred, n0) < 0
    truly = np.einsum("ij,ij->i", ntrue, n0) < 0
    return sets.mouth_tris[flipped & ~truly & ok]


def frame_figures(sets, rest, V_pred, V_true):
    """{figure: value} for one frame. rest, V_pred, V_true : (n, 3) float64."""
    turned = len(turned_triangles(sets, rest, V_pred, V_true))
    if len(sets.back):
        back = float(np.percentile(np.linalg.norm(V_pred[sets.back] - rest[sets.back], axis=1), 95))
        back_pct = 100.0 * back / sets.eye_mm
    else:
        back_pct = np.nan
    d_true, d_pred = V_true - rest, V_pred - rest
    g = d_true[sets.lower].mean(axis=0) - d_true[sets.upper].mean(axis=0)
    opening = float(np.linalg.norm(g))
    if opening > 1e-9 and len(sets.upper):
        follow = 100.0 * float(((d_pred - d_true)[sets.upper] @ (g / opening)).mean()) / opening
    else:
        follow = np.nan
    return {"turned": turned, "back_pct": back_pct, "lip_open_mm": opening, "lip_follow_pct": follow}
