//! colift's QP solver: a dual active-set method for the condensed MPC problem.
//!
//! The MPC problem `min 1/2 z'Hz + f'z  s.t.  G z <= h` (with `H` positive definite and
//! `L1`-softened rows costing `w_i max(0, G_i z - h_i)`) is solved through its dual
//!
//! ```text
//! min_lambda  1/2 lambda' D lambda + d' lambda     s.t.  0 <= lambda_i <= w_i
//! D = G H^-1 G',   d = h + G H^-1 f,   z = -H^-1 (f + G' lambda)
//! ```
//!
//! where `w_i = +inf` for a hard row: an L1 soft bound is a box on its multiplier.
//! The gradient of the dual objective, `D lambda + d = h - G z`, is the primal slack, so
//! the dual optimality conditions are the primal KKT conditions: every row with
//! `lambda_i = 0` satisfied, every row with `lambda_i = w_i` violated or active, every
//! free row active. `D` is fixed for a given model, horizon and weights, so it is formed
//! once; a solve only sees `d`.
//!
//! The method is a primal active-set method on that box-constrained dual (a dual
//! active-set method for the MPC problem, in the family of Goldfarb-Idnani and DAQP):
//! the free multipliers `W` are kept with `D_WW` positive definite (linearly independent
//! active rows) by a Cholesky factor updated as rows enter; a row whose gradient is
//! linearly dependent on `W` moves along the null direction, on which the dual objective
//! falls linearly, until a free multiplier reaches a bound. Each iteration lowers the dual
//! objective, so under non-degeneracy the method terminates; the iteration count is
//! bounded all the same. All memory is allocated in [`DualBoxQp::new`].
//!
//! The iteration budget scales with the problem ([`QpSettings::budget`]); a solve that
//! reaches it returns `MaxIterations` with the best multipliers of the late iterates.
//!
//! [`QpProblem`] is the primal front door: `H`, `f`, rows `lower <= G z <= upper` (one-sided
//! where a side is infinite), each row hard or soft (L1 and quadratic weights), dualized by
//! [`Dualization`], solved in place, and reported as a [`QpSolution`] with KKT residuals
//! recomputed from the primal solution. A problem saves to JSON and replays ([`QpFile`],
//! [`replay`]).
//!
//! ```
//! use colift::qp::{QpProblem, QpSettings, QpStatus, RowSoftness};
//! use nalgebra::{DMatrix, DVector};
//! // min 1/2 |z|^2 - z_0 - z_1  s.t.  z_0 + z_1 <= 1 (hard): z = (1/2, 1/2).
//! let mut qp = QpProblem::new(
//!     DMatrix::identity(2, 2),
//!     DVector::from_vec(vec![-1.0, -1.0]),
//!     DMatrix::from_row_slice(1, 2, &[1.0, 1.0]),
//!     vec![f64::NEG_INFINITY],
//!     vec![1.0],
//!     vec![RowSoftness::Hard],
//!     QpSettings::default(),
//! )?;
//! let s = qp.solve();
//! assert_eq!(s.status(), QpStatus::Solved);
//! assert!((s.z()[0] - 0.5).abs() < 1e-12 && (s.lambda()[0] - 0.5).abs() < 1e-12);
//! assert!(s.kkt().max() < 1e-12);
//! # Ok::<(), colift::qp::QpError>(())
//! ```

use crate::Real;
pub use hessian::DualColumns;
use hessian::{paired_block, Hessian, Implicit};
use serde::Serialize;
use std::sync::Arc;

mod hessian;
mod kernel;
mod problem;
mod replay;
pub mod riccati;

pub use kernel::{Kernel, Scan};
pub use problem::{Dualization, QpError, QpKkt, QpProblem, QpSolution, RowSoftness};
pub use replay::{replay, replay_str, QpFile, Replay};

/// Outcome of a solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum QpStatus {
    /// Optimal to the tolerance.
    Solved,
    /// Stopped at the iteration budget: the multipliers are feasible but not optimal; they
    /// are the best of the iterates in the second half of the budget (smallest duality gap
    /// `P_W(z) - q(lambda)` of the problem with hard rows as L1 penalties of weight `W`, the
    /// largest finite weight), never worse than the last one. (Tracking
    /// every iterate would cost an `O(m)` pass per iteration on the solves that converge.)
    MaxIterations,
    /// A hard row cannot be satisfied together with the others.
    Infeasible,
    /// A pivot or value was not finite.
    NumericalError,
}

/// Where a multiplier is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Bound {
    /// `lambda_i = 0`: the row is inactive.
    Lower = 0,
    /// `lambda_i = w_i`: a soft row, violated (or active) at its full weight.
    Upper = 1,
    /// `0 < lambda_i < w_i`: the row is active.
    Free = 2,
}

/// Which fixed row enters the free set when the iterate is optimal on it
/// ([`DualBoxQp::set_entering`]). Both rules take only rows whose slack violates the
/// optimality test by more than the tolerance, so both end at the same optimum (to the
/// tolerance); they differ in the path, and so in the iterations and the last bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Entering {
    /// The row of the largest violation `|s_i|` (the default, and the golden runs' path).
    #[default]
    MostViolated,
    /// The row of the largest `|s_i| / sqrt(D_ii)`: the violation as a distance to the row's
    /// hyperplane in the metric of `H^-1` (`D_ii = g_i' H^-1 g_i`), as normalized dual
    /// active-set solvers choose. On the fig5 QPs solved cold (N = 12): the first step 28
    /// -> 22 iterations, the t = 20 s event 11 -> 9.
    Normalized,
}

/// How a solve that starts with every multiplier zero (a cold start, or a warm start with no
/// row active) chooses its first free set ([`QpSettings::cold_start`]). Both end at the same
/// optimum (the same optimality test and tolerance); they differ in the path, and so in the
/// iterations and the last bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ColdStart {
    /// One row enters per iteration, the most violated first (the method's textbook path, and
    /// the golden runs').
    Empty,
    /// Two rows enter at once: whenever the iterate is optimal on its free set, the two
    /// rows that fail the optimality test most (by the entering rule's score, each through
    /// the factor's pivot test, so `D_WW` stays positive definite) enter together; after
    /// the Newton step on that larger face, an entered row whose multiplier would leave its
    /// box at once (a step of length 0) leaves again, all such rows together, and the
    /// ordinary ratio step follows. The dual objective never rises; a round that does not
    /// move the iterate falls back to one row entering. Applies to solves that start from
    /// zero multipliers; a warm start with active rows takes the ordinary path. On the 250
    /// fig5 QPs solved cold (N = 12): the first step 28 -> 18 iterations.
    #[default]
    Bulk,
}

/// Solver settings.
///
/// A solve may take `budget = min(max_iterations, base_iterations + iterations_per_rank * r)`
/// active-set changes, `r = min(m, n_primal)` the largest possible size of the free set: a
/// problem whose optimum has many active rows needs at least one change per active row
/// from a cold start (measured on the oscillating-masses benchmark: up to about
/// `2.8 r` changes, so the default `8 r` leaves a margin).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QpSettings {
    /// Hard cap on active-set changes per solve (>= 1).
    pub max_iterations: u32,
    /// Optimality tolerance on the primal slack of a row, in the row's units (finite, > 0).
    pub tolerance: Real,
    /// Changes allowed whatever the size of the problem.
    #[serde(default = "default_base_iterations")]
    pub base_iterations: u32,
    /// Further changes allowed per unit of the largest free-set size `min(m, n_primal)`.
    #[serde(default = "default_iterations_per_rank")]
    pub iterations_per_rank: u32,
    /// How a solve from zero multipliers chooses its first rows ([`ColdStart`]).
    #[serde(default)]
    pub cold_start: ColdStart,
}

fn default_base_iterations() -> u32 {
    200
}

fn default_iterations_per_rank() -> u32 {
    8
}

impl Default for QpSettings {
    fn default() -> Self {
        QpSettings {
            max_iterations: 100_000,
            tolerance: 1e-10,
            base_iterations: default_base_iterations(),
            iterations_per_rank: default_iterations_per_rank(),
            cold_start: ColdStart::default(),
        }
    }
}

