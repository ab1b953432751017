"""Type stubs of the Rust extension ``colift._colift`` (re-exported by ``colift``)."""

from typing import Any, Dict, Iterator, List, Literal, Optional, Sequence, Tuple, Union, overload
import os

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
F64 = npt.NDArray[np.float64]
C128 = npt.NDArray[np.complex128]

BUILTINS: List[str]

class Params:
    """Physical parameters (the study's Table I by default): masses kg, lengths m, damping
    1/s, gravity m/s^2. Validated: a value out of range raises ``ColiftValueError`` with
    ``.key`` (the field), ``.value`` and ``.allowed``."""

    def __init__(
        self,
        *,
        m_ball: float = 0.1,
        m_beam: float = 4.0,
        half_length: float = 1.0,
        m_drones: Optional[Sequence[float]] = None,
        cable: float = 1.0,
        damping: float = 0.5,
        gravity: float = 9.81,
    ) -> None: ...
    @staticmethod
    def study() -> "Params":
        """The study's Table I."""
    def replace(self, **changes: Any) -> "Params":
        """A copy with the given fields changed (validated)."""
    @property
    def m_ball(self) -> float:
        """Ball mass, kg."""
    @property
    def m_beam(self) -> float:
        """Beam mass, kg."""
    @property
    def half_length(self) -> float:
        """Half the beam length L, m."""
    @property
    def m_drones(self) -> List[float]:
        """Drone masses, kg."""
    @property
    def cable(self) -> float:
        """Cable length, m."""
    @property
    def damping(self) -> float:
        """Viscous damping on the cable angles, 1/s."""
    @property
    def gravity(self) -> float:
        """Gravity, m/s^2."""
    @property
    def n_drones(self) -> int:
        """Number of drones."""
    def hover_lift(self, i: int) -> float:
        """Lift of drone ``i`` at hover, N."""
    def to_dict(self) -> Dict[str, Any]:
        """The fields as a dict (a scenario's ``[params]`` table)."""

class ContinuousSystem:
    """``x' = A x + B u``, ``y = C x + D u`` (python-control's ``ss``); ``C = I``, ``D = 0``
    by default. Matrices are checked for shape, dtype and finiteness."""

    def __init__(self, A: ArrayLike, B: ArrayLike, C: Optional[ArrayLike] = None, D: Optional[ArrayLike] = None) -> None: ...
    @property
    def A(self) -> F64: ...
    @property
    def B(self) -> F64: ...
    @property
    def C(self) -> F64: ...
    @property
    def D(self) -> F64: ...
    @property
    def n_states(self) -> int: ...
    @property
    def n_inputs(self) -> int: ...
    @property
    def n_outputs(self) -> int: ...
    def poles(self) -> C128:
        """Eigenvalues of ``A``."""
    def controllability_rank(self) -> int:
        """Rank of ``[B, AB, .., A^(n-1) B]``."""
    def matrices(self) -> Tuple[F64, F64, F64, F64]:
        """``(A, B, C, D)``."""

class DiscreteSystem:
    """``x[k+1] = A x[k] + B u[k]``, ``y = C x + D u`` with sampling period ``ts``."""

    def __init__(self, A: ArrayLike, B: ArrayLike, ts: float, C: Optional[ArrayLike] = None, D: Optional[ArrayLike] = None) -> None: ...
    @property
    def A(self) -> F64: ...
    @property
    def B(self) -> F64: ...
    @property
    def C(self) -> F64: ...
    @property
    def D(self) -> F64: ...
    @property
    def ts(self) -> float:
        """Sampling period, s."""
    @property
    def dt(self) -> float:
        """Sampling period, s (python-control's name)."""
    @property
    def n_states(self) -> int: ...
    @property
    def n_inputs(self) -> int: ...
    @property
    def n_outputs(self) -> int: ...
    def poles(self) -> C128:
        """Eigenvalues of ``A``."""
    def controllability_rank(self) -> int: ...
    def matrices(self) -> Tuple[F64, F64, F64, F64]:
        """``(A, B, C, D)``."""

def c2d(sys: ContinuousSystem, ts: float) -> DiscreteSystem:
    """Zero-order-hold discretization: ``exp([[A, B], [0, 0]] ts) = [[Ad, Bd], [0, I]]``."""

def ctrb(A: ArrayLike, B: ArrayLike) -> F64:
    """Controllability matrix ``[B, AB, .., A^(n-1) B]``."""

def obsv(A: ArrayLike, C: ArrayLike) -> F64:
    """Observability matrix ``[C; CA; ..; C A^(n-1)]``."""

