"""One rule for paths in batches (issue 21 item 8): a path typed on the command line resolves
against the current folder, a path in a manifest against the manifest's folder, and both are
absolute before a take reaches a local process or a Dask worker running elsewhere."""

import json
import os

import pytest

from o3dface import cli
from o3dface.export import load_animation
from test_take import make_stream


def run_cli(argv, capsys):
    rc = cli.main(["retarget"] + argv)
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture
def project(tmp_path, monkeypatch):
    for i in range(2):
        make_stream(tmp_path / "project" / "recs" / f"take{i}.npz", T=13)
    doc = {"format": "o3dface.manifest", "version": 1,
           "defaults": {"targets": ["target-a"], "formats": ["npz"], "filter": False},
           "takes": [{"recording": f"recs/take{i}.npz"} for i in range(2)]}
    (tmp_path / "project" / "takes.json").write_text(json.dumps(doc))
    (tmp_path / "project" / "sub").mkdir()
    monkeypatch.chdir(tmp_path / "project" / "sub")
    return tmp_path / "project"


def _made(out):
    return sorted(len(load_animation(out / f"take{i}" / "target-a" / "target-a.npz")["frames"]) for i in range(2))


def test_relative_paths_from_a_subfolder_with_two_local_processes(project, capsys):
    rc, _, err = run_cli(["--manifest", "../takes.json", "--out", "out", "--jobs", "2", "--quiet"], capsys)
    assert rc == 0, err
    assert _made(project / "sub" / "out") == [13, 13]
    rc, _, err = run_cli(["--manifest", "../recs", "--target", "target-a", "--formats", "npz", "--out", "out2",
                          "--jobs", "2", "--no-filter", "--quiet"], capsys)   # a relative folder: not recs/recs/take0
    assert rc == 0, err
    assert _made(project / "sub" / "out2") == [13, 13]


def test_relative_paths_on_dask_workers_started_in_another_folder(project, capsys, tmp_path_factory):
    distributed = pytest.importorskip("distributed")
    elsewhere = tmp_path_factory.mktemp("workers-start-here")
    here = os.getcwd()
    os.chdir(elsewhere)                          # the workers' processes start (and stay) here
    try:
        cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None,
                                           host="127.0.0.1")
    finally:
        os.chdir(here)
    with cluster:
        rc, _, err = run_cli(["--manifest", "../takes.json", "--out", "out", "--scheduler", cluster.scheduler_address,
                              "--quiet"], capsys)
    assert rc == 0, err
    assert _made(project / "sub" / "out") == [13, 13]
    assert list(elsewhere.iterdir()) == [] or all(p.name.startswith("dask-") for p in elsewhere.iterdir())
