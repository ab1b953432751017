//! The MPC from Python: `MpcBuilder` mirrors `colift::control::Mpc::builder` (weights,
//! terminal weight, outputs, input / state / output / rate bounds hard or soft, rate weight,
//! input reference, QP settings), `Mpc.step(x, x_ref, out=None) -> (u, StepInfo)`.
//!
//! The step reads float64 C-contiguous inputs in place and copies them into buffers the
//! object owns, runs the Rust step (allocation-free) and writes `u` into `out` when given
//! (otherwise a new array): no other allocation but the `StepInfo` and the result tuple.

use crate::arrays::{matrix, read_into, table, vector};
use crate::errors;
use crate::linear::PyDiscrete;
use crate::model::PyParams;
use crate::stepping::{time_steps, Buffers};
use colift::control::{
    Controller, InputBounds, Mpc, MpcBuilder, MpcError, MpcSettings, Reference, Softness,
    SparseMpc, StateBound, StepInfo, StepParams, StepStatus, TerminalWeight,
};
use colift::lti::{c2d, DiscreteSs};
use colift::model::{paper_linear, Params, StateLayout};
use colift::qp::{ColdStart, QpSettings};
use nalgebra::DMatrix;
use pyo3::prelude::*;

/// What one MPC step reports beside the input.
#[pyclass(module = "colift", name = "StepInfo", frozen)]
#[derive(Clone, Copy)]
pub struct PyStepInfo {
    pub inner: StepInfo,
}

/// The status name (`solved`, `max_iterations`, `infeasible`, `numerical_error`, `bad_input`).
pub fn status_name(s: StepStatus) -> &'static str {
    match s {
        StepStatus::Solved => "solved",
        StepStatus::MaxIterations => "max_iterations",
        StepStatus::Infeasible => "infeasible",
        StepStatus::NumericalError => "numerical_error",
        StepStatus::BadInput => "bad_input",
    }
}

#[pymethods]
impl PyStepInfo {
    /// `"solved"`, `"max_iterations"`, `"infeasible"`, `"numerical_error"` or `"bad_input"`.
    #[getter]
    fn status(&self) -> &'static str {
        status_name(self.inner.status)
    }
    /// Whether the QP was solved to optimality.
    #[getter]
    fn solved(&self) -> bool {
        self.inner.status == StepStatus::Solved
    }
    /// Solver iterations (active-set changes).
    #[getter]
    fn iterations(&self) -> u32 {
        self.inner.iterations
    }
    /// Whether the input was clipped to its bounds.
    #[getter]
    fn saturated(&self) -> bool {
        self.inner.saturated
    }
    /// Largest violation of a soft bound over the predicted horizon (0 if none).
    #[getter]
    fn predicted_violation(&self) -> f64 {
        self.inner.predicted_violation
    }
    /// Violation of the state bounds by the current state (0 if none).
    #[getter]
    fn current_violation(&self) -> f64 {
        self.inner.current_violation
    }
    /// Whether the problem with every soft bound made hard is feasible (None: not checked).
    #[getter]
    fn hard_feasible(&self) -> Option<bool> {
        self.inner.hard_feasible
    }
    fn __repr__(&self) -> String {
        format!(
            "StepInfo(status={:?}, iterations={}, predicted_violation={}, hard_feasible={:?})",
            self.status(),
            self.inner.iterations,
            self.inner.predicted_violation,
            self.inner.hard_feasible
        )
    }
}

fn softness(py: Python<'_>, l1: Option<f64>, quadratic: Option<f64>) -> PyResult<Softness> {
    Ok(match (l1, quadratic) {
        (None, None) => Softness::Hard,
        (l1, q) => {
            let s = Softness::Soft {
                l1: l1.unwrap_or(0.0),
                quadratic: q.unwrap_or(0.0),
            };
            if let Softness::Soft { l1, quadratic } = s {
                if !(l1.is_finite() && l1 > 0.0) {
                    return Err(errors::value_error(
                        py,
                        format!(
                            "`l1` = {l1}: the L1 weight of a soft bound must be finite and > 0"
                        ),
                        Some("l1"),
                        Some(l1.into_pyobject(py)?.into_any().unbind()),
                        Some("finite and > 0"),
                    ));
                }
                if !(quadratic.is_finite() && quadratic >= 0.0) {
                    return Err(errors::value_error(
                        py,
                        format!("`quadratic` = {quadratic}: the quadratic weight must be finite and >= 0"),
                        Some("quadratic"),
                        Some(quadratic.into_pyobject(py)?.into_any().unbind()),
                        Some("finite and >= 0"),
                    ));
                }
            }
            s
        }
    })
}

