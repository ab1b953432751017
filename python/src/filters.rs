//! The extended Kalman filter on the exact nonlinear model (`colift::estimate::
//! ExtendedKalman`, with load cells reading the cable tensions) and the distributed
//! consensus filter (`colift::estimate::ConsensusKalman`, one filter per drone exchanging
//! information with its neighbours). Both: `time_update(u)`, `measurement_update(y, valid)
//! -> UpdateInfo`, the estimate and its covariance as new arrays.

use crate::arrays::{matrix, measurement, read_into, to_py1, to_py2};
use crate::errors::{obj, value_error};
use crate::estimate::{check_sys, estimate_error, noise_and_start, PySensorSet, PyUpdateInfo};
use crate::linear::PyDiscrete;
use crate::model::PyModel;
use colift::estimate::{ConsensusKalman, ExtendedKalman, LoadCell};
use nalgebra::DMatrix;
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// `P0` (n x n), the identity by default.
fn initial_covariance(
    py: Python<'_>,
    p0: Option<&Bound<'_, PyAny>>,
    n: usize,
) -> PyResult<DMatrix<f64>> {
    match p0 {
        Some(p) => matrix(py, p, "P0", Some(n), Some(n), "the initial covariance"),
        None => Ok(DMatrix::identity(n, n)),
    }
}

/// Load cells from `{drone: sigma}` or `[(drone, sigma), ..]`.
fn parse_load_cells(py: Python<'_>, cells: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<LoadCell>> {
    let Some(c) = cells else {
        return Ok(vec![]);
    };
    let bad = || {
        value_error(
            py,
            "`load_cells`: must map drones (1..n) to the noise sigma, N: {1: 0.5, 2: 0.5} or [(1, 0.5), ..]",
            Some("load_cells"),
            None,
            Some("{drone: sigma} or [(drone, sigma), ..]"),
        )
    };
    let pairs: Vec<(usize, f64)> = if let Ok(d) = c.downcast::<PyDict>() {
        d.iter()
            .map(|(k, v)| Ok((k.extract::<usize>()?, v.extract::<f64>()?)))
            .collect::<PyResult<_>>()
            .map_err(|_| bad())?
    } else {
        c.extract().map_err(|_| bad())?
    };
    Ok(pairs
        .into_iter()
        .map(|(drone, sigma)| LoadCell { drone, sigma })
        .collect())
}

/// The extended Kalman filter on the exact multibody model: the estimate integrated over
/// each hold by colift's own integrator, the covariance by `F = exp(A_c Ts)` with `A_c`
/// the Jacobian at the estimate (`Model.linearize(x_hat, u)`'s `A`), `P = F P F' + Q_w`,
/// then both kept on the mechanism's constraints; measurements: the sensors of a
/// `SensorSet` (rows first) and load cells (the cable tensions, rows after).
#[pyclass(module = "colift", name = "ExtendedKalman")]
pub struct PyExtendedKalman {
    inner: ExtendedKalman,
    names: Vec<String>,
    u: Vec<f64>,
}

