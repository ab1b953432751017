//! The primal front door: a QP in the user's terms, dualized for [`DualBoxQp`].
//!
//! ```text
//! min_z  1/2 z'Hz + f'z + sum_{soft i} (w_i t_i + rho_i t_i^2)
//! s.t.   lower_i - t_i <= G_i z <= upper_i + t_i,   t_i >= 0   (t_i = 0 on a hard row)
//! ```
//!
//! with `H` symmetric positive definite and either side of a row possibly infinite. Each
//! finite side becomes a one-sided row `a_j' x <= b_j`; a soft row with `rho_i = 0` keeps
//! `t_i` implicit (its multiplier has the box `[0, w_i]`), one with `rho_i > 0` gets `t_i`
//! as a primal variable with Hessian `2 rho_i`, linear term `w_i` and the hard row
//! `-t_i <= 0`. The [`Dualization`] of the expanded `(H, A)` gives the dual solved by
//! [`DualBoxQp`]; the primal solution is `x = -H^-1 (f + A' lambda)`.

use super::{DualBoxQp, QpSettings, QpStatus};
use crate::Real;
use nalgebra::{Cholesky, DMatrix, DVector, Dyn};
use serde::{Deserialize, Serialize};

/// Invalid QP data.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QpError {
    /// A field with a value that is not allowed.
    #[error("`{field}` = {value}: {allowed}")]
    Field {
        /// Which field (with an index where it has one).
        field: String,
        /// What was given.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// A QP file that cannot be read or parsed.
    #[error("QP file `{path}`: {message}")]
    File {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
}

impl QpError {
    pub(crate) fn field(
        field: impl Into<String>,
        value: impl std::fmt::Display,
        allowed: &str,
    ) -> Self {
        QpError::Field {
            field: field.into(),
            value: value.to_string(),
            allowed: allowed.to_string(),
        }
    }
}

/// How a constraint row is enforced.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum RowSoftness {
    /// Never violated (the problem may then be infeasible).
    Hard,
    /// A violation `t` costs `l1 t + quadratic t^2`.
    Soft {
        /// L1 weight `w` (finite, > 0).
        l1: Real,
        /// Quadratic weight `rho` (finite, >= 0).
        #[serde(default)]
        quadratic: Real,
    },
}

/// The dual of `min 1/2 x'Hx + c'x s.t. A x <= b`: `D = A H^-1 A'`, `d = b + A H^-1 c`,
/// `x = -H^-1 (c + A' lambda)`. Holds the Cholesky factor of `H`, `H^-1 A'` and `D`, so a
/// parametric linear term (the MPC's `d = d0 + E p`) costs one product per solve.
#[derive(Debug, Clone)]
pub struct Dualization {
    h: DMatrix<Real>,
    a: DMatrix<Real>,
    chol: Cholesky<Real, Dyn>,
    hinv_at: DMatrix<Real>,
    dmat: DMatrix<Real>,
}

impl Dualization {
    /// Factors `H` (`n x n`, finite, symmetric to round-off, positive definite) and forms
    /// `H^-1 A'` and `D` (symmetrized) for `A` (`m x n`, finite).
    pub fn new(h: &DMatrix<Real>, a: &DMatrix<Real>) -> Result<Self, QpError> {
        let n = h.nrows();
        if n == 0 || h.ncols() != n {
            return Err(QpError::field(
                "h",
                format!("{}x{}", n, h.ncols()),
                "a square matrix",
            ));
        }
        if let Some(v) = h.iter().find(|v| !v.is_finite()) {
            return Err(QpError::field("h", v, "finite entries"));
        }
        let scale = h.amax().max(1.0);
        if (h - h.transpose()).amax() > 1e-12 * scale {
            return Err(QpError::field("h", "not symmetric", "a symmetric matrix"));
        }
        if a.ncols() != n {
            return Err(QpError::field(
                "g",
                format!("{} columns", a.ncols()),
                &format!("{n} columns (the size of h)"),
            ));
        }
        if let Some(v) = a.iter().find(|v| !v.is_finite()) {
            return Err(QpError::field("g", v, "finite entries"));
        }
        let h = (h + h.transpose()) * 0.5;
        let chol = h.clone().cholesky().ok_or_else(|| {
            QpError::field("h", "not positive definite", "a positive definite matrix")
        })?;
        let hinv_at = chol.solve(&a.transpose());
        let dmat = a * &hinv_at;
        let dmat = (&dmat + dmat.transpose()) * 0.5;
        Ok(Dualization {
            h,
            a: a.clone(),
            chol,
            hinv_at,
            dmat,
        })
    }

