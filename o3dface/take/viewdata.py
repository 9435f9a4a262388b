"""What `o3dface view` needs beside the targets' .glb files: the tracked performer as an
animated .glb and where the 38 controls sit on every character.

    write_view_data(out, neutral, heads, times, targets)
    -> OUT/source/source.glb   the tracked source mesh (468 vertices, MediaPipe's topology),
                               one morph target per frame (or 114 principal components past
                               114 frames), in metres, head space (+Y up, faces +Z);
                               _source/ if a target is called 'source'
    -> OUT/view.json           {"format": "o3dface.view", "version": 1, "source": {...},
                               "targets": {name: {"glb", "controls"}}, "control_names": [38]}

`controls` are the 38 control points' rest positions in the .glb's own scene coordinates
((38, 3) metres for a built scene, the glTF's units for a glTF target): the viewer finds the
vertex at each and follows it as the morphs play, so nothing here depends on how the .glb
writer orders its vertices.
"""

from __future__ import annotations

import numpy as np

__all__ = ["write_view_data", "glb_coordinates"]


def glb_coordinates(scene, P):
    """(k, 3) float64: points P (k, 3) of the scene's file frame in its .glb's scene frame
    (a glTF target keeps its document, so its file frame; anything else is written in metres,
    +Y up, +Z forward by o3dface.export.gltf.scene)."""
    P = np.asarray(P, np.float64)
    return P if scene.format == "gltf" else P @ scene.to_y_up_metres()[:3, :3].T


def write_view_data(out, neutral, heads, times, targets, basis="auto"):
    """Write source/source.glb and view.json into the take folder `out`; returns view.json's dict.

    neutral : (468, 3) float64 mm, the source neutral.  heads : (T, 468, 3) float64 mm, the
    tracked frames that were retargeted.  times : (T,) s.  targets : LoadedTarget list (their
    .glb files are OUT/<name>/<name>.glb).
    """
    from .. import atomic
    from ..controls import names, source_vertices
    from ..export.gltf.basis import choose_basis
    from ..export.gltf import write_glb
    from ..tracking import canonical_mesh

    _, F = canonical_mesh()
    chosen = choose_basis(basis, len(times), 114)
    folder = "source"
    while folder in {t.name for t in targets}:          # a target called 'source' keeps its folder
        folder = "_" + folder
    write_glb(out / folder / "source.glb", np.asarray(neutral, np.float64), F, np.asarray(heads, np.float64),
              times, name="source", basis=chosen, n_basis=114 if chosen == "pca" else None, unit=0.001)
    ids = source_vertices()
    doc = {"format": "o3dface.view", "version": 1, "control_names": names(),
           "source": {"glb": f"{folder}/source.glb", "controls": _round(np.asarray(neutral)[ids] * 0.001)},
           "targets": {}}
    for t in targets:
        P = t.scene.head.V[np.asarray(t.correspondences.target_vertices)]
        doc["targets"][t.name] = {"glb": f"{t.name}/{t.name}.glb", "controls": _round(glb_coordinates(t.scene, P))}
    atomic.write_json(out / "view.json", doc)
    return doc


def _round(P):
    return [[round(float(x), 7) for x in p] for p in P]
