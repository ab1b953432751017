//! The system's parameters and models: `Params` (validated), the study's linear model
//! (`paper_linear`) and the nonlinear multibody model (`Model`, exact or the study's
//! variant) with its linearization at any operating point.

use crate::arrays::vector;
use crate::errors;
use crate::linear::{abcd, PyContinuous};
use colift::model::{self, Ball, Multibody, Params, StateLayout, Variant};
use colift::sim::{MultibodyPlant, Plant, MULTIBODY_TOLERANCES};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

/// Physical parameters (the study's Table I by default): masses in kg, lengths in m,
/// damping in 1/s, gravity in m/s^2. Validated on construction: a value out of its physical
/// range raises `ColiftValueError` with `.key` (the field), `.value` and `.allowed`.
#[pyclass(module = "colift", name = "Params", frozen, eq)]
#[derive(Clone, PartialEq)]
pub struct PyParams {
    pub inner: Params,
}

#[pymethods]
impl PyParams {
    #[new]
    #[pyo3(signature = (*, m_ball = 0.1, m_beam = 4.0, half_length = 1.0, m_drones = None, cable = 1.0, damping = 0.5, gravity = 9.81))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        m_ball: f64,
        m_beam: f64,
        half_length: f64,
        m_drones: Option<Vec<f64>>,
        cable: f64,
        damping: f64,
        gravity: f64,
    ) -> PyResult<Self> {
        let inner = Params {
            m_ball,
            m_beam,
            half_length,
            m_drones: m_drones.unwrap_or_else(|| vec![10.0, 10.0]),
            cable,
            damping,
            gravity,
        };
        inner.validate().map_err(|e| errors::param(py, &e))?;
        Ok(PyParams { inner })
    }

    /// The study's Table I.
    #[staticmethod]
    fn study() -> Self {
        PyParams {
            inner: Params::study(),
        }
    }

    /// A copy with the given fields changed (validated).
    #[pyo3(signature = (**changes))]
    fn replace(&self, py: Python<'_>, changes: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let mut p = self.inner.clone();
        if let Some(ch) = changes {
            for (k, v) in ch.iter() {
                let key: String = k.extract()?;
                match key.as_str() {
                    "m_ball" => p.m_ball = v.extract()?,
                    "m_beam" => p.m_beam = v.extract()?,
                    "half_length" => p.half_length = v.extract()?,
                    "m_drones" => p.m_drones = v.extract()?,
                    "cable" => p.cable = v.extract()?,
                    "damping" => p.damping = v.extract()?,
                    "gravity" => p.gravity = v.extract()?,
                    other => {
                        return Err(errors::value_error(
                            py,
                            format!("Params has no field `{other}`"),
                            Some(other),
                            None,
                            Some("m_ball, m_beam, half_length, m_drones, cable, damping, gravity"),
                        ))
                    }
                }
            }
        }
        p.validate().map_err(|e| errors::param(py, &e))?;
        Ok(PyParams { inner: p })
    }

    /// Ball mass `m_b`, kg.
    #[getter]
    fn m_ball(&self) -> f64 {
        self.inner.m_ball
    }
    /// Beam mass `m_B`, kg.
    #[getter]
    fn m_beam(&self) -> f64 {
        self.inner.m_beam
    }
    /// Half the beam length `L`, m.
    #[getter]
    fn half_length(&self) -> f64 {
        self.inner.half_length
    }
    /// Drone masses, kg (their number is the number of drones).
    #[getter]
    fn m_drones(&self) -> Vec<f64> {
        self.inner.m_drones.clone()
    }
    /// Cable length `h`, m.
    #[getter]
    fn cable(&self) -> f64 {
        self.inner.cable
    }
    /// Viscous damping `mu` on the cable angles, 1/s.
    #[getter]
    fn damping(&self) -> f64 {
        self.inner.damping
    }
    /// Gravity `g`, m/s^2.
    #[getter]
    fn gravity(&self) -> f64 {
        self.inner.gravity
    }
    /// Number of drones.
    #[getter]
    fn n_drones(&self) -> usize {
        self.inner.n_drones()
    }
    /// Lift of drone `i` at hover, N.
    fn hover_lift(&self, py: Python<'_>, i: usize) -> PyResult<f64> {
        if i >= self.inner.n_drones() {
            return Err(errors::value_error(
                py,
                format!(
                    "drone index {i}: the model has {} drones",
                    self.inner.n_drones()
                ),
                Some("i"),
                Some(i.into_pyobject(py)?.into_any().unbind()),
                Some(&format!("0 to {}", self.inner.n_drones() - 1)),
            ));
        }
        Ok(self.inner.hover_lift(i))
    }
    /// The fields as a dict (the `[params]` table of a scenario).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("m_ball", self.inner.m_ball)?;
        d.set_item("m_beam", self.inner.m_beam)?;
        d.set_item("half_length", self.inner.half_length)?;
        d.set_item("m_drones", self.inner.m_drones.clone())?;
        d.set_item("cable", self.inner.cable)?;
        d.set_item("damping", self.inner.damping)?;
        d.set_item("gravity", self.inner.gravity)?;
        Ok(d)
    }
    fn __repr__(&self) -> String {
        let p = &self.inner;
        format!(
            "Params(m_ball={:?}, m_beam={:?}, half_length={:?}, m_drones={:?}, cable={:?}, damping={:?}, gravity={:?})",
            p.m_ball, p.m_beam, p.half_length, p.m_drones, p.cable, p.damping, p.gravity
        )
    }
}

