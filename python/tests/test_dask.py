"""colift.dask.montecarlo on a real LocalCluster of two worker processes: the merged table
equals the single-process campaign bit for bit, and the CLI's samples.csv."""

from __future__ import annotations

import pickle

import pytest

distributed = pytest.importorskip("distributed")

import colift
import colift.dask
from conftest import CAMPAIGN, N, SEED, same_rows


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0", silence_logs=40
    )
    c = distributed.Client(cluster)
    try:
        yield c
    finally:
        c.close()
        cluster.close()


def test_chunks():
    assert colift.dask.chunks(0, 10, 4) == [(0, 4), (4, 8), (8, 10)]
    assert colift.dask.chunks(3, 3, 4) == []


def test_two_worker_processes_equal_the_single_process_run(client, campaign_file, cli_samples):
    workers = client.scheduler_info()["workers"]
    assert len(workers) == 2
    # Two processes of their own (not this one).
    pids = set(client.run(lambda: __import__("os").getpid()).values())
    assert len(pids) == 2 and __import__("os").getpid() not in pids
    got = colift.dask.montecarlo(client, campaign_file, N, SEED, chunk=3)
    want = colift.montecarlo(campaign_file, N, seed=SEED, jobs=1)
    assert got.equals(want)
    assert (got.start, got.stop) == (0, N)
    # And the CLI's samples.csv, cell for cell.
    header, rows = cli_samples
    assert got.header == header
    same_rows(got.csv_rows(), rows)
    # Default chunking and a sub-range give the same rows.
    part = colift.dask.montecarlo(client, CAMPAIGN, N, SEED, start=2, stop=7)
    assert part.csv_rows() == [r for r in want.csv_rows() if 2 <= r[0] < 7]
    # The time series too.
    with_series = colift.dask.montecarlo(client, campaign_file, N, SEED, chunk=4, series=True)
    local = colift.montecarlo(campaign_file, N, seed=SEED, series=True)
    assert with_series.equals(local)
    for c in local.series:
        assert list(with_series.series[c]) == list(local.series[c]), c


def test_builtin_names_go_as_names(client, tmp_path, monkeypatch):
    # A file named like a built-in does not shadow it (as in colift.montecarlo).
    monkeypatch.chdir(tmp_path)
    (tmp_path / "fig5").write_text("not a scenario")
    got = colift.dask.montecarlo(client, "fig5", 2, 5, chunk=1)
    assert got.equals(colift.montecarlo("fig5", 2, seed=5, jobs=1))


def test_errors_are_raised_before_any_task(client):
    bad = CAMPAIGN.replace("low = 3.6, high = 4.4", "low = 4.4, high = 3.6")
    with pytest.raises(colift.ColiftValueError) as e:
        colift.dask.montecarlo(client, bad, 4, 1)
    assert e.value.key == "params.m_beam"
    with pytest.raises(colift.ColiftValueError) as e:
        colift.dask.montecarlo(client, CAMPAIGN, 4, 1, chunk=0)
    assert e.value.key == "chunk"


def test_exceptions_cross_processes_whole():
    e = colift.ColiftValueError("bad", key="params.m_beam", value=3.0, allowed="> 0")
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is colift.ColiftValueError
    assert (str(back), back.key, back.value, back.allowed) == ("bad", "params.m_beam", 3.0, "> 0")
