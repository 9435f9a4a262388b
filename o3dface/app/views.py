"""One view of a face: an ImageWidget showing a CPU ray-cast rendering, with markers and picking.

Why not a SceneWidget: on these machines (Open3D 0.20, Filament on Mesa's software Vulkan,
Xvfb) a SceneWidget whose geometry is removed and re-added stops drawing after a few frames
(and `Scene.update_geometry` accepts point clouds only: on a mesh it raises IndexError), so a
live, deforming view froze. Rendering the faces ourselves with
`open3d.t.geometry.RaycastingScene` (one ray per pixel, Lambert shading of interpolated vertex
normals) and showing the picture in an ImageWidget never stalls, is deterministic, and uses the
same camera model for drawing and for picking.

    cam = OrbitCamera.framing(V, aspect)        # yaw / pitch / distance around the face
    img, depth = render(V, F, cam, w, h)        # (h, w, 3) uint8, (h, w) float32 camera z
    v = pick_vertex(V, F, *cam.ray(x, y, w, h)) # nearest vertex of the hit triangle

`FaceView` holds one face's widget, camera, markers and render options. Thread role:
`FaceView.snapshot()` and the widget calls run on the main thread; `render_snapshot()` is a
pure function of a snapshot and runs in the worker.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from o3dface.mesh import vertex_normals  # noqa: F401  (re-exported)

from .raycast import BACKGROUND, _edges, project, render, render_pieces  # noqa: F401  (re-exported)

__all__ = ["OrbitCamera", "OrbitMouse", "render", "render_parts", "render_pieces", "render_snapshot", "others_color", "project", "pick_vertex", "vertex_normals",
           "FaceView", "BACKGROUND"]

SELECTED = (255, 242, 26)


@dataclass(frozen=True)
class OrbitCamera:
    """A pinhole camera orbiting `center` (3,) at `distance`, angles in radians, fov in degrees.

    axes : (right, up, forward) unit vectors (3 tuples) of the face in world coordinates, or
    None for the default (+x right, +y up, the face looking along +z). yaw 0, pitch 0 looks at
    the face from the front (the eye on its forward side), its up pointing up on screen.
    """

    center: tuple
    distance: float
    yaw: float = 0.0
    pitch: float = 0.0
    fov: float = 30.0
    axes: tuple | None = None

    def basis(self):
        """(3, 3) matrix whose columns are the face's right, up and forward axes (world)."""
        return np.eye(3) if self.axes is None else np.asarray(self.axes, np.float64).T

    @classmethod
    def framing(cls, V, aspect, fov=30.0, axes=None):
        """A front camera that fits mesh V (n, 3) in a view of width / height = aspect.

        axes : (right, up, forward) of the face (see the class), None = +x, +y, +z.
        """
        B = np.eye(3) if axes is None else np.asarray(axes, np.float64).T
        L = np.asarray(V, np.float64) @ B            # face-local coordinates
        lo, hi = np.min(L, axis=0), np.max(L, axis=0)
        w, h, d = hi - lo
        t = np.tan(np.radians(fov / 2))
        dist = 1.1 * max(h / 2 / t, w / 2 / (t * max(aspect, 1e-3))) + d / 2
        center = B @ ((lo + hi) / 2)
        ax = None if axes is None else tuple(tuple(float(x) for x in a) for a in axes)
        return cls(tuple(float(x) for x in center), float(dist), 0.0, 0.0, fov, ax)

    def up(self):
        return self.basis()[:, 1]

    def eye(self):
        cp = np.cos(self.pitch)
        local = np.array([cp * np.sin(self.yaw), np.sin(self.pitch), cp * np.cos(self.yaw)])
        return np.asarray(self.center) + self.distance * (self.basis() @ local)

    def extrinsic(self):
        """(4, 4) world -> camera (x right, y down, z forward)."""
        eye = self.eye()
        fwd = np.asarray(self.center) - eye
        fwd /= np.linalg.norm(fwd)
        right = np.cross(fwd, self.up())
        right /= np.linalg.norm(right)
        down = np.cross(fwd, right)
        E = np.eye(4)
        E[:3, :3] = np.stack([right, down, fwd])
        E[:3, 3] = -E[:3, :3] @ eye
        return E

    def intrinsic(self, w, h):
        """(3, 3) pinhole matrix for an image of w x h pixels."""
        f = h / 2 / np.tan(np.radians(self.fov / 2))
        return np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1.0]])

    def ray(self, x, y, w, h):
        """World ray (origin (3,), unit direction (3,)) through pixel (x, y) of a w x h view."""
        K, E = self.intrinsic(w, h), self.extrinsic()
        d_cam = np.array([(x + 0.5 - K[0, 2]) / K[0, 0], (y + 0.5 - K[1, 2]) / K[1, 1], 1.0])
        d = E[:3, :3].T @ d_cam
        return self.eye(), d / np.linalg.norm(d)

    def orbit(self, dyaw, dpitch):
        return replace(self, yaw=self.yaw + dyaw, pitch=float(np.clip(self.pitch + dpitch, -1.4, 1.4)))

    def zoom(self, factor):
        return replace(self, distance=self.distance * factor)


