"""Monte Carlo campaigns from Python: :func:`montecarlo` runs a range of samples on the
Rust engine (the GIL released) and returns the per-sample table, :class:`SampleTable`,
with the columns and values of the CLI's ``samples.csv``.

Sample ``i`` of a campaign seeded ``s`` depends only on ``(s, i)``: it draws its plant
parameters from the random stream ``(s, i, "params")`` and its turbulence, lift noise and
measurement noise from the streams ``(s, i, name)`` that :attr:`SampleTable.streams` lists.
So the table of samples ``0..N`` equals the concatenation of the tables of any split of
``0..N`` into ranges, run anywhere (this is what :mod:`colift.dask` relies on), and equals
``colift montecarlo SCENARIO --samples N --seed s``'s ``samples.csv``.
"""

from __future__ import annotations

import numbers
import os
from dataclasses import dataclass, field
from typing import Any, Dict, Iterator, List, Optional, Sequence, Union

import numpy as np

from . import _colift
from ._errors import ColiftValueError

__all__ = ["montecarlo", "SampleTable", "CAMPAIGNS", "SERIES_SAMPLES"]

#: Names of the built-in campaigns (``colift montecarlo --help`` lists the same).
CAMPAIGNS: List[str] = list(_colift.CAMPAIGNS)

ScenarioLike = Union[str, "os.PathLike[str]", Dict[str, Any]]


