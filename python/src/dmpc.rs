//! The distributed MPC from Python: `colift::control::distributed::Dmpc`, a controller on
//! every drone exchanging messages with its neighbours (schemes `jacobi`, `admm`,
//! `noncooperative`; a network with latency and message drops; agents in one thread or one
//! thread each). `step(x, x_ref) -> (u, DmpcInfo)`: the team's inputs and what the sample
//! cost in rounds, messages and bytes, and which drones fell back to their local law.

use crate::errors::{self, obj, value_error};
use crate::linear::PyDiscrete;
use crate::mpc::{PyStepInfo, STATE_WHAT};
use crate::stepping::{time_steps, Buffers};
use colift::control::distributed::{
    Dmpc, DmpcError, DmpcSettings, DmpcStats, Mode, NetworkSettings, Prediction, Scheme,
};
use colift::control::{Controller, InputBounds};
use pyo3::prelude::*;

/// A `DmpcError` as a Python exception (`ColiftValueError` with the setting as `.key`).
pub fn dmpc_error(py: Python<'_>, e: &DmpcError) -> PyErr {
    let msg = e.to_string();
    match e {
        DmpcError::Invalid {
            key,
            value,
            allowed,
        } => value_error(py, msg, Some(key), obj(py, value.as_str()), Some(allowed)),
        DmpcError::Local { .. } | DmpcError::Lqr(_) => errors::numerical_error(py, msg),
    }
}

/// A name from a fixed list, or `ColiftValueError` naming `key`.
pub fn choose<T: Copy>(
    py: Python<'_>,
    key: &str,
    given: &str,
    options: &[(&str, T)],
) -> PyResult<T> {
    if let Some((_, v)) = options.iter().find(|(n, _)| *n == given) {
        return Ok(*v);
    }
    let names: Vec<&str> = options.iter().map(|(n, _)| *n).collect();
    Err(value_error(
        py,
        format!("`{key}` = {given:?}: must be one of {}", names.join(", ")),
        Some(key),
        obj(py, given),
        Some(&names.join(", ")),
    ))
}

/// What one sample of the distributed MPC did.
#[pyclass(module = "colift", name = "DmpcInfo", frozen, get_all)]
#[derive(Clone)]
pub struct PyDmpcInfo {
    /// The step's status, iterations (rounds), violations, as the MPC's `StepInfo`.
    pub step: PyStepInfo,
    /// Rounds of (local update, exchange) this sample.
    pub rounds: u32,
    /// Whether the team stopped below the tolerance (else at the iteration limit).
    pub converged: bool,
    /// Messages sent this sample.
    pub messages: u64,
    /// Bytes sent this sample (8 a number plus a 16-byte header per message).
    pub bytes: u64,
    /// Messages lost this sample.
    pub dropped: u64,
    /// Deliveries this sample that used an older message than the one due.
    pub stale: u64,
    /// Drones (1..M) that received no message this sample and applied their local law.
    pub fallbacks: Vec<usize>,
}

#[pymethods]
impl PyDmpcInfo {
    /// The step's status (`solved`, `bad_input`, ..).
    #[getter]
    fn status(&self) -> &'static str {
        crate::mpc::status_name(self.step.inner.status)
    }
    fn __repr__(&self) -> String {
        format!(
            "DmpcInfo(status={:?}, rounds={}, converged={}, messages={}, bytes={}, dropped={}, fallbacks={:?})",
            self.status(),
            self.rounds,
            self.converged,
            self.messages,
            self.bytes,
            self.dropped,
            self.fallbacks
        )
    }
}

/// What the team did since the last reset.
#[pyclass(module = "colift", name = "DmpcStats", frozen, get_all)]
#[derive(Clone)]
pub struct PyDmpcStats {
    /// Samples run.
    pub samples: u64,
    /// Rounds summed over samples.
    pub iterations: u64,
    /// Samples that stopped at the iteration limit.
    pub at_limit: u64,
    /// Messages sent.
    pub messages: u64,
    /// Bytes sent.
    pub bytes: u64,
    /// Messages lost.
    pub dropped: u64,
    /// Deliveries that used an older message.
    pub stale: u64,
    /// Per drone: samples in which it applied its local law.
    pub fallback: Vec<u64>,
    /// Per drone: samples in which it used a stale or missing message.
    pub stale_per_drone: Vec<u64>,
    /// Exchanges in which some delivery was not the message just sent.
    pub incomplete: u64,
    /// Jacobi line searches: safe steps `1/M` taken instead of the line search.
    pub safe_steps: u64,
    /// Jacobi line searches: fixed-step rounds run to resynchronize the copies.
    pub fixed_rounds: u64,
    /// One sentence on the fallbacks and lost messages, or None.
    pub outcome: Option<String>,
}

