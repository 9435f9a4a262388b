"""The one glTF 2.0 writer: every .glb o3dface writes goes through here.

    write_scene_glb(path, scene, {part: frames}, times, basis="auto")   # a whole target, animated
    write_glb(path, V, F, frames, times)                                 # one mesh (a one-part scene)

    container.py  GlbBuilder: the GLB container (header, JSON, one BIN buffer), written atomically
    scene.py      a scene as it came (a glTF source keeps its document; others become a clean
                  scene in metres, +Y up, +Z forward), morph targets with names, the animation
    basis.py      morph-target bases: one target per frame, or PCA from streamed frames
    single.py     one mesh as a one-part scene

Morph target names are in each mesh's `extras.targetNames` (Blender's and three.js's importers
read them); materials, textures and UVs are kept (glTF sources) or built (OBJ mtllib, PLY colours).
"""

from .basis import AUTO_FRAMES_MAX, BASES, choose_basis, pca_basis
from .container import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, FLOAT, UINT8, UINT16, UINT32, GlbBuilder
from .scene import write_scene_glb
from .single import glb_bytes, vertex_normals, write_glb

__all__ = ["write_scene_glb", "write_glb", "glb_bytes", "vertex_normals", "GlbBuilder", "BASES", "AUTO_FRAMES_MAX",
           "choose_basis", "pca_basis", "FLOAT", "UINT8", "UINT16", "UINT32", "ARRAY_BUFFER", "ELEMENT_ARRAY_BUFFER"]
