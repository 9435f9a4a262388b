"""The app's CPU renderer and camera model, without a window: drawing and picking agree."""

import numpy as np
import pytest

from o3dface.app.views import OrbitCamera, pick_vertex, project, render, render_snapshot, vertex_normals
from o3dface import sample


@pytest.fixture(scope="module")
def face():
    t = sample.load_target("target-a")
    return t.V, t.F


def test_framing_keeps_the_whole_face_in_view(face):
    V, F = face
    for aspect in (0.4, 1.0, 2.0):
        w, h = int(400 * aspect), 400
        cam = OrbitCamera.framing(V, aspect)
        uv, z = project(cam.intrinsic(w, h), cam.extrinsic(), V)
        assert (z > 0).all()
        assert uv.min() >= 0 and (uv[:, 0] < w).all() and (uv[:, 1] < h).all()


def test_render_depth_matches_projected_vertices_and_picking_finds_them(face):
    V, F = face
    w, h = 240, 320
    cam = OrbitCamera.framing(V, w / h).orbit(0.3, -0.1)
    img, z = render(V, F, cam, w, h)
    assert img.shape == (h, w, 3) and img.dtype == np.uint8
    assert 0.15 < np.isfinite(z).mean() < 0.9            # a face, not an empty or full frame
    K, E = cam.intrinsic(w, h), cam.extrinsic()
    N = vertex_normals(V, F)
    view_dir = V - cam.eye()
    front = np.flatnonzero(np.einsum("ij,ij->i", N, view_dir) < -0.5 * np.linalg.norm(view_dir, axis=1))
    rng = np.random.default_rng(0)
    hits = 0
    for v in rng.choice(front, 40, replace=False):
        uv, zc = project(K, E, V[v][None])
        x, y = uv[0]
        xi, yi = int(round(x)), int(round(y))
        depth = z[yi, xi]
        around = z[yi - 2: yi + 3, xi - 2: xi + 3]
        if not np.isfinite(around).all() or depth < zc[0] - 1.0:
            continue                                     # on the silhouette, or hidden behind the nose
        hits += 1
        assert abs(depth - zc[0]) < 1.5
        got = pick_vertex(V, F, *cam.ray(xi, yi, w, h))       # a click lands on a pixel
        assert np.linalg.norm(V[got] - V[v]) < 3.0        # the same vertex or a neighbour
    assert hits >= 25


def test_ray_misses_return_none(face):
    V, F = face
    cam = OrbitCamera.framing(V, 1.0)
    assert pick_vertex(V, F, *cam.ray(0, 0, 400, 400)) is None


def test_snapshot_draws_markers_in_colour_and_the_selected_in_yellow(face):
    from o3dface.app.views import SELECTED, Snapshot, _edges

    V, F = face
    w, h = 200, 260
    cam = OrbitCamera.framing(V, w / h)
    nose = int(np.argmax(V[:, 2]))
    s = Snapshot(V, F, _edges(F), cam, (w, h), (0.8, 0.7, 0.6), False,
                 (np.array([nose, -1]), np.array([[255, 0, 0], [0, 255, 0]], np.uint8), None, {}), False, 2.5)
    uv, _ = project(cam.intrinsic(w, h), cam.extrinsic(), V[nose][None])
    x, y = uv[0]
    red = render_snapshot(s)[int(round(y)), int(round(x))]
    assert red[0] > 200 and red[1] < 60 and red[2] < 60
    s2 = Snapshot(*[getattr(s, f) for f in ("V", "F", "edges", "cam", "size", "color", "wireframe")],
                  (s.markers[0], s.markers[1], 0, {0: "nose_tip"}), False, 2.5)
    assert tuple(render_snapshot(s2)[int(round(y)), int(round(x))]) == SELECTED


def test_other_parts_are_drawn_in_their_colour_around_the_face(face):
    from o3dface.app.views import render_parts

    V, F = face
    w, h = 200, 260
    cam = OrbitCamera.framing(V, w / h)
    alone, z = render(V, F, cam, w, h, color=(0.8, 0.7, 0.6))
    one, z1 = render_parts([(V, F, (0.8, 0.7, 0.6))], cam, w, h)
    assert np.array_equal(np.isfinite(z), np.isfinite(z1)) and np.abs(alone.astype(int) - one).max() <= 2
    # a blue plate behind the face, larger than it: blue around the face, the face unchanged
    lo, hi = V.min(0), V.max(0)
    c = (lo + hi) / 2
    back = lo[2] - 5.0
    P = np.array([[lo[0] - 40, lo[1] - 40, back], [hi[0] + 40, lo[1] - 40, back], [hi[0] + 40, hi[1] + 40, back],
                  [lo[0] - 40, hi[1] + 40, back]])
    both, z2 = render_parts([(V, F, (0.8, 0.7, 0.6)), (P, np.array([[0, 1, 2], [0, 2, 3]]), (0.1, 0.2, 0.9))], cam, w, h)
    face_px = np.isfinite(z)
    assert np.abs(both[face_px].astype(int) - alone[face_px]).max() <= 2
    plate = np.isfinite(z2) & ~face_px
    assert plate.mean() > 0.2 and (both[plate][:, 2] > both[plate][:, 0] + 30).all()
    uv, _ = project(cam.intrinsic(w, h), cam.extrinsic(), c[None])
    assert face_px[int(uv[0, 1]), int(uv[0, 0])]


def test_a_click_on_another_part_in_front_picks_nothing(face):
    V, F = face
    cam = OrbitCamera.framing(V, 1.0)
    nose = int(np.argmax(V[:, 2]))
    uv, _ = project(cam.intrinsic(400, 400), cam.extrinsic(), V[nose][None])
    ray = cam.ray(*np.round(uv[0]).astype(int), 400, 400)
    assert np.linalg.norm(V[pick_vertex(V, F, *ray)] - V[nose]) < 3.0
    # a small plate in front of the nose (like an eyelash before an eye): the click is on it
    c = V[nose] + np.array([0, 0, 5.0])
    P = c + np.array([[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0.0]])
    G = np.array([[0, 1, 2], [0, 2, 3]])
    assert pick_vertex(V, F, *ray, occluders=(P, G)) is None
    assert pick_vertex(V, F, *ray, occluders=(P - [0, 0, 40.0], G)) is not None     # behind the face


def test_a_view_skips_a_frame_that_came_without_its_picture():
    """A frame computed while another part became the face has no picture for this view (the
    worker drew the old mesh): the view keeps what it shows instead of failing on None."""
    from o3dface.app.views import FaceView

    shown = []
    v = object.__new__(FaceView)                 # no window needed for show()
    v.rest = v.V = np.zeros((5, 3))
    v.widget = type("W", (), {"update_image": lambda self, img: shown.append(img)})()
    v.show(np.ones((5, 3)), None)
    assert shown == [] and not v.V.any()
    v.show(np.ones((5, 3)), np.zeros((4, 6, 3), np.uint8))
    assert len(shown) == 1 and v.V.all()