class DareResult:
    """Stabilizing DARE solution; unpacks as python-control's ``X, L, G``."""

    @property
    def X(self) -> F64:
        """The solution (also ``P``)."""
    @property
    def P(self) -> F64: ...
    @property
    def L(self) -> C128:
        """Closed-loop eigenvalues of ``A - B G``."""
    @property
    def G(self) -> F64:
        """Gain ``(R + B'XB)^-1 (B'XA + S')`` (also ``K``)."""
    @property
    def K(self) -> F64: ...
    residual: float
    spectral_radius: float
    iterations: int
    def __iter__(self) -> Iterator[Any]: ...
    def __len__(self) -> int: ...
    def __getitem__(self, i: int) -> Any: ...

class LqrResult:
    """A discrete LQR; unpacks as python-control's ``K, S, E``."""

    @property
    def K(self) -> F64:
        """Gain: ``u = -K (x - x_ref)``."""
    @property
    def S(self) -> F64:
        """Riccati solution (also ``P``)."""
    @property
    def P(self) -> F64: ...
    @property
    def E(self) -> C128:
        """Closed-loop poles, eigenvalues of ``A - B K``."""
    residual: float
    iterations: int
    def __iter__(self) -> Iterator[Any]: ...
    def __len__(self) -> int: ...
    def __getitem__(self, i: int) -> Any: ...

@overload
def dare(A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike, S: Optional[ArrayLike] = None) -> DareResult: ...
@overload
def dare(sys: DiscreteSystem, Q: ArrayLike, R: ArrayLike, S: Optional[ArrayLike] = None) -> DareResult: ...
def dare(*args: Any, S: Optional[ArrayLike] = None) -> DareResult:
    """Stabilizing solution of ``A'XA - X - (A'XB + S)(R + B'XB)^-1 (B'XA + S') + Q = 0``
    (structured doubling, Newton polish). Bad weights and problems without a stabilizing
    solution raise ``ColiftValueError``."""

@overload
def dlqr(A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike, S: Optional[ArrayLike] = None) -> LqrResult: ...
@overload
def dlqr(sys: DiscreteSystem, Q: ArrayLike, R: ArrayLike, S: Optional[ArrayLike] = None) -> LqrResult: ...
def dlqr(*args: Any, S: Optional[ArrayLike] = None) -> LqrResult:
    """Infinite-horizon discrete LQR of ``sum x'Qx + u'Ru + 2 x'Su``."""

def paper_linear(params: Optional[Params] = None) -> ContinuousSystem:
    """The study's linear model in closed form (two drones)."""

def state_names(n_drones: int = 2) -> List[str]:
    """State names in state order."""

def input_names(n_drones: int = 2) -> List[str]:
    """Input names (``F1``, ``F2``, ..)."""

class Model:
    """The nonlinear multibody model: ``variant`` ``"exact"`` or ``"paper"`` (the study's),
    ``ball`` ``"sliding"`` or ``"rolling"``."""

    def __init__(self, params: Optional[Params] = None, variant: Literal["exact", "paper"] = "exact", ball: Literal["sliding", "rolling"] = "sliding") -> None: ...
    @property
    def variant(self) -> str: ...
    @property
    def ball(self) -> str: ...
    @property
    def params(self) -> Params: ...
    @property
    def n_states(self) -> int: ...
    @property
    def n_inputs(self) -> int: ...
    @property
    def state_names(self) -> List[str]: ...
    @property
    def input_names(self) -> List[str]: ...
    def linearize(self, x0: Optional[ArrayLike] = None, u0: Optional[ArrayLike] = None) -> Tuple[F64, F64, F64, F64]:
        """``(A, B, C, D)``: exact Jacobians of the right-hand side at ``(x0, u0)``
        (default: rest and hover)."""
    def design_model(self) -> ContinuousSystem:
        """The linear model the controllers are designed on (at rest, study's coordinates)."""
    def derivative(self, x: ArrayLike, u: ArrayLike) -> F64:
        """The state derivative ``f(x, u)``."""
    def cable_tensions(self, x: ArrayLike, u: ArrayLike) -> F64:
        """The cable tensions (N, one per drone) at ``x`` with the lifts ``u``: what load
        cells read."""
    def constraint_residual(self, x: ArrayLike) -> Tuple[float, float]:
        """``(|C(q)|, |G(q) q'|)``: 0 on the mechanism."""

