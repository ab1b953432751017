//! The sparse MPC from Python: `colift::control::SparseMpc` (the MPC's stage-wise problem
//! solved by the Riccati interior-point method, cost linear in the horizon), built by the
//! same `MpcBuilder` as the dense `Mpc` (`build_sparse()`, or `SparseMpc.builder`), stepped
//! as the dense one: `step(x, x_ref, out=None) -> (u, StepInfo)`, allocation-free.

use crate::errors;
use crate::linear::PyDiscrete;
use crate::model::PyParams;
use crate::mpc::{status_name, study_design, MpcCore, PyMpcBuilder, PyStepInfo, Spec};
use colift::control::{
    Controller, InputBounds, MpcError, MpcSettings, SparseMpc, StepStatus, Terminal, TerminalWeight,
};
use colift::qp::riccati::RiccatiSettings;
use colift::qp::QpStatus;
use nalgebra::DMatrix;
use pyo3::prelude::*;

/// The diagonal of a weight the sparse problem needs diagonal.
fn diagonal(py: Python<'_>, key: &str, m: &DMatrix<f64>) -> PyResult<Vec<f64>> {
    let off = (0..m.nrows())
        .flat_map(|i| (0..m.ncols()).map(move |j| (i, j)))
        .any(|(i, j)| i != j && m[(i, j)] != 0.0);
    if off {
        return Err(errors::value_error(
            py,
            format!("`{key}`: not diagonal: the sparse MPC weighs each state and input alone"),
            Some(key),
            None,
            Some("a diagonal matrix (for the sparse MPC)"),
        ));
    }
    Ok(m.diagonal().iter().copied().collect())
}

/// A dense-only setting given to `build_sparse`.
fn dense_only(py: Python<'_>, key: &str) -> PyErr {
    errors::value_error(
        py,
        format!("`{key}`: the sparse MPC's problem has no {key} (the dense `build()` has)"),
        Some(key),
        None,
        Some("weights (diagonal), terminal \"stage\" or \"riccati\", input_bounds, state_bound, outputs, input_reference"),
    )
}

/// The sparse MPC. `step(x, x_ref)` returns `(u, StepInfo)` as the dense `Mpc`'s does, with
/// the interior point's iterations; `ipm_info()` the last solve's complementarity and
/// residual.
#[pyclass(module = "colift", name = "SparseMpc")]
pub struct PySparseMpc {
    core: MpcCore<SparseMpc>,
}

impl PySparseMpc {
    fn wrap(inner: SparseMpc, nx: usize, nu: usize, ny: usize) -> Self {
        PySparseMpc {
            core: MpcCore::new(inner, nx, nu, ny),
        }
    }

    /// The sparse MPC of a builder's settings (`MpcBuilder.build_sparse`).
    pub fn from_spec(
        py: Python<'_>,
        spec: &Spec,
        label: &str,
        ipm: RiccatiSettings,
        ny: usize,
    ) -> PyResult<Self> {
        // The dense checks first: the same settings give the same errors.
        spec.dense().validate().map_err(|e| errors::mpc(py, &e))?;
        let (nx, nu) = (spec.sys.n_states(), spec.sys.n_inputs());
        if spec.rate_weight.is_some() {
            return Err(dense_only(py, "rate_weight"));
        }
        if !spec.rate_bounds.is_empty() {
            return Err(dense_only(py, "rate_bound"));
        }
        if !spec.output_bounds.is_empty() {
            return Err(dense_only(py, "output_bound"));
        }
        let terminal = match &spec.terminal {
            None | Some(TerminalWeight::Stage) => Terminal::None,
            Some(TerminalWeight::Riccati) => Terminal::Riccati,
            Some(TerminalWeight::Given(_)) => return Err(dense_only(py, "terminal")),
        };
        let q = match &spec.q {
            Some(q) => diagonal(py, "Q", q)?,
            None => vec![1.0; nx],
        };
        let r = match &spec.r {
            Some(r) => diagonal(py, "R", r)?,
            None => vec![1.0; nu],
        };
        let settings = MpcSettings {
            horizon: spec.horizon,
            q,
            r,
            terminal,
            state_bounds: spec.state_bounds.clone(),
            qp: Default::default(),
            check_hard_feasibility: false,
        };
        let bounds = spec.input_bounds.clone().unwrap_or(InputBounds {
            lower: vec![f64::NEG_INFINITY; nu],
            upper: vec![f64::INFINITY; nu],
        });
        let sys = spec.sys.clone();
        let label = label.to_string();
        let built: Result<SparseMpc, MpcError> = py.allow_threads(|| {
            let mut m = SparseMpc::new(label, &sys, &bounds, &settings, ipm)?;
            if let Some((c, d)) = &spec.outputs {
                m = m.with_outputs(&sys, c, d)?;
            }
            if let Some(u) = &spec.u_ref {
                m = m.with_input_reference(u.clone())?;
            }
            Ok(m)
        });
        let m = built.map_err(|e| errors::mpc(py, &e))?;
        Ok(Self::wrap(m, nx, nu, ny))
    }
}

