#!/usr/bin/env python3
"""Make the real-looking test characters under tests/assets/ (deterministic, byte for byte).

    python scripts/make_test_assets.py [--shared ../shared/data] [--out tests/assets]

From ../shared (ICT-FaceKit, MediaPipe; both MIT):
- ict_character.glb: ICT-FaceKit's neutral head as one glTF character of 17 meshes (its 18
  parts less 'narrow_face', which is a subset of 'face'), in metres, Y-up, facing +Z;
  7 materials, 2 textures made here (skin, eye), cylindrical / spherical UVs, normals, a
  3-joint skin (root, neck, head) and a 'nod' animation of the head joint.
- mediapipe_face.obj + .mtl + .png: MediaPipe's canonical face with its own UVs, in cm,
  indented with tabs, quads where two triangles share an edge.
From o3dface's shipped sample (no ../shared needed):
- target_b_strips.ply: sample target-b (mm) as a binary PLY whose triangles are a
  `tristrips` element, with vertex colours.
Each comes with its 38-point correspondence file (<name>.correspondences.json).

`variant(glb, out, unit=..., up=..., forward=...)` writes the character as a multi-part OBJ in
another unit and frame (the tests make cm, mm Z-up and metres facing -Z from the .glb).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from o3dface.export.gltf import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, FLOAT, UINT8, UINT16, GlbBuilder  # noqa: E402
from o3dface.mesh import frame_rotation, vertex_normals  # noqa: E402
from o3dface.tracking.canonical import IBUG_TO_MEDIAPIPE  # noqa: E402

MATERIALS = {  # name: (base colour RGBA, texture or None, alpha mode)
    "skin": ((1.0, 1.0, 1.0, 1.0), "skin", None),
    "mouth": ((0.55, 0.18, 0.2, 1.0), None, None),
    "teeth": ((0.93, 0.9, 0.82, 1.0), None, None),
    "eye": ((1.0, 1.0, 1.0, 1.0), "eye", None),
    "eye_wet": ((1.0, 1.0, 1.0, 0.25), None, "BLEND"),
    "socket": ((0.35, 0.12, 0.12, 1.0), None, None),
    "lashes": ((0.05, 0.04, 0.04, 1.0), None, None),
}


def part_material(name):
    for key, mat in (("eyelash", "lashes"), ("eyeball", "eye"), ("socket", "socket"), ("teeth", "teeth"),
                     ("gums", "mouth"), ("lacrimal", "eye_wet"), ("blend", "eye_wet"), ("occlusion", "eye_wet")):
        if key in name:
            return mat
    return "skin"


def textures():
    """{'skin': PNG bytes, 'eye': PNG bytes}: a freckled skin with a faint UV grid, an iris."""
    import cv2

    rng = np.random.default_rng(8)
    s = 256
    skin = np.empty((s, s, 3), np.float64)
    skin[:] = (150, 170, 215)                               # BGR skin tone
    skin += rng.normal(0, 6, (s, s, 1))
    for _ in range(120):
        y, x = rng.integers(0, s, 2)
        cv2.circle(skin, (int(x), int(y)), int(rng.integers(1, 3)), (110, 130, 185), -1)
    skin[::32] *= 0.85
    skin[:, ::32] *= 0.85
    eye = np.full((128, 128, 3), 235.0)
    cv2.circle(eye, (64, 64), 30, (150, 110, 60), -1)
    cv2.circle(eye, (64, 64), 13, (20, 20, 20), -1)
    enc = {}
    for name, img in (("skin", skin), ("eye", eye)):
        ok, png = cv2.imencode(".png", np.clip(img, 0, 255).astype(np.uint8), [cv2.IMWRITE_PNG_COMPRESSION, 9])
        enc[name] = png.tobytes()
    return enc


def _uv(V, name):
    """(n, 2) UVs: spherical about the part's centre for eyes, cylindrical about +Y otherwise."""
    c = V.mean(axis=0)
    if "eye" in name:
        d = V - c
        r = np.linalg.norm(d, axis=1).max() or 1.0
        return np.stack([0.5 + d[:, 0] / (2 * r), 0.5 - d[:, 1] / (2 * r)], axis=1)
    u = np.arctan2(V[:, 0], V[:, 2]) / (2 * np.pi) + 0.5
    v = 1.0 - (V[:, 1] - V[:, 1].min()) / (np.ptp(V[:, 1]) or 1.0)
    return np.stack([u, v], axis=1)