    /// `H` (symmetrized).
    pub fn h(&self) -> &DMatrix<Real> {
        &self.h
    }

    /// The constraint matrix `A`.
    pub fn a(&self) -> &DMatrix<Real> {
        &self.a
    }

    /// `H^-1 A'` (`n x m`).
    pub fn hinv_at(&self) -> &DMatrix<Real> {
        &self.hinv_at
    }

    /// The dual Hessian `D = A H^-1 A'` (`m x m`).
    pub fn dmat(&self) -> &DMatrix<Real> {
        &self.dmat
    }

    /// `D` row-major, as [`DualBoxQp::new`] takes it.
    pub fn dmat_rowmajor(&self) -> Vec<Real> {
        self.dmat.transpose().as_slice().to_vec()
    }

    /// `d = b + (H^-1 A')' c` into `d` (no allocation).
    pub fn linear_term(&self, c: &DVector<Real>, b: &DVector<Real>, d: &mut DVector<Real>) {
        d.copy_from(b);
        d.gemv_tr(1.0, &self.hinv_at, c, 1.0);
    }

    /// `x = -H^-1 (c + A' lambda)` into `x` (no allocation).
    pub fn primal(&self, c: &DVector<Real>, lambda: &DVector<Real>, x: &mut DVector<Real>) {
        x.copy_from(c);
        x.gemv_tr(1.0, &self.a, lambda, 1.0);
        self.chol.solve_mut(x);
        x.neg_mut();
    }
}

/// What a one-sided row of the expanded problem comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Side {
    /// `G_i z (- t_i) <= upper_i`.
    Upper(usize),
    /// `-G_i z (- t_i) <= -lower_i`.
    Lower(usize),
    /// `-t_i <= 0` for the explicit slack of row `i`.
    Slack(usize),
}

/// KKT residuals of a solution, recomputed from the primal `x` in the expanded problem
/// `min 1/2 x'Hx + c'x + sum_j w_j max(0, a_j'x - b_j)` (hard rows: `w_j = inf`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct QpKkt {
    /// `||Hx + c + A' lambda||_inf / (1 + ||Hx||_inf + ||c||_inf + ||A' lambda||_inf)`.
    pub stationarity: Real,
    /// Largest violation `a_j'x - b_j` of a hard row, over `1 + ||b||_inf`.
    pub primal: Real,
    /// Largest distance of a multiplier outside `[0, w_j]`, over `1 + max finite w`.
    pub dual: Real,
    /// Largest `lambda_j max(0, s_j)` or `(w_j - lambda_j) max(0, -s_j)`, `s = b - Ax`,
    /// over `(1 + ||lambda||_inf)(1 + ||b||_inf)`.
    pub complementarity: Real,
}

impl QpKkt {
    /// The largest of the four residuals.
    pub fn max(&self) -> Real {
        self.stationarity
            .max(self.primal)
            .max(self.dual)
            .max(self.complementarity)
    }
}

/// A validated QP with its dualization, solver and every work vector.
#[derive(Debug, Clone)]
pub struct QpProblem {
    n: usize,
    f: DVector<Real>,
    g: DMatrix<Real>,
    lower: Vec<Real>,
    upper: Vec<Real>,
    softness: Vec<RowSoftness>,
    settings: QpSettings,
    sides: Vec<Side>,
    /// Explicit slack column of each row (`None`: none).
    slack_of: Vec<Option<usize>>,
    dual: Dualization,
    solver: DualBoxQp,
    c: DVector<Real>,
    b: DVector<Real>,
    d: DVector<Real>,
    lambda_x: DVector<Real>,
    x: DVector<Real>,
    lambda_rows: Vec<Real>,
    status: QpStatus,
    iterations: u32,
}

fn check_len(field: &str, len: usize, want: usize) -> Result<(), QpError> {
    if len == want {
        Ok(())
    } else {
        Err(QpError::field(
            field,
            format!("{len} entries"),
            &format!("{want} entries"),
        ))
    }
}

fn check_bounds(lower: &[Real], upper: &[Real]) -> Result<(), QpError> {
    for (i, (&lo, &up)) in lower.iter().zip(upper).enumerate() {
        if lo.is_nan() || lo == Real::INFINITY {
            return Err(QpError::field(
                format!("lower[{i}]"),
                lo,
                "a number below +inf",
            ));
        }
        if up.is_nan() || up == Real::NEG_INFINITY {
            return Err(QpError::field(
                format!("upper[{i}]"),
                up,
                "a number above -inf",
            ));
        }
        if lo > up {
            return Err(QpError::field(
                format!("lower[{i}]"),
                lo,
                &format!("at most upper[{i}] = {up}"),
            ));
        }
    }
    Ok(())
}