def pick_vertex(V, F, origin, direction, occluders=None):
    """Vertex id (int) nearest the first hit of a ray on mesh (V (n,3), F (m,3)), or None.

    occluders : (P (q, 3), G (r, 3)) other geometry drawn with the mesh (a target's other
    parts): a ray that hits it first picks nothing (the user clicked what is in front)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    mine = scene.add_triangles(np.asarray(V, np.float32), np.asarray(F, np.uint32))
    if occluders is not None and len(occluders[1]):
        scene.add_triangles(np.asarray(occluders[0], np.float32), np.asarray(occluders[1], np.uint32))
    rays = o3d.core.Tensor(np.r_[origin, direction][None].astype(np.float32))
    ans = scene.cast_rays(rays)
    t = float(ans["t_hit"].numpy()[0])
    if not np.isfinite(t) or int(ans["geometry_ids"].numpy()[0]) != mine:
        return None
    tri = np.asarray(F)[int(ans["primitive_ids"].numpy()[0])]
    hit = np.asarray(origin) + t * np.asarray(direction)
    return int(tri[np.argmin(np.linalg.norm(np.asarray(V)[tri] - hit, axis=1))])


def others_color(color):
    """The colour of a target's other parts: its own, a little greyer (the face stands out)."""
    return tuple(float(0.75 * c + 0.25 * 0.55) for c in color)


def render_parts(meshes, cam, w, h):
    """Ray-cast image of several meshes, each in its own colour: meshes is a list of
    (V (n, 3), F (m, 3), color RGB in [0, 1]); returns rgb (h, w, 3) uint8, z (h, w) float32."""
    Vs = [np.asarray(V, np.float64) for V, _, _ in meshes]
    base = np.cumsum([0] + [len(V) for V in Vs])
    fbase = np.cumsum([0] + [len(F) for _, F, _ in meshes])
    V = np.concatenate(Vs)
    F = np.concatenate([np.asarray(F, np.int64) + b for (_, F, _), b in zip(meshes, base)])
    ids = []
    grey, z = render(V, F, cam, w, h, color=(1 / 1.3,) * 3, face_ids=ids)    # shade / 1.3, never clipped
    img = grey.copy()
    if ids:
        hit, pid = ids[0][:2]
        which = np.searchsorted(fbase, pid, side="right") - 1
        shade = grey[hit].astype(np.float32) * 1.3
        out = np.zeros_like(shade)
        for k, (_, _, color) in enumerate(meshes):
            sel = which == k
            out[sel] = shade[sel] * np.asarray(color, np.float32)
        img[hit] = np.clip(out, 0, 255).astype(np.uint8)
    return img, z


