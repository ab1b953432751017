//! Established solvers on colift's condensed MPC problems (shared by the tests and the
//! benchmarks): each L1-soft row `w max(0, G_i z - h_i)` becomes a slack `t_i >= 0` with
//! `G_i z - t_i <= h_i` and cost `w t_i`.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus,
};
use colift::control::CondensedQp;
use nalgebra::{DMatrix, DVector};

/// The problem in Clarabel's form, `min 1/2 x'Px + q'x  s.t.  A x <= b`.
pub struct Standard {
    pub p: CscMatrix<f64>,
    pub q: Vec<f64>,
    pub a: CscMatrix<f64>,
    pub b: Vec<f64>,
}

/// `m` in compressed sparse columns, without its zeros (and below its diagonal when
/// `upper_only`, as Clarabel takes `P`).
pub fn csc(m: &DMatrix<f64>, upper_only: bool) -> CscMatrix<f64> {
    let (mut colptr, mut rowval, mut nzval) = (vec![0], vec![], vec![]);
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            if m[(i, j)] != 0.0 && (!upper_only || i <= j) {
                rowval.push(i);
                nzval.push(m[(i, j)]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m.nrows(), m.ncols(), colptr, rowval, nzval)
}

/// Converts a condensed QP to the standard form with explicit L1 slacks.
pub fn standard(qp: &CondensedQp) -> Standard {
    let nz = qp.h.nrows();
    let soft: Vec<usize> = (0..qp.g.nrows())
        .filter(|&i| qp.row_weight[i].is_finite())
        .collect();
    let n = nz + soft.len();
    let mut p = DMatrix::zeros(n, n);
    p.view_mut((0, 0), (nz, nz)).copy_from(&qp.h);
    let mut q = vec![0.0; n];
    q[..nz].copy_from_slice(qp.f.as_slice());
    let m = qp.g.nrows() + soft.len();
    let mut a = DMatrix::zeros(m, n);
    a.view_mut((0, 0), (qp.g.nrows(), nz)).copy_from(&qp.g);
    let mut b = qp.hvec.as_slice().to_vec();
    for (t, &i) in soft.iter().enumerate() {
        a[(i, nz + t)] = -1.0;
        a[(qp.g.nrows() + t, nz + t)] = -1.0;
        q[nz + t] = qp.row_weight[i];
        b.push(0.0);
    }
    Standard {
        p: csc(&p, true),
        q,
        a: csc(&a, false),
        b,
    }
}

/// Clarabel settings: its defaults (`tolerance = None`), or gap and feasibility tolerances
/// set to `tolerance`.
pub fn clarabel_settings(tolerance: Option<f64>) -> DefaultSettings<f64> {
    let mut b = DefaultSettingsBuilder::default();
    b.verbose(false);
    if let Some(tol) = tolerance {
        b.tol_gap_abs(tol)
            .tol_gap_rel(tol)
            .tol_feas(tol)
            .tol_ktratio(tol.max(1e-10))
            .max_iter(400);
    }
    b.build().expect("valid Clarabel settings")
}

/// Tolerance of the reference solutions.
pub const REFERENCE_TOLERANCE: f64 = 1e-12;

/// Solves with Clarabel; returns `z` (the condensed variables) and whether it solved.
pub fn clarabel(std: &Standard, nz: usize, settings: DefaultSettings<f64>) -> (DVector<f64>, bool) {
    let cones = [NonnegativeConeT(std.b.len())];
    let mut solver = DefaultSolver::new(&std.p, &std.q, &std.a, &std.b, &cones, settings)
        .expect("valid problem data");
    solver.solve();
    let ok = matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    );
    (DVector::from_column_slice(&solver.solution.x[..nz]), ok)
}

/// OSQP on the same problems, set up once (the constraint matrix and Hessian do not change
/// between steps) and updated per QP with the new linear cost and bounds, warm-started from
/// the previous solution as OSQP is used in MPC.
#[cfg(feature = "osqp")]
pub struct Osqp {
    problem: osqp::Problem,
    nz: usize,
}

#[cfg(feature = "osqp")]
impl Osqp {
    /// OSQP's default settings (`eps = 1e-3`, no polishing), or tight ones (`eps = 1e-10`,
    /// polishing on, up to 100,000 iterations).
    pub fn new(first: &Standard, nz: usize, tight: bool) -> Self {
        let convert = |m: &CscMatrix<f64>| osqp::CscMatrix {
            nrows: m.m,
            ncols: m.n,
            indptr: m.colptr.clone().into(),
            indices: m.rowval.clone().into(),
            data: m.nzval.clone().into(),
        };
        let mut settings = osqp::Settings::default().verbose(false);
        if tight {
            settings = settings
                .eps_abs(1e-10)
                .eps_rel(1e-10)
                .polish(true)
                .max_iter(100_000);
        }
        let lower = vec![f64::NEG_INFINITY; first.b.len()];
        let problem = osqp::Problem::new(
            convert(&first.p),
            &first.q,
            convert(&first.a),
            &lower,
            &first.b,
            &settings,
        )
        .expect("valid OSQP problem");
        Osqp { problem, nz }
    }

    /// Solves a problem with the set-up matrices and new `q`, `b`; returns `z` and whether
    /// OSQP reported `Solved`.
    pub fn solve(&mut self, qp: &Standard) -> (DVector<f64>, bool) {
        self.problem.update_lin_cost(&qp.q);
        self.problem.update_upper_bound(&qp.b);
        let status = self.problem.solve();
        match status {
            osqp::Status::Solved(s) => (DVector::from_column_slice(&s.x()[..self.nz]), true),
            osqp::Status::SolvedInaccurate(s) | osqp::Status::MaxIterationsReached(s) => {
                (DVector::from_column_slice(&s.x()[..self.nz]), false)
            }
            _ => (DVector::from_element(self.nz, f64::NAN), false),
        }
    }
}
