"""MediaPipe's models through cv2.dnn on a real photograph (scikit-image's astronaut).

The expected positions were read off the photo by eye (pixel grid over a 5x enlargement):
pupils at (203, 101) and (246, 103), brows around (202, 92) and (247, 92), nose tip (222, 127),
mouth corners (204, 140) and (245, 142), bottom of the chin (222, 177), and the face's outline
at x 186 (y 150) and x 259 (y 154).
"""

import numpy as np
import pytest

from o3dface.tracking import FaceTracker

skimage_data = pytest.importorskip("skimage.data")


@pytest.fixture(scope="module")
def astronaut_landmarks():
    lm = FaceTracker().detect(skimage_data.astronaut())
    assert lm is not None, "no face found in the astronaut portrait"
    return lm


@pytest.mark.parametrize("what, ids, xy, tol", [
    ("right eye", [33, 133, 159, 145], (203, 101), 4),
    ("left eye", [263, 362, 386, 374], (246, 103), 4),
    ("right brow", [70, 63, 105, 66, 107], (202, 92), 6),
    ("left brow", [300, 293, 334, 296, 336], (247, 92), 7),
    ("nose tip", [4], (222, 127), 4),
    ("mouth corner right", [61], (204, 140), 5),
    ("mouth corner left", [291], (245, 142), 5),
    ("chin", [152], (222, 177), 5),
    ("jaw right", [172], (186, 150), 5),
    ("jaw left", [397], (259, 154), 5),
])
def test_landmarks_sit_on_the_features_of_a_real_face(astronaut_landmarks, what, ids, xy, tol):
    got = astronaut_landmarks[ids, :2].mean(0)
    assert np.linalg.norm(got - xy) <= tol, f"{what}: {got} vs {xy}"


def test_landmarks_shape_and_relative_depth(astronaut_landmarks):
    lm = astronaut_landmarks
    assert lm.shape == (468, 3) and lm.dtype == np.float64
    # z is relative, in pixel units: the nose tip is nearer the camera than the eye corners
    assert lm[4, 2] < lm[[33, 263], 2].min() - 10


def test_no_face_gives_none():
    tr = FaceTracker()
    assert tr.detect(np.full((240, 320, 3), 128, np.uint8)) is None
    assert tr.detect(np.random.default_rng(0).integers(0, 255, (240, 320, 3), dtype=np.uint8)) is None


@pytest.mark.parametrize("bad, message", [
    (np.zeros((10, 10), np.uint8), r"rgb must be an \(H, W, 3\) uint8 array"),
    (np.zeros((64, 64, 3), np.float32), r"rgb must be an \(H, W, 3\) uint8 array"),
    (np.zeros((8, 64, 3), np.uint8), "rgb must be at least 32x32 pixels"),
])
def test_detect_rejects_what_is_not_an_image(bad, message):
    with pytest.raises(ValueError, match=message):
        FaceTracker().detect(bad)
