"""A take's outputs for one target, with frames streamed in chunks (memory bounded by a chunk,
not by the take): OBJ / PLY per frame, the NPZ animation, the animated .glb, USD.

Frames are deformed again for each pass a writer needs (a deformation is a matrix product,
far cheaper than holding 3,000 frames of a 134k-vertex mesh).

    head = head_frames(rig, disp)        # callable -> iterator of (c, n, 3) head positions
    files, info = export_target(t, head, times, idx, formats, tdir, out, glb_basis, meta, report)
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..target.parts import part_followers, part_frames   # they live there; kept here for old callers

__all__ = ["head_frames", "part_followers", "part_frames", "export_target", "CHUNK_FRAMES"]

CHUNK_FRAMES = 32


def head_frames(rig, disp, chunk=CHUNK_FRAMES):
    """A callable: each call yields the deformed head, (c, n, 3) float64 chunks of `disp`'s frames."""
    def frames():
        for a in range(0, len(disp), chunk):
            yield np.stack([rig.deform(d) for d in disp[a:a + chunk]])
    return frames


def _frame_parts(scene, chunk_by_part, j, rest_normals):
    """The parts of frame j of a chunk as dicts for the scene writers (normals of the frame;
    `rest_normals` {part: (n, 3)} for the parts that do not move)."""
    from ..mesh import vertex_normals

    parts = []
    for i, p in enumerate(scene.parts):
        V = chunk_by_part[i][j] if i in chunk_by_part else p.V
        uv = p.uv
        if uv is not None and scene.format == "gltf":          # glTF's v runs down, OBJ's and PLY's up
            uv = np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1)
        parts.append({"name": p.name, "V": V, "F": p.F, "uv": uv, "corner_uv": p.corner_uv,
                      "colors": p.colors, "normals": rest_normals[i] if i not in chunk_by_part else
                      vertex_normals(V, p.F, zero=(0.0, 0.0, 1.0)),
                      "materials": p.source.get("materials") or [p.material],
                      # an OBJ's face_material indexes its own names; a glTF part's is the document's
                      # material index (o3dface.app.looks), not a place in [p.material]
                      "face_material": p.source.get("face_material") if p.source.get("materials") else None})
    return parts


def _copy_materials(scene, folder):
    """The target's materials written beside the frames as one materials.mtl, with the
    base-colour textures they use (read through o3dface.resolve, named with
    o3dface.atomic.safe_name, so no name from the input reaches outside `folder`); its names."""
    from .. import atomic
    from ..export.usd import _textures

    if scene.format not in ("gltf", "obj"):
        return []
    mats = scene.extra.get("materials") or {} if scene.format == "obj" else {}
    text = ""
    for name, (rgb, tex) in _textures(scene, folder).items():
        keep = "".join(f"{ln}\n" for ln in mats.get(name, {}).get("lines", []) if not ln.startswith("Kd "))
        text += (f"newmtl {' '.join(str(name).split()) or 'default'}\nKd {rgb[0]:g} {rgb[1]:g} {rgb[2]:g}\n" + keep +
                 (f"map_Kd {tex}\n" if tex else ""))
    if not text:
        return []
    atomic.write_text(folder / "materials.mtl", text)
    return ["materials.mtl"]


def export_target(t, head, times, idx, formats, tdir, out, glb_basis="auto", meta=None, report=None,
                  resume=False, take=None, morphs=None):
    """Write the target's outputs; returns (files relative to `out`, info for run.json).

    t : LoadedTarget (t.scene the whole target).  head : callable of (c, n, 3) chunks.
    times : (T,) s.  idx : (T,) recording frame numbers.  report : callable(done, total, s, what).
    take : the take's name: the glb's animation is called so (None: 'o3dface').
    morphs : {part index: (T, K) weights} (`--drive morphs`): the glb plays the target's own
    morph targets with these instead of new ones of moved vertices.
    """
    from ..export import save_animation
    from ..export.meshes import SCENE_WRITERS

    scene = t.scene
    c = t.correspondences            # the 38 named points, whatever drives the head
    followers = part_followers(scene, (c.target_vertices, c.names), getattr(t, "part_rules", None))
    moving = part_frames(scene, head, followers)
    files, info = [], {"scene": scene.describe()}
    from ..mesh import vertex_normals

    rest_normals = {i: vertex_normals(p.V, p.F, zero=(0.0, 0.0, 1.0)) for i, p in enumerate(scene.parts)
                    if i not in moving and ("obj" in formats or "ply" in formats)}
    for ending in ("obj", "ply"):
        if ending not in formats:
            continue
        t2 = time.perf_counter()
        mtllib = _copy_materials(scene, tdir / "frames") if ending == "obj" else []
        j = 0
        chunks = {i: f() for i, f in moving.items()}
        for head_chunk in chunks[scene.head_index]:
            by_part = {scene.head_index: head_chunk}
            by_part.update({i: next(g) for i, g in chunks.items() if i != scene.head_index})
            for c in range(len(head_chunk)):
                k = idx[j]
                p = tdir / "frames" / f"frame_{k:06d}.{ending}"
                if not (resume and p.is_file()):
                    SCENE_WRITERS[f".{ending}"](p, _frame_parts(scene, by_part, c, rest_normals), mtllib)
                j += 1
                if report and (j % 25 == 0 or j == len(idx)):
                    report(j, len(idx), time.perf_counter() - t2, f"{t.name} .{ending}")
        files.append(str((tdir / "frames").relative_to(out)) + f"/frame_*.{ending}")
    if "npz" in formats:
        files.append(str(save_animation(tdir / f"{t.name}.npz", t.V, t.F, head, times, idx, meta).relative_to(out)))
    if "glb" in formats:
        from ..export.gltf import write_scene_glb

        if morphs:
            g = write_scene_glb(tdir / f"{t.name}.glb", scene, {}, times, basis="frames", name=take or "o3dface",
                                morph_weights=morphs)
            g = {**g, "drive": "morphs", "basis": "morphs"}
        else:
            g = write_scene_glb(tdir / f"{t.name}.glb", scene, moving, times, basis=glb_basis, name=take or "o3dface")
        files.append(str((tdir / f"{t.name}.glb").relative_to(out)))
        info["glb"] = g
    if "usd" in formats:
        from ..export.usd import write_usd

        fps = (meta or {}).get("fps", 30.0)
        files.append(str(write_usd(tdir / f"{t.name}.usdc", scene, moving, times, fps=fps).relative_to(out)))
        files.append(str((tdir / f"{t.name}.clips").relative_to(out)) + "/")        # its value clips
    return files, info
