import numpy as np
import pytest

from o3dface.mesh import MeshError, frame_rotation, load_scene, parse_axis, parse_unit
from o3dface.mesh.scene import guess_axes
from o3dface.sample import load_target


@pytest.mark.parametrize("up, forward", [("+Y", "+Z"), ("+Z", "-Y"), ("+Y", "-Z"), ("+X", "+Y"), ("+Z", "+X")])
def test_axes_of_a_face_are_guessed_in_any_frame(up, forward):
    V = load_target("target-a").V                          # +Y up, facing +Z
    V_file = V @ frame_rotation(up, forward)               # the same face stored with these axes
    assert guess_axes(V_file) == (up, forward)


def test_units_and_axes_parse_with_exact_messages():
    assert parse_unit("cm", "f") == 10.0 and parse_unit(25.4, "f") == 25.4 and parse_unit("1000", "f") == 1000.0
    with pytest.raises(MeshError, match="f: unit must be a positive number of mm per unit, got -1"):
        parse_unit(-1, "f")
    assert parse_axis("z", "f") == "+Z" and parse_axis("-y", "f") == "-Y"
    with pytest.raises(MeshError, match="f: forward must be one of"):
        parse_axis("up", "f", "forward")


def _two_parts(tmp_path):
    """A big 'Body' part high up and a small 'mask' part below it, as an OBJ."""
    rng = np.random.default_rng(3)
    lines, base = [], 0
    for name, centre, n in (("Body", (0, 200, 0), 60), ("mask", (0, -100, 0), 12)):
        lines.append(f"o {name}")
        lines += [f"v {x} {y} {z}" for x, y, z in rng.normal(centre, 30, (n, 3))]
        lines += [f"f {base + i + 1} {base + i + 2} {base + i + 3}" for i in range(0, n - 2, 3)]
        base += n
    p = tmp_path / "two.obj"
    p.write_text("\n".join(lines) + "\n")
    return p


def test_the_head_is_where_the_points_are_else_found_else_named(tmp_path):
    p = _two_parts(tmp_path)
    s = load_scene(p, unit="mm", up="+Y", forward="+Z")
    assert s.head.name == "Body" and s.describe().endswith("head part 'Body' (of 2, found)")
    mask = s.part("mask")
    s = load_scene(p, points=mask.V[:5] + 0.01)
    assert s.head.name == "mask" and "(of 2, by the points)" in s.describe()
    s = load_scene(p, part="mask")
    assert s.head.name == "mask" and "(of 2, given)" in s.describe()
    with pytest.raises(MeshError, match="up \\+Y and forward \\+Y must be different axes"):
        load_scene(p, up="+Y", forward="+Y")


def test_a_fitted_direction_snaps_to_the_nearest_axis():
    from o3dface.mesh import nearest_axis

    assert nearest_axis([0.1, -0.9, 0.2]) == "-Y" and nearest_axis([0.3, 0.2, 0.93]) == "+Z"
