import pytest

from o3dface.sample import recording as sample_recording

# 20 still neutral frames + the first expression (disgust) ramping up (8) and held (8): enough to calibrate, see a still
# segment and a large motion, in seconds instead of the full recording's half minute.
SHORT_FRAMES = sample_recording.STILL + sample_recording.RAMP + sample_recording.HOLD


@pytest.fixture(scope="session")
def short_recording(tmp_path_factory):
    """A short sample recording, made once per test session, shared by every test folder."""
    path = tmp_path_factory.getbasetemp() / f"sample-short-{SHORT_FRAMES}"
    if not (path / "ground_truth.npz").is_file():
        sample_recording.make_recording(path, frames=SHORT_FRAMES, log=None)
    return path