def ict_parts(shared):
    """[(name, V metres (n, 3), F (m, 3), global ids (n,))] of ICT-FaceKit's neutral."""
    with np.load(Path(shared) / "ict-facekit" / "ict_facekit.npz") as d:
        V = d["neutral"].astype(np.float64) * 0.01           # cm -> m
        F = d["triangles"].astype(np.int64)
        names = [str(n) for n in d["part_names"]]
        tri = d["part_triangle_range"]
        landmarks = d["landmarks68"].astype(np.int64)
    out = []
    for name, (a, b) in zip(names, tri):
        if name == "narrow_face":
            continue
        ids = np.unique(F[a:b])
        remap = np.full(len(V), -1, np.int64)
        remap[ids] = np.arange(len(ids))
        out.append((name, V[ids], remap[F[a:b]], ids))
    return out, landmarks


def _skin_weights(V):
    """JOINTS_0 / WEIGHTS_0 for joints (0 root, 1 neck, 2 head): head above -0.10 m, neck below
    -0.15 m, blended between."""
    t = np.clip((V[:, 1] + 0.15) / 0.05, 0.0, 1.0)
    J = np.tile(np.array([2, 1, 0, 0], np.uint8), (len(V), 1))
    W = np.zeros((len(V), 4), np.float32)
    W[:, 0], W[:, 1] = t, 1.0 - t
    return J, W


def _quat_x(angle):
    return [float(np.sin(angle / 2)), 0.0, 0.0, float(np.cos(angle / 2))]


def write_character(shared, path):
    """The multi-part ICT character .glb (see the module docstring); returns the head part's
    vertex ids of the 14 landmark anchors (as {ibug: part vertex})."""
    parts, landmarks = ict_parts(shared)
    b = GlbBuilder()
    doc = b.doc
    png = textures()
    doc["images"], doc["textures"], doc["samplers"] = [], [], [{"magFilter": 9729, "minFilter": 9987,
                                                                "wrapS": 10497, "wrapT": 10497}]
    tex_index = {}
    for name in ("skin", "eye"):
        doc["images"].append({"name": name, "mimeType": "image/png", "bufferView": b.view(png[name])})
        doc["textures"].append({"sampler": 0, "source": len(doc["images"]) - 1})
        tex_index[name] = len(doc["textures"]) - 1
    doc["materials"] = []
    for name, (rgba, tex, alpha) in MATERIALS.items():
        pbr = {"baseColorFactor": list(rgba), "metallicFactor": 0.0, "roughnessFactor": 0.6}
        if tex:
            pbr["baseColorTexture"] = {"index": tex_index[tex]}
        m = {"name": name, "pbrMetallicRoughness": pbr}
        if alpha:
            m["alphaMode"] = alpha
        doc["materials"].append(m)
    mat_names = list(MATERIALS)
    # skeleton: root at the neck base, neck, head
    joints = [("root", [0.0, -0.17, 0.0]), ("neck", [0.0, 0.05, 0.0]), ("head", [0.0, 0.08, 0.0])]
    doc["nodes"], doc["meshes"] = [], []
    mesh_nodes = []
    for name, V, F, _ in parts:
        N = vertex_normals(V, F, zero=(0.0, 0.0, 1.0))
        J, W = _skin_weights(V)
        attrs = {"POSITION": b.accessor(V, FLOAT, "VEC3", ARRAY_BUFFER, minmax=True),
                 "NORMAL": b.accessor(N, FLOAT, "VEC3", ARRAY_BUFFER),
                 "TEXCOORD_0": b.accessor(_uv(V, name), FLOAT, "VEC2", ARRAY_BUFFER),
                 "JOINTS_0": b.accessor(J, UINT8, "VEC4", ARRAY_BUFFER),
                 "WEIGHTS_0": b.accessor(W, FLOAT, "VEC4", ARRAY_BUFFER)}
        idx = b.accessor(F.reshape(-1), UINT16, "SCALAR", ELEMENT_ARRAY_BUFFER)
        doc["meshes"].append({"name": name, "primitives": [{"attributes": attrs, "indices": idx, "mode": 4,
                                                            "material": mat_names.index(part_material(name))}]})
        doc["nodes"].append({"name": name, "mesh": len(doc["meshes"]) - 1, "skin": 0})
        mesh_nodes.append(len(doc["nodes"]) - 1)
    first_joint = len(doc["nodes"])
    for k, (name, t) in enumerate(joints):
        node = {"name": name, "translation": t}
        if k + 1 < len(joints):
            node["children"] = [first_joint + k + 1]
        doc["nodes"].append(node)
    glob = np.cumsum([t for _, t in joints], axis=0)
    ibm = np.stack([np.linalg.inv(_translation(g)) for g in glob])
    doc["skins"] = [{"name": "rig", "joints": list(range(first_joint, first_joint + len(joints))),
                     "skeleton": first_joint,
                     "inverseBindMatrices": b.accessor(ibm.transpose(0, 2, 1).reshape(-1, 16), FLOAT, "MAT4")}]
    keys = np.array([0.0, 0.5, 1.0], np.float32)
    rot = np.array([_quat_x(0.0), _quat_x(0.12), _quat_x(0.0)], np.float32)
    doc["animations"] = [{"name": "nod", "samplers": [{"input": b.accessor(keys, FLOAT, "SCALAR", minmax=True),
                                                       "output": b.accessor(rot, FLOAT, "VEC4"),
                                                       "interpolation": "LINEAR"}],
                          "channels": [{"sampler": 0, "target": {"node": first_joint + 2, "path": "rotation"}}]}]
    doc["scenes"] = [{"name": "ict_character", "nodes": mesh_nodes + [first_joint]}]
    doc["scene"] = 0
    doc["asset"]["copyright"] = "ICT-FaceKit (MIT), see NOTICE; made by scripts/make_test_assets.py"
    b.write(path)
    face_ids = parts[0][3]                                   # 'face' part: global id -> part id
    pos = {int(g): i for i, g in enumerate(face_ids)}
    return {k: pos[int(landmarks[k])] for k in IBUG_TO_MEDIAPIPE if int(landmarks[k]) in pos}