impl QpSettings {
    /// Checks every field; the error names the field, its value and what is allowed.
    pub fn validate(&self) -> Result<(), QpError> {
        if self.max_iterations == 0 {
            return Err(QpError::field("max_iterations", 0, ">= 1"));
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(QpError::field(
                "tolerance",
                self.tolerance,
                "finite and > 0",
            ));
        }
        Ok(())
    }

    /// The iteration budget for `m` rows and `n_primal` primal variables (see the type).
    pub fn budget(&self, m: usize, n_primal: usize) -> u32 {
        let rank = u32::try_from(m.min(n_primal)).unwrap_or(u32::MAX);
        self.max_iterations.min(
            self.base_iterations
                .saturating_add(self.iterations_per_rank.saturating_mul(rank)),
        )
    }
}

/// What a solve reports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct QpInfo {
    /// Status.
    pub status: QpStatus,
    /// Active-set changes taken.
    pub iterations: u32,
}

/// The box-constrained dual QP with its workspace.
#[derive(Debug, Clone)]
pub struct DualBoxQp {
    m: usize,
    max_free: usize,
    /// `D` ([`Hessian`]).
    hess: Hessian,
    /// Upper bounds `w` (`INFINITY` for hard rows).
    upper: Vec<Real>,
    settings: QpSettings,
    lambda: Vec<Real>,
    status: Vec<Bound>,
    previous: Vec<Bound>,
    free: Vec<usize>,
    order: Vec<usize>,
    /// Lower Cholesky factor of `D_WW`, row-major with stride `stride` (`max_free`: at most
    /// that many rows are ever free).
    chol: Vec<Real>,
    stride: usize,
    rhs: Vec<Real>,
    y: Vec<Real>,
    slack: Vec<Real>,
    col: Vec<Real>,
    budget: u32,
    /// Weight of a hard row's violation in the merit of an iterate.
    hard_weight: Real,
    best_lambda: Vec<Real>,
    best_status: Vec<Bound>,
    /// The dense kernel (chosen at construction).
    kernel: Kernel,
    /// Every multiplier is zero (every row at `Lower`): the slack is `d` itself.
    idle: bool,
    /// The linear term `d` of the solve (written by [`DualBoxQp::linear_term_mut`]).
    d: Vec<Real>,
    /// `d` is in `slack`'s buffer, `self.d` stale: an idle solve swapped the two instead of
    /// copying (`slack = d` there).
    d_in_slack: bool,
    /// The least slack when the last solve ended `Solved` with every multiplier zero.
    idle_least: Option<Real>,
    /// `1 / sqrt(D_ii)` per row under [`Entering::Normalized`].
    scale: Option<Vec<Real>>,
}

/// `a . b` with four independent partial sums (a float sum in one chain cannot be
/// vectorized: its order is fixed).
#[inline]
pub(crate) fn dot(a: &[Real], b: &[Real]) -> Real {
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: Real = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    let mut acc = [0.0; 4];
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    (acc[0] + acc[2]) + (acc[1] + acc[3]) + tail
}

/// `s - sum_c l_c y_c`, subtracting in the order of `c` (a row of a triangular solve).
#[inline]
fn forward(l: &[Real], y: &[Real], mut s: Real) -> Real {
    for (l, y) in l.iter().zip(y) {
        s -= l * y;
    }
    s
}

/// `L y = b` in place on `y` (`b` in, the solution out; `L` lower triangular, row-major with
/// stride `m`), two rows at a time: rows `a` and `a + 1` subtract the terms `c < a` side by
/// side, then row `a` divides and row `a + 1` subtracts its last term. Each row's
/// subtractions in the order of `c`, as [`forward`] row by row, so the same bits; the two
/// independent chains halve the loop overhead and the chain latency.
#[inline]
fn forward_solve(chol: &[Real], m: usize, y: &mut [Real]) {
    let k = y.len();
    let mut a = 0;
    while a + 2 <= k {
        let (r0, r1) = (
            &chol[a * m..=a * m + a],
            &chol[(a + 1) * m..=(a + 1) * m + a + 1],
        );
        let (done, rest) = y.split_at_mut(a);
        let (mut s0, mut s1) = (rest[0], rest[1]);
        for ((l0, l1), yc) in r0[..a].iter().zip(&r1[..a]).zip(&*done) {
            s0 -= l0 * yc;
            s1 -= l1 * yc;
        }
        let y0 = s0 / r0[a];
        rest[0] = y0;
        s1 -= r1[a] * y0;
        rest[1] = s1 / r1[a + 1];
        a += 2;
    }
    if a < k {
        let r = &chol[a * m..=a * m + a];
        let (done, rest) = y.split_at_mut(a);
        rest[0] = forward(&r[..a], done, rest[0]) / r[a];
    }
}

/// `y += sum_k D[:, cols[k]] x[k]` in the order of `cols` ([`Hessian::add_columns`]).
#[inline]
fn add_columns(kernel: Kernel, hess: &Hessian, cols: &[usize], x: &[Real], y: &mut [Real]) {
    hess.add_columns(kernel, cols, x, y);
}

/// Rows entering together under [`ColdStart::Bulk`] (measured on the 250 fig5 QPs solved
/// cold, N = 12, first step / sum of iterations, measured before the first row had to be independent: 1 row 28 / 359, 2 rows 18 / 351, 3 rows
/// 18 / 357, every violated row 24; under [`Entering::Normalized`] 22 / 380, 16 / 375,
/// 19 / 386, 24).
const BULK_ROWS: usize = 2;

/// Relative pivot below which a row counts as linearly dependent on the free set.
const DEPENDENCY: Real = 1e-11;

impl DualBoxQp {
    /// Sets up the solver for the dual Hessian `D = G H^-1 G'` (row-major `m x m`, symmetric
    /// positive semidefinite with positive diagonal, of rank at most `n_primal`, the number
    /// of primal variables) and the multiplier bounds `upper` (> 0).
    ///
    /// When the rows of `D` come in exact sign pairs (rows and columns `2i + 1` the
    /// negations of `2i`, as the two sides of every bound give), only the distinct block is
    /// kept ([`DualBoxQp::paired`]); the solves are the same bit for bit.
    ///
    /// # Panics
    /// If the sizes disagree (a programming error of the caller).
    pub fn new(dmat: Vec<Real>, upper: Vec<Real>, n_primal: usize, settings: QpSettings) -> Self {
        let m = upper.len();
        assert_eq!(dmat.len(), m * m, "D must be m x m");
        let hess = match paired_block(&dmat, m) {
            Some(b) => Hessian::Paired(b),
            None => Hessian::Dense(dmat),
        };
        Self::with_hessian(hess, upper, n_primal, settings)
    }

    /// Sets up the solver for a dual Hessian whose rows and columns come in sign pairs,
    /// `D_{2i+a, 2j+b} = (-1)^(a+b) B_ij` for `a, b` in `{0, 1}`, given only the distinct
    /// block `B` (row-major `m/2 x m/2`, `m = upper.len()`): the problem of a `G` whose rows
    /// `2i` and `2i + 1` are `g_i` and `-g_i` (`B = G_d H^-1 G_d'` over the distinct rows
    /// `G_d`). Stores a quarter of the dense `D`; [`DualBoxQp::new`] with the dense `D` gives
    /// the same solver.
    ///
    /// # Panics
    /// If `m` is odd or `block` is not `m/2 x m/2`.
    pub fn paired(
        block: Vec<Real>,
        upper: Vec<Real>,
        n_primal: usize,
        settings: QpSettings,
    ) -> Self {
        let m = upper.len();
        assert!(m % 2 == 0, "paired rows: m must be even");
        assert_eq!(block.len(), (m / 2) * (m / 2), "B must be m/2 x m/2");
        Self::with_hessian(Hessian::Paired(block), upper, n_primal, settings)
    }