impl QpProblem {
    /// Validates and dualizes `min 1/2 z'Hz + f'z` over `lower <= G z <= upper` (a side may
    /// be infinite) with each row's `softness`. Errors name the field, the value and what
    /// is allowed.
    pub fn new(
        h: DMatrix<Real>,
        f: DVector<Real>,
        g: DMatrix<Real>,
        lower: Vec<Real>,
        upper: Vec<Real>,
        softness: Vec<RowSoftness>,
        settings: QpSettings,
    ) -> Result<Self, QpError> {
        settings.validate()?;
        let (n, m) = (h.nrows(), g.nrows());
        check_len("f", f.len(), n)?;
        if let Some(v) = f.iter().find(|v| !v.is_finite()) {
            return Err(QpError::field("f", v, "finite entries"));
        }
        check_len("lower", lower.len(), m)?;
        check_len("upper", upper.len(), m)?;
        check_len("softness", softness.len(), m)?;
        check_bounds(&lower, &upper)?;
        for (i, s) in softness.iter().enumerate() {
            if let RowSoftness::Soft { l1, quadratic } = *s {
                if !(l1.is_finite() && l1 > 0.0) {
                    return Err(QpError::field(
                        format!("softness[{i}].l1"),
                        l1,
                        "finite and > 0",
                    ));
                }
                if !(quadratic.is_finite() && quadratic >= 0.0) {
                    return Err(QpError::field(
                        format!("softness[{i}].quadratic"),
                        quadratic,
                        "finite and >= 0",
                    ));
                }
            }
        }
        if g.ncols() != n {
            return Err(QpError::field(
                "g",
                format!("{} columns", g.ncols()),
                &format!("{n} columns (the size of h)"),
            ));
        }
        // Expanded variables: z, then one slack per row with a quadratic weight.
        let mut slack_of = vec![None; m];
        let mut nx = n;
        for (i, s) in softness.iter().enumerate() {
            if matches!(s, RowSoftness::Soft { quadratic, .. } if *quadratic > 0.0) {
                slack_of[i] = Some(nx);
                nx += 1;
            }
        }
        let mut sides = vec![];
        for i in 0..m {
            if upper[i].is_finite() {
                sides.push(Side::Upper(i));
            }
            if lower[i].is_finite() {
                sides.push(Side::Lower(i));
            }
            if slack_of[i].is_some() {
                sides.push(Side::Slack(i));
            }
        }
        let mj = sides.len();
        let mut hx = DMatrix::zeros(nx, nx);
        hx.view_mut((0, 0), (n, n)).copy_from(&h);
        let mut a = DMatrix::zeros(mj, nx);
        let mut weight = vec![Real::INFINITY; mj];
        for (j, side) in sides.iter().enumerate() {
            let (i, sign) = match *side {
                Side::Upper(i) => (i, 1.0),
                Side::Lower(i) => (i, -1.0),
                Side::Slack(i) => {
                    a[(j, slack_of[i].unwrap_or(0))] = -1.0;
                    continue;
                }
            };
            for c in 0..n {
                a[(j, c)] = sign * g[(i, c)];
            }
            match (softness[i], slack_of[i]) {
                (_, Some(s)) => a[(j, s)] = -1.0,
                (RowSoftness::Soft { l1, .. }, None) => weight[j] = l1,
                (RowSoftness::Hard, None) => {}
            }
        }
        for (i, s) in softness.iter().enumerate() {
            if let (Some(col), RowSoftness::Soft { quadratic, .. }) = (slack_of[i], s) {
                hx[(col, col)] = 2.0 * quadratic;
            }
        }
        let dual = Dualization::new(&hx, &a)?;
        let solver = DualBoxQp::new(dual.dmat_rowmajor(), weight, nx, settings);
        let mut p = QpProblem {
            n,
            f: f.clone(),
            g,
            lower,
            upper,
            softness,
            settings,
            sides,
            slack_of,
            dual,
            solver,
            c: DVector::zeros(nx),
            b: DVector::zeros(mj),
            d: DVector::zeros(mj),
            lambda_x: DVector::zeros(mj),
            x: DVector::zeros(nx),
            lambda_rows: vec![0.0; m],
            status: QpStatus::MaxIterations,
            iterations: 0,
        };
        p.load_linear();
        Ok(p)
    }