class StepInfo:
    """What an MPC step reports beside the input."""

    @property
    def status(self) -> Literal["solved", "max_iterations", "infeasible", "numerical_error", "bad_input"]: ...
    @property
    def solved(self) -> bool: ...
    @property
    def iterations(self) -> int: ...
    @property
    def saturated(self) -> bool: ...
    @property
    def predicted_violation(self) -> float: ...
    @property
    def current_violation(self) -> float: ...
    @property
    def hard_feasible(self) -> Optional[bool]: ...

class MpcBuilder:
    """Builder of an MPC on a ``DiscreteSystem`` (Rust's ``Mpc::builder``); every method
    returns the builder. Defaults: ``Q = I``, ``R = I``, no terminal cost, no bounds."""

    def __init__(self, sys: DiscreteSystem, horizon: int) -> None: ...
    def weights(self, Q: ArrayLike, R: ArrayLike) -> "MpcBuilder":
        """Stage weights ``Q`` (n x n, >= 0) and ``R`` (m x m, > 0)."""
    def terminal(self, weight: Union[Literal["stage", "riccati"], ArrayLike]) -> "MpcBuilder":
        """``"stage"`` (``Q_N = Q``), ``"riccati"`` (LQR cost-to-go) or a matrix."""
    def outputs(self, C: ArrayLike, D: ArrayLike) -> "MpcBuilder":
        """Outputs ``y = C x + D u`` for output bounds and references."""
    def input_bounds(self, lower: ArrayLike, upper: ArrayLike) -> "MpcBuilder":
        """Hard input bounds (a side may be +-inf)."""
    def state_bound(self, index: int, lower: float = ..., upper: float = ..., *, l1: Optional[float] = None, quadratic: Optional[float] = None) -> "MpcBuilder":
        """``lower <= x[index] <= upper`` on the predicted states; soft with slack cost
        ``l1 s + quadratic s^2`` when ``l1`` is given, hard otherwise."""
    def output_bound(self, index: int, lower: float = ..., upper: float = ..., *, l1: Optional[float] = None, quadratic: Optional[float] = None) -> "MpcBuilder":
        """Bound on output ``index`` (needs ``outputs``)."""
    def rate_bound(self, index: int, lower: float = ..., upper: float = ..., *, l1: Optional[float] = None, quadratic: Optional[float] = None) -> "MpcBuilder":
        """Bound on ``u_k[index] - u_{k-1}[index]``."""
    def rate_weight(self, S: ArrayLike) -> "MpcBuilder":
        """Weight on the input rate."""
    def input_reference(self, u_ref: ArrayLike) -> "MpcBuilder":
        """Input reference of the stage cost."""
    def qp(self, *, max_iterations: Optional[int] = None, tolerance: Optional[float] = None, cold_start: Optional[Literal["bulk", "empty"]] = None) -> "MpcBuilder":
        """QP solver settings (``cold_start``: ``"bulk"``, the default, or ``"empty"``)."""
    def check_hard_feasibility(self, on: bool = True) -> "MpcBuilder":
        """Report ``StepInfo.hard_feasible`` (a second solve on violating steps)."""
    def prestabilize(self, on: bool = True) -> "MpcBuilder":
        """LQR pre-stabilization of the prediction (default on)."""
    def validate(self) -> None:
        """Check every setting (``ColiftValueError`` naming it)."""
    def build(self, label: str = "mpc") -> "Mpc":
        """Validate and condense."""
    def build_sparse(self, label: str = "sparse-mpc", *, max_iterations: Optional[int] = None, tolerance: Optional[float] = None, warm_start: Optional[bool] = None) -> "SparseMpc":
        """The same problem solved by the Riccati interior point (:class:`SparseMpc`):
        diagonal ``Q``, ``R``, terminal ``"stage"`` or ``"riccati"``, input and state
        bounds, outputs; a rate weight, rate or output bounds or a terminal matrix raise
        ``ColiftValueError`` naming the setting."""

