import importlib.util
from pathlib import Path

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


# -- issue 13: the test clips of scripts/make_test_videos.py -------------------------------------
SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "make_test_videos.py"


@pytest.fixture(scope="session")
def videos():
    """scripts/make_test_videos.py as a module (its clip builders)."""
    pytest.importorskip("skimage")  # the other person is scikit-image's astronaut
    spec = importlib.util.spec_from_file_location("make_test_videos", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def clips(videos, short_recording):
    """The four test clips (small, two, cut, other_first) from the short sample recording's
    36 colour frames: {name: (frames, truth)}."""
    frames = videos.sample_colour_frames(short_recording)
    other = videos.other_face()
    return {name: videos.make_clip(name, frames, other) for name in videos.CLIPS}


# -- issue 20: real photographs talking, cut together (scripts/people_clips.py) ------------------
PEOPLE_FRAMES = 90


@pytest.fixture(scope="session")
def people_clips(videos, short_recording):
    """The stage and turns clips of scripts/people_clips.py, 90 frames each: {name: (frames, truth)}."""
    pytest.importorskip("matplotlib")  # Grace Hopper's photograph is matplotlib's sample
    frames = videos.sample_colour_frames(short_recording)
    return {name: videos.make_clip(name, frames[:1] * PEOPLE_FRAMES) for name in videos.PEOPLE_CLIPS}