impl From<&DmpcStats> for PyDmpcStats {
    fn from(s: &DmpcStats) -> Self {
        PyDmpcStats {
            samples: s.samples,
            iterations: s.iterations,
            at_limit: s.at_limit,
            messages: s.traffic.messages,
            bytes: s.traffic.bytes,
            dropped: s.traffic.dropped,
            stale: s.traffic.stale,
            fallback: s.fallback.clone(),
            stale_per_drone: s.stale.clone(),
            incomplete: s.incomplete,
            safe_steps: s.safe_steps,
            fixed_rounds: s.fixed_rounds,
            outcome: s.outcome(),
        }
    }
}

#[pymethods]
impl PyDmpcStats {
    fn __repr__(&self) -> String {
        format!(
            "DmpcStats(samples={}, iterations={}, at_limit={}, messages={}, bytes={}, dropped={}, fallback={:?})",
            self.samples, self.iterations, self.at_limit, self.messages, self.bytes, self.dropped, self.fallback
        )
    }
}

/// The distributed MPC of a team (module documentation of `colift::control::distributed`).
#[pyclass(module = "colift", name = "Dmpc")]
pub struct PyDmpc {
    inner: Dmpc,
    nx: usize,
    buf: Buffers,
    /// The cumulative counts before the step (their differences are the step's).
    before: (u64, u64, u64, u64, u64),
    fallback: Vec<u64>,
}

