"""Results of :func:`colift.simulate`: per-run numpy arrays, a pandas DataFrame shaped like
the command line's CSV, and the typed outcome (stop reason, crossings, notes)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Iterator, List, Optional, Tuple, Union
import os

import numpy as np

from . import _colift

__all__ = [
    "simulate",
    "Simulation",
    "RunResult",
    "StopReason",
    "Crossing",
    "Note",
    "Peak",
    "CSV_STEP_COLUMNS",
]

#: The columns after the states, inputs and altitude references in the CLI's CSV.
CSV_STEP_COLUMNS = ("status", "iterations", "predicted_violation", "hard_feasible", "k")


@dataclass(frozen=True)
class StopReason:
    """Why a run stopped before its duration."""

    #: ``"diverged"``, ``"plant_failed"`` or ``"inconsistent"``.
    kind: str
    #: Sample time the reason refers to, s.
    t: float
    #: The text of the CLI's tables (``t = 20 s: diverged: x = 1.2e6 (beyond 1e6)``).
    message: str
    #: Diverged: the state index, its name, its value and the bound it passed.
    state: Optional[int] = None
    name: Optional[str] = None
    value: Optional[float] = None
    bound: Optional[float] = None
    #: Plant failed / inconsistent: the plant's error.
    error: Optional[str] = None

    def __str__(self) -> str:
        return self.message


@dataclass(frozen=True)
class Crossing:
    """The ball leaving the beam: ``|x|`` crossing ``L`` outward at ``t`` (interpolated);
    ``side`` is ``+1`` past drone 2's end, ``-1`` past drone 1's end."""

    t: float
    side: int


@dataclass(frozen=True)
class Note:
    """What the plant changed to make a given state consistent (the start or an event)."""

    t: float
    at_start: bool
    change: str

    def __str__(self) -> str:
        return f"t = {self.t:g} s: {self.change}"


@dataclass(frozen=True)
class Peak:
    """Largest ``|x|`` of the ball seen, and when."""

    t: float
    value: float


@dataclass
class RunResult:
    """One closed-loop run. Arrays have one row per control step ``k`` (at ``t = k Ts``,
    the grid value the CSV prints); states and references are in state order
    (``state_names``), inputs in ``input_names`` order."""

    label: str
    #: Sample times, s, shape (K,).
    t: np.ndarray
    #: Sample indices, shape (K,).
    k: np.ndarray
    #: States read by the controller (after events), shape (K, n).
    x: np.ndarray
    #: Inputs applied over each hold, N, shape (K, m).
    u: np.ndarray
    #: References in force, shape (K, n).
    x_ref: np.ndarray
    #: Step status per sample (``"solved"``, ``"max_iterations"``, ``"infeasible"``, ..).
    status: List[str]
    #: Solver iterations per step, shape (K,).
    iterations: np.ndarray
    #: Largest predicted violation of a soft bound per step, shape (K,).
    predicted_violation: np.ndarray
    #: Whether the hard problem was feasible: 1, 0, or -1 when not checked, shape (K,).
    hard_feasible: np.ndarray
    #: Wall time of each controller step, ns, shape (K,).
    step_ns: np.ndarray
    #: The last state the plant accepted, and its time (s) and sample index (None: inside
    #: a hold, where the plant failed).
    final_state: np.ndarray
    final_time: float
    final_sample: Optional[int]
    #: Every outward crossing of ``|x| = L``.
    crossings: List[Crossing]
    peak_ball: Peak
    notes: List[Note]
    #: Why the run stopped early (None: it ran its duration).
    stopped: Optional[StopReason]
    state_names: List[str] = field(repr=False, default_factory=list)
    input_names: List[str] = field(repr=False, default_factory=list)
    _reading_order: List[Tuple[str, int]] = field(repr=False, default_factory=list)
    _altitudes: List[int] = field(repr=False, default_factory=list)
    _end_row: bool = field(repr=False, default=False)

    def state(self, name: str) -> np.ndarray:
        """The column of state ``name`` (``"x"``, ``"z1"``, ``"phi2_dot"``, ..)."""
        try:
            return self.x[:, self.state_names.index(name)]
        except ValueError:
            from ._errors import ColiftValueError

            raise ColiftValueError(
                f"no state `{name}`; states: {', '.join(self.state_names)}",
                key="name",
                value=name,
                allowed=", ".join(self.state_names),
            ) from None

    def csv_columns(self) -> List[str]:
        """The column names of the CLI's CSV for this run."""
        return (
            ["t"]
            + [n for n, _ in self._reading_order]
            + list(self.input_names)
            + [f"z{i + 1}_ref" for i in range(len(self._altitudes))]
            + list(CSV_STEP_COLUMNS)
        )

    def csv_rows(self) -> List[List[Any]]:
        """The rows of the CLI's CSV as Python values (None where the CSV cell is empty):
        one per step, then the last accepted state when it is newer than the last step."""
        order = [i for _, i in self._reading_order]
        rows: List[List[Any]] = []
        for j in range(len(self.t)):
            rows.append(
                [float(self.t[j])]
                + [float(v) for v in self.x[j, order]]
                + [float(v) for v in self.u[j]]
                + [float(self.x_ref[j, i]) for i in self._altitudes]
                + [
                    self.status[j],
                    int(self.iterations[j]),
                    float(self.predicted_violation[j]),
                    None if self.hard_feasible[j] < 0 else int(self.hard_feasible[j]),
                    int(self.k[j]),
                ]
            )
        if self._end_row:
            last_ref = self.x_ref[-1] if len(self.t) else np.zeros(len(self.state_names))
            rows.append(
                [float(self.final_time)]
                + [float(v) for v in self.final_state[order]]
                + [None] * len(self.input_names)
                + [float(last_ref[i]) for i in self._altitudes]
                + [None, None, None, None, self.final_sample]
            )
        return rows

    def to_dataframe(self) -> "Any":
        """The run as a pandas DataFrame with the CLI CSV's columns and rows (needs pandas)."""
        try:
            import pandas as pd
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("RunResult.to_dataframe() needs pandas: pip install pandas") from e
        df = pd.DataFrame(self.csv_rows(), columns=self.csv_columns())
        for c in ("iterations", "hard_feasible", "k"):
            df[c] = df[c].astype("Int64")
        return df

    @property
    def df(self) -> "Any":
        """:meth:`to_dataframe`."""
        return self.to_dataframe()


