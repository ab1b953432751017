//! Linear systems and the LQR in python-control's vocabulary: `ContinuousSystem`,
//! `DiscreteSystem`, `c2d`, `ctrb`, `obsv`, `dare` (`X, L, G`) and `dlqr` (`K, S, E`).

use crate::arrays::{complex, matrix, to_py2};
use crate::errors;
use colift::control::{self, DareProblem};
use colift::lti::{self, ContinuousSs, DiscreteSs};
use nalgebra::{Complex, DMatrix};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

/// Reads `A` (n x n), `B` (n x m) and optional `C` (p x n), `D` (p x m).
#[allow(non_snake_case, clippy::type_complexity)]
fn read_abcd(
    py: Python<'_>,
    A: &Bound<'_, PyAny>,
    B: &Bound<'_, PyAny>,
    C: Option<&Bound<'_, PyAny>>,
    D: Option<&Bound<'_, PyAny>>,
) -> PyResult<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> {
    let a = matrix(py, A, "A", None, None, "n x n")?;
    let n = a.nrows();
    if a.ncols() != n {
        return Err(errors::value_error(
            py,
            format!(
                "`A`: shape ({}, {}): must be square (n x n)",
                a.nrows(),
                a.ncols()
            ),
            Some("A"),
            None,
            Some("a square matrix"),
        ));
    }
    let b = matrix(
        py,
        B,
        "B",
        Some(n),
        None,
        &format!("n x m with n = {n} (the rows of A)"),
    )?;
    let m = b.ncols();
    let c = match C {
        Some(c) => matrix(py, c, "C", None, Some(n), &format!("p x n with n = {n}"))?,
        None => DMatrix::identity(n, n),
    };
    let p = c.nrows();
    let d = match D {
        Some(d) => matrix(
            py,
            d,
            "D",
            Some(p),
            Some(m),
            &format!("p x m with p = {p}, m = {m}"),
        )?,
        None => DMatrix::zeros(p, m),
    };
    Ok((a, b, c, d))
}

/// Continuous-time system `x' = A x + B u`, `y = C x + D u` (python-control's
/// `ss(A, B, C, D)`). `C` defaults to the identity, `D` to zero.
#[pyclass(module = "colift", name = "ContinuousSystem", frozen)]
#[derive(Clone)]
pub struct PyContinuous {
    pub inner: ContinuousSs,
}

#[pymethods]
impl PyContinuous {
    #[new]
    #[pyo3(signature = (A, B, C = None, D = None))]
    #[allow(non_snake_case)]
    fn new(
        py: Python<'_>,
        A: &Bound<'_, PyAny>,
        B: &Bound<'_, PyAny>,
        C: Option<&Bound<'_, PyAny>>,
        D: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let (a, b, c, d) = read_abcd(py, A, B, C, D)?;
        let inner = ContinuousSs::with_output(a, b, c, d).map_err(|e| errors::lti(py, &e))?;
        Ok(PyContinuous { inner })
    }