class Mpc:
    """A built MPC."""

    @staticmethod
    def study(params: Optional[Params] = None, ts: float = 0.2) -> "Mpc":
        """The study's MPC (N = 12, Q = I, R = 0.004 I, soft ball bound, lifts in
        [-35, 30] N) on the study's linear model."""
    @staticmethod
    def builder(sys: DiscreteSystem, horizon: int) -> MpcBuilder: ...
    def step(self, x: ArrayLike, x_ref: ArrayLike, out: Optional[F64] = None) -> Tuple[F64, StepInfo]:
        """``(u, info)`` for state ``x`` and reference ``x_ref``; ``u`` is written into
        ``out`` (float64, length m) when given. NaN raises ``ColiftValueError``."""
    def step_with(self, x: ArrayLike, *, u_prev: ArrayLike, x_ref: Optional[ArrayLike] = None, u_ref: Optional[ArrayLike] = None, y_ref: Optional[ArrayLike] = None, out: Optional[F64] = None) -> Tuple[F64, StepInfo]:
        """A step with the previous input and a state or output reference."""
    def reset(self) -> None:
        """Forget the warm start."""
    def time_steps(self, xs: ArrayLike, refs: ArrayLike) -> int:
        """Benchmark reference: reset, run the Rust step over the rows of ``xs`` and
        ``refs`` (K x n) in one Rust loop, return the elapsed nanoseconds."""
    def plan(self) -> Optional[Tuple[F64, F64]]:
        """``(inputs (N, m), states (N, n))`` of the last step."""
    @property
    def horizon(self) -> int: ...
    @property
    def n_states(self) -> int: ...
    @property
    def n_inputs(self) -> int: ...
    @property
    def label(self) -> str: ...

def simulate_raw(
    scenario: Union[str, "os.PathLike[str]", Dict[str, Any]],
    *,
    plant: Optional[str] = None,
    design: Optional[str] = None,
    ts: Optional[float] = None,
    ball: Optional[str] = None,
    allow_large: bool = False,
) -> Dict[str, Any]:
    """The raw result behind ``colift.simulate`` (use that)."""

CAMPAIGNS: List[str]

def montecarlo_raw(
    scenario: Union[str, "os.PathLike[str]", Dict[str, Any]],
    samples: int,
    *,
    seed: int = 1,
    jobs: Optional[int] = None,
    start: int = 0,
    stop: Optional[int] = None,
    allow_large: bool = False,
    series: bool = False,
) -> Dict[str, Any]:
    """The campaign's rows as columns (use :func:`colift.montecarlo`)."""

class SensorSet:
    """Named sensors on a team of ``n_drones`` (the rows of ``C``, in the order given):
    ``altitude<i>`` (``z_i``), ``climb_rate<i>`` (``z_i'``), ``cable_angle<i>``
    (``phi_i``) for drone ``i`` = 1..n, and ``ball_camera`` (``x``), each with its noise
    standard deviation ``sigma`` (> 0, in the state's unit). ``camera_on`` names the drone
    carrying the ball camera (its local sensor); else the camera is on the beam.
    Bad names, drones, sigmas or a sensor twice raise ``ColiftValueError``."""

    def __init__(
        self,
        n_drones: int,
        sensors: Union[Dict[str, float], Sequence[Tuple[str, float]]],
        *,
        camera_on: Optional[int] = None,
    ) -> None: ...
    @staticmethod
    def full(
        n_drones: int = 2,
        *,
        altitude: float = 0.01,
        climb_rate: float = 0.01,
        cable_angle: float = 0.01,
        camera: float = 0.01,
        camera_on: Optional[int] = None,
    ) -> "SensorSet":
        """Every sensor of every drone (``altitude1, climb_rate1, cable_angle1, altitude2,
        ..``) and the ball camera last."""
    @property
    def names(self) -> List[str]:
        """Sensor names in row order."""
    @property
    def sigmas(self) -> F64:
        """Noise standard deviations in row order."""
    @property
    def C(self) -> F64:
        """Output matrix (p x n): row ``i`` is ``e_j'`` of the state sensor ``i`` reads."""
    @property
    def R(self) -> F64:
        """Measurement noise covariance ``diag(sigma^2)`` (p x p)."""
    @property
    def n_drones(self) -> int: ...
    @property
    def n_states(self) -> int: ...
    @property
    def camera_carrier(self) -> Optional[int]:
        """The drone carrying the ball camera, if any."""
    def local(self, drone: int) -> "SensorSet":
        """The sensors drone ``drone`` (1..n) owns (the camera if it carries it)."""
    def subset(self, indices: Sequence[int]) -> "SensorSet":
        """The sensors of the given row indices, in that order."""
    def __len__(self) -> int: ...

def observability_raw(sys: DiscreteSystem, sensors: SensorSet, horizon: int = 25) -> Dict[str, Any]:
    """The report as a dict (use :func:`colift.observability`)."""

def minimal_sensor_sets(
    sys: DiscreteSystem, candidates: SensorSet, need: Literal["observable", "detectable"] = "observable"
) -> List[SensorSet]:
    """The minimal subsets of ``candidates`` (at most 20) that make the team observable or
    detectable: each meets ``need`` and no proper subset does; by size, then in candidate
    order."""