@dataclass(frozen=True)
class Snapshot:
    """Everything a worker needs to draw one view (immutable)."""

    V: np.ndarray
    F: np.ndarray
    edges: np.ndarray
    cam: OrbitCamera
    size: tuple           # (w, h) of the rendered image
    color: tuple
    wireframe: bool
    markers: tuple        # (ids (k,), colors (k, 3) 0-255, selected index or None, labels {i: text})
    show_cloud: bool
    marker_radius: float
    scale: float = 1.0    # rendered pixels per screen pixel (marker and text sizes follow it)
    others_F: np.ndarray | None = None    # (r, 3) the target's other parts (drawn, never picked)
    others_n: int = 0                     # their vertex count
    others_color: tuple = (0.7, 0.66, 0.62)
    pieces: tuple = ()                    # apps.looks.Piece of the face then the other parts (textured)


def render_snapshot(s, V=None, cloud=None, others=None):
    """(h, w, 3) uint8 picture of a Snapshot, with V (n, 3) replacing s.V when given, the
    point cloud (p, 3) drawn when the snapshot asks for it, and the target's other parts
    (others (q, 3) positions for s.others_F) drawn around the face in their own colour."""
    import cv2

    V = s.V if V is None else np.asarray(V, np.float64)
    w, h = s.size
    n_all = len(V) + (s.others_n if others is not None and len(others) == s.others_n else 0)
    if s.pieces and not s.wireframe and all(p.index.max() < n_all for p in s.pieces if len(p.index)):
        P = V if n_all == len(V) else np.concatenate([V, np.asarray(others, np.float64)])
        img, z = render_pieces(P, s.pieces, s.cam, w, h)
    elif others is not None and s.others_F is not None and len(others) == s.others_n and not s.wireframe:
        img, z = render_parts([(V, s.F, s.color), (np.asarray(others, np.float64), s.others_F, s.others_color)],
                              s.cam, w, h)
    else:
        img, z = render(V, s.F, s.cam, w, h, color=s.color, wireframe=s.wireframe, edges=s.edges)
    K, E = s.cam.intrinsic(w, h), s.cam.extrinsic()
    if s.show_cloud and cloud is not None and len(cloud):
        uv, zc = project(K, E, cloud)
        p = np.round(uv).astype(np.int64)
        ok = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h) & (zc > 0)
        p, zc = p[ok], zc[ok]
        vis = zc <= z[p[:, 1], p[:, 0]] + 2.0
        img[p[vis, 1], p[vis, 0]] = (120, 170, 215)
    ids, colors, selected, labels = s.markers
    if ids is None:
        return img
    ids = np.asarray(ids, np.int64)
    keep = np.flatnonzero(ids >= 0)
    if len(keep) == 0:
        return img
    uv, zc = project(K, E, V[ids[keep]])
    f = K[0, 0]
    order = sorted(range(len(keep)), key=lambda j: keep[j] == selected)   # the selected on top
    for j in order:
        i = keep[j]
        x, y = uv[j]
        if not (0 <= x < w and 0 <= y < h) or zc[j] <= 0:
            continue
        zi = z[int(y), int(x)]
        if np.isfinite(zi) and zc[j] > zi + 3 * s.marker_radius:   # behind the surface
            continue
        r = max(3.0 * s.scale, s.marker_radius * f / zc[j])
        col = SELECTED if i == selected else tuple(int(c) for c in colors[i])
        if i == selected:
            r = max(4.0 * s.scale, 2.0 * r)
        cv2.circle(img, (int(round(x * 4)), int(round(y * 4))), int(round(r * 4)), col, -1, cv2.LINE_AA, shift=2)
        cv2.circle(img, (int(round(x * 4)), int(round(y * 4))), int(round(r * 4)), (20, 20, 20), 1, cv2.LINE_AA, shift=2)
        if labels and i in labels:
            org = (int(x + r + 3), int(y - r - 2))
            fs = 0.45 * max(s.scale, 0.6)
            cv2.putText(img, labels[i], org, cv2.FONT_HERSHEY_SIMPLEX, fs, (0, 0, 0), 3, cv2.LINE_AA)
            cv2.putText(img, labels[i], org, cv2.FONT_HERSHEY_SIMPLEX, fs, (255, 255, 170), 1, cv2.LINE_AA)
    return img


