"""montecarlo(): the CLI's samples.csv exactly (every cell: the CSV prints shortest
round-trip numbers), the same table for any jobs and any split of the range, from each kind
of scenario source, the documented errors, and the GIL released."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import colift
from conftest import CAMPAIGN, N, SEED, read_samples_csv, run_cli, same_rows

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    tomllib = None

@pytest.fixture(scope="module")
def table(campaign_file):
    return colift.montecarlo(campaign_file, N, seed=SEED, jobs=2)


def test_equals_cli_samples_csv(cli_samples, table):
    header, rows = cli_samples
    assert table.header == header
    assert table.parameters == ["params.m_ball", "params.m_beam", "params.cable", "params.m_drones[1]", "initial.x"]
    assert len(table) == 2 * N == len(rows)
    same_rows(table.csv_rows(), rows)
    # Something is drawn and something happens: not a table of constants.
    assert len(set(table["params.m_ball"])) == N
    assert table["sample"].tolist() == [i for i in range(N) for _ in range(2)]
    assert table["run"].tolist() == ["mpc", "lqr"] * N


def test_builtin_campaign_equals_cli_samples_csv(colift_cli, tmp_path):
    # The flagship: fig5 on the exact plant, masses and cable drawn, Dryden turbulence in a
    # crosswind, lagging lifts (two samples: the exact plant is slow in a debug binary).
    out = tmp_path / "f5"
    p = run_cli(colift_cli, "montecarlo", "fig5-uncertain", "--samples", "2", "--seed", "3", "--jobs", "2", "--out", str(out))
    assert p.returncode == 0, p.stderr
    header, rows = read_samples_csv(out / "samples.csv")
    t = colift.montecarlo("fig5-uncertain", 2, seed=3, jobs=2)
    assert t.header == header and t.runs == ["mpc", "lqr-sat"]
    assert "air.turbulence" in t.streams
    same_rows(t.csv_rows(), rows)
    # The cable tensions are watched on the exact plant.
    assert not np.isnan(t["min_cable_tension_n"]).any()


def test_series_equal_cli_series_csv(campaign_file, cli_campaign):
    t = colift.montecarlo(campaign_file, N, seed=SEED, jobs=2, series=True)
    header, rows = read_samples_csv(cli_campaign / "series.csv")
    assert list(t.series) == header == ["sample", "run", "k", "t", "x", "z1", "z2"]
    got = [[t.series[c][j] for c in header] for j in range(len(t.series["k"]))]
    got = [[int(r[0]), r[1], int(r[2]), *map(float, r[3:])] for r in got]
    assert len(got) == len(rows) >= N * 2 * 20
    same_rows(got, rows)
    # Split ranges concatenate their series too; a run's table keeps its own series.
    parts = [colift.montecarlo(campaign_file, N, seed=SEED, start=a, stop=b, series=True) for a, b in [(0, 4), (4, N)]]
    merged = colift.SampleTable.concat(parts)
    for c in header:
        assert list(merged.series[c]) == list(t.series[c]), c
    assert set(t.run("lqr").series["run"]) == {"lqr"}
    df = t.series_dataframe()
    assert list(df.columns) == header and len(df) == len(rows)
    with pytest.raises(colift.ColiftValueError):
        colift.montecarlo(campaign_file, 2).series_dataframe()


def test_dataframe_equals_cli_csv(campaign_file, cli_samples, table, colift_cli, tmp_path):
    pd = pytest.importorskip("pandas")
    out = tmp_path / "o"
    p = run_cli(colift_cli, "montecarlo", str(campaign_file), "--samples", "4", "--seed", "3", "--jobs", "1", "--out", str(out))
    assert p.returncode == 0, p.stderr
    want = pd.read_csv(out / "samples.csv", keep_default_na=False, na_values=[""])
    got = colift.montecarlo(campaign_file, 4, seed=3).to_dataframe()
    assert list(got.columns) == list(want.columns)
    for c in got.columns:
        if c in ("run", "stop"):
            text = lambda col: [None if pd.isna(v) else str(v) for v in col]  # noqa: E731
            assert text(got[c]) == text(want[c]), c
        else:
            np.testing.assert_array_equal(got[c].astype(float).to_numpy(), want[c].astype(float).to_numpy(), err_msg=c)


def test_any_jobs_and_any_split_give_the_same_table(campaign_file, table):
    one = colift.montecarlo(campaign_file, N, seed=SEED, jobs=1)
    assert one.equals(table)
    parts = [colift.montecarlo(campaign_file, N, seed=SEED, jobs=1, start=a, stop=b) for a, b in [(0, 3), (3, 4), (4, N)]]
    assert [(p.start, p.stop) for p in parts] == [(0, 3), (3, 4), (4, N)]
    merged = colift.SampleTable.concat(parts)
    assert merged.equals(table)
    # A sample is its own: the rows of sample 4 alone equal its rows in the whole.
    alone = colift.montecarlo(campaign_file, N, seed=SEED, start=4, stop=5)
    assert alone.csv_rows() == [r for r in table.csv_rows() if r[0] == 4]
    # Another seed draws another campaign.
    other = colift.montecarlo(campaign_file, N, seed=SEED + 1, jobs=1)
    assert not other.equals(table)
    assert not np.array_equal(other["params.m_beam"], table["params.m_beam"])


def test_concat_refuses_gaps_and_other_campaigns(campaign_file):
    a = colift.montecarlo(campaign_file, 6, seed=1, start=0, stop=2)
    c = colift.montecarlo(campaign_file, 6, seed=1, start=3, stop=4)
    with pytest.raises(colift.ColiftValueError, match="not adjacent"):
        colift.SampleTable.concat([a, c])
    d = colift.montecarlo(campaign_file, 6, seed=2, start=2, stop=3)
    with pytest.raises(colift.ColiftValueError, match="one campaign"):
        colift.SampleTable.concat([a, d])


def test_every_source_gives_the_same_table(campaign_file, table):
    text = colift.montecarlo(CAMPAIGN, N, seed=SEED, start=0, stop=3)
    path_str = colift.montecarlo(str(campaign_file), N, seed=SEED, start=0, stop=3)
    want = [r for r in table.csv_rows() if r[0] < 3]
    assert text.csv_rows() == want
    assert path_str.csv_rows() == want
    if tomllib is not None:
        d = tomllib.loads(CAMPAIGN)
        from_dict = colift.montecarlo(d, N, seed=SEED, start=0, stop=3)
        assert from_dict.csv_rows() == want


def test_builtin_scenario_draws_nothing_and_matches_simulate():
    t = colift.montecarlo("fig5", 2, seed=5, jobs=1)
    assert t.parameters == [] and t.runs == ["mpc", "lqr-sat"]
    sim = colift.simulate("fig5")
    for label in t.runs:
        r = t.run(label)
        run = sim[label]
        # Nothing drawn, no noise: both samples are the deterministic run.
        assert r["peak_abs_x_m"].tolist() == [run.peak_ball.value] * 2
        assert r["crossings"].tolist() == [float(len(run.crossings))] * 2
        assert r["final_time_s"].tolist() == [run.final_time] * 2
        z = run.x[:, [run.state_names.index("z1"), run.state_names.index("z2")]]
        assert r["lowest_altitude_m"].tolist() == [float(z.min())] * 2
    with pytest.raises(colift.ColiftValueError) as e:
        t.run("nope")
    assert e.value.key == "label"


def test_builtin_campaign_names():
    assert "fig5-uncertain" in colift.CAMPAIGNS
    assert "fig5-turbulence-severe" in colift.CAMPAIGNS


@pytest.mark.parametrize(
    "kwargs, key",
    [
        (dict(samples=0), "samples"),
        (dict(samples=4, stop=5), "stop"),
        (dict(samples=4, start=3, stop=2), "stop"),
        (dict(samples=4, start=5), "start"),
        (dict(samples=4, seed=-1), "seed"),
        (dict(samples=4, seed=1.5), "seed"),
        (dict(samples=4, jobs=0), "jobs"),
        (dict(samples=True), "samples"),
    ],
)
def test_bad_arguments(campaign_file, kwargs, key):
    with pytest.raises(colift.ColiftValueError) as e:
        colift.montecarlo(campaign_file, **kwargs)
    assert e.value.key == key
    assert e.value.allowed


def test_bad_scenarios():
    with pytest.raises(FileNotFoundError, match="fig9"):
        colift.montecarlo("fig9", 2)
    with pytest.raises(TypeError):
        colift.montecarlo(42, 2)
    bad = CAMPAIGN.replace('low = 3.6, high = 4.4', 'low = 4.4, high = 3.6')
    with pytest.raises(colift.ColiftValueError) as e:
        colift.montecarlo(bad, 2)
    assert e.value.key == "params.m_beam"
    assert "<string>:7:" in str(e.value)
    unknown = CAMPAIGN.replace('dist = "uniform", low = 3.6', 'dist = "uniformly", low = 3.6')
    with pytest.raises(colift.ColiftValueError, match="uniformly"):
        colift.montecarlo(unknown, 2)


def test_work_limit_and_allow_large(campaign_file):
    # 2^40 samples of 2 runs x 20 steps x sub-steps is far above the limit.
    with pytest.raises(colift.ColiftValueError, match="allow_large") as e:
        colift.montecarlo(campaign_file, 1 << 40)
    assert e.value.key == "samples"
    # A range of it is allowed: only the range runs.
    t = colift.montecarlo(campaign_file, 1 << 40, seed=SEED, start=2, stop=3)
    assert t["sample"].tolist() == [2, 2]


def test_gil_released_while_running(campaign_file):
    ticks = []
    stop = threading.Event()

    def tick():
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    th = threading.Thread(target=tick)
    th.start()
    try:
        t0 = time.perf_counter()
        colift.montecarlo(campaign_file, 400, seed=1, jobs=1)
        t1 = time.perf_counter()
    finally:
        stop.set()
        th.join()
    during = [t for t in ticks if t0 <= t <= t1]
    # With the GIL held the thread could not tick at all while the campaign runs.
    assert t1 - t0 > 0.05, "the campaign was too quick to tell"
    assert len(during) >= 5, (len(during), t1 - t0)


def test_ctrl_c_stops_a_campaign(campaign_file):
    # SIGINT from another thread while the main thread runs a long campaign (about a
    # minute of samples): the campaign stops between samples with KeyboardInterrupt.
    # Python's own handler is installed for the test: a process started in the background
    # of a non-interactive shell inherits SIGINT ignored, and then Python installs none.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT))
    t0 = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            colift.montecarlo(campaign_file, 100_000, seed=1, jobs=2)
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    assert time.perf_counter() - t0 < 20