    /// State matrix `A` (n x n).
    #[getter(A)]
    fn a<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, &self.inner.a)
    }
    /// Input matrix `B` (n x m).
    #[getter(B)]
    fn b<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, &self.inner.b)
    }
    /// Output matrix `C` (p x n).
    #[getter(C)]
    fn c<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, &self.inner.c)
    }
    /// Feedthrough matrix `D` (p x m).
    #[getter(D)]
    fn d<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, &self.inner.d)
    }
    /// Number of states n.
    #[getter]
    fn n_states(&self) -> usize {
        self.inner.n_states()
    }
    /// Number of inputs m.
    #[getter]
    fn n_inputs(&self) -> usize {
        self.inner.n_inputs()
    }
    /// Number of outputs p.
    #[getter]
    fn n_outputs(&self) -> usize {
        self.inner.n_outputs()
    }
    /// Eigenvalues of `A` (complex128), by decreasing real part.
    fn poles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<Complex<f64>>>> {
        let p = self
            .inner
            .try_poles()
            .map_err(|e| errors::numerical_error(py, e.to_string()))?;
        Ok(complex(py, &p))
    }
    /// Rank of the controllability matrix `[B, AB, .., A^(n-1) B]`.
    fn controllability_rank(&self, py: Python<'_>) -> PyResult<usize> {
        self.inner
            .try_controllability_rank()
            .map_err(|e| errors::numerical_error(py, e.to_string()))
    }
    /// `(A, B, C, D)` as numpy arrays.
    fn matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        abcd(
            py,
            &self.inner.a,
            &self.inner.b,
            &self.inner.c,
            &self.inner.d,
        )
    }
    fn __repr__(&self) -> String {
        format!(
            "ContinuousSystem(n_states={}, n_inputs={}, n_outputs={})",
            self.inner.n_states(),
            self.inner.n_inputs(),
            self.inner.n_outputs()
        )
    }
}

/// `(A, B, C, D)` as a tuple of arrays.
pub fn abcd<'py>(
    py: Python<'py>,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    d: &DMatrix<f64>,
) -> PyResult<Bound<'py, PyTuple>> {
    PyTuple::new(
        py,
        [to_py2(py, a), to_py2(py, b), to_py2(py, c), to_py2(py, d)],
    )
}

/// Discrete-time system `x[k+1] = A x[k] + B u[k]`, `y[k] = C x[k] + D u[k]`, sampling
/// period `ts` (python-control's `ss(A, B, C, D, dt)`).
#[pyclass(module = "colift", name = "DiscreteSystem", frozen)]
#[derive(Clone)]
pub struct PyDiscrete {
    pub inner: DiscreteSs,
}

#[pymethods]
impl PyDiscrete {
    #[new]
    #[pyo3(signature = (A, B, ts, C = None, D = None))]
    #[allow(non_snake_case)]
    fn new(
        py: Python<'_>,
        A: &Bound<'_, PyAny>,
        B: &Bound<'_, PyAny>,
        ts: f64,
        C: Option<&Bound<'_, PyAny>>,
        D: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let (a, b, c, d) = read_abcd(py, A, B, C, D)?;
        let inner = DiscreteSs::with_output(a, b, c, d, ts).map_err(|e| errors::lti(py, &e))?;
        Ok(PyDiscrete { inner })
    }

    /// State matrix `A` (n x n).
    #[getter(A)]
    fn a<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, &self.inner.a)
    }
    /// Input matrix `B` (n x m).
    #[getter(B)]
    fn b<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, &self.inner.b)
    }
    /// Output matrix `C` (p x n).
    #[getter(C)]
    fn c<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, &self.inner.c)
    }
    /// Feedthrough matrix `D` (p x m).
    #[getter(D)]
    fn d<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_py2(py, &self.inner.d)
    }
    /// Sampling period, s.
    #[getter]
    fn ts(&self) -> f64 {
        self.inner.ts
    }
    /// Sampling period, s (python-control's name).
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.ts
    }
    /// Number of states n.
    #[getter]
    fn n_states(&self) -> usize {
        self.inner.n_states()
    }
    /// Number of inputs m.
    #[getter]
    fn n_inputs(&self) -> usize {
        self.inner.n_inputs()
    }
    /// Number of outputs p.
    #[getter]
    fn n_outputs(&self) -> usize {
        self.inner.n_outputs()
    }
    /// Eigenvalues of `A` (complex128), by decreasing modulus.
    fn poles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<Complex<f64>>>> {
        let p = self
            .inner
            .try_poles()
            .map_err(|e| errors::numerical_error(py, e.to_string()))?;
        Ok(complex(py, &p))
    }
    /// Rank of the controllability matrix.
    fn controllability_rank(&self, py: Python<'_>) -> PyResult<usize> {
        self.inner
            .try_controllability_rank()
            .map_err(|e| errors::numerical_error(py, e.to_string()))
    }
    /// `(A, B, C, D)` as numpy arrays.
    fn matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        abcd(
            py,
            &self.inner.a,
            &self.inner.b,
            &self.inner.c,
            &self.inner.d,
        )
    }
    fn __repr__(&self) -> String {
        format!(
            "DiscreteSystem(n_states={}, n_inputs={}, n_outputs={}, ts={})",
            self.inner.n_states(),
            self.inner.n_inputs(),
            self.inner.n_outputs(),
            self.inner.ts
        )
    }
}