class OrbitMouse:
    """Camera matrices, picking, mouse handling and linked cameras shared by both view kinds
    (FaceView and scene_views.SceneFaceView): drag orbits, the wheel zooms, a click (moved
    <= 3 px) picks; the camera is set or reframed here too (`_apply_camera`: what a view does
    with a new camera besides drawing from it, nothing by default). Needs self.widget, self.cam,
    self.rest, self.axes, self.V, self.F, self.on_camera, self.on_pick, self._press, self._last,
    self.base_distance, self.version. Main thread (widget callbacks)."""

    def _changed(self):
        self.version += 1

    def _apply_camera(self):
        pass

    def reset_camera(self):
        f = self.widget.frame
        self.cam = OrbitCamera.framing(self.rest, f.width / f.height if f.height else 0.5, axes=self.axes)
        self.base_distance = self.cam.distance
        self._apply_camera()
        self._changed()

    def set_camera(self, cam):
        self.cam = cam
        self._apply_camera()
        self._changed()

    def matrices(self):
        """(K (3, 3) in widget pixels, E (4, 4)) of the current camera."""
        f = self.widget.frame
        return self.cam.intrinsic(f.width, f.height), self.cam.extrinsic()

    # ---- mouse ---------------------------------------------------------------------------
    def pick(self, x, y):
        """Vertex under window pixel (x, y), or None."""
        f = self.widget.frame
        o, d = self.cam.ray(x - f.x, y - f.y, f.width, f.height)
        P = self.others_P
        hidden = self.wireframe or P is None or self.others_F is None or len(P) != self.others_n
        occ = None if hidden else (P, self.others_F)       # in wireframe the other parts are not drawn
        return pick_vertex(self.V, self.F, o, d, occ)

    on_input = None        # callable() for every mouse event (the app: settle a paused window)

    def _on_mouse(self, event):
        import open3d.visualization.gui as gui

        T = gui.MouseEvent.Type
        if self.on_input is not None:
            self.on_input()
        if event.type == T.BUTTON_DOWN:
            self._press = self._last = (event.x, event.y)
        elif event.type == T.DRAG and self._last is not None:
            dx, dy = event.x - self._last[0], event.y - self._last[1]
            self._last = (event.x, event.y)
            self.set_camera(self.cam.orbit(-0.01 * dx, 0.01 * dy))
            if self.on_camera:
                self.on_camera(self)
        elif event.type == T.WHEEL:
            self.set_camera(self.cam.zoom(1.1 ** event.wheel_dy))
            if self.on_camera:
                self.on_camera(self)
        elif event.type == T.BUTTON_UP and self._press is not None:
            px, py = self._press
            self._press = self._last = None
            if abs(event.x - px) <= 3 and abs(event.y - py) <= 3 and self.on_pick is not None:
                v = self.pick(event.x, event.y)
                if v is not None:
                    self.on_pick(self, v)
        return gui.Widget.EventCallbackResult.CONSUMED

    def set_show_cloud(self, on):
        self.show_cloud = bool(on)
        self._changed()

    def follow(self, other):
        """Linked cameras: take another view's angles and relative zoom."""
        if self.base_distance is None or other.base_distance is None:
            return
        k = other.cam.distance / other.base_distance
        self.set_camera(replace(self.cam, yaw=other.cam.yaw, pitch=other.cam.pitch, distance=self.base_distance * k))


