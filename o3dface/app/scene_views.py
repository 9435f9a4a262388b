"""One view of a face on Open3D's renderer: a SceneWidget whose mesh is updated in place.

The mesh is added once as a tensor TriangleMesh (unlit material, vertex colours) and every
frame gets new positions and colours through

    scene.scene.update_geometry(name, t.geometry.PointCloud(positions, colors),
                                UPDATE_POINTS_FLAG | UPDATE_COLORS_FLAG)

(measured here: re-adding a legacy mesh stalls the window; `UPDATE_NORMALS_FLAG` raises
IndexError in 0.20, so shading is done on the CPU: `shade(V, F, cam, color)` gives Gouraud
vertex colours with the same lights as the CPU ray caster). The arrays handed to Filament stay
alive in a ring of the last RING updates per geometry (freed too early, frames show stray
triangles and, seen with 18 pieces and one shared ring of 64, half a head in garbage colours). The
view's post-processing, antialiasing, shadows and ambient occlusion are off: on software
Vulkan they cost most of the frame. Markers are 3D geometry: one mesh of small spheres (a
radius from the head's size, the selected one twice as big and yellow), updated in place like
the face, added spread over the head's box (Filament culls a geometry by the box it had when
added: spheres added at the origin were never drawn on a head far from it, such as a metres
avatar's at 1.6 m); the selected point's name is a 3D label.

A target whose file has materials (`set_looks`, apps.looks) is drawn as one geometry per part
and material, its base-colour texture as `albedo_img` (o3dface.app.looks.SRGB_ENCODE), which
defaultUnlit multiplies by the vertex colours (the CPU shading in white times the base colour).

The camera is the same `OrbitCamera` as the CPU path, copied into Filament's camera, so a
click is cast as a ray exactly as before (`RaycastingScene` on the shown vertices).

Thread role: everything here runs on the main thread except `shade` (a pure function that
the deformation worker calls).
"""

from __future__ import annotations

from collections import deque

import numpy as np


from .framing import face_axes, marker_radius
from .looks import SRGB_ENCODE
from .views import BACKGROUND, SELECTED, OrbitCamera, OrbitMouse, Snapshot, _edges, others_color

__all__ = ["shade", "SceneFaceView", "RING", "sphere"]

RING = 64                 # updates kept alive per updated geometry until Filament has read them
CLOUD_POINTS = 4096       # the point-cloud overlay keeps one size (update in place)
LABEL_BASELINE_PX = 5     # the window draws a 3D label's text about this far below its point


def shade(V, F, cam, color, N=None):
    """(n, 3) float32 Gouraud vertex colours in [0, 1] of mesh V (n, 3), F (m, 3) seen by cam.

    Two-sided (normals turned to the camera), a key light from the upper left front and a
    soft fill, both fixed to the camera (as `views.render`). color : RGB in [0, 1].
    In float32, with area-weighted normals summed by a sparse vertex-triangle matrix kept per F
    (186k vertices: 32 ms of CPU time against 62 ms with float64 bincounts).
    """
    V = np.asarray(V, np.float32)
    if N is None:
        a = V[F[:, 0]]
        N = _incidence(F, len(V)) @ np.cross(V[F[:, 1]] - a, V[F[:, 2]] - a)
    N = np.asarray(N, np.float32)
    N = N / np.maximum(np.sqrt(np.einsum("ij,ij->i", N, N)), 1e-12)[:, None]
    side = np.where(np.einsum("ij,ij->i", N, cam.eye().astype(np.float32) - V) < 0, -1.0, 1.0).astype(np.float32)
    Rc = cam.extrinsic()[:3, :3]
    lights = (Rc.T @ np.array([[-0.35, -0.55, -0.75], [0.5, 0.1, -0.85]]).T)
    lights /= np.linalg.norm(lights, axis=0)
    d = np.clip((N @ lights.astype(np.float32)) * side[:, None], 0.0, 1.0)
    s = 0.22 + 0.68 * d[:, 0] + 0.18 * d[:, 1]
    return np.clip(s[:, None] * np.asarray(color, np.float32), 0.0, 1.0).astype(np.float32)


