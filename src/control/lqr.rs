//! Discrete LQR: the stabilizing solution of the discrete algebraic Riccati equation with a
//! cross term,
//!
//! ```text
//! cost  sum x'Qx + 2 x'Su + u'Ru,        [[Q, S], [S', R]] >= 0,  R + B'PB > 0
//! P = A'PA - (A'PB + S)(R + B'PB)^-1 (B'PA + S') + Q,   K = (R + B'PB)^-1 (B'PA + S'),
//! U = -K (X - X_ref),   rho(A - BK) < 1 (checked before anything is returned)
//! ```
//!
//! Method, chosen on the DAREX collection (tests/it/darex.rs):
//! 1. The data are scaled by `sigma = max |[Q, S; S', R]|` (P scales with it), so that
//!    weights near the overflow limit are solved in range and `P = sigma P~` is checked.
//! 2. Structured doubling (SDA, Chu-Fan-Lin 2005) on the problem without cross term
//!    (`A_s = A - B R^-1 S'`, `Q_s = Q - S R^-1 S'`, `G = B R^-1 B'`):
//!    `W = I + G_k H_k`, `A_{k+1} = A_k W^-1 A_k`, `G_{k+1} = G_k + A_k W^-1 G_k A_k'`,
//!    `H_{k+1} = H_k + A_k' H_k W^-1 A_k`; quadratic to the stabilizing solution when
//!    `R > 0` and `(Q_s, A_s)` is detectable.
//! 3. Where that is not the case (`R` singular, an unstable mode that `Q` does not see, a
//!    breakdown), doubling on the regularized weights `[Q, S; S', R] + delta I` (`delta`
//!    beyond the shift that makes an indefinite joint weight semidefinite) gives a
//!    stabilizing gain `K0`, and Newton's method (Hewer 1971) on the true equation starts from
//!    it: it needs `R + B'PB > 0` only, never `R^-1`, and converges to the maximal solution,
//!    which is the stabilizing one where one exists. Newton that uses its whole budget
//!    converges linearly, the sign of a closed-loop mode on the unit circle: refused.
//! 5. Accepted only with `R + B'PB > 0`, `rho(A - BK) < 1 - STABILITY_MARGIN` and a finite
//!    `P`; otherwise a typed [`LqrError`] says which condition failed.
//! 4. Newton steps in correction form polish every result: with `F(P)` and `A_cl = A - BK`,
//!    solve the Stein equation `A_cl' X A_cl - X = -F(P)` and take `P + X` (Newton's
//!    quadratic convergence). The Stein equation is solved by its Kronecker form up to 10
//!    states (`O(n^6)`) and by Smith's doubling above (`O(n^3 log)`, quadratic in the number
//!    of doublings); without regularization the polish runs up to 24 states.
//!
//! Every loop has a limit and every decomposition is bounded ([`crate::linalg`]).

use super::{Controller, InputBounds, StepInfo, StepStatus};
use crate::linalg::{self, LinalgError};
use crate::lti::DiscreteSs;
use crate::Real;
use nalgebra::{Complex, DMatrix};