class UpdateInfo:
    """What one measurement update did."""

    @property
    def nis(self) -> float:
        """Normalized innovation squared ``nu' S^-1 nu`` over the rows used."""
    @property
    def rows_used(self) -> int:
        """Rows used (the NIS's degrees of freedom)."""
    @property
    def rows_rejected(self) -> int:
        """Rows marked valid whose value was not finite, skipped."""

class SteadyStateKalman:
    """The steady-state Kalman filter of ``x[k+1] = A x + B u + w``, ``y = C x + v``
    (``w ~ N(0, Q_w)``, ``C``, ``R`` from ``sensors``): the prior covariance ``P`` solves
    ``P = A P A' - A P C' (C P C' + R)^-1 C P A' + Q_w`` (colift's DARE on the dual problem
    ``(A', C', Q_w, R)``), the gain is ``L = P C' (C P C' + R)^-1``. python-control's
    ``dlqe(A, I, C, Q_w, R)`` gives the same ``P`` and the predictor gain ``A L``. A sensor
    set that is not detectable raises ``ColiftValueError`` (``.key == "sensors"``) naming
    the unobservable directions; a detectable one is accepted (see ``unobservable``)."""

    def __init__(self, sys: DiscreteSystem, sensors: SensorSet, Q_w: ArrayLike, x0: Optional[ArrayLike] = None) -> None: ...
    @property
    def L(self) -> F64:
        """Gain ``P C' (C P C' + R)^-1`` (n x p)."""
    @property
    def P(self) -> F64:
        """Steady-state prior covariance (before an update)."""
    @property
    def posterior_covariance(self) -> F64:
        """``(I - L C) P`` (after an update)."""
    @property
    def innovation_covariance_inverse(self) -> F64:
        """``(C P C' + R)^-1``."""
    @property
    def riccati_residual(self) -> float:
        """Relative residual of the dual DARE."""
    @property
    def unobservable(self) -> Any:
        """The unobservable (stable) part of the sensor set (:class:`colift.Unobservable`)."""
    @property
    def x(self) -> F64:
        """Current estimate (a new array)."""
    def predict(self, u: ArrayLike) -> None:
        """``x = A x + B u`` (``u``: one finite entry per input)."""
    def update(self, y: ArrayLike) -> UpdateInfo:
        """``x += L (y - C x)``; a ``y`` holding a NaN leaves ``x`` unchanged (every row
        rejected)."""

class TimeVaryingKalman:
    """The time-varying Kalman filter: ``predict(u)``: ``x = A x + B u``,
    ``P = A P A' + Q_w``; ``update(y, valid)``: for each valid row ``i``,
    ``s = c_i P c_i' + r_i``, ``k = P c_i' / s``, ``x += k (y_i - c_i x)``, ``P -= k k' s``
    (the batch update, as ``R`` is diagonal). ``P0`` defaults to the identity."""

    def __init__(
        self,
        sys: DiscreteSystem,
        sensors: SensorSet,
        Q_w: ArrayLike,
        x0: Optional[ArrayLike] = None,
        P0: Optional[ArrayLike] = None,
    ) -> None: ...
    @property
    def x(self) -> F64:
        """Current estimate (a new array)."""
    @property
    def P(self) -> F64:
        """Current covariance (prior after ``predict``, posterior after ``update``)."""
    @property
    def unobservable(self) -> Any:
        """The unobservable (stable) part of the sensor set (:class:`colift.Unobservable`)."""
    def last_gain(self) -> Optional[F64]:
        """The batch gain ``P C' (C P C' + R)^-1`` of the last update's prior."""
    def predict(self, u: ArrayLike) -> None:
        """Time update."""
    def update(self, y: ArrayLike, valid: Optional[Sequence[bool]] = None) -> UpdateInfo:
        """Measurement update with the rows where ``valid`` (every row when None); a valid
        row whose ``y`` is NaN is skipped and counted in ``rows_rejected``."""

class Plant:
    """The model as a plant: ``advance(x, u)`` integrates one hold of ``ts`` with the lifts
    ``u`` held (colift's Dormand-Prince 5(4), projected onto the mechanism after every
    step: the simulator's plant), for a loop written in Python."""

    def __init__(self, model: Model, ts: float) -> None: ...
    def prepare(self, x: ArrayLike) -> F64:
        """A start made consistent with the mechanism (the simulator's start)."""
    def advance(self, x: ArrayLike, u: ArrayLike) -> F64:
        """The state after one hold from ``x`` with the lifts ``u`` (N, one per drone);
        ``ColiftNumericalError`` if the integration fails."""