_INCIDENCE = {}     # (id(F), n) -> (F, (n, m) sparse vertex-triangle matrix); holds F so ids stay unique


def _incidence(F, n):
    hit = _INCIDENCE.get((id(F), n))
    if hit is not None and hit[0] is F:
        return hit[1]
    import scipy.sparse as sp

    Fi = np.asarray(F, np.int64)
    m = len(Fi)
    A = sp.csr_matrix((np.ones(3 * m, np.float32), (Fi.T.ravel(), np.tile(np.arange(m), 3))), shape=(n, m))
    if len(_INCIDENCE) >= 16:
        _INCIDENCE.pop(next(iter(_INCIDENCE), None), None)   # the worker and main threads both shade
    _INCIDENCE[(id(F), n)] = (F, A)
    return A


def sphere(subdivisions=1):
    """A unit icosphere: (V (k, 3) float64, F (j, 3) int64)."""
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_sphere(1.0, resolution=6)
    return np.asarray(m.vertices, np.float64), np.asarray(m.triangles, np.int64)


class SceneFaceView(OrbitMouse):
    """One face in a SceneWidget; the same interface as views.FaceView (the CPU path).

    V : (n, 3) float rest vertices.  F : (m, 3) int.  color : RGB in [0, 1].
    axes : (right, up, forward) of the face, or None to guess them (o3dface.app.framing.face_axes).
    on_pick : callable(view, vertex).  on_camera : callable(view) after the user turned or zoomed.
    """

    def __init__(self, name, V, F, window, color=(0.82, 0.72, 0.64), on_pick=None, on_camera=None,
                 scale=1.0, axes=None, n_markers=38):
        import open3d.visualization.gui as gui
        import open3d.visualization.rendering as rendering

        self.name = name
        self.F = np.asarray(F, np.int64)
        self.V = np.asarray(V, np.float64)
        self.rest = self.V
        self.color = tuple(color)
        self.on_pick = on_pick
        self.on_camera = on_camera
        self.scale = 1.0                  # Filament draws at the window's resolution
        self.wireframe = False
        self.show_cloud = False
        self.last_image = None
        self.base_distance = None
        self.axes = axes if axes is not None else face_axes(self.V, self.F)
        self.cam = OrbitCamera.framing(self.V, 0.5, axes=self.axes)
        self.edges = _edges(self.F)
        self.marker_radius = marker_radius(self.V)
        self.markers = (None, None, None, None)
        self.version = 0
        self._press = self._last = None
        self._ring = deque(maxlen=RING)
        self._label = None
        self._applied = None
        self._flags = rendering.Scene.UPDATE_POINTS_FLAG | rendering.Scene.UPDATE_COLORS_FLAG
        self.widget = w = gui.SceneWidget()
        w.scene = rendering.Open3DScene(window.renderer)
        w.scene.set_background([c / 255 for c in BACKGROUND] + [1.0])
        v = w.scene.view
        v.set_post_processing(False)
        v.set_antialiasing(False)
        v.set_shadowing(False)
        v.set_ambient_occlusion(False)
        self._mat = rendering.MaterialRecord()
        self._mat.shader = "defaultUnlit"
        self._add("face", self.V, self.F, shade(self.V, self.F, self.cam, self.color))
        self._sV, self._sF = sphere()
        k = len(self._sV)
        self._n_markers = int(n_markers)
        MF = (self._sF[None] + k * np.arange(self._n_markers)[:, None, None]).reshape(-1, 3)
        self._marker_F = MF
        self._add_markers()
        self._cloud_on = False
        self.others_F = None
        self.others_n = 0
        self.others_P = None           # (q, 3) their positions as last shown (picking)
        self.pieces = []               # apps.looks.Piece drawn (set_looks), [] = plain colours
        self._piece_names = []
        w.set_on_mouse(self._on_mouse)

    # ---- geometry ------------------------------------------------------------------------
    def _tensor_mesh(self, V, F, C):
        import open3d as o3d

        m = o3d.t.geometry.TriangleMesh()
        m.vertex.positions = o3d.core.Tensor(np.ascontiguousarray(V, np.float32))
        m.triangle.indices = o3d.core.Tensor(np.ascontiguousarray(F, np.int32))
        m.vertex.colors = o3d.core.Tensor(np.ascontiguousarray(C, np.float32))
        return m

    def _add(self, name, V, F, C, material=None, uv=None):
        import open3d as o3d

        m = self._tensor_mesh(V, F, C)
        if uv is not None:
            m.vertex.texture_uvs = o3d.core.Tensor(np.ascontiguousarray(uv, np.float32))
        self._ring.append(m)
        self.widget.scene.add_geometry(name, m, material or self._mat)

    def _add_markers(self):
        """(Re)add the marker mesh: every vertex at one corner of the head's box grown by half
        its size, one at the other corner (Filament's culling box for it; every triangle has no
        area, so nothing shows until set_markers)."""
        sc = self.widget.scene
        if sc.has_geometry("markers"):
            sc.remove_geometry("markers")
        n = len(self._sV) * self._n_markers
        lo, hi = self.rest.min(axis=0), self.rest.max(axis=0)
        pad = 0.5 * (hi - lo) + 4.0 * self.marker_radius
        P = np.tile(lo - pad, (n, 1))
        P[0] = hi + pad
        self._add("markers", P, self._marker_F, np.zeros((n, 3)))

    def _update(self, name, P, C):
        """Positions P (k, 3) and colours C (k, 3) of geometry `name`, in place."""
        import open3d as o3d

        P = np.ascontiguousarray(P, np.float32)
        C = np.ascontiguousarray(C, np.float32)
        pc = o3d.t.geometry.PointCloud(o3d.core.Tensor(P))
        pc.point.colors = o3d.core.Tensor(C)
        self._ring.append((P, C, pc))
        self.widget.scene.scene.update_geometry(name, pc, self._flags)
        self.widget.force_redraw()   # an in-place update does not mark the widget's cached scene dirty

    # ---- the interface the app uses (as views.FaceView) -------------------------------------
    def image_size(self):
        f = self.widget.frame
        return max(int(f.width), 8), max(int(f.height), 8)

    def _shade_color(self):
        """The colour the worker shades in: white for pieces (their base colour and texture
        multiply it here and in Filament), else the view's own."""
        return (1.0, 1.0, 1.0) if self.pieces else self.color

    def snapshot(self):
        c = self._shade_color()
        return Snapshot(self.V, self.F, self.edges, self.cam, self.image_size(), c, self.wireframe,
                        self.markers, self.show_cloud, self.marker_radius, 1.0, self.others_F, self.others_n,
                        c if self.pieces else others_color(self.color))

    def set_looks(self, pieces):
        """pieces : [apps.looks.Piece] of this target (indices into the face's vertices followed
        by the other parts' as set_others has them), or [] for the face and the other parts in
        their own colours. Main thread; call it after set_others / set_mesh (they clear it)."""
        import open3d as o3d
        import open3d.visualization.rendering as rendering

        sc = self.widget.scene
        for name in self._piece_names:
            if sc.has_geometry(name):
                sc.remove_geometry(name)
        self.pieces, self._piece_names = [], []
        n = len(self.rest) + self.others_n
        pieces = [p for p in (pieces or []) if not p.look.hidden and len(p.F)]
        if any(p.index.max() >= n for p in pieces):
            pieces = []                     # made for another head part: plain colours
        if pieces:
            P = self._all_positions(self.V, None)
            S = shade(P, self._all_F(), self.cam, (1.0, 1.0, 1.0))
        for k, p in enumerate(pieces):
            mat = rendering.MaterialRecord()
            mat.shader = "defaultUnlit"
            uv = None
            if p.uv is not None and p.look.image is not None:
                mat.albedo_img = o3d.geometry.Image(np.ascontiguousarray(SRGB_ENCODE[p.look.image]))
                uv = np.stack([p.uv[:, 0], 1.0 - p.uv[:, 1]], axis=1)   # Filament's v runs up
            name = f"piece-{k}"
            self._add(name, P[p.index], p.F, S[p.index] * np.float32(p.look.color), mat, uv)
            self._piece_names.append(name)
        self.pieces = pieces
        self._ring = deque(self._ring, maxlen=RING * (len(pieces) + 4))   # face, others, markers, cloud
        self._show_plain()
        self.widget.force_redraw()
        self._changed()

    def _all_positions(self, V, others):
        """(n + q, 3) the face's vertices V then the other parts' (others, else as last shown)."""
        P = others if others is not None and len(others) == self.others_n else self.others_P
        return np.asarray(V, np.float64) if not self.others_n or P is None else np.concatenate([V, P])

    def _all_F(self):
        """The triangles of the face and the other parts over _all_positions' vertices."""
        if not self.others_n or self.others_F is None:
            return self.F
        return np.concatenate([self.F, self.others_F + len(self.rest)])

    def _show_plain(self):
        """Which geometries show: the plain face and other parts, or the pieces, or the edges."""
        sc = self.widget.scene
        plain = not self.wireframe and not self.pieces
        sc.show_geometry("face", plain)
        if sc.has_geometry("others"):
            sc.show_geometry("others", plain)
        for name in self._piece_names:
            sc.show_geometry(name, not self.wireframe)
        if sc.has_geometry("wire"):
            sc.show_geometry("wire", self.wireframe)

    def set_others(self, others):
        """others : (V (q, 3), F (r, 3)) the target's other parts at rest (one mesh, added anew:
        its vertex count changes with the face part), moved every frame by `show`; or None."""
        sc = self.widget.scene
        self.set_looks([])
        if sc.has_geometry("others"):
            sc.remove_geometry("others")
        self.others_F, self.others_n = None, 0
        if others is not None:
            V, F = np.asarray(others[0], np.float64), np.asarray(others[1], np.int64)
            self.others_F, self.others_n, self.others_P = F, len(V), V
            self._add("others", V, F, shade(V, F, self.cam, others_color(self.color)))
        self._show_plain()
        self.widget.force_redraw()
        self._changed()

    def set_axes(self, axes):
        """New (right, up, forward) for the face (e.g. from a fit); the camera is reframed."""
        self.axes = tuple(np.asarray(a, np.float64) for a in axes)
        self.reset_camera()

    def _apply_camera(self):
        import open3d.visualization.rendering as rendering

        f = self.widget.frame
        aspect = f.width / f.height if f.height else 1.0
        c = np.asarray(self.cam.center, np.float32)
        size = float(np.linalg.norm(np.ptp(self.rest, axis=0)))
        near = max(self.cam.distance - 2 * size, self.cam.distance * 0.02)
        cam = self.widget.scene.camera
        cam.set_projection(self.cam.fov, aspect, near, self.cam.distance + 2 * size, rendering.Camera.FovType.Vertical)
        cam.look_at(c, self.cam.eye().astype(np.float32), self.cam.up().astype(np.float32))
        self.widget.force_redraw()

    def set_mesh(self, V, F, axes=None):
        """Main thread: show another rest mesh V (n, 3), F (m, 3) (another part chosen as the
        face): the face geometry is added anew (its vertex count changes), markers are cleared
        until the next set_markers, and the camera is reframed on it."""
        sc = self.widget.scene
        self.set_looks([])
        self.V = self.rest = np.asarray(V, np.float64)
        self.F = np.asarray(F, np.int64)
        self.edges = _edges(self.F)
        self.marker_radius = marker_radius(self.V)
        self.axes = axes if axes is not None else face_axes(self.V, self.F)
        self.markers = (None, None, None, None)
        for name in ("face", "wire"):
            if sc.has_geometry(name):
                sc.remove_geometry(name)
        self._add("face", self.V, self.F, shade(self.V, self.F, self.cam, self.color))
        self._add_markers()                  # its culling box follows the new head
        self.set_wireframe(self.wireframe)
        self.reset_camera()
        self._draw_markers()

    def set_markers(self, ids, colors, selected=None, labels=None):
        """ids : (k,) int (-1 = none).  colors : (k, 3) in [0, 1].  selected : index or None.
        labels : {index: text} (the selected one's name)."""
        self.markers = (np.asarray(ids, np.int64).copy(), (np.asarray(colors) * 255).astype(np.uint8),
                        selected, dict(labels or {}))
        self._draw_markers()
        self._changed()

    def set_wireframe(self, on):
        """Edges only (as the CPU path draws them). In 0.20 `update_geometry` on a LineSet
        crashes, so the edges are thin ribbons (two triangles each, turned to the camera, about
        a pixel wide) in one triangle mesh added once and updated in place like the face."""
        self.wireframe = bool(on)
        sc = self.widget.scene
        if self.wireframe and not sc.has_geometry("wire"):
            k = len(self.edges)
            F = (np.array([[0, 1, 2], [2, 1, 3]]) + 4 * np.arange(k)[:, None, None]).reshape(-1, 3)
            self._add("wire", self._ribbons(self.V), F, np.tile(np.float32(self.color), (4 * k, 1)))
        self._show_plain()
        self.widget.force_redraw()
        self._changed()

    def _ribbons(self, V):
        """(4 k, 3) corners of one camera-facing ribbon per edge of V (n, 3)."""
        a, b = V[self.edges[:, 0]], V[self.edges[:, 1]]
        side = np.cross(b - a, self.cam.eye() - (a + b) / 2)
        side /= np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-12)
        f = self.widget.frame.height or 500
        w = 0.6 * self.cam.distance * 2 * np.tan(np.radians(self.cam.fov / 2)) / f   # ~1.2 px wide
        side *= w
        return np.stack([a - side, b - side, a + side, b + side], axis=1).reshape(-1, 3)

    def show(self, V, colors=None, cloud=None, others=None):
        """Main thread: new vertices (n, 3) and their colours (n, 3) in [0, 1] (None: shade here);
        others: (positions (q, 3), colours (q, 3) or None) of the other parts, or None.
        Vertices of another mesh (a frame deformed before set_mesh) are not shown."""
        if len(V) != len(self.rest):
            return
        self.V = np.asarray(V, np.float64)
        C = shade(self.V, self.F, self.cam, self._shade_color()) if colors is None else colors
        if self.wireframe:
            P = self._ribbons(self.V)
            self._update("wire", P, np.tile(np.float32(self.color), (len(P), 1)))
        elif self.pieces:
            self._show_pieces(C, others)
        else:
            self._update("face", self.V, C)
        if others is not None and self.others_n and len(others[0]) == self.others_n and not self.wireframe \
                and not self.pieces:
            P, OC = others
            self.others_P = P
            self._update("others", P, shade(P, self.others_F, self.cam, others_color(self.color)) if OC is None else OC)
        self._draw_markers()
        self._show_cloud(cloud)

    def _show_pieces(self, C, others):
        """Every piece's positions and colours (shading x base colour) from the face's colours
        C (n, 3) and others = (positions (q, 3), colours (q, 3) or None) or None."""
        P = self._all_positions(self.V, None if others is None else others[0])
        S = C
        if self.others_n and len(P) == len(self.V) + self.others_n:
            self.others_P = P[len(self.V):]
            OC = others[1] if others is not None and others[1] is not None and len(others[1]) == self.others_n \
                else shade(self.others_P, self.others_F, self.cam, (1.0, 1.0, 1.0))
            S = np.concatenate([C, OC])
        elif len(P) != len(C):
            return
        for name, p in zip(self._piece_names, self.pieces):
            self._update(name, P[p.index], S[p.index] * np.float32(p.look.color))

    def _show_cloud(self, cloud):
        want = self.show_cloud and cloud is not None and len(cloud) > 0
        if not want:
            if self._cloud_on:
                self.widget.scene.show_geometry("cloud", False)
                self._cloud_on = False
            return
        import open3d as o3d

        P = np.asarray(cloud, np.float32)
        P = P[np.linspace(0, len(P) - 1, CLOUD_POINTS).astype(np.int64)]   # one size: update in place
        C = np.tile(np.array([120, 170, 215], np.float32) / 255, (CLOUD_POINTS, 1))
        if not self.widget.scene.has_geometry("cloud"):
            import open3d.visualization.rendering as rendering

            pc = o3d.t.geometry.PointCloud(o3d.core.Tensor(P))
            pc.point.colors = o3d.core.Tensor(C)
            mat = rendering.MaterialRecord()
            mat.shader = "defaultUnlit"
            mat.point_size = 2.0
            self._ring.append((P, C, pc))
            self.widget.scene.add_geometry("cloud", pc, mat)
        else:
            self._update("cloud", P, C)
        if not self._cloud_on:
            self.widget.scene.show_geometry("cloud", True)
            self._cloud_on = True

    def _draw_markers(self):
        ids, colors, selected, labels = self.markers
        k = len(self._sV)
        n = self._n_markers
        P = np.zeros((n, k, 3))
        C = np.zeros((n, k, 3), np.float32)
        label = None
        if ids is not None:
            V = self.V
            for i in range(min(len(ids), n)):
                if ids[i] < 0:
                    continue
                r = self.marker_radius * (1.7 if i == selected else 1.0)
                P[i] = V[ids[i]] + r * self._sV
                C[i] = (np.array(SELECTED) if i == selected else colors[i]) / 255.0
                if labels and i in labels:
                    label = (V[ids[i]] + 2.2 * r * self.axes[1], labels[i])
            P[[i for i in range(n) if i >= len(ids) or ids[i] < 0]] = V[0] if len(V) else 0.0
        self._update("markers", P.reshape(-1, 3), C.reshape(-1, 3))
        self._set_label(label)

    def capture(self, done):
        """Main thread: this view's picture as Filament draws it on screen, at the widget's size.

        Filament renders it with the next frame and `done((h, w, 3) uint8 RGB)` is called then
        (main thread, inside the window's draw: keep it short). The selected point's name is a
        window overlay (ImGui), not part of Filament's picture: it is drawn on it here, where
        the window draws it.
        """
        def got(image):
            done(self._draw_label(np.array(image)[:, :, :3]))
        self.widget.scene.scene.render_to_image(got)
        self.widget.force_redraw()

    def _draw_label(self, img):
        """img (h, w, 3) uint8 with the 3D label's text where the window shows it."""
        if self._label is None or not self._applied:
            return img
        import cv2

        from .views import project

        K, E = self.matrices()
        uv, z = project(K, E, np.asarray(self._label.position, np.float64)[None])
        if z[0] <= 0:
            return img
        x, y = int(round(uv[0, 0])), int(round(uv[0, 1] + LABEL_BASELINE_PX))
        img = np.ascontiguousarray(img)
        cv2.putText(img, self._applied, (x, y), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 171), 1, cv2.LINE_AA)
        return img

    def _set_label(self, label):
        """label : (position (3,), text) or None; moved in place while its text stays."""
        import open3d.visualization.gui as gui

        text = None if label is None else label[1]
        if text != self._applied and self._label is not None:
            self.widget.remove_3d_label(self._label)
            self._label = None
        if label is not None:
            pos = np.asarray(label[0], np.float32)
            if self._label is None:
                self._label = self.widget.add_3d_label(pos, text)
                self._label.color = gui.Color(1.0, 1.0, 0.67)
            else:
                self._label.position = pos
        self._applied = text
