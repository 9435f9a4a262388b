"""`o3dface bench app --subdivide N`: a bigger target-a with its correspondences carried over."""

import os

import numpy as np
import pytest

from o3dface.bench.app import _available_mb, _proc_mb, _rss_mb, main, subdivided_target
from o3dface.cli import UserError
from o3dface.correspondence import load_correspondences
from o3dface.mesh import load_mesh
from o3dface.sample import correspondences_path, load_target


def test_subdivided_target_keeps_the_points_where_they_were(tmp_path):
    args = subdivided_target(1, tmp_path)
    assert args[0] == "--target" and args[2] == "--correspondences"
    V, F = load_mesh(args[1])
    base = load_target("target-a")
    assert len(V) > 3 * len(base.V)                          # one Loop step: about 4x the vertices
    c = load_correspondences(args[3], target=(V, F))           # valid for the new mesh
    ref = load_correspondences(str(correspondences_path("target-a")))
    assert c.complete and c.names == ref.names
    moved = np.linalg.norm(V[c.target_vertices] - base.V[ref.target_vertices], axis=1)
    assert moved.max() < 3.0                                   # mm: the nearest vertex after smoothing


def test_subdivide_out_of_range_is_one_error():
    with pytest.raises(UserError, match="--subdivide must be 0 to 4, got 7"):
        main(["--subdivide", "7"])


def test_proc_sizes_are_read_in_mb(tmp_path):
    f = tmp_path / "status"
    f.write_text("Name:\tx\nVmRSS:\t  2048 kB\n")
    assert _proc_mb(f, "VmRSS:") == 2.0 and _proc_mb(f, "VmHWM:") is None
    assert _proc_mb(tmp_path / "missing", "VmRSS:") is None
    assert _rss_mb(os.getpid()) > 1 and _available_mb() > 1
