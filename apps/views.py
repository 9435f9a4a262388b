"""One 3D view of a face: a SceneWidget with the mesh, picked-point markers, labels, picking.

    v = FaceView(window, "target-a", V, F, color=(0.85, 0.75, 0.65), on_pick=fn)
    v.set_vertices(V_new)                      # every frame
    v.set_markers(ids, colors, selected=3, labels={3: "nose_tip"})
    v.pick(x, y) -> vertex id | None           # window coordinates, ray cast + snap

Geometry per frame: Open3D 0.20 has no in-place update for triangle meshes in a SceneWidget
(`Scene.update_geometry` takes point clouds only; on a mesh it raises IndexError), so the mesh
is removed and re-added; measured at about 4 ms for 3,000 vertices here (see the app's
--measure output), small next to the software rasteriser's draw.

Picking: a click (press and release without moving) is cast as a ray from the camera's view
and projection matrices into an `open3d.t.geometry.RaycastingScene` of the mesh as displayed,
and snaps to the nearest vertex of the hit triangle. Dragging still turns the camera.
Thread role: main thread only.
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["FaceView", "ray_from_pixel", "pick_vertex", "project"]


def ray_from_pixel(view, proj, x, y, width, height):
    """World-space ray (origin (3,), unit direction (3,)) through pixel (x, y) of a view.

    view, proj : (4, 4) camera matrices (OpenGL convention, as Open3D's camera gives them).
    x, y : pixel in the widget (origin top-left, y down).  width, height : widget size.
    """
    view = np.asarray(view, np.float64)
    proj = np.asarray(proj, np.float64)
    ndc = np.array([2.0 * (x + 0.5) / width - 1.0, 1.0 - 2.0 * (y + 0.5) / height])
    inv = np.linalg.inv(proj @ view)
    eye = np.linalg.inv(view)[:3, 3]
    pts = []
    for z in (0.25, 0.75):
        p = inv @ np.array([ndc[0], ndc[1], z, 1.0])
        pts.append(p[:3] / p[3])
    d = pts[1] - pts[0]
    if np.dot(d, pts[0] - eye) < 0:
        d = -d
    # perspective: from the eye; orthographic: from the near point along the view axis
    origin = eye if abs(proj[3, 3]) < 1e-9 else pts[0] - d * 1e3
    return origin, d / np.linalg.norm(d)


def project(view, proj, P, width, height):
    """(k, 2) float64 pixel positions (x right, y down) of world points P (k, 3) in a view."""
    P = np.asarray(P, np.float64).reshape(-1, 3)
    H = np.c_[P, np.ones(len(P))] @ (np.asarray(proj) @ np.asarray(view)).T
    ndc = H[:, :2] / H[:, 3:4]
    return np.c_[(ndc[:, 0] + 1.0) * 0.5 * width - 0.5, (1.0 - ndc[:, 1]) * 0.5 * height - 0.5]


def pick_vertex(V, F, origin, direction):
    """Vertex id (int) nearest the first hit of a ray on mesh (V (n,3), F (m,3)), or None."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(np.asarray(V, np.float32), np.asarray(F, np.uint32))
    rays = o3d.core.Tensor(np.r_[origin, direction][None].astype(np.float32))
    ans = scene.cast_rays(rays)
    t = float(ans["t_hit"].numpy()[0])
    if not np.isfinite(t):
        return None
    tri = np.asarray(F)[int(ans["primitive_ids"].numpy()[0])]
    hit = np.asarray(origin) + t * np.asarray(direction)
    return int(tri[np.argmin(np.linalg.norm(np.asarray(V)[tri] - hit, axis=1))])


class FaceView:
    """A SceneWidget showing one face.

    V : (n, 3) float rest vertices.  F : (m, 3) int.  color : RGB in [0, 1].
    on_pick : callable(view, vertex) for a click on the mesh.  wireframe : draw edges, not shading.
    """

    def __init__(self, window, name, V, F, color=(0.82, 0.72, 0.64), on_pick=None):
        import open3d.visualization.gui as gui
        import open3d.visualization.rendering as rendering

        self.window = window
        self.name = name
        self.F = np.asarray(F, np.int64)
        self.V = np.asarray(V, np.float64)
        self.color = color
        self.on_pick = on_pick
        self.wireframe = False
        self.show_mesh = True
        self._press = None
        self._labels = []
        self._marker_state = None
        self.widget = gui.SceneWidget()
        self.widget.scene = rendering.Open3DScene(window.renderer)
        self.scene = self.widget.scene
        self.scene.set_background([0.13, 0.14, 0.16, 1.0])
        # no shadows: a shadow map pass doubles the software rasteriser's work per view
        self.scene.set_lighting(rendering.Open3DScene.LightingProfile.NO_SHADOWS, np.array([0.3, -0.4, -1.0], np.float32))
        self.scene.show_axes(False)
        # Filament's post-processing (tone mapping, FXAA, SSAO, ...) costs more than the
        # geometry on a software rasteriser; plain output is what keeps the view live
        self.scene.view.set_post_processing(False)
        self._mat = rendering.MaterialRecord()
        self._mat.shader = "defaultLit"
        self._mat.base_color = [*color, 1.0]
        self._line_mat = rendering.MaterialRecord()
        self._line_mat.shader = "unlitLine"
        self._line_mat.line_width = 1.0
        self._marker_mat = rendering.MaterialRecord()
        self._marker_mat.shader = "defaultUnlit"
        self._cloud_mat = rendering.MaterialRecord()
        self._cloud_mat.shader = "defaultUnlit"
        self._cloud_mat.point_size = 2.0
        self._edges = _edges(self.F)
        size = float(np.ptp(self.V, axis=0).max())
        self.marker_radius = 0.014 * size
        self._sphere = _unit_sphere()
        self._draw_mesh()
        self.reset_camera()
        self.widget.set_on_mouse(self._on_mouse)

    # ---- geometry ------------------------------------------------------------------------
    def _legacy_mesh(self, V):
        import open3d as o3d

        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(self.F))
        m.compute_vertex_normals()
        return m

    def _draw_mesh(self):
        import open3d as o3d

        for name in ("mesh", "wire"):
            if self.scene.has_geometry(name):
                self.scene.remove_geometry(name)
        if not self.show_mesh:
            return
        if self.wireframe:
            ls = o3d.geometry.LineSet(o3d.utility.Vector3dVector(self.V), o3d.utility.Vector2iVector(self._edges))
            ls.paint_uniform_color(self.color)
            self.scene.add_geometry("wire", ls, self._line_mat)
        else:
            self.scene.add_geometry("mesh", self._legacy_mesh(self.V), self._mat)
        # the SceneWidget caches its last render: say that the scene changed
        self.widget.force_redraw()

    def set_vertices(self, V):
        """Show new vertex positions (n, 3); markers and labels follow their vertices."""
        self.V = np.asarray(V, np.float64)
        self._draw_mesh()
        if self._marker_state is not None:
            self.set_markers(*self._marker_state)

    def set_wireframe(self, on):
        self.wireframe = bool(on)
        self._draw_mesh()

    def set_cloud(self, P):
        """Show a point cloud P (p, 3) (or hide it with None)."""
        import open3d as o3d

        if self.scene.has_geometry("cloud"):
            self.scene.remove_geometry("cloud")
        if P is None or len(P) == 0:
            return
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(P, np.float64)))
        pc.paint_uniform_color([0.45, 0.6, 0.75])
        self.scene.add_geometry("cloud", pc, self._cloud_mat)
        self.widget.force_redraw()

    def set_markers(self, ids, colors, selected=None, labels=None):
        """Spheres on vertices.  ids : (k,) int (-1 skipped).  colors : (k, 3) float.
        selected : index into ids drawn larger in yellow.  labels : {index: text}."""
        import open3d as o3d

        self._marker_state = (ids, colors, selected, labels)
        ids = np.asarray(ids, np.int64)
        keep = np.flatnonzero(ids >= 0)
        if self.scene.has_geometry("markers"):
            self.scene.remove_geometry("markers")
        self._set_labels(ids, labels or {})
        if len(keep) == 0:
            return
        Sv, Sf = self._sphere
        radius = np.full(len(keep), self.marker_radius)
        col = np.asarray(colors, np.float64)[keep]
        if selected is not None and selected in keep:
            j = int(np.flatnonzero(keep == selected)[0])
            radius[j] *= 2.2
            col[j] = (1.0, 0.95, 0.1)
        centers = self.V[ids[keep]]
        Vm = (Sv[None] * radius[:, None, None] + centers[:, None]).reshape(-1, 3)
        Fm = (Sf[None] + (np.arange(len(keep)) * len(Sv))[:, None, None]).reshape(-1, 3)
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(Vm), o3d.utility.Vector3iVector(Fm))
        m.vertex_colors = o3d.utility.Vector3dVector(np.repeat(col, len(Sv), axis=0))
        self.scene.add_geometry("markers", m, self._marker_mat)
        self.widget.force_redraw()

    def _set_labels(self, ids, labels):
        """3D labels {index: text} next to their vertices; moved in place when only positions change."""
        import open3d.visualization.gui as gui

        items = [(i, t) for i, t in sorted(labels.items()) if 0 <= i < len(ids) and ids[i] >= 0]
        pos = [(self.V[ids[i]] + np.array([1.5, 1.5, 1.0]) * self.marker_radius).astype(np.float32) for i, _ in items]
        texts = [t for _, t in items]
        if texts == [lab.text for lab in self._labels]:
            for lab, p in zip(self._labels, pos):
                lab.position = p
            return
        for lab in self._labels:
            self.widget.remove_3d_label(lab)
        self._labels = []
        for p, text in zip(pos, texts):
            lab = self.widget.add_3d_label(p, text)
            lab.color = gui.Color(1.0, 1.0, 0.6)
            self._labels.append(lab)

    # ---- camera --------------------------------------------------------------------------
    def reset_camera(self):
        """Look at the face from the front (+z), framed to the widget's aspect ratio."""
        import open3d as o3d

        lo, hi = self.V.min(0), self.V.max(0)
        center = (lo + hi) / 2
        bb = o3d.geometry.AxisAlignedBoundingBox(lo, hi)
        fov = 35.0
        self.widget.setup_camera(fov, bb, center.astype(np.float32))
        f = self.widget.frame
        aspect = f.width / f.height if f.height > 0 else 1.0
        t = np.tan(np.radians(fov / 2))
        w, h, d = hi - lo
        dist = 1.08 * max(h / 2 / t, w / 2 / (t * max(aspect, 1e-3))) + d / 2
        self.widget.look_at(center.astype(np.float32), (center + [0, 0, dist]).astype(np.float32),
                            np.array([0, 1, 0], np.float32))

    def camera_pose(self):
        """(eye, center, up) of the current camera, each (3,) float64, relative to the mesh."""
        view = np.asarray(self.scene.camera.get_view_matrix(), np.float64)
        inv = np.linalg.inv(view)
        eye, fwd, up = inv[:3, 3], -inv[:3, 2], inv[:3, 1]
        center = (self.V.min(0) + self.V.max(0)) / 2
        dist = float(np.linalg.norm(center - eye))
        return eye, eye + fwd * dist, up

    def follow(self, other):
        """Take the camera of another FaceView, scaled to this mesh (linked cameras)."""
        eye, look, up = other.camera_pose()
        oc = (other.V.min(0) + other.V.max(0)) / 2
        sc = float(np.ptp(self.V, axis=0).max()) / float(np.ptp(other.V, axis=0).max())
        c = (self.V.min(0) + self.V.max(0)) / 2
        self.widget.look_at((c + (look - oc) * sc).astype(np.float32), (c + (eye - oc) * sc).astype(np.float32),
                            up.astype(np.float32))

    def matrices(self):
        cam = self.scene.camera
        return np.asarray(cam.get_view_matrix(), np.float64), np.asarray(cam.get_projection_matrix(), np.float64)

    # ---- picking -------------------------------------------------------------------------
    def pick(self, x, y):
        """Vertex under window pixel (x, y), or None."""
        f = self.widget.frame
        view, proj = self.matrices()
        o, d = ray_from_pixel(view, proj, x - f.x, y - f.y, f.width, f.height)
        return pick_vertex(self.V, self.F, o, d)

    def _on_mouse(self, event):
        import open3d.visualization.gui as gui

        if os.environ.get("O3DFACE_DEBUG_MOUSE"): print("mouse", self.name, event.type, event.x, event.y, flush=True)
        if event.type == gui.MouseEvent.Type.BUTTON_DOWN and event.is_button_down(gui.MouseButton.LEFT):
            self._press = (event.x, event.y)
        elif event.type == gui.MouseEvent.Type.BUTTON_UP and self._press is not None:
            px, py = self._press
            self._press = None
            if abs(event.x - px) <= 3 and abs(event.y - py) <= 3 and self.on_pick is not None:
                v = self.pick(event.x, event.y)
                if v is not None:
                    self.on_pick(self, v)
                    return gui.Widget.EventCallbackResult.HANDLED
        return gui.Widget.EventCallbackResult.IGNORED


def _edges(F):
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    return np.unique(E, axis=0).astype(np.int32)


def _unit_sphere():
    import open3d as o3d

    s = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=6)
    return np.asarray(s.vertices), np.asarray(s.triangles)
