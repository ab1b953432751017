"""How fast ``colift.simulate`` runs from Python, beside the command line on the same
scenario (which also writes its CSV files and summary, and starts a process).

    python bench/simulate_speed.py [--repeat 20] [--cli PATH-TO-colift]

For each plant, the median wall time of ``colift.simulate("fig5", plant=...)`` (runs,
recording, the numpy arrays and result objects) and, with ``--cli``, of
``colift simulate fig5 --plant ... --out TMP``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import tempfile
import time

import colift


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--cli", help="path of the colift binary to compare with")
    a = ap.parse_args()
    print(f"{'plant':<16}{'steps':>7}{'python ms':>11}{'us/step':>9}{'CLI ms':>9}")
    for plant in ("paper-linear", "discrete", "exact"):
        colift.simulate("fig5", plant=plant)  # warm-up
        times = []
        for _ in range(a.repeat):
            t0 = time.perf_counter()
            sim = colift.simulate("fig5", plant=plant)
            times.append(time.perf_counter() - t0)
        steps = sum(len(r.t) for r in sim)
        py = statistics.median(times)
        cli = float("nan")
        if a.cli:
            ct = []
            with tempfile.TemporaryDirectory() as d:
                for _ in range(a.repeat):
                    t0 = time.perf_counter()
                    subprocess.run([a.cli, "simulate", "fig5", "--plant", plant, "--out", d], check=True, capture_output=True)
                    ct.append(time.perf_counter() - t0)
            cli = statistics.median(ct) * 1e3
        print(f"{plant:<16}{steps:>7}{py * 1e3:>11.1f}{py / steps * 1e6:>9.1f}{cli:>9.1f}")


if __name__ == "__main__":
    main()