/// Why an LQR could not be designed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LqrError {
    /// Weight sizes do not fit the system.
    #[error("dimension mismatch: {0}")]
    Dimension(String),
    /// `R` is not symmetric positive definite ([`dare`], [`dlqr`]) or not symmetric positive
    /// semidefinite ([`dare_cross`], where it may be singular if `R + B'PB > 0`).
    #[error("R is not symmetric positive definite")]
    RNotPositiveDefinite,
    /// `Q` is not symmetric positive semidefinite.
    #[error("Q is not symmetric positive semidefinite")]
    QNotPositiveSemidefinite,
    /// A matrix of the problem has a NaN or infinite entry.
    #[error("matrix `{0}` has a non-finite entry")]
    NonFinite(&'static str),
    /// An unstable mode of `A` cannot be moved by `B` (PBH test).
    #[error("(A, B) is not stabilizable: the mode at {0} is uncontrollable")]
    NotStabilizable(Complex<Real>),
    /// The iteration did not converge within its limit.
    #[error("the Riccati iteration did not converge in {0} steps")]
    NoConvergence(usize),
    /// The equation has no stabilizing solution: the best solution found leaves a closed-loop
    /// mode on or outside the unit circle (typically a mode on the unit circle that `Q` does
    /// not weight, where Newton's method converges only linearly).
    #[error(
        "no stabilizing solution: the best closed loop found has spectral radius \
         {spectral_radius} and tends to the unit circle; does Q weight every mode on the unit \
         circle?"
    )]
    NoStabilizingSolution {
        /// Spectral radius of `A - BK` at the best solution.
        spectral_radius: Real,
    },
    /// `R + B'PB` is not positive definite at any solution found: the problem is not well posed
    /// with this `R` (singular on inputs that do not act on the state, or indefinite).
    #[error("R + B'PB is not positive definite: R is too singular or indefinite for this system")]
    SingularGain,
    /// `P = sigma P~` overflows: the weights are too large for floating point.
    #[error("the Riccati solution overflows (weights of size {0:e} are too large)")]
    Overflow(Real),
    /// A bounded decomposition failed.
    #[error(transparent)]
    Linalg(#[from] LinalgError),
}

/// Closed-loop spectral radius allowed at most `1 - STABILITY_MARGIN`.
pub const STABILITY_MARGIN: Real = 1e-10;
/// Doubling steps allowed.
pub const MAX_DOUBLING: usize = 60;
/// Newton steps allowed.
pub const MAX_NEWTON: usize = 50;

/// Stabilizing solution of the DARE.
#[derive(Debug, Clone)]
pub struct Dare {
    /// Cost-to-go matrix `P`.
    pub p: DMatrix<Real>,
    /// Gain `K = (R + B'PB)^-1 (B'PA + S')`.
    pub k: DMatrix<Real>,
    /// Spectral radius of `A - BK` (< 1).
    pub spectral_radius: Real,
    /// Doubling plus Newton steps taken.
    pub iterations: usize,
    /// Relative residual `||F(P)||_F / (||Q|| + ||A'PA|| + ||(A'PB + S) K||)` with
    /// `F(P) = A'PA - P - (A'PB + S) K + Q` (backward-error form).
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

/// A DARE `(A, B, Q, R, S)` to solve (see the module documentation).
#[derive(Debug, Clone, Copy)]
pub struct DareProblem<'a> {
    /// The system (its `A`, `B`).
    pub sys: &'a DiscreteSs,
    /// State weight `Q`, n x n.
    pub q: &'a DMatrix<Real>,
    /// Input weight `R`, m x m (positive semidefinite).
    pub r: &'a DMatrix<Real>,
    /// Cross weight `S`, n x m (`None` is zero).
    pub s: Option<&'a DMatrix<Real>>,
}

fn is_symmetric(m: &DMatrix<Real>) -> bool {
    (m - m.transpose()).amax() <= 1e-12 * m.amax().max(1.0)
}

/// The Riccati map at `p`.
struct Terms {
    /// `K = (R + B'PB)^-1 (B'PA + S')` (NaN if `R + B'PB` is singular).
    k: DMatrix<Real>,
    /// `F(P) = A'PA - P - (A'PB + S) K + Q`.
    f: DMatrix<Real>,
    /// Relative size of `F(P)` (see [`Dare::residual`]).
    relative: Real,
}

/// Scaled data of one problem: `A`, `B`, and the weights divided by `sigma`.
struct Data {
    a: DMatrix<Real>,
    b: DMatrix<Real>,
    q: DMatrix<Real>,
    r: DMatrix<Real>,
    s: DMatrix<Real>,
}