    /// Writes `c` and `b` of the expanded problem from `f` and the bounds.
    fn load_linear(&mut self) {
        self.c.rows_mut(0, self.n).copy_from(&self.f);
        for (i, s) in self.softness.iter().enumerate() {
            if let (Some(col), RowSoftness::Soft { l1, .. }) = (self.slack_of[i], s) {
                self.c[col] = *l1;
            }
        }
        for (j, side) in self.sides.iter().enumerate() {
            self.b[j] = match *side {
                Side::Upper(i) => self.upper[i],
                Side::Lower(i) => -self.lower[i],
                Side::Slack(_) => 0.0,
            };
        }
    }

    /// Replaces the linear term `f` in place (no allocation).
    pub fn set_f(&mut self, f: &[Real]) -> Result<(), QpError> {
        check_len("f", f.len(), self.n)?;
        if let Some(v) = f.iter().find(|v| !v.is_finite()) {
            return Err(QpError::field("f", v, "finite entries"));
        }
        self.f.as_mut_slice().copy_from_slice(f);
        self.load_linear();
        Ok(())
    }

    /// Replaces the row bounds in place (no allocation). Which sides are finite is part of
    /// the problem's structure and cannot change.
    pub fn set_bounds(&mut self, lower: &[Real], upper: &[Real]) -> Result<(), QpError> {
        check_len("lower", lower.len(), self.lower.len())?;
        check_len("upper", upper.len(), self.upper.len())?;
        check_bounds(lower, upper)?;
        for i in 0..lower.len() {
            if lower[i].is_finite() != self.lower[i].is_finite() {
                return Err(QpError::field(
                    format!("lower[{i}]"),
                    lower[i],
                    "finite exactly where the problem was built with a finite lower bound",
                ));
            }
            if upper[i].is_finite() != self.upper[i].is_finite() {
                return Err(QpError::field(
                    format!("upper[{i}]"),
                    upper[i],
                    "finite exactly where the problem was built with a finite upper bound",
                ));
            }
        }
        self.lower.copy_from_slice(lower);
        self.upper.copy_from_slice(upper);
        self.load_linear();
        Ok(())
    }

    /// Warm start from row multipliers in the convention of [`QpSolution::lambda`]
    /// (positive: upper side active; negative: lower side).
    pub fn warm_start(&mut self, lambda: &[Real]) -> Result<(), QpError> {
        check_len("warm_start", lambda.len(), self.lower.len())?;
        if let Some(v) = lambda.iter().find(|v| !v.is_finite()) {
            return Err(QpError::field("warm_start", v, "finite entries"));
        }
        let expanded: Vec<Real> = self
            .sides
            .iter()
            .map(|s| match *s {
                Side::Upper(i) => lambda[i].max(0.0),
                Side::Lower(i) => (-lambda[i]).max(0.0),
                Side::Slack(_) => 0.0,
            })
            .collect();
        self.solver.warm_start(&expanded);
        Ok(())
    }

    /// Forgets the warm start (the next solve starts from `lambda = 0`).
    pub fn reset(&mut self) {
        self.solver.reset();
    }