/// Everything a builder was given, recorded (so the same settings build the dense `Mpc`
/// or, where they fit its problem, the `SparseMpc`).
#[derive(Clone)]
pub struct Spec {
    pub sys: DiscreteSs,
    pub horizon: usize,
    pub q: Option<DMatrix<f64>>,
    pub r: Option<DMatrix<f64>>,
    pub terminal: Option<TerminalWeight>,
    pub outputs: Option<(DMatrix<f64>, DMatrix<f64>)>,
    pub input_bounds: Option<InputBounds>,
    pub state_bounds: Vec<StateBound>,
    pub output_bounds: Vec<StateBound>,
    pub rate_bounds: Vec<StateBound>,
    pub rate_weight: Option<DMatrix<f64>>,
    pub u_ref: Option<Vec<f64>>,
    pub qp: Option<QpSettings>,
    pub check_hard: Option<bool>,
    pub prestabilize: Option<bool>,
}

impl Spec {
    /// The dense MPC's Rust builder of these settings.
    pub fn dense(&self) -> MpcBuilder {
        let mut b = Mpc::builder(&self.sys, self.horizon);
        if self.q.is_some() || self.r.is_some() {
            let (nx, nu) = (self.sys.n_states(), self.sys.n_inputs());
            let q = self.q.clone().unwrap_or_else(|| DMatrix::identity(nx, nx));
            let r = self.r.clone().unwrap_or_else(|| DMatrix::identity(nu, nu));
            b = b.weights(q, r);
        }
        if let Some(t) = &self.terminal {
            b = b.terminal(t.clone());
        }
        if let Some((c, d)) = &self.outputs {
            b = b.outputs(c.clone(), d.clone());
        }
        if let Some(ib) = &self.input_bounds {
            b = b.input_bounds(ib.clone());
        }
        for &sb in &self.state_bounds {
            b = b.state_bound(sb);
        }
        for &ob in &self.output_bounds {
            b = b.output_bound(ob);
        }
        for &rb in &self.rate_bounds {
            b = b.rate_bound(rb);
        }
        if let Some(s) = &self.rate_weight {
            b = b.rate_weight(s.clone());
        }
        if let Some(u) = &self.u_ref {
            b = b.input_reference(u.clone());
        }
        if let Some(qp) = self.qp {
            b = b.qp(qp);
        }
        if let Some(on) = self.check_hard {
            b = b.check_hard_feasibility(on);
        }
        if let Some(on) = self.prestabilize {
            b = b.prestabilize(on);
        }
        b
    }
}

/// Builder of an MPC on a `DiscreteSystem` (the Rust `Mpc::builder`): chain the settings,
/// then `build()` (the dense `Mpc`) or `build_sparse()` (the `SparseMpc`, for the settings
/// its problem has). Defaults: `Q = I`, `R = I`, no terminal cost, no bounds, `u_ref = 0`.
/// Sizes are checked as each setting is given; the whole design when it is built
/// (`ColiftValueError` naming the setting).
#[pyclass(module = "colift", name = "MpcBuilder")]
pub struct PyMpcBuilder {
    pub spec: Spec,
    nx: usize,
    nu: usize,
    ny: usize,
}

/// Which bound list a bound goes to (the three share their checks).
#[derive(Clone, Copy)]
enum BoundKind {
    State,
    Output,
    Rate,
}

