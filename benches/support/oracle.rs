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

fn csc(m: &DMatrix<f64>, upper_only: bool) -> CscMatrix<f64> {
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

/// Clarabel settings: its defaults, or tight (1e-12) for a reference solution.
pub fn clarabel_settings(tight: bool) -> DefaultSettings<f64> {
    let mut b = DefaultSettingsBuilder::default();
    b.verbose(false);
    if tight {
        b.tol_gap_abs(1e-12)
            .tol_gap_rel(1e-12)
            .tol_feas(1e-12)
            .tol_ktratio(1e-10)
            .max_iter(400);
    }
    b.build().expect("valid Clarabel settings")
}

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