@dataclass
class SampleTable:
    """The per-(sample, run) table of a campaign: one row per sample and run, in sample
    order, then run order, as the CLI's ``samples.csv``.

    :attr:`columns` maps each column name of ``samples.csv`` (:attr:`header`, in order) to
    a numpy array: ``sample`` (int64), ``run`` (str objects), one float64 column per
    uncertain parameter (its dotted key, as drawn), one float64 column per metric (a
    missing value, such as the first crossing of a ball that stayed, is NaN where the CSV
    cell is empty) and ``stop`` (str objects, None where the CSV cell is empty).
    """

    #: Campaign (scenario) name.
    name: str
    #: Campaign seed.
    seed: int
    #: The campaign's number of samples, and the range this table holds.
    samples: int
    start: int
    stop: int
    #: Run labels, in run order.
    runs: List[str]
    #: The uncertain parameters' dotted keys (their columns, in order).
    parameters: List[str]
    #: The metric columns, in order, and their meanings.
    metrics: List[str]
    metric_docs: Dict[str, str]
    #: Random streams a sample uses (each opened at ``(seed, sample)``).
    streams: List[str]
    #: Column name -> array.
    columns: Dict[str, np.ndarray] = field(repr=False)
    description: str = field(default="", repr=False)
    #: Half the beam length ``L`` of the nominal scenario, m.
    half_length: float = field(default=1.0, repr=False)
    #: With ``series=True``: the time series of the samples below :data:`SERIES_SAMPLES`
    #: (the CLI's ``series.csv``): ``sample``, ``run``, ``k``, ``t`` (s), ``x``,
    #: ``z1``, .., ``zn`` (m), one row per sample, run and control step.
    series: Optional[Dict[str, np.ndarray]] = field(default=None, repr=False)

    def series_dataframe(self) -> "Any":
        """:attr:`series` as a pandas DataFrame with ``series.csv``'s columns (needs pandas
        and ``series=True``)."""
        if self.series is None:
            raise ColiftValueError(
                "no time series: run the campaign with series=True",
                key="series",
                value=None,
                allowed="a table of montecarlo(..., series=True)",
            )
        import pandas as pd

        return pd.DataFrame(self.series)

    @property
    def header(self) -> List[str]:
        """The column names of ``samples.csv``, in order."""
        return ["sample", "run", *self.parameters, *self.metrics, "stop"]

    def __len__(self) -> int:
        return int(len(self.columns["sample"]))

    def __getitem__(self, column: str) -> np.ndarray:
        try:
            return self.columns[column]
        except KeyError:
            raise ColiftValueError(
                f"no column `{column}`; columns: {', '.join(self.header)}",
                key="column",
                value=column,
                allowed=", ".join(self.header),
            ) from None

    def __iter__(self) -> Iterator[str]:
        return iter(self.header)

    def run(self, label: str) -> "SampleTable":
        """The rows of one run (``"mpc"``, ``"lqr-sat"``, ..)."""
        if label not in self.runs:
            raise ColiftValueError(
                f"no run `{label}`; runs: {', '.join(self.runs)}",
                key="label",
                value=label,
                allowed=", ".join(self.runs),
            )
        keep = self.columns["run"] == label
        return self._select(keep, runs=[label])

    def _select(self, keep: np.ndarray, **changes: Any) -> "SampleTable":
        cols = {k: v[keep] for k, v in self.columns.items()}
        fields = {f: getattr(self, f) for f in self.__dataclass_fields__}
        series = self.series
        if series is not None and "runs" in changes:
            k = np.isin(series["run"], changes["runs"])
            series = {n: v[k] for n, v in series.items()}
        fields.update(changes, columns=cols, series=series)
        return SampleTable(**fields)

    def csv_rows(self) -> List[List[Any]]:
        """The rows of ``samples.csv`` as Python values (None where the cell is empty)."""
        out = []
        names = self.header
        cols = [self.columns[n] for n in names]
        floats = set(self.parameters) | set(self.metrics)
        for j in range(len(self)):
            row: List[Any] = []
            for n, c in zip(names, cols):
                v = c[j]
                if n in floats:
                    row.append(None if np.isnan(v) else float(v))
                elif n == "sample":
                    row.append(int(v))
                else:
                    row.append(v)
            out.append(row)
        return out

    def to_dataframe(self) -> "Any":
        """The table as a pandas DataFrame with ``samples.csv``'s columns (needs pandas);
        missing metrics are NaN, a missing ``stop`` is None."""
        try:
            import pandas as pd
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("SampleTable.to_dataframe() needs pandas: pip install pandas") from e
        return pd.DataFrame({n: self.columns[n] for n in self.header}, columns=self.header)

    @property
    def df(self) -> "Any":
        """:meth:`to_dataframe`."""
        return self.to_dataframe()

    def equals(self, other: "SampleTable") -> bool:
        """Same campaign, range and every cell bit for bit (NaN equal to NaN)."""
        if self.header != other.header or len(self) != len(other):
            return False
        if (self.name, self.seed, self.start, self.stop, self.runs) != (
            other.name,
            other.seed,
            other.start,
            other.stop,
            other.runs,
        ):
            return False
        for n in self.header:
            a, b = self.columns[n], other.columns[n]
            if a.dtype.kind == "f":
                # Bit for bit: compare the bytes (NaN == NaN, -0.0 != 0.0).
                if a.tobytes() != b.tobytes():
                    return False
            elif list(a) != list(b):
                return False
        return True

    @staticmethod
    def concat(tables: Sequence["SampleTable"]) -> "SampleTable":
        """Tables of one campaign over adjacent ranges (in order) as one table."""
        if not tables:
            raise ColiftValueError("concat: no tables", key="tables", value=0, allowed="at least one table")
        first = tables[0]
        for prev, t in zip(tables, tables[1:]):
            if (t.name, t.seed, t.samples, t.header, t.runs) != (
                first.name,
                first.seed,
                first.samples,
                first.header,
                first.runs,
            ):
                raise ColiftValueError(
                    "concat: the tables are not of one campaign (name, seed, samples, columns)",
                    key="tables",
                )
            if t.start != prev.stop:
                raise ColiftValueError(
                    f"concat: ranges {prev.start}..{prev.stop} and {t.start}..{t.stop} are not adjacent",
                    key="tables",
                    value=(prev.stop, t.start),
                    allowed="adjacent ranges in increasing order",
                )
        cols = {n: np.concatenate([t.columns[n] for t in tables]) for n in first.header}
        series = None
        if all(t.series is not None for t in tables):
            series = {n: np.concatenate([t.series[n] for t in tables]) for n in first.series}
        fields = {f: getattr(first, f) for f in first.__dataclass_fields__}
        fields.update(start=first.start, stop=tables[-1].stop, columns=cols, series=series)
        return SampleTable(**fields)


