import json

import numpy as np
import pytest

from o3dface.arkit.names import ARKIT_NAMES
from o3dface.arkit.profile import Profile, ProfileError, load_profile, save_profile

J, B = ARKIT_NAMES.index("jawOpen"), ARKIT_NAMES.index("eyeBlinkLeft")


def test_gain_offset_clamp_smoothing(tmp_path):
    p = tmp_path / "p.json"
    p.write_text(json.dumps({"format": "o3dface.arkit-profile", "version": 1, "channels": {
        "JawOpen": {"gain": 2.0, "offset": 0.1, "max": 0.9}, "eyeBlink_L": {"smoothing": 0.5}}}))
    prof = load_profile(p)
    W = np.zeros((60, 52))
    W[:, J] = np.linspace(0, 1, 60)
    W[::2, B] = 1.0                                            # a blink channel flickering every frame
    out = prof.apply(W, np.arange(60) / 60)
    assert out[0, J] == pytest.approx(0.1) and out[10, J] == pytest.approx(0.1 + 2 * W[10, J])
    assert out[:, J].max() == pytest.approx(0.9)
    assert out[20:, B].std() < 0.2 * W[20:, B].std()
    back = load_profile(save_profile(tmp_path / "q.json", prof))
    assert np.allclose(back.apply(W), prof.apply(W))


def test_calibrated_neutral_reads_as_zero():
    W = np.full((40, 52), 0.2)
    W[20:, J] = 0.7
    prof = Profile.calibrated(W[:10])
    out = prof.apply(W)
    assert np.abs(out[:20]).max() == 0 and out[30, J] == pytest.approx(0.5)


@pytest.mark.parametrize("doc,message", [
    ({"format": "x", "version": 1}, "not an ARKit profile"),
    ({"format": "o3dface.arkit-profile", "version": 1, "channels": {"mouthOpen": {}}}, "'mouthOpen' is not one of"),
    ({"format": "o3dface.arkit-profile", "version": 1, "channels": {"jawOpen": {"gian": 1}}}, "unknown settings"),
    ({"format": "o3dface.arkit-profile", "version": 1, "channels": {"jawOpen": {"gain": "2"}}}, "finite number"),
    ({"format": "o3dface.arkit-profile", "version": 1, "channels": {"jawOpen": {"min": 0.8, "max": 0.2}}},
     "is above max"),
    ({"format": "o3dface.arkit-profile", "version": 1, "channels": {"jawOpen": {"smoothing": 0}}}, "must be > 0"),
])
def test_bad_profiles(tmp_path, doc, message):
    p = tmp_path / "p.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(ProfileError, match=message):
        load_profile(p)


def test_the_schema_matches_what_is_read():
    from pathlib import Path

    schema = json.loads((Path(__file__).resolve().parents[2] / "data_schema" / "arkit_profile.schema.json").read_text())
    keys = set(schema["properties"]["channels"]["additionalProperties"]["properties"])
    assert keys == {"gain", "offset", "min", "max", "neutral", "smoothing"}