impl PyMpcBuilder {
    /// A square weight argument of size `n`.
    fn square(
        py: Python<'_>,
        m: &Bound<'_, PyAny>,
        key: &str,
        n: usize,
        name: &str,
    ) -> PyResult<DMatrix<f64>> {
        matrix(
            py,
            m,
            key,
            Some(n),
            Some(n),
            &format!("{name} x {name} with {name} = {n}"),
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn bound<'py>(
        mut slf: PyRefMut<'py, Self>,
        py: Python<'py>,
        kind: BoundKind,
        index: usize,
        lower: f64,
        upper: f64,
        l1: Option<f64>,
        quadratic: Option<f64>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let n = match kind {
            BoundKind::State => slf.nx,
            BoundKind::Output => slf.ny,
            BoundKind::Rate => slf.nu,
        };
        let b = state_bound(py, "index", index, n, lower, upper, l1, quadratic)?;
        match kind {
            BoundKind::State => slf.spec.state_bounds.push(b),
            BoundKind::Output => slf.spec.output_bounds.push(b),
            BoundKind::Rate => slf.spec.rate_bounds.push(b),
        }
        Ok(slf)
    }
}

#[pymethods]
impl PyMpcBuilder {
    #[new]
    pub fn new(py: Python<'_>, sys: &PyDiscrete, horizon: i64) -> PyResult<Self> {
        if !(1..=colift::control::MAX_HORIZON as i64).contains(&horizon) {
            return Err(errors::mpc(
                py,
                &colift::control::MpcError::Horizon(horizon.max(0) as usize),
            ));
        }
        let s = &sys.inner;
        Ok(PyMpcBuilder {
            spec: Spec {
                sys: s.clone(),
                horizon: horizon as usize,
                q: None,
                r: None,
                terminal: None,
                outputs: None,
                input_bounds: None,
                state_bounds: vec![],
                output_bounds: vec![],
                rate_bounds: vec![],
                rate_weight: None,
                u_ref: None,
                qp: None,
                check_hard: None,
                prestabilize: None,
            },
            nx: s.n_states(),
            nu: s.n_inputs(),
            ny: s.n_outputs(),
        })
    }

    /// Stage weights `Q` (n x n, symmetric >= 0) and `R` (m x m, symmetric > 0).
    #[allow(non_snake_case)]
    fn weights<'py>(
        mut slf: PyRefMut<'py, Self>,
        py: Python<'py>,
        Q: &Bound<'py, PyAny>,
        R: &Bound<'py, PyAny>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let (nx, nu) = (slf.nx, slf.nu);
        slf.spec.q = Some(Self::square(py, Q, "Q", nx, "n")?);
        slf.spec.r = Some(Self::square(py, R, "R", nu, "m")?);
        Ok(slf)
    }