/// Zero-order-hold discretization at period `ts`.
#[pyfunction]
pub fn c2d(py: Python<'_>, sys: &PyContinuous, ts: f64) -> PyResult<PyDiscrete> {
    let d = lti::c2d(&sys.inner, ts).map_err(|e| errors::lti(py, &e))?;
    Ok(PyDiscrete { inner: d })
}

/// Controllability matrix `[B, AB, .., A^(n-1) B]`.
#[pyfunction]
#[allow(non_snake_case)]
pub fn ctrb<'py>(
    py: Python<'py>,
    A: &Bound<'py, PyAny>,
    B: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (a, b, _, _) = read_abcd(py, A, B, None, None)?;
    let m = lti::ctrb(&a, &b).map_err(|e| errors::lti(py, &e))?;
    Ok(to_py2(py, &m))
}

/// Observability matrix `[C; CA; ..; C A^(n-1)]`.
#[pyfunction]
#[allow(non_snake_case)]
pub fn obsv<'py>(
    py: Python<'py>,
    A: &Bound<'py, PyAny>,
    C: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let a = matrix(py, A, "A", None, None, "n x n")?;
    let n = a.nrows();
    let c = matrix(py, C, "C", None, Some(n), &format!("p x n with n = {n}"))?;
    let m = lti::obsv(&a, &c).map_err(|e| errors::lti(py, &e))?;
    Ok(to_py2(py, &m))
}

/// Solution of the discrete algebraic Riccati equation. Unpacks as python-control's
/// `X, L, G = dare(A, B, Q, R)`.
#[pyclass(module = "colift", name = "DareResult", frozen)]
pub struct DareResult {
    x: Py<PyArray2<f64>>,
    l: Py<PyArray1<Complex<f64>>>,
    g: Py<PyArray2<f64>>,
    /// Relative Riccati residual (backward-error form).
    #[pyo3(get)]
    residual: f64,
    /// Spectral radius of `A - B G` (< 1).
    #[pyo3(get)]
    spectral_radius: f64,
    /// Doubling plus Newton steps taken.
    #[pyo3(get)]
    iterations: usize,
}

#[pymethods]
impl DareResult {
    /// The stabilizing solution `X` (also `P`).
    #[getter(X)]
    fn x(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.x.clone_ref(py)
    }
    /// The stabilizing solution (colift's name for `X`).
    #[getter(P)]
    fn p(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.x.clone_ref(py)
    }
    /// Closed-loop eigenvalues of `A - B G`, by decreasing modulus.
    #[getter(L)]
    fn l(&self, py: Python<'_>) -> Py<PyArray1<Complex<f64>>> {
        self.l.clone_ref(py)
    }
    /// Gain `G = (R + B'XB)^-1 (B'XA + S')` (also `K`).
    #[getter(G)]
    fn g(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.g.clone_ref(py)
    }
    /// The gain (colift's name for `G`).
    #[getter(K)]
    fn k(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.g.clone_ref(py)
    }
    fn __len__(&self) -> usize {
        3
    }
    fn __iter__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let t = PyTuple::new(
            py,
            [
                self.x.bind(py).as_any(),
                self.l.bind(py).as_any(),
                self.g.bind(py).as_any(),
            ],
        )?;
        t.try_iter().map(|i| i.into_any())
    }
    fn __getitem__<'py>(&self, py: Python<'py>, i: isize) -> PyResult<Bound<'py, PyAny>> {
        match i {
            0 | -3 => Ok(self.x.bind(py).clone().into_any()),
            1 | -2 => Ok(self.l.bind(py).clone().into_any()),
            2 | -1 => Ok(self.g.bind(py).clone().into_any()),
            _ => Err(pyo3::exceptions::PyIndexError::new_err(
                "DareResult has 3 items: X, L, G",
            )),
        }
    }
    fn __repr__(&self) -> String {
        format!(
            "DareResult(residual={:e}, spectral_radius={}, iterations={})",
            self.residual, self.spectral_radius, self.iterations
        )
    }
}

