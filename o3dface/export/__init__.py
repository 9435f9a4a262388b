"""Writers for retargeted animation: a mesh per frame, NPZ, glTF 2.0 (.glb), CSV.

Every writer is atomic (o3dface.atomic): a reader never finds a half-written file under a
final name. Plain arrays in, a path out; nothing here imports open3d, matplotlib or a GUI.

    write_mesh("f_000012.obj", V, F)                 # .obj | .ply (MESH_WRITERS by ending)
    save_animation("take.npz", V, F, frames, times)  # all frames, compact; load_animation()
    write_glb("take.glb", V, F, frames, times)       # morph targets + an animation (o3dface.export.gltf,
    write_scene_glb("take.glb", scene, frames, times)  # the one glTF writer: one mesh or a whole scene)
    write_csv("frames.csv", rows, columns)           # per-frame status, pose, timings
"""

from __future__ import annotations

from .animation import load_animation, save_animation
from .gltf import write_glb, write_scene_glb
from .meshes import MESH_WRITERS, write_mesh, write_obj, write_ply
from .table import write_csv

__all__ = ["MESH_WRITERS", "write_mesh", "write_obj", "write_ply", "save_animation", "load_animation",
           "write_glb", "write_scene_glb", "write_csv"]
