"""A Monte Carlo campaign from Python, on this process or on a Dask cluster, analysed with
pandas and plotted with matplotlib.

    python examples/campaign.py [SCENARIO] [--samples 40] [--seed 1] [--dask WORKERS] [--out campaign.png]

``SCENARIO`` is a built-in campaign (default ``fig5-uncertain``: fig5 on the exact plant,
masses and cable uniform within +-10 %, a 5 m/s crosswind with moderate Dryden turbulence,
lifts lagging by 50 ms), a built-in scenario or a scenario file with distributions. With
``--dask N`` the samples run on a local Dask cluster of N worker processes
(``colift.dask.montecarlo``; the same call runs on Slurm or Kubernetes with another cluster
object, see ``colift.dask``); the table is the same either way, and the script checks it
against a single-process run of the first samples.

Printed: per run, the probability that the ball leaves the beam with its Wilson 95 %
interval, and the median and 95th percentile of the peak ``|x|``. Plotted: the peak ``|x|``
of every sample, per run, against the drawn parameter that moves it most.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import colift


def wilson(k: int, n: int, z: float = 1.959963984540054):
    """Wilson score interval of a binomial proportion k / n."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", nargs="?", default="fig5-uncertain")
    ap.add_argument("--samples", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--dask", type=int, default=0, metavar="WORKERS", help="run on a LocalCluster of this many processes")
    ap.add_argument("--out", default="campaign.png")
    a = ap.parse_args()

    t0 = time.perf_counter()
    if a.dask:
        from dask.distributed import Client, LocalCluster

        import colift.dask

        with LocalCluster(n_workers=a.dask, processes=True, threads_per_worker=1, dashboard_address=":0") as cluster:
            with Client(cluster) as client:
                table = colift.dask.montecarlo(client, a.scenario, a.samples, a.seed)
        where = f"a Dask LocalCluster of {a.dask} processes"
    else:
        table = colift.montecarlo(a.scenario, a.samples, seed=a.seed)
        where = "this process"
    elapsed = time.perf_counter() - t0
    print(f"{table.name}: {a.samples} samples x {len(table.runs)} runs on {where} in {elapsed:.1f} s")

    # The first samples again in one process: the same rows, bit for bit.
    head = colift.montecarlo(a.scenario, a.samples, seed=a.seed, stop=min(a.samples, 3), jobs=1)
    same = head.csv_rows() == table.csv_rows()[: len(head)]
    print(f"first {head.stop} samples identical to a single-process run: {same}")

    df = table.to_dataframe()
    for label, g in df.groupby("run", sort=False):
        k, n = int(g["fell"].sum()), len(g)
        lo, hi = wilson(k, n)
        peak = g["peak_abs_x_m"]
        print(
            f"{label}: P(ball leaves the beam) = {k}/{n} = {k / n:.3f} [{lo:.3f}, {hi:.3f}]; "
            f"peak |x| median {peak.median():.3f} m, 95th percentile {peak.quantile(0.95):.3f} m"
        )

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    if table.parameters:
        # The drawn parameter most correlated with the peak |x| of the first run.
        g0 = df[df["run"] == table.runs[0]]
        corr = {p: abs(np.corrcoef(g0[p], g0["peak_abs_x_m"])[0, 1]) for p in table.parameters if g0[p].std() > 0}
        param = max(corr, key=lambda p: np.nan_to_num(corr[p])) if corr else table.parameters[0]
        for label in table.runs:
            g = df[df["run"] == label]
            ax.scatter(g[param], g["peak_abs_x_m"], s=12, label=label)
        ax.set_xlabel(param)
    else:
        for label in table.runs:
            g = df[df["run"] == label]
            ax.scatter(g["sample"], g["peak_abs_x_m"], s=12, label=label)
        ax.set_xlabel("sample")
    ax.axhline(table.half_length, color="k", lw=0.8, ls="--", label="beam end L")
    ax.set_ylabel("peak |x|, m")
    ax.set_title(f"{table.name}, seed {a.seed}, {a.samples} samples")
    ax.legend()
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