impl Data {
    fn terms(&self, p: &DMatrix<Real>) -> Terms {
        let (a, b) = (&self.a, &self.b);
        let bpa_s = b.transpose() * p * a + self.s.transpose();
        let g = &self.r + b.transpose() * p * b;
        let k = g
            .lu()
            .solve(&bpa_s)
            .unwrap_or_else(|| DMatrix::from_element(bpa_s.nrows(), bpa_s.ncols(), Real::NAN));
        let (apa, correction) = (a.transpose() * p * a, bpa_s.transpose() * &k);
        let f = &apa - p - &correction + &self.q;
        let relative =
            f.norm() / (self.q.norm() + apa.norm() + correction.norm()).max(Real::MIN_POSITIVE);
        Terms { k, f, relative }
    }

    /// `K = (R + B'PB)^-1 (B'PA + S')` by Cholesky, `None` unless `R + B'PB > 0`.
    fn gain(&self, p: &DMatrix<Real>) -> Option<DMatrix<Real>> {
        let bpa_s = self.b.transpose() * p * &self.a + self.s.transpose();
        Some(
            (&self.r + self.b.transpose() * p * &self.b)
                .cholesky()?
                .solve(&bpa_s),
        )
    }
}

/// Relative residual of the DARE (S = 0) at `p` (see [`Dare::residual`]).
pub fn riccati_residual(
    sys: &DiscreteSs,
    q: &DMatrix<Real>,
    r: &DMatrix<Real>,
    p: &DMatrix<Real>,
) -> Real {
    let m = sys.n_inputs();
    Data {
        a: sys.a.clone(),
        b: sys.b.clone(),
        q: q.clone(),
        r: r.clone(),
        s: DMatrix::zeros(sys.n_states(), m),
    }
    .terms(p)
    .relative
}

/// Relative size of the smallest singular value of `[A - l I, B]` below which a mode counts
/// as uncontrollable: a few hundred round-offs of the data, so that a small but exact `B`
/// (a short sampling period) is not mistaken for none.
const PBH_TOLERANCE: Real = 1e-13;

/// PBH test: every eigenvalue `l` with `|l| >= 1` must leave `[A - l I, B]` with full row rank
/// (its least singular value above [`PBH_TOLERANCE`] times the data's scale).
///
/// Each distinct value is tested once, and a conjugate pair once: `[A - conj(l) I, B]` is the
/// complex conjugate of `[A - l I, B]`, with the same singular values. A real `l` (imaginary
/// part exactly zero, as the real Schur form gives it) is tested by the real SVD of the
/// real matrix (the same singular values, about a quarter of the complex SVD's work). An
/// undamped team has many modes on the unit circle, each of which is tested.
fn check_stabilizable(a: &DMatrix<Real>, b: &DMatrix<Real>) -> Result<(), LqrError> {
    let n = a.nrows();
    let scale = a.norm().max(b.norm()).max(1.0);
    let mut tested: Vec<Complex<Real>> = vec![];
    for l in linalg::eigenvalues(a)? {
        if l.norm() < 1.0 - 1e-10 {
            continue;
        }
        let key = Complex::new(l.re, l.im.abs());
        if tested.contains(&key) {
            continue;
        }
        tested.push(key);
        let smin = if l.im == 0.0 {
            let mut m = DMatrix::<Real>::zeros(n, n + b.ncols());
            m.view_mut((0, 0), (n, n)).copy_from(a);
            for i in 0..n {
                m[(i, i)] -= l.re;
            }
            m.view_mut((0, n), (n, b.ncols())).copy_from(b);
            linalg::singular_values(&m)?.min()
        } else {
            let mut m = DMatrix::<Complex<Real>>::zeros(n, n + b.ncols());
            for i in 0..n {
                for j in 0..n {
                    m[(i, j)] = Complex::new(a[(i, j)], 0.0)
                        - if i == j { l } else { Complex::new(0.0, 0.0) };
                }
                for j in 0..b.ncols() {
                    m[(i, n + j)] = Complex::new(b[(i, j)], 0.0);
                }
            }
            linalg::singular_values_complex(&m)?.min()
        };
        if smin <= PBH_TOLERANCE * scale {
            return Err(LqrError::NotStabilizable(l));
        }
    }
    Ok(())
}

