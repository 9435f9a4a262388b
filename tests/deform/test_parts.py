import numpy as np
import pytest

from o3dface.controls import names
from o3dface.deform import DeformError, make_deformer
from o3dface.deform.parts import JAW_NAMES, PartError, PartFollower, default_part_rule


def _sphere(centre, r, n=10):
    u, v = np.meshgrid(np.linspace(0, np.pi, n), np.linspace(0, 2 * np.pi, 2 * n))
    P = np.stack([np.sin(u) * np.cos(v), np.sin(u) * np.sin(v), np.cos(u)], -1).reshape(-1, 3)
    return centre + r * P


def _arc(a, b, c, depth, height, n=12):
    """A curved strip of points through a -> c -> b, pushed `depth` back (-z), `height` tall."""
    t = np.linspace(0, 1, n)[:, None]
    mid = (1 - t) ** 2 * a + 2 * t * (1 - t) * c + t ** 2 * b
    mid = mid - [0, 0, depth]
    return np.concatenate([mid, mid + [0, height, 0]])


@pytest.fixture(scope="module")
def rig(face):
    t, c = face
    at = dict(zip(names(), c))
    P = {n: t.V[i] for n, i in at.items()}
    parts = {
        "eyeball_left": _sphere(0.5 * (P["eye_inner_l"] + P["eye_outer_l"]) - [0, 0, 11.0], 11.0),
        "upper_teeth": _arc(P["inner_lip_corner_r"], P["inner_lip_corner_l"], P["inner_upper_lip"], 7.0, -7.0),
        "lower_teeth": _arc(P["inner_lip_corner_r"], P["inner_lip_corner_l"], P["inner_lower_lip"], 7.0, 7.0),
    }
    # lashes: just off the skin round the left upper eyelid
    near = np.flatnonzero(np.linalg.norm(t.V - P["upper_eyelid_l"], axis=1) < 7.0)
    parts["eyelashes_left"] = t.V[near] + [0, 0.4, 0.6]
    return t, c, parts


def test_default_rules_by_name_and_geometry(rig):
    t, c, parts = rig
    rules = {n: default_part_rule(n, V, t.V, t.F) for n, V in parts.items()}
    assert rules == {"eyeball_left": "head", "upper_teeth": "head", "lower_teeth": "jaw", "eyelashes_left": "surface"}
    for name, rule in [("Tongue", "jaw"), ("Beard", "surface"), ("Brows.001", "surface"), ("Hair", "head"),
                       ("teeth_bottom", "jaw"), ("Teeth", "head"), ("cornea_R", "head")]:
        assert default_part_rule(name, parts["upper_teeth"], t.V, t.F) == rule, name
    # unnamed: by geometry (on the skin -> surface; inside the head -> head)
    assert default_part_rule("Object.003", parts["eyelashes_left"], t.V, t.F) == "surface"
    assert default_part_rule("Object.004", parts["eyeball_left"], t.V, t.F) == "head"


def test_head_rule_keeps_the_part_in_head_space(rig):
    t, c, parts = rig
    f = PartFollower("head", parts["eyeball_left"], t.V, t.F, c)
    out = f(t.expression("surprise"))
    assert np.array_equal(out, parts["eyeball_left"]) and out is not f.rest


def test_jaw_rule_reproduces_a_rigid_jaw_motion_exactly(rig):
    t, c, parts = rig
    f = PartFollower("jaw", parts["lower_teeth"], t.V, t.F, c, names())
    a = np.radians(12.0)   # open the jaw: rotate about a hinge behind the face
    R = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    hinge = np.array([0.0, -20.0, -40.0])
    moved = (t.V - hinge) @ R.T + hinge
    np.testing.assert_allclose(f(moved), (parts["lower_teeth"] - hinge) @ R.T + hinge, atol=1e-9)


def test_jaw_rule_follows_the_chin_not_the_upper_lip_on_a_real_jaw_open(rig):
    t, c, parts = rig
    truth = t.expression({"jawOpen": 0.8})
    head = make_deformer("laplacian", t.V, t.F, c)(truth[c] - t.V[c])
    jaw = PartFollower("jaw", parts["lower_teeth"], t.V, t.F, c)(head)
    at = dict(zip(names(), c))
    assert all(n in at for n in JAW_NAMES)
    front = [at["chin_boss"], at["inner_lower_lip"]]       # the front of the jaw, above and below the teeth
    lo, hi = sorted((t.V[front] - truth[front])[:, 1])
    drop_teeth = (parts["lower_teeth"] - jaw)[:, 1].mean()
    assert lo > 20.0 and 0.9 * lo < drop_teeth < 1.1 * hi
    upper = PartFollower("head", parts["upper_teeth"], t.V, t.F, c)(head)
    assert np.array_equal(upper, parts["upper_teeth"])


def test_surface_rule_slides_and_turns_with_the_skin(rig):
    t, c, parts = rig
    lash = parts["eyelashes_left"]
    f = PartFollower("surface", lash, t.V, t.F)
    np.testing.assert_allclose(f(t.V), lash, atol=1e-9)
    shift = np.array([1.0, -2.0, 3.0])
    np.testing.assert_allclose(f(t.V + shift), lash + shift, atol=1e-9)
    a = np.radians(20.0)
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    np.testing.assert_allclose(f(t.V @ R.T), lash @ R.T, atol=1e-9)
    # a raised brow carries the lashes up with the lid skin, by about as much as the skin moves
    up = t.expression({"browInnerUp": 1.0, "eyeWide_L": 1.0})
    moved = f(up) - lash
    skin = (up - t.V)[np.linalg.norm(t.V - lash.mean(axis=0), axis=1) < 8.0].mean(axis=0)
    assert np.linalg.norm(moved.mean(axis=0) - skin) < 0.5 * np.linalg.norm(skin) + 0.2


def test_bad_input(rig):
    t, c, parts = rig
    with pytest.raises(PartError) as e:
        PartFollower("glue", parts["lower_teeth"], t.V, t.F, c)
    assert str(e.value) == "unknown part rule 'glue'; known: 'head', 'jaw', 'surface'"
    assert issubclass(PartError, DeformError) and issubclass(PartError, ValueError)
    with pytest.raises(PartError) as e:
        PartFollower("jaw", parts["lower_teeth"], t.V, t.F, c[:10], [f"p{i}" for i in range(10)])
    assert str(e.value).startswith("rule 'jaw' needs at least 3 of the chin and jaw controls (chin_bottom, ")
    with pytest.raises(PartError) as e:
        PartFollower("head", np.zeros((4, 2)), t.V, t.F)
    assert str(e.value) == "V_part must have shape (p, 3) with p > 0, got (4, 2)"
    f = PartFollower("surface", parts["eyelashes_left"], t.V, t.F)
    with pytest.raises(PartError) as e:
        f(t.V[:10])
    assert str(e.value) == f"head vertices must have shape ({len(t.V)}, 3), got (10, 3)"
