"""examples/fig5.py runs, writes its PNG, and its own loops match colift's runs."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "fig5.py"


def test_fig5_example(tmp_path):
    pytest.importorskip("matplotlib")
    pytest.importorskip("control")
    png = tmp_path / "fig5.png"
    p = subprocess.run([sys.executable, str(EXAMPLE), "--out", str(png)], capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert p.returncode == 0, p.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    diffs = [float(v) for v in re.findall(r"(?:difference|max \|dx\| =) ([0-9.e+-]+)", p.stdout)]
    assert len(diffs) == 3, p.stdout
    assert all(d < 1e-9 for d in diffs), p.stdout


def test_campaign_example(tmp_path, campaign_file):
    pytest.importorskip("matplotlib")
    pytest.importorskip("pandas")
    pytest.importorskip("distributed")
    example = EXAMPLE.parent / "campaign.py"
    png = tmp_path / "campaign.png"
    p = subprocess.run(
        [sys.executable, str(example), str(campaign_file), "--samples", "8", "--seed", "2", "--dask", "2", "--out", str(png)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "identical to a single-process run: True" in p.stdout, p.stdout
    probs = re.findall(r"^(\w[\w-]*): P\(ball leaves the beam\) = (\d+)/8", p.stdout, re.M)
    assert [label for label, _ in probs] == ["mpc", "lqr"], p.stdout
