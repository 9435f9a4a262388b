"""`o3dface evaluate quality`: retargeting error of every method against ground truth.

Ground truth comes from ICT-FaceKit: every sample target carries the 53 ARKit expression
deltas at its vertices, so the same expression weights give the true target shape
(`o3dface.sample.load_target(name).expression(expr)`). Control sources, each a row set:

  true-target   the target's own true control displacements: isolates the deformation.
  cross-target  the other sample target performs (target-b for target-a and the reverse): its
                true control displacements retargeted by the similarity s * R of the control
                points (o3dface.retarget.Retargeter): retargeting + deformation, no recording.
  cross-target-raw  (on request) the same displacements applied as they are, without s * R.
  true-source   with --recording: the recording performer's true control displacements (the
                surface points under the control landmarks of frame 0, o3dface.sample.recording),
                retargeted; frames that hold an expression at full strength.
  tracked       with --recording: the same frames tracked by o3dface.tracking (the whole chain).

Methods: every deformer variant worth a row (METHODS), any other registered deformer with
its defaults, the `nearest` baseline (every vertex moves with its nearest control point)
that every method must beat, and `rest` (no deformation), the zero line.

Metrics, per frame (expression), per target, per region (top / middle / bottom / all):
  err_mean, err_p95, err_max   |deformed - true| per vertex, mm
  err_moving                   mean of it over the vertices that truly move > 1 mm
  normal_deg_mean / _p95       angle between deformed and true area-weighted vertex normals
  detail_mean                  |L V_deformed - L V_true| of the uniform (umbrella) Laplacian
                               coordinates, mm: the differential "detail" the paper says the
                               Laplacian keeps better than RBF
  seam_mean / seam_p95         across edges whose ends lie in different regions: the jump of
                               the displacement error, |(d_i - d_j) - (d*_i - d*_j)|, mm
Outputs: a printed table (medians over frames), quality.csv (every row), summary.csv,
heat maps of per-vertex error (heatmap-<target>-<source>.png: methods x expressions) and a
bar plot (bars-<target>.png: one panel per method).
"""


from __future__ import annotations

from .cases import (Case, cross_target_cases, recording_cases, sample_correspondences, track_recording,
                    true_target_cases)
from .command import main
from .metrics import (METRICS, MOVING_MM, REGION_NAMES, NearestControl, RestPose, TargetGeometry, frame_metrics,
                      normal_angles, region_edges, umbrella_laplacian, vertex_normals)
from .plots import draw_heat, plot_bars, plot_heatmaps, save_figure
from .run import BASELINES, METHODS, REFUSED, SOURCES, build_methods, evaluate, format_table, summarize

__all__ = ["METHODS", "Case", "NearestControl", "RestPose", "vertex_normals", "normal_angles",
           "umbrella_laplacian", "region_edges", "frame_metrics", "true_target_cases",
           "cross_target_cases", "recording_cases", "track_recording", "evaluate", "summarize", "main",
           "build_methods", "TargetGeometry", "sample_correspondences", "BASELINES", "SOURCES", "METRICS",
           "MOVING_MM", "REFUSED", "REGION_NAMES", "draw_heat", "plot_bars", "plot_heatmaps", "save_figure", "format_table"]