/// Largest state dimension for which the Stein equation is solved by its Kronecker form
/// (an `n^2 x n^2` LU, `O(n^6)`: 324 x 324 at 18 states, 94 % of a 4-drone MPC set-up); above
/// it by Smith's doubling (`O(n^3)` per doubling, see [`stein`]). Every system of the study
/// (fig3-fig5, 10 states) takes the Kronecker path, as before.
const KRONECKER_MAX_STATES: usize = 10;

/// Largest state dimension whose doubling solution is polished by Newton steps when no
/// regularization was needed (above it the doubling's own accuracy is kept).
const POLISH_MAX_STATES: usize = 24;

/// Solves `A' X A - X = -F` for a stable `A` (`X = sum_k A'^k F A^k`): Kronecker LU for
/// small `n`, else Smith's doubling `X_{j+1} = X_j + A_j' X_j A_j`, `A_{j+1} = A_j^2`, which
/// after `j` doublings holds the first `2^j` terms of the sum, so its error falls as
/// `rho(A)^(2^j)` (quadratic convergence; at most [`MAX_DOUBLING`] doublings, `None` if they
/// do not suffice or an iterate is not finite).
fn stein(a: &DMatrix<Real>, f: &DMatrix<Real>) -> Option<DMatrix<Real>> {
    let n = a.nrows();
    if n <= KRONECKER_MAX_STATES {
        let lhs = DMatrix::<Real>::identity(n * n, n * n) - a.transpose().kronecker(&a.transpose());
        let sol = lhs
            .lu()
            .solve(&DMatrix::from_column_slice(n * n, 1, f.as_slice()))?;
        return Some(DMatrix::from_column_slice(n, n, sol.as_slice()));
    }
    let (mut x, mut aj) = (f.clone(), a.clone());
    for _ in 0..MAX_DOUBLING {
        let step = aj.transpose() * &x * &aj;
        x += &step;
        aj = &aj * &aj;
        if !aj.iter().all(|v| v.is_finite()) {
            return None;
        }
        if step.norm() <= Real::EPSILON * x.norm() * 1e-2 || aj.amax() < 1e-300 {
            return Some(x);
        }
    }
    None
}

/// Newton steps in correction form from `p` (whose gain must be stabilizing): solve
/// `A_cl' X A_cl - X = -F(P)` and take `P + X` while the residual falls. (The form that
/// solves for `P` itself stalls near 1e-9 on ill-conditioned instances: it recomputes the
/// large terms that the correction form leaves out.) Returns the best `p`, its terms and
/// the steps taken.
fn newton(d: &Data, mut p: DMatrix<Real>, max_steps: usize) -> (DMatrix<Real>, Terms, usize) {
    let mut t = d.terms(&p);
    let mut steps = 0;
    while steps < max_steps {
        if t.k.iter().any(|v| !v.is_finite()) || t.relative == 0.0 {
            break;
        }
        let acl = &d.a - &d.b * &t.k;
        let Some(x) = stein(&acl, &t.f) else {
            break;
        };
        let next = &p + (&x + x.transpose()) * 0.5;
        let tn = d.terms(&next);
        // Strict decrease, or a correction that is still large (the first steps of Hewer's
        // iteration from a far start may raise the residual before it falls quadratically).
        let large = x.norm() > 1e-6 * next.norm();
        if !(tn.relative < t.relative || (large && tn.relative.is_finite())) {
            break;
        }
        steps += 1;
        (p, t) = (next, tn);
    }
    (p, t, steps)
}