#[pymethods]
impl PyExtendedKalman {
    /// `ExtendedKalman(model, ts, sensors, Q_w, x0=None, P0=None, *, load_cells=None)`:
    /// `model` a `Model`, `ts` the sample time (s), `sensors` a `SensorSet` of the model's
    /// team, `Q_w` the process noise per sample (n x n), `x0` the initial estimate (zeros:
    /// rest; projected onto the mechanism), `P0` its covariance (identity), `load_cells`
    /// `{drone: sigma}` (N). The set must be detectable at rest: else `ColiftValueError`
    /// naming the unobservable directions.
    #[new]
    #[pyo3(signature = (model, ts, sensors, Q_w, x0 = None, P0 = None, *, load_cells = None))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        model: &PyModel,
        ts: f64,
        sensors: &PySensorSet,
        Q_w: &Bound<'_, PyAny>,
        x0: Option<&Bound<'_, PyAny>>,
        P0: Option<&Bound<'_, PyAny>>,
        load_cells: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let n = model.inner.layout().n_states();
        if !(ts.is_finite() && ts > 0.0) {
            return Err(value_error(
                py,
                format!("`ts` = {ts}: must be finite and > 0"),
                Some("ts"),
                obj(py, ts),
                Some("finite and > 0, s"),
            ));
        }
        let (q, x) = noise_and_start(py, n, Q_w, x0)?;
        let p0 = initial_covariance(py, P0, n)?;
        let cells = parse_load_cells(py, load_cells)?;
        let mut names = sensors.inner.names();
        names.extend(cells.iter().map(|c| format!("tension{}", c.drone)));
        let m = model.inner.clone();
        let set = &sensors.inner;
        let inner = py
            .allow_threads(|| ExtendedKalman::new(m, ts, set, &cells, &q, &x, &p0))
            .map_err(|e| estimate_error(py, &e))?;
        Ok(PyExtendedKalman {
            u: vec![0.0; model.inner.layout().n_inputs()],
            inner,
            names,
        })
    }

    /// Time update over one hold with the lift deviations `u` (one per drone, N).
    /// `ColiftNumericalError` if the model cannot be integrated there (the estimate is
    /// then left as it was).
    fn time_update(&mut self, py: Python<'_>, u: &Bound<'_, PyAny>) -> PyResult<()> {
        read_into(py, u, "u", &mut self.u, "one lift per drone, N")?;
        let (f, u) = (&mut self.inner, &self.u);
        py.allow_threads(|| f.predict(u))
            .map_err(|e| estimate_error(py, &e))
    }

    /// Measurement update with the rows where `valid` (every row when None; sensors first,
    /// then load cells, as `row_names`); a valid row whose `y` is NaN is skipped and
    /// counted in `rows_rejected`.
    #[pyo3(signature = (y, valid = None))]
    fn measurement_update(
        &mut self,
        py: Python<'_>,
        y: &Bound<'_, PyAny>,
        valid: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyUpdateInfo> {
        let (y, valid) = measurement(py, y, valid, self.names.len())?;
        let f = &mut self.inner;
        py.allow_threads(|| f.update(&y, &valid))
            .map(Into::into)
            .map_err(|e| estimate_error(py, &e))
    }

    /// Sets the input held over the last hold (what the load cells' model reads) without a
    /// time update.
    fn set_input(&mut self, py: Python<'_>, u: &Bound<'_, PyAny>) -> PyResult<()> {
        read_into(py, u, "u", &mut self.u, "one lift per drone, N")?;
        self.inner.set_input(&self.u);
        Ok(())
    }

    /// The current estimate (a new array).
    #[getter]
    fn estimate<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_py1(py, self.inner.state())
    }
    /// The current covariance (prior after `time_update`, posterior after
    /// `measurement_update`; a new array).
    #[getter]
    fn covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, self.inner.covariance())
    }
    /// What noise-free sensors would read at the estimate with the last input.
    fn predicted_measurements<'py>(
        &mut self,
        py: Python<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let v = self
            .inner
            .predicted_measurements()
            .map_err(|e| estimate_error(py, &e))?;
        Ok(PyArray1::from_vec(py, v))
    }
    /// The measurement Jacobian `H` (rows as `row_names`) at the estimate.
    fn measurement_jacobian<'py>(
        &mut self,
        py: Python<'py>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let h = self
            .inner
            .measurement_jacobian()
            .map_err(|e| estimate_error(py, &e))?;
        Ok(to_py2(py, &h))
    }
    /// The measurement rows: the sensors' names, then `tension<i>`.
    #[getter]
    fn row_names(&self) -> Vec<String> {
        self.names.clone()
    }
    /// Sample time, s.
    #[getter]
    fn ts(&self) -> f64 {
        self.inner.ts()
    }
    /// Number of states.
    #[getter]
    fn n_states(&self) -> usize {
        self.inner.state().len()
    }
    /// Number of measurement rows.
    #[getter]
    fn n_measurements(&self) -> usize {
        self.names.len()
    }
}

/// The distributed consensus filter: every drone's filter of the team state on its own
/// sensors, `rounds` exchanges of information with its neighbours per sample (Metropolis
/// weights); many rounds approach the centralized filter, none is each drone on its own.
#[pyclass(module = "colift", name = "ConsensusKalman")]
pub struct PyConsensusKalman {
    inner: ConsensusKalman,
    n_drones: usize,
    n_outputs: usize,
    u: Vec<f64>,
}

