//! The estimators of `colift::estimate`: sensor sets (`C`, `R` from named sensors), the
//! observability report (rank, unobservable directions named by state, detectability, the
//! finite-horizon Gramian, per drone), the minimal sensor sets, and the steady-state and
//! time-varying Kalman filters. Reports go to `colift._estimate` as dicts, which makes them
//! dataclasses; the filters are classes whose `predict` / `update` copy the inputs into
//! the Rust filter (no other allocation than the returned objects).

use crate::arrays::{matrix, read_into, to_py1, to_py2, vector, vector_any};
use crate::errors::{self, obj, value_error};
use crate::linear::PyDiscrete;
use colift::estimate::{
    self, Direction, EstimateError, Measured, Requirement, Sensor, SensorSet, SteadyStateKalman,
    TimeVaryingKalman, Unobservable, UpdateInfo,
};
use nalgebra::{Complex, DMatrix};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The sensor names, for messages.
const SENSOR_NAMES: &str =
    "altitude<i>, climb_rate<i>, cable_angle<i> (drone i = 1..n) or ball_camera";

/// An estimation error as a Python exception.
pub fn estimate_error(py: Python<'_>, e: &EstimateError) -> PyErr {
    let msg = e.to_string();
    let fields = "finite, symmetric, positive semidefinite";
    match e {
        EstimateError::Drones(n) => {
            value_error(py, msg, Some("n_drones"), obj(py, *n), Some("at least 1"))
        }
        EstimateError::SensorDrone {
            sensor, n_drones, ..
        } => value_error(
            py,
            msg,
            Some("sensors"),
            obj(py, sensor.as_str()),
            Some(&format!("a drone from 1 to {n_drones}")),
        ),
        EstimateError::SensorSigma { sigma, .. } => value_error(
            py,
            msg,
            Some("sigma"),
            obj(py, *sigma),
            Some("finite and > 0"),
        ),
        EstimateError::DuplicateSensor(name) => value_error(
            py,
            msg,
            Some("sensors"),
            obj(py, name.as_str()),
            Some("each sensor once"),
        ),
        EstimateError::Dimension(_) => value_error(py, msg, None, None, None),
        EstimateError::Horizon(h) => {
            value_error(py, msg, Some("horizon"), obj(py, *h), Some("1 to 10000"))
        }
        EstimateError::TooManyCandidates { max, .. } => value_error(
            py,
            msg,
            Some("candidates"),
            None,
            Some(&format!("at most {max} sensors")),
        ),
        EstimateError::Undetectable { .. } => value_error(
            py,
            msg,
            Some("sensors"),
            None,
            Some("a detectable sensor set (every unobservable mode strictly stable)"),
        ),
        EstimateError::ProcessNoise(_) => value_error(py, msg, Some("Q_w"), None, Some(fields)),
        EstimateError::InitialCovariance(_) => value_error(py, msg, Some("P0"), None, Some(fields)),
        EstimateError::NotAState(name) => value_error(
            py,
            msg,
            Some("sensors"),
            obj(py, name.as_str()),
            Some("sensors that read a state (the load cell reads a force)"),
        ),
        EstimateError::InnovationCovariance
        | EstimateError::Linalg(_)
        | EstimateError::Model(_) => errors::numerical_error(py, msg),
        EstimateError::Riccati(inner) => {
            let e = errors::lqr(py, inner);
            let _ = e.value(py).setattr("context", msg);
            e
        }
    }
}