/// A designed discrete LQR. Unpacks as python-control's `K, S, E = dlqr(A, B, Q, R)`.
#[pyclass(module = "colift", name = "LqrResult", frozen)]
pub struct LqrResult {
    k: Py<PyArray2<f64>>,
    s: Py<PyArray2<f64>>,
    e: Py<PyArray1<Complex<f64>>>,
    /// Relative Riccati residual.
    #[pyo3(get)]
    residual: f64,
    /// Doubling steps taken.
    #[pyo3(get)]
    iterations: usize,
}

#[pymethods]
impl LqrResult {
    /// Gain `K`: `u = -K (x - x_ref)`.
    #[getter(K)]
    fn k(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.k.clone_ref(py)
    }
    /// Riccati solution `S` (also `P`).
    #[getter(S)]
    fn s(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.s.clone_ref(py)
    }
    /// Riccati solution (colift's name for `S`).
    #[getter(P)]
    fn p(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.s.clone_ref(py)
    }
    /// Closed-loop poles, eigenvalues of `A - B K`, by decreasing modulus.
    #[getter(E)]
    fn e(&self, py: Python<'_>) -> Py<PyArray1<Complex<f64>>> {
        self.e.clone_ref(py)
    }
    fn __len__(&self) -> usize {
        3
    }
    fn __iter__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let t = PyTuple::new(
            py,
            [
                self.k.bind(py).as_any(),
                self.s.bind(py).as_any(),
                self.e.bind(py).as_any(),
            ],
        )?;
        t.try_iter().map(|i| i.into_any())
    }
    fn __getitem__<'py>(&self, py: Python<'py>, i: isize) -> PyResult<Bound<'py, PyAny>> {
        match i {
            0 | -3 => Ok(self.k.bind(py).clone().into_any()),
            1 | -2 => Ok(self.s.bind(py).clone().into_any()),
            2 | -1 => Ok(self.e.bind(py).clone().into_any()),
            _ => Err(pyo3::exceptions::PyIndexError::new_err(
                "LqrResult has 3 items: K, S, E",
            )),
        }
    }
    fn __repr__(&self) -> String {
        format!(
            "LqrResult(residual={:e}, iterations={})",
            self.residual, self.iterations
        )
    }
}

