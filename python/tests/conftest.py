"""Shared fixtures: the repository root and the ``colift`` binary the CSV test compares with."""

from __future__ import annotations

import csv
import math
import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def colift_cli():
    """A command prefix that runs the ``colift`` binary: ``$COLIFT_BIN`` when set (CI sets
    it to the binary ``cargo test`` built), else a built ``target/{debug,release}/colift``
    of this repository, else ``cargo run --release --``."""
    env = os.environ.get("COLIFT_BIN")
    if env:
        assert Path(env).is_file(), f"COLIFT_BIN={env} does not exist"
        return [env]
    for profile in ("release", "debug"):
        p = ROOT / "target" / profile / "colift"
        if p.is_file():
            return [str(p)]
    if shutil.which("cargo") and (ROOT / "Cargo.toml").is_file():
        return ["cargo", "run", "--quiet", "--release", "--manifest-path", str(ROOT / "Cargo.toml"), "--"]
    pytest.skip("no colift binary: set COLIFT_BIN or build it with `cargo build --release`")


def run_cli(cli, *args, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([*cli, *args], capture_output=True, text=True, cwd=cwd, timeout=600)


# A small campaign: the study's model as the plant (fast), masses, cable and the start
# drawn, a ball push at t = 1 s, MPC and saturated LQR.
CAMPAIGN = """name = "py-mc"
duration = 4.0
plant = "paper-linear"

[params]
m_ball = { dist = "truncated-normal", mean = 0.1, sd = 0.02, low = 0.05, high = 0.15 }
m_beam = { dist = "uniform", low = 3.6, high = 4.4 }
cable = { dist = "log-uniform", low = 0.8, high = 1.25 }
m_drones = [10.0, { dist = "normal", mean = 10.0, sd = 0.5 }]
half_length = 1.0
damping = 0.5
gravity = 9.81

[initial]
x = { dist = "uniform", low = -0.3, high = 0.3 }
z1 = 3.0
z2 = 2.5

[reference]
z1 = 2.0
z2 = 2.0

[[events]]
t = 1.0
set = "x"
value = 0.9

[[runs]]
label = "mpc"
controller = { type = "mpc" }

[[runs]]
label = "lqr"
controller = { type = "lqr", saturate = true }
"""

N = 10
SEED = 7


def cell(text: str):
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


def read_samples_csv(path: Path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], [[cell(c) for c in r] for r in rows[1:]]


def same_rows(got, want):
    """Row lists equal cell for cell (floats exactly; the stop text as text)."""
    assert len(got) == len(want)
    for j, (g, w) in enumerate(zip(got, want)):
        assert len(g) == len(w), j
        for a, b in zip(g, w):
            if isinstance(a, float) and isinstance(b, (int, float)):
                assert a == float(b) or (math.isnan(a) and math.isnan(b)), (j, a, b)
            else:
                assert a == b, (j, a, b)


@pytest.fixture(scope="session")
def campaign_file(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("mc") / "py-mc.toml"
    p.write_text(CAMPAIGN)
    return p


@pytest.fixture(scope="session")
def cli_campaign(colift_cli, campaign_file, tmp_path_factory) -> Path:
    """The CLI's campaign folder of the small campaign (N samples, seed SEED, 2 jobs)."""
    out = tmp_path_factory.mktemp("cli-mc") / "out"
    p = run_cli(
        colift_cli, "montecarlo", str(campaign_file), "--samples", str(N), "--seed", str(SEED), "--jobs", "2", "--out", str(out)
    )
    assert p.returncode == 0, p.stderr
    return out


@pytest.fixture(scope="session")
def cli_samples(cli_campaign):
    return read_samples_csv(cli_campaign / "samples.csv")
