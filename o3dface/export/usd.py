"""The animated target as USD (.usdc): what Blender, Houdini, Maya and Omniverse read for
vertex caches. Optional: needs usd-core (`pip install "o3dface[usd]"`), imported at first use.

    write_usd("take.usdc", scene, {scene.head_index: frames}, times, fps=30)

One UsdGeom.Mesh per part under /<root>, in metres, +Y up (metersPerUnit 1, upAxis Y; the
scene's unit / up / forward applied), with `primvars:st` (face-varying UVs), a
UsdPreviewSurface material per material (its base-colour texture written beside the file and
bound through UsdUVTexture), and time-sampled `points` + `extent` for the moving parts at the
recording's rate (time code = seconds from the first frame * fps).

The moving parts' points are value clips (<name>.clips/<part>_NNNNN.usdc, one layer per chunk
of frames, written and dropped at once; UsdClipsAPI on the mesh, with a clip manifest), so
memory stays bounded by a chunk whatever the take's length; USD composes them back into one
time-sampled attribute.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..mesh import frame_rotation

__all__ = ["write_usd"]


def _usd():
    try:
        from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt
    except ImportError as exc:
        raise ImportError(f"USD export needs usd-core: pip install \"o3dface[usd]\" ({exc})") from exc
    return Gf, Sdf, Usd, UsdGeom, UsdShade, Vt


def _ident(name, used):
    s = re.sub(r"[^A-Za-z0-9_]", "_", str(name)) or "part"
    if s[0].isdigit():
        s = "_" + s
    base, k = s, 1
    while s in used:
        s, k = f"{base}_{k}", k + 1
    used.add(s)
    return s


def _textures(scene, folder):
    """{material name: (rgb, texture file name or None)}, texture files written into `folder`
    (names made safe: o3dface.atomic.safe_name; bytes through o3dface.resolve)."""
    from .. import atomic

    out, used = {}, set()
    if scene.format == "gltf":
        doc, bufs = scene.extra["document"], scene.extra["buffers"]
        images = doc.get("images") or []
        textures = doc.get("textures") or []
        for i, m in enumerate(doc.get("materials") or []):
            m = m if isinstance(m, dict) else {}
            pbr = m.get("pbrMetallicRoughness") or {}
            rgb = [float(x) for x in (pbr.get("baseColorFactor") or [1, 1, 1, 1])[:3]]
            tex = None
            ti = (pbr.get("baseColorTexture") or {}).get("index")
            if _is_index(ti, textures) and isinstance(textures[ti], dict):
                src = textures[ti].get("source")
                img = images[src] if _is_index(src, images) and isinstance(images[src], dict) else None
                data = _image_bytes(img, doc, bufs, scene.extra["base"]) if img else None
                if data:
                    ext = ".jpg" if img.get("mimeType") == "image/jpeg" else ".png"
                    tex = f"texture_{src}{ext}"
                    atomic.write_bytes(folder / tex, data)
            out[m.get("name") or f"material_{i}"] = (rgb, tex)
    elif scene.format == "obj":
        from .gltf.scene import _materials, _texture_bytes

        for name, (kd, path) in _materials(scene).items():
            tex = None
            data = _texture_bytes(scene, path) if path is not None else None
            if data is not None:
                tex = _unique(atomic.safe_name(path.name, "texture"), used)
                atomic.write_bytes(folder / tex, data)
            out[name] = ([float(x) for x in kd], tex)
    return out


def _unique(name, used):
    stem, dot, ext = name.rpartition(".") if "." in name else (name, "", "")
    k, s = 1, name
    while s in used:
        s, k = f"{stem}_{k}{dot}{ext}", k + 1
    used.add(s)
    return s


def _is_index(i, seq):
    return isinstance(i, int) and not isinstance(i, bool) and 0 <= i < len(seq)


def _image_bytes(img, doc, bufs, base):
    """An image's bytes (from its buffer view, checked, or its uri through o3dface.resolve), or None."""
    if "bufferView" in img:
        views = doc.get("bufferViews") or []
        v = views[img["bufferView"]] if _is_index(img["bufferView"], views) else None
        if not isinstance(v, dict) or not _is_index(v.get("buffer"), bufs):
            return None
        o, n = v.get("byteOffset", 0), v.get("byteLength")
        if not (isinstance(o, int) and isinstance(n, int) and 0 <= o and 0 <= n and o + n <= len(bufs[v["buffer"]])):
            return None
        return bufs[v["buffer"]][o:o + n]
    from .gltf.scene import _image_data

    uri = img.get("uri")
    return _image_data(uri, base) if isinstance(uri, str) else None