def _int(name: str, v: Any, low: int, high: int) -> int:
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise ColiftValueError(
            f"`{name}` = {v!r}: must be an integer from {low} to {high}",
            key=name,
            value=v,
            allowed=f"an integer from {low} to {high}",
        )
    v = int(v)
    if not low <= v <= high:
        raise ColiftValueError(
            f"`{name}` = {v}: allowed from {low} to {high}",
            key=name,
            value=v,
            allowed=f"from {low} to {high}",
        )
    return v


#: Most samples of one campaign.
MAX_SAMPLES = 1 << 40

#: Samples whose time series ``series=True`` keeps (the first ones, as the CLI).
SERIES_SAMPLES = 200


def montecarlo(
    scenario: ScenarioLike,
    samples: int,
    *,
    seed: int = 1,
    jobs: Optional[int] = None,
    start: int = 0,
    stop: Optional[int] = None,
    allow_large: bool = False,
    series: bool = False,
) -> SampleTable:
    """Run samples ``start..stop`` (default ``0..samples``) of a Monte Carlo campaign, as
    ``colift montecarlo SCENARIO --samples N --seed S --jobs J`` does, and return the
    per-(sample, run) table (:class:`SampleTable`: numpy columns, ``.to_dataframe()``).

    ``scenario`` is a built-in campaign (:data:`CAMPAIGNS`: ``"fig5-uncertain"``,
    ``"fig5-spread-10"``, ``"fig5-turbulence-severe"``, ..), a built-in scenario (``"fig5"``:
    nothing drawn), a path to a scenario file with distributions (``str`` or
    ``os.PathLike``), TOML text (a ``str`` holding ``=`` or a newline) or a dict with the
    same keys (a distribution is a dict, ``{"dist": "uniform", "low": 9, "high": 11}``).
    ``jobs`` worker threads (default: the cores available); the table is the same for any
    ``jobs`` and any split into ranges. ``allow_large`` lifts the work limits (the CLI's
    ``--allow-large``). ``series=True`` also keeps the time series (ball and altitudes at
    every step) of the samples below :data:`SERIES_SAMPLES`, as the CLI's ``series.csv``
    (:attr:`SampleTable.series`). The samples run with the GIL released; Ctrl-C stops the campaign
    between samples (``KeyboardInterrupt``).

    Raises :class:`ColiftValueError` for a bad argument or a scenario that does not validate
    (``.key`` is the argument or the dotted key at fault; a file's message has its
    ``file:line:column``), ``FileNotFoundError`` for a path that does not exist,
    ``TypeError`` for another type of scenario.
    """
    samples = _int("samples", samples, 1, MAX_SAMPLES)
    seed = _int("seed", seed, 0, 2**64 - 1)
    start = _int("start", start, 0, samples)
    stop = samples if stop is None else _int("stop", stop, start, samples)
    if jobs is not None:
        jobs = _int("jobs", jobs, 1, 1024)
    raw = _colift.montecarlo_raw(
        scenario,
        samples,
        seed=seed,
        jobs=jobs,
        start=start,
        stop=stop,
        allow_large=bool(allow_large),
        series=bool(series),
    )
    ser = raw.get("series")
    if ser is not None:
        ser = dict(ser)
        ser["run"] = np.array(ser["run"], dtype=object)
    columns: Dict[str, np.ndarray] = {"sample": raw["sample"], "run": np.array(raw["run"], dtype=object)}
    columns.update(raw["param_columns"])
    columns.update(raw["metric_columns"])
    columns["stop"] = np.array(raw["stop_reason"], dtype=object)
    return SampleTable(
        name=raw["name"],
        seed=raw["seed"],
        samples=raw["samples"],
        start=raw["start"],
        stop=raw["stop"],
        runs=raw["runs"],
        parameters=raw["parameters"],
        metrics=raw["metrics"],
        metric_docs=dict(zip(raw["metrics"], raw["metric_docs"])),
        streams=raw["streams"],
        columns=columns,
        description=raw["description"],
        half_length=raw["half_length"],
        series=ser,
    )