/// `altitude1`, `climb_rate2`, `cable_angle1`, `ball_camera` as a sensor.
fn parse_sensor(py: Python<'_>, name: &str, key: &str) -> PyResult<Sensor> {
    if name == "ball_camera" {
        return Ok(Sensor::BallCamera);
    }
    let kinds: [(&str, fn(usize) -> Sensor); 3] = [
        ("climb_rate", |drone| Sensor::ClimbRate { drone }),
        ("cable_angle", |drone| Sensor::CableAngle { drone }),
        ("altitude", |drone| Sensor::Altitude { drone }),
    ];
    for (prefix, make) in kinds {
        if let Some(d) = name.strip_prefix(prefix) {
            if let Ok(drone) = d.parse::<usize>() {
                return Ok(make(drone));
            }
        }
    }
    Err(value_error(
        py,
        format!("`{key}`: sensor {name:?}: must be one of {SENSOR_NAMES}"),
        Some(key),
        Some(name.into_pyobject(py)?.into_any().unbind()),
        Some(SENSOR_NAMES),
    ))
}

/// A set of named sensors on a team of `n_drones` (rows of `C` in the order given).
#[pyclass(module = "colift", name = "SensorSet", frozen)]
#[derive(Clone)]
pub struct PySensorSet {
    pub inner: SensorSet,
}

fn sensors_from(py: Python<'_>, sensors: &Bound<'_, PyAny>) -> PyResult<Vec<(String, f64)>> {
    if let Ok(d) = sensors.downcast::<PyDict>() {
        return d
            .iter()
            .map(|(k, v)| Ok((k.extract::<String>()?, v.extract::<f64>()?)))
            .collect::<PyResult<Vec<_>>>()
            .map_err(|_| {
                value_error(
                    py,
                    "`sensors`: a dict must map sensor names to sigmas (numbers)",
                    Some("sensors"),
                    None,
                    Some("{name: sigma} or [(name, sigma), ..]"),
                )
            });
    }
    let mut out = vec![];
    for (i, item) in sensors.try_iter()?.enumerate() {
        let pair: (String, f64) = item?.extract().map_err(|_| {
            value_error(
                py,
                format!("`sensors[{i}]`: must be a pair (name, sigma)"),
                Some(&format!("sensors[{i}]")),
                None,
                Some("(name, sigma) with a name and a number"),
            )
        })?;
        out.push(pair);
    }
    Ok(out)
}

#[pymethods]
impl PySensorSet {
    /// `SensorSet(n_drones, sensors, camera_on=None)`: `sensors` is a dict `{name: sigma}` or
    /// a sequence of `(name, sigma)`; names `altitude<i>`, `climb_rate<i>`, `cable_angle<i>`
    /// (drone `i` = 1..n) and `ball_camera`; `sigma` the noise standard deviation (> 0, the
    /// state's unit); `camera_on` the drone carrying the ball camera (else on the beam).
    #[new]
    #[pyo3(signature = (n_drones, sensors, *, camera_on = None))]
    fn new(
        py: Python<'_>,
        n_drones: usize,
        sensors: &Bound<'_, PyAny>,
        camera_on: Option<usize>,
    ) -> PyResult<Self> {
        let pairs = sensors_from(py, sensors)?;
        let mut list = Vec::with_capacity(pairs.len());
        for (i, (name, sigma)) in pairs.iter().enumerate() {
            list.push(Measured {
                sensor: parse_sensor(py, name, &format!("sensors[{i}]"))?,
                sigma: *sigma,
            });
        }
        let mut set = SensorSet::new(n_drones, list).map_err(|e| estimate_error(py, &e))?;
        if let Some(c) = camera_on {
            set = set.with_camera_on(c).map_err(|e| estimate_error(py, &e))?;
        }
        Ok(PySensorSet { inner: set })
    }

    /// Every sensor of every drone and the ball camera (`altitude1, climb_rate1,
    /// cable_angle1, altitude2, .., ball_camera`) with the given sigmas.
    #[staticmethod]
    #[pyo3(signature = (n_drones = 2, *, altitude = 0.01, climb_rate = 0.01, cable_angle = 0.01, camera = 0.01, camera_on = None))]
    fn full(
        py: Python<'_>,
        n_drones: usize,
        altitude: f64,
        climb_rate: f64,
        cable_angle: f64,
        camera: f64,
        camera_on: Option<usize>,
    ) -> PyResult<Self> {
        let mut set = SensorSet::full(n_drones, altitude, climb_rate, cable_angle, camera)
            .map_err(|e| estimate_error(py, &e))?;
        if let Some(c) = camera_on {
            set = set.with_camera_on(c).map_err(|e| estimate_error(py, &e))?;
        }
        Ok(PySensorSet { inner: set })
    }

