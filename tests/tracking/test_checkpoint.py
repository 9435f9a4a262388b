import numpy as np
import pytest

from o3dface.capture import Frame
from o3dface.tracking import FaceTracker, canonical_mesh
from o3dface.tracking.checkpoint import CheckpointError, from_fields, restore_into, snapshot, to_fields

CAM = np.diag([1.0, -1.0, -1.0])


def frames(n, seed=0):
    rng = np.random.default_rng(seed)
    V, _ = canonical_mesh()
    for i in range(n):
        P = (V + rng.normal(0, 0.3, V.shape)) @ CAM.T + [0, 0, 600.0 + i]
        yield Frame(landmarks=P, timestamp=i / 30.0, index=i)


def test_a_restored_tracker_continues_bit_identically():
    fs = list(frames(30))
    a = FaceTracker()
    for f in fs[:15]:
        a.process(f)
    saved = from_fields(dict(to_fields(a.checkpoint())))      # through the NPZ fields, as --resume does
    rest_a = [a.process(f) for f in fs[15:]]
    b = FaceTracker(filter=True, neutral_frames=3).restore(saved)   # its own options are restored too
    rest_b = [b.process(f) for f in fs[15:]]
    for ra, rb in zip(rest_a, rest_b):
        assert np.array_equal(ra.head, rb.head) and np.array_equal(ra.pose, rb.pose)
        assert np.array_equal(ra.displacement, rb.displacement)
    # without the checkpoint (only the neutral, the old --resume) the filter state differs
    c = FaceTracker()
    c.set_neutral(saved["neutral"])
    assert not np.array_equal(c.process(fs[15]).head, rest_a[0].head)


def test_checkpoints_are_copies_and_cover_state_added_later():
    a = FaceTracker()
    list(map(a.process, frames(12)))
    s = a.checkpoint()
    assert "_detector" not in s and "_landmarker" not in s
    assert s["filter"]["__object__"] == "o3dface.tracking.filters:OneEuroFilter"
    s["filter"]["state"]["x"][:] = 0                 # a copy: the tracker is untouched
    assert np.any(a.filter.x != 0)
    a._roi_history = [np.arange(3), (1, 2.5)]        # state a later version adds
    assert np.array_equal(from_fields(to_fields(a.checkpoint()))["_roi_history"][0], np.arange(3))
    a._callback = lambda: None
    with pytest.raises(TypeError, match="cannot checkpoint FaceTracker._callback: a builtins.function"):
        a.checkpoint()


def test_damaged_or_foreign_state_is_a_checkpoint_error():
    with pytest.raises(CheckpointError, match="outside o3dface"):
        restore_into(FaceTracker(), {"filter": {"__object__": "os:system", "state": {}}})
    with pytest.raises(CheckpointError, match="damaged"):
        from_fields({"state": np.array('{"__dict__": {"x": {"__array__": 3}}}')})
    with pytest.raises(CheckpointError, match="unknown kind"):
        from_fields({"state": np.array('{"x": 1}')})
    assert snapshot(FaceTracker(), skip=("filter",)).get("filter") is None
