//! Discrete LQR: the stabilizing solution of the discrete algebraic Riccati equation
//!
//! ```text
//! P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q,     K = (R + B'PB)^-1 B'PA,     U = -K (X - X_ref)
//! ```
//!
//! solved by the structured doubling algorithm (SDA, Chu-Fan-Lin 2005), which converges
//! quadratically to the stabilizing solution when `(A, B)` is stabilizable and `(Q, A)`
//! detectable:
//!
//! ```text
//! A0 = A, G0 = B R^-1 B', H0 = Q,   W = I + G_k H_k
//! A_{k+1} = A_k W^-1 A_k,  G_{k+1} = G_k + A_k W^-1 G_k A_k',  H_{k+1} = H_k + A_k' H_k W^-1 A_k
//! ```

use super::{Controller, InputBounds, StepInfo, StepStatus};
use crate::lti::{sorted_eigenvalues, DiscreteSs};
use crate::Real;
use nalgebra::{Complex, DMatrix};

/// Why an LQR could not be designed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LqrError {
    /// Weight sizes do not fit the system.
    #[error("dimension mismatch: {0}")]
    Dimension(String),
    /// `R` is not symmetric positive definite.
    #[error("R is not symmetric positive definite")]
    RNotPositiveDefinite,
    /// `Q` is not symmetric positive semidefinite.
    #[error("Q is not symmetric positive semidefinite")]
    QNotPositiveSemidefinite,
    /// An unstable mode of `A` cannot be moved by `B` (PBH test).
    #[error("(A, B) is not stabilizable: the mode at {0} is uncontrollable")]
    NotStabilizable(Complex<Real>),
    /// The doubling iteration did not converge (e.g. `(Q, A)` not detectable).
    #[error("the Riccati iteration did not converge in {0} steps (is (Q, A) detectable?)")]
    NoConvergence(usize),
}

/// Stabilizing solution of the DARE.
#[derive(Debug, Clone)]
pub struct Dare {
    /// Cost-to-go matrix `P`.
    pub p: DMatrix<Real>,
    /// Doubling steps taken.
    pub iterations: usize,
    /// Relative residual `||A'PA - P - A'PB (R+B'PB)^-1 B'PA + Q||_F` over the sum of the
    /// norms of the terms `||Q|| + ||A'PA|| + ||A'PB (R+B'PB)^-1 B'PA||` (backward-error form).
    pub residual: Real,
}

/// A designed LQR.
#[derive(Debug, Clone)]
pub struct Lqr {
    /// Gain `K`, `U = -K (X - X_ref)`.
    pub k: DMatrix<Real>,
    /// Riccati solution.
    pub p: DMatrix<Real>,
    /// Eigenvalues of `A - B K`, by decreasing modulus.
    pub closed_loop_poles: Vec<Complex<Real>>,
    /// Relative Riccati residual.
    pub residual: Real,
    /// Doubling steps taken.
    pub iterations: usize,
}

fn is_symmetric(m: &DMatrix<Real>) -> bool {
    (m - m.transpose()).amax() <= 1e-12 * m.amax().max(1.0)
}

/// At `p`: the gain `K = (R + B'PB)^-1 B'PA` (NaN if `R + B'PB` is singular), the
/// residual `F(P) = A'PA - P - A'PB K + Q` and its relative size (see [`Dare::residual`]).
fn riccati_terms(
    sys: &DiscreteSs,
    q: &DMatrix<Real>,
    r: &DMatrix<Real>,
    p: &DMatrix<Real>,
) -> (DMatrix<Real>, DMatrix<Real>, Real) {
    let (a, b) = (&sys.a, &sys.b);
    let bpa = b.transpose() * p * a;
    let s = r + b.transpose() * p * b;
    let gain = s
        .lu()
        .solve(&bpa)
        .unwrap_or_else(|| DMatrix::from_element(bpa.nrows(), bpa.ncols(), Real::NAN));
    let (apa, correction) = (a.transpose() * p * a, bpa.transpose() * &gain);
    let res = &apa - p - &correction + q;
    let relative = res.norm() / (q.norm() + apa.norm() + correction.norm()).max(Real::MIN_POSITIVE);
    (gain, res, relative)
}