#[pymethods]
impl PySparseMpc {
    /// The study's MPC (as `Mpc.study`) solved by the Riccati interior point.
    #[staticmethod]
    #[pyo3(signature = (params = None, ts = 0.2))]
    fn study(py: Python<'_>, params: Option<&PyParams>, ts: f64) -> PyResult<Self> {
        let (d, settings, bounds) = study_design(py, params, ts)?;
        let m = SparseMpc::new("sparse-mpc", &d, &bounds, &settings, Default::default())
            .map_err(|e| errors::mpc(py, &e))?;
        Ok(Self::wrap(m, d.n_states(), d.n_inputs(), d.n_outputs()))
    }

    /// The builder on `sys` with horizon N (`MpcBuilder(sys, horizon)`; finish it with
    /// `build_sparse()`).
    #[staticmethod]
    fn builder(py: Python<'_>, sys: &PyDiscrete, horizon: i64) -> PyResult<PyMpcBuilder> {
        PyMpcBuilder::new(py, sys, horizon)
    }

    /// One step for state `x` and state reference `x_ref` (n each) with the builder's input
    /// reference. Returns `(u, info)`; `u` is `out` when given. A solve that does not end
    /// `solved` returns the last iterate's first input clipped to the bounds (status says
    /// which). NaN or infinity in `x` or `x_ref` raises `ColiftValueError`.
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

    /// A step with either a state reference `x_ref` (and optionally an input reference
    /// `u_ref`) or an output reference `y_ref` (through its steady-state target; needs
    /// `outputs`). (No `u_prev`: the sparse problem has no rate terms.)
    #[pyo3(signature = (x, *, x_ref = None, u_ref = None, y_ref = None, out = None))]
    fn step_with<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        x_ref: Option<&Bound<'py, PyAny>>,
        u_ref: Option<&Bound<'py, PyAny>>,
        y_ref: Option<&Bound<'py, PyAny>>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyAny>, PyStepInfo)> {
        self.core.step_with(py, x, None, x_ref, u_ref, y_ref, out)
    }

    /// The last solve of the interior point: `(status, iterations, mu, residual)` (status as
    /// `StepInfo.status`'s names: `solved`, `max_iterations`, `infeasible`,
    /// `numerical_error`), or None before a step.
    fn ipm_info(&self) -> Option<(&'static str, u32, f64, f64)> {
        self.core.inner.last_info().map(|r| {
            let status = match r.status {
                QpStatus::Solved => StepStatus::Solved,
                QpStatus::MaxIterations => StepStatus::MaxIterations,
                QpStatus::Infeasible => StepStatus::Infeasible,
                QpStatus::NumericalError => StepStatus::NumericalError,
            };
            (status_name(status), r.iterations, r.mu, r.residual)
        })
    }

    /// Benchmark reference (as `Mpc.time_steps`): resets, runs the Rust step over the rows
    /// of `xs` and `refs` (K x n) in one Rust loop, returns the elapsed nanoseconds.
    fn time_steps(
        &mut self,
        py: Python<'_>,
        xs: &Bound<'_, PyAny>,
        refs: &Bound<'_, PyAny>,
    ) -> PyResult<u64> {
        self.core.time_steps(py, xs, refs)
    }

    /// Forgets the warm start.
    fn reset(&mut self) {
        self.core.inner.reset();
    }

    /// The plan of the last solve: `(inputs (N, m), states (N, n))`, or None before a step.
    fn plan<'py>(
        &mut self,
        py: Python<'py>,
    ) -> Option<(
        Bound<'py, numpy::PyArray2<f64>>,
        Bound<'py, numpy::PyArray2<f64>>,
    )> {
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
        self.core.repr("SparseMpc")
    }
}