    /// Sets up the solver for a dual Hessian in sign pairs as [`DualBoxQp::paired`], whose
    /// distinct block `B` is not stored: `source` forms a column `B e_j` when the solver
    /// needs it and at most `slots` columns are kept (the least recently used replaced), so
    /// the storage is `(slots + 3) r` doubles plus `O(r)` (`r = m/2`) instead of `r^2`.
    /// `diag` is `B_jj`. The solves are those of the paired solver with `B`'s columns as the
    /// source forms them.
    ///
    /// # Panics
    /// If `m` is odd or `source` and `diag` are not `m/2` long.
    pub fn implicit(
        source: Arc<dyn DualColumns>,
        diag: Vec<Real>,
        slots: usize,
        upper: Vec<Real>,
        n_primal: usize,
        settings: QpSettings,
    ) -> Self {
        let m = upper.len();
        assert!(m % 2 == 0, "paired rows: m must be even");
        assert_eq!(source.size(), m / 2, "the source must have m/2 columns");
        let hess = Hessian::Implicit(Implicit::new(source, diag, slots));
        Self::with_hessian(hess, upper, n_primal, settings)
    }

    /// Whether `D` is formed on demand ([`DualBoxQp::implicit`]).
    pub fn is_implicit(&self) -> bool {
        self.hess.is_implicit()
    }

    /// Columns of `D` formed on demand since construction (0 unless
    /// [`DualBoxQp::is_implicit`]).
    pub fn columns_formed(&self) -> u64 {
        self.hess.columns_formed()
    }

    /// `out = D e_j` as the solver reads it (any storage; for tests and oracles).
    ///
    /// # Panics
    /// If `out` is not `m` long or `j >= m`.
    pub fn dual_column(&self, j: usize, out: &mut [Real]) {
        assert!(
            out.len() == self.m && j < self.m,
            "D e_j: j < m, out m long"
        );
        out.fill(0.0);
        self.hess.add_column(self.kernel, j, 1.0, out);
    }

    /// `D_ii` as the solver reads it (for tests and oracles).
    ///
    /// # Panics
    /// If `i >= m`.
    pub fn dual_diagonal(&self, i: usize) -> Real {
        assert!(i < self.m, "D_ii: i < m");
        self.d(i, i)
    }

    /// Bytes of `D` as stored (the dense matrix, the distinct block, or the implicit
    /// storage's cached columns and diagonal; part of [`DualBoxQp::heap_bytes`]).
    pub fn hessian_bytes(&self) -> usize {
        self.hess.heap_bytes()
    }

    fn with_hessian(
        hess: Hessian,
        upper: Vec<Real>,
        n_primal: usize,
        settings: QpSettings,
    ) -> Self {
        let m = upper.len();
        let max_free = n_primal.min(m);
        let hard_weight = upper
            .iter()
            .copied()
            .filter(|w| w.is_finite())
            .fold(1.0, Real::max);
        DualBoxQp {
            m,
            max_free,
            hess,
            upper,
            settings,
            lambda: vec![0.0; m],
            status: vec![Bound::Lower; m],
            previous: vec![Bound::Lower; m],
            free: Vec::with_capacity(m),
            order: Vec::with_capacity(m),
            chol: vec![0.0; max_free * max_free],
            stride: max_free,
            rhs: vec![0.0; m],
            y: vec![0.0; m],
            slack: vec![0.0; m],
            col: vec![0.0; m],
            budget: settings.budget(m, n_primal),
            hard_weight,
            best_lambda: vec![0.0; m],
            best_status: vec![Bound::Lower; m],
            kernel: Kernel::detect(),
            idle: true,
            d: vec![0.0; m],
            d_in_slack: false,
            idle_least: None,
            scale: None,
        }
    }

    /// Sets the rule that picks the row entering the free set ([`Entering`]; default
    /// [`Entering::MostViolated`]). Allocates (the row norms) when switching to
    /// [`Entering::Normalized`].
    pub fn set_entering(&mut self, rule: Entering) {
        self.scale = match rule {
            Entering::MostViolated => None,
            Entering::Normalized => Some((0..self.m).map(|i| 1.0 / self.d(i, i).sqrt()).collect()),
        };
    }

    /// The entering rule ([`DualBoxQp::set_entering`]).
    pub fn entering(&self) -> Entering {
        if self.scale.is_some() {
            Entering::Normalized
        } else {
            Entering::MostViolated
        }
    }

    /// Whether `D` is stored as its distinct block of sign pairs ([`DualBoxQp::paired`]).
    pub fn is_paired(&self) -> bool {
        self.hess.is_paired()
    }

    /// Bytes of the solver's heap storage (`D` as stored, the Cholesky factor's workspace
    /// and every work vector; capacities, not lengths).
    pub fn heap_bytes(&self) -> usize {
        let f = std::mem::size_of::<Real>();
        let (u, b) = (std::mem::size_of::<usize>(), std::mem::size_of::<Bound>());
        self.hess.heap_bytes()
            + f * (self.upper.capacity()
                + self.lambda.capacity()
                + self.chol.capacity()
                + self.rhs.capacity()
                + self.y.capacity()
                + self.slack.capacity()
                + self.col.capacity()
                + self.best_lambda.capacity()
                + self.d.capacity()
                + self.scale.as_ref().map_or(0, Vec::capacity))
            + u * (self.free.capacity() + self.order.capacity())
            + b * (self.status.capacity() + self.previous.capacity() + self.best_status.capacity())
    }