def write_usd(path, scene, frames, times, fps=30.0, root="Target"):
    """Write the scene with its moving parts animated (see the module docstring); returns the path."""
    Gf, Sdf, Usd, UsdGeom, UsdShade, Vt = _usd()
    from .. import atomic

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    times = np.asarray(times, np.float64)
    codes = (times - times[0]) * float(fps)
    L = frame_rotation(scene.up, scene.forward) * (scene.unit / 1000.0)
    with atomic.atomic_path(path) as tmp:
        stage = Usd.Stage.CreateNew(str(tmp))
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        stage.SetStartTimeCode(float(codes[0]))
        stage.SetEndTimeCode(float(codes[-1]))
        stage.SetTimeCodesPerSecond(float(fps))
        stage.SetFramesPerSecond(float(fps))
        top = UsdGeom.Xform.Define(stage, f"/{root}")
        stage.SetDefaultPrim(top.GetPrim())
        mats = _textures(scene, path.parent)
        shaders, used = {}, set()

        def material(name):
            if name in shaders:
                return shaders[name]
            rgb, tex = mats.get(name, ([0.8, 0.62, 0.52], None))
            mp = f"/{root}/Materials/{_ident(name or 'default', used)}"
            mat = UsdShade.Material.Define(stage, mp)
            sh = UsdShade.Shader.Define(stage, mp + "/Surface")
            sh.CreateIdAttr("UsdPreviewSurface")
            sh.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.6)
            if tex:
                st = UsdShade.Shader.Define(stage, mp + "/st")
                st.CreateIdAttr("UsdPrimvarReader_float2")
                st.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("st")
                tx = UsdShade.Shader.Define(stage, mp + "/Texture")
                tx.CreateIdAttr("UsdUVTexture")
                tx.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(tex)
                tx.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st.ConnectableAPI(), "result")
                tx.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
                sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(tx.ConnectableAPI(), "rgb")
            else:
                sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*rgb))
            mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
            shaders[name] = mat
            return mat

        meshes = {}
        for i, p in enumerate(scene.parts):
            m = UsdGeom.Mesh.Define(stage, f"/{root}/{_ident(p.name, used)}")
            m.CreateSubdivisionSchemeAttr("none")
            m.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(p.F), 3, np.int32)))
            m.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(p.F.reshape(-1).astype(np.int32)))
            P = (p.V @ L.T).astype(np.float32)
            if i in frames:          # a default here would hide the value clips (USD resolves it first)
                m.CreatePointsAttr()
                m.CreateExtentAttr()
            else:
                m.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(P))
                m.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, P.min(0))), Gf.Vec3f(*map(float, P.max(0)))]))
            st = None
            if p.corner_uv is not None:
                UV, Fuv = p.corner_uv
                st = UV[Fuv.reshape(-1)]
            elif p.uv is not None:
                st = p.uv[p.F.reshape(-1)]
                if scene.format == "gltf":
                    st = np.stack([st[:, 0], 1.0 - st[:, 1]], axis=1)    # glTF's v runs down
            if st is not None:
                pv = UsdGeom.PrimvarsAPI(m).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                          UsdGeom.Tokens.faceVarying)
                pv.Set(Vt.Vec2fArray.FromNumpy(st.astype(np.float32)))
            mname = p.material if scene.format != "npz" else None
            UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).Bind(material(mname))
            meshes[i] = m
        clip_dir = path.parent / f"{path.stem}.clips"
        for i, part_frames in frames.items():
            _write_clips(meshes[i], part_frames, codes, L, clip_dir, path.parent)
        stage.GetRootLayer().Save()
    return path


def _write_clips(mesh, part_frames, codes, L, clip_dir, base):
    """The part's frames as value clips: one small layer per chunk of frames (points + extent
    time samples), saved and dropped at once, then referenced from the mesh by UsdClipsAPI
    (so a long take never sits in memory; USD composes the clips back into one animation)."""
    Gf, Sdf, Usd, UsdGeom, UsdShade, Vt = _usd()
    from .. import atomic

    clip_dir.mkdir(parents=True, exist_ok=True)
    prim_path = mesh.GetPath()
    assets, active, j = [], [], 0
    for k, c in enumerate(part_frames()):
        name = f"{prim_path.name}_{k:05d}.usdc"
        with atomic.atomic_path(clip_dir / name) as tmp:
            layer = Sdf.Layer.CreateNew(str(tmp))
            clip = Usd.Stage.Open(layer)
            m = UsdGeom.Mesh.Define(clip, prim_path)
            pts, ext = m.CreatePointsAttr(), m.CreateExtentAttr()
            active.append((float(codes[j]), float(k)))
            for V in np.asarray(c, np.float64):
                P = (V @ L.T).astype(np.float32)
                tc = Usd.TimeCode(float(codes[j]))
                pts.Set(Vt.Vec3fArray.FromNumpy(P), tc)
                ext.Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, P.min(0))), Gf.Vec3f(*map(float, P.max(0)))]), tc)
                j += 1
            layer.Save()
            del clip, layer
        assets.append(Sdf.AssetPath(str((clip_dir / name).relative_to(base))))
    clips = Usd.ClipsAPI(mesh.GetPrim())
    clips.SetClipAssetPaths(assets)
    clips.SetClipPrimPath(str(prim_path))
    clips.SetClipActive(active)
    clips.SetClipTimes([(float(t), float(t)) for t in codes[:j]])
    manifest = clips.GenerateClipManifest()
    mpath = clip_dir / f"{prim_path.name}_manifest.usda"
    with atomic.atomic_path(mpath) as tmp:
        manifest.Export(str(tmp))
    clips.SetClipManifestAssetPath(Sdf.AssetPath(str(mpath.relative_to(base))))