/// Structured doubling on `(A_s, G, H)`; returns `H_inf` and the steps, or `None` on a
/// breakdown, a non-finite iterate or no convergence within [`MAX_DOUBLING`].
fn doubling(
    a: DMatrix<Real>,
    g: DMatrix<Real>,
    h: DMatrix<Real>,
) -> Option<(DMatrix<Real>, usize)> {
    let n = a.nrows();
    let (mut ak, mut gk, mut hk) = (a, g, h);
    let eye = DMatrix::<Real>::identity(n, n);
    for it in 1..=MAX_DOUBLING {
        let w = (&eye + &gk * &hk).lu();
        let (w_a, w_g) = (w.solve(&ak)?, w.solve(&gk)?);
        let h_next = &hk + ak.transpose() * &hk * &w_a;
        let g_next = &gk + &ak * w_g * ak.transpose();
        ak = &ak * w_a;
        let change = (&h_next - &hk).norm();
        hk = (&h_next + h_next.transpose()) * 0.5;
        gk = (&g_next + g_next.transpose()) * 0.5;
        if hk
            .iter()
            .chain(gk.iter())
            .chain(ak.iter())
            .any(|v| !v.is_finite())
        {
            return None;
        }
        if change <= 1e-15 * hk.norm() || ak.norm() <= 1e-300 {
            return Some((hk, it));
        }
    }
    None
}

/// Doubling on `(A, B, Q + delta I, R + delta I, S)`: `None` if `R + delta I` is not
/// positive definite or the doubling fails.
fn doubling_with(d: &Data, delta: Real) -> Option<(DMatrix<Real>, usize)> {
    let (n, m) = (d.a.nrows(), d.b.ncols());
    let r = &d.r + DMatrix::<Real>::identity(m, m) * delta;
    let q = &d.q + DMatrix::<Real>::identity(n, n) * delta;
    let chol = r.cholesky()?;
    let rinv_st = chol.solve(&d.s.transpose());
    let a_s = &d.a - &d.b * &rinv_st;
    let q_s = &q - &d.s * &rinv_st;
    let g = &d.b * chol.solve(&d.b.transpose());
    doubling(a_s, g, (&q_s + q_s.transpose()) * 0.5)
}

/// Spectral radius of `A - BK` and its eigenvalues (largest modulus first), or infinity
/// and none for a non-finite gain.
fn closed_loop_radius(d: &Data, k: &DMatrix<Real>) -> Result<(Real, Vec<Complex<Real>>), LqrError> {
    if k.iter().any(|v| !v.is_finite()) {
        return Ok((Real::INFINITY, vec![]));
    }
    let poles = linalg::eigenvalues(&(&d.a - &d.b * k))?;
    Ok((poles.first().map_or(0.0, |l| l.norm()), poles))
}

fn validate(pb: &DareProblem) -> Result<(), LqrError> {
    let (n, m) = (pb.sys.n_states(), pb.sys.n_inputs());
    let s_shape = pb.s.map_or((n, m), |s| s.shape());
    if pb.q.shape() != (n, n) || pb.r.shape() != (m, m) || s_shape != (n, m) {
        return Err(LqrError::Dimension(format!(
            "Q is {}x{}, R is {}x{}, S is {}x{}; the system needs Q {n}x{n}, R {m}x{m}, S {n}x{m}",
            pb.q.nrows(),
            pb.q.ncols(),
            pb.r.nrows(),
            pb.r.ncols(),
            s_shape.0,
            s_shape.1
        )));
    }
    let finite = |name, x: &DMatrix<Real>| {
        if x.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(LqrError::NonFinite(name))
        }
    };
    finite("A", &pb.sys.a)?;
    finite("B", &pb.sys.b)?;
    finite("Q", pb.q)?;
    finite("R", pb.r)?;
    if let Some(s) = pb.s {
        finite("S", s)?;
    }
    if !is_symmetric(pb.r) {
        return Err(LqrError::RNotPositiveDefinite);
    }
    if !is_symmetric(pb.q) {
        return Err(LqrError::QNotPositiveSemidefinite);
    }
    Ok(())
}

/// Smallest eigenvalue of the joint weight `[[Q, S], [S', R]]`.
fn joint_min_eigenvalue(d: &Data) -> Result<Real, LqrError> {
    let (n, m) = (d.q.nrows(), d.r.nrows());
    let mut joint = DMatrix::zeros(n + m, n + m);
    joint.view_mut((0, 0), (n, n)).copy_from(&d.q);
    joint.view_mut((0, n), (n, m)).copy_from(&d.s);
    joint.view_mut((n, 0), (m, n)).copy_from(&d.s.transpose());
    joint.view_mut((n, n), (m, m)).copy_from(&d.r);
    Ok(linalg::symmetric_eigenvalues(&joint)?.min())
}

