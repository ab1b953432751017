"""simulate(): the same runs as the command line's CSV (exactly: the CSV prints every
number in its shortest round-trip form), from each kind of scenario source, and with the
GIL released."""

from __future__ import annotations

import csv
import math
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import colift
from conftest import run_cli

ROOT = Path(__file__).resolve().parents[2]


def read_csv(path: Path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def cell(text: str):
    """A CSV cell as a Python value: '' -> None, integers, floats, else the text."""
    if text == "":
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


@pytest.fixture(scope="module")
def cli_fig5(colift_cli, tmp_path_factory):
    out = tmp_path_factory.mktemp("cli")
    p = run_cli(colift_cli, "simulate", "fig5", "--out", str(out))
    assert p.returncode == 0, p.stderr
    return out / "fig5"


@pytest.fixture(scope="module")
def fig5():
    return colift.simulate("fig5")


def test_fig5_equals_cli_csv(cli_fig5, fig5):
    assert fig5.labels == ["mpc", "lqr-sat"]
    for run in fig5:
        header, rows = read_csv(cli_fig5 / f"{run.label}.csv")
        assert header == run.csv_columns()
        ours = run.csv_rows()
        assert len(ours) == len(rows)
        for j, (want, got) in enumerate(zip(rows, ours)):
            want = [cell(c) for c in want]
            # Exact: float(text) of the shortest round-trip form is the same double.
            assert got == want, f"{run.label} row {j}"


def test_fig5_dataframe_equals_cli_csv(cli_fig5, fig5):
    pd = pytest.importorskip("pandas")
    for run in fig5:
        want = pd.read_csv(cli_fig5 / f"{run.label}.csv", keep_default_na=False, na_values=[""])
        got = run.to_dataframe()
        assert list(got.columns) == list(want.columns)
        for c in got.columns:
            g, w = got[c], want[c]
            if c == "status":
                assert list(g.fillna("")) == list(w.fillna(""))
            else:
                np.testing.assert_array_equal(g.astype(float).to_numpy(), w.astype(float).to_numpy(), err_msg=c)


def test_fig5_arrays_and_outcome(fig5):
    mpc = fig5["mpc"]
    k = len(mpc.t)
    assert k == 250 and mpc.x.shape == (k, 10) and mpc.u.shape == (k, 2) and mpc.x_ref.shape == (k, 10)
    assert mpc.x.dtype == np.float64 and mpc.x.flags.c_contiguous
    assert mpc.t[77] == 15.4  # grid times, as the CSV prints them
    assert mpc.state_names[5] == "x" and np.array_equal(mpc.state("x"), mpc.x[:, 5])
    # The events: the ball set to 0.5 m at 15 s, z1 to 1.2 m at 20 s.
    assert mpc.state("x")[75] == 0.5 and mpc.state("z1")[100] == 1.2
    assert mpc.stopped is None and mpc.final_sample == 250 and mpc.final_time == 50.0
    # The study's start loses the ball (README: at 0.7-1.0 s), the drone displacements again.
    assert mpc.crossings and 0.7 <= mpc.crossings[0].t <= 1.0
    assert all(c.side in (-1, 1) for c in mpc.crossings)
    assert mpc.peak_ball.value >= 1.0
    assert set(mpc.status) <= {"solved", "max_iterations", "infeasible", "numerical_error", "bad_input"}
    assert np.all(mpc.u >= -35 - 1e-9) and np.all(mpc.u <= 30 + 1e-9)
    # Without check_hard_feasibility a violating step is not checked (-1); a step without a
    # predicted violation solved the hard problem itself (1).
    violating = mpc.predicted_violation > 1e-9
    assert (mpc.hard_feasible[violating] == -1).all() and (mpc.hard_feasible[~violating] == 1).all()
    assert mpc.step_ns.dtype == np.uint64 and mpc.step_ns.min() > 0


def fig5_toml(colift_cli) -> str:
    p = run_cli(colift_cli, "scenario", "show", "fig5")
    assert p.returncode == 0, p.stderr
    return p.stdout


def same_runs(a, b):
    assert a.labels == b.labels
    for ra, rb in zip(a, b):
        for f in ("t", "x", "u", "x_ref", "iterations", "predicted_violation"):
            np.testing.assert_array_equal(getattr(ra, f), getattr(rb, f), err_msg=f)
        assert ra.status == rb.status and ra.crossings == rb.crossings and ra.stopped == rb.stopped


def test_sources_give_the_same_runs(colift_cli, fig5, tmp_path):
    text = fig5_toml(colift_cli)
    same_runs(colift.simulate(text), fig5)
    path = tmp_path / "fig5.toml"
    path.write_text(text)
    same_runs(colift.simulate(path), fig5)
    same_runs(colift.simulate(str(path)), fig5)


def test_dict_source(fig5):
    d = {
        "name": "fig5",
        "duration": 50.0,
        "initial": {"z1": 4.5, "z2": 3.5},
        "reference": {"z1": 2.0, "z2": 2.0},
        "events": [
            {"t": 15.0, "set": "x", "value": 0.5},
            {"t": 20.0, "set": "z1", "value": 1.2},
            {"t": 28.0, "set": "z1", "value": 2.7},
            {"t": 30.0, "reference": "z1", "value": 3.5},
            {"t": 30.0, "reference": "z2", "value": 3.5},
            {"t": 40.0, "reference": "z1", "value": 2.0},
            {"t": 40.0, "reference": "z2", "value": 2.0},
        ],
        "runs": [
            {"label": "mpc", "controller": {"type": "mpc", "horizon": 12, "q": 1.0, "r": 0.004}},
            {"label": "lqr-sat", "controller": {"type": "lqr", "q": 1.0, "r": 0.004, "saturate": True}},
        ],
    }
    same_runs(colift.simulate(d), fig5)
    # numpy scalars are numbers too.
    d["duration"] = np.float64(50.0)
    same_runs(colift.simulate(d), fig5)


def test_overrides_as_the_cli(colift_cli, tmp_path):
    out = tmp_path / "cli"
    p = run_cli(colift_cli, "simulate", "fig3", "--plant", "discrete", "--ts", "0.1", "--out", str(out))
    assert p.returncode == 0, p.stderr
    sim = colift.simulate("fig3", plant="discrete", ts=0.1)
    assert sim.plant == "discrete" and sim.ts == 0.1
    for run in sim:
        _, rows = read_csv(out / "fig3" / f"{run.label}.csv")
        assert run.csv_rows() == [[cell(c) for c in r] for r in rows]


def test_gil_released_during_simulate():
    """While a simulation runs on another thread, this thread keeps running Python: the
    longest pause it sees is far below the simulation's length (with the GIL held for the
    whole run, the pause would be about the whole run)."""
    scenario = {
        "name": "long",
        "duration": 150.0,
        "plant": "exact",
        "initial": {"z1": 3.0},
        "reference": {"z1": 2.0},
        "runs": [{"label": "lqr", "controller": {"type": "lqr"}}],
    }
    colift.simulate(dict(scenario, duration=1.0))  # warm-up
    done = threading.Event()
    span = {}

    def work():
        t0 = time.perf_counter()
        colift.simulate(scenario)
        span["s"] = time.perf_counter() - t0
        done.set()

    old = sys.getswitchinterval()
    sys.setswitchinterval(0.001)
    try:
        th = threading.Thread(target=work)
        last = time.perf_counter()
        gap = 0.0
        th.start()
        while not done.is_set():
            now = time.perf_counter()
            gap = max(gap, now - last)
            last = now
            time.sleep(0.0005)
        th.join()
    finally:
        sys.setswitchinterval(old)
    assert span["s"] > 0.2, "the scenario is too short to tell"
    assert gap < 0.5 * span["s"], f"longest pause {gap:.3f} s of a {span['s']:.3f} s simulation"