fn params_or_study(p: Option<&PyParams>) -> Params {
    p.map_or_else(Params::study, |p| p.inner.clone())
}

/// The study's linear model in closed form (two drones): `x' = A x + B u` in the study's
/// state order, `C = I`, `D = 0`.
#[pyfunction]
#[pyo3(signature = (params = None))]
pub fn paper_linear(py: Python<'_>, params: Option<&PyParams>) -> PyResult<PyContinuous> {
    let sys = model::paper_linear(&params_or_study(params)).map_err(|e| errors::param(py, &e))?;
    Ok(PyContinuous { inner: sys })
}

/// Names of the states (state order) of `n_drones` drones.
#[pyfunction]
#[pyo3(signature = (n_drones = 2))]
pub fn state_names(py: Python<'_>, n_drones: usize) -> PyResult<Vec<String>> {
    check_drones(py, n_drones)?;
    Ok(StateLayout::new(n_drones).state_names())
}

/// Names of the inputs of `n_drones` drones (`F1`, `F2`, ..).
#[pyfunction]
#[pyo3(signature = (n_drones = 2))]
pub fn input_names(py: Python<'_>, n_drones: usize) -> PyResult<Vec<String>> {
    check_drones(py, n_drones)?;
    Ok(StateLayout::new(n_drones).input_names())
}

fn check_drones(py: Python<'_>, n: usize) -> PyResult<()> {
    if (model::MIN_DRONES..=model::MAX_DRONES).contains(&n) {
        Ok(())
    } else {
        Err(errors::value_error(
            py,
            format!(
                "n_drones = {n}: must be {} to {}",
                model::MIN_DRONES,
                model::MAX_DRONES
            ),
            Some("n_drones"),
            Some(n.into_pyobject(py)?.into_any().unbind()),
            Some(&format!("{} to {}", model::MIN_DRONES, model::MAX_DRONES)),
        ))
    }
}

/// The nonlinear multibody model: `variant="exact"` (true beam inertia, closed chain) or
/// `"paper"` (the study's model), `ball="sliding"` or `"rolling"`. States in the study's
/// order (`state_names`), inputs the lifts' deviations from hover, N.
#[pyclass(module = "colift", name = "Model", frozen)]
pub struct PyModel {
    pub(crate) inner: Multibody,
    variant: Variant,
    ball: Ball,
}