class FaceView(OrbitMouse):
    """One face in an ImageWidget: camera, markers, options, picking, orbit/zoom with the mouse.

    V : (n, 3) float rest vertices.  F : (m, 3) int.  color : RGB in [0, 1].
    on_pick : callable(view, vertex) for a click (press and release in place) on the mesh.
    on_camera : callable(view) after the user turned or zoomed the camera.
    scale : rendered pixels per widget pixel (1 = full resolution).
    """

    def __init__(self, name, V, F, color=(0.82, 0.72, 0.64), on_pick=None, on_camera=None, scale=1.0, axes=None):
        import open3d as o3d
        import open3d.visualization.gui as gui

        self.name = name
        self.F = np.asarray(F, np.int64)
        self.V = np.asarray(V, np.float64)
        self.rest = self.V
        self.color = tuple(color)
        self.on_pick = on_pick
        self.on_camera = on_camera
        self.scale = float(scale)
        self.wireframe = False
        self.show_cloud = False
        self.base_distance = None
        self.last_image = None
        self.markers = (None, None, None, None)
        self.axes = axes
        self.cam = OrbitCamera.framing(self.V, 0.5, axes=axes)
        self.edges = _edges(self.F)
        from .framing import marker_radius

        self.marker_radius = marker_radius(self.V)
        self._press = None
        self._last = None
        self.version = 0        # bumped on every change that needs a new picture
        self.others_F = None
        self.others_n = 0
        self.others_P = None           # (q, 3) their positions as last shown (picking)
        self.pieces = ()               # apps.looks.Piece drawn textured (set_looks)
        self.widget = gui.ImageWidget(o3d.geometry.Image(np.zeros((8, 8, 3), np.uint8)))
        self.widget.set_on_mouse(self._on_mouse)

    # ---- state the worker draws from ------------------------------------------------------
    def image_size(self):
        f = self.widget.frame
        return max(int(round(f.width * self.scale)), 8), max(int(round(f.height * self.scale)), 8)

    def snapshot(self):
        return Snapshot(self.V, self.F, self.edges, self.cam, self.image_size(), self.color, self.wireframe,
                        self.markers, self.show_cloud, self.marker_radius, self.scale, self.others_F, self.others_n,
                        others_color(self.color), self.pieces)

    def set_looks(self, pieces):
        """pieces : [apps.looks.Piece] (the face's vertices, then the other parts' as set_others
        has them) drawn with their materials and textures, or [] for plain colours. Main
        thread; call it after set_others / set_mesh (they clear it)."""
        self.pieces = tuple(p for p in (pieces or ()) if not p.look.hidden and len(p.F))
        self._changed()

    def set_others(self, others):
        """others : (V (q, 3), F (r, 3)) the target's other parts at rest, drawn around the face
        (moved by the worker every frame), or None."""
        self.others_F = None if others is None else np.asarray(others[1], np.int64)
        self.others_n = 0 if others is None else len(others[0])
        self.others_P = None if others is None else np.asarray(others[0], np.float64)
        self.pieces = ()
        self._changed()

    def set_axes(self, axes):
        """New (right, up, forward) for the face (e.g. from a fit); the camera is reframed."""
        self.axes = axes
        self.reset_camera()

    def set_mesh(self, V, F, axes=None):
        """Main thread: another rest mesh V (n, 3), F (m, 3) (another part chosen as the face);
        markers cleared until the next set_markers, the camera reframed."""
        from .framing import marker_radius

        self.V = self.rest = np.asarray(V, np.float64)
        self.F = np.asarray(F, np.int64)
        self.edges = _edges(self.F)
        self.marker_radius = marker_radius(self.V)
        self.axes = axes
        self.markers = (None, None, None, None)
        self.pieces = ()
        self.reset_camera()

    def set_markers(self, ids, colors, selected=None, labels=None):
        """ids : (k,) int (-1 = none).  colors : (k, 3) in [0, 1].  selected : index or None.
        labels : {index: text}."""
        self.markers = (np.asarray(ids, np.int64).copy(), (np.asarray(colors) * 255).astype(np.uint8),
                        selected, dict(labels or {}))
        self._changed()

    def set_wireframe(self, on):
        self.wireframe = bool(on)
        self._changed()

    def show(self, V, image, others=None):
        """Main thread: the vertices that were drawn and their picture (h, w, 3) uint8, and the
        other parts' positions (q, 3) drawn with them (for picking) or None; a picture of
        another mesh (drawn before set_mesh) is not shown."""
        from .launch import widget_image

        if image is None or len(V) != len(self.rest):
            return
        self.others_P = others
        self.V = np.asarray(V, np.float64)
        self.last_image = np.ascontiguousarray(image)
        self.widget.update_image(widget_image(self.last_image))