    /// Terminal weight: `"stage"` (`Q_N = Q`), `"riccati"` (the LQR cost-to-go) or a
    /// matrix `Q_N` (n x n, symmetric >= 0).
    fn terminal<'py>(
        mut slf: PyRefMut<'py, Self>,
        py: Python<'py>,
        weight: &Bound<'py, PyAny>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let t = if let Ok(name) = weight.extract::<String>() {
            match name.as_str() {
                "stage" | "none" => TerminalWeight::Stage,
                "riccati" => TerminalWeight::Riccati,
                other => {
                    return Err(errors::value_error(
                        py,
                        format!(
                        "`terminal` = {other:?}: must be \"stage\", \"riccati\" or an n x n matrix"
                    ),
                        Some("terminal"),
                        Some(other.into_pyobject(py)?.into_any().unbind()),
                        Some("\"stage\", \"riccati\" or an n x n matrix"),
                    ))
                }
            }
        } else {
            let nx = slf.nx;
            TerminalWeight::Given(Self::square(py, weight, "terminal", nx, "n")?)
        };
        slf.spec.terminal = Some(t);
        Ok(slf)
    }

    /// Outputs `y = C x + D u` for output bounds and output references.
    #[allow(non_snake_case)]
    fn outputs<'py>(
        mut slf: PyRefMut<'py, Self>,
        py: Python<'py>,
        C: &Bound<'py, PyAny>,
        D: &Bound<'py, PyAny>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let (nx, nu) = (slf.nx, slf.nu);
        let c = matrix(py, C, "C", None, Some(nx), &format!("p x n with n = {nx}"))?;
        let p = c.nrows();
        let d = matrix(
            py,
            D,
            "D",
            Some(p),
            Some(nu),
            &format!("p x m with p = {p}, m = {nu}"),
        )?;
        slf.ny = p;
        slf.spec.outputs = Some((c, d));
        Ok(slf)
    }

    /// Hard input bounds `lower <= u <= upper` (m each; a side may be +-inf).
    fn input_bounds<'py>(
        mut slf: PyRefMut<'py, Self>,
        py: Python<'py>,
        lower: &Bound<'py, PyAny>,
        upper: &Bound<'py, PyAny>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let nu = slf.nu;
        let lower = bound_vector(py, lower, "lower", nu)?;
        let upper = bound_vector(py, upper, "upper", nu)?;
        slf.spec.input_bounds = Some(InputBounds { lower, upper });
        Ok(slf)
    }

    /// Bound `lower <= x[index] <= upper` on the predicted states; hard unless `l1` (and
    /// optionally `quadratic`) make it soft with slack cost `l1 s + quadratic s^2`.
    #[pyo3(signature = (index, lower = f64::NEG_INFINITY, upper = f64::INFINITY, *, l1 = None, quadratic = None))]
    fn state_bound<'py>(
        slf: PyRefMut<'py, Self>,
        py: Python<'py>,
        index: usize,
        lower: f64,
        upper: f64,
        l1: Option<f64>,
        quadratic: Option<f64>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        Self::bound(
            slf,
            py,
            BoundKind::State,
            index,
            lower,
            upper,
            l1,
            quadratic,
        )
    }

    /// Bound on output `index` of `y = C x + D u` (needs `outputs`), hard or soft.
    #[pyo3(signature = (index, lower = f64::NEG_INFINITY, upper = f64::INFINITY, *, l1 = None, quadratic = None))]
    fn output_bound<'py>(
        slf: PyRefMut<'py, Self>,
        py: Python<'py>,
        index: usize,
        lower: f64,
        upper: f64,
        l1: Option<f64>,
        quadratic: Option<f64>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        Self::bound(
            slf,
            py,
            BoundKind::Output,
            index,
            lower,
            upper,
            l1,
            quadratic,
        )
    }

    /// Bound on the rate `u_k[index] - u_{k-1}[index]`, hard or soft.
    #[pyo3(signature = (index, lower = f64::NEG_INFINITY, upper = f64::INFINITY, *, l1 = None, quadratic = None))]
    fn rate_bound<'py>(
        slf: PyRefMut<'py, Self>,
        py: Python<'py>,
        index: usize,
        lower: f64,
        upper: f64,
        l1: Option<f64>,
        quadratic: Option<f64>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        Self::bound(slf, py, BoundKind::Rate, index, lower, upper, l1, quadratic)
    }

    /// Weight `S` (m x m, symmetric >= 0) on the input rate `u_k - u_{k-1}`.
    #[allow(non_snake_case)]
    fn rate_weight<'py>(
        mut slf: PyRefMut<'py, Self>,
        py: Python<'py>,
        S: &Bound<'py, PyAny>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let nu = slf.nu;
        slf.spec.rate_weight = Some(Self::square(py, S, "S", nu, "m")?);
        Ok(slf)
    }

    /// Input reference `u_ref` (m) that the stage cost weighs `u` against.
    fn input_reference<'py>(
        mut slf: PyRefMut<'py, Self>,
        py: Python<'py>,
        u_ref: &Bound<'py, PyAny>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let nu = slf.nu;
        slf.spec.u_ref = Some(vector(
            py,
            u_ref,
            "u_ref",
            Some(nu),
            &format!("m = {nu} inputs"),
        )?);
        Ok(slf)
    }

    /// QP solver settings: most active-set changes per solve, optimality tolerance, and the
    /// cold start (`"bulk"`, the default: two rows enter at once in a solve from zero
    /// multipliers; `"empty"`: one at a time).
    #[pyo3(signature = (*, max_iterations = None, tolerance = None, cold_start = None))]
    fn qp<'py>(
        mut slf: PyRefMut<'py, Self>,
        py: Python<'py>,
        max_iterations: Option<u32>,
        tolerance: Option<f64>,
        cold_start: Option<&str>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let mut s = QpSettings::default();
        if let Some(m) = max_iterations {
            s.max_iterations = m;
        }
        if let Some(t) = tolerance {
            s.tolerance = t;
        }
        if let Some(c) = cold_start {
            s.cold_start = match c {
                "bulk" => ColdStart::Bulk,
                "empty" => ColdStart::Empty,
                other => {
                    return Err(errors::value_error(
                        py,
                        format!("`cold_start` = {other:?}: must be \"bulk\" or \"empty\""),
                        Some("cold_start"),
                        Some(other.into_pyobject(py)?.into_any().unbind()),
                        Some("\"bulk\" or \"empty\""),
                    ))
                }
            };
        }
        slf.spec.qp = Some(s);
        Ok(slf)
    }

    /// Whether a step with a predicted violation also solves the hard problem, to report
    /// `StepInfo.hard_feasible`.
    #[pyo3(signature = (on = true))]
    fn check_hard_feasibility(mut slf: PyRefMut<'_, Self>, on: bool) -> PyRefMut<'_, Self> {
        slf.spec.check_hard = Some(on);
        slf
    }

    /// Whether the prediction is pre-stabilized by the LQR gain of `(Q, R)` (default on).
    #[pyo3(signature = (on = true))]
    fn prestabilize(mut slf: PyRefMut<'_, Self>, on: bool) -> PyRefMut<'_, Self> {
        slf.spec.prestabilize = Some(on);
        slf
    }

    /// Checks every setting without building.
    fn validate(&self, py: Python<'_>) -> PyResult<()> {
        self.spec
            .dense()
            .validate()
            .map_err(|e| errors::mpc(py, &e))
    }

    /// Validates and condenses: the `Mpc`.
    #[pyo3(signature = (label = "mpc"))]
    fn build(&self, py: Python<'_>, label: &str) -> PyResult<PyMpc> {
        let b = self.spec.dense();
        let label = label.to_string();
        let mpc = py
            .allow_threads(move || b.build(label))
            .map_err(|e| errors::mpc(py, &e))?;
        Ok(PyMpc::wrap(mpc, self.nx, self.nu, self.ny))
    }

    /// The same problem solved on its sparse, stage-wise form by the Riccati interior-point
    /// method: the `SparseMpc`. Its problem has diagonal `Q` and `R`, the terminal weight
    /// `"stage"` or `"riccati"`, input bounds, state bounds and outputs for output
    /// references; a rate weight, rate or output bounds or a terminal matrix raise
    /// `ColiftValueError` naming the setting (`qp`, `check_hard_feasibility` and
    /// `prestabilize` are the dense solver's and are not used).
    #[pyo3(signature = (label = "sparse-mpc", *, max_iterations = None, tolerance = None, warm_start = None))]
    fn build_sparse(
        &self,
        py: Python<'_>,
        label: &str,
        max_iterations: Option<u32>,
        tolerance: Option<f64>,
        warm_start: Option<bool>,
    ) -> PyResult<crate::sparse::PySparseMpc> {
        let mut ipm = colift::qp::riccati::RiccatiSettings::default();
        if let Some(m) = max_iterations {
            ipm.max_iterations = m;
        }
        if let Some(t) = tolerance {
            ipm.tolerance = t;
        }
        if let Some(w) = warm_start {
            ipm.warm_start = w;
        }
        crate::sparse::PySparseMpc::from_spec(py, &self.spec, label, ipm, self.ny)
    }
}

fn bound_vector(py: Python<'_>, obj: &Bound<'_, PyAny>, key: &str, n: usize) -> PyResult<Vec<f64>> {
    // Bounds may be infinite; NaN is refused.
    let arr = crate::arrays::as_f64(py, obj, key)?;
    let ro = numpy::PyArrayMethods::readonly(&arr);
    let view = ro.as_array();
    let v: Vec<f64> = if view.ndim() == 0 {
        vec![view.iter().copied().next().unwrap_or(0.0); n]
    } else {
        view.iter().copied().collect()
    };
    if view.ndim() > 1 || v.len() != n {
        return Err(errors::value_error(
            py,
            format!(
                "`{key}`: shape {:?}: must be ({n},) or a scalar",
                view.shape()
            ),
            Some(key),
            None,
            Some(&format!("shape ({n},) or a scalar")),
        ));
    }
    if let Some(i) = v.iter().position(|x| x.is_nan()) {
        return Err(errors::value_error(
            py,
            format!("`{key}`: entry {i} is NaN: bounds are numbers or +-inf"),
            Some(key),
            Some(f64::NAN.into_pyobject(py)?.into_any().unbind()),
            Some("numbers or +-inf"),
        ));
    }
    Ok(v)
}

#[allow(clippy::too_many_arguments)]
fn state_bound(
    py: Python<'_>,
    key: &str,
    index: usize,
    n: usize,
    lower: f64,
    upper: f64,
    l1: Option<f64>,
    quadratic: Option<f64>,
) -> PyResult<StateBound> {
    if index >= n {
        return Err(errors::value_error(
            py,
            format!(
                "`{key}` = {index}: out of range (0 to {})",
                n.saturating_sub(1)
            ),
            Some(key),
            Some(index.into_pyobject(py)?.into_any().unbind()),
            Some(&format!("0 to {}", n.saturating_sub(1))),
        ));
    }
    if lower.is_nan() || upper.is_nan() {
        return Err(errors::value_error(
            py,
            "bounds are numbers or +-inf, not NaN",
            Some(if lower.is_nan() { "lower" } else { "upper" }),
            None,
            Some("numbers or +-inf"),
        ));
    }
    Ok(StateBound {
        index,
        lower,
        upper,
        softness: softness(py, l1, quadratic)?,
    })
}

/// The reference of a `step_with`: either `x_ref` (with an optional `u_ref`) or `y_ref`,
/// read into the buffers given (shared by the dense and the sparse MPC).
pub fn read_reference<'a>(
    py: Python<'_>,
    (x_ref, u_ref, y_ref): (
        Option<&Bound<'_, PyAny>>,
        Option<&Bound<'_, PyAny>>,
        Option<&Bound<'_, PyAny>>,
    ),
    r: &'a mut [f64],
    ur: &'a mut [f64],
    yr: &'a mut [f64],
) -> PyResult<Reference<'a>> {
    match (x_ref, y_ref) {
        (Some(x), None) => {
            read_into(py, x, "x_ref", r, "n states")?;
            let u = match u_ref {
                Some(u) => {
                    read_into(py, u, "u_ref", ur, "m inputs")?;
                    Some(&*ur)
                }
                None => None,
            };
            Ok(Reference::State { x: &*r, u })
        }
        (None, Some(y)) if u_ref.is_none() => {
            read_into(py, y, "y_ref", yr, "p outputs")?;
            Ok(Reference::Output(&*yr))
        }
        _ => Err(errors::value_error(
            py,
            "give either `x_ref` (and optionally `u_ref`) or `y_ref`",
            Some("x_ref"),
            None,
            Some("x_ref (with u_ref) or y_ref"),
        )),
    }
}