    /// Sensor names in row order.
    #[getter]
    fn names(&self) -> Vec<String> {
        self.inner.names()
    }
    /// Noise standard deviations in row order.
    #[getter]
    fn sigmas<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let s: Vec<f64> = self.inner.sensors().iter().map(|m| m.sigma).collect();
        to_py1(py, &s)
    }
    /// Output matrix `C` (p x n).
    #[getter(C)]
    fn c<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, &self.inner.c())
    }
    /// Measurement noise covariance `R = diag(sigma^2)` (p x p).
    #[getter(R)]
    fn r<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, &self.inner.r())
    }
    /// Number of drones.
    #[getter]
    fn n_drones(&self) -> usize {
        self.inner.n_drones()
    }
    /// Number of states.
    #[getter]
    fn n_states(&self) -> usize {
        self.inner.n_states()
    }
    /// The drone carrying the ball camera, if any.
    #[getter]
    fn camera_carrier(&self) -> Option<usize> {
        self.inner.camera_carrier()
    }
    /// The sensors drone `drone` (1..n) owns.
    fn local(&self, py: Python<'_>, drone: usize) -> PyResult<Self> {
        if drone == 0 || drone > self.inner.n_drones() {
            return Err(value_error(
                py,
                format!("`drone` = {drone}: must be 1 to {}", self.inner.n_drones()),
                Some("drone"),
                Some(drone.into_pyobject(py)?.into_any().unbind()),
                Some(&format!("1 to {}", self.inner.n_drones())),
            ));
        }
        Ok(PySensorSet {
            inner: self.inner.local(drone),
        })
    }
    /// The sensors of the given row indices, in that order.
    fn subset(&self, py: Python<'_>, indices: Vec<usize>) -> PyResult<Self> {
        let n = self.inner.len();
        if let Some(&bad) = indices.iter().find(|&&i| i >= n) {
            return Err(value_error(
                py,
                format!("`indices`: {bad}: must be 0 to {}", n.saturating_sub(1)),
                Some("indices"),
                Some(bad.into_pyobject(py)?.into_any().unbind()),
                Some(&format!("row indices 0 to {}", n.saturating_sub(1))),
            ));
        }
        Ok(PySensorSet {
            inner: self.inner.subset(&indices),
        })
    }
    fn __len__(&self) -> usize {
        self.inner.len()
    }
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .downcast::<PySensorSet>()
            .is_ok_and(|o| o.get().inner == self.inner)
    }
    fn __repr__(&self) -> String {
        let items: Vec<String> = self
            .inner
            .sensors()
            .iter()
            .map(|m| format!("{:?}: {:?}", m.sensor.to_string(), m.sigma))
            .collect();
        let camera = self
            .inner
            .camera_carrier()
            .map_or(String::new(), |c| format!(", camera_on={c}"));
        format!(
            "SensorSet({}, {{{}}}{camera})",
            self.inner.n_drones(),
            items.join(", ")
        )
    }
}

fn complex_list(z: &[Complex<f64>]) -> Vec<(f64, f64)> {
    z.iter().map(|c| (c.re, c.im)).collect()
}

fn direction_dict<'py>(py: Python<'py>, d: &Direction) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("vector", to_py1(py, &d.vector))?;
    out.set_item("dominant", d.dominant.clone())?;
    out.set_item("text", d.to_string())?;
    Ok(out)
}

fn unobservable_dict<'py>(py: Python<'py>, u: &Unobservable) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("rank", u.rank)?;
    let dirs = u
        .directions
        .iter()
        .map(|d| direction_dict(py, d))
        .collect::<PyResult<Vec<_>>>()?;
    out.set_item("directions", dirs)?;
    out.set_item("modes", complex_list(&u.modes))?;
    out.set_item("detectable", u.detectable)?;
    Ok(out)
}