/// `(sys, Q, R, S)` from `(A, B, Q, R[, S])` or `(sys, Q, R[, S])`.
#[allow(non_snake_case)]
fn problem(
    py: Python<'_>,
    args: &Bound<'_, PyTuple>,
    S: Option<&Bound<'_, PyAny>>,
    name: &str,
) -> PyResult<(DiscreteSs, DMatrix<f64>, DMatrix<f64>, Option<DMatrix<f64>>)> {
    let first = args.get_item(0).map_err(|_| {
        pyo3::exceptions::PyTypeError::new_err(format!(
            "{name}() takes (A, B, Q, R[, S]) or (sys, Q, R[, S])"
        ))
    })?;
    let (sys, rest) = if let Ok(d) = first.downcast::<PyDiscrete>() {
        (d.get().inner.clone(), 1)
    } else {
        if args.len() < 2 {
            return Err(pyo3::exceptions::PyTypeError::new_err(format!(
                "{name}() takes (A, B, Q, R[, S]) or (sys, Q, R[, S])"
            )));
        }
        let (a, b, _, _) = read_abcd(py, &first, &args.get_item(1)?, None, None)?;
        (
            DiscreteSs::new(a, b, 1.0).map_err(|e| errors::lti(py, &e))?,
            2,
        )
    };
    let left = args.len() - rest;
    if !(2..=3).contains(&left) || (left == 3 && S.is_some()) {
        return Err(pyo3::exceptions::PyTypeError::new_err(format!(
            "{name}() takes (A, B, Q, R[, S]) or (sys, Q, R[, S])"
        )));
    }
    let (n, m) = (sys.n_states(), sys.n_inputs());
    let q = matrix(
        py,
        &args.get_item(rest)?,
        "Q",
        Some(n),
        Some(n),
        &format!("n x n with n = {n}"),
    )?;
    let r = matrix(
        py,
        &args.get_item(rest + 1)?,
        "R",
        Some(m),
        Some(m),
        &format!("m x m with m = {m}"),
    )?;
    let s_obj = if left == 3 {
        Some(args.get_item(rest + 2)?)
    } else {
        S.cloned()
    };
    let s = match s_obj {
        Some(s) if !s.is_none() => Some(matrix(
            py,
            &s,
            "S",
            Some(n),
            Some(m),
            &format!("n x m with n = {n}, m = {m}"),
        )?),
        _ => None,
    };
    Ok((sys, q, r, s))
}

/// `dare(A, B, Q, R, S=None)` or `dare(sys, Q, R, S=None)`: the stabilizing solution `X`
/// of `A'XA - X - (A'XB + S)(R + B'XB)^-1 (B'XA + S') + Q = 0`.
#[pyfunction]
#[pyo3(signature = (*args, S = None))]
#[allow(non_snake_case)]
pub fn dare(
    py: Python<'_>,
    args: &Bound<'_, PyTuple>,
    S: Option<&Bound<'_, PyAny>>,
) -> PyResult<DareResult> {
    let (sys, q, r, s) = problem(py, args, S, "dare")?;
    let pb = DareProblem {
        sys: &sys,
        q: &q,
        r: &r,
        s: s.as_ref(),
    };
    let d = py
        .allow_threads(|| control::dare_cross(pb))
        .map_err(|e| errors::lqr(py, &e))?;
    let acl = &sys.a - &sys.b * &d.k;
    let poles = lti::try_sorted_eigenvalues(&acl)
        .map_err(|e| errors::numerical_error(py, e.to_string()))?;
    Ok(DareResult {
        x: to_py2(py, &d.p).unbind(),
        l: complex(py, &poles).unbind(),
        g: to_py2(py, &d.k).unbind(),
        residual: d.residual,
        spectral_radius: d.spectral_radius,
        iterations: d.iterations,
    })
}

/// `dlqr(A, B, Q, R, S=None)` or `dlqr(sys, Q, R, S=None)`: the infinite-horizon discrete
/// LQR of `sum x'Qx + u'Ru + 2 x'Su`.
#[pyfunction]
#[pyo3(signature = (*args, S = None))]
#[allow(non_snake_case)]
pub fn dlqr(
    py: Python<'_>,
    args: &Bound<'_, PyTuple>,
    S: Option<&Bound<'_, PyAny>>,
) -> PyResult<LqrResult> {
    let (sys, q, r, s) = problem(py, args, S, "dlqr")?;
    let pb = DareProblem {
        sys: &sys,
        q: &q,
        r: &r,
        s: s.as_ref(),
    };
    let l = py
        .allow_threads(|| control::dlqr_cross(pb))
        .map_err(|e| errors::lqr(py, &e))?;
    Ok(LqrResult {
        k: to_py2(py, &l.k).unbind(),
        s: to_py2(py, &l.p).unbind(),
        e: complex(py, &l.closed_loop_poles).unbind(),
        residual: l.residual,
        iterations: l.iterations,
    })
}
