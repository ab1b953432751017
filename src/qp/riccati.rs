//! A primal-dual interior-point method for the stage-wise (sparse) MPC problem, each Newton
//! step solved by a Riccati recursion on the banded KKT system, so that its cost grows
//! linearly with the horizon `N` (the idea of HPIPM's Riccati IPM; colift's own code).
//!
//! The problem, for a measured `x_0`, a state reference `x_r` and an input reference `u_r`:
//!
//! ```text
//! min  sum_{k=1..N} (x_k - x_r)' Q_k (x_k - x_r) + sum_{k=0..N-1} (u_k - u_r)' R (u_k - u_r)
//!        + sum_{k=1..N} sum_b (w_b s_kb + rho_b s_kb^2)
//! s.t. x_{k+1} = A x_k + B u_k                 (k = 0..N-1; Q_k = Q, Q_N terminal)
//!      u_lo <= u_k <= u_hi                     (hard; infinite sides dropped)
//!      lo_b - s_kb <= x_k[i_b] <= hi_b + s_kb,  s_kb >= 0   (one slack per bound and step)
//! ```
//!
//! A hard state bound is the same row with the exact-penalty weight `w_b` of the dense MPC
//! ([`crate::control::HARD_PENALTY`]); a hard bound violated at the optimum by more than
//! `1e-9` makes the status [`QpStatus::Infeasible`] (the plan is then the least-violating
//! one, as the dense MPC's).
//!
//! Every inequality row `c'y <= d` gets a slack `t > 0` and a multiplier `z > 0`. One
//! Newton step of the perturbed KKT conditions `t z = sigma mu` (Mehrotra's predictor and
//! corrector share one factorization) eliminates `t`, `z` (weights `W = Z / T` on the
//! rows), then each stage's slacks `s_kb` (a scalar Schur complement on `x_k[i_b]`), and
//! leaves an equality-constrained LQ problem in `(dx, du)` with stage weights
//! `Q~_k = 2 Q_k + D_k` (`D_k` diagonal), `R~_k = 2 R + E_k`, solved backwards by
//!
//! ```text
//! P_N = Q~_N;  Rh_k = R~_k + B' P_{k+1} B,  K_k = -Rh_k^-1 B' P_{k+1} A,
//! P_k = Q~_k + A' P_{k+1} A + (B' P_{k+1} A)' K_k
//! ```
//!
//! and forwards `du_k = K_k dx_k + k_k`, `dx_{k+1} = A dx_k + B du_k + c_k` (`c_k` the
//! dynamics residual of an infeasible start); the dynamics multipliers follow from
//! `nu_{k-1} = A' nu_k - (Q~_k dx_k + g~_k)`. Per iteration `O(N (nx^3 + nx^2 nu + nu^3))`
//! flops. Workspace is allocated once ([`RiccatiIpm::new`]); a solve allocates nothing.
//! Once `mu` is below `1e-6` each Newton solve takes one step of iterative refinement on
//! the unreduced system (its rounding errors grow like `1 / mu` near the end). The
//! factorization forms `M = [A B]' P_{k+1} [A B]` from one product `P_{k+1} [A B]` and
//! keeps `P_k = Q~_k + A'P_{k+1}A - V'V` (`V = L^-1 B'P_{k+1}A`, `Rh_k = L L'`) exactly
//! symmetric; diagonal `Q`, `Q_N` are multiplied as diagonals; on x86-64 CPUs with AVX2
//! the factorization, the Newton solve and the residuals run an AVX2 build of the same
//! code (the same sums in the same order: the same bits as the portable build). The cold start puts the multiplier of
//! each slack's row `-s <= 0` at the bound's weight, so that the slack's stationarity holds
//! at the start (a start at 1 with a hard bound's weight `1e6` made Mehrotra's corrector
//! drive `mu` up); a corrector that shortens the step below a tenth of the predictor's, or
//! follows a predictor step below 0.1, is replaced by the centred direction without the
//! second-order term.
//! Convergence: the stationarity residual (infinity norm, relative to the largest of its
//! terms, multiplier terms included), the dynamics and row residuals (relative to
//! `1 + |data|`) and the mean complementarity `mu = t'z / m` all below the tolerance.
//!
//! Polish. An interior point stops at `t_i z_i ~ mu`, so a weakly active row (both `t_i`
//! and `z_i` near zero at the optimum) leaves the plan `O(sqrt(mu))` away, about `1e-7`
//! at `mu = 1e-12`, where an active-set method (the dense MPC) is exact. And with a hard
//! bound's weight `1e6` beside `O(1)` multipliers, Mehrotra's common `sigma mu` can cycle
//! (mu 0.1 to 0.3 for ever, residuals at round-off). So once the residuals are below
//! `1e-8` and `mu` below `1e-6` (or after 15 iterations with the residuals there), the
//! iterate is polished on its active set `z_i > t_i`: those rows as equalities, the others dropped,
//! solved by proximal iterations `[K, C_A'; C_A, -eps I] d = -r` on the exact system's
//! residual with one Riccati factorization (weights `1/eps` on the active rows, 0 on the
//! others; `eps = 1e-9 / max|H|`). The polished point is kept only if its relative KKT
//! residual is below `1e-12`, the dropped rows hold and the active multipliers are
//! non-negative (to `1e-12` of their scale); otherwise the interior point goes on (an
//! active set that failed is not tried again in the same solve). A kept polish ends the
//! solve with `mu = 0`: the plan is the exact optimum of that active set, as the dense
//! MPC's is.

use super::QpStatus;
use crate::Real;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// The polish is tried once the relative residual and `mu` are below this.
const POLISH_FROM: Real = 1e-8;
/// ... and `mu` below this (the active set `z > t` is usually settled well before `mu`
/// reaches the tolerance; a refused polish costs about one iteration and is not retried
/// on the same active set).
const POLISH_MU: Real = 1e-6;
/// ... or after this many iterations with the residual below [`POLISH_FROM`] (a stalled
/// centring: the exact penalty's multipliers `1e6` beside `O(1)` ones).
const POLISH_STALL: u32 = 15;
/// Iterative refinement of a Newton direction only once `mu` is below this: the reduced
/// system's rounding errors grow like `1 / mu`, and above it they are far below the
/// step's own accuracy (the next iteration corrects them).
const REFINE_BELOW: Real = 1e-6;
/// Proximal iterations of one polish.
const POLISH_ITERATIONS: usize = 8;
/// A polished point is kept if its relative KKT residual, the violation of its dropped
/// rows and the negative part of its multipliers are below this (relative).
const POLISH_ACCEPT: Real = 1e-12;

/// A bound on one state component over `x_1..x_N`, with one slack per step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StageBound {
    /// State index.
    pub index: usize,
    /// Lower bound (may be `-inf`).
    pub lower: Real,
    /// Upper bound (may be `+inf`).
    pub upper: Real,
    /// L1 weight `w` of the slack (> 0).
    pub l1: Real,
    /// Quadratic weight `rho` of the slack (>= 0).
    pub quadratic: Real,
    /// Whether a violation at the optimum makes the status `Infeasible`.
    pub hard: bool,
}

/// The fixed data of a stage-wise problem (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct StageProblem {
    /// `A` (`nx x nx`).
    pub a: DMatrix<Real>,
    /// `B` (`nx x nu`).
    pub b: DMatrix<Real>,
    /// Stage weight `Q` (symmetric PSD).
    pub q: DMatrix<Real>,
    /// Terminal weight `Q_N` (symmetric PSD).
    pub qn: DMatrix<Real>,
    /// Input weight `R` (symmetric PD).
    pub r: DMatrix<Real>,
    /// Horizon `N >= 1`.
    pub horizon: usize,
    /// Input lower bounds (`-inf` for none).
    pub u_lower: Vec<Real>,
    /// Input upper bounds (`+inf` for none).
    pub u_upper: Vec<Real>,
    /// State bounds.
    pub bounds: Vec<StageBound>,
}

/// Settings of the interior-point method.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RiccatiSettings {
    /// Iteration limit (>= 1).
    pub max_iterations: u32,
    /// Tolerance on the relative residuals and on `mu` (finite, > 0).
    pub tolerance: Real,
    /// Start from the previous solution shifted by one stage (when the caller asks for a
    /// warm start) instead of the cold interior point.
    pub warm_start: bool,
}

impl Default for RiccatiSettings {
    fn default() -> Self {
        RiccatiSettings {
            max_iterations: 100,
            tolerance: 1e-12,
            warm_start: false,
        }
    }
}

/// Invalid data for [`RiccatiIpm::new`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{key}` = {value}: {allowed}")]
pub struct RiccatiError {
    /// Which datum.
    pub key: String,
    /// What was given.
    pub value: String,
    /// What is allowed.
    pub allowed: String,
}

/// What a solve reports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RiccatiInfo {
    /// Status.
    pub status: QpStatus,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Mean complementarity `t'z / m` at the end (0 after a kept polish).
    pub mu: Real,
    /// Largest relative residual (stationarity, dynamics, rows) at the end.
    pub residual: Real,
}

/// An inequality row on an input: `sign u_k[j] <= rhs`.
#[derive(Debug, Clone, Copy)]
struct URow {
    j: usize,
    sign: Real,
    rhs: Real,
}