/// `colift._estimate.<maker>(dict)`.
fn make<'py>(py: Python<'py>, maker: &str, d: Bound<'py, PyDict>) -> PyResult<Bound<'py, PyAny>> {
    py.import("colift._estimate")?.getattr(maker)?.call1((d,))
}

pub fn check_sys(py: Python<'_>, sys: &PyDiscrete, sensors: &PySensorSet) -> PyResult<()> {
    let (n, want) = (sys.inner.n_states(), sensors.inner.n_states());
    if n != want {
        return Err(value_error(
            py,
            format!(
                "`sensors`: for {} drones ({want} states), the system has {n} states",
                sensors.inner.n_drones()
            ),
            Some("sensors"),
            None,
            Some(&format!(
                "a sensor set of the system's team ({n} states = 2 (1 + 2 n_drones))"
            )),
        ));
    }
    Ok(())
}

/// The observability report as a dict (see `colift._estimate.observability`).
#[pyfunction]
#[pyo3(signature = (sys, sensors, horizon = estimate::DEFAULT_GRAMIAN_HORIZON))]
pub fn observability_raw<'py>(
    py: Python<'py>,
    sys: &PyDiscrete,
    sensors: &PySensorSet,
    horizon: usize,
) -> PyResult<Bound<'py, PyDict>> {
    check_sys(py, sys, sensors)?;
    let r = estimate::observability_over(&sys.inner, &sensors.inner, horizon)
        .map_err(|e| estimate_error(py, &e))?;
    let d = PyDict::new(py);
    d.set_item("n_states", r.n_states)?;
    d.set_item("sensors", r.sensors.clone())?;
    d.set_item("team", unobservable_dict(py, &r.team)?)?;
    let g = PyDict::new(py);
    g.set_item("horizon", r.gramian.horizon)?;
    g.set_item("max_eigenvalue", r.gramian.max_eigenvalue)?;
    g.set_item("min_eigenvalue", r.gramian.min_eigenvalue)?;
    g.set_item("condition", r.gramian.condition)?;
    g.set_item("weakest", direction_dict(py, &r.gramian.weakest)?)?;
    d.set_item("gramian", g)?;
    let per = r
        .per_drone
        .iter()
        .map(|l| {
            let x = PyDict::new(py);
            x.set_item("drone", l.drone)?;
            x.set_item("sensors", l.sensors.clone())?;
            x.set_item("unobservable", unobservable_dict(py, &l.unobservable)?)?;
            Ok(x)
        })
        .collect::<PyResult<Vec<_>>>()?;
    d.set_item("per_drone", per)?;
    Ok(d)
}

/// The minimal subsets of `candidates` that make the team observable (`need =
/// "observable"`) or detectable (`"detectable"`): each meets it and no proper subset does;
/// by size, then in candidate order. At most 20 candidates.
#[pyfunction]
#[pyo3(signature = (sys, candidates, need = "observable"))]
pub fn minimal_sensor_sets(
    py: Python<'_>,
    sys: &PyDiscrete,
    candidates: &PySensorSet,
    need: &str,
) -> PyResult<Vec<PySensorSet>> {
    check_sys(py, sys, candidates)?;
    let need = match need {
        "observable" => Requirement::Observable,
        "detectable" => Requirement::Detectable,
        other => {
            return Err(value_error(
                py,
                format!("`need` = {other:?}: must be \"observable\" or \"detectable\""),
                Some("need"),
                Some(other.into_pyobject(py)?.into_any().unbind()),
                Some("observable, detectable"),
            ))
        }
    };
    let sets = py
        .allow_threads(|| estimate::minimal_sensor_sets(&sys.inner, &candidates.inner, need))
        .map_err(|e| estimate_error(py, &e))?;
    Ok(sets
        .into_iter()
        .map(|inner| PySensorSet { inner })
        .collect())
}

