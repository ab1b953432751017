"""colift: modelling, control and simulation of drones that carry a load together.

The Rust library behind the ``colift`` command line, with numpy arrays in and out and the
names python-control uses::

    import numpy as np
    import colift

    sys = colift.c2d(colift.paper_linear(), 0.2)          # the study's model, ZOH at 0.2 s
    K, S, E = colift.dlqr(sys, np.eye(10), 0.004 * np.eye(2))
    mpc = (colift.MpcBuilder(sys, 12)
           .weights(np.eye(10), 0.004 * np.eye(2))
           .input_bounds([-35, -35], [30, 30])
           .state_bound(5, -1.0, 1.0, l1=100.0)             # the ball, soft
           .build())
    u, info = mpc.step(x, x_ref)
    sim = colift.simulate("fig5")                         # or a path, TOML text, a dict
    sim["mpc"].x, sim["mpc"].to_dataframe()
    table = colift.montecarlo("fig5-uncertain", samples=100, seed=1)   # samples.csv's table
    table["fell"], table.to_dataframe()
    kf = colift.SteadyStateKalman(sys, colift.SensorSet.full(2), 1e-4 * np.eye(10))
    colift.observability(sys, colift.SensorSet(2, {"ball_camera": 0.01})).team.directions
    sparse = colift.MpcBuilder(sys, 50).weights(np.eye(10), 0.004 * np.eye(2)).build_sparse()
    dmpc = colift.Dmpc(sys, "admm", iterations=50)          # a controller on every drone
    u, stats = dmpc.step(x, x_ref)                          # stats.messages, .fallbacks
    ofm = colift.OffsetFreeMpc(colift.DisturbanceModel.load_and_bias(), sensors, Q_x, Q_d)
    u, info = ofm.step(y, x_ref)                            # info.d_hat, info.x_s, info.u_s
    ekf = colift.ExtendedKalman(colift.Model(), 0.2, sensors, Q_w, load_cells={1: 0.5})

On a Dask cluster: ``colift.dask.montecarlo(client, "fig5-uncertain", 10_000, seed=1)``
(:mod:`colift.dask`, the optional extra ``pip install "./python[dask]"``).

Errors are :class:`ColiftValueError` (a ``ValueError`` with ``.key``, ``.value``,
``.allowed``) and :class:`ColiftNumericalError`.
"""

from ._errors import ColiftError, ColiftNumericalError, ColiftValueError
from ._colift import (
    BUILTINS,
    ConsensusKalman,
    ContinuousSystem,
    DisturbanceModel,
    Dmpc,
    DmpcInfo,
    DmpcStats,
    ExtendedKalman,
    OffsetFreeInfo,
    OffsetFreeMpc,
    Plant,
    SparseMpc,
    SensorSet,
    SteadyStateKalman,
    TimeVaryingKalman,
    UpdateInfo,
    minimal_sensor_sets,
    DareResult,
    DiscreteSystem,
    LqrResult,
    Model,
    Mpc,
    MpcBuilder,
    Params,
    StepInfo,
    c2d,
    ctrb,
    dare,
    dlqr,
    input_names,
    obsv,
    paper_linear,
    state_names,
)
from ._simulation import Crossing, Note, Peak, RunResult, Simulation, StopReason, simulate
from ._montecarlo import CAMPAIGNS, SampleTable, montecarlo
from ._estimate import (
    Direction,
    Gramian,
    LocalObservability,
    ObservabilityReport,
    Unobservable,
    observability,
)

__version__ = "0.1.0"

__all__ = [
    "BUILTINS",
    "CAMPAIGNS",
    "Direction",
    "Gramian",
    "LocalObservability",
    "ObservabilityReport",
    "SampleTable",
    "SensorSet",
    "SteadyStateKalman",
    "TimeVaryingKalman",
    "Unobservable",
    "UpdateInfo",
    "minimal_sensor_sets",
    "montecarlo",
    "observability",
    "ColiftError",
    "ColiftNumericalError",
    "ColiftValueError",
    "ConsensusKalman",
    "ContinuousSystem",
    "DisturbanceModel",
    "Dmpc",
    "DmpcInfo",
    "DmpcStats",
    "ExtendedKalman",
    "OffsetFreeInfo",
    "OffsetFreeMpc",
    "Plant",
    "SparseMpc",
    "Crossing",
    "DareResult",
    "DiscreteSystem",
    "LqrResult",
    "Model",
    "Mpc",
    "MpcBuilder",
    "Note",
    "Params",
    "Peak",
    "RunResult",
    "Simulation",
    "StepInfo",
    "StopReason",
    "c2d",
    "ctrb",
    "dare",
    "dlqr",
    "input_names",
    "obsv",
    "paper_linear",
    "simulate",
    "state_names",
]
