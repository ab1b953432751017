"""State estimation: sensor sets, the observability report, the minimal sensor sets and
Kalman filters (``colift::estimate``).

A :class:`SensorSet` names what each drone measures (``altitude1``, ``climb_rate2``,
``cable_angle1``, ``ball_camera``) with its noise; it gives ``C`` (rows ``e_j'`` of the
state read) and ``R = diag(sigma^2)``. :func:`observability` reports the rank of
``O = [C; CA; ..; C A^(n-1)]``, the unobservable directions named by state, the modes of
``A`` on them (detectable when all are strictly stable), the Gramian
``W_H = sum_{k<H} (A^k)' C' R^-1 C A^k`` and what each drone's own sensors observe.
:class:`SteadyStateKalman` solves the filter Riccati equation as colift's DARE on the dual
problem ``(A', C', Q_w, R)``: ``P`` is the prior covariance, ``L = P C' (C P C' + R)^-1``
the (current-estimate) gain; python-control's ``dlqe(A, I, C, Q_w, R)`` returns the same
``P`` and the predictor gain ``A L``. :class:`TimeVaryingKalman` updates row by row with a
mask of valid rows (multi-rate sensors, dropouts).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from . import _colift

__all__ = [
    "Direction",
    "Unobservable",
    "Gramian",
    "LocalObservability",
    "ObservabilityReport",
    "observability",
    "DEFAULT_GRAMIAN_HORIZON",
]

#: Gramian horizon of :func:`observability` unless given, samples (5 s at Ts = 0.2 s).
DEFAULT_GRAMIAN_HORIZON = 25


@dataclass(frozen=True)
class Direction:
    """A unit vector of the state space (its largest entry positive) with its dominant
    states (entries at least 10 % of the largest) named, by decreasing magnitude."""

    vector: np.ndarray
    dominant: List[Tuple[str, float]]
    #: ``0.707 z1 + 0.707 z2``.
    text: str

    def states(self) -> List[str]:
        """The dominant state names."""
        return [n for n, _ in self.dominant]

    def __str__(self) -> str:
        return self.text


@dataclass(frozen=True)
class Unobservable:
    """The unobservable part of a sensor set."""

    #: Rank of the observability matrix.
    rank: int
    #: Basis of the unobservable subspace (reduced echelon form, so each reads as states).
    directions: List[Direction]
    #: Eigenvalues of ``A`` on that subspace.
    modes: np.ndarray
    #: Every unobservable mode strictly inside the unit circle: a Kalman filter exists.
    detectable: bool

    @property
    def observable(self) -> bool:
        """Full rank."""
        return not self.directions


@dataclass(frozen=True)
class Gramian:
    """The observability Gramian over ``horizon`` samples."""

    horizon: int
    max_eigenvalue: float
    min_eigenvalue: float
    #: ``max / min``; None when singular to working precision (not observable).
    condition: Optional[float]
    #: The eigenvector of the smallest eigenvalue: the least observable direction.
    weakest: Direction


@dataclass(frozen=True)
class LocalObservability:
    """What one drone's own sensors observe."""

    drone: int
    sensors: List[str]
    unobservable: Unobservable


@dataclass(frozen=True)
class ObservabilityReport:
    """:func:`observability`'s result."""

    n_states: int
    sensors: List[str]
    #: All sensors together.
    team: Unobservable
    gramian: Gramian
    #: Per drone, 1..n.
    per_drone: List[LocalObservability]

    @property
    def observable(self) -> bool:
        """The team observes every state."""
        return self.team.observable

    @property
    def detectable(self) -> bool:
        """A Kalman filter of the team's sensors exists."""
        return self.team.detectable


def _direction(d: Dict[str, Any]) -> Direction:
    return Direction(vector=d["vector"], dominant=[(n, float(v)) for n, v in d["dominant"]], text=d["text"])


def _unobservable(d: Dict[str, Any]) -> Unobservable:
    return Unobservable(
        rank=d["rank"],
        directions=[_direction(x) for x in d["directions"]],
        modes=np.array([complex(re, im) for re, im in d["modes"]], dtype=np.complex128),
        detectable=d["detectable"],
    )


def observability(sys: Any, sensors: Any, horizon: int = DEFAULT_GRAMIAN_HORIZON) -> ObservabilityReport:
    """The observability of ``sensors`` (a :class:`colift.SensorSet`) on ``sys`` (a
    :class:`colift.DiscreteSystem`; its ``A`` only): the team's rank, unobservable
    directions and modes, the Gramian over ``horizon`` samples (1 to 10000) and, per drone,
    what its own sensors observe (the ball camera counts for the drone carrying it)."""
    d = _colift.observability_raw(sys, sensors, horizon)
    g = d["gramian"]
    return ObservabilityReport(
        n_states=d["n_states"],
        sensors=d["sensors"],
        team=_unobservable(d["team"]),
        gramian=Gramian(
            horizon=g["horizon"],
            max_eigenvalue=g["max_eigenvalue"],
            min_eigenvalue=g["min_eigenvalue"],
            condition=g["condition"],
            weakest=_direction(g["weakest"]),
        ),
        per_drone=[
            LocalObservability(drone=p["drone"], sensors=p["sensors"], unobservable=_unobservable(p["unobservable"]))
            for p in d["per_drone"]
        ],
    )
