"""Monte Carlo campaigns on a Dask cluster: :func:`montecarlo` splits the sample range into
tasks, each running :func:`colift.montecarlo` for its index range on a worker, and
concatenates the tables in index order.

The result equals the single-process campaign (and the CLI's ``samples.csv``) bit for bit:
sample ``i`` of a campaign seeded ``s`` draws from the random streams ``(s, i, name)``
only, so where and in which chunk it runs does not matter. Needs the optional extra
(``pip install "./python[dask]"``: ``dask`` and ``distributed``); every worker needs
``colift`` installed (the same version), no shared file system (a scenario file is read
once, here, and its text is sent).

On one machine::

    from dask.distributed import Client, LocalCluster
    import colift.dask

    with LocalCluster(n_workers=4, threads_per_worker=1) as cluster, Client(cluster) as client:
        table = colift.dask.montecarlo(client, "fig5-uncertain", samples=10_000, seed=1)
    table.to_dataframe()

The same code on a Slurm cluster (``pip install dask-jobqueue``): each Slurm job is a
Dask worker; only the cluster object changes::

    from dask_jobqueue import SLURMCluster
    cluster = SLURMCluster(cores=1, processes=1, memory="2GB", walltime="01:00:00",
                           queue="normal", python="/path/to/env/bin/python")
    cluster.scale(jobs=64)            # or cluster.adapt(minimum_jobs=0, maximum_jobs=256)
    client = Client(cluster)
    table = colift.dask.montecarlo(client, "fig5-uncertain", samples=100_000, seed=1)

On Kubernetes (``pip install dask-kubernetes``, the Dask operator installed in the
cluster, workers from an image with ``colift`` installed)::

    from dask_kubernetes.operator import KubeCluster
    cluster = KubeCluster(name="colift", image="<an image with colift installed>", n_workers=32)
    client = Client(cluster)
    table = colift.dask.montecarlo(client, "fig5-uncertain", samples=100_000, seed=1)

A worker's task runs ``jobs`` threads (default 1: one per Dask worker thread, so give the
workers ``threads_per_worker=1`` and as many workers as cores, or raise ``jobs``).
"""

from __future__ import annotations

import math
import os
from typing import Any, List, Optional, Tuple

from ._colift import BUILTINS
from ._montecarlo import CAMPAIGNS, MAX_SAMPLES, SampleTable, ScenarioLike, _int, montecarlo as _local

__all__ = ["montecarlo", "chunks"]


def chunks(start: int, stop: int, chunk: int) -> List[Tuple[int, int]]:
    """``start..stop`` cut into ranges of ``chunk`` samples (the last one shorter)."""
    return [(a, min(a + chunk, stop)) for a in range(start, stop, chunk)]


def _portable(scenario: ScenarioLike) -> ScenarioLike:
    """A scenario a worker can load without this machine's files: a path becomes its text
    (built-in names, TOML text and dicts go as they are)."""
    if isinstance(scenario, os.PathLike):
        path = os.fspath(scenario)
    elif isinstance(scenario, str) and "\n" not in scenario and "=" not in scenario:
        path = scenario
        if path in CAMPAIGNS or path in BUILTINS or not os.path.isfile(path):
            return scenario  # a built-in name (as colift.montecarlo resolves it first)
    else:
        return scenario
    with open(path, encoding="utf-8") as f:
        return f.read()


def montecarlo(
    client: Any,
    scenario: ScenarioLike,
    samples: int,
    seed: int = 1,
    *,
    chunk: Optional[int] = None,
    start: int = 0,
    stop: Optional[int] = None,
    jobs: int = 1,
    allow_large: bool = False,
    series: bool = False,
) -> SampleTable:
    """Samples ``start..stop`` (default ``0..samples``) of a campaign on the Dask cluster
    of ``client`` (a ``distributed.Client``), in tasks of ``chunk`` samples (default: about
    four tasks per worker), each :func:`colift.montecarlo` of its range with ``jobs``
    threads; the tables are gathered and concatenated in index order (``series=True``: the
    time series too, as :func:`colift.montecarlo`).

    The arguments are checked here first (an empty range runs nothing but resolves the
    scenario and builds its controllers), so a bad scenario raises
    :class:`colift.ColiftValueError` with its ``file:line:column`` before any task starts.
    A task that fails re-raises its exception here (``ColiftValueError`` keeps ``.key``,
    ``.value`` and ``.allowed`` across processes).
    """
    samples = _int("samples", samples, 1, MAX_SAMPLES)
    seed = _int("seed", seed, 0, 2**64 - 1)
    start = _int("start", start, 0, samples)
    stop = samples if stop is None else _int("stop", stop, start, samples)
    jobs = _int("jobs", jobs, 1, 1024)
    # The local check: the scenario resolves, its controllers build, the work is allowed.
    _local(scenario, samples, seed=seed, jobs=1, start=start, stop=start, allow_large=allow_large)
    n = stop - start
    if chunk is None:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        chunk = max(1, math.ceil(n / (4 * workers)))
    else:
        chunk = _int("chunk", chunk, 1, MAX_SAMPLES)
    portable = _portable(scenario)
    ranges = chunks(start, stop, chunk)
    if not ranges:
        return _local(
            portable, samples, seed=seed, jobs=1, start=start, stop=stop, allow_large=allow_large, series=series
        )
    futures = [
        client.submit(
            _local,
            portable,
            samples,
            seed=seed,
            jobs=jobs,
            start=a,
            stop=b,
            allow_large=allow_large,
            series=series,
            key=f"colift-montecarlo-{seed}-{a}-{b}-{_token(portable, samples)}",
            pure=False,
        )
        for a, b in ranges
    ]
    tables = client.gather(futures)
    return SampleTable.concat(tables)


def _token(scenario: ScenarioLike, samples: int) -> str:
    """A short hash of the campaign, so that tasks of different campaigns get different keys."""
    import hashlib

    h = hashlib.sha256(repr((scenario, samples)).encode())
    return h.hexdigest()[:12]
