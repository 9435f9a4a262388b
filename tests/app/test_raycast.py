"""CPU pictures of textured pieces (o3dface.app.raycast.render_pieces): each pixel is its texel (glTF UVs:
v down from the picture's top) times the base colour times the light; hidden pieces are not drawn."""

import numpy as np

from o3dface.app.looks import Look, Piece
from o3dface.app.raycast import BACKGROUND, project, render, render_pieces
from o3dface.app.views import OrbitCamera

QUAD = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float64)   # facing +z, +y up
TRIS = np.array([[0, 1, 2], [0, 2, 3]])
UV = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)                      # v = 0 at the top (+y)
TEX = np.zeros((2, 2, 3), np.uint8)
TEX[0, 0], TEX[0, 1], TEX[1, 0], TEX[1, 1] = (255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 255)


def _pixel(cam, w, h, P):
    uv, _ = project(cam.intrinsic(w, h), cam.extrinsic(), np.asarray(P, np.float64)[None])
    return int(round(uv[0, 1])), int(round(uv[0, 0]))


def test_texels_land_where_their_uvs_say_times_the_light():
    cam = OrbitCamera.framing(QUAD, 1.0)
    w = h = 96
    piece = Piece("quad", Look("t", (1.0, 1.0, 1.0), TEX), np.arange(4), TRIS, UV)
    img, z = render_pieces(QUAD, [piece], cam, w, h)
    grey, z0 = render(QUAD, TRIS, cam, w, h, color=(1 / 1.3,) * 3)     # the light alone, / 1.3
    np.testing.assert_array_equal(z, z0)
    for corner, texel in (((-0.5, 0.5), TEX[0, 0]), ((0.5, 0.5), TEX[0, 1]), ((-0.5, -0.5), TEX[1, 0]),
                          ((0.5, -0.5), TEX[1, 1])):
        y, x = _pixel(cam, w, h, [*corner, 0.0])
        light = min(grey[y, x, 0] * 1.3 / 255, 1.0)
        np.testing.assert_allclose(img[y, x], texel * light, atol=2.0, err_msg=str(corner))


def test_a_base_colour_multiplies_and_hidden_pieces_are_not_drawn():
    cam = OrbitCamera.framing(QUAD, 1.0)
    w = h = 64
    left = Piece("a", Look("plain", (0.2, 0.5, 1.0)), np.arange(4), TRIS[:1])
    film = Piece("b", Look("film", (1.0, 1.0, 1.0), None, hidden=True), np.arange(4), TRIS[1:])
    img, z = render_pieces(QUAD, [left, film], cam, w, h)
    grey, _ = render(QUAD, TRIS, cam, w, h, color=(1 / 1.3,) * 3)
    y, x = _pixel(cam, w, h, [0.6, -0.6, 0.0])                 # inside triangle 0 (below the diagonal)
    light = min(grey[y, x, 0] * 1.3 / 255, 1.0)
    np.testing.assert_allclose(img[y, x], np.array([0.2, 0.5, 1.0]) * 255 * light, atol=2.0)
    y, x = _pixel(cam, w, h, [-0.6, 0.6, 0.0])                 # triangle 1: the hidden film
    assert tuple(img[y, x]) == BACKGROUND and not np.isfinite(z[y, x])