/// What one measurement update did.
#[pyclass(module = "colift", name = "UpdateInfo", frozen, get_all)]
#[derive(Clone, Copy)]
pub struct PyUpdateInfo {
    /// Normalized innovation squared `nu' S^-1 nu` over the rows used.
    pub nis: f64,
    /// Rows used (the degrees of freedom of the NIS).
    pub rows_used: usize,
    /// Rows marked valid but not finite, skipped.
    pub rows_rejected: usize,
}

impl From<UpdateInfo> for PyUpdateInfo {
    fn from(u: UpdateInfo) -> Self {
        PyUpdateInfo {
            nis: u.nis,
            rows_used: u.rows_used,
            rows_rejected: u.rows_rejected,
        }
    }
}

#[pymethods]
impl PyUpdateInfo {
    fn __repr__(&self) -> String {
        format!(
            "UpdateInfo(nis={:?}, rows_used={}, rows_rejected={})",
            self.nis, self.rows_used, self.rows_rejected
        )
    }
}

/// Common arguments: `Q_w` (n x n) and `x0` (n, zeros by default).
pub fn noise_and_start(
    py: Python<'_>,
    n: usize,
    q_w: &Bound<'_, PyAny>,
    x0: Option<&Bound<'_, PyAny>>,
) -> PyResult<(DMatrix<f64>, Vec<f64>)> {
    let q = matrix(
        py,
        q_w,
        "Q_w",
        Some(n),
        Some(n),
        "the process noise covariance",
    )?;
    let x = match x0 {
        Some(x) => vector(py, x, "x0", Some(n), "the initial estimate")?,
        None => vec![0.0; n],
    };
    Ok((q, x))
}

/// The steady-state Kalman filter: prior covariance `P` from colift's DARE on the dual
/// problem `(A', C', Q_w, R)`, gain `L = P C' (C P C' + R)^-1`; `predict(u)`: `x = A x + B
/// u`; `update(y)`: `x += L (y - C x)`.
#[pyclass(module = "colift", name = "SteadyStateKalman")]
pub struct PySteadyStateKalman {
    inner: SteadyStateKalman,
    n_outputs: usize,
    u: Vec<f64>,
}

#[pymethods]
impl PySteadyStateKalman {
    #[new]
    #[pyo3(signature = (sys, sensors, Q_w, x0 = None))]
    #[allow(non_snake_case)]
    fn new(
        py: Python<'_>,
        sys: &PyDiscrete,
        sensors: &PySensorSet,
        Q_w: &Bound<'_, PyAny>,
        x0: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        check_sys(py, sys, sensors)?;
        let (q, x) = noise_and_start(py, sys.inner.n_states(), Q_w, x0)?;
        let inner = SteadyStateKalman::new(&sys.inner, &sensors.inner, &q, &x)
            .map_err(|e| estimate_error(py, &e))?;
        Ok(PySteadyStateKalman {
            inner,
            n_outputs: sensors.inner.len(),
            u: vec![0.0; sys.inner.n_inputs()],
        })
    }

    /// Filter gain `L = P C' (C P C' + R)^-1` (n x p).
    #[getter(L)]
    fn gain<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, self.inner.gain())
    }
    /// Steady-state prior covariance `P` (before an update).
    #[getter(P)]
    fn prior<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, self.inner.prior_covariance())
    }
    /// Steady-state posterior covariance `(I - L C) P` (after an update).
    #[getter]
    fn posterior_covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, self.inner.posterior_covariance())
    }
    /// `(C P C' + R)^-1`.
    #[getter]
    fn innovation_covariance_inverse<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, self.inner.innovation_covariance_inverse())
    }
    /// Relative residual of the dual DARE.
    #[getter]
    fn riccati_residual(&self) -> f64 {
        self.inner.riccati_residual()
    }
    /// The unobservable (stable) part of the sensor set (empty when observable).
    #[getter]
    fn unobservable<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        make(
            py,
            "_unobservable",
            unobservable_dict(py, self.inner.unobservable())?,
        )
    }
    /// Current estimate (a new array).
    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_py1(py, self.inner.state())
    }
    /// Time update `x = A x + B u`.
    fn predict(&mut self, py: Python<'_>, u: &Bound<'_, PyAny>) -> PyResult<()> {
        read_into(py, u, "u", &mut self.u, "one entry per input")?;
        self.inner.predict(&self.u);
        Ok(())
    }
    /// Measurement update `x += L (y - C x)` with every row; a `y` with a NaN leaves the
    /// estimate unchanged (every row rejected).
    fn update(&mut self, py: Python<'_>, y: &Bound<'_, PyAny>) -> PyResult<PyUpdateInfo> {
        let y = vector_any(py, y, "y", Some(self.n_outputs), "one entry per sensor")?;
        Ok(self.inner.update(&y).into())
    }
}

