"""Speed of Monte Carlo campaigns from Python: ``colift.montecarlo`` on 1 and 2 threads and
``colift.dask.montecarlo`` on a LocalCluster of 2 worker processes, in samples per second
(wall time; the minimum of ``--repeat`` runs), with the tables checked identical.

    python python/bench/montecarlo_speed.py [--campaign fig5-uncertain] [--samples 8]
"""

from __future__ import annotations

import argparse
import os
import time

import colift


def best(f, repeat):
    """The least wall time of ``repeat`` calls, that call's CPU time (this process, every
    thread), and the result."""
    runs, out = [], None
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        out = f()
        runs.append((time.perf_counter() - t0, time.process_time() - c0))
    wall, cpu = min(runs)
    return wall, cpu, out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--campaign", default="fig5-uncertain")
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--no-dask", action="store_true")
    a = ap.parse_args()
    n = a.samples
    t1, c1, one = best(lambda: colift.montecarlo(a.campaign, n, seed=a.seed, jobs=1), a.repeat)
    print(f"{a.campaign}, {n} samples x {len(one.runs)} runs")
    print(f"colift.montecarlo jobs=1: {t1:.3f} s wall, {n / t1:.2f} samples/s, {c1 / n:.3f} s CPU per sample")
    t2, c2, two = best(lambda: colift.montecarlo(a.campaign, n, seed=a.seed, jobs=2), a.repeat)
    assert two.equals(one)
    print(
        f"colift.montecarlo jobs=2: {t2:.3f} s wall, {n / t2:.2f} samples/s, {c2 / n:.3f} s CPU per sample (identical table)"
    )
    if not a.no_dask:
        from dask.distributed import Client, LocalCluster

        t0 = time.perf_counter()
        with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0") as cluster:
            with Client(cluster) as client:
                start = time.perf_counter() - t0
                td, _, d = best(lambda: colift.dask.montecarlo(client, a.campaign, n, a.seed), a.repeat)
        assert d.equals(one)
        print(
            f"colift.dask.montecarlo, LocalCluster of 2 processes: {td:.3f} s, {n / td:.2f} samples/s "
            f"(identical table; the cluster took {start:.1f} s to start)"
        )
    print(f"load average: {' '.join(open('/proc/loadavg').read().split()[:3])}" if os.path.exists("/proc/loadavg") else "")


if __name__ == "__main__":
    import colift.dask  # noqa: F401

    main()