/// Regularizations tried, relative to the scaled weights (beyond the shift that makes an
/// indefinite joint weight semidefinite), when plain doubling does not give a stabilizing
/// solution.
const REGULARIZATIONS: [Real; 3] = [1e-8, 1e-4, 1.0];

/// Solves the DARE with cross term for its stabilizing solution (see the module
/// documentation for the method); never returns a `P` whose closed loop is not stable.
pub fn dare_cross(pb: DareProblem) -> Result<Dare, LqrError> {
    dare_with_poles(pb).map(|(d, _)| d)
}

/// [`dare_cross`] and the eigenvalues of its `A - BK`, as its stability check found them
/// (so that [`dlqr_cross`] does not compute them again).
fn dare_with_poles(pb: DareProblem) -> Result<(Dare, Vec<Complex<Real>>), LqrError> {
    validate(&pb)?;
    let (n, m) = (pb.sys.n_states(), pb.sys.n_inputs());
    let s0 = DMatrix::zeros(n, m);
    let s = pb.s.unwrap_or(&s0);
    let sigma = pb.q.amax().max(pb.r.amax()).max(s.amax());
    let sigma = if sigma > 0.0 { sigma } else { 1.0 };
    let d = Data {
        a: pb.sys.a.clone(),
        b: pb.sys.b.clone(),
        q: pb.q / sigma,
        r: pb.r / sigma,
        s: s / sigma,
    };
    check_stabilizable(&d.a, &d.b)?;
    let shift = (-joint_min_eigenvalue(&d)?).max(0.0);

    // Plain doubling where R is definite; else, or if it does not stabilize, doubling on
    // regularized weights for a stabilizing start, then Newton on the true equation.
    let mut best: Option<(DMatrix<Real>, Terms, usize, Real)> = None;
    let mut indefinite_gain = false;
    for delta in std::iter::once(0.0).chain(REGULARIZATIONS.map(|r| r + shift)) {
        let Some((p0, it)) = doubling_with(&d, delta) else {
            continue;
        };
        // A start from a regularized problem: the first Newton step from its gain.
        let budget = if delta == 0.0 { 8 } else { MAX_NEWTON };
        let p0 = if delta == 0.0 {
            p0
        } else {
            let (q, r) = (
                &d.q + DMatrix::<Real>::identity(n, n) * delta,
                &d.r + DMatrix::<Real>::identity(m, m) * delta,
            );
            let reg = Data {
                a: d.a.clone(),
                b: d.b.clone(),
                q,
                r,
                s: d.s.clone(),
            };
            let k0 = reg.terms(&p0).k;
            if closed_loop_radius(&d, &k0)?.0 >= 1.0 {
                continue;
            }
            // Hewer: P1 solves A_cl' P A_cl - P = -(Q - S K0 - K0'S' + K0' R K0).
            let acl = &d.a - &d.b * &k0;
            let w =
                &d.q - &d.s * &k0 - k0.transpose() * d.s.transpose() + k0.transpose() * &d.r * &k0;
            let Some(p1) = stein(&acl, &w) else {
                continue;
            };
            (&p1 + p1.transpose()) * 0.5
        };
        let (p, t, steps) = if n <= POLISH_MAX_STATES || delta != 0.0 {
            newton(&d, p0, budget)
        } else {
            let t = d.terms(&p0);
            (p0, t, 0)
        };
        // The gain by Cholesky: it exists exactly when R + B'PB > 0.
        let Some(k) = d.gain(&p) else {
            indefinite_gain = true;
            continue;
        };
        let (rho, poles) = closed_loop_radius(&d, &k)?;
        let iterations = it + steps + usize::from(delta != 0.0);
        // Newton that uses its whole budget converges linearly: the maximal solution has a
        // closed-loop mode on the unit circle, so it is not accepted as stabilizing.
        let converged = delta == 0.0 || steps < budget;
        if converged && rho < 1.0 - STABILITY_MARGIN && t.relative.is_finite() {
            let pf = &p * sigma;
            if pf.iter().any(|v| !v.is_finite()) {
                return Err(LqrError::Overflow(sigma));
            }
            let dare = Dare {
                p: pf,
                k,
                spectral_radius: rho,
                iterations,
                residual: t.relative,
            };
            return Ok((dare, poles));
        }
        if best.as_ref().is_none_or(|b| rho < b.3) {
            best = Some((p, t, iterations, rho));
        }
    }
    match best {
        Some((_, _, _, rho)) if rho.is_finite() => Err(LqrError::NoStabilizingSolution {
            spectral_radius: rho,
        }),
        _ if indefinite_gain => Err(LqrError::SingularGain),
        Some((_, _, it, _)) => Err(LqrError::NoConvergence(it)),
        None => Err(LqrError::NoConvergence(MAX_DOUBLING)),
    }
}

