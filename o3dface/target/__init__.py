"""The one place a target becomes something we can drive: `retarget`, `fit` and the app load
targets here, with one set of defaults.

    t = load_target("character.glb")              # or "target-a", a .obj / .ply / .npz
    print(t.scene.describe())                      # unit, axes, head part, and how each was decided
    c, fitted, message = take_controls(t, out)     # picked file, else an earlier fit, else fit now

    load.py    name / path -> Target: scene (every part), head part, unit, axes, materials,
               its correspondence file (given, the sample's own, or the one beside the mesh)
    rig.py     the controls that drive it: a picked file, a fitted one, or dense; the fit-on-open rule
    fitted.py  a fitted state saved beside the output and reloaded by the next run
    parts.py   which part is the face, which parts follow it (jaw, surface) and which stay still
"""

from .load import Target, TargetError, axes_from_face, correspondences_beside, deform_options, face_axes, load_target
from .rig import needs_fit, read_controls, take_controls
from .fitted import fit_and_save, fitted_path, load_fitted
from .parts import part_followers, part_frames, part_rules, with_face

__all__ = ["Target", "TargetError", "load_target", "face_axes", "axes_from_face", "correspondences_beside", "deform_options", "needs_fit",
           "read_controls", "take_controls", "fit_and_save", "fitted_path", "load_fitted", "part_followers",
           "part_frames", "part_rules", "with_face"]
