"""How a target's parts look in the app: each part's materials and base-colour textures.

    pieces, notes = scene_pieces(scene)       # [Piece]: one per (part, material), face part first
    All = np.concatenate([face_V, others_P])  # the drawn vertices: the face part, then the other
    P = All[piece.index]                      # parts in file order (TargetState.other_parts)

A piece is the triangles of one part that share one material, with its own vertex list (an
index into the drawn vertices, split where an OBJ's texture seams need two UVs on one vertex),
its UVs and its `Look`: the material's base colour (glTF `baseColorFactor`, OBJ `Kd`) and
its base-colour texture (glTF `baseColorTexture`, OBJ `map_Kd`; the diffuse ones of
KHR_materials_pbrSpecularGlossiness) as an RGB picture (KHR_texture_transform is not
applied). A material that is nearly transparent (glTF alphaMode BLEND with a base alpha
under HIDE_ALPHA: an eye's wet film, a cornea, an occlusion shell) is `hidden`: drawn opaque
it would hide the eye behind it, and neither view draws transparency, so it is not drawn.

Textures are read from the file (a glTF buffer view or data URI) or from beside it through
o3dface.resolve, the rule every reader follows: a name that leaves the asset's folder, that is
not a regular file or over its size cap is not read (one warning line says why; the part is
drawn in its base colour); pictures larger than
MAX_SIDE pixels are scaled down (software rendering here). Pure numpy + OpenCV, no window.

Thread role: any thread (built once per target and head part on the main thread).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Look", "Piece", "scene_pieces", "read_texture", "HIDE_ALPHA", "MAX_SIDE", "MAX_TEXTURE_BYTES",
           "SRGB_ENCODE"]

HIDE_ALPHA = 0.5
MAX_SIDE = 2048
MAX_TEXTURE_BYTES = 64 << 20


@dataclass(frozen=True)
class Look:
    """name : the material's name.  color : (3,) float64 linear RGB in [0, 1] (multiplies the
    texture).  image : (h, w, 3) uint8 RGB base-colour texture or None.  hidden : not drawn."""

    name: str
    color: tuple
    image: np.ndarray | None = None
    hidden: bool = False


@dataclass(frozen=True)
class Piece:
    """part : the part's name.  look : Look.  index : (k,) int64 into the drawn vertices.
    F : (m, 3) int64 into index.  uv : (k, 2) float32 texture coordinates (glTF's: v runs down
    from the picture's top) or None."""

    part: str
    look: Look
    index: np.ndarray
    F: np.ndarray
    uv: np.ndarray | None = None


def read_texture(data, where="texture"):
    """(h, w, 3) uint8 RGB of encoded picture bytes (PNG, JPEG, ...), at most MAX_SIDE a side;
    ValueError naming `where` if it cannot be decoded."""
    import cv2

    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED) if data else None
    if img is None or img.size == 0:
        raise ValueError(f"{where}: not a picture OpenCV can decode")
    if img.dtype == np.uint16:
        img = (img // 257).astype(np.uint8)
    img = np.asarray(img, np.uint8)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    else:
        img = cv2.cvtColor(img[:, :, :3], cv2.COLOR_BGR2RGB)
    h, w = img.shape[:2]
    if max(h, w) > MAX_SIDE:
        k = MAX_SIDE / max(h, w)
        img = cv2.resize(img, (max(int(w * k), 1), max(int(h * k), 1)), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(img)


def _gltf_image(scene, index, where):
    doc = scene.extra["document"]
    images = doc.get("images") or []
    if not isinstance(index, int) or not 0 <= index < len(images):
        raise ValueError(f"{where}: names image {index!r}, which does not exist")
    img = images[index]
    if "bufferView" in img:
        views = doc.get("bufferViews") or []
        v = views[img["bufferView"]] if isinstance(img["bufferView"], int) and img["bufferView"] < len(views) else None
        bufs = scene.extra.get("buffers") or []
        if v is None or not isinstance(v.get("buffer"), int) or v["buffer"] >= len(bufs):
            raise ValueError(f"{where}: image {index} points at a buffer view that does not exist")
        o, n = int(v.get("byteOffset", 0)), int(v["byteLength"])
        data = bufs[v["buffer"]][o:o + n]
        if len(data) != n or n > MAX_TEXTURE_BYTES:
            raise ValueError(f"{where}: image {index} lies outside its buffer")
        return bytes(data)
    uri = img.get("uri")
    from o3dface.export.gltf.scene import _image_data

    data = _image_data(uri, scene.extra.get("base", Path(scene.path).parent)) if isinstance(uri, str) else None
    if data is None:                    # refused or unreadable: o3dface.resolve said why, once
        raise ValueError(f"{where}: image {index} ({str(uri)[:80]!r}) was not read")
    return data


def _gltf_looks(scene, notes):
    """{material index: Look} of a glTF scene (texture pictures shared between materials)."""
    doc = scene.extra["document"]
    textures = doc.get("textures") or []
    pictures, out = {}, {}
    for i, m in enumerate(doc.get("materials") or []):
        name = m.get("name") or f"material_{i}"
        pbr = m.get("pbrMetallicRoughness") or {}
        factor, texture = pbr.get("baseColorFactor"), pbr.get("baseColorTexture")
        sg = (m.get("extensions") or {}).get("KHR_materials_pbrSpecularGlossiness")
        if isinstance(sg, dict) and not pbr:         # older exports: the diffuse colour and texture
            factor, texture = sg.get("diffuseFactor"), sg.get("diffuseTexture")
        rgba = [float(x) for x in (factor or [1.0, 1.0, 1.0, 1.0])][:4] + [1.0] * 4
        image = None
        ti = (texture or {}).get("index")
        if isinstance(ti, int) and 0 <= ti < len(textures):
            src = textures[ti].get("source")
            if src is None:
                notes.append(f"material {name!r}: its texture has no plain source (an extension such as "
                             f"KHR_texture_basisu): drawn in its base colour")
            elif src not in pictures:
                try:
                    pictures[src] = read_texture(_gltf_image(scene, src, f"{Path(scene.path).name} material {name!r}"),
                                                 f"image {src}")
                except (ValueError, OSError) as exc:
                    notes.append(f"{exc}: drawn in its base colour")
                    pictures[src] = None
            image = pictures.get(src)
        hidden = m.get("alphaMode") == "BLEND" and rgba[3] < HIDE_ALPHA
        out[i] = Look(name, tuple(float(np.clip(c, 0, 1)) for c in rgba[:3]), image, hidden)
    return out


def _obj_looks(scene, notes):
    """{material name: Look} from an OBJ's mtllib files."""
    from o3dface.export.gltf.scene import _materials, _texture_bytes

    out = {}
    for name, (kd, path) in _materials(scene).items():
        image = None
        if path is not None:           # the loader checked it (o3dface.resolve); read it through the same rule
            data = _texture_bytes(scene, path)
            try:
                if data is None:
                    raise ValueError(f"material {name!r}: its texture {path.name!r} was not read")
                image = read_texture(data, f"map_Kd of {name!r}")
            except (ValueError, OSError) as exc:
                notes.append(f"{exc}: drawn in its base colour")
        out[name] = Look(name, tuple(float(c) for c in kd), image)
    return out


def _groups(part):
    """[(material key, triangle ids (m,))] of a part: glTF material index / OBJ material name."""
    fm = part.source.get("face_material")
    if fm is None or len(fm) != len(part.F):
        return [(part.material, np.arange(len(part.F)))]
    names = part.source.get("materials")
    keys = np.asarray(fm, np.int64)
    out = []
    for k in dict.fromkeys(keys.tolist()):
        key = names[k] if names is not None else (k if k >= 0 else None)
        out.append((key, np.flatnonzero(keys == k)))
    return out


def _piece(part, tri, base, look):
    """One Piece of part `part` over its triangles `tri`, its vertices offset by `base`."""
    F = np.asarray(part.F, np.int64)[tri]
    if part.corner_uv is not None and look.image is not None:        # OBJ seams: one vertex per (v, vt)
        UV, Ft = part.corner_uv
        pairs = np.stack([F.reshape(-1), np.asarray(Ft, np.int64)[tri].reshape(-1)], axis=1)
        uniq, inv = np.unique(pairs, axis=0, return_inverse=True)
        uv = np.asarray(UV, np.float64)[uniq[:, 1]]
        uv = np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1)            # OBJ's v runs up, glTF's down
        return Piece(part.name, look, uniq[:, 0] + base, inv.reshape(-1, 3).astype(np.int64), uv.astype(np.float32))
    ids, inv = np.unique(F.reshape(-1), return_inverse=True)
    uv = None
    if part.uv is not None and look.image is not None:
        uv = np.asarray(part.uv, np.float32)[ids]
    return Piece(part.name, look, ids + base, inv.reshape(-1, 3).astype(np.int64), uv)


def scene_pieces(scene, face_color=(0.82, 0.72, 0.64), other_color=(0.75, 0.7, 0.66)):
    """([Piece], [note]) of a target scene: every part's triangles split by material, the head
    part first, then the others in file order; [] where no part has a material (the views then
    draw the head and the other parts in their own colours). A triangle without a material is
    drawn in face_color (the head) or other_color. notes : lines for the user (a texture not read)."""
    notes = []
    if scene is None or not any(p.material for p in scene.parts):
        return [], notes
    if scene.format == "gltf":
        looks = _gltf_looks(scene, notes)
    elif scene.format == "obj":
        looks = _obj_looks(scene, notes)
    else:
        looks = {}
    order = [scene.head_index] + [i for i in range(len(scene.parts)) if i != scene.head_index]
    pieces, base = [], 0
    for i in order:
        p = scene.parts[i]
        plain = Look("none", tuple(face_color if i == scene.head_index else other_color))
        for key, tri in _groups(p):
            pieces.append(_piece(p, tri, base, looks.get(key, plain)))
        base += len(p.V)
    return pieces, notes


def _srgb_encode_lut():
    """(256,) uint8: a texel value sRGB-encoded once more. Measured in this window (OpenGL):
    Filament decodes an albedo texture from sRGB and shows texel x vertex colour without
    encoding it back (plain vertex colours show as given), so a texture handed over as it is
    came out darker and more saturated; encoded once more it shows as texel x light, like the
    plain colours and the CPU view."""
    x = np.arange(256) / 255.0
    y = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    return np.clip(np.round(y * 255), 0, 255).astype(np.uint8)


SRGB_ENCODE = _srgb_encode_lut()   # the texture as the scene view hands it to Filament