/// What the dense and the sparse MPC share for their bindings: the general step, the plan.
pub trait Solver: Controller {
    /// `step_with` of the Rust type.
    fn solve(&mut self, p: &StepParams<'_>, u: &mut [f64]) -> Result<StepInfo, MpcError>;
    /// The last plan's row-major inputs and states, if any.
    fn last_plan(&mut self) -> Option<(Vec<f64>, Vec<f64>)>;
    /// Horizon N.
    fn n_horizon(&self) -> usize;
}

impl Solver for Mpc {
    fn solve(&mut self, p: &StepParams<'_>, u: &mut [f64]) -> Result<StepInfo, MpcError> {
        self.step_with(p, u)
    }
    fn last_plan(&mut self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.plan().map(|p| (p.inputs.to_vec(), p.states.to_vec()))
    }
    fn n_horizon(&self) -> usize {
        self.horizon()
    }
}

impl Solver for SparseMpc {
    fn solve(&mut self, p: &StepParams<'_>, u: &mut [f64]) -> Result<StepInfo, MpcError> {
        self.step_with(p, u)
    }
    fn last_plan(&mut self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.last_info()?;
        let s = self.solver();
        Some((s.inputs().to_vec(), s.states().to_vec()))
    }
    fn n_horizon(&self) -> usize {
        self.horizon()
    }
}

/// The first argument and reference of a controller's `step(x, x_ref)`.
pub const STATE_WHAT: &str = "n states in the system's order";

/// The body of the `Mpc` and `SparseMpc` bindings: the controller and its step buffers.
pub struct MpcCore<T> {
    pub inner: T,
    pub nx: usize,
    pub nu: usize,
    buf: Buffers,
    u_prev: Vec<f64>,
    u_ref: Vec<f64>,
    y_ref: Vec<f64>,
}

type Tables<'py> = (
    Bound<'py, numpy::PyArray2<f64>>,
    Bound<'py, numpy::PyArray2<f64>>,
);