class SparseMpc:
    """The MPC solved on its sparse, stage-wise form by the Riccati interior-point method
    (cost per step linear in the horizon). Built by :meth:`MpcBuilder.build_sparse` (the
    dense builder's vocabulary) or :meth:`SparseMpc.study`; stepped as :class:`Mpc`."""

    @staticmethod
    def study(params: Optional[Params] = None, ts: float = 0.2) -> "SparseMpc":
        """The study's MPC (as :meth:`Mpc.study`) solved by the Riccati interior point."""
    @staticmethod
    def builder(sys: DiscreteSystem, horizon: int) -> MpcBuilder:
        """``MpcBuilder(sys, horizon)``; finish it with ``build_sparse()``."""
    def step(self, x: ArrayLike, x_ref: ArrayLike, out: Optional[F64] = None) -> Tuple[F64, StepInfo]:
        """``(u, info)`` for state ``x`` and reference ``x_ref``; ``u`` written into ``out``
        when given. A solve that does not end ``solved`` returns the last iterate's first
        input clipped (``info.status`` says which). NaN raises ``ColiftValueError``."""
    def step_with(self, x: ArrayLike, *, x_ref: Optional[ArrayLike] = None, u_ref: Optional[ArrayLike] = None, y_ref: Optional[ArrayLike] = None, out: Optional[F64] = None) -> Tuple[F64, StepInfo]:
        """A step with a state reference (and input reference) or an output reference."""
    def ipm_info(self) -> Optional[Tuple[str, int, float, float]]:
        """The last solve's ``(status, iterations, mu, residual)``."""
    def time_steps(self, xs: ArrayLike, refs: ArrayLike) -> int:
        """Benchmark reference: reset, run the Rust step over the rows (K x n) in one Rust
        loop, return the elapsed nanoseconds."""
    def reset(self) -> None:
        """Forget the warm start."""
    def plan(self) -> Optional[Tuple[F64, F64]]:
        """``(inputs (N, m), states (N, n))`` of the last solve."""
    @property
    def horizon(self) -> int: ...
    @property
    def n_states(self) -> int: ...
    @property
    def n_inputs(self) -> int: ...
    @property
    def label(self) -> str: ...

class DmpcInfo:
    """What one sample of the distributed MPC did."""

    @property
    def step(self) -> StepInfo:
        """Status and violations as the MPC's ``StepInfo``."""
    @property
    def status(self) -> str: ...
    @property
    def rounds(self) -> int:
        """Rounds of (local update, exchange) this sample."""
    @property
    def converged(self) -> bool:
        """Stopped below the tolerance (else at the iteration limit)."""
    @property
    def messages(self) -> int:
        """Messages sent this sample."""
    @property
    def bytes(self) -> int:
        """Bytes sent this sample (8 a number plus a 16-byte header a message)."""
    @property
    def dropped(self) -> int:
        """Messages lost this sample."""
    @property
    def stale(self) -> int:
        """Deliveries that used an older message than the one due."""
    @property
    def fallbacks(self) -> List[int]:
        """Drones (1..M) that received no message and applied their local law."""

class DmpcStats:
    """What the team did since the last reset."""

    samples: int
    iterations: int
    at_limit: int
    messages: int
    bytes: int
    dropped: int
    stale: int
    #: Per drone: samples in which it applied its local law.
    fallback: List[int]
    #: Per drone: samples in which it used a stale or missing message.
    stale_per_drone: List[int]
    #: One sentence on the fallbacks and lost messages, or None.
    outcome: Optional[str]

