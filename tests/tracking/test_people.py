"""Who performs (issue 20): real photographs talking, cut as a stage clip and as two people in
turns (scripts/people_clips.py); the performer is the frontal face that talks and stays longest,
followed by identity after every cut, never another person."""

import numpy as np
import pytest

from o3dface.capture import Frame
from o3dface.tracking import FaceTracker, canonical_mesh, people


def _project(V, yaw_deg):
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    P = V @ R.T
    P[:, 1] *= -1                       # image y down
    return P * 3 + [320, 180, 0]


def test_frontality_is_one_facing_the_camera_and_near_zero_in_profile():
    V, _ = canonical_mesh()
    assert people.frontality(_project(V, 0)) == pytest.approx(1.0, abs=0.02)
    assert 0.4 < people.frontality(_project(V, 30)) < 0.8
    assert people.frontality(_project(V, 75)) < 0.2


def test_mouth_gap_is_the_lip_gap_over_the_eye_distance():
    V, _ = canonical_mesh()
    P = _project(V, 0)
    eyes = np.linalg.norm(P[263, :2] - P[33, :2])
    Q = P.copy()
    Q[14, 1] += 0.2 * eyes
    assert people.mouth_gap(Q) == pytest.approx(people.mouth_gap(P) + 0.2, abs=0.01)


def test_the_landmarks_see_the_photographs_mouth_open(videos):
    import people_clips as pc

    tr = FaceTracker()
    for name in pc.PHOTOS:
        P = pc.PHOTOS[name]
        gaps = []
        for amount in (0.0, 1.0):
            img = pc.open_mouth(pc.photo(name), P["lip"], P["half"], P["chin"], amount * P["face"] * 0.16)
            (_, lm), = tr._candidates(np.ascontiguousarray(img), tiles=False)
            gaps.append(people.mouth_gap(lm))
        assert gaps[1] > gaps[0] + 0.08, name


def _who(truth, p):
    """Who a person found is: the truth at its reference frame."""
    import people_clips as pc

    return pc.who(truth[p.identity.seen], p.identity.shape)


def test_the_stage_performer_is_the_one_who_talks_not_the_larger_audience(people_clips):
    frames, truth = people_clips["stage"]
    found = people.scan(FaceTracker(), frames, every=5)
    names = [_who(truth, p) for p in found]
    assert names[0] == "astronaut" and set(names) == {"astronaut", "hopper", "render", "profile"}
    me, aud = found[0], [p for p, n in zip(found, names) if n in ("hopper", "render")]
    assert me.shots == [0, 2] and me.talk > 3 * max(p.talk for p in aud)
    # by size the audience wins: the choice of issue 13 (sum of face sizes seen) took it
    assert max(sum(p.sizes) for p in aud) > sum(me.sizes)
    profile = found[names.index("profile")]
    assert profile.frontal < 0.2 and profile.score < 0.1 * me.score


def _run(frames, ident):
    tr = FaceTracker()
    tr.select_face(identity=ident)
    return [tr.process(Frame(color=f, index=i, timestamp=i / 30)) for i, f in enumerate(frames)]


def test_the_stage_performer_is_tracked_in_every_shot_and_nobody_else(people_clips):
    import people_clips as pc

    frames, truth = people_clips["stage"]
    res = _run(frames, people.choose(people.scan(FaceTracker(), frames, every=5)))
    got = pc.choice_results(res, truth, "astronaut")
    assert got["retargeted"] >= 0.95 * got["performer_frames"] and got["wrong_person_frames"] == 0
    only_others = [r for r, t in zip(res, truth) if all(L["who"] != "astronaut" for L in t["layers"])]
    assert only_others and all(r.reason.startswith("performer not in view (") for r in only_others)


def test_two_people_talking_in_turns_either_can_be_chosen_by_id(people_clips):
    import people_clips as pc

    frames, truth = people_clips["turns"]
    found = people.scan(FaceTracker(), frames, every=5)
    assert [p.id for p in found] == ["P1", "P2"] and all(p.talk > 0.02 for p in found)
    chosen = set()
    for p in found:
        res = _run(frames, people.choose(found, p.id))
        name = _who(truth, p)
        got = pc.choice_results(res, truth, name)
        assert got["retargeted"] >= 0.95 * got["performer_frames"] and got["wrong_person_frames"] == 0, got
        chosen.add(name)
    assert chosen == {"astronaut", "hopper"}


def test_choose_names_the_people_found():
    ident = object()
    p = people.Person("P1", ident, [0], [0], 1.0, 1.0, 0.1, 1.0, 100.0, np.zeros((96, 96, 3), np.uint8))
    with pytest.raises(ValueError, match=r"^no person P3: the clip has P1 \(o3dface faces lists them\)$"):
        people.choose([p], "P3")
    with pytest.raises(ValueError, match=r"^a person is chosen by an id P1, P2, \.\.\. \(o3dface faces lists them\), "
                                         r"not 'bob'$"):
        people.choose([p], "bob")
    with pytest.raises(ValueError, match=r"^no face was found in the clip: nobody to follow$"):
        people.choose([], "auto")
    assert people.parse_person("p2") == 2 and people.parse_person("P0") is None and people.parse_person(3) is None
    assert people.find_performer(FaceTracker(), [np.full((120, 160, 3), 90, np.uint8)]) is None


def test_contact_sheet_shows_each_person_with_its_id():
    thumbs = [np.full((96, 96, 3), v, np.uint8) for v in (50, 200, 120)]
    ps = [people.Person(f"P{k + 1}", None, [0], [0, 1], 2.0, 1.0, 0.1, 1.0, 100.0, t) for k, t in enumerate(thumbs)]
    sheet = people.contact_sheet(ps, cols=2)
    assert sheet.shape == (2 * (96 + 34), 2 * 96, 3)
    assert (sheet[:96, 96:][40:60, 40:60] == 200).all() and (sheet[130:226, :96][40:60, 40:60] == 120).all()
    assert (sheet[96:130, :96] > 200).any()            # the label under the first thumbnail