impl<T: Solver> MpcCore<T> {
    /// The binding's state for `inner` with `nx` states, `nu` inputs, `ny` outputs.
    pub fn new(inner: T, nx: usize, nu: usize, ny: usize) -> Self {
        MpcCore {
            inner,
            nx,
            nu,
            buf: Buffers::new(nx, nx, nu),
            u_prev: vec![0.0; nu],
            u_ref: vec![0.0; nu],
            y_ref: vec![0.0; ny],
        }
    }

    /// `step(x, x_ref, out)`.
    pub fn step<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        x_ref: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyAny>, PyStepInfo)> {
        self.buf
            .read(py, ("x", x, STATE_WHAT), ("x_ref", x_ref, STATE_WHAT))?;
        let b = &mut self.buf;
        let info = self.inner.step(&b.a, &b.r, &mut b.u);
        Ok((self.buf.output(py, out)?, PyStepInfo { inner: info }))
    }

    /// `step_with(x, u_prev=, x_ref=, u_ref=, y_ref=, out=)` (`u_prev` zeros when None).
    #[allow(clippy::too_many_arguments)]
    pub fn step_with<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u_prev: Option<&Bound<'py, PyAny>>,
        x_ref: Option<&Bound<'py, PyAny>>,
        u_ref: Option<&Bound<'py, PyAny>>,
        y_ref: Option<&Bound<'py, PyAny>>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyAny>, PyStepInfo)> {
        let b = &mut self.buf;
        read_into(py, x, "x", &mut b.a, "n states")?;
        match u_prev {
            Some(u) => read_into(py, u, "u_prev", &mut self.u_prev, "m inputs")?,
            None => self.u_prev.fill(0.0),
        }
        let reference = read_reference(
            py,
            (x_ref, u_ref, y_ref),
            &mut b.r,
            &mut self.u_ref,
            &mut self.y_ref,
        )?;
        let p = StepParams {
            x: &b.a,
            reference,
            u_prev: &self.u_prev,
        };
        let info = self
            .inner
            .solve(&p, &mut b.u)
            .map_err(|e| errors::mpc(py, &e))?;
        Ok((self.buf.output(py, out)?, PyStepInfo { inner: info }))
    }

    /// `time_steps(xs, refs)`: reset, the Rust steps in one Rust loop, ns.
    pub fn time_steps(
        &mut self,
        py: Python<'_>,
        xs: &Bound<'_, PyAny>,
        refs: &Bound<'_, PyAny>,
    ) -> PyResult<u64> {
        self.inner.reset();
        let (c, u) = (&mut self.inner, &mut self.buf.u);
        time_steps(py, (xs, self.nx), (refs, self.nx), &mut |x, r| {
            std::hint::black_box(c.step(x, r, u));
        })
    }

    /// `plan()`: `(inputs (N, m), states (N, n))` of the last step.
    pub fn plan<'py>(&mut self, py: Python<'py>) -> Option<Tables<'py>> {
        let (inputs, states) = self.inner.last_plan()?;
        let n = inputs.len() / self.nu.max(1);
        Some((
            table(py, inputs, n, self.nu),
            table(py, states[..n * self.nx].to_vec(), n, self.nx),
        ))
    }

    /// `Class(label=.., horizon=.., n_states=.., n_inputs=..)`.
    pub fn repr(&self, class: &str) -> String {
        format!(
            "{class}(label={:?}, horizon={}, n_states={}, n_inputs={})",
            self.inner.label(),
            self.inner.n_horizon(),
            self.nx,
            self.nu
        )
    }
}

