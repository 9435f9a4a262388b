#!/usr/bin/env python3
"""Render an exported animated .glb before / after: the rest pose and one frame, every part
textured, side by side (docs/character-before-after.png for the README).

    python scripts/render_character.py OUT/ict_character/ict_character.glb [--frame K] [--out PNG]

The frame is evaluated from the .glb itself (its 'o3dface' animation's weights at key K times
the morph targets, added in each mesh's own space), so the picture shows what a viewer plays.
--frame defaults to the key where the head moves most. Ray cast with o3dface.sample's CPU
renderer (Open3D RaycastingScene); texture colours are sampled at the vertices.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def animated_parts(scene):
    """{part index: (T, n, 3) scene-space offsets} played by the 'o3dface' animation."""
    doc, acc = scene.extra["document"], scene.extra["accessors"]
    anim = next(a for a in doc["animations"] if a.get("name") == "o3dface")
    out = {}
    for ch in anim["channels"]:
        node = ch["target"]["node"]
        pi = next(i for i, p in enumerate(scene.parts) if p.source["node"] == node)
        part = scene.parts[pi]
        mesh = doc["meshes"][part.source["mesh"]]
        W = acc(anim["samplers"][ch["sampler"]]["output"]).reshape(-1)
        K_all = len(mesh["primitives"][0]["targets"])
        W = W.reshape(-1, K_all)
        D = np.zeros((W.shape[1], len(part.V), 3))
        for pr in part.source["primitives"]:
            prim = mesh["primitives"][pr["primitive"]]
            for k, t in enumerate(prim["targets"]):
                D[k, pr["start"]:pr["start"] + pr["count"]] = acc(t["POSITION"])
        L = part.source["to_local"]
        to_world = np.linalg.inv(L)
        local = np.einsum("tk,knc->tnc", W, D)
        out[pi] = local @ to_world.T if to_world.ndim == 2 else np.einsum("nij,tnj->tni", to_world, local)
    return out


def vertex_colours(scene, part):
    """(n, 3) uint8 colours: the material's base colour times its texture at the vertex UVs."""
    import cv2

    doc, bufs = scene.extra["document"], scene.extra["buffers"]
    mi = doc["meshes"][part.source["mesh"]]["primitives"][0].get("material")
    mat = doc["materials"][mi] if mi is not None else {}
    pbr = mat.get("pbrMetallicRoughness", {})
    rgb = np.array((pbr.get("baseColorFactor") or [1, 1, 1, 1])[:3]) * 255
    C = np.tile(rgb, (len(part.V), 1))
    tex = pbr.get("baseColorTexture")
    if tex is not None and part.uv is not None:
        img = doc["images"][doc["textures"][tex["index"]]["source"]]
        v = doc["bufferViews"][img["bufferView"]]
        data = bufs[v["buffer"]][v.get("byteOffset", 0):v.get("byteOffset", 0) + v["byteLength"]]
        im = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]
        h, w = im.shape[:2]
        x = np.clip((part.uv[:, 0] % 1.0) * (w - 1), 0, w - 1).astype(int)
        y = np.clip((part.uv[:, 1] % 1.0) * (h - 1), 0, h - 1).astype(int)
        C = C * im[y, x] / 255.0
    return np.clip(C, 0, 255).astype(np.uint8)


def render(scene, offsets, frame, yaw=0.0, width=480, height=560):
    from o3dface.sample.recording import render_frame

    Vs, Fs, Cs, base = [], [], [], 0
    for i, p in enumerate(scene.parts):
        if "occlusion" in p.name or "blend" in p.name or "lacrimal" in p.name:
            continue                                          # see-through films: not for a ray caster
        V = p.V + (offsets[i][frame] if (i in offsets and frame is not None) else 0.0)
        Vs.append(V)
        Fs.append(p.F + base)
        Cs.append(vertex_colours(scene, p))
        base += len(V)
    V, F, C = np.concatenate(Vs) * 1000.0, np.concatenate(Fs), np.concatenate(Cs)
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    center = (V.max(0) + V.min(0)) / 2
    Vc = ((V - center) @ R.T) @ np.diag([1.0, -1.0, -1.0]).T + [0.0, 0.0, 560.0]
    K = np.array([[1.2 * width, 0, width / 2], [0, 1.2 * width, height / 2], [0, 0, 1.0]])
    color, _ = render_frame(Vc, F, C, rng=None, K=K, width=width, height=height)
    return color


def main(argv=None):
    import cv2

    from o3dface.mesh import load_scene

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("glb")
    ap.add_argument("--frame", type=int)
    ap.add_argument("--out", default=str(ROOT / "docs" / "character-before-after.png"))
    args = ap.parse_args(argv)
    scene = load_scene(args.glb)
    offsets = animated_parts(scene)
    head = offsets[scene.head_index]
    k = args.frame if args.frame is not None else int(np.linalg.norm(head, axis=2).max(axis=1).argmax())
    tiles = []
    for label, frame, yaw in (("rest", None, 0.0), (f"frame {k}", k, 0.0), ("rest", None, 0.6),
                              (f"frame {k}", k, 0.6)):
        img = np.ascontiguousarray(render(scene, offsets, frame, yaw)[:, :, ::-1])
        cv2.putText(img, label, (12, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (30, 30, 30), 2, cv2.LINE_AA)
        tiles.append(img)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), np.concatenate(tiles, axis=1))
    print(f"{out}: {scene.describe()}, frame {k} (head moves up to "
          f"{np.linalg.norm(head[k], axis=1).max() * scene.unit:.1f} mm)")


if __name__ == "__main__":
    main()
