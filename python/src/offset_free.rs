//! Offset-free MPC from Python: the disturbance model (`colift::estimate::DisturbanceModel`:
//! the exact model linearized at rest with a load force, a force on the ball and a lift
//! bias per drone as extra inputs) and `colift::control::OffsetFreeMpc` (the MPC fed by the
//! disturbance-augmented Kalman filter, its steady-state target recomputed from the
//! estimated disturbance every step). `step(y, x_ref) -> (u, OffsetFreeInfo)` from the
//! measurements of a `SensorSet`.

use crate::arrays::{matrix, to_py1, to_py2, vector};
use crate::errors::{self, value_error};
use crate::estimate::{estimate_error, PySensorSet};
use crate::linear::PyDiscrete;
use crate::model::PyModel;
use crate::mpc::{PyMpc, PyStepInfo};
use crate::stepping::{time_steps, Buffers};
use colift::control::{Controller, InputBounds, MpcSettings, OffsetFreeMpc};
use colift::estimate::{DisturbanceModel, OffsetFreeEstimator};
use colift::model::{Multibody, Params, Quantity, StateLayout};
use nalgebra::DMatrix;
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;

/// The plant model with its disturbance channels: `x+ = A x + B u + B_d d`.
#[pyclass(module = "colift", name = "DisturbanceModel", frozen)]
pub struct PyDisturbanceModel {
    pub inner: DisturbanceModel,
    /// The beam's half length `L` (the default MPC's ball bound).
    half_length: f64,
}

#[pymethods]
impl PyDisturbanceModel {
    /// The model of `model` (a `Model`, the exact one with the study's parameters by
    /// default; without drag: the design model) linearized at rest and sampled at `ts`,
    /// with `d = [load_force_x, ball_force_x, bias1, .., biasM]`: a horizontal force at
    /// the beam's centre, one on the ball (N) and a lift bias per drone (N, through `B`).
    #[staticmethod]
    #[pyo3(signature = (model = None, ts = 0.2))]
    fn load_and_bias(py: Python<'_>, model: Option<&PyModel>, ts: f64) -> PyResult<Self> {
        let m = match model {
            Some(m) => m.inner.clone(),
            None => Multibody::new(
                &Params::study(),
                colift::model::Variant::Exact,
                colift::model::Ball::Sliding,
            )
            .map_err(|e| errors::param(py, &e))?,
        };
        if !(ts.is_finite() && ts > 0.0) {
            return Err(value_error(
                py,
                format!("`ts` = {ts}: must be finite and > 0"),
                Some("ts"),
                errors::obj(py, ts),
                Some("finite and > 0, s"),
            ));
        }
        let half_length = m.params().half_length;
        let inner = py
            .allow_threads(|| DisturbanceModel::load_and_bias(&m, ts))
            .map_err(|e| estimate_error(py, &e))?;
        Ok(PyDisturbanceModel { inner, half_length })
    }

    /// The plant part `x+ = A x + B u` (a `DiscreteSystem`).
    #[getter]
    fn plant(&self) -> PyDiscrete {
        PyDiscrete {
            inner: self.inner.plant().clone(),
        }
    }
    /// `A` (n x n).
    #[getter(A)]
    fn a<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, &self.inner.plant().a)
    }
    /// `B` (n x m).
    #[getter(B)]
    fn b<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, &self.inner.plant().b)
    }
    /// `B_d` (n x n_d).
    #[getter(B_d)]
    fn b_d<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, self.inner.b_d())
    }
    /// Names of the disturbances.
    #[getter]
    fn names(&self) -> Vec<String> {
        self.inner.names().to_vec()
    }
    /// Number of disturbances.
    #[getter]
    fn n_disturbances(&self) -> usize {
        self.inner.n_disturbances()
    }
    /// The augmented model `[x; d]+ = [[A, B_d], [0, I]] [x; d] + [B; 0] u`.
    fn augmented(&self) -> PyDiscrete {
        PyDiscrete {
            inner: self.inner.augmented(),
        }
    }
    /// Names of the augmented states: the plant's, then `d_<name>`.
    #[getter]
    fn augmented_names(&self) -> Vec<String> {
        self.inner.augmented_names()
    }
}

/// What one offset-free step computed beside the input.
#[pyclass(module = "colift", name = "OffsetFreeInfo", frozen)]
pub struct PyOffsetFreeInfo {
    /// The MPC's step on the deviations (status, iterations, violations).
    #[pyo3(get)]
    step: PyStepInfo,
    x_hat: Vec<f64>,
    d_hat: Vec<f64>,
    x_s: Vec<f64>,
    u_s: Vec<f64>,
}