/// A built MPC. `step(x, x_ref)` returns `(u, StepInfo)`; pass `out=` (a float64 array of
/// length m) to have `u` written there instead of a new array.
#[pyclass(module = "colift", name = "Mpc")]
pub struct PyMpc {
    pub(crate) core: MpcCore<Mpc>,
}

impl PyMpc {
    fn wrap(inner: Mpc, nx: usize, nu: usize, ny: usize) -> Self {
        PyMpc {
            core: MpcCore::new(inner, nx, nu, ny),
        }
    }
}

#[pymethods]
impl PyMpc {
    /// The study's MPC (N = 12, Q = I, R = 0.004 I, the ball bound |x| <= L soft with L1
    /// weight 100, lifts in [-35, 30] N) on the study's linear model at `ts`.
    #[staticmethod]
    #[pyo3(signature = (params = None, ts = 0.2))]
    fn study(py: Python<'_>, params: Option<&PyParams>, ts: f64) -> PyResult<Self> {
        let (d, settings, bounds) = study_design(py, params, ts)?;
        let mpc = Mpc::new("mpc", &d, &bounds, settings).map_err(|e| errors::mpc(py, &e))?;
        Ok(PyMpc::wrap(mpc, d.n_states(), d.n_inputs(), d.n_outputs()))
    }