impl PyConsensusKalman {
    fn node(&self, py: Python<'_>, drone: usize) -> PyResult<usize> {
        if drone == 0 || drone > self.n_drones {
            return Err(value_error(
                py,
                format!("`drone` = {drone}: must be 1 to {}", self.n_drones),
                Some("drone"),
                obj(py, drone),
                Some(&format!("1 to {}", self.n_drones)),
            ));
        }
        Ok(drone)
    }
}

#[pymethods]
impl PyConsensusKalman {
    /// `ConsensusKalman(sys, sensors, edges, rounds, Q_w, x0=None, P0=None)`: node `d`
    /// (1..M) owns `sensors.local(d)`; `edges` the neighbour pairs `(i, j)` (drones 1..M,
    /// undirected); `rounds` exchanges per sample (0 to 10000); every node starts at `x0`
    /// (zeros) with covariance `P0` (identity; positive definite).
    #[new]
    #[pyo3(signature = (sys, sensors, edges, rounds, Q_w, x0 = None, P0 = None))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        sys: &PyDiscrete,
        sensors: &PySensorSet,
        edges: Vec<(usize, usize)>,
        rounds: usize,
        Q_w: &Bound<'_, PyAny>,
        x0: Option<&Bound<'_, PyAny>>,
        P0: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        check_sys(py, sys, sensors)?;
        let n = sys.inner.n_states();
        let (q, x) = noise_and_start(py, n, Q_w, x0)?;
        let p0 = initial_covariance(py, P0, n)?;
        let inner = ConsensusKalman::new(&sys.inner, &sensors.inner, &edges, rounds, &q, &x, &p0)
            .map_err(|e| estimate_error(py, &e))?;
        Ok(PyConsensusKalman {
            inner,
            n_drones: sensors.inner.n_drones(),
            n_outputs: sensors.inner.len(),
            u: vec![0.0; sys.inner.n_inputs()],
        })
    }

    /// Every node's time update with the input `u` (known to every drone).
    fn time_update(&mut self, py: Python<'_>, u: &Bound<'_, PyAny>) -> PyResult<()> {
        read_into(py, u, "u", &mut self.u, "one entry per input")?;
        self.inner.predict(&self.u);
        Ok(())
    }

    /// Every node's measurement update from the team's measurement vector `y` (sensor set
    /// order; node `d` reads only its own rows where `valid`), with the rounds of exchange.
    /// `UpdateInfo.rows_used` sums over nodes; its `nis` is 0 (not formed).
    #[pyo3(signature = (y, valid = None))]
    fn measurement_update(
        &mut self,
        py: Python<'_>,
        y: &Bound<'_, PyAny>,
        valid: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyUpdateInfo> {
        let (y, valid) = measurement(py, y, valid, self.n_outputs)?;
        self.inner
            .update(&y, &valid)
            .map(Into::into)
            .map_err(|e| estimate_error(py, &e))
    }

    /// Node `drone`'s (1..M) estimate.
    fn estimate<'py>(&self, py: Python<'py>, drone: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let d = self.node(py, drone)?;
        Ok(to_py1(py, self.inner.state(d)))
    }
    /// Node `drone`'s (1..M) covariance.
    fn covariance<'py>(
        &self,
        py: Python<'py>,
        drone: usize,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let d = self.node(py, drone)?;
        Ok(to_py2(py, self.inner.covariance(d)))
    }
    /// Every node's estimate, one row per drone (M x n).
    #[getter]
    fn estimates<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let n = self.inner.state(1).len();
        let data: Vec<f64> = (1..=self.n_drones)
            .flat_map(|d| self.inner.state(d).iter().copied())
            .collect();
        crate::arrays::table(py, data, self.n_drones, n)
    }
    /// Exchange rounds per sample.
    #[getter]
    fn rounds(&self) -> usize {
        self.inner.rounds()
    }
    /// Messages sent so far (one per neighbour per round per node).
    #[getter]
    fn messages(&self) -> u64 {
        self.inner.traffic().messages
    }
    /// Bytes sent so far (8 per number, `message_len` numbers a message).
    #[getter]
    fn bytes(&self) -> u64 {
        self.inner.traffic().bytes
    }
    /// Numbers in one message: `2 n + n (n + 1)`.
    #[getter]
    fn message_len(&self) -> usize {
        self.inner.message_len()
    }
    /// Number of drones (nodes).
    #[getter]
    fn n_drones(&self) -> usize {
        self.n_drones
    }
}
