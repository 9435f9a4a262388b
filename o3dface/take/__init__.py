"""Takes, `o3dface retarget`: headless capture -> tracking -> retargeting -> deformation -> export.

One take (a recording onto one or more targets):

    o3dface retarget --recording R --target T [--target T2 ...] [--correspondences C ...]
                     --method M [--option key=value ...] --out DIR [--formats obj,npz,glb,csv]

Many takes, from a manifest (data_schema/manifest.schema.json) or a folder of recordings
(every entry `o3dface.capture.open_source` reads is a take, all onto the --target list):

    o3dface retarget --manifest takes.json --out DIR [--jobs N]      # local processes
    o3dface retarget --manifest recordings/ --target T --out DIR --scheduler tcp://host:8786

Output of a take (DIR, or DIR/<take> for many):
    frames.csv                  per frame: tracking status and reason, head pose, ms per stage
    <target>/frames/frame_NNNNNN.obj|.ply   the whole target per tracked frame (N = recording frame)
    <target>/<target>.npz       the head part, all frames (o3dface.export.save_animation)
    <target>/<target>.glb       glTF 2.0: the target's own scene plus morph targets and an animation
    <target>/<target>.usdc      USD with time-sampled points (--formats usd; usd-core)
    source/source.glb, view.json  with glb: the tracked performer and the 38 on each character,
                                for `o3dface view` (viewdata.py)
    run.json                    the summary, written last: its presence means "complete"
    .o3dface-partial/           tracking state in chunks while running (removed at the end)

    .o3dface.lock               the PID of the run writing the folder (removed at the end)

Every file is written atomically. A run killed half-way (even by SIGKILL) leaves complete
chunks and complete frame files only; each chunk carries the tracker's checkpoint
(FaceTracker.checkpoint: filter, face ROI, neutral, calibration), so `--resume` restores the
tracker exactly where the last chunk ended and its outputs are identical to an uninterrupted
run's. A second run into a folder another live run holds is refused naming that run's PID; a
lock left by a dead process is taken over. A run in which no frame could be tracked leaves
nothing in the output folder. In a batch, each take fails alone (one line each; exit code 2).

Retargeting: displacements are measured from the performer's neutral (the tracker's median
of its first frames) in head space and mapped onto each target by the similarity s * R
between the performer's neutral control points and the target's (o3dface.retarget).

Thread role: `run_take` runs in a worker process (local pool or a Dask worker); it touches no
GUI and shares no state. Only `main` prints.

    spec.py      TakeSpec / TargetSpec, loading targets, correspondences and the recording
    runner.py    run_take: one take, chunked tracking state, frames.csv
    export.py    a target's outputs, frames streamed in chunks
    viewdata.py  the performer's .glb and view.json for `o3dface view`
    manifest.py  many takes: manifests, folders of recordings, local pool or Dask
    cli.py       the `o3dface retarget` command
"""

from .spec import FORMATS, PipelineError, TakeSpec, TargetSpec
from .runner import run_take
from .manifest import load_manifest, run_takes, takes_from_folder

__all__ = ["TakeSpec", "TargetSpec", "PipelineError", "run_take", "load_manifest", "takes_from_folder",
           "run_takes", "FORMATS"]