    /// The builder on `sys` with horizon N (same as `MpcBuilder(sys, horizon)`).
    #[staticmethod]
    fn builder(py: Python<'_>, sys: &PyDiscrete, horizon: i64) -> PyResult<PyMpcBuilder> {
        PyMpcBuilder::new(py, sys, horizon)
    }

    /// One step for state `x` and state reference `x_ref` (n each), with the builder's
    /// input reference and, as `u_prev`, the input this controller returned last.
    /// Returns `(u, info)`; `u` is `out` when given. NaN or infinity in `x` or `x_ref`
    /// raises `ColiftValueError`.
    #[pyo3(signature = (x, x_ref, out = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        x_ref: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyAny>, PyStepInfo)> {
        self.core.step(py, x, x_ref, out)
    }

    /// A step with everything given: state `x`, previous input `u_prev`, and either a
    /// state reference `x_ref` (with an optional input reference `u_ref`) or an output
    /// reference `y_ref` (tracked through its steady-state target; needs `outputs`).
    #[pyo3(signature = (x, *, u_prev, x_ref = None, u_ref = None, y_ref = None, out = None))]
    #[allow(clippy::too_many_arguments)]
    fn step_with<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u_prev: &Bound<'py, PyAny>,
        x_ref: Option<&Bound<'py, PyAny>>,
        u_ref: Option<&Bound<'py, PyAny>>,
        y_ref: Option<&Bound<'py, PyAny>>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyAny>, PyStepInfo)> {
        self.core
            .step_with(py, x, Some(u_prev), x_ref, u_ref, y_ref, out)
    }

    /// Benchmark reference: resets, then runs the Rust step over the rows of `xs` and
    /// `refs` (K x n each) in one Rust loop, and returns the elapsed nanoseconds (the same
    /// steps `step` makes from Python, without the binding: their difference is the
    /// binding's cost). Used by `bench/step_overhead.py`.
    fn time_steps(
        &mut self,
        py: Python<'_>,
        xs: &Bound<'_, PyAny>,
        refs: &Bound<'_, PyAny>,
    ) -> PyResult<u64> {
        self.core.time_steps(py, xs, refs)
    }

    /// Forgets the warm start (before a new run).
    fn reset(&mut self) {
        self.core.inner.reset();
    }

    /// The plan of the last step: `(inputs (N, m), states (N, n))` (states `x_1..x_N`), or
    /// None before a step.
    fn plan<'py>(&mut self, py: Python<'py>) -> Option<Tables<'py>> {
        self.core.plan(py)
    }

    /// Horizon N.
    #[getter]
    fn horizon(&self) -> usize {
        self.core.inner.horizon()
    }
    /// Number of states n.
    #[getter]
    fn n_states(&self) -> usize {
        self.core.nx
    }
    /// Number of inputs m.
    #[getter]
    fn n_inputs(&self) -> usize {
        self.core.nu
    }
    /// Label.
    #[getter]
    fn label(&self) -> String {
        self.core.inner.label().to_string()
    }
    fn __repr__(&self) -> String {
        self.core.repr("Mpc")
    }
}

/// The study's design at `ts`: the linear model sampled, the MPC settings, the lift bounds.
pub fn study_design(
    py: Python<'_>,
    params: Option<&PyParams>,
    ts: f64,
) -> PyResult<(DiscreteSs, MpcSettings, InputBounds)> {
    let p = params.map_or_else(Params::study, |p| p.inner.clone());
    let sys = paper_linear(&p).map_err(|e| errors::param(py, &e))?;
    let d = c2d(&sys, ts).map_err(|e| errors::lti(py, &e))?;
    let settings = MpcSettings::study(StateLayout::new(p.n_drones()), p.half_length);
    Ok((d, settings, InputBounds::study(p.n_drones())))
}
