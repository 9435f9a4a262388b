"""Run by Blender's Python (bpy 4.5): import a .glb as a user would (default options) and print,
as one JSON line, what Blender plays: per mesh, its vertices in glTF axes (world space: +Y up,
from Blender's +Z up) at the asked glTF times, the active action of its shape keys, the shape
keys' slider ranges and the range of their keyed values, and the rest (Basis) vertices.

    python blender_play.py FILE.glb MESH_NAME T0 T1 ...    (times in seconds from the first key)
"""

import json
import sys

import bpy


def main(argv):
    path, mesh_name, times = argv[0], argv[1], [float(t) for t in argv[2:]]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=path)
    scene = bpy.context.scene
    fps = scene.render.fps / scene.render.fps_base
    out = {"fps": fps, "actions": [a.name for a in bpy.data.actions], "meshes": {}}
    objs = [o for o in bpy.data.objects if o.type == "MESH" and o.data.name == mesh_name]
    for o in objs:
        sk = o.data.shape_keys
        ad = sk.animation_data if sk else None
        action = ad.action if ad else None
        fcurves = list(action.fcurves) if action is not None and hasattr(action, "fcurves") else []
        keyed = [k.co[1] for fc in fcurves for k in fc.keyframe_points]
        first = min((k.co[0] for fc in fcurves for k in fc.keyframe_points), default=0.0)
        frames = []
        for t in times:
            f = first + t * fps
            scene.frame_set(int(f // 1), subframe=float(f - f // 1))
            dg = bpy.context.evaluated_depsgraph_get()
            ev = o.evaluated_get(dg)
            m = ev.to_mesh()
            W = ev.matrix_world
            frames.append([[(W @ v.co)[0], (W @ v.co)[2], -(W @ v.co)[1]] for v in m.vertices])
            ev.to_mesh_clear()
        W = o.matrix_world
        rest = [[(W @ v.co)[0], (W @ v.co)[2], -(W @ v.co)[1]] for v in sk.key_blocks[0].data] if sk else []
        out["meshes"][o.name] = {
            "rest": rest,
            "action": action.name if action is not None else None,
            "sliders": [[k.slider_min, k.slider_max] for k in sk.key_blocks[1:]] if sk else [],
            "keyed": [min(keyed), max(keyed)] if keyed else None,
            "keys": len(sk.key_blocks) - 1 if sk else 0,
            "frames": frames,
        }
    print("O3DFACE-JSON " + json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