/// Solves the DARE (`S = 0`, `R` positive definite: the classic LQR) for its stabilizing
/// solution; see [`dare_cross`], which also takes a cross term and a singular `R`.
pub fn dare(sys: &DiscreteSs, q: &DMatrix<Real>, r: &DMatrix<Real>) -> Result<Dare, LqrError> {
    classic(sys, q, r)?;
    dare_cross(DareProblem { sys, q, r, s: None })
}

/// Weights of the classic problem: `R` symmetric positive definite, `Q` symmetric positive
/// semidefinite (sizes and finiteness are checked by [`dare_cross`] first).
fn classic(sys: &DiscreteSs, q: &DMatrix<Real>, r: &DMatrix<Real>) -> Result<(), LqrError> {
    validate(&DareProblem { sys, q, r, s: None })?;
    if r.clone().cholesky().is_none() {
        return Err(LqrError::RNotPositiveDefinite);
    }
    if linalg::symmetric_eigenvalues(q)?.min() < -1e-12 * q.amax().max(1.0) {
        return Err(LqrError::QNotPositiveSemidefinite);
    }
    Ok(())
}

/// Designs the discrete LQR with cross term `S` (cost `x'Qx + 2x'Su + u'Ru`).
pub fn dlqr_cross(pb: DareProblem) -> Result<Lqr, LqrError> {
    // The eigenvalues of `A - BK` for this very `K` (the same matrix, the same bits).
    let (d, closed_loop_poles) = dare_with_poles(pb)?;
    Ok(Lqr {
        k: d.k,
        p: d.p,
        closed_loop_poles,
        residual: d.residual,
        iterations: d.iterations,
    })
}

/// Designs the discrete LQR for `sys` with weights `q`, `r` (`R` positive definite; see
/// [`dlqr_cross`] for a cross term or a singular `R`).
pub fn dlqr(sys: &DiscreteSs, q: &DMatrix<Real>, r: &DMatrix<Real>) -> Result<Lqr, LqrError> {
    classic(sys, q, r)?;
    dlqr_cross(DareProblem { sys, q, r, s: None })
}

/// The LQR law `U = -K (X - X_ref)`, optionally saturated to input bounds.
#[derive(Debug, Clone)]
pub struct LqrController {
    label: String,
    /// Gain, row-major, `m x n`.
    k: Vec<Real>,
    /// The same gain column-major (`kt[j m + i] = K_ij`): the fixed-size laws sum every
    /// input's row in one pass over the states, the inputs side by side.
    kt: Vec<Real>,
    n: usize,
    saturation: Option<InputBounds>,
    /// `X - X_ref` of the step (workspace).
    e: Vec<Real>,
}

impl LqrController {
    /// Wraps a gain; `saturation` clips the input to the bounds when given.
    pub fn new(
        label: impl Into<String>,
        k: &DMatrix<Real>,
        saturation: Option<InputBounds>,
    ) -> Self {
        let n = k.ncols();
        let kt = k.as_slice().to_vec();
        let k = (0..k.nrows())
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .map(|(i, j)| k[(i, j)])
            .collect();
        LqrController {
            label: label.into(),
            k,
            kt,
            n,
            saturation,
            e: vec![0.0; n],
        }
    }
}