def _translation(t):
    M = np.eye(4)
    M[:3, 3] = t
    return M


def write_correspondences(path, V, F, anchors=None, same_topology=False):
    """38-point correspondences onto (V, F): the MediaPipe canonical's own ids (same topology),
    or iBUG anchors {ibug: vertex} with the rest suggested."""
    from o3dface import correspondence as corr
    from o3dface.tracking import canonical_mesh

    Vs, Fs = canonical_mesh()
    c = corr.new_correspondences(source=(Vs, Fs), target=(V, F))
    if same_topology:
        for i, sv in enumerate(c.source_vertices):
            c = c.with_target(i, int(sv))
    else:
        by_mp = {IBUG_TO_MEDIAPIPE[int(k)]: v for k, v in anchors.items()}
        for i, sv in enumerate(c.source_vertices):
            if int(sv) in by_mp:
                c = c.with_target(i, by_mp[int(sv)])
        c = corr.suggest(c, (Vs, Fs), (V, F))
    corr.save_correspondences(path, c, source=(Vs, Fs), target=(V, F))
    return c


def write_mediapipe(shared, out):
    """mediapipe_face.obj (+ .mtl, .png) from the canonical face, tab-indented, with quads."""
    src = (Path(shared) / "mediapipe" / "canonical_face_model.obj").read_text().splitlines()
    V = [ln for ln in src if ln.startswith("v ")]
    VT = [ln for ln in src if ln.startswith("vt ")]
    faces = [[int(t.split("/")[0]) for t in ln.split()[1:]] for ln in src if ln.startswith("f ")]
    lines = ["# MediaPipe canonical face model (Apache-2.0), cm; made by scripts/make_test_assets.py",
             "mtllib mediapipe_face.mtl", "o face"]
    lines += ["\t" + ln for ln in V] + ["  " + ln for ln in VT]
    lines.append("usemtl skin")
    used = [False] * len(faces)
    for i, f in enumerate(faces):                # join pairs of triangles sharing an edge into quads
        if used[i]:
            continue
        used[i] = True
        if i + 1 < len(faces) and not used[i + 1]:
            g = faces[i + 1]
            shared_edge = [v for v in f if v in g]
            if len(shared_edge) == 2:
                a = next(v for v in f if v not in g)
                d = next(v for v in g if v not in f)
                k = f.index(a)
                p, q = f[(k + 1) % 3], f[(k + 2) % 3]
                used[i + 1] = True
                lines.append("f\t" + " ".join(f"{v}/{v}" for v in (a, p, d, q)))
                continue
        lines.append("f " + " ".join(f"{v}/{v}" for v in f))
    (out / "mediapipe_face.obj").write_text("\n".join(lines) + "\n")
    (out / "mediapipe_face.mtl").write_text("newmtl skin\nKd 1 1 1\nmap_Kd mediapipe_face.png\n")
    (out / "mediapipe_face.png").write_bytes(textures()["skin"])


def strips_of(F):
    """Triangle strips (-1 between strips) covering F (m, 3): greedy, each step adds the
    neighbour across the strip's last edge with the winding a strip implies."""
    edge = {}
    for t, (a, b, c) in enumerate(F):
        for e in ((a, b), (b, c), (c, a)):
            edge[e] = t
    done = np.zeros(len(F), bool)
    out = []
    for t in range(len(F)):
        if done[t]:
            continue
        done[t] = True
        s = [int(v) for v in F[t]]
        while True:
            # the next triangle (x, y, new) in strip order has winding (y, x, new) for odd steps
            x, y = s[-2], s[-1]
            k = len(s) - 2                              # index of the next triangle
            e = (x, y) if k % 2 else (y, x)
            nb = edge.get(e)
            if nb is None or done[nb]:
                break
            new = [v for v in F[nb] if v not in (x, y)][0]
            done[nb] = True
            s.append(int(new))
        out += s + [-1]
    return np.array(out[:-1], np.int64)