/// Relative residual of the DARE at `p` (see [`Dare::residual`]).
pub fn riccati_residual(
    sys: &DiscreteSs,
    q: &DMatrix<Real>,
    r: &DMatrix<Real>,
    p: &DMatrix<Real>,
) -> Real {
    riccati_terms(sys, q, r, p).2
}

/// PBH test: every eigenvalue `l` with `|l| >= 1` must leave `[A - l I, B]` with full row rank.
fn check_stabilizable(a: &DMatrix<Real>, b: &DMatrix<Real>) -> Result<(), LqrError> {
    let n = a.nrows();
    let scale = a.norm().max(b.norm()).max(1.0);
    for l in sorted_eigenvalues(a) {
        if l.norm() < 1.0 - 1e-10 {
            continue;
        }
        let mut m = DMatrix::<Complex<Real>>::zeros(n, n + b.ncols());
        for i in 0..n {
            for j in 0..n {
                m[(i, j)] =
                    Complex::new(a[(i, j)], 0.0) - if i == j { l } else { Complex::new(0.0, 0.0) };
            }
            for j in 0..b.ncols() {
                m[(i, n + j)] = Complex::new(b[(i, j)], 0.0);
            }
        }
        let smin = m.singular_values().min();
        if smin <= 1e-10 * scale {
            return Err(LqrError::NotStabilizable(l));
        }
    }
    Ok(())
}

/// Largest state dimension for which the doubling result is polished by Newton steps
/// (each solves an `n^2 x n^2` Stein equation).
const NEWTON_MAX_STATES: usize = 24;

/// Polishes `p` by up to eight Newton steps in correction form: with `F(P)` and
/// `A_cl = A - B K` at `p`, solve the Stein equation `A_cl' X A_cl - X = -F(P)` and take
/// `P + X`, keeping an iterate only while it lowers the residual. (The equivalent form that
/// solves for `P` itself stalls near 1e-9 on ill-conditioned instances: it recomputes the
/// large terms that the correction form leaves out.) Returns the best `p` and its residual.
fn newton_refine(
    sys: &DiscreteSs,
    q: &DMatrix<Real>,
    r: &DMatrix<Real>,
    mut p: DMatrix<Real>,
) -> (DMatrix<Real>, Real) {
    let (mut k, mut f, mut best) = riccati_terms(sys, q, r, &p);
    let n = sys.n_states();
    if n > NEWTON_MAX_STATES {
        return (p, best);
    }
    let (a, b) = (&sys.a, &sys.b);
    for _ in 0..8 {
        if k.iter().any(|v| !v.is_finite()) {
            break;
        }
        let acl = a - b * &k;
        let lhs =
            DMatrix::<Real>::identity(n * n, n * n) - acl.transpose().kronecker(&acl.transpose());
        let Some(sol) = lhs
            .lu()
            .solve(&DMatrix::from_column_slice(n * n, 1, f.as_slice()))
        else {
            break;
        };
        let x = DMatrix::from_column_slice(n, n, sol.as_slice());
        let next = &p + (&x + x.transpose()) * 0.5;
        let (k_next, f_next, res) = riccati_terms(sys, q, r, &next);
        if !(res < best) {
            break;
        }
        (p, k, f, best) = (next, k_next, f_next, res);
    }
    (p, best)
}

