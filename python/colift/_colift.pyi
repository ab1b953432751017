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
    def qp(self, *, max_iterations: Optional[int] = None, tolerance: Optional[float] = None) -> "MpcBuilder":
        """QP solver settings."""
    def check_hard_feasibility(self, on: bool = True) -> "MpcBuilder":
        """Report ``StepInfo.hard_feasible`` (a second solve on violating steps)."""
    def prestabilize(self, on: bool = True) -> "MpcBuilder":
        """LQR pre-stabilization of the prediction (default on)."""
    def validate(self) -> None:
        """Check every setting (``ColiftValueError`` naming it)."""
    def build(self, label: str = "mpc") -> "Mpc":
        """Validate and condense."""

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