    /// Solves, warm-started from the previous solve (no allocation).
    pub fn solve(&mut self) -> QpSolution<'_> {
        self.dual.linear_term(&self.c, &self.b, &mut self.d);
        let info = self.solver.solve(self.d.as_slice());
        self.status = info.status;
        self.iterations = info.iterations;
        self.lambda_x
            .as_mut_slice()
            .copy_from_slice(self.solver.lambda());
        self.dual.primal(&self.c, &self.lambda_x, &mut self.x);
        self.lambda_rows.fill(0.0);
        for (j, side) in self.sides.iter().enumerate() {
            match *side {
                Side::Upper(i) => self.lambda_rows[i] += self.lambda_x[j],
                Side::Lower(i) => self.lambda_rows[i] -= self.lambda_x[j],
                Side::Slack(_) => {}
            }
        }
        QpSolution { problem: self }
    }

    /// The last solution (status `MaxIterations` with zero iterations before any solve).
    pub fn solution(&self) -> QpSolution<'_> {
        QpSolution { problem: self }
    }

    /// Number of variables `n`.
    pub fn n_variables(&self) -> usize {
        self.n
    }

    /// Number of constraint rows.
    pub fn n_rows(&self) -> usize {
        self.lower.len()
    }

    /// The Hessian `H`.
    pub fn h(&self) -> DMatrix<Real> {
        self.dual.h().view((0, 0), (self.n, self.n)).into_owned()
    }

    /// The linear term `f`.
    pub fn f(&self) -> &DVector<Real> {
        &self.f
    }

    /// The constraint rows `G`.
    pub fn g(&self) -> &DMatrix<Real> {
        &self.g
    }

    /// Lower row bounds.
    pub fn lower(&self) -> &[Real] {
        &self.lower
    }

    /// Upper row bounds.
    pub fn upper(&self) -> &[Real] {
        &self.upper
    }

    /// Each row's softness.
    pub fn softness(&self) -> &[RowSoftness] {
        &self.softness
    }

    /// The settings.
    pub fn settings(&self) -> &QpSettings {
        &self.settings
    }

    /// The dualization of the expanded problem.
    pub fn dualization(&self) -> &Dualization {
        &self.dual
    }

    /// The penalty objective `1/2 z'Hz + f'z + sum_soft (w t + rho t^2)` at `z` with the
    /// least violations `t`, hard rows ignored (their violation is [`QpKkt::primal`]).
    pub fn objective(&self, z: &[Real]) -> Real {
        let n = self.n;
        let h = self.dual.h();
        let mut obj = 0.0;
        for i in 0..n {
            let hz: Real = (0..n).map(|k| h[(i, k)] * z[k]).sum();
            obj += z[i] * (0.5 * hz + self.f[i]);
        }
        for (i, s) in self.softness.iter().enumerate() {
            if let RowSoftness::Soft { l1, quadratic } = *s {
                let gz: Real = (0..n).map(|k| self.g[(i, k)] * z[k]).sum();
                let t = (gz - self.upper[i]).max(self.lower[i] - gz).max(0.0);
                obj += l1 * t + quadratic * t * t;
            }
        }
        obj
    }
}

/// The outcome of [`QpProblem::solve`], borrowed from the problem.
#[derive(Debug, Clone, Copy)]
pub struct QpSolution<'a> {
    problem: &'a QpProblem,
}

impl QpSolution<'_> {
    /// Status.
    pub fn status(&self) -> QpStatus {
        self.problem.status
    }

    /// Active-set changes taken.
    pub fn iterations(&self) -> u32 {
        self.problem.iterations
    }

    /// Primal solution `z = -H^-1 (f + G' lambda)`.
    pub fn z(&self) -> &[Real] {
        &self.problem.x.as_slice()[..self.problem.n]
    }

    /// Row multipliers `lambda_upper - lambda_lower`, so that `Hz + f + G' lambda = 0`
    /// (without quadratic slacks).
    pub fn lambda(&self) -> &[Real] {
        &self.problem.lambda_rows
    }

    /// KKT residuals recomputed from the primal solution (`O(n^2 + m n)`, no allocation;
    /// computed on request, off the solve's path).
    pub fn kkt(&self) -> QpKkt {
        let p = self.problem;
        let (h, a) = (p.dual.h(), p.dual.a());
        let (x, lambda, w) = (&p.x, &p.lambda_x, p.solver.upper());
        let nx = x.len();
        let (mut res, mut hz_max, mut gl_max) = (0.0 as Real, 0.0 as Real, 0.0 as Real);
        for c in 0..nx {
            let hz: Real = (0..nx).map(|k| h[(c, k)] * x[k]).sum();
            let gl: Real = (0..lambda.len()).map(|j| a[(j, c)] * lambda[j]).sum();
            res = res.max((hz + p.c[c] + gl).abs());
            hz_max = hz_max.max(hz.abs());
            gl_max = gl_max.max(gl.abs());
        }
        let stationarity = res / (1.0 + hz_max + p.c.amax() + gl_max);
        let bscale = 1.0 + if p.b.is_empty() { 0.0 } else { p.b.amax() };
        let wmax = w
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(0.0, Real::max);
        let (mut primal, mut dual, mut comp): (Real, Real, Real) = (0.0, 0.0, 0.0);
        for j in 0..lambda.len() {
            let ax: Real = (0..nx).map(|k| a[(j, k)] * x[k]).sum();
            let (l, s) = (lambda[j], p.b[j] - ax);
            if w[j].is_finite() {
                comp = comp.max((w[j] - l) * (-s).max(0.0));
            } else {
                primal = primal.max(-s);
            }
            dual = dual.max(-l).max(l - w[j]);
            comp = comp.max(l * s.max(0.0));
        }
        let lmax = if lambda.is_empty() {
            0.0
        } else {
            lambda.amax()
        };
        QpKkt {
            stationarity,
            primal: primal.max(0.0) / bscale,
            dual: dual.max(0.0) / (1.0 + wmax),
            complementarity: comp / ((1.0 + lmax) * bscale),
        }
    }
}