class Dmpc:
    """The distributed MPC: a controller on every drone, neighbours exchanging their
    predicted error trajectories along the beam (``jacobi``: cooperative, converges to the
    centralized MPC; ``admm``: consensus on the shared trajectory; ``noncooperative``: each
    its own cost). ``sys`` is a ``DiscreteSystem`` in the study's state layout (one input
    per drone). ``q`` (n), ``r`` (M): the diagonals (default ``Q = I``, ``R = 0.004 I``).
    A drone that receives no message in a sample applies its local law (its row of the team
    LQR on the states it reads, clipped); ``DmpcInfo.fallbacks`` names it."""

    def __init__(
        self,
        sys: DiscreteSystem,
        scheme: Literal["jacobi", "admm", "noncooperative"] = "jacobi",
        *,
        horizon: int = 12,
        q: Optional[ArrayLike] = None,
        r: Optional[ArrayLike] = None,
        iterations: int = 10,
        tolerance: float = 1e-6,
        warm_start: bool = True,
        ball_l1: float = 0.0,
        ball_quadratic: float = 1000.0,
        rho: float = 1.0,
        jacobi_weight: Optional[float] = None,
        relaxation: float = 1.0,
        jacobi_momentum: bool = False,
        jacobi_acceleration: bool = False,
        rho_balance: float = 10.0,
        rho_ball: float = 1.0,
        admm_acceleration: bool = False,
        latency: int = 0,
        drop: float = 0.0,
        seed: int = 0,
        mode: Literal["synchronous", "threads"] = "synchronous",
        prediction: Literal["auto", "dense", "channel"] = "auto",
        lower: Optional[ArrayLike] = None,
        upper: Optional[ArrayLike] = None,
        half_length: float = 1.0,
        label: str = "dmpc",
    ) -> None: ...
    def step(self, x: ArrayLike, x_ref: ArrayLike, out: Optional[F64] = None) -> Tuple[F64, DmpcInfo]:
        """``(u, info)``: the drones' first inputs and the sample's rounds, messages,
        bytes, drops and fallbacks. NaN raises ``ColiftValueError``."""
    @property
    def stats(self) -> DmpcStats:
        """Counts since the last reset."""
    def team_cost(self) -> float:
        """The team cost ``J(U)`` of the current plans."""
    def last_compute_ns(self) -> List[int]:
        """Per drone: compute time of the last sample, ns."""
    def local_laws(self, x: ArrayLike, x_ref: ArrayLike) -> List[float]:
        """Each drone's local law at ``(x, x_ref)`` (its fallback)."""
    def reads(self) -> List[List[int]]:
        """The state indices each drone reads (its own four, the load's two)."""
    def reset(self) -> None:
        """Forget the plans, the network's queues and the counts."""
    def time_steps(self, xs: ArrayLike, refs: ArrayLike) -> int:
        """Benchmark reference: the Rust step over the rows in one Rust loop, ns."""
    @property
    def scheme(self) -> str: ...
    @property
    def prediction(self) -> str:
        """``"channel"`` or ``"dense"``: the prediction the agents run on (what
        ``"auto"`` chose: the channel, messages of ``2 q N + 1`` numbers with ``q = 8``,
        for the ``"jacobi"`` scheme, every setting, on a model with an
        exact channel)."""
    @property
    def n_drones(self) -> int: ...
    @property
    def n_states(self) -> int: ...
    @property
    def horizon(self) -> int: ...
    @property
    def label(self) -> str: ...

class ExtendedKalman:
    """The extended Kalman filter on the exact multibody model. Time update: the estimate
    integrated over the hold by colift's integrator, ``P = F P F' + Q_w`` with
    ``F = exp(A_c ts)``, ``A_c`` the ``A`` of ``model.linearize(x_hat, u)``; then the
    estimate projected onto the mechanism and ``P`` onto its tangent space. Measurements:
    the sensors of ``sensors`` (rows first), then the load cells (cable tensions, N)."""

    def __init__(
        self,
        model: Model,
        ts: float,
        sensors: SensorSet,
        Q_w: ArrayLike,
        x0: Optional[ArrayLike] = None,
        P0: Optional[ArrayLike] = None,
        *,
        load_cells: Optional[Union[Dict[int, float], Sequence[Tuple[int, float]]]] = None,
    ) -> None: ...
    def time_update(self, u: ArrayLike) -> None:
        """One hold with the lifts ``u``."""
    def measurement_update(self, y: ArrayLike, valid: Optional[Sequence[bool]] = None) -> UpdateInfo:
        """The rows where ``valid`` (every row when None), one scalar at a time from the
        prior's linearization; a valid NaN row is skipped and counted."""
    def set_input(self, u: ArrayLike) -> None:
        """The input held over the last hold (what the load cells' model reads)."""
    @property
    def estimate(self) -> F64:
        """The current estimate."""
    @property
    def covariance(self) -> F64:
        """The current covariance."""
    def predicted_measurements(self) -> F64:
        """What noise-free sensors would read at the estimate."""
    def measurement_jacobian(self) -> F64:
        """``H`` at the estimate (rows as ``row_names``)."""
    @property
    def row_names(self) -> List[str]:
        """The sensors' names, then ``tension<i>``."""
    @property
    def ts(self) -> float: ...
    @property
    def n_states(self) -> int: ...
    @property
    def n_measurements(self) -> int: ...