/// Solves the DARE for its stabilizing solution by structured doubling (polished by Newton
/// steps for systems of up to 24 states).
pub fn dare(sys: &DiscreteSs, q: &DMatrix<Real>, r: &DMatrix<Real>) -> Result<Dare, LqrError> {
    let (n, m) = (sys.n_states(), sys.n_inputs());
    if q.shape() != (n, n) || r.shape() != (m, m) {
        return Err(LqrError::Dimension(format!(
            "Q is {}x{}, R is {}x{}; the system needs Q {n}x{n} and R {m}x{m}",
            q.nrows(),
            q.ncols(),
            r.nrows(),
            r.ncols()
        )));
    }
    if !is_symmetric(r) || r.iter().any(|v| !v.is_finite()) {
        return Err(LqrError::RNotPositiveDefinite);
    }
    let r_chol = r.clone().cholesky().ok_or(LqrError::RNotPositiveDefinite)?;
    if !is_symmetric(q)
        || q.iter().any(|v| !v.is_finite())
        || q.symmetric_eigenvalues().min() < -1e-12 * q.amax().max(1.0)
    {
        return Err(LqrError::QNotPositiveSemidefinite);
    }
    check_stabilizable(&sys.a, &sys.b)?;

    const MAX_ITER: usize = 60;
    let mut ak = sys.a.clone();
    let mut gk = &sys.b * r_chol.solve(&sys.b.transpose());
    let mut hk = q.clone();
    let eye = DMatrix::<Real>::identity(n, n);
    for it in 1..=MAX_ITER {
        let w = (&eye + &gk * &hk).lu();
        let (Some(w_a), Some(w_g)) = (w.solve(&ak), w.solve(&gk)) else {
            return Err(LqrError::NoConvergence(it));
        };
        let h_next = &hk + ak.transpose() * &hk * &w_a;
        let g_next = &gk + &ak * w_g * ak.transpose();
        ak = &ak * w_a;
        let change = (&h_next - &hk).norm();
        hk = (&h_next + h_next.transpose()) * 0.5;
        gk = (&g_next + g_next.transpose()) * 0.5;
        if hk.iter().any(|v| !v.is_finite()) {
            return Err(LqrError::NoConvergence(it));
        }
        if change <= 1e-15 * hk.norm() || ak.norm() <= 1e-300 {
            let (p, residual) = newton_refine(sys, q, r, hk);
            return Ok(Dare {
                p,
                iterations: it,
                residual,
            });
        }
    }
    Err(LqrError::NoConvergence(MAX_ITER))
}

/// Designs the discrete LQR for `sys` with weights `q`, `r`.
pub fn dlqr(sys: &DiscreteSs, q: &DMatrix<Real>, r: &DMatrix<Real>) -> Result<Lqr, LqrError> {
    let d = dare(sys, q, r)?;
    let (a, b) = (&sys.a, &sys.b);
    let s = r + b.transpose() * &d.p * b;
    let k = s
        .cholesky()
        .ok_or(LqrError::RNotPositiveDefinite)?
        .solve(&(b.transpose() * &d.p * a));
    let closed_loop_poles = sorted_eigenvalues(&(a - b * &k));
    if closed_loop_poles.iter().any(|p| !(p.norm() < 1.0)) {
        return Err(LqrError::NoConvergence(d.iterations));
    }
    Ok(Lqr {
        k,
        p: d.p,
        closed_loop_poles,
        residual: d.residual,
        iterations: d.iterations,
    })
}

/// The LQR law `U = -K (X - X_ref)`, optionally saturated to input bounds.
#[derive(Debug, Clone)]
pub struct LqrController {
    label: String,
    /// Gain, row-major, `m x n`.
    k: Vec<Real>,
    n: usize,
    saturation: Option<InputBounds>,
}

impl LqrController {
    /// Wraps a gain; `saturation` clips the input to the bounds when given.
    pub fn new(
        label: impl Into<String>,
        k: &DMatrix<Real>,
        saturation: Option<InputBounds>,
    ) -> Self {
        let n = k.ncols();
        let k = (0..k.nrows())
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .map(|(i, j)| k[(i, j)])
            .collect();
        LqrController {
            label: label.into(),
            k,
            n,
            saturation,
        }
    }
}

impl Controller for LqrController {
    fn label(&self) -> &str {
        &self.label
    }

    fn step(&mut self, x: &[Real], x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        assert!(x.len() == self.n && x_ref.len() == self.n && u.len() * self.n == self.k.len());
        if x.iter().chain(x_ref).any(|v| !v.is_finite()) {
            u.fill(0.0);
            return StepInfo {
                status: StepStatus::BadInput,
                ..StepInfo::static_law(false)
            };
        }
        for (ui, row) in u.iter_mut().zip(self.k.chunks_exact(self.n)) {
            *ui = -row
                .iter()
                .zip(x.iter().zip(x_ref))
                .map(|(k, (x, r))| k * (x - r))
                .sum::<Real>();
        }
        let saturated = self.saturation.as_ref().is_some_and(|s| s.clip(u));
        StepInfo::static_law(saturated)
    }
}