/// An inequality row on a state bound: `sign x_k[i] - s_kb <= rhs` (`sign = 0`: `-s <= 0`).
#[derive(Debug, Clone, Copy)]
struct XRow {
    b: usize,
    i: usize,
    sign: Real,
    rhs: Real,
}

/// The interior-point solver with its workspace (allocated once).
#[derive(Debug, Clone)]
pub struct RiccatiIpm {
    nx: usize,
    nu: usize,
    n: usize,
    nb: usize,
    settings: RiccatiSettings,
    /// Column-major model and weights (`2 Q`, `2 Q_N`, `2 R`).
    a: Vec<Real>,
    b: Vec<Real>,
    q2: Vec<Real>,
    qn2: Vec<Real>,
    r2: Vec<Real>,
    bounds: Vec<StageBound>,
    urows: Vec<URow>,
    xrows: Vec<XRow>,
    // Parameters.
    x0: Vec<Real>,
    xr: Vec<Real>,
    ur: Vec<Real>,
    // Iterate: u (N nu), x (x_1..x_N), s (N nb), nu (N nx), t and z (N (mu + mx)).
    u: Vec<Real>,
    x: Vec<Real>,
    s: Vec<Real>,
    nu_d: Vec<Real>,
    t: Vec<Real>,
    z: Vec<Real>,
    // Residuals.
    rd_u: Vec<Real>,
    rd_x: Vec<Real>,
    rd_s: Vec<Real>,
    re: Vec<Real>,
    ri: Vec<Real>,
    // Newton directions (and the affine ones for the corrector).
    du: Vec<Real>,
    dx: Vec<Real>,
    ds: Vec<Real>,
    dnu: Vec<Real>,
    dt: Vec<Real>,
    dz: Vec<Real>,
    dt_aff: Vec<Real>,
    dz_aff: Vec<Real>,
    rc: Vec<Real>,
    // Iterative refinement: the first direction and the right-hand side, saved.
    d_save: Vec<Real>,
    r_save: Vec<Real>,
    /// `[A B]` column-major (`nx x (nx + nu)`).
    ab: Vec<Real>,
    /// Whether `Q` and `Q_N` are diagonal (their products are then `nx` multiplications).
    q_diag: bool,
    qn_diag: bool,
    /// `P_{k+1}` per stage (column-major, `nx x nx` each).
    pk: Vec<Real>,
    // Factorization per stage.
    d_x: Vec<Real>,
    e_u: Vec<Real>,
    hss: Vec<Real>,
    hsx: Vec<Real>,
    w_nn: Vec<Real>,
    chol: Vec<Real>,
    gain: Vec<Real>,
    pc: Vec<Real>,
    kff: Vec<Real>,
    // Reduced gradients.
    gx: Vec<Real>,
    gu: Vec<Real>,
    gs: Vec<Real>,
    // Scratch: `P_{k+1} [A B]` and `V = L^-1 B' P_{k+1} A` of the factorization.
    pab: Vec<Real>,
    sm: Vec<Real>,
    vx: Vec<Real>,
    vx2: Vec<Real>,
    vu: Vec<Real>,
    // Polish: the saved iterate, the multipliers of the active rows, the active set and the
    // set of the last failed attempt.
    save: Vec<Real>,
    z_pol: Vec<Real>,
    active: Vec<bool>,
    tried: Vec<bool>,
    has_tried: bool,
    has_solution: bool,
    /// Whether [`RiccatiIpm::direction`] refines (`mu` below [`REFINE_BELOW`]).
    refine: bool,
    /// Whether the AVX2 builds of the kernels run (see [`has_avx2`]).
    avx2: bool,
}