class ConsensusKalman:
    """Distributed estimation: each drone's filter of the team's state on its own sensors
    (``sensors.local(d)``), ``rounds`` exchanges of information with its neighbours
    (``edges``) per sample, Metropolis weights (hybrid consensus on measurements and
    information). Many rounds approach the centralized time-varying filter; none is each
    drone's own Kalman filter."""

    def __init__(
        self,
        sys: DiscreteSystem,
        sensors: SensorSet,
        edges: Sequence[Tuple[int, int]],
        rounds: int,
        Q_w: ArrayLike,
        x0: Optional[ArrayLike] = None,
        P0: Optional[ArrayLike] = None,
    ) -> None: ...
    def time_update(self, u: ArrayLike) -> None:
        """Every node's ``x = A x + B u``, ``P = A P A' + Q_w``."""
    def measurement_update(self, y: ArrayLike, valid: Optional[Sequence[bool]] = None) -> UpdateInfo:
        """Every node's update from its own rows of ``y``, with the rounds of exchange."""
    def estimate(self, drone: int) -> F64:
        """Node ``drone``'s (1..M) estimate."""
    def covariance(self, drone: int) -> F64:
        """Node ``drone``'s (1..M) covariance."""
    @property
    def estimates(self) -> F64:
        """Every node's estimate, one row per drone (M x n)."""
    @property
    def rounds(self) -> int: ...
    @property
    def messages(self) -> int:
        """Messages sent so far."""
    @property
    def bytes(self) -> int:
        """Bytes sent so far (8 a number)."""
    @property
    def message_len(self) -> int:
        """Numbers a message: ``2 n + n (n + 1)``."""
    @property
    def n_drones(self) -> int: ...

class DisturbanceModel:
    """The plant with disturbance channels: ``x+ = A x + B u + B_d d``."""

    @staticmethod
    def load_and_bias(model: Optional[Model] = None, ts: float = 0.2) -> "DisturbanceModel":
        """The exact model (no drag) linearized at rest, sampled at ``ts``, with
        ``d = [load_force_x, ball_force_x, bias1, .., biasM]`` (N)."""
    @property
    def plant(self) -> DiscreteSystem:
        """``(A, B)``."""
    @property
    def A(self) -> F64: ...
    @property
    def B(self) -> F64: ...
    @property
    def B_d(self) -> F64:
        """Disturbance columns (n x n_d)."""
    @property
    def names(self) -> List[str]: ...
    @property
    def n_disturbances(self) -> int: ...
    def augmented(self) -> DiscreteSystem:
        """``[[A, B_d], [0, I]]``, ``[B; 0]``."""
    @property
    def augmented_names(self) -> List[str]: ...

class OffsetFreeInfo:
    """What one offset-free step computed beside the input."""

    @property
    def step(self) -> StepInfo:
        """The MPC's step on the deviations."""
    @property
    def status(self) -> str: ...
    @property
    def x_hat(self) -> F64:
        """The state estimate after the update."""
    @property
    def d_hat(self) -> F64:
        """The disturbance estimate (``DisturbanceModel.names``' order)."""
    @property
    def x_s(self) -> F64:
        """The target: ``x_s = A x_s + B u_s + B_d d_hat``, ``H x_s = H x_ref``."""
    @property
    def u_s(self) -> F64:
        """The target input."""

class OffsetFreeMpc:
    """Offset-free MPC: the disturbance-augmented steady-state Kalman filter on the
    measurements of ``sensors``, the target ``(x_s, u_s)`` from the estimated disturbance
    every step, the MPC on ``x_hat - x_s``, ``u = u_s + du`` clipped to ``lower``,
    ``upper``. ``H``: the controlled outputs (default for two drones: the ball's position
    and the mean altitude)."""

    def __init__(
        self,
        model: DisturbanceModel,
        sensors: SensorSet,
        Q_x: ArrayLike,
        Q_d: ArrayLike,
        *,
        mpc: Optional[Mpc] = None,
        H: Optional[ArrayLike] = None,
        lower: Optional[ArrayLike] = None,
        upper: Optional[ArrayLike] = None,
        label: str = "offset-free mpc",
    ) -> None: ...
    def step(self, y: ArrayLike, x_ref: ArrayLike, out: Optional[F64] = None) -> Tuple[F64, OffsetFreeInfo]:
        """``(u, info)`` from the measurements ``y`` (the sensor set's rows) and the state
        reference ``x_ref`` (only ``H x_ref`` is tracked)."""
    @property
    def x_hat(self) -> F64: ...
    @property
    def d_hat(self) -> F64: ...
    @property
    def L(self) -> F64:
        """The augmented filter's gain."""
    def reset(self) -> None:
        """Forget the warm start; the estimate back to zero."""
    def time_steps(self, ys: ArrayLike, refs: ArrayLike) -> int:
        """Benchmark reference: the Rust step over the rows of ``ys`` (K x p) and ``refs``
        (K x n) in one Rust loop, ns."""
    @property
    def label(self) -> str: ...