#[pymethods]
impl PyModel {
    #[new]
    #[pyo3(signature = (params = None, variant = "exact", ball = "sliding"))]
    fn new(py: Python<'_>, params: Option<&PyParams>, variant: &str, ball: &str) -> PyResult<Self> {
        let variant = match variant {
            "exact" => Variant::Exact,
            "paper" => Variant::Paper,
            v => {
                return Err(errors::value_error(
                    py,
                    format!("variant = {v:?}: must be \"exact\" or \"paper\""),
                    Some("variant"),
                    Some(v.into_pyobject(py)?.into_any().unbind()),
                    Some("\"exact\" or \"paper\""),
                ))
            }
        };
        let ball = match ball {
            "sliding" => Ball::Sliding,
            "rolling" => Ball::Rolling,
            v => {
                return Err(errors::value_error(
                    py,
                    format!("ball = {v:?}: must be \"sliding\" or \"rolling\""),
                    Some("ball"),
                    Some(v.into_pyobject(py)?.into_any().unbind()),
                    Some("\"sliding\" or \"rolling\""),
                ))
            }
        };
        let inner = Multibody::new(&params_or_study(params), variant, ball)
            .map_err(|e| errors::param(py, &e))?;
        Ok(PyModel {
            inner,
            variant,
            ball,
        })
    }

    /// `"exact"` or `"paper"`.
    #[getter]
    fn variant(&self) -> &'static str {
        match self.variant {
            Variant::Exact => "exact",
            Variant::Paper => "paper",
        }
    }
    /// `"sliding"` or `"rolling"`.
    #[getter]
    fn ball(&self) -> &'static str {
        match self.ball {
            Ball::Sliding => "sliding",
            Ball::Rolling => "rolling",
        }
    }
    /// The parameters.
    #[getter]
    fn params(&self) -> PyParams {
        PyParams {
            inner: self.inner.params().clone(),
        }
    }
    /// Number of states (twice the coordinates).
    #[getter]
    fn n_states(&self) -> usize {
        self.inner.layout().n_states()
    }
    /// Number of inputs (one lift per drone).
    #[getter]
    fn n_inputs(&self) -> usize {
        self.inner.layout().n_inputs()
    }
    /// State names in state order.
    #[getter]
    fn state_names(&self) -> Vec<String> {
        self.inner.layout().state_names()
    }
    /// Input names.
    #[getter]
    fn input_names(&self) -> Vec<String> {
        self.inner.layout().input_names()
    }

    /// Linear model at the operating point `(x0, u0)` (default: rest and hover, zeros):
    /// the exact Jacobians `A = df/dx`, `B = df/du` of the right-hand side the plant
    /// integrates, `C = I`, `D = 0`. Returns `(A, B, C, D)` as numpy arrays.
    #[pyo3(signature = (x0 = None, u0 = None))]
    fn linearize<'py>(
        &self,
        py: Python<'py>,
        x0: Option<&Bound<'py, PyAny>>,
        u0: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let (n, m) = (self.n_states(), self.n_inputs());
        let x = match x0 {
            Some(x) => vector(py, x, "x0", Some(n), &format!("{n} states in state order"))?,
            None => vec![0.0; n],
        };
        let u = match u0 {
            Some(u) => vector(py, u, "u0", Some(m), &format!("{m} lifts, N"))?,
            None => vec![0.0; m],
        };
        let model = &self.inner;
        let sys = py
            .allow_threads(|| model.linearize_at(&x, &u))
            .map_err(|e| errors::multibody(py, &e))?;
        abcd(py, &sys.a, &sys.b, &sys.c, &sys.d)
    }

    /// The linear model the controllers are designed on: at rest, in the study's
    /// coordinates, constraint-breaking motions decaying (as `colift simulate --design`).
    fn design_model(&self, py: Python<'_>) -> PyResult<PyContinuous> {
        let model = &self.inner;
        let lin = py
            .allow_threads(|| model.linearize())
            .map_err(|e| errors::multibody(py, &e))?;
        Ok(PyContinuous { inner: lin.full })
    }

    /// The state derivative `f(x, u)`.
    fn derivative<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (n, m) = (self.n_states(), self.n_inputs());
        let x = vector(py, x, "x", Some(n), &format!("{n} states in state order"))?;
        let u = vector(py, u, "u", Some(m), &format!("{m} lifts, N"))?;
        let mut dx = vec![0.0; n];
        self.inner
            .derivative(&x, &u, &mut dx)
            .map_err(|e| errors::multibody(py, &e))?;
        Ok(PyArray1::from_vec(py, dx))
    }

    /// The cable tensions `T_i` (N, one per drone) at state `x` with the lifts `u` held:
    /// what a load cell on each cable reads.
    fn cable_tensions<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (n, m) = (self.n_states(), self.n_inputs());
        let x = vector(py, x, "x", Some(n), &format!("{n} states in state order"))?;
        let u = vector(py, u, "u", Some(m), &format!("{m} lifts, N"))?;
        let mut ws = self.inner.workspace();
        let mut t = vec![0.0; m];
        self.inner
            .cable_tensions_in(&x, &u, &mut ws, &mut t)
            .map_err(|e| errors::multibody(py, &e))?;
        Ok(PyArray1::from_vec(py, t))
    }

    /// The mechanism's constraint residuals at `x`: `(|C(q)|, |G(q) q'|)` (0 on the
    /// mechanism).
    fn constraint_residual(&self, py: Python<'_>, x: &Bound<'_, PyAny>) -> PyResult<(f64, f64)> {
        let n = self.n_states();
        let x = vector(py, x, "x", Some(n), &format!("{n} states in state order"))?;
        Ok(self.inner.constraint_residual(&x))
    }

    fn __repr__(&self) -> String {
        format!(
            "Model(variant={:?}, ball={:?}, n_drones={})",
            self.variant(),
            self.ball(),
            self.inner.layout().n_drones
        )
    }
}

