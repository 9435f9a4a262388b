"""ARKit's 52 blendshape weights: solved from tracking, written, read, streamed.

    from o3dface.arkit import ArkitSolver, read_weights, write_livelink_csv
    s = ArkitSolver(tracker.neutral)       # once per performer (o3dface.arkit.solve)
    w = s(result.head, result.timestamp)   # (52,) in ARKIT_NAMES order, filtered per region

    names.py     the 52 names, Live Link's CSV / packet orders, three name styles
    basis.py     ICT-FaceKit's ARKit-named shapes at the 468 landmarks, fitted to a performer
    solve.py     bounded least squares per frame, mirror prior, One Euro per region, head angles
    livelink.py  Live Link Face CSV takes and UDP packets
    weights.py   weights files in (Live Link, MediaPipe JSON/CSV, ours), the JSON dump out
    profile.py   per-channel gain / offset / clamp / smoothing, neutral calibration
    take.py      `--formats arkit` and weights files as `--recording` (o3dface.take)
    stream.py    `o3dface stream`: Live Link UDP, VMC OSC (python-osc, imported when used)

Nothing heavy is imported here (scipy when a solver is built).
"""

from .livelink import decode_packet, encode_packet, write_livelink_csv
from .names import ARKIT_NAMES, LIVELINK_CSV_NAMES, LIVELINK_NAMES, POSE_NAMES, normalise_name, styled
from .solve import ArkitSolver, head_angles
from .weights import WeightsTake, read_weights, write_weights_json

__all__ = ["ArkitSolver", "head_angles", "ARKIT_NAMES", "LIVELINK_CSV_NAMES", "LIVELINK_NAMES", "POSE_NAMES",
           "normalise_name", "styled", "read_weights", "write_weights_json", "WeightsTake", "write_livelink_csv",
           "encode_packet", "decode_packet"]
