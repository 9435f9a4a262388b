"""One error hierarchy: everything a user can fix is an `O3DFaceError` (a ValueError), and
every command maps it to one line on stderr and exit code 2 (`o3dface.cli.main`), never a
traceback. The families keep their homes and names (each subclasses O3DFaceError):

    O3DFaceError
      UserError           o3dface.cli           a command's own argument checks
      MeshError           o3dface.mesh          a mesh file: unreadable, malformed, no such part
        TargetError       o3dface.target        a target that cannot be loaded
      CorrespondenceError o3dface.correspondence a correspondence file or edit
        FitError          o3dface.correspondence.fit   no face found by the zero-click fit
      MeshlabPPError      o3dface.correspondence.pp    a MeshLab .pp / .pptpl file
      DeformError         o3dface.deform        a method, its options, a mesh it refuses
        PartError         o3dface.deform.parts  a part that cannot follow by its rule
      SourceError         o3dface.capture       a recording, video or sensor
      CheckpointError     o3dface.tracking      a tracker checkpoint
      PipelineError       o3dface.take          a take that cannot run
      SafeReadError       o3dface.safeio        an input refused (size, kind, outside its folder)

    try: ...
    except O3DFaceError as exc: print(message(exc))
"""

from __future__ import annotations

__all__ = ["O3DFaceError", "UserError", "message"]


class O3DFaceError(ValueError):
    """An error the user can fix; its message says what and where, in one line."""


class UserError(O3DFaceError):
    """A command's own check failed (bad flags, names); printed as one line, exit code 2."""


def message(exc):
    """What a command prints for an O3DFaceError after "o3dface CMD: error: " (never empty)."""
    return str(exc).strip() or type(exc).__name__