@dataclass
class Simulation:
    """Every run of a scenario, by label (``sim["mpc"]``), in run order (``sim.runs``)."""

    name: str
    description: str
    plant: str
    design: str
    ts: float
    duration: float
    half_length: float
    state_names: List[str]
    input_names: List[str]
    runs: List[RunResult]

    @property
    def labels(self) -> List[str]:
        """Run labels in run order."""
        return [r.label for r in self.runs]

    def __getitem__(self, label: str) -> RunResult:
        for r in self.runs:
            if r.label == label:
                return r
        raise KeyError(f"no run `{label}`; runs: {', '.join(self.labels)}")

    def __iter__(self) -> Iterator[RunResult]:
        return iter(self.runs)

    def __len__(self) -> int:
        return len(self.runs)

    def to_dataframe(self) -> "Any":
        """All runs in one DataFrame, a ``run`` column first (needs pandas)."""
        import pandas as pd

        frames = []
        for r in self.runs:
            df = r.to_dataframe()
            df.insert(0, "run", r.label)
            frames.append(df)
        return pd.concat(frames, ignore_index=True)


def _run(d: Dict[str, Any], top: Dict[str, Any]) -> RunResult:
    stopped = d["stopped"]
    return RunResult(
        label=d["label"],
        t=d["t"],
        k=d["k"],
        x=d["x"],
        u=d["u"],
        x_ref=d["x_ref"],
        status=d["status"],
        iterations=d["iterations"],
        predicted_violation=d["predicted_violation"],
        hard_feasible=d["hard_feasible"],
        step_ns=d["step_ns"],
        final_state=d["final_state"],
        final_time=d["final_time"],
        final_sample=d["final_sample"],
        crossings=[Crossing(t, s) for t, s in d["crossings"]],
        peak_ball=Peak(*d["peak_ball"]),
        notes=[Note(*n) for n in d["notes"]],
        stopped=None if stopped is None else StopReason(**stopped),
        state_names=top["state_names"],
        input_names=top["input_names"],
        _reading_order=[tuple(p) for p in top["reading_order"]],
        _altitudes=top["altitudes"],
        _end_row=d["end_row"],
    )


ScenarioLike = Union[str, "os.PathLike[str]", Dict[str, Any]]


def simulate(
    scenario: ScenarioLike,
    *,
    plant: Optional[str] = None,
    design: Optional[str] = None,
    ts: Optional[float] = None,
    ball: Optional[str] = None,
    allow_large: bool = False,
) -> Simulation:
    """Run every run of a scenario, as ``colift simulate`` does.

    ``scenario`` is a built-in name (``"fig3"``, ``"fig4"``, ``"fig5"``), a path to a
    scenario file (``str`` or ``os.PathLike``), TOML text (a ``str`` holding ``=`` or a
    newline) or a dict with the same keys as a file (``None`` values are left out).
    ``plant`` (``"discrete"``, ``"paper-linear"``, ``"paper-nonlinear"``, ``"exact"``),
    ``design`` (``"paper"``, ``"exact"``), ``ts`` and ``ball`` (``"sliding"``,
    ``"rolling"``) override the scenario's, as the CLI's flags do; ``allow_large`` lifts
    the work limits. The runs go with the GIL released.

    Raises :class:`ColiftValueError` for a scenario that does not validate (``.key`` is
    the dotted key at fault; a file's message has its ``file:line:column``),
    ``FileNotFoundError`` for a path that does not exist, ``TypeError`` for another type.
    """
    raw = _colift.simulate_raw(
        scenario, plant=plant, design=design, ts=ts, ball=ball, allow_large=allow_large
    )
    return Simulation(
        name=raw["name"],
        description=raw["description"],
        plant=raw["plant"],
        design=raw["design"],
        ts=raw["ts"],
        duration=raw["duration"],
        half_length=raw["half_length"],
        state_names=raw["state_names"],
        input_names=raw["input_names"],
        runs=[_run(r, raw) for r in raw["runs"]],
    )