#[pymethods]
impl PyOffsetFreeInfo {
    /// The status of the MPC's step (`solved`, .., `bad_input` when no target exists).
    #[getter]
    fn status(&self) -> &'static str {
        crate::mpc::status_name(self.step.inner.status)
    }
    /// The plant-state estimate after the update.
    #[getter]
    fn x_hat<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_py1(py, &self.x_hat)
    }
    /// The disturbance estimate after the update (`DisturbanceModel.names`' order).
    #[getter]
    fn d_hat<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_py1(py, &self.d_hat)
    }
    /// The target state: `x_s = A x_s + B u_s + B_d d_hat`, `H x_s = H x_ref`.
    #[getter]
    fn x_s<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_py1(py, &self.x_s)
    }
    /// The target input `u_s`.
    #[getter]
    fn u_s<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_py1(py, &self.u_s)
    }
    fn __repr__(&self) -> String {
        format!(
            "OffsetFreeInfo(status={:?}, d_hat={:?}, u_s={:?})",
            self.status(),
            self.d_hat,
            self.u_s
        )
    }
}

/// The offset-free MPC (`colift::control::OffsetFreeMpc`).
#[pyclass(module = "colift", name = "OffsetFreeMpc")]
pub struct PyOffsetFreeMpc {
    inner: OffsetFreeMpc,
    nx: usize,
    buf: Buffers,
}

/// The study's controlled outputs for two drones: the ball's position and the mean altitude.
fn study_outputs(layout: StateLayout) -> DMatrix<f64> {
    let n = layout.n_drones;
    let mut h = DMatrix::zeros(layout.n_inputs(), layout.n_states());
    h[(0, layout.position(Quantity::BallPosition))] = 1.0;
    for i in 0..n {
        h[(1, layout.position(Quantity::Altitude(i)))] = 1.0 / n as f64;
    }
    h
}