impl Controller for LqrController {
    fn label(&self) -> &str {
        &self.label
    }

    fn step(&mut self, x: &[Real], x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        assert!(x.len() == self.n && x_ref.len() == self.n && u.len() * self.n == self.k.len());
        // The team sizes of 1 to 4 drones (`2 (1 + 2n)` states, `n` inputs) on arrays whose
        // loops unroll; any other size on slices. The same operations in the same order.
        let finite = match (self.n, u.len()) {
            (6, 1) => law_fixed::<6, 1>(&self.kt, x, x_ref, u),
            (10, 2) => law_fixed::<10, 2>(&self.kt, x, x_ref, u),
            (14, 3) => law_fixed::<14, 3>(&self.kt, x, x_ref, u),
            (18, 4) => law_fixed::<18, 4>(&self.kt, x, x_ref, u),
            _ => law(&self.k, &mut self.e, x, x_ref, u),
        };
        if !finite {
            u.fill(0.0);
            return StepInfo {
                status: StepStatus::BadInput,
                ..StepInfo::static_law(false)
            };
        }
        let saturated = self.saturation.as_ref().is_some_and(|s| s.clip(u));
        StepInfo::static_law(saturated)
    }
}

/// `u = -K e`, `e = x - x_ref` (`K` row-major, `e` the workspace), each row summed as
/// `Iterator::sum` sums it; false (and `u` unspecified) if an entry of `x` or `x_ref` is
/// not finite. `e` is formed once for every row of `K`, and in the same pass a finiteness
/// check without branches (`v - v` is 0 for a finite `v`, NaN otherwise).
#[inline]
fn law(k: &[Real], e: &mut [Real], x: &[Real], x_ref: &[Real], u: &mut [Real]) -> bool {
    let mut finite = 0.0;
    for (e, (&x, &r)) in e.iter_mut().zip(x.iter().zip(x_ref)) {
        *e = x - r;
        finite += (x - x) + (r - r);
    }
    if finite != 0.0 {
        return false;
    }
    for (ui, row) in u.iter_mut().zip(k.chunks_exact(e.len())) {
        *ui = -row.iter().zip(&*e).map(|(k, e)| k * e).sum::<Real>();
    }
    true
}

/// [`law`] for `N` states and `M` inputs on arrays, from the column-major gain `kt`
/// (`kt[j M + i] = K_ij`): every loop unrolled, no bounds checks inside, and the `M` sums
/// side by side (one pass over the states, the inputs in the lanes of a vector): each
/// input's products and sums in the same order as [`law`]'s, so the same bits. The
/// finiteness test sums in another order, which does not matter: a sum of zeros is zero,
/// and any `NaN` makes it `NaN`.
#[inline(always)]
fn law_fixed<const N: usize, const M: usize>(
    kt: &[Real],
    x: &[Real],
    x_ref: &[Real],
    u: &mut [Real],
) -> bool {
    let (x, r): (&[Real; N], &[Real; N]) = (x.try_into().unwrap(), x_ref.try_into().unwrap());
    let u: &mut [Real; M] = u.try_into().unwrap();
    let kt: &[Real] = &kt[..N * M];
    let mut e = [0.0; N];
    let mut finite = [0.0; 2];
    for j in 0..N {
        e[j] = x[j] - r[j];
        finite[j % 2] += (x[j] - x[j]) + (r[j] - r[j]);
    }
    if finite[0] + finite[1] != 0.0 {
        return false;
    }
    // `Iterator::sum`'s own start and order: a fold of `+` from its neutral value.
    let mut s: [Real; M] = [std::iter::empty::<Real>().sum(); M];
    for j in 0..N {
        for i in 0..M {
            s[i] += kt[j * M + i] * e[j];
        }
    }
    for i in 0..M {
        u[i] = -s[i];
    }
    true
}