/// The model as a plant: `advance(x, u)` integrates one hold of `ts` with the lifts `u`
/// held (colift's Dormand-Prince 5(4), projected onto the mechanism after every step: the
/// simulator's plant), for a loop written in Python.
#[pyclass(module = "colift", name = "Plant")]
pub struct PyPlant {
    inner: MultibodyPlant,
    n: usize,
    m: usize,
}

#[pymethods]
impl PyPlant {
    /// `Plant(model, ts)`: `model` a `Model`, `ts` the hold, s (finite, > 0).
    #[new]
    fn new(py: Python<'_>, model: &PyModel, ts: f64) -> PyResult<Self> {
        if !(ts.is_finite() && ts > 0.0) {
            return Err(errors::value_error(
                py,
                format!("`ts` = {ts}: must be finite and > 0"),
                Some("ts"),
                errors::obj(py, ts),
                Some("finite and > 0, s"),
            ));
        }
        let layout = model.inner.layout();
        Ok(PyPlant {
            inner: MultibodyPlant::new("plant", model.inner.clone(), ts, MULTIBODY_TOLERANCES),
            n: layout.n_states(),
            m: layout.n_inputs(),
        })
    }

    /// A start made consistent with the mechanism (the simulator's start): `x` with the
    /// dependent coordinates solved for and the rates projected (a new array).
    fn prepare<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let n = self.n;
        let mut x = vector(py, x, "x", Some(n), &format!("{n} states in state order"))?;
        self.inner
            .prepare(&mut x, true)
            .map_err(|e| errors::numerical_error(py, e.to_string()))?;
        Ok(PyArray1::from_vec(py, x))
    }

    /// The state after one hold from `x` with the lifts `u` (a new array).
    /// `ColiftNumericalError` if the integration fails.
    fn advance<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (n, m) = (self.n, self.m);
        let mut x = vector(py, x, "x", Some(n), &format!("{n} states in state order"))?;
        let u = vector(py, u, "u", Some(m), &format!("{m} lifts, N"))?;
        let plant = &mut self.inner;
        py.allow_threads(|| plant.advance(&mut x, &u, &mut |_, _| {}))
            .map_err(|e| errors::numerical_error(py, e.to_string()))?;
        Ok(PyArray1::from_vec(py, x))
    }
}