/// `sum a_i b_i`.
#[inline(always)]
fn dot(a: &[Real], b: &[Real]) -> Real {
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// `y += alpha x`.
#[inline(always)]
fn axpy(alpha: Real, x: &[Real], y: &mut [Real]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// `y (+)= M v` for column-major `M` (`rows x v.len()`).
#[inline(always)]
fn matvec(m: &[Real], rows: usize, v: &[Real], y: &mut [Real], add: bool) {
    if !add {
        y.fill(0.0);
    }
    for (j, &vj) in v.iter().enumerate() {
        if vj != 0.0 {
            axpy(vj, &m[j * rows..(j + 1) * rows], y);
        }
    }
}

/// `y (+)= M' v` for column-major `M` (`v.len() x cols`).
#[inline(always)]
fn matvec_t(m: &[Real], rows: usize, v: &[Real], y: &mut [Real], add: bool) {
    for (j, yj) in y.iter_mut().enumerate() {
        let d = dot(&m[j * rows..(j + 1) * rows], v);
        *yj = if add { *yj + d } else { d };
    }
}

/// In-place Cholesky `M = L L'` of a column-major `n x n` matrix (lower triangle); `false`
/// if a pivot is not positive and finite.
fn cholesky(m: &mut [Real], n: usize) -> bool {
    for j in 0..n {
        let mut d = m[j * n + j];
        for k in 0..j {
            d -= m[k * n + j] * m[k * n + j];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        m[j * n + j] = d;
        for i in j + 1..n {
            let mut v = m[j * n + i];
            for k in 0..j {
                v -= m[k * n + i] * m[k * n + j];
            }
            m[j * n + i] = v / d;
        }
    }
    true
}

/// Solves `L L' y = v` in place with the factor of [`cholesky`].
fn chol_solve(l: &[Real], n: usize, v: &mut [Real]) {
    for i in 0..n {
        let mut s = v[i];
        for k in 0..i {
            s -= l[k * n + i] * v[k];
        }
        v[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = v[i];
        for k in i + 1..n {
            s -= l[i * n + k] * v[k];
        }
        v[i] = s / l[i * n + i];
    }
}

/// Whether this CPU runs the AVX2 builds of the factorization and the Newton solve (the
/// same code compiled for wider vectors: every sum has the same operations in the same
/// order, so both give the same bits).
fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether a square matrix has only zeros off its diagonal.
fn is_diagonal(m: &DMatrix<Real>) -> bool {
    let n = m.nrows();
    (0..n).all(|j| (0..n).all(|i| i == j || m[(i, j)] == 0.0))
}

/// `C = M N` (column-major; `M`: `r x k`, `N`: `k x c`), by columns of `M` (axpy form, so
/// the inner loop runs over contiguous memory).
#[inline(always)]
fn gemm(m: &[Real], r: usize, nm: &[Real], k: usize, c: &mut [Real]) {
    for (cc, nc) in c.chunks_exact_mut(r).zip(nm.chunks_exact(k)) {
        cc.fill(0.0);
        for (mc, &v) in m.chunks_exact(r).zip(nc) {
            if v != 0.0 {
                for (o, a) in cc.iter_mut().zip(mc) {
                    *o += a * v;
                }
            }
        }
    }
}

/// Solves `L y = v` in place (lower factor of [`cholesky`]).
fn forward_sub(l: &[Real], n: usize, v: &mut [Real]) {
    for i in 0..n {
        let mut s = v[i];
        for k in 0..i {
            s -= l[k * n + i] * v[k];
        }
        v[i] = s / l[i * n + i];
    }
}

/// Solves `L' y = v` in place (lower factor of [`cholesky`]).
fn back_sub(l: &[Real], n: usize, v: &mut [Real]) {
    for i in (0..n).rev() {
        let mut s = v[i];
        for k in i + 1..n {
            s -= l[i * n + k] * v[k];
        }
        v[i] = s / l[i * n + i];
    }
}

/// `y = W v` for a weight `W` (column-major `n x n`), diagonal when `diag`.
fn weight_mul(w: &[Real], diag: bool, v: &[Real], y: &mut [Real]) {
    let n = v.len();
    if diag {
        for (i, (yi, vi)) in y.iter_mut().zip(v).enumerate() {
            *yi = w[i * n + i] * vi;
        }
    } else {
        matvec(w, n, v, y, false);
    }
}

fn err(key: &str, value: impl std::fmt::Debug, allowed: impl Into<String>) -> RiccatiError {
    RiccatiError {
        key: key.into(),
        value: format!("{value:?}"),
        allowed: allowed.into(),
    }
}

impl RiccatiIpm {
    /// Checks the data and allocates the workspace.
    ///
    /// # Errors
    /// [`RiccatiError`] naming `a`, `b`, `q`, `qn`, `r`, `horizon`, `u_lower`/`u_upper`,
    /// `bounds[i]` or a setting for wrong sizes, non-finite entries, an empty interval, a
    /// bound weight out of range, an `R` that is not positive definite.
    pub fn new(problem: &StageProblem, settings: RiccatiSettings) -> Result<Self, RiccatiError> {
        let (nx, nu, n) = (problem.a.nrows(), problem.b.ncols(), problem.horizon);
        let finite = |m: &DMatrix<Real>| m.iter().all(|v| v.is_finite());
        if problem.a.ncols() != nx || nx == 0 || !finite(&problem.a) {
            return Err(err("a", problem.a.shape(), "a finite square matrix"));
        }
        if problem.b.nrows() != nx || nu == 0 || !finite(&problem.b) {
            return Err(err(
                "b",
                problem.b.shape(),
                format!("a finite {nx} x nu matrix"),
            ));
        }
        for (key, m, k) in [
            ("q", &problem.q, nx),
            ("qn", &problem.qn, nx),
            ("r", &problem.r, nu),
        ] {
            if m.shape() != (k, k)
                || !finite(m)
                || (m - m.transpose()).amax() > 1e-12 * (1.0 + m.amax())
            {
                return Err(err(
                    key,
                    m.shape(),
                    format!("a finite symmetric {k} x {k} matrix"),
                ));
            }
        }
        let mut rtest = problem.r.as_slice().to_vec();
        if !cholesky(&mut rtest, nu) {
            return Err(err(
                "r",
                "not positive definite",
                "a positive definite matrix",
            ));
        }
        if !(1..=100_000).contains(&n) {
            return Err(err("horizon", n, "1 to 100000"));
        }
        if problem.u_lower.len() != nu || problem.u_upper.len() != nu {
            return Err(err(
                "u_lower",
                problem.u_lower.len(),
                format!("{nu} lower and upper bounds"),
            ));
        }
        let mut urows = vec![];
        for j in 0..nu {
            let (lo, hi) = (problem.u_lower[j], problem.u_upper[j]);
            if lo.is_nan() || hi.is_nan() || lo >= hi {
                return Err(err(&format!("u_lower[{j}]"), (lo, hi), "lower < upper"));
            }
            if hi.is_finite() {
                urows.push(URow {
                    j,
                    sign: 1.0,
                    rhs: hi,
                });
            }
            if lo.is_finite() {
                urows.push(URow {
                    j,
                    sign: -1.0,
                    rhs: -lo,
                });
            }
        }
        let mut xrows = vec![];
        for (b, sb) in problem.bounds.iter().enumerate() {
            let key = format!("bounds[{b}]");
            if sb.index >= nx {
                return Err(err(&key, sb.index, format!("a state index below {nx}")));
            }
            let ok = !sb.lower.is_nan()
                && !sb.upper.is_nan()
                && sb.lower < sb.upper
                && (sb.lower.is_finite() || sb.upper.is_finite());
            if !ok {
                return Err(err(
                    &key,
                    (sb.lower, sb.upper),
                    "lower < upper, one side finite",
                ));
            }
            if !(sb.l1.is_finite()
                && sb.l1 > 0.0
                && sb.quadratic.is_finite()
                && sb.quadratic >= 0.0)
            {
                return Err(err(
                    &key,
                    (sb.l1, sb.quadratic),
                    "l1 finite > 0, quadratic finite >= 0",
                ));
            }
            if sb.upper.is_finite() {
                xrows.push(XRow {
                    b,
                    i: sb.index,
                    sign: 1.0,
                    rhs: sb.upper,
                });
            }
            if sb.lower.is_finite() {
                xrows.push(XRow {
                    b,
                    i: sb.index,
                    sign: -1.0,
                    rhs: -sb.lower,
                });
            }
            xrows.push(XRow {
                b,
                i: sb.index,
                sign: 0.0,
                rhs: 0.0,
            });
        }
        if !(settings.max_iterations >= 1
            && settings.tolerance.is_finite()
            && settings.tolerance > 0.0)
        {
            return Err(err(
                "settings",
                settings,
                "max_iterations >= 1, tolerance finite > 0",
            ));
        }
        let nb = problem.bounds.len();
        let m = n * (urows.len() + xrows.len());
        let z = |len: usize| vec![0.0; len];
        Ok(RiccatiIpm {
            nx,
            nu,
            n,
            nb,
            settings,
            a: problem.a.as_slice().to_vec(),
            b: problem.b.as_slice().to_vec(),
            q2: (&problem.q * 2.0).as_slice().to_vec(),
            qn2: (&problem.qn * 2.0).as_slice().to_vec(),
            r2: (&problem.r * 2.0).as_slice().to_vec(),
            bounds: problem.bounds.clone(),
            urows,
            xrows,
            x0: z(nx),
            xr: z(nx),
            ur: z(nu),
            u: z(n * nu),
            x: z(n * nx),
            s: z(n * nb),
            nu_d: z(n * nx),
            t: z(m),
            z: z(m),
            rd_u: z(n * nu),
            rd_x: z(n * nx),
            rd_s: z(n * nb),
            re: z(n * nx),
            ri: z(m),
            du: z(n * nu),
            dx: z(n * nx),
            ds: z(n * nb),
            dnu: z(n * nx),
            dt: z(m),
            dz: z(m),
            dt_aff: z(m),
            dz_aff: z(m),
            rc: z(m),
            d_save: z(2 * n * (nu + nx) + n * nb + 2 * m),
            r_save: z(2 * n * (nu + nx) + n * nb + 2 * m),
            ab: problem
                .a
                .as_slice()
                .iter()
                .chain(problem.b.as_slice())
                .copied()
                .collect(),
            q_diag: is_diagonal(&problem.q),
            qn_diag: is_diagonal(&problem.qn),
            pk: z(n * nx * nx),
            d_x: z(n * nx),
            e_u: z(n * nu),
            hss: z(n * nb),
            hsx: z(n * nb),
            w_nn: z(n * nb),
            chol: z(n * nu * nu),
            gain: z(n * nu * nx),
            pc: z(n * nx),
            kff: z(n * nu),
            gx: z(n * nx),
            gu: z(n * nu),
            gs: z(n * nb),
            pab: z(nx * (nx + nu)),
            sm: z(nu * nx),
            vx: z(nx),
            vx2: z(nx),
            vu: z(nu),
            save: z(2 * n * nx + n * nu + n * nb + 2 * m),
            z_pol: z(m),
            active: vec![false; m],
            tried: vec![false; m],
            has_tried: false,
            has_solution: false,
            refine: true,
            avx2: has_avx2(),
        })
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.nx
    }

    /// Number of inputs.
    pub fn n_inputs(&self) -> usize {
        self.nu
    }

    /// Horizon `N`.
    pub fn horizon(&self) -> usize {
        self.n
    }

    /// Number of inequality rows `N (m_u + m_x)`.
    pub fn n_rows(&self) -> usize {
        self.t.len()
    }

    /// The settings.
    pub fn settings(&self) -> RiccatiSettings {
        self.settings
    }

    /// Whether the AVX2 builds of the factorization, the Newton solve and the residuals
    /// run (default: where the CPU has AVX2). They compute the same sums in the same order
    /// as the portable build, so the result is the same to the bit; `false` forces the
    /// portable build (for that comparison).
    pub fn set_avx2(&mut self, on: bool) {
        self.avx2 = on && has_avx2();
    }

    /// The inputs `u_0..u_{N-1}` of the last solve (`nu` each).
    pub fn inputs(&self) -> &[Real] {
        &self.u
    }

    /// The states `x_1..x_N` of the last solve (`nx` each).
    pub fn states(&self) -> &[Real] {
        &self.x
    }

    /// The bound slacks `s_kb` of the last solve (stage `k = 1..N`, then bound).
    pub fn slacks(&self) -> &[Real] {
        &self.s
    }

    /// The multipliers of the dynamics (`nu_k` of `x_{k+1} = A x_k + B u_k`).
    pub fn dynamics_multipliers(&self) -> &[Real] {
        &self.nu_d
    }

    /// The multipliers `z >= 0` of the inequality rows: stage by stage the input rows
    /// (input `j`: its upper row, then its lower row, each where finite), then stage by
    /// stage the state-bound rows (bound `b`: upper, lower where finite, then `-s <= 0`).
    pub fn row_multipliers(&self) -> &[Real] {
        &self.z
    }

    /// The objective (the module docs' cost, constant terms included) of the current
    /// iterate (allocates; for tests and reports).
    pub fn objective(&self) -> Real {
        let (nx, nu, n) = (self.nx, self.nu, self.n);
        let mut cost = 0.0;
        let (mut ru, mut qx) = (vec![0.0; nu], vec![0.0; nx]);
        for k in 0..n {
            let eu: Vec<Real> = (0..nu).map(|j| self.u[k * nu + j] - self.ur[j]).collect();
            matvec(&self.r2, nu, &eu, &mut ru, false);
            cost += 0.5 * dot(&eu, &ru);
            let ex: Vec<Real> = (0..nx).map(|i| self.x[k * nx + i] - self.xr[i]).collect();
            let w = if k + 1 == n { &self.qn2 } else { &self.q2 };
            matvec(w, nx, &ex, &mut qx, false);
            cost += 0.5 * dot(&ex, &qx);
            for (bi, sb) in self.bounds.iter().enumerate() {
                let s = self.s[k * self.nb + bi];
                cost += sb.l1 * s + sb.quadratic * s * s;
            }
        }
        cost
    }

    /// Largest violation of a state bound by the planned states (0 if none), over the
    /// bounds with `hard` equal to `hard`.
    pub fn bound_violation(&self, hard: bool) -> Real {
        let mut worst: Real = 0.0;
        for k in 0..self.n {
            for sb in self.bounds.iter().filter(|b| b.hard == hard) {
                let v = self.x[k * self.nx + sb.index];
                worst = worst.max(v - sb.upper).max(sb.lower - v);
            }
        }
        worst
    }

    /// Solves for state `x0`, references `x_ref` (`nx`) and `u_ref` (`nu`); with `warm`
    /// (and [`RiccatiSettings::warm_start`]) from the previous solution shifted by one stage.
    /// Allocates nothing.
    ///
    /// # Panics
    /// If a slice has the wrong length.
    pub fn solve(
        &mut self,
        x0: &[Real],
        x_ref: &[Real],
        u_ref: &[Real],
        warm: bool,
    ) -> RiccatiInfo {
        assert!(x0.len() == self.nx && x_ref.len() == self.nx && u_ref.len() == self.nu);
        self.x0.copy_from_slice(x0);
        self.xr.copy_from_slice(x_ref);
        self.ur.copy_from_slice(u_ref);
        if warm && self.settings.warm_start && self.has_solution {
            self.warm_point();
        } else {
            self.cold_point();
        }
        let m = self.t.len();
        let mut info = RiccatiInfo {
            status: QpStatus::MaxIterations,
            iterations: 0,
            mu: 0.0,
            residual: Real::INFINITY,
        };
        let tol = self.settings.tolerance;
        for it in 0..=self.settings.max_iterations {
            let res = self.residuals();
            let mu = if m == 0 {
                0.0
            } else {
                dot(&self.t, &self.z) / m as Real
            };
            info.mu = mu;
            info.residual = res;
            info.iterations = it;
            if !(res.is_finite() && mu.is_finite()) {
                info.status = QpStatus::NumericalError;
                break;
            }
            let done = res <= tol && mu <= tol;
            if done || (res <= POLISH_FROM && (mu <= POLISH_MU || it >= POLISH_STALL)) {
                if let Some(r) = self.polish() {
                    info.status = QpStatus::Solved;
                    info.mu = 0.0;
                    info.residual = r;
                    break;
                }
            }
            if done {
                info.status = QpStatus::Solved;
                break;
            }
            if it == self.settings.max_iterations {
                break;
            }
            if !self.factor() {
                info.status = QpStatus::NumericalError;
                break;
            }
            self.refine = mu <= REFINE_BELOW;
            // Predictor: r_c = t z.
            for i in 0..m {
                self.rc[i] = self.t[i] * self.z[i];
            }
            self.direction();
            let alpha = self.step_length(1.0);
            let alpha_aff = alpha;
            let mut mu_aff = 0.0;
            for i in 0..m {
                mu_aff += (self.t[i] + alpha * self.dt[i]) * (self.z[i] + alpha * self.dz[i]);
            }
            let sigma = if m == 0 {
                0.0
            } else {
                (mu_aff / m as Real / mu).clamp(0.0, 1.0).powi(3)
            };
            // Corrector: r_c = t z + dt_aff dz_aff - sigma mu.
            self.dt_aff.copy_from_slice(&self.dt);
            self.dz_aff.copy_from_slice(&self.dz);
            for i in 0..m {
                self.rc[i] = self.t[i] * self.z[i] + self.dt_aff[i] * self.dz_aff[i] - sigma * mu;
            }
            self.direction();
            let mut alpha = self.step_length(0.995);
            // Safeguard: a corrector that shortens the step far below the predictor's (its
            // second-order term is not small), or follows a predictor blocked below 0.1
            // (its `dt_aff dz_aff` is then no estimate of the step's), is replaced by the
            // centred direction `r_c = t z - sigma mu` without it (same factorization).
            if alpha < 0.1 * alpha_aff || alpha_aff < 0.1 {
                for i in 0..m {
                    self.rc[i] = self.t[i] * self.z[i] - sigma * mu;
                }
                self.direction();
                alpha = self.step_length(0.995);
            }
            // Safeguard: once the residuals are at the polish level, a step must decrease
            // `mu`. Mehrotra's step can raise it by its `alpha^2 dt'dz / m` (`dt'dz =
            // dy' H dy >= 0` on a feasible iterate), which makes a cycle of period two to
            // four beside a hard bound's large multipliers; then the centred direction
            // (`sigma >= 0.1`) with the step minimizing the quadratic `mu(alpha) = mu -
            // alpha (1 - sigma) mu + alpha^2 dt'dz / m` on the feasible interval.
            if res <= POLISH_FROM && m > 0 {
                let mu_new = (0..m)
                    .map(|i| (self.t[i] + alpha * self.dt[i]) * (self.z[i] + alpha * self.dz[i]))
                    .sum::<Real>()
                    / m as Real;
                if mu_new > (1.0 - 0.01 * alpha) * mu {
                    let sig = sigma.max(0.1);
                    for i in 0..m {
                        self.rc[i] = self.t[i] * self.z[i] - sig * mu;
                    }
                    self.direction();
                    let amax = self.step_length(0.995);
                    let b = dot(&self.dt, &self.dz) / m as Real;
                    alpha = if b > 0.0 {
                        amax.min((1.0 - sig) * mu / (2.0 * b))
                    } else {
                        amax
                    };
                }
            }
            axpy(alpha, &self.du, &mut self.u);
            axpy(alpha, &self.dx, &mut self.x);
            axpy(alpha, &self.ds, &mut self.s);
            axpy(alpha, &self.dnu, &mut self.nu_d);
            axpy(alpha, &self.dt, &mut self.t);
            axpy(alpha, &self.dz, &mut self.z);
        }
        self.has_tried = false;
        self.has_solution = info.status == QpStatus::Solved;
        if info.status == QpStatus::Solved && self.bound_violation(true) > 1e-9 {
            info.status = QpStatus::Infeasible;
        }
        info
    }

    /// The value `c'y` of inequality row `i`.
    fn row_lhs(&self, i: usize) -> Real {
        let (nx, nu, nb) = (self.nx, self.nu, self.nb);
        let (mu_rows, mx_rows) = (self.urows.len(), self.xrows.len());
        let um = self.n * mu_rows;
        if i < um {
            let (k, r) = (i / mu_rows, i % mu_rows);
            let row = self.urows[r];
            row.sign * self.u[k * nu + row.j]
        } else {
            let (k, r) = ((i - um) / mx_rows, (i - um) % mx_rows);
            let row = self.xrows[r];
            row.sign * self.x[k * nx + row.i] - self.s[k * nb + row.b]
        }
    }

    /// The right-hand side `d` of inequality row `i`.
    fn row_rhs(&self, i: usize) -> Real {
        let (mu_rows, mx_rows) = (self.urows.len(), self.xrows.len());
        let um = self.n * mu_rows;
        if i < um {
            self.urows[i % mu_rows].rhs
        } else {
            self.xrows[(i - um) % mx_rows].rhs
        }
    }

    /// Polishes the current iterate on its active set (rows with `z > t`): the rows of
    /// that set as equalities, the others dropped, solved by proximal iterations
    /// `[K_A, C_A'; C_A, -eps I] d = -r` on the unreduced residual `r` of the exact
    /// equality-constrained KKT system (the Riccati factorization of row weights `1/eps`
    /// on the active rows and 0 on the others, computed once). The result is kept, with
    /// `t = d - C y` and `z = 0` off the set, only if it is an optimum by its own
    /// conditions: relative KKT residual below [`POLISH_ACCEPT`], every dropped row
    /// satisfied and every active multiplier non-negative to that tolerance of their
    /// scale; otherwise the iterate is restored and `None` returned. An active set already
    /// tried and refused in this solve is not tried again. Returns the relative residual.
    fn polish(&mut self) -> Option<Real> {
        let m = self.t.len();
        for i in 0..m {
            self.active[i] = self.z[i] > self.t[i];
        }
        if self.has_tried && self.active == self.tried {
            return None;
        }
        self.tried.copy_from_slice(&self.active);
        self.has_tried = true;
        // Save the iterate.
        let mut o = 0;
        for v in [&self.u, &self.x, &self.s, &self.nu_d, &self.t, &self.z] {
            self.save[o..o + v.len()].copy_from_slice(v);
            o += v.len();
        }
        // The weight 1/eps dominates the cost's Hessian by 1e9.
        let hmax = self
            .q2
            .iter()
            .chain(&self.qn2)
            .chain(&self.r2)
            .fold(1.0 as Real, |a, v| a.max(v.abs()))
            .max(
                self.bounds
                    .iter()
                    .fold(0.0, |a, b| a.max(2.0 * b.quadratic)),
            );
        let eps = 1e-9 / hmax;
        for i in 0..m {
            self.z_pol[i] = if self.active[i] { self.z[i] } else { 0.0 };
        }
        let fixed = |ipm: &mut Self| {
            for i in 0..m {
                (ipm.z[i], ipm.t[i]) = if ipm.active[i] {
                    (1.0, eps)
                } else {
                    (0.0, 1.0)
                };
            }
        };
        fixed(self);
        let mut ok = self.factor();
        if ok {
            let mut last = Real::INFINITY;
            for _ in 0..POLISH_ITERATIONS {
                // The residual of the equality-constrained system at the current point:
                // stationarity with the polished multipliers, active rows `c'y - d`.
                self.z.copy_from_slice(&self.z_pol);
                for i in 0..m {
                    if self.active[i] {
                        self.t[i] = 0.0;
                    }
                }
                let res = self.residuals();
                if !res.is_finite() {
                    ok = false;
                    break;
                }
                fixed(self);
                self.rc.fill(0.0);
                self.direction_once();
                axpy(1.0, &self.du, &mut self.u);
                axpy(1.0, &self.dx, &mut self.x);
                axpy(1.0, &self.ds, &mut self.s);
                axpy(1.0, &self.dnu, &mut self.nu_d);
                for i in 0..m {
                    if self.active[i] {
                        self.z_pol[i] += self.dz[i];
                    }
                }
                let step = self
                    .du
                    .iter()
                    .chain(&self.dx)
                    .chain(&self.ds)
                    .fold(0.0 as Real, |a, v| a.max(v.abs()));
                if step
                    <= 1e-15
                        * (1.0
                            + self
                                .u
                                .iter()
                                .chain(&self.x)
                                .fold(0.0 as Real, |a, v| a.max(v.abs())))
                    || step >= last
                {
                    break;
                }
                last = step;
            }
        }
        let mut result = None;
        if ok {
            // The polished point with its own slacks, checked.
            self.z.copy_from_slice(&self.z_pol);
            let mut feasible = true;
            let zscale = self.z.iter().fold(1.0 as Real, |a, v| a.max(v.abs()));
            for i in 0..m {
                let (lhs, rhs) = (self.row_lhs(i), self.row_rhs(i));
                let slack = rhs - lhs;
                if self.active[i] {
                    self.t[i] = 0.0;
                    feasible &= self.z[i] >= -POLISH_ACCEPT * zscale;
                } else {
                    self.t[i] = slack;
                    feasible &= slack >= -POLISH_ACCEPT * (1.0 + rhs.abs().max(lhs.abs()));
                }
            }
            let res = self.residuals();
            if feasible && res <= POLISH_ACCEPT {
                for i in 0..m {
                    self.t[i] = self.t[i].max(0.0);
                    self.z[i] = self.z[i].max(0.0);
                }
                result = Some(res);
            }
        }
        if result.is_none() {
            let mut o = 0;
            for v in [
                &mut self.u,
                &mut self.x,
                &mut self.s,
                &mut self.nu_d,
                &mut self.t,
                &mut self.z,
            ] {
                let len = v.len();
                v.copy_from_slice(&self.save[o..o + len]);
                o += len;
            }
        }
        result
    }

    /// The cold start: inputs at `u_ref` pulled into the box, states on the line from
    /// `x_0` to `x_ref`, zero slacks; row slacks `t = max(d - c'y, 1)`, multipliers 1.
    fn cold_point(&mut self) {
        let (nx, nu, n) = (self.nx, self.nu, self.n);
        for k in 0..n {
            for j in 0..nu {
                let (mut lo, mut hi) = (Real::NEG_INFINITY, Real::INFINITY);
                for r in &self.urows {
                    if r.j == j {
                        if r.sign > 0.0 {
                            hi = r.rhs;
                        } else {
                            lo = -r.rhs;
                        }
                    }
                }
                let margin = if lo.is_finite() && hi.is_finite() {
                    0.1 * (hi - lo)
                } else {
                    1.0
                };
                let mut v = self.ur[j];
                if v > hi - margin {
                    v = hi - margin;
                }
                if v < lo + margin {
                    v = lo + margin;
                }
                self.u[k * nu + j] = v;
            }
            let f = (k + 1) as Real / n as Real;
            for i in 0..nx {
                self.x[k * nx + i] = self.x0[i] + f * (self.xr[i] - self.x0[i]);
            }
        }
        self.s.fill(0.0);
        self.nu_d.fill(0.0);
        self.z.fill(1.0);
        // The slack's own row `-s <= 0` starts with the multiplier that makes the slack's
        // stationarity `2 rho s + w - sum z = 0` hold at `s = 0` (the other rows at 1): with
        // a large weight (a hard bound's exact penalty) a start at 1 leaves a dual residual
        // of `w` whose affine step is far outside the cone, and Mehrotra's second-order term
        // `dt_aff dz_aff` then drives `mu` up instead of down.
        let (mu_rows, mx_rows) = (self.urows.len(), self.xrows.len());
        let um = n * mu_rows;
        for k in 0..n {
            for (r, row) in self.xrows.iter().enumerate() {
                if row.sign == 0.0 {
                    let others = self
                        .xrows
                        .iter()
                        .filter(|o| o.b == row.b && o.sign != 0.0)
                        .count() as Real;
                    self.z[um + k * mx_rows + r] = (self.bounds[row.b].l1 - others).max(1.0);
                }
            }
        }
        self.interior_slacks(1.0);
    }

    /// The previous solution shifted one stage (last stage repeated); row slacks and
    /// multipliers shifted and kept at least `1e-3` from zero.
    fn warm_point(&mut self) {
        let (nx, nu, nb, n) = (self.nx, self.nu, self.nb, self.n);
        let shift = |v: &mut Vec<Real>, w: usize| {
            v.copy_within(w.., 0);
            let len = v.len();
            if n > 1 {
                v.copy_within(len - 2 * w..len - w, len - w);
            }
        };
        shift(&mut self.u, nu);
        shift(&mut self.x, nx);
        shift(&mut self.s, nb);
        shift(&mut self.nu_d, nx);
        let (mu_rows, mx_rows) = (self.urows.len(), self.xrows.len());
        // t and z: stage blocks of m_u rows (inputs), then of m_x rows (states).
        let um = n * mu_rows;
        let (tu, tx) = self.t.split_at_mut(um);
        let (zu, zx) = self.z.split_at_mut(um);
        for (v, w) in [(tu, mu_rows), (zu, mu_rows), (tx, mx_rows), (zx, mx_rows)] {
            if w > 0 {
                v.copy_within(w.., 0);
                let len = v.len();
                if n > 1 {
                    v.copy_within(len - 2 * w..len - w, len - w);
                }
            }
        }
        for z in &mut self.z {
            *z = z.max(1e-3);
        }
        self.interior_slacks(1e-3);
    }

    /// `t = max(d - c'y, floor)` on every row.
    fn interior_slacks(&mut self, floor: Real) {
        let (nx, nu, nb, n) = (self.nx, self.nu, self.nb, self.n);
        let (mu_rows, mx_rows) = (self.urows.len(), self.xrows.len());
        for k in 0..n {
            for (r, row) in self.urows.iter().enumerate() {
                let v = row.sign * self.u[k * nu + row.j];
                self.t[k * mu_rows + r] = (row.rhs - v).max(floor);
            }
            for (r, row) in self.xrows.iter().enumerate() {
                let v = row.sign * self.x[k * nx + row.i] - self.s[k * nb + row.b];
                self.t[n * mu_rows + k * mx_rows + r] = (row.rhs - v).max(floor);
            }
        }
    }

    /// The residuals of the current iterate; returns the largest relative one.
    fn residuals(&mut self) -> Real {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: as in `factor`.
            return unsafe { self.residuals_avx2() };
        }
        self.residuals_body()
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn residuals_avx2(&mut self) -> Real {
        self.residuals_body()
    }

    #[inline(always)]
    fn residuals_body(&mut self) -> Real {
        let (nx, nu, nb, n) = (self.nx, self.nu, self.nb, self.n);
        let (mu_rows, mx_rows) = (self.urows.len(), self.xrows.len());
        let um = n * mu_rows;
        let mut worst: Real = 0.0;
        // Dynamics.
        let mut scale_e: Real = 1.0 + self.x0.iter().fold(0.0, |m: Real, v| m.max(v.abs()));
        for k in 0..n {
            let xk: &[Real] = if k == 0 {
                &self.x0
            } else {
                &self.x[(k - 1) * nx..k * nx]
            };
            matvec(&self.a, nx, xk, &mut self.vx, false);
            matvec(
                &self.b,
                nx,
                &self.u[k * nu..(k + 1) * nu],
                &mut self.vx,
                true,
            );
            for i in 0..nx {
                let e = self.x[k * nx + i] - self.vx[i];
                self.re[k * nx + i] = e;
                scale_e = scale_e.max(self.vx[i].abs());
            }
        }
        worst = worst.max(self.re.iter().fold(0.0, |m: Real, v| m.max(v.abs())) / scale_e);
        // Stationarity in u: 2R (u - ur) - B' nu_k + sum sign z (relative to the largest
        // of its terms, multiplier terms included, as the x rows').
        let mut scale_d: Real = 1.0;
        for k in 0..n {
            for j in 0..nu {
                self.vu[j] = self.u[k * nu + j] - self.ur[j];
            }
            let rd = &mut self.rd_u[k * nu..(k + 1) * nu];
            matvec(&self.r2, nu, &self.vu, rd, false);
            scale_d = scale_d.max(rd.iter().fold(0.0, |m: Real, v| m.max(v.abs())));
            for (j, v) in rd.iter_mut().enumerate() {
                let d = dot(
                    &self.b[j * nx..(j + 1) * nx],
                    &self.nu_d[k * nx..(k + 1) * nx],
                );
                scale_d = scale_d.max(d.abs());
                *v -= d;
            }
            for (r, row) in self.urows.iter().enumerate() {
                let z = self.z[k * mu_rows + r];
                scale_d = scale_d.max(z);
                rd[row.j] += row.sign * z;
            }
        }
        // Stationarity in x_k (k = 1..N): 2Q_k (x_k - xr) + nu_{k-1} - A' nu_k + sum sign z.
        for k in 1..=n {
            for i in 0..nx {
                self.vx[i] = self.x[(k - 1) * nx + i] - self.xr[i];
            }
            let (w, diag) = if k == n {
                (&self.qn2, self.qn_diag)
            } else {
                (&self.q2, self.q_diag)
            };
            let rd = &mut self.rd_x[(k - 1) * nx..k * nx];
            weight_mul(w, diag, &self.vx, rd);
            scale_d = scale_d.max(rd.iter().fold(0.0, |m: Real, v| m.max(v.abs())));
            axpy(1.0, &self.nu_d[(k - 1) * nx..k * nx], rd);
            for v in &self.nu_d[(k - 1) * nx..k * nx] {
                scale_d = scale_d.max(v.abs());
            }
            if k < n {
                for (i, v) in rd.iter_mut().enumerate() {
                    let d = dot(
                        &self.a[i * nx..(i + 1) * nx],
                        &self.nu_d[k * nx..(k + 1) * nx],
                    );
                    scale_d = scale_d.max(d.abs());
                    *v -= d;
                }
            }
            for (r, row) in self.xrows.iter().enumerate() {
                let z = self.z[um + (k - 1) * mx_rows + r];
                if row.sign != 0.0 {
                    scale_d = scale_d.max(z);
                }
                rd[row.i] += row.sign * z;
            }
        }
        let rd_max = self
            .rd_u
            .iter()
            .chain(&self.rd_x)
            .fold(0.0, |m: Real, v| m.max(v.abs()));
        worst = worst.max(rd_max / scale_d);
        // Stationarity in s: 2 rho s + w - sum z (relative to the largest weight).
        let mut scale_s: Real = 1.0;
        for k in 0..n {
            for (bi, sb) in self.bounds.iter().enumerate() {
                self.rd_s[k * nb + bi] = 2.0 * sb.quadratic * self.s[k * nb + bi] + sb.l1;
                scale_s = scale_s.max(sb.l1);
            }
            for (r, row) in self.xrows.iter().enumerate() {
                self.rd_s[k * nb + row.b] -= self.z[um + k * mx_rows + r];
            }
        }
        let rs_max = self.rd_s.iter().fold(0.0, |m: Real, v| m.max(v.abs()));
        worst = worst.max(rs_max / scale_s);
        // Rows: c'y + t - d.
        let mut scale_i: Real = 1.0;
        for k in 0..n {
            for (r, row) in self.urows.iter().enumerate() {
                let i = k * mu_rows + r;
                self.ri[i] = row.sign * self.u[k * nu + row.j] + self.t[i] - row.rhs;
                scale_i = scale_i.max(row.rhs.abs());
            }
            for (r, row) in self.xrows.iter().enumerate() {
                let i = um + k * mx_rows + r;
                let cy = row.sign * self.x[k * nx + row.i] - self.s[k * nb + row.b];
                self.ri[i] = cy + self.t[i] - row.rhs;
                scale_i = scale_i.max(row.rhs.abs());
            }
        }
        worst.max(self.ri.iter().fold(0.0, |m: Real, v| m.max(v.abs())) / scale_i)
    }

    /// The barrier weights, the slack elimination and the Riccati factorization of this
    /// iteration; `false` on a pivot that is not positive.
    fn factor(&mut self) -> bool {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only where the CPU has AVX2 (`has_avx2`).
            return unsafe { self.factor_avx2() };
        }
        self.factor_body()
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn factor_avx2(&mut self) -> bool {
        self.factor_body()
    }

    #[inline(always)]
    fn factor_body(&mut self) -> bool {
        let (nx, nu, nb, n) = (self.nx, self.nu, self.nb, self.n);
        let (mu_rows, mx_rows) = (self.urows.len(), self.xrows.len());
        let um = n * mu_rows;
        self.e_u.fill(0.0);
        self.d_x.fill(0.0);
        for k in 0..n {
            for (r, row) in self.urows.iter().enumerate() {
                let i = k * mu_rows + r;
                self.e_u[k * nu + row.j] += self.z[i] / self.t[i];
            }
            // Per bound the row weights w_hi, w_lo, w_nn (kept in hss, hsx, w_nn), then the
            // Schur complement of the slack on x_i in the cancellation-free form
            // (w_hi + w_lo) - (w_lo - w_hi)^2 / h = (4 w_hi w_lo + (w_hi + w_lo)(w_nn + 2 rho)) / h,
            // h = w_hi + w_lo + w_nn + 2 rho.
            for bi in 0..nb {
                self.hss[k * nb + bi] = 0.0;
                self.hsx[k * nb + bi] = 0.0;
                self.w_nn[k * nb + bi] = 0.0;
            }
            for (r, row) in self.xrows.iter().enumerate() {
                let i = um + k * mx_rows + r;
                let w = self.z[i] / self.t[i];
                let idx = k * nb + row.b;
                if row.sign > 0.0 {
                    self.hss[idx] += w;
                } else if row.sign < 0.0 {
                    self.hsx[idx] += w;
                } else {
                    self.w_nn[idx] += w;
                }
            }
            for bi in 0..nb {
                let idx = k * nb + bi;
                let (w_hi, w_lo, w_nn) = (self.hss[idx], self.hsx[idx], self.w_nn[idx]);
                let rho2 = 2.0 * self.bounds[bi].quadratic;
                let h = w_hi + w_lo + w_nn + rho2;
                if !(h > 0.0 && h.is_finite()) {
                    return false;
                }
                self.d_x[k * nx + self.bounds[bi].index] +=
                    (4.0 * w_hi * w_lo + (w_hi + w_lo) * (w_nn + rho2)) / h;
                self.hss[idx] = h;
                self.hsx[idx] = w_lo - w_hi;
            }
        }
        // Backward, P_{k+1} in pk[k]: M = [A B]' P [A B] from PAB = P [A B] (one product),
        // Rh = R~ + B'PB = L L', V = L^-1 B'PA, K = -L'^-1 V and
        // P_k = Q~_k + A'PA - V'V (its lower triangle, mirrored: exactly symmetric).
        {
            let pn = &mut self.pk[(n - 1) * nx * nx..n * nx * nx];
            pn.copy_from_slice(&self.qn2);
            for i in 0..nx {
                pn[i * nx + i] += self.d_x[(n - 1) * nx + i];
            }
        }
        let (a_cols, b_cols) = self.ab.split_at(nx * nx);
        for k in (0..n).rev() {
            let (head, tail) = self.pk.split_at_mut(k * nx * nx);
            gemm(&tail[..nx * nx], nx, &self.ab, nx, &mut self.pab);
            let (pa, pb) = self.pab.split_at(nx * nx);
            let l = &mut self.chol[k * nu * nu..(k + 1) * nu * nu];
            for j in 0..nu {
                let pbj = &pb[j * nx..(j + 1) * nx];
                for i in j..nu {
                    l[j * nu + i] = self.r2[j * nu + i] + dot(&b_cols[i * nx..(i + 1) * nx], pbj);
                }
                l[j * nu + j] += self.e_u[k * nu + j];
            }
            if !cholesky(l, nu) {
                return false;
            }
            let g = &mut self.gain[k * nu * nx..(k + 1) * nu * nx];
            for (j, (v, gc)) in self
                .sm
                .chunks_exact_mut(nu)
                .zip(g.chunks_exact_mut(nu))
                .enumerate()
            {
                let paj = &pa[j * nx..(j + 1) * nx];
                for (i, vi) in v.iter_mut().enumerate() {
                    *vi = dot(&b_cols[i * nx..(i + 1) * nx], paj);
                }
                forward_sub(l, nu, v);
                for (c, vi) in gc.iter_mut().zip(v.iter()) {
                    *c = -vi;
                }
                back_sub(l, nu, gc);
            }
            if k >= 1 {
                let pnew = &mut head[(k - 1) * nx * nx..];
                let dk = &self.d_x[(k - 1) * nx..k * nx];
                for j in 0..nx {
                    let paj = &pa[j * nx..(j + 1) * nx];
                    let vj = &self.sm[j * nu..(j + 1) * nu];
                    for i in j..nx {
                        let vi = &self.sm[i * nu..(i + 1) * nu];
                        let mut vv = 0.0;
                        for (x, y) in vi.iter().zip(vj) {
                            vv += x * y;
                        }
                        let e = self.q2[j * nx + i] + dot(&a_cols[i * nx..(i + 1) * nx], paj) - vv;
                        pnew[j * nx + i] = e;
                        pnew[i * nx + j] = e;
                    }
                    pnew[j * nx + j] += dk[j];
                }
            }
        }
        self.pk[..nx * nx].iter().all(|v| v.is_finite())
    }

    /// The Newton direction for the complementarity right-hand side in `rc`, with one step
    /// of iterative refinement: the residual `e = K d + r` of the full (unreduced) Newton
    /// system is computed stage-wise and the correction `K d' = -e` solved with the same
    /// factorization (the reduced system's rounding errors grow like `1 / mu`).
    fn direction(&mut self) {
        self.direction_once();
        if !self.refine {
            return;
        }
        let (nx, nu, nb, n) = (self.nx, self.nu, self.nb, self.n);
        let (mu_rows, mx_rows) = (self.urows.len(), self.xrows.len());
        let um = n * mu_rows;
        let m = self.t.len();
        // Save d and r.
        {
            let mut o = 0;
            for v in [&self.du, &self.dx, &self.ds, &self.dnu, &self.dt, &self.dz] {
                self.d_save[o..o + v.len()].copy_from_slice(v);
                o += v.len();
            }
            let mut o = 0;
            for v in [
                &self.rd_u, &self.rd_x, &self.rd_s, &self.re, &self.ri, &self.rc,
            ] {
                self.r_save[o..o + v.len()].copy_from_slice(v);
                o += v.len();
            }
        }
        // e = K d + r, into the r fields.
        for k in 0..n {
            // u_k: 2R du - B' dnu_k + C_u' dz.
            let e = &mut self.rd_u[k * nu..(k + 1) * nu];
            matvec(
                &self.r2,
                nu,
                &self.du[k * nu..(k + 1) * nu],
                &mut self.vu,
                false,
            );
            for j in 0..nu {
                e[j] += self.vu[j]
                    - dot(
                        &self.b[j * nx..(j + 1) * nx],
                        &self.dnu[k * nx..(k + 1) * nx],
                    );
            }
            for (r, row) in self.urows.iter().enumerate() {
                e[row.j] += row.sign * self.dz[k * mu_rows + r];
            }
            // x_{k+1}: 2Q dx + dnu_k - A' dnu_{k+1} + C_x' dz.
            let (w, diag) = if k + 1 == n {
                (&self.qn2, self.qn_diag)
            } else {
                (&self.q2, self.q_diag)
            };
            weight_mul(w, diag, &self.dx[k * nx..(k + 1) * nx], &mut self.vx);
            let e = &mut self.rd_x[k * nx..(k + 1) * nx];
            for i in 0..nx {
                let mut v = self.vx[i] + self.dnu[k * nx + i];
                if k + 1 < n {
                    v -= dot(
                        &self.a[i * nx..(i + 1) * nx],
                        &self.dnu[(k + 1) * nx..(k + 2) * nx],
                    );
                }
                e[i] += v;
            }
            for (bi, sb) in self.bounds.iter().enumerate() {
                self.rd_s[k * nb + bi] += 2.0 * sb.quadratic * self.ds[k * nb + bi];
            }
            for (r, row) in self.xrows.iter().enumerate() {
                let dz = self.dz[um + k * mx_rows + r];
                self.rd_x[k * nx + row.i] += row.sign * dz;
                self.rd_s[k * nb + row.b] -= dz;
            }
            // Dynamics: dx_{k+1} - A dx_k - B du_k.
            if k >= 1 {
                matvec(
                    &self.a,
                    nx,
                    &self.dx[(k - 1) * nx..k * nx],
                    &mut self.vx,
                    false,
                );
            } else {
                self.vx.fill(0.0);
            }
            matvec(
                &self.b,
                nx,
                &self.du[k * nu..(k + 1) * nu],
                &mut self.vx,
                true,
            );
            for i in 0..nx {
                self.re[k * nx + i] += self.dx[k * nx + i] - self.vx[i];
            }
            // Rows and complementarity.
            for (r, row) in self.urows.iter().enumerate() {
                let i = k * mu_rows + r;
                self.ri[i] += row.sign * self.du[k * nu + row.j] + self.dt[i];
            }
            for (r, row) in self.xrows.iter().enumerate() {
                let i = um + k * mx_rows + r;
                self.ri[i] +=
                    row.sign * self.dx[k * nx + row.i] - self.ds[k * nb + row.b] + self.dt[i];
            }
        }
        for i in 0..m {
            self.rc[i] += self.z[i] * self.dt[i] + self.t[i] * self.dz[i];
        }
        self.direction_once();
        // d += d_save; restore r.
        let mut o = 0;
        for v in [
            &mut self.du,
            &mut self.dx,
            &mut self.ds,
            &mut self.dnu,
            &mut self.dt,
            &mut self.dz,
        ] {
            let len = v.len();
            axpy(1.0, &self.d_save[o..o + len], v);
            o += len;
        }
        let mut o = 0;
        for v in [
            &mut self.rd_u,
            &mut self.rd_x,
            &mut self.rd_s,
            &mut self.re,
            &mut self.ri,
            &mut self.rc,
        ] {
            let len = v.len();
            v.copy_from_slice(&self.r_save[o..o + len]);
            o += len;
        }
    }

    /// One solve of the Newton system for the right-hand side in the residual fields.
    fn direction_once(&mut self) {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: as in `factor`.
            return unsafe { self.direction_once_avx2() };
        }
        self.direction_once_body()
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn direction_once_avx2(&mut self) {
        self.direction_once_body()
    }

    #[inline(always)]
    fn direction_once_body(&mut self) {
        let (nx, nu, nb, n) = (self.nx, self.nu, self.nb, self.n);
        let (mu_rows, mx_rows) = (self.urows.len(), self.xrows.len());
        let um = n * mu_rows;
        // pc_k = P_{k+1} c_k, c_k = -re_k.
        for k in 0..n {
            for i in 0..nx {
                self.vx[i] = -self.re[k * nx + i];
            }
            matvec(
                &self.pk[k * nx * nx..(k + 1) * nx * nx],
                nx,
                &self.vx,
                &mut self.pc[k * nx..(k + 1) * nx],
                false,
            );
        }
        // Reduced gradients g = r_d - C' rho, rho = (r_c - z r_i) / t.
        self.gu.copy_from_slice(&self.rd_u);
        self.gx.copy_from_slice(&self.rd_x);
        self.gs.copy_from_slice(&self.rd_s);
        for k in 0..n {
            for (r, row) in self.urows.iter().enumerate() {
                let i = k * mu_rows + r;
                let rho = (self.rc[i] - self.z[i] * self.ri[i]) / self.t[i];
                self.gu[k * nu + row.j] -= row.sign * rho;
            }
            for (r, row) in self.xrows.iter().enumerate() {
                let i = um + k * mx_rows + r;
                let rho = (self.rc[i] - self.z[i] * self.ri[i]) / self.t[i];
                self.gx[k * nx + row.i] -= row.sign * rho;
                self.gs[k * nb + row.b] += rho;
            }
            for bi in 0..nb {
                let idx = k * nb + bi;
                self.gx[k * nx + self.bounds[bi].index] -=
                    self.hsx[idx] * self.gs[idx] / self.hss[idx];
            }
        }
        // Backward: p_N = g~_N; v = pc_k + p_{k+1}; g_k = g~u_k + B'v; k_k = -Rh^-1 g_k;
        // p_k = g~x_k + A'v + K_k' g_k.
        self.vx2.copy_from_slice(&self.gx[(n - 1) * nx..n * nx]);
        for k in (0..n).rev() {
            for i in 0..nx {
                self.vx[i] = self.pc[k * nx + i] + self.vx2[i];
            }
            let kf = &mut self.kff[k * nu..(k + 1) * nu];
            matvec_t(&self.b, nx, &self.vx, kf, false);
            for (f, g) in kf.iter_mut().zip(&self.gu[k * nu..(k + 1) * nu]) {
                *f += g;
            }
            self.vu.copy_from_slice(kf);
            for f in kf.iter_mut() {
                *f = -*f;
            }
            chol_solve(&self.chol[k * nu * nu..(k + 1) * nu * nu], nu, kf);
            if k >= 1 {
                let gain = &self.gain[k * nu * nx..(k + 1) * nu * nx];
                matvec_t(&self.a, nx, &self.vx, &mut self.vx2, false);
                for i in 0..nx {
                    self.vx2[i] +=
                        self.gx[(k - 1) * nx + i] + dot(&gain[i * nu..(i + 1) * nu], &self.vu);
                }
            }
        }
        // Forward.
        for k in 0..n {
            let (uk, xn) = (k * nu, k * nx);
            let gain = &self.gain[k * nu * nx..(k + 1) * nu * nx];
            self.du[uk..uk + nu].copy_from_slice(&self.kff[uk..uk + nu]);
            if k >= 1 {
                let (done, rest) = self.dx.split_at_mut(xn);
                let xk = &done[xn - nx..];
                matvec(gain, nu, xk, &mut self.du[uk..uk + nu], true);
                matvec(&self.a, nx, xk, &mut rest[..nx], false);
            } else {
                self.dx[..nx].fill(0.0);
            }
            matvec(
                &self.b,
                nx,
                &self.du[uk..uk + nu],
                &mut self.dx[xn..xn + nx],
                true,
            );
            for i in 0..nx {
                self.dx[xn + i] -= self.re[xn + i];
            }
        }
        // Slacks: ds = -(g_s + hsx dx_i) / hss.
        for k in 0..n {
            for bi in 0..nb {
                let idx = k * nb + bi;
                let dxi = self.dx[k * nx + self.bounds[bi].index];
                self.ds[idx] = -(self.gs[idx] + self.hsx[idx] * dxi) / self.hss[idx];
            }
        }
        // Dynamics multipliers: dnu_{k-1} = A' dnu_k - (Q~_k dx_k + g~_k), dnu_N = 0.
        for k in (1..=n).rev() {
            let (w, diag) = if k == n {
                (&self.qn2, self.qn_diag)
            } else {
                (&self.q2, self.q_diag)
            };
            let xk = &self.dx[(k - 1) * nx..k * nx];
            weight_mul(w, diag, xk, &mut self.vx);
            for i in 0..nx {
                self.vx[i] += self.d_x[(k - 1) * nx + i] * xk[i] + self.gx[(k - 1) * nx + i];
            }
            if k < n {
                let (head, tail) = self.dnu.split_at_mut(k * nx);
                matvec_t(&self.a, nx, &tail[..nx], &mut head[(k - 1) * nx..], false);
                for i in 0..nx {
                    head[(k - 1) * nx + i] -= self.vx[i];
                }
            } else {
                for i in 0..nx {
                    self.dnu[(k - 1) * nx + i] = -self.vx[i];
                }
            }
        }
        // Rows: dt = -r_i - C dy, dz = (z (r_i + C dy) - r_c) / t.
        for k in 0..n {
            for (r, row) in self.urows.iter().enumerate() {
                let i = k * mu_rows + r;
                let cdy = row.sign * self.du[k * nu + row.j];
                self.dt[i] = -self.ri[i] - cdy;
                self.dz[i] = (self.z[i] * (self.ri[i] + cdy) - self.rc[i]) / self.t[i];
            }
            for (r, row) in self.xrows.iter().enumerate() {
                let i = um + k * mx_rows + r;
                let cdy = row.sign * self.dx[k * nx + row.i] - self.ds[k * nb + row.b];
                self.dt[i] = -self.ri[i] - cdy;
                self.dz[i] = (self.z[i] * (self.ri[i] + cdy) - self.rc[i]) / self.t[i];
            }
        }
    }

    /// The largest step `alpha <= 1` keeping `t, z` positive, times `tau`.
    fn step_length(&self, tau: Real) -> Real {
        let mut alpha: Real = 1.0;
        for (v, d) in self
            .t
            .iter()
            .zip(&self.dt)
            .chain(self.z.iter().zip(&self.dz))
        {
            if *d < 0.0 {
                alpha = alpha.min(-tau * v / d);
            }
        }
        alpha
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;

    /// The Newton step of the current iterate solved on the full KKT matrix (dense LU):
    /// `[du, dx, ds, dnu, dt, dz]`.
    fn dense_direction(ipm: &RiccatiIpm) -> DVector<Real> {
        let (nx, nu, nb, n) = (ipm.nx, ipm.nu, ipm.nb, ipm.n);
        let (mu_rows, mx_rows) = (ipm.urows.len(), ipm.xrows.len());
        let um = n * mu_rows;
        let m = ipm.t.len();
        let (xo, so) = (n * nu, n * (nu + nx));
        let ny = so + n * nb;
        let (eo, to) = (ny, ny + n * nx);
        let zo = to + m;
        let dim = zo + m;
        let mut k = DMatrix::<Real>::zeros(dim, dim);
        let mut rhs = DVector::<Real>::zeros(dim);
        let at = |v: &[Real], r: usize, i: usize, j: usize| v[j * r + i];
        for s in 0..n {
            for i in 0..nu {
                for j in 0..nu {
                    k[(s * nu + i, s * nu + j)] = at(&ipm.r2, nu, i, j);
                }
            }
            let w = if s + 1 == n { &ipm.qn2 } else { &ipm.q2 };
            for i in 0..nx {
                for j in 0..nx {
                    k[(xo + s * nx + i, xo + s * nx + j)] = at(w, nx, i, j);
                }
            }
            for (bi, sb) in ipm.bounds.iter().enumerate() {
                k[(so + s * nb + bi, so + s * nb + bi)] = 2.0 * sb.quadratic;
            }
            // Dynamics s: x_{s+1} - A x_s - B u_s.
            for i in 0..nx {
                let row = eo + s * nx + i;
                k[(row, xo + s * nx + i)] = 1.0;
                for j in 0..nu {
                    k[(row, s * nu + j)] = -at(&ipm.b, nx, i, j);
                }
                if s >= 1 {
                    for j in 0..nx {
                        k[(row, xo + (s - 1) * nx + j)] = -at(&ipm.a, nx, i, j);
                    }
                }
            }
        }
        // Rows.
        let mut crow = vec![];
        for s in 0..n {
            for (r, row) in ipm.urows.iter().enumerate() {
                crow.push((s * mu_rows + r, vec![(s * nu + row.j, row.sign)]));
            }
            for (r, row) in ipm.xrows.iter().enumerate() {
                crow.push((
                    um + s * mx_rows + r,
                    vec![(xo + s * nx + row.i, row.sign), (so + s * nb + row.b, -1.0)],
                ));
            }
        }
        for (i, entries) in crow {
            for (col, v) in entries {
                k[(to + i, col)] += v;
                k[(col, zo + i)] += v;
            }
            k[(to + i, to + i)] = 1.0;
            k[(zo + i, to + i)] = ipm.z[i];
            k[(zo + i, zo + i)] = ipm.t[i];
        }
        // E' on the y rows.
        for r in 0..n * nx {
            for c in 0..ny {
                let v = k[(eo + r, c)];
                k[(c, eo + r)] = v;
            }
        }
        rhs.rows_mut(0, xo).copy_from_slice(&ipm.rd_u);
        rhs.rows_mut(xo, n * nx).copy_from_slice(&ipm.rd_x);
        rhs.rows_mut(so, n * nb).copy_from_slice(&ipm.rd_s);
        rhs.rows_mut(eo, n * nx).copy_from_slice(&ipm.re);
        rhs.rows_mut(to, m).copy_from_slice(&ipm.ri);
        rhs.rows_mut(zo, m).copy_from_slice(&ipm.rc);
        -k.lu().solve(&rhs).unwrap()
    }

    /// The Riccati direction equals the dense KKT solve, iteration after iteration, on the
    /// random case that diverged (trial 4 of `random_systems_agree_with_dense`).
    #[test]
    fn riccati_direction_equals_the_dense_kkt_solve() {
        let (problem, x0, xr) = case();
        let mut ipm = RiccatiIpm::new(&problem, RiccatiSettings::default()).unwrap();
        ipm.x0.copy_from_slice(&x0);
        ipm.xr.copy_from_slice(&xr);
        ipm.ur.fill(0.0);
        ipm.cold_point();
        let m = ipm.t.len();
        for it in 0..40 {
            let res = ipm.residuals();
            let mu = dot(&ipm.t, &ipm.z) / m as Real;
            if res <= 1e-11 && mu <= 1e-11 {
                return;
            }
            assert!(ipm.factor());
            for i in 0..m {
                ipm.rc[i] = ipm.t[i] * ipm.z[i] - 0.1 * mu;
            }
            ipm.direction();
            check(&ipm, it);
            let alpha = ipm.step_length(0.995);
            step(&mut ipm, alpha);
        }
        panic!("no convergence in 40 iterations");
    }

    fn step(ipm: &mut RiccatiIpm, alpha: Real) {
        axpy(alpha, &ipm.du.clone(), &mut ipm.u);
        axpy(alpha, &ipm.dx.clone(), &mut ipm.x);
        axpy(alpha, &ipm.ds.clone(), &mut ipm.s);
        axpy(alpha, &ipm.dnu.clone(), &mut ipm.nu_d);
        axpy(alpha, &ipm.dt.clone(), &mut ipm.t);
        axpy(alpha, &ipm.dz.clone(), &mut ipm.z);
    }

    fn check(ipm: &RiccatiIpm, it: usize) {
        let d = dense_direction(ipm);
        let mut o = 0;
        for (name, v) in [
            ("du", &ipm.du),
            ("dx", &ipm.dx),
            ("ds", &ipm.ds),
            ("dnu", &ipm.dnu),
            ("dt", &ipm.dt),
            ("dz", &ipm.dz),
        ] {
            let dv = d.rows(o, v.len());
            let err = v
                .iter()
                .zip(dv.iter())
                .fold(0.0 as Real, |e, (x, y)| e.max((x - y).abs()));
            let scale = 1.0 + dv.amax();
            assert!(
                err <= 1e-8 * scale,
                "iteration {it}: {name} differs by {err:e}\nriccati {v:?}\ndense {:?}",
                dv.as_slice()
            );
            o += v.len();
        }
    }

    fn case() -> (StageProblem, [Real; 2], [Real; 2]) {
        let a = DMatrix::from_column_slice(
            2,
            2,
            &[
                -0.5268057694022508,
                -0.10890986996309578,
                0.20717379603009933,
                -0.5350793323137226,
            ],
        );
        let b = DMatrix::from_column_slice(2, 1, &[-0.5387476543053145, -0.9929632786495435]);
        let q = DMatrix::from_diagonal(&DVector::from_column_slice(&[
            1.6815862902558456,
            0.8216212564186471,
        ]));
        let umax = 1.0405464175130579;
        let problem = StageProblem {
            a,
            b,
            q: q.clone(),
            qn: q,
            r: DMatrix::from_element(1, 1, 0.28539085069128395),
            horizon: 5,
            u_lower: vec![-umax],
            u_upper: vec![umax],
            bounds: vec![StageBound {
                index: 0,
                lower: -1.5108761394609955,
                upper: 1.3854303391508578,
                l1: crate::control::HARD_PENALTY,
                quadratic: 0.0,
                hard: true,
            }],
        };
        let x0 = [1.8427964182222487, 0.5419606327774025];
        let xr = [0.2237657988638082, 0.2312273912807422];
        (problem, x0, xr)
    }
}
