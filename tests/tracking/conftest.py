import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "make_test_videos.py"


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