def write_strips_ply(path):
    from o3dface.sample import load_target

    t = load_target("target-b")
    V = t.V.astype(np.float32)
    strips = strips_of(t.F)
    C = np.clip((0.5 + 0.5 * vertex_normals(t.V, t.F)) * 255, 0, 255).astype(np.uint8)
    head = ("ply\nformat binary_little_endian 1.0\ncomment sample target-b (ICT-FaceKit, MIT), mm, as tristrips\n"
            f"element vertex {len(V)}\nproperty float x\nproperty float y\nproperty float z\n"
            "property uchar red\nproperty uchar green\nproperty uchar blue\n"
            "element tristrips 1\nproperty list int int vertex_indices\nend_header\n").encode()
    vert = np.zeros(len(V), [("p", "<f4", 3), ("c", "u1", 3)])
    vert["p"], vert["c"] = V, C
    Path(path).write_bytes(head + vert.tobytes() + np.array([len(strips)], "<i4").tobytes()
                           + strips.astype("<i4").tobytes())
    return t


def variant(glb, out, unit="cm", up="+Y", forward="+Z"):
    """The character `glb` as a multi-part OBJ (o per part, usemtl, mtllib, vt, vn) in `unit`
    ('m' | 'cm' | 'mm') with `up` / `forward` axes; its texture copied beside it. Returns the
    path; the head part keeps its vertex order."""
    from o3dface.mesh import load_scene

    s = load_scene(glb)
    scale = {"m": 1.0, "cm": 100.0, "mm": 1000.0}[unit]
    R = frame_rotation(up, forward).T                 # glTF frame -> the variant's frame
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    stem = out.stem
    doc = s.extra["document"]
    png = _image_bytes(s, doc, "skin")
    (out.parent / f"{stem}.png").write_bytes(png)
    (out.parent / f"{stem}.mtl").write_text(f"newmtl skin\nKd 1 1 1\nmap_Kd {stem}.png\n" + "".join(
        f"newmtl {m}\nKd {' '.join(f'{c:g}' for c in MATERIALS[m][0][:3])}\n" for m in MATERIALS if m != "skin"))
    lines = [f"# o3dface test character in {unit}, {up} up, facing {forward}", f"mtllib {stem}.mtl"]
    base = 0
    for p in s.parts:
        V = p.V @ R.T * scale
        N = p.normals @ R.T if p.normals is not None else vertex_normals(V, p.F)
        lines.append(f"o {p.name}")
        uv = np.stack([p.uv[:, 0], 1.0 - p.uv[:, 1]], axis=1)       # glTF's v runs down, OBJ's up
        for fmt, A in (("v %.6f %.6f %.6f", V), ("vt %.6f %.6f", uv), ("vn %.5f %.5f %.5f", N)):
            lines.append(((fmt + "\n") * len(A) % tuple(A.reshape(-1).tolist())).rstrip("\n"))
        lines.append(f"usemtl {p.material}")
        Fi = np.repeat(p.F + base + 1, 3, axis=1)
        lines.append((("f %d/%d/%d %d/%d/%d %d/%d/%d\n") * len(Fi) % tuple(Fi.reshape(-1).tolist())).rstrip("\n"))
        base += len(V)
    out.write_text("\n".join(lines) + "\n")
    return out


def _image_bytes(scene, doc, name):
    img = next(i for i in doc["images"] if i.get("name") == name)
    bv = doc["bufferViews"][img["bufferView"]]
    data = scene.extra["buffers"][bv["buffer"]]
    return data[bv.get("byteOffset", 0):bv.get("byteOffset", 0) + bv["byteLength"]]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--out", default=str(ROOT / "tests" / "assets"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from o3dface.mesh import load_scene

    anchors = write_character(args.shared, out / "ict_character.glb")
    head = load_scene(out / "ict_character.glb").head
    write_correspondences(out / "ict_character.correspondences.json", head.V, head.F, anchors)
    write_mediapipe(args.shared, out)
    mp = load_scene(out / "mediapipe_face.obj").head
    write_correspondences(out / "mediapipe_face.correspondences.json", mp.V, mp.F, same_topology=True)
    write_strips_ply(out / "target_b_strips.ply")
    from o3dface.sample import correspondences_path

    shutil.copyfile(correspondences_path("target-b"), out / "target_b_strips.correspondences.json")
    for p in sorted(out.iterdir()):
        print(f"{p}: {p.stat().st_size / 1e3:.0f} kB")


if __name__ == "__main__":
    main()
