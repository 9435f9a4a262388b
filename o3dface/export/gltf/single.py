"""One mesh animated, through the one scene writer (`o3dface.export.gltf.scene`): the mesh
becomes a one-part scene (+Y up, +Z forward, in metres) whose part plays `frames`.

    write_glb("take.glb", V, F, frames, times)           # morph targets + an animation
    data = glb_bytes(V, F, frames, times)                # the same file's bytes

Bases (`basis=`): 'frames' (default: one morph target per frame, weights one-hot; exact),
'pca' (the leading principal components, `o3dface.export.gltf.basis`), 'auto' (frames up to
114 frames, else pca). Morph target names are in `mesh.extras.targetNames`.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from ...mesh import Part, Scene
from ...mesh import vertex_normals as _vertex_normals

__all__ = ["write_glb", "glb_bytes", "vertex_normals"]


def vertex_normals(V, F):
    """(n, 3) float64 unit area-weighted vertex normals (zero-area vertices get +z)."""
    return _vertex_normals(V, F, zero=(0.0, 0.0, 1.0))


def _one_part(V, F, frames, times, name, unit):
    from ..meshes import _check

    V, F = _check(V, F)
    frames = np.asarray(frames, np.float64)
    times = np.asarray(times, np.float64)
    if frames.ndim != 3 or frames.shape[1:] != V.shape:
        raise ValueError(f"frames must have shape (T, {len(V)}, 3), got {frames.shape}")
    if len(frames) < 1:
        raise ValueError("a glTF animation needs at least one frame")
    if times.shape != (len(frames),):
        raise ValueError(f"times must have shape ({len(frames)},), got {times.shape}")
    if not (np.isfinite(V).all() and np.isfinite(frames).all() and np.isfinite(times).all()):
        raise ValueError("vertices, frames and times must be finite (no NaN or infinite values)")
    if len(times) > 1 and not np.all(np.diff(times) > 0):
        raise ValueError("frame times must increase strictly")
    if unit is None:
        from ...mesh import guess_unit

        mm = float(guess_unit(V))
    else:
        mm = float(unit) * 1000.0
    scene = Scene(str(name), "npz", [Part(str(name), V, F, ids=np.arange(len(V)))], unit=mm,
                  how={"unit": "given" if unit is not None else "guessed"})
    return scene, frames, times


def write_glb(path, V, F, frames, times, name="face", basis="frames", n_basis=None, normals=True, unit=None):
    """Write an animated .glb atomically; returns the path.

    V : (n, 3) float64 rest vertices.   F : (m, 3) int triangles.
    frames : (T, n, 3) float64 vertices per frame.   times : (T,) float64 s, increasing.
    basis : 'frames' | 'pca' | 'auto' (n_basis components, default 114).
    unit : metres per input unit (None: guessed from the face's size: mm, cm or m).
    """
    from .scene import write_scene_glb

    scene, frames, times = _one_part(V, F, frames, times, name, unit)
    write_scene_glb(path, scene, {0: lambda: iter([frames])}, times, basis=basis, n_basis=int(n_basis or 114),
                    name=str(name), normals=normals)
    return Path(path)


def glb_bytes(V, F, frames, times, name="face", basis="frames", n_basis=None, normals=True, unit=None):
    """The bytes of the .glb `write_glb` writes for the same arguments."""
    with tempfile.TemporaryDirectory() as d:
        return write_glb(Path(d) / "x.glb", V, F, frames, times, name, basis, n_basis, normals, unit).read_bytes()