#[pymethods]
impl PyOffsetFreeMpc {
    /// `OffsetFreeMpc(model, sensors, Q_x, Q_d, *, mpc=None, H=None, lower=None,
    /// upper=None)`: the filter of the augmented `model` (a `DisturbanceModel`) on
    /// `sensors` (its `C` and `R`; at least as many rows as disturbances, the augmented
    /// pair detectable), process noise `Q_x` (n x n) on the states and `Q_d` (n_d x n_d,
    /// the disturbances' random walk: the filter's speed); `mpc` a dense `Mpc` on
    /// `model.plant` (default: the study's MPC; its input bounds bound `u - u_s`); `H` the
    /// controlled outputs (m x n, one per input; default for two drones: the ball's
    /// position and the mean altitude); the input `u = u_s + du` clipped to `lower`,
    /// `upper` (default `[-35, 30]` N).
    #[new]
    #[pyo3(signature = (model, sensors, Q_x, Q_d, *, mpc = None, H = None, lower = None, upper = None, label = "offset-free mpc"))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        model: &PyDisturbanceModel,
        sensors: &PySensorSet,
        Q_x: &Bound<'_, PyAny>,
        Q_d: &Bound<'_, PyAny>,
        mpc: Option<&PyMpc>,
        H: Option<&Bound<'_, PyAny>>,
        lower: Option<&Bound<'_, PyAny>>,
        upper: Option<&Bound<'_, PyAny>>,
        label: &str,
    ) -> PyResult<Self> {
        let dm = &model.inner;
        let plant = dm.plant();
        let (n, m, nd) = (plant.n_states(), plant.n_inputs(), dm.n_disturbances());
        crate::estimate::check_sys(
            py,
            &PyDiscrete {
                inner: plant.clone(),
            },
            sensors,
        )?;
        let q_x = matrix(
            py,
            Q_x,
            "Q_x",
            Some(n),
            Some(n),
            "the states' process noise",
        )?;
        let q_d = matrix(
            py,
            Q_d,
            "Q_d",
            Some(nd),
            Some(nd),
            "the disturbances' random walk",
        )?;
        let set = &sensors.inner;
        let est = OffsetFreeEstimator::new(dm, &set.c(), &set.r(), &set.names(), &q_x, &q_d)
            .map_err(|e| estimate_error(py, &e))?;
        let layout = StateLayout::new(m);
        let h = match H {
            Some(h) => matrix(
                py,
                h,
                "H",
                Some(m),
                Some(n),
                "one controlled output per input",
            )?,
            None if m == 2 => study_outputs(layout),
            None => {
                return Err(value_error(
                    py,
                    format!("`H`: no default for {m} drones: give the {m} controlled outputs"),
                    Some("H"),
                    None,
                    Some(&format!("an {m} x {n} matrix")),
                ))
            }
        };
        let study = InputBounds::study(m);
        let bound = |v: Option<&Bound<'_, PyAny>>, key: &str, d: Vec<f64>| match v {
            Some(v) => vector(py, v, key, Some(m), "one lift bound per drone, N"),
            None => Ok(d),
        };
        let bounds = InputBounds {
            lower: bound(lower, "lower", study.lower.clone())?,
            upper: bound(upper, "upper", study.upper.clone())?,
        };
        let mpc = match mpc {
            Some(p) => {
                if (p.core.nx, p.core.nu) != (n, m) {
                    return Err(value_error(
                        py,
                        format!(
                            "`mpc`: {} states, {} inputs: must be an MPC on the model's plant ({n}, {m})",
                            p.core.nx, p.core.nu
                        ),
                        Some("mpc"),
                        None,
                        Some("an Mpc built on model.plant"),
                    ));
                }
                p.core.inner.clone()
            }
            None => MpcSettings::study(layout, model.half_length)
                .builder(plant, &study)
                .build("mpc")
                .map_err(|e| errors::mpc(py, &e))?,
        };
        let inner = OffsetFreeMpc::new(label, mpc, bounds, dm, est, set.c(), h)
            .map_err(|e| errors::mpc(py, &e))?;
        Ok(PyOffsetFreeMpc {
            inner,
            nx: n,
            buf: Buffers::new(set.len(), n, m),
        })
    }

    /// One step from the measurements `y` (the sensor set's rows) and the state reference
    /// `x_ref` (n; only `H x_ref` is tracked): the filter's update, the target `(x_s, u_s)`
    /// for the estimated disturbance, the MPC on the deviations, `u = u_s + du` clipped, the
    /// filter's prediction with it. Returns `(u, OffsetFreeInfo)`; `u` is `out` when given.
    /// NaN or infinity raises `ColiftValueError`.
    #[pyo3(signature = (y, x_ref, out = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        y: &Bound<'py, PyAny>,
        x_ref: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyAny>, PyOffsetFreeInfo)> {
        self.buf.read(
            py,
            (
                "y",
                y,
                "one measurement per sensor, in the sensor set's order",
            ),
            ("x_ref", x_ref, crate::mpc::STATE_WHAT),
        )?;
        let b = &mut self.buf;
        let info = self.inner.step_measured(&b.a, &b.r, &mut b.u);
        let est = own(&self.inner);
        let result = PyOffsetFreeInfo {
            step: PyStepInfo { inner: info },
            x_hat: est.state().to_vec(),
            d_hat: est.disturbance().to_vec(),
            x_s: self.inner.target_state().to_vec(),
            u_s: self.inner.target_input().to_vec(),
        };
        Ok((self.buf.output(py, out)?, result))
    }

    /// The plant-state estimate.
    #[getter]
    fn x_hat<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_py1(py, own(&self.inner).state())
    }
    /// The disturbance estimate.
    #[getter]
    fn d_hat<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_py1(py, own(&self.inner).disturbance())
    }
    /// The augmented filter's steady-state gain (n + n_d x p).
    #[getter(L)]
    fn gain<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, own(&self.inner).filter().gain())
    }

    /// Forgets the warm start and sets the estimate back to zero.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// Benchmark reference (as `Mpc.time_steps`): resets, runs the Rust step over the rows
    /// of `ys` (K x p) and `refs` (K x n) in one Rust loop, returns the elapsed nanoseconds.
    fn time_steps(
        &mut self,
        py: Python<'_>,
        ys: &Bound<'_, PyAny>,
        refs: &Bound<'_, PyAny>,
    ) -> PyResult<u64> {
        self.inner.reset();
        let p = self.buf.a.len();
        let (c, u) = (&mut self.inner, &mut self.buf.u);
        let ns = time_steps(py, (ys, p), (refs, self.nx), &mut |y, r| {
            std::hint::black_box(c.step_measured(y, r, u));
        });
        self.inner.reset();
        ns
    }

    /// Label.
    #[getter]
    fn label(&self) -> String {
        self.inner.label().to_string()
    }
}

/// The controller's own filter (`OffsetFreeMpc(..)` always builds one).
fn own(inner: &OffsetFreeMpc) -> &OffsetFreeEstimator {
    inner
        .estimator()
        .expect("the Python OffsetFreeMpc is built with its own filter")
}