    /// The dense kernel the solver uses ([`Kernel::detect`] unless set).
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Uses `kernel` for the dense products (to compare the paths; [`Kernel::detect`] is
    /// the default).
    pub fn set_kernel(&mut self, kernel: Kernel) {
        self.kernel = kernel;
    }

    /// Whether every multiplier is zero (no row active).
    pub fn is_idle(&self) -> bool {
        self.idle
    }

    fn update_idle(&mut self) {
        self.idle = self.status.iter().all(|&b| b == Bound::Lower);
    }

    /// The iteration budget of a solve ([`QpSettings::budget`]).
    pub fn budget(&self) -> u32 {
        self.budget
    }

    /// Warm start from given multipliers (clamped to `[0, w_i]`): a multiplier at a bound
    /// is fixed there, any other is free. Ignores a slice of the wrong length or with a
    /// value that is not a number.
    pub fn warm_start(&mut self, lambda: &[Real]) {
        if lambda.len() != self.m || lambda.iter().any(|v| v.is_nan()) {
            return;
        }
        for (i, &l) in lambda.iter().enumerate() {
            let l = l.clamp(0.0, self.upper[i]);
            self.lambda[i] = l;
            self.status[i] = if l <= 0.0 {
                Bound::Lower
            } else if l >= self.upper[i] {
                Bound::Upper
            } else {
                Bound::Free
            };
        }
        self.update_idle();
    }

    /// How good an iterate is: the duality gap `P_W(z(lambda)) - q(lambda) =
    /// sum_i lambda_i s_i + sum_i w_i max(0, -s_i) >= 0` of the penalty problem in which a
    /// hard row costs `W max(0, -s_i)`, `W` the largest finite weight (at least 1): `P_W`
    /// at `z(lambda)` less the dual objective, the bound on the suboptimality of `z(lambda)`
    /// when `W` exceeds the optimal multipliers. (Measured on the oscillating masses with
    /// the budget cut to 200: the kept iterate has smaller KKT residuals than the last
    /// one and its `U_0` is as close to the optimum; ranking by hard violation first gave
    /// a `U_0` further away.)
    fn merit(&self) -> Real {
        let mut gap = 0.0;
        for ((l, s), w) in self.lambda.iter().zip(&self.slack).zip(&self.upper) {
            gap += l * s;
            let weight = if w.is_finite() { *w } else { self.hard_weight };
            gap += weight * (-s).max(0.0);
        }
        gap
    }

    /// Number of rows.
    pub fn n_rows(&self) -> usize {
        self.m
    }

    /// Multipliers of the last solve.
    pub fn lambda(&self) -> &[Real] {
        &self.lambda
    }

    /// Where each multiplier is.
    pub fn bounds(&self) -> &[Bound] {
        &self.status
    }

    /// Primal slacks `h - G z = D lambda + d` of the last solve (negative: violated row).
    pub fn slack(&self) -> &[Real] {
        &self.slack
    }

    /// Multiplier upper bounds `w`.
    pub fn upper(&self) -> &[Real] {
        &self.upper
    }

    /// Forgets the warm start: every multiplier to zero.
    pub fn reset(&mut self) {
        if !self.idle {
            self.lambda.fill(0.0);
            self.status.fill(Bound::Lower);
            self.idle = true;
        }
        self.free.clear();
    }

    /// Warm start: row `i` takes the multiplier and bound of row `from[i]` of the last
    /// solve (`None`: inactive). Used to shift the previous MPC solution by one step.
    pub fn shift(&mut self, from: &[Option<usize>]) {
        if self.idle {
            // Every multiplier is zero and stays zero.
            return;
        }
        self.y.copy_from_slice(&self.lambda);
        self.previous.copy_from_slice(&self.status);
        for (i, src) in from.iter().enumerate() {
            let (l, b) = src.map_or((0.0, Bound::Lower), |j| (self.y[j], self.previous[j]));
            self.status[i] = b;
            self.lambda[i] = match b {
                Bound::Lower => 0.0,
                Bound::Upper => self.upper[i],
                Bound::Free => l.clamp(0.0, self.upper[i]),
            };
        }
        self.update_idle();
    }

    #[inline]
    fn d(&self, i: usize, j: usize) -> Real {
        self.hess.entry(self.m, i, j)
    }

    /// Tries to append row `i` to the Cholesky factor of `D_WW`; on success `i` joins `W`.
    /// On failure (dependent row) `col[..k]` holds `L^-1 D_Wi`.
    fn append(&mut self, i: usize) -> bool {
        let (m, k) = (self.stride, self.free.len());
        // `D_Wi` into `col` (one match on the storage, not one per entry), then the forward
        // solve in place: the same entries and operations as entry by entry.
        self.hess
            .gather_column(self.m, i, &self.free[..k], &mut self.col[..k]);
        forward_solve(&self.chol, m, &mut self.col[..k]);
        let delta = self.d(i, i) - self.col[..k].iter().map(|v| v * v).sum::<Real>();
        // At most `rank D <= n_primal` rows can be independent, whatever round-off says.
        if k >= self.max_free || !(delta > DEPENDENCY * self.d(i, i)) {
            return false;
        }
        self.chol[k * m..k * m + k].copy_from_slice(&self.col[..k]);
        self.chol[k * m + k] = delta.sqrt();
        self.free.push(i);
        self.status[i] = Bound::Free;
        true
    }

    /// Rebuilds the factor for the current `W`, moving rows that turn out dependent to their
    /// nearest bound. Returns false if a pivot is not finite.
    fn refactor(&mut self) -> bool {
        self.order.clear();
        self.order.extend_from_slice(&self.free);
        self.free.clear();
        for idx in 0..self.order.len() {
            let i = self.order[idx];
            if !self.append(i) {
                // The slacks are recomputed after the refactorization: set lambda directly.
                let to_upper = self.upper[i].is_finite() && self.lambda[i] > 0.5 * self.upper[i];
                let bound = if to_upper { Bound::Upper } else { Bound::Lower };
                self.status[i] = bound;
                self.lambda[i] = self.bound_value(i, bound);
            }
        }
        let m = self.stride;
        (0..self.free.len()).all(|a| self.chol[a * m..=a * m + a].iter().all(|v| v.is_finite()))
    }

    /// Solves `L L' y = rhs` on `y[..k]`.
    fn chol_solve(&mut self) {
        let (m, k) = (self.stride, self.free.len());
        self.y[..k].copy_from_slice(&self.rhs[..k]);
        forward_solve(&self.chol, m, &mut self.y[..k]);
        self.back_substitute();
    }

    /// Solves `L' y = y` in place on `y[..k]`.
    fn back_substitute(&mut self) {
        let (m, k) = (self.stride, self.free.len());
        let (chol, y) = (&self.chol[..], &mut self.y[..k]);
        for a in (0..k).rev() {
            // Column `a` of `L` below the diagonal, rows `a + 1..k`, against `y[a + 1..k]`
            // (a plain index walk down the column: the same subtractions in the same order).
            let diag = a * m + a;
            let (mut s, mut at) = (y[a], diag);
            for &yb in &y[a + 1..] {
                at += m;
                s -= chol[at] * yb;
            }
            y[a] = s / chol[diag];
        }
    }

    /// Sets `lambda_j` and keeps the slacks current: `slack += D e_j (new - lambda_j)`
    /// (`D` symmetric: row `j` is column `j`, a contiguous axpy).
    #[inline]
    fn set_lambda(&mut self, j: usize, value: Real) {
        let delta = value - self.lambda[j];
        self.lambda[j] = value;
        self.add_column(j, delta);
    }

    /// `slack += D e_j factor` ([`Hessian::add_column`]).
    #[inline]
    fn add_column(&mut self, j: usize, factor: Real) {
        if factor != 0.0 {
            self.hess
                .add_column(self.kernel, j, factor, &mut self.slack);
        }
    }

    /// The multiplier value of a bound.
    fn bound_value(&self, j: usize, bound: Bound) -> Real {
        if bound == Bound::Upper {
            self.upper[j]
        } else {
            0.0
        }
    }

    /// Removes `W[pos]`, placing its multiplier at `bound`, and downdates the factor in
    /// `O(k^2)`: deleting row `pos` of `L` leaves the rows below it with one entry right of
    /// the diagonal, which Givens rotations of column pairs `(c, c+1)` (applied from the
    /// right, so `L L'` is unchanged) fold back. Returns false if a pivot is not finite.
    fn release(&mut self, pos: usize, bound: Bound) -> bool {
        let j = self.free.remove(pos);
        self.status[j] = bound;
        self.set_lambda(j, self.bound_value(j, bound));
        let (m, k) = (self.stride, self.free.len());
        for r in pos..k {
            self.chol
                .copy_within((r + 1) * m..(r + 1) * m + r + 2, r * m);
        }
        for c in pos..k {
            let (a, b) = (self.chol[c * m + c], self.chol[c * m + c + 1]);
            let r = a.hypot(b);
            if !(r > 0.0 && r.is_finite()) {
                return false;
            }
            let (cs, sn) = (a / r, b / r);
            self.chol[c * m + c] = r;
            self.chol[c * m + c + 1] = 0.0;
            for i in c + 1..k {
                let (x, y) = (self.chol[i * m + c], self.chol[i * m + c + 1]);
                self.chol[i * m + c] = cs * x + sn * y;
                self.chol[i * m + c + 1] = cs * y - sn * x;
            }
        }
        true
    }

    /// Slack `d + D lambda` of every row into `self.slack`, from scratch.
    fn compute_slack(&mut self) {
        self.slack.copy_from_slice(&self.d);
        // The nonzero multipliers in row order and their values (`order`, `rhs` are free
        // between iterations).
        self.order.clear();
        for (j, &l) in self.lambda.iter().enumerate() {
            if l != 0.0 {
                self.order.push(j);
            }
        }
        for (a, &j) in self.order.iter().enumerate() {
            self.rhs[a] = self.lambda[j];
        }
        let k = self.order.len();
        add_columns(
            self.kernel,
            &self.hess,
            &self.order,
            &self.rhs[..k],
            &mut self.slack,
        );
    }

    /// The fixed multiplier that most wants to move (a row with `lambda = 0` violated, or a
    /// soft row at its weight satisfied), by more than the tolerance ([`Kernel::entering`]).
    fn most_violated(&self) -> Option<usize> {
        self.kernel.entering(
            &self.status,
            &self.slack,
            self.scale.as_deref(),
            self.settings.tolerance,
        )
    }

    /// Whether every free row is active to the tolerance, `|s_i| <= tol` (read on the
    /// slacks just recomputed, before `Solved`: `O(|W|)`).
    fn free_rows_active(&self) -> bool {
        let tol = self.settings.tolerance;
        self.free.iter().all(|&i| self.slack[i].abs() <= tol)
    }

    /// The linear term `d` of the next [`DualBoxQp::solve_in_place`], for the caller to
    /// write whole (its old contents are unspecified).
    pub fn linear_term_mut(&mut self) -> &mut [Real] {
        self.d_in_slack = false;
        &mut self.d
    }

    /// The least slack `min_i (D lambda + d)_i` when the last solve ended `Solved` with
    /// every multiplier zero (then the slack is `d`, and the least entry was found in the
    /// optimality check); `None` after any other solve.
    pub fn idle_least(&self) -> Option<Real> {
        self.idle_least
    }

    /// Solves for the given linear term `d`, warm-started from the current multipliers
    /// (copies `d` and runs [`DualBoxQp::solve_in_place`]).
    ///
    /// # Panics
    /// If `d` is not `m` long (one entry per multiplier).
    pub fn solve(&mut self, d: &[Real]) -> QpInfo {
        assert_eq!(d.len(), self.m);
        self.linear_term_mut().copy_from_slice(d);
        self.solve_in_place()
    }

    /// Solves for the linear term in [`DualBoxQp::linear_term_mut`], warm-started from the
    /// current multipliers.
    ///
    /// The slacks `D lambda + d` are kept current by rank-one updates as multipliers move
    /// and recomputed from scratch before optimality is declared, so round-off cannot
    /// accumulate into the certificate.
    pub fn solve_in_place(&mut self) -> QpInfo {
        if self.d_in_slack {
            self.d.copy_from_slice(&self.slack);
            self.d_in_slack = false;
        }
        let scan = if self.idle {
            Scan::of(&self.d)
        } else {
            Scan {
                finite: 0.0,
                least: 0.0,
            }
        };
        self.solve_scanned(scan)
    }

    /// [`DualBoxQp::solve_in_place`] with `scan` the [`Scan`] of the linear term the caller
    /// just wrote (formed in the same pass as `d`; only read when every multiplier is zero).
    pub(crate) fn solve_scanned(&mut self, scan: Scan) -> QpInfo {
        let done = |status, iterations| QpInfo { status, iterations };
        self.idle_least = None;
        if self.d_in_slack {
            self.d.copy_from_slice(&self.slack);
            self.d_in_slack = false;
        }
        let mut iterations = 0;
        // A row to add to the free set before the next Newton step.
        let mut entering = None;
        // The solve started from zero multipliers (then `ColdStart` applies).
        let mut from_zero = false;
        if self.idle && self.budget > 0 {
            // Every multiplier is zero: the slack is `d`, the Newton step on the empty free
            // set is no step, and the scan of `d` (finite? least?) is the optimality check
            // (the same iterate and count as the general path). The slack takes `d`'s
            // buffer; `d` is restored from it when it is needed again.
            std::mem::swap(&mut self.slack, &mut self.d);
            self.d_in_slack = true;
            if !scan.is_finite() {
                return done(QpStatus::NumericalError, 0);
            }
            self.free.clear();
            iterations = 1;
            if !(-scan.least > self.settings.tolerance) {
                self.idle_least = Some(scan.least);
                return done(QpStatus::Solved, iterations);
            }
            self.d.copy_from_slice(&self.slack);
            self.d_in_slack = false;
            // Every row at `Lower` and the slack `d`: the entering row of `d` (one exists,
            // since the least entry is below `-tolerance`).
            entering = self.most_violated();
            from_zero = true;
        } else {
            if self.d.iter().any(|v| !v.is_finite()) {
                return done(QpStatus::NumericalError, 0);
            }
            if !self.start_general() {
                return done(QpStatus::NumericalError, 0);
            }
        }
        self.idle = false;
        let mut best: Option<Real> = None;
        // A Newton step was retaken from recomputed slacks, no row entered since.
        let mut retried = false;
        // `ColdStart::Bulk`: rows enter together; `dropping` while the rows just entered
        // are sorted out (those a zero-length step would block leave together), `fresh` for
        // the step after that, `single` when the next entering is one row (the last
        // round made no progress).
        let bulk = from_zero && self.settings.cold_start == ColdStart::Bulk;
        let (mut dropping, mut fresh, mut single) = (false, false, false);
        if bulk && entering.is_some() && self.enter_bulk() {
            (entering, dropping) = (None, true);
        }
        loop {
            if let Some(i) = entering.take() {
                retried = false;
                if !self.append(i) {
                    // Row i depends on W: D_Wi = D_WW p. Moving lambda_i by sigma t and
                    // lambda_W by -sigma t p leaves the slacks of W unchanged and lowers the
                    // objective linearly.
                    if !self.dependent_step(i) {
                        return self.finish(QpStatus::Infeasible, iterations);
                    }
                }
            }
            // Newton step on the free multipliers with the others held: the minimizer is
            // y = lambda_W - D_WW^-1 slack_W.
            let k = self.free.len();
            let mut block = None;
            if k == 0 && dropping {
                // Every row entered left again: one row enters next.
                (dropping, single) = (false, true);
            }
            if k > 0 {
                for a in 0..k {
                    self.rhs[a] = self.slack[self.free[a]];
                }
                self.chol_solve();
                for a in 0..k {
                    self.y[a] = self.lambda[self.free[a]] - self.y[a];
                }
                if dropping {
                    match self.drop_blocked() {
                        None => return self.finish(QpStatus::NumericalError, iterations),
                        Some(true) => {
                            iterations += 1;
                            continue;
                        }
                        Some(false) => (dropping, fresh) = (false, true),
                    }
                }
                // Longest step toward y that keeps every free multiplier within its bounds.
                let mut alpha = 1.0;
                for a in 0..k {
                    let (i, y) = (self.free[a], self.y[a]);
                    let l = self.lambda[i];
                    if y < 0.0 {
                        let t = l / (l - y);
                        if t < alpha {
                            (alpha, block) = (t, Some((a, Bound::Lower)));
                        }
                    } else if y > self.upper[i] {
                        let t = (self.upper[i] - l) / (y - l);
                        if t < alpha {
                            (alpha, block) = (t, Some((a, Bound::Upper)));
                        }
                    }
                }
                // The step, and the slacks' change as one product over the free columns
                // of D (rows of the symmetric D: contiguous).
                let mut finite = 0.0;
                for a in 0..k {
                    let i = self.free[a];
                    let l = self.lambda[i];
                    let value = l + alpha * (self.y[a] - l);
                    self.rhs[a] = value - l;
                    self.lambda[i] = value;
                    finite += value - value;
                }
                if finite != 0.0 {
                    return self.finish(QpStatus::NumericalError, iterations);
                }
                if fresh {
                    // The rows that stayed did not move the iterate: one row enters next.
                    single = self.rhs[..k].iter().all(|&v| v == 0.0);
                    fresh = false;
                }
                add_columns(
                    self.kernel,
                    &self.hess,
                    &self.free,
                    &self.rhs[..k],
                    &mut self.slack,
                );
            }
            if iterations >= self.budget {
                // Keep the best iterate seen (the current one included).
                let now = self.merit();
                if best.is_some_and(|b| b < now) {
                    self.lambda.copy_from_slice(&self.best_lambda);
                    self.status.copy_from_slice(&self.best_status);
                }
                self.compute_slack();
                return self.finish(QpStatus::MaxIterations, iterations);
            }
            // Remember the best iterate only in the second half of the budget: the solves
            // that converge (nearly all) pay nothing for it.
            if 2 * iterations >= self.budget {
                let now = self.merit();
                if best.is_none_or(|b| now < b) {
                    best = Some(now);
                    self.best_lambda.copy_from_slice(&self.lambda);
                    self.best_status.copy_from_slice(&self.status);
                }
            }
            iterations += 1;
            if let Some((pos, bound)) = block {
                if !self.release(pos, bound) {
                    return self.finish(QpStatus::NumericalError, iterations);
                }
                continue;
            }
            // Optimal on the free set: look for the fixed multiplier that most wants to move.
            entering = match self.most_violated() {
                Some(i) => Some(i),
                None => {
                    self.compute_slack();
                    match self.most_violated() {
                        Some(i) => Some(i),
                        // After one further Newton step from recomputed slacks, what is left
                        // on the free rows is that step's round-off: accepted as before.
                        None if retried || self.free_rows_active() => {
                            return self.finish(QpStatus::Solved, iterations)
                        }
                        // A free row's recomputed slack is not zero: the kept slacks had
                        // drifted from `D lambda + d` (a null-direction step of a length
                        // set by round-off). Another Newton step, from the recomputed slacks.
                        None => {
                            retried = true;
                            continue;
                        }
                    }
                }
            };
            if bulk && !std::mem::take(&mut single) && self.enter_bulk() {
                (entering, dropping) = (None, true);
            }
        }
    }

    /// [`ColdStart::Bulk`]: of the fixed rows that fail the optimality test by more than the
    /// tolerance, in the order of the entering rule's score (largest first, the lower row
    /// among equals), the first (the ordinary entering row) and then the next that pass
    /// [`DualBoxQp::append`]'s pivot test enter the free set, [`BULK_ROWS`] at most, within
    /// the rank bound (a dependent row stays fixed). Returns false, with nothing entered, with
    /// fewer than two candidates or when the first depends on the free set: then the ordinary
    /// entering of that row follows (its null-direction step, the infeasibility test).
    fn enter_bulk(&mut self) -> bool {
        const DIRECTION: [Real; 3] = [-1.0, 1.0, 0.0];
        let (status, slack, scale, tol) = (
            &self.status,
            &self.slack,
            self.scale.as_deref(),
            self.settings.tolerance,
        );
        let score = |i: usize| {
            let s = DIRECTION[status[i] as usize] * slack[i];
            scale.map_or(s, |c| s * c[i])
        };
        self.order.clear();
        for i in 0..self.m {
            if DIRECTION[status[i] as usize] * slack[i] > tol {
                self.order.push(i);
            }
        }
        if self.order.len() < 2 {
            return false;
        }
        self.order
            .sort_unstable_by(|&a, &b| score(b).total_cmp(&score(a)).then(a.cmp(&b)));
        let before = self.free.len();
        // The first row is the ordinary entering row: when it depends on the free set,
        // nothing enters here and the ordinary path takes its null-direction step.
        if !self.append(self.order[0]) {
            return false;
        }
        for idx in 1..self.order.len() {
            if self.free.len() >= self.max_free || self.free.len() >= before + BULK_ROWS {
                break;
            }
            let i = self.order[idx];
            self.append(i);
        }
        true
    }

    /// After rows entered together: the free rows at a bound of their box whose Newton target
    /// `y` (in `self.y`) lies beyond it leave to that bound, all at once (the ratio step would
    /// be 0: the multipliers, the slacks and the objective do not change). `Some(true)` if
    /// any left, `None` if a downdate's pivot is not finite.
    fn drop_blocked(&mut self) -> Option<bool> {
        let mut any = false;
        for a in (0..self.free.len()).rev() {
            let (i, y) = (self.free[a], self.y[a]);
            let (l, w) = (self.lambda[i], self.upper[i]);
            let bound = if l == 0.0 && y < 0.0 {
                Bound::Lower
            } else if l == w && y > w {
                Bound::Upper
            } else {
                continue;
            };
            if !self.release(a, bound) {
                return None;
            }
            any = true;
        }
        Some(any)
    }

    /// The free list of the current bounds, its factor and the slacks from scratch (the start
    /// of a solve from given multipliers). Returns false if a pivot is not finite.
    fn start_general(&mut self) -> bool {
        self.free.clear();
        for i in 0..self.m {
            if self.status[i] == Bound::Free {
                self.free.push(i);
            }
        }
        if !self.refactor() {
            return false;
        }
        self.compute_slack();
        true
    }

    /// The end of a solve that moved multipliers: notes whether any row is still active.
    fn finish(&mut self, status: QpStatus, iterations: u32) -> QpInfo {
        self.update_idle();
        QpInfo { status, iterations }
    }

    /// The null-direction step for a row `i` that depends on the free set. Returns false if
    /// nothing blocks the step (a hard row that cannot be satisfied).
    fn dependent_step(&mut self, i: usize) -> bool {
        let k = self.free.len();
        // p = L^-T (L^-1 D_Wi); col[..k] holds L^-1 D_Wi.
        self.y[..k].copy_from_slice(&self.col[..k]);
        self.back_substitute();
        let sigma = if self.status[i] == Bound::Lower {
            1.0
        } else {
            -1.0
        };
        let mut t = self.upper[i];
        let mut block = None;
        for a in 0..k {
            let j = self.free[a];
            let delta = -sigma * self.y[a];
            let (tj, bound) = if delta < 0.0 {
                (self.lambda[j] / -delta, Bound::Lower)
            } else if delta > 0.0 {
                ((self.upper[j] - self.lambda[j]) / delta, Bound::Upper)
            } else {
                (Real::INFINITY, Bound::Lower)
            };
            if tj < t {
                (t, block) = (tj, Some((a, bound)));
            }
        }
        if !t.is_finite() {
            return false;
        }
        for a in 0..k {
            let j = self.free[a];
            let value = (self.lambda[j] - sigma * t * self.y[a]).clamp(0.0, self.upper[j]);
            self.set_lambda(j, value);
        }
        match block {
            None => {
                // Row i crosses its whole box: from one bound to the other.
                let bound = if sigma > 0.0 {
                    Bound::Upper
                } else {
                    Bound::Lower
                };
                self.status[i] = bound;
                self.set_lambda(i, self.bound_value(i, bound));
                true
            }
            Some((a, bound)) => {
                self.set_lambda(i, self.lambda[i] + sigma * t);
                if !self.release(a, bound) {
                    return false;
                }
                // Row i is now independent of W (it needed row j): it joins at its value.
                if !self.append(i) {
                    self.status[i] = Bound::Lower;
                    self.set_lambda(i, 0.0);
                }
                true
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// `L L'` of the factor against `D_WW` of the current free set.
    fn factor_error(qp: &DualBoxQp) -> Real {
        let (m, k) = (qp.stride, qp.free.len());
        let mut worst: Real = 0.0;
        for a in 0..k {
            for b in 0..=a {
                let llt: Real = (0..=b)
                    .map(|c| qp.chol[a * m + c] * qp.chol[b * m + c])
                    .sum();
                worst = worst.max((llt - qp.d(qp.free[a], qp.free[b])).abs());
            }
        }
        worst
    }

    /// A random paired problem: `B = Gd Gd'` over `r` distinct rows of `nz` columns (rank
    /// `min(r, nz)`), expanded to the dense `D` of rows `(g_i, -g_i)`, `d` around zero (some
    /// rows violated), weights soft and hard.
    fn paired_problem(
        g: &[Real],
        r: usize,
        nz: usize,
        dvals: &[Real],
    ) -> (Vec<Real>, Vec<Real>, Vec<Real>, Vec<Real>) {
        let m = 2 * r;
        let mut b = vec![0.0; r * r];
        for i in 0..r {
            for j in 0..r {
                b[i * r + j] = (0..nz).map(|c| g[i * nz + c] * g[j * nz + c]).sum();
            }
        }
        let mut dense = vec![0.0; m * m];
        for i in 0..m {
            for j in 0..m {
                let v = b[(i / 2) * r + j / 2];
                dense[i * m + j] = if (i + j) % 2 == 0 { v } else { -v };
            }
        }
        // Bounds `-1 - e_i <= g_i z - t_i <= 1 + e_i`: d_{2i} + d_{2i+1} > 0.
        let mut d = vec![0.0; m];
        for i in 0..r {
            let (t, e) = (dvals[2 * i] * 3.0, dvals[2 * i + 1].abs());
            (d[2 * i], d[2 * i + 1]) = (1.0 + e - t, 1.0 + e + t);
        }
        let upper = (0..m)
            .map(|i| if i % 4 < 2 { 2.0 } else { Real::INFINITY })
            .collect();
        (b, dense, d, upper)
    }

    /// The seeded uniform draws on `[-1, 1)` of the infeasibility tests (an LCG).
    fn draws(seed: u64) -> impl FnMut() -> Real {
        let mut state = seed;
        move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as Real / (1u64 << 53) as Real) * 2.0 - 1.0
        }
    }

    /// The largest violation of the dual KKT conditions at the solver's multipliers,
    /// recomputed from the data: `s = D lambda + d` (`= h - G z`, the primal slack at
    /// `z(lambda)`) with `s >= 0` at the lower bound, `s = 0` on a free row, `s <= 0` at the
    /// upper bound. A hard row is never at its (infinite) upper bound, so on a hard row this
    /// bounds the primal point's violation `max(0, G_i z - h_i)`.
    fn kkt_violation(dmat: &[Real], d: &[Real], qp: &DualBoxQp) -> Real {
        let m = d.len();
        (0..m)
            .map(|i| {
                let s = d[i]
                    + (0..m)
                        .map(|j| dmat[i * m + j] * qp.lambda()[j])
                        .sum::<Real>();
                match qp.bounds()[i] {
                    Bound::Lower => (-s).max(0.0),
                    Bound::Free => s.abs(),
                    Bound::Upper => s.max(0.0),
                }
            })
            .fold(0.0, Real::max)
    }

    /// A seeded paired problem of [`paired_problem`] (12 distinct rows of rank `2 + case % 4`),
    /// made infeasible when asked: one hard bound's two sides contradict each other,
    /// `s_2 + s_3 = -1` at every multiplier (rows 2 and 3 are hard, `D`'s rows 2 and 3 are
    /// negations), so no multipliers are optimal. Returns `(n_primal, D, d, w)`.
    fn seeded_problem(
        next: &mut impl FnMut() -> Real,
        case: usize,
        infeasible: bool,
    ) -> (usize, Vec<Real>, Vec<Real>, Vec<Real>) {
        let (r, nz) = (12, 2 + case % 4);
        let g: Vec<Real> = (0..r * nz).map(|_| next()).collect();
        let dvals: Vec<Real> = (0..2 * r).map(|_| next()).collect();
        let (_, dense, mut d, upper) = paired_problem(&g, r, nz, &dvals);
        if infeasible {
            (d[2], d[3]) = (-0.5, -0.5);
        }
        (nz, dense, d, upper)
    }

    /// Every cold start and entering rule ([`ColdStart`] x [`Entering`]).
    const PATHS: [(ColdStart, Entering); 4] = [
        (ColdStart::Empty, Entering::MostViolated),
        (ColdStart::Empty, Entering::Normalized),
        (ColdStart::Bulk, Entering::MostViolated),
        (ColdStart::Bulk, Entering::Normalized),
    ];

    fn cold_solver(
        nz: usize,
        dense: &[Real],
        upper: &[Real],
        (cold, rule): (ColdStart, Entering),
    ) -> DualBoxQp {
        let settings = QpSettings {
            cold_start: cold,
            ..QpSettings::default()
        };
        let mut qp = DualBoxQp::new(dense.to_vec(), upper.to_vec(), nz, settings);
        qp.set_entering(rule);
        qp
    }

    /// Infeasible problems ([`seeded_problem`]), 2,000 of them from a fixed seed
    /// (20261214), each under every cold start and entering rule: none is reported `Solved`,
    /// and [`ColdStart::Bulk`] reports `Infeasible` as often as [`ColdStart::Empty`] to 5
    /// problems. (Before the final test checked the free rows' recomputed slacks, 6 and 8 of
    /// 2,000 under the two cold starts, the rule alternating, were claimed `Solved`: a dependent row's
    /// null-direction step of round-off length, `t ~ 1e17`, left the kept slacks `O(1)` off
    /// `D lambda + d`, and the final test read only the fixed rows' recomputed slacks.)
    #[test]
    fn infeasible_problems_are_reported_as_by_the_empty_start() {
        let mut next = draws(20261214);
        let mut counts = [[0usize; 4]; 4];
        for case in 0..2000 {
            let (nz, dense, d, upper) = seeded_problem(&mut next, case, true);
            for (p, path) in PATHS.into_iter().enumerate() {
                let status = cold_solver(nz, &dense, &upper, path).solve(&d).status;
                counts[p][status as usize] += 1;
            }
        }
        eprintln!(
            "statuses [solved, max_iterations, infeasible, numerical_error] per {PATHS:?}: {counts:?}"
        );
        let (solved, infeasible) = (QpStatus::Solved as usize, QpStatus::Infeasible as usize);
        // Measured: [0, 4, 1996, 0], [0, 3, 1997, 0], [0, 2, 1998, 0], [0, 2, 1998, 0].
        for (p, path) in PATHS.into_iter().enumerate() {
            assert_eq!(counts[p][solved], 0, "{path:?}: {counts:?}");
        }
        for p in 0..2 {
            assert!(
                counts[p + 2][infeasible] + 5 >= counts[p][infeasible],
                "{counts:?}"
            );
        }
    }

    /// Any `Solved` is a KKT point recomputed from the data ([`kkt_violation`] <= 1e-9, so
    /// every hard row holds at the primal point to 1e-9), on 2,000 seeded problems
    /// (seed 20261215), feasible and infeasible in turn, under every cold start and entering
    /// rule, cold and then warm-started from the previous multipliers on a perturbed `d`.
    #[test]
    fn solved_comes_with_a_kkt_point_on_random_problems() {
        let mut next = draws(20261215);
        let (mut solved, mut worst) = (0usize, 0.0 as Real);
        for case in 0..2000 {
            let infeasible = case % 3 == 2;
            let (nz, dense, d, upper) = seeded_problem(&mut next, case, infeasible);
            let shift: Vec<Real> = d.iter().map(|_| 0.3 * next()).collect();
            for path in PATHS {
                let mut qp = cold_solver(nz, &dense, &upper, path);
                let mut dk = d.clone();
                for round in 0..2 {
                    if round == 1 {
                        // Keep the two contradicting sides: their sum stays -1.
                        for (i, v) in dk.iter_mut().enumerate() {
                            *v += if (2..4).contains(&i) { 0.0 } else { shift[i] };
                        }
                    }
                    let status = qp.solve(&dk).status;
                    if infeasible {
                        assert_ne!(status, QpStatus::Solved, "case {case} {path:?}");
                    }
                    if status == QpStatus::Solved {
                        solved += 1;
                        let v = kkt_violation(&dense, &dk, &qp);
                        assert!(v <= 1e-9, "case {case} {path:?} round {round}: {v:e}");
                        worst = worst.max(v);
                    }
                }
            }
        }
        eprintln!("solved {solved} of 16000 solves, worst KKT violation {worst:e}");
        assert!(solved > 5000, "{solved}");
    }

    /// [`ColdStart::Bulk`] when the two rows that enter first are both inactive at the
    /// optimum: `min 1/2 |z|^2 - 3 z_1 - 3 z_2` under `100 z_1 <= 100`, `100 z_2 <= 100`
    /// (violated by 200 at `z = (3, 3)`) and `z_1 + z_2 <= -1` (violated by 7): the optimum
    /// `z = (-1/2, -1/2)` has only the last row active. Both starts end there.
    #[test]
    fn a_bulk_start_whose_first_rows_are_all_wrong_still_ends_at_the_optimum() {
        // D = G G' (H = I), d = h + G H^-1 f = h - G (3, 3).
        let g = [[100.0, 0.0], [0.0, 100.0], [1.0, 1.0]];
        let h = [100.0, 100.0, -1.0];
        let dmat: Vec<Real> = (0..9)
            .map(|ij| g[ij / 3][0] * g[ij % 3][0] + g[ij / 3][1] * g[ij % 3][1])
            .collect();
        let d: Vec<Real> = (0..3).map(|i| h[i] - 3.0 * (g[i][0] + g[i][1])).collect();
        for cold in [ColdStart::Empty, ColdStart::Bulk] {
            let settings = QpSettings {
                cold_start: cold,
                ..QpSettings::default()
            };
            let mut qp = DualBoxQp::new(dmat.clone(), vec![Real::INFINITY; 3], 2, settings);
            let info = qp.solve(&d);
            assert_eq!(info.status, QpStatus::Solved, "{cold:?}");
            let l = qp.lambda();
            // z = -H^-1 (f + G' lambda) = (3, 3) - G' lambda.
            let z: Vec<Real> = (0..2)
                .map(|c| 3.0 - (0..3).map(|i| g[i][c] * l[i]).sum::<Real>())
                .collect();
            assert!(
                (z[0] + 0.5).abs() < 1e-12 && (z[1] + 0.5).abs() < 1e-12,
                "{cold:?}: z = {z:?}"
            );
            assert_eq!(
                qp.bounds(),
                &[Bound::Lower, Bound::Lower, Bound::Free],
                "{cold:?}"
            );
        }
    }

    /// A warm start that frees many nearly dependent rows at once (clusters of rows
    /// `g_c + eps e`, `eps` down to 3e-6, `D = G G'` of rank 3 over 12 rows, multipliers of
    /// 1 or 1e3, some rows soft; the free sets ill-conditioned):
    /// a solve that claims `Solved` must satisfy the dual KKT conditions recomputed here
    /// from the data, `s = D lambda + d`: `s >= -tol` at the lower bound, `|s| <= tol` on a
    /// free row (every free row active).
    #[test]
    fn solved_after_an_ill_conditioned_warm_start_is_optimal() {
        let (m, n) = (12, 3);
        let settings = QpSettings::default();
        let mut worst: Real = 0.0;
        for case in 0..800 {
            let v = |k: usize| ((case * 97 + k * 31) as Real * 0.7071).sin();
            let spread = [1e-3, 1e-4, 1e-5, 3e-6][case % 4];
            let size = [1.0, 1e3][(case / 4) % 2];
            let mut g = vec![0.0; m * n];
            for i in 0..m {
                for c in 0..n {
                    let base = if c == i % n {
                        1.0
                    } else {
                        0.3 * v(c + 17 * (i % n))
                    };
                    g[i * n + c] = base + spread * v(100 + i * n + c);
                }
            }
            let dmat: Vec<Real> = (0..m * m)
                .map(|ij| {
                    (0..n)
                        .map(|c| g[(ij / m) * n + c] * g[(ij % m) * n + c])
                        .sum()
                })
                .collect();
            let d: Vec<Real> = (0..m).map(|i| v(500 + i)).collect();
            let upper: Vec<Real> = (0..m)
                .map(|i| {
                    if (i + case) % 3 == 0 {
                        10.0 * size
                    } else {
                        Real::INFINITY
                    }
                })
                .collect();
            let mut qp = DualBoxQp::new(dmat.clone(), upper, n, settings);
            let start: Vec<Real> = (0..m).map(|i| size * (1.0 + v(700 + i).abs())).collect();
            qp.warm_start(&start);
            if qp.solve(&d).status != QpStatus::Solved {
                continue;
            }
            worst = worst.max(kkt_violation(&dmat, &d, &qp));
        }
        // Measured: 7.4e-13 at worst over the 800 starts.
        assert!(worst <= 1e-9, "Solved with a KKT violation of {worst:e}");
    }

    proptest! {
        /// The paired storage solves bit for bit as the dense one (multipliers, bounds,
        /// slacks, status and iterations), over a warm-started sequence, and [`DualBoxQp::new`]
        /// finds the pairing of a dense `D` by itself.
        #[test]
        fn paired_storage_solves_as_the_dense(
            g in prop::collection::vec(-1.0..1.0f64, 12 * 5),
            dvals in prop::collection::vec(-1.0..1.0f64, 3 * 24),
        ) {
            let (r, nz) = (12, 5);
            let (b, dense, d, upper) = paired_problem(&g, r, nz, &dvals[..24]);
            let settings = QpSettings::default();
            let mut full = DualBoxQp::with_hessian(Hessian::Dense(dense.clone()), upper.clone(), nz, settings);
            let mut auto = DualBoxQp::new(dense, upper.clone(), nz, settings);
            let mut folded = DualBoxQp::paired(b, upper, nz, settings);
            prop_assert!(!full.is_paired() && auto.is_paired() && folded.is_paired());
            prop_assert!(folded.heap_bytes() < full.heap_bytes());
            let bits = |v: &[Real]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let mut dk = d.clone();
            for round in 0..3 {
                for (i, v) in dk.iter_mut().enumerate() {
                    *v = d[i] + 0.5 * dvals[24 * round + i];
                }
                let a = full.solve(&dk);
                for other in [&mut auto, &mut folded] {
                    let o = other.solve(&dk);
                    prop_assert_eq!(a, o);
                    prop_assert_eq!(bits(full.lambda()), bits(other.lambda()));
                    prop_assert_eq!(bits(full.slack()), bits(other.slack()));
                    prop_assert_eq!(full.bounds(), other.bounds());
                }
            }
        }

        /// [`ColdStart::Bulk`] from zero multipliers reaches the optimum of
        /// [`ColdStart::Empty`]: the same status; when solved, the same slacks `h - G z` (the
        /// primal solution is unique, the multipliers need not be: `D` has rank `nz < 12`, so
        /// rows depend on each other) and the dual KKT conditions recomputed from the data.
        /// Soft rows (weight 2) end at their weight, hard rows violated at zero (infeasible
        /// problems: `infeasible_problems_are_reported_as_by_the_empty_start`).
        #[test]
        fn the_bulk_cold_start_reaches_the_empty_starts_optimum(
            g in prop::collection::vec(-1.0..1.0f64, 12 * 5),
            dvals in prop::collection::vec(-1.0..1.0f64, 24),
            nz in 2..=5usize,
            normalized in any::<bool>(),
        ) {
            let r = 12;
            let (_, dense, d, upper) = paired_problem(&g[..r * nz], r, nz, &dvals);
            let m = 2 * r;
            let solve = |cold| {
                let settings = QpSettings { cold_start: cold, ..QpSettings::default() };
                let mut qp = DualBoxQp::new(dense.clone(), upper.clone(), nz, settings);
                if normalized {
                    qp.set_entering(Entering::Normalized);
                }
                let info = qp.solve(&d);
                (info, qp)
            };
            let ((ie, empty), (ib, bulk)) = (solve(ColdStart::Empty), solve(ColdStart::Bulk));
            prop_assert_eq!(ie.status, ib.status);
            if ib.status == QpStatus::Solved {
                for i in 0..m {
                    let s = d[i] + (0..m).map(|j| dense[i * m + j] * bulk.lambda()[j]).sum::<Real>();
                    prop_assert!((s - empty.slack()[i]).abs() <= 1e-8, "row {}: {} against {}", i, s, empty.slack()[i]);
                }
                let violation = kkt_violation(&dense, &d, &bulk);
                prop_assert!(violation <= 1e-9, "KKT violation {:e}", violation);
            }
        }

        /// The two-rows-at-a-time forward solve is the row-by-row one bit for bit, at every
        /// size (odd and even) and stride.
        #[test]
        fn forward_solve_is_row_by_row(
            k in 0..12usize,
            extra in 0..3usize,
            seed in prop::collection::vec(-1.0..1.0f64, 14 * 14 + 12),
        ) {
            let m = k + extra;
            let chol: Vec<Real> = (0..m * m)
                .map(|ij| if ij % m == ij / m { 1.5 + seed[ij % seed.len()] } else { seed[ij % seed.len()] })
                .collect();
            let b = &seed[14 * 14..14 * 14 + k];
            let mut want = vec![0.0; k];
            for a in 0..k {
                want[a] = forward(&chol[a * m..a * m + a], &want[..a], b[a]) / chol[a * m + a];
            }
            let mut got = b.to_vec();
            forward_solve(&chol, m, &mut got);
            let bits = |v: &[Real]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(&got), bits(&want));
        }

        /// The Givens downdate after removing any row leaves the factor of the rest.
        #[test]
        fn release_downdates_the_factor(
            g in prop::collection::vec(-1.0..1.0f64, 8 * 6),
            order in Just((0..8usize).collect::<Vec<_>>()).prop_shuffle(),
            removals in prop::collection::vec(0..8usize, 1..6),
        ) {
            // D = G G' + I (8 rows, full rank), all rows free in a random order.
            let m = 8;
            let mut dmat = vec![0.0; m * m];
            for i in 0..m {
                for j in 0..m {
                    let gg: Real = (0..6).map(|c| g[i * 6 + c] * g[j * 6 + c]).sum();
                    dmat[i * m + j] = gg + if i == j { 1.0 } else { 0.0 };
                }
            }
            let mut qp = DualBoxQp::new(dmat, vec![1.0; m], m, QpSettings::default());
            for &i in &order {
                prop_assert!(qp.append(i));
            }
            prop_assert!(factor_error(&qp) < 1e-12);
            for r in removals {
                if qp.free.is_empty() {
                    break;
                }
                let pos = r % qp.free.len();
                prop_assert!(qp.release(pos, Bound::Lower));
                prop_assert!(factor_error(&qp) < 1e-12, "error {}", factor_error(&qp));
            }
        }
    }
}
