"""Shared fixtures: the repository root and the ``colift`` binary the CSV test compares with."""

from __future__ import annotations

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