/// The time-varying Kalman filter: `predict(u)`: `x = A x + B u`, `P = A P A' + Q_w`;
/// `update(y, valid)`: the valid rows one scalar at a time (multi-rate sensors, dropouts).
#[pyclass(module = "colift", name = "TimeVaryingKalman")]
pub struct PyTimeVaryingKalman {
    inner: TimeVaryingKalman,
    n_outputs: usize,
    u: Vec<f64>,
}

#[pymethods]
impl PyTimeVaryingKalman {
    #[new]
    #[pyo3(signature = (sys, sensors, Q_w, x0 = None, P0 = None))]
    #[allow(non_snake_case)]
    fn new(
        py: Python<'_>,
        sys: &PyDiscrete,
        sensors: &PySensorSet,
        Q_w: &Bound<'_, PyAny>,
        x0: Option<&Bound<'_, PyAny>>,
        P0: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        check_sys(py, sys, sensors)?;
        let n = sys.inner.n_states();
        let (q, x) = noise_and_start(py, n, Q_w, x0)?;
        let p0 = match P0 {
            Some(p) => matrix(py, p, "P0", Some(n), Some(n), "the initial covariance")?,
            None => DMatrix::identity(n, n),
        };
        let inner = TimeVaryingKalman::new(&sys.inner, &sensors.inner, &q, &x, &p0)
            .map_err(|e| estimate_error(py, &e))?;
        Ok(PyTimeVaryingKalman {
            inner,
            n_outputs: sensors.inner.len(),
            u: vec![0.0; sys.inner.n_inputs()],
        })
    }

    /// Current estimate (a new array).
    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_py1(py, self.inner.state())
    }
    /// Current covariance (prior after `predict`, posterior after `update`).
    #[getter(P)]
    fn covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, self.inner.covariance())
    }
    /// The unobservable (stable) part of the sensor set (empty when observable).
    #[getter]
    fn unobservable<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        make(
            py,
            "_unobservable",
            unobservable_dict(py, self.inner.unobservable())?,
        )
    }
    /// The batch gain `P C' (C P C' + R)^-1` of the last update's prior (None if singular).
    fn last_gain<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<f64>>> {
        self.inner.last_gain().map(|l| to_py2(py, &l))
    }
    /// Time update `x = A x + B u`, `P = A P A' + Q_w`.
    fn predict(&mut self, py: Python<'_>, u: &Bound<'_, PyAny>) -> PyResult<()> {
        read_into(py, u, "u", &mut self.u, "one entry per input")?;
        self.inner.predict(&self.u);
        Ok(())
    }
    /// Measurement update with the rows where `valid` (every row when None); a valid row
    /// whose `y` is NaN is skipped and counted in `rows_rejected`.
    #[pyo3(signature = (y, valid = None))]
    fn update(
        &mut self,
        py: Python<'_>,
        y: &Bound<'_, PyAny>,
        valid: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyUpdateInfo> {
        let (y, valid) = crate::arrays::measurement(py, y, valid, self.n_outputs)?;
        Ok(self.inner.update(&y, &valid).into())
    }
}