#[pymethods]
impl PyDmpc {
    /// `Dmpc(sys, scheme="jacobi", ...)`: the team's controllers on `sys` (a
    /// `DiscreteSystem` in the study's state layout, one input per drone: `2 (1 + 2M)`
    /// states for `M` drones). Settings (defaults the study's: `Q = I`, `R = 0.004 I`,
    /// `N = 12`): `q` (n) and `r` (M) the diagonals, `iterations` per sample, `tolerance`
    /// on the plans' moves (N), `warm_start`, the ball bound's `ball_l1` and
    /// `ball_quadratic`, ADMM's `rho`, Jacobi's step `jacobi_weight` (None: the exact line search), ADMM's over-relaxation `relaxation` in [1, 2), `jacobi_momentum` (conjugate directions: the line search along the block-preconditioned conjugate direction within the bounds, default off),
    /// `jacobi_acceleration` (Nesterov's extrapolation of the line search with a restart,
    /// default off; replaces `jacobi_momentum` when set), ADMM's residual balancing
    /// `rho_balance` (the factor `mu > 1` between the residuals before `rho` doubles or
    /// halves; 0 = off; default 10), ADMM's `rho_ball` (the penalty on
    /// the ball's rows as a factor of `rho`, default 1) and `admm_acceleration` (fast ADMM
    /// with restart, default off; replaces `rho_balance` when set); the
    /// network's `latency` (samples), `drop` (probability per message) and `seed`;
    /// `mode` `"synchronous"` or `"threads"`; `prediction` `"auto"` (the channel
    /// prediction where it applies: the `"jacobi"` scheme, every setting, and `"admm"`
    /// without `admm_acceleration`, on a model with an exact channel), `"dense"` or `"channel"`; `lower`, `upper` the lift bounds (default
    /// `[-35, 30]` N) and `half_length` the beam's `L`. Bad values raise
    /// `ColiftValueError` naming the setting (`q`, `network.drop`, ..).
    #[new]
    #[pyo3(signature = (sys, scheme = "jacobi", *, horizon = 12, q = None, r = None, iterations = 10, tolerance = 1e-6, warm_start = true, ball_l1 = 0.0, ball_quadratic = 1000.0, rho = 1.0, jacobi_weight = None, relaxation = 1.0, jacobi_momentum = false, jacobi_acceleration = false, rho_balance = 10.0, rho_ball = 1.0, admm_acceleration = false, latency = 0, drop = 0.0, seed = 0, mode = "synchronous", prediction = "auto", lower = None, upper = None, half_length = 1.0, label = "dmpc"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        sys: &PyDiscrete,
        scheme: &str,
        horizon: usize,
        q: Option<&Bound<'_, PyAny>>,
        r: Option<&Bound<'_, PyAny>>,
        iterations: u32,
        tolerance: f64,
        warm_start: bool,
        ball_l1: f64,
        ball_quadratic: f64,
        rho: f64,
        jacobi_weight: Option<f64>,
        relaxation: f64,
        jacobi_momentum: bool,
        jacobi_acceleration: bool,
        rho_balance: f64,
        rho_ball: f64,
        admm_acceleration: bool,
        latency: usize,
        drop: f64,
        seed: u64,
        mode: &str,
        prediction: &str,
        lower: Option<&Bound<'_, PyAny>>,
        upper: Option<&Bound<'_, PyAny>>,
        half_length: f64,
        label: &str,
    ) -> PyResult<Self> {
        let s = &sys.inner;
        let (nx, m) = (s.n_states(), s.n_inputs());
        let scheme = choose(
            py,
            "scheme",
            scheme,
            &[
                ("jacobi", Scheme::Jacobi),
                ("admm", Scheme::Admm),
                ("noncooperative", Scheme::NonCooperative),
            ],
        )?;
        let mode = choose(
            py,
            "mode",
            mode,
            &[
                ("synchronous", Mode::Synchronous),
                ("threads", Mode::Threads),
            ],
        )?;
        let prediction = choose(
            py,
            "prediction",
            prediction,
            &[
                ("auto", Prediction::Auto),
                ("dense", Prediction::Dense),
                ("channel", Prediction::Channel),
            ],
        )?;
        let study = DmpcSettings::study(scheme, m);
        let diag = |v: Option<&Bound<'_, PyAny>>, key: &str, n: usize, default: Vec<f64>| match v {
            Some(v) => crate::arrays::vector(py, v, key, Some(n), "the diagonal, one per entry"),
            None => Ok(default),
        };
        // The study's q for the system's size (the study's own is for its layout).
        let q = diag(q, "q", nx, vec![1.0; nx])?;
        let r = diag(r, "r", m, study.r.clone())?;
        if !(half_length.is_finite() && half_length > 0.0) {
            return Err(value_error(
                py,
                format!("`half_length` = {half_length}: must be finite and > 0"),
                Some("half_length"),
                obj(py, half_length),
                Some("finite and > 0"),
            ));
        }
        let settings = DmpcSettings {
            scheme,
            horizon,
            q,
            r,
            iterations,
            tolerance,
            warm_start,
            ball_l1,
            ball_quadratic,
            rho,
            jacobi_weight,
            relaxation,
            jacobi_momentum,
            jacobi_acceleration,
            rho_balance,
            rho_ball,
            admm_acceleration,
            prediction,
            network: NetworkSettings {
                latency,
                drop,
                seed,
            },
            mode,
        };
        let study_bounds = InputBounds::study(m);
        let bound = |v: Option<&Bound<'_, PyAny>>, key: &str, default: Vec<f64>| match v {
            Some(v) => crate::arrays::vector(py, v, key, Some(m), "one lift bound per drone, N"),
            None => Ok(default),
        };
        let bounds = InputBounds {
            lower: bound(lower, "lower", study_bounds.lower)?,
            upper: bound(upper, "upper", study_bounds.upper)?,
        };
        if let Some(j) = (0..m).find(|&j| bounds.lower[j] >= bounds.upper[j]) {
            return Err(value_error(
                py,
                format!(
                    "drone {}: lower {} >= upper {}",
                    j + 1,
                    bounds.lower[j],
                    bounds.upper[j]
                ),
                Some("lower"),
                obj(py, bounds.lower[j]),
                Some("lower < upper for every drone"),
            ));
        }
        let label = label.to_string();
        let inner = py
            .allow_threads(|| Dmpc::new(label, s, &bounds, half_length, settings))
            .map_err(|e| dmpc_error(py, &e))?;
        Ok(PyDmpc {
            inner,
            nx,
            buf: Buffers::new(nx, nx, m),
            before: (0, 0, 0, 0, 0),
            fallback: vec![0; m],
        })
    }

    /// One sample for the team state `x` and reference `x_ref` (n each): `(u, info)`, `u`
    /// the drones' first inputs (one per drone; written into `out` when given), `info` the
    /// sample's rounds, messages, bytes, drops and fallbacks. NaN or infinity raises
    /// `ColiftValueError`.
    #[pyo3(signature = (x, x_ref, out = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        x_ref: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyAny>, PyDmpcInfo)> {
        self.buf
            .read(py, ("x", x, STATE_WHAT), ("x_ref", x_ref, STATE_WHAT))?;
        let b = &mut self.buf;
        let threads = self.inner.settings().mode == Mode::Threads;
        let inner = &mut self.inner;
        let info = if threads {
            py.allow_threads(|| inner.step(&b.a, &b.r, &mut b.u))
        } else {
            inner.step(&b.a, &b.r, &mut b.u)
        };
        let s = self.inner.stats();
        let t = &s.traffic;
        let (m0, b0, d0, st0, lim0) = self.before;
        let fallbacks: Vec<usize> = s
            .fallback
            .iter()
            .zip(&self.fallback)
            .enumerate()
            .filter(|(_, (now, was))| now > was)
            .map(|(i, _)| i + 1)
            .collect();
        let result = PyDmpcInfo {
            step: PyStepInfo { inner: info },
            rounds: self.inner.last_rounds(),
            converged: s.at_limit == lim0,
            messages: t.messages - m0,
            bytes: t.bytes - b0,
            dropped: t.dropped - d0,
            stale: t.stale - st0,
            fallbacks,
        };
        self.before = (t.messages, t.bytes, t.dropped, t.stale, s.at_limit);
        self.fallback.copy_from_slice(&s.fallback);
        Ok((self.buf.output(py, out)?, result))
    }

    /// What the team did since the last reset (samples, rounds, messages, bytes, drops,
    /// fallbacks per drone, one sentence on them).
    #[getter]
    fn stats(&self) -> PyDmpcStats {
        self.inner.stats().into()
    }

    /// The team cost `J(U)` of the current plans (with the ball penalty).
    fn team_cost(&self) -> f64 {
        self.inner.team_cost()
    }

    /// Per drone: its compute time in the last sample, ns (waiting excluded).
    fn last_compute_ns(&self) -> Vec<u64> {
        self.inner.last_compute_ns().to_vec()
    }

    /// Each drone's local law at `(x, x_ref)`: its row of the team LQR gain on the states
    /// it reads, clipped to its bounds (what it applies when no message arrives).
    fn local_laws(
        &mut self,
        py: Python<'_>,
        x: &Bound<'_, PyAny>,
        x_ref: &Bound<'_, PyAny>,
    ) -> PyResult<Vec<f64>> {
        self.buf
            .read(py, ("x", x, STATE_WHAT), ("x_ref", x_ref, STATE_WHAT))?;
        let b = &self.buf;
        Ok(self
            .inner
            .agents()
            .iter()
            .map(|a| a.local_law(&b.a, &b.r))
            .collect())
    }

    /// The state indices each drone reads (its own four and the load's two).
    fn reads(&self) -> Vec<Vec<usize>> {
        self.inner
            .agents()
            .iter()
            .map(|a| a.reads().to_vec())
            .collect()
    }

    /// Forgets the plans, the network's queues and the counts (a new run).
    fn reset(&mut self) {
        self.inner.reset();
        self.before = (0, 0, 0, 0, 0);
        self.fallback.fill(0);
    }

    /// Benchmark reference (as `Mpc.time_steps`): resets, runs the Rust step over the rows
    /// of `xs` and `refs` (K x n) in one Rust loop, returns the elapsed nanoseconds.
    fn time_steps(
        &mut self,
        py: Python<'_>,
        xs: &Bound<'_, PyAny>,
        refs: &Bound<'_, PyAny>,
    ) -> PyResult<u64> {
        self.reset();
        let (d, u) = (&mut self.inner, &mut self.buf.u);
        let ns = time_steps(py, (xs, self.nx), (refs, self.nx), &mut |x, r| {
            std::hint::black_box(d.step(x, r, u));
        });
        self.reset();
        ns
    }

    /// The scheme's name.
    #[getter]
    fn scheme(&self) -> &'static str {
        self.inner.settings().scheme.as_str()
    }
    /// The prediction the agents run on: `"channel"` or `"dense"` (what `"auto"` chose).
    #[getter]
    fn prediction(&self) -> &'static str {
        self.inner.prediction().as_str()
    }
    /// Number of drones.
    #[getter]
    fn n_drones(&self) -> usize {
        self.inner.agents().len()
    }
    /// Number of states.
    #[getter]
    fn n_states(&self) -> usize {
        self.nx
    }
    /// Horizon N.
    #[getter]
    fn horizon(&self) -> usize {
        self.inner.settings().horizon
    }
    /// Label.
    #[getter]
    fn label(&self) -> String {
        self.inner.label().to_string()
    }
    fn __repr__(&self) -> String {
        format!(
            "Dmpc(label={:?}, scheme={:?}, n_drones={}, horizon={})",
            self.inner.label(),
            self.scheme(),
            self.n_drones(),
            self.horizon()
        )
    }
}
