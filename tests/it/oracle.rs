//! An independent oracle for the MPC formulation: the sparse problem, built from `A, B, Q, R`
//! and the bounds alone (never from colift's condensed matrices) and solved by Clarabel.
//!
//! ```text
//! variables  U_0..U_{N-1}, X_1..X_N, s_bk (one per soft bound b and step k = 1..N)
//! min  sum_{k=1..N} (X_k - X_ref)' Q_k (X_k - X_ref) + sum_{k=0..N-1} U_k' R U_k
//!        + sum_{b,k} (w_b s_bk + rho_b s_bk^2)          Q_k = Q, Q_N = P (Riccati) or Q
//! s.t. X_1 = A X + B U_0,  X_{k+1} = A X_k + B U_k      (zero cone)
//!      U_min <= U_k <= U_max                           (hard)
//!      lo_b - s_bk <= X_k[c_b] <= hi_b + s_bk, s_bk >= 0  (soft)
//!      lo_b <= X_k[c_b] <= hi_b                        (hard)
//! ```
//!
//! The cost has no factor 1/2 and includes the constant `sum_k X_ref' Q_k X_ref`, as colift's
//! [`CondensedQp::objective`] does, so the two optimal costs compare exactly. The Riccati
//! terminal weight `P` is computed here by the doubling algorithm, not by colift's `dare`.
//! A primal infeasibility verdict is checked from Clarabel's Farkas certificate `y`
//! (`A'y = 0`, `b'y < 0`, `y >= 0` on the inequalities) by this module, not taken on trust:
//! it must exclude every plan up to ten times a bound on the size of any feasible one.
//! Where an interior-point solution is near a degenerate vertex, it is polished on
//! Clarabel's active set and kept only if it passes its own KKT conditions.
//!
//! With an L1 weight only, colift gives each side of a soft bound its own multiplier box;
//! the one slack per step here costs the same, `w max(0, x - hi, lo - x)`, as `lo < hi`.

use crate::support::condensed::{clarabel_settings, csc};
use crate::support::Rng;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT, ZeroConeT,
};
use colift::control::{
    CondensedQp, Controller, InputBounds, Mpc, MpcSettings, Softness, StateBound, StepInfo,
    StepStatus, Terminal,
};
use colift::lti::DiscreteSs;
use colift::scenario::{builtin, ControllerSpec};
use nalgebra::{DMatrix, DVector};

/// The sparse MPC problem in Clarabel's form `min 1/2 w'Pw + q'w  s.t.  A w + s = b`,
/// `s` in `{0}^n_eq x R+^n_ineq`.
pub struct Sparse {
    p: CscMatrix<f64>,
    q: Vec<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
    n_eq: usize,
    nu: usize,
    /// The cost `1/2 w'Pw + q'w + constant` (dense copies, to evaluate it at a solution).
    p_dense: DMatrix<f64>,
    constant: f64,
    /// A bound on `||w||_1` that some point of the problem meets if any point is feasible.
    plan_bound: f64,
}

/// An optimal solution of the sparse problem.
#[derive(Debug, Clone, PartialEq)]
pub struct Optimum {
    /// The first input `U_0`.
    pub u0: Vec<f64>,
    /// The cost at the solution.
    pub cost: f64,
    /// A lower bound on the optimal cost (Clarabel's dual objective; `cost` once polished).
    pub dual_cost: f64,
    /// Primal variables `w`, dual variables `z` and slacks `s` (`A w + s = b`).
    w: Vec<f64>,
    z: Vec<f64>,
    s: Vec<f64>,
}

/// What the oracle concludes.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Solved to Clarabel's tolerances.
    Optimal(Optimum),
    /// Primal infeasible, with a verified Farkas certificate: no feasible point has
    /// `||w||_1 < radius` (see [`Sparse::farkas_radius`]), while every feasible point would
    /// have one with `||w||_1 <= plan_bound` (see [`Sparse::new`]); `margin` is their ratio,
    /// a proof of infeasibility when above 1.
    Infeasible { margin: f64 },
    /// Anything else (the oracle could not decide).
    Undecided(SolverStatus),
}

/// The infinite-horizon cost-to-go `P` of `(A, B, Q, R)` by the structure-preserving doubling
/// algorithm: `A_0 = A, G_0 = B R^-1 B', H_0 = Q`, `A+ = A W^-1 A, G+ = G + A W^-1 G A',
/// H+ = H + A' H W^-1 A` with `W = I + G H`; `H -> P` quadratically. Independent of
/// colift's `dare`.
pub fn doubling_p(sys: &DiscreteSs, q: &DMatrix<f64>, r: &DMatrix<f64>) -> DMatrix<f64> {
    let n = sys.a.nrows();
    let rinv = r.clone().try_inverse().expect("R is positive definite");
    let (mut a, mut g, mut h) = (sys.a.clone(), &sys.b * rinv * sys.b.transpose(), q.clone());
    for _ in 0..80 {
        let w = (DMatrix::identity(n, n) + &g * &h)
            .lu()
            .try_inverse()
            .expect("I + GH is invertible");
        let wa = &w * &a;
        let h_next = &h + a.transpose() * &h * &wa;
        let g_next = &g + &a * &w * &g * a.transpose();
        a = &a * &wa;
        let change = (&h_next - &h).amax();
        h = (&h_next + h_next.transpose()) * 0.5;
        g = (&g_next + g_next.transpose()) * 0.5;
        if change <= 1e-15 * h.amax() {
            return h;
        }
    }
    panic!("doubling did not converge")
}

struct Triplets {
    i: Vec<usize>,
    j: Vec<usize>,
    v: Vec<f64>,
}

impl Triplets {
    fn push(&mut self, i: usize, j: usize, v: f64) {
        if v != 0.0 {
            self.i.push(i);
            self.j.push(j);
            self.v.push(v);
        }
    }
}

impl Sparse {
    /// The MPC problem of `settings` on `sys` with input `bounds`, from state `x` with
    /// reference `x_ref` held over the horizon; `all_hard` makes every state bound hard.
    pub fn new(
        sys: &DiscreteSs,
        bounds: &InputBounds,
        settings: &MpcSettings,
        x: &[f64],
        x_ref: &[f64],
        all_hard: bool,
    ) -> Self {
        let (nx, nu, n) = (sys.a.nrows(), sys.b.ncols(), settings.horizon);
        let q = DMatrix::from_diagonal(&DVector::from_column_slice(&settings.q));
        let r = DMatrix::from_diagonal(&DVector::from_column_slice(&settings.r));
        let qn = match settings.terminal {
            Terminal::None => q.clone(),
            Terminal::Riccati => doubling_p(sys, &q, &r),
        };
        let softness = |b: &StateBound| if all_hard { Softness::Hard } else { b.softness };
        let n_soft = settings
            .state_bounds
            .iter()
            .filter(|b| softness(b) != Softness::Hard)
            .count();
        let (u_at, x_at) = (|k: usize| k * nu, |k: usize| n * nu + (k - 1) * nx);
        let s_at = n * (nu + nx);
        let nw = s_at + n_soft * n;
        let xr = DVector::from_column_slice(x_ref);
        // Cost.
        let mut p = DMatrix::zeros(nw, nw);
        let mut qv = vec![0.0; nw];
        let mut constant = 0.0;
        for k in 0..n {
            p.view_mut((u_at(k), u_at(k)), (nu, nu))
                .copy_from(&(&r * 2.0));
        }
        for k in 1..=n {
            let qk = if k == n { &qn } else { &q };
            p.view_mut((x_at(k), x_at(k)), (nx, nx))
                .copy_from(&(qk * 2.0));
            let lin = qk * &xr * -2.0;
            qv[x_at(k)..x_at(k) + nx].copy_from_slice(lin.as_slice());
            constant += xr.dot(&(qk * &xr));
        }
        // Dynamics: X_{k+1} - A X_k - B U_k = 0 (X_0 = x on the right-hand side).
        let mut t = Triplets {
            i: vec![],
            j: vec![],
            v: vec![],
        };
        let mut b = vec![0.0; n * nx];
        let ax = &sys.a * DVector::from_column_slice(x);
        b[..nx].copy_from_slice(ax.as_slice());
        for k in 0..n {
            for i in 0..nx {
                let row = k * nx + i;
                t.push(row, x_at(k + 1) + i, 1.0);
                for j in 0..nu {
                    t.push(row, u_at(k) + j, -sys.b[(i, j)]);
                }
                if k >= 1 {
                    for j in 0..nx {
                        t.push(row, x_at(k) + j, -sys.a[(i, j)]);
                    }
                }
            }
        }
        let n_eq = b.len();
        // Inequalities `row . w <= b`.
        let mut row = n_eq;
        let mut ineq = |t: &mut Triplets, b: &mut Vec<f64>, entries: &[(usize, f64)], rhs: f64| {
            for &(j, v) in entries {
                t.push(row, j, v);
            }
            b.push(rhs);
            row += 1;
        };
        for k in 0..n {
            for j in 0..nu {
                ineq(&mut t, &mut b, &[(u_at(k) + j, 1.0)], bounds.upper[j]);
                ineq(&mut t, &mut b, &[(u_at(k) + j, -1.0)], -bounds.lower[j]);
            }
        }
        let mut slack = s_at;
        for sb in &settings.state_bounds {
            for k in 1..=n {
                let xc = x_at(k) + sb.index;
                match softness(sb) {
                    Softness::Hard => {
                        ineq(&mut t, &mut b, &[(xc, 1.0)], sb.upper);
                        ineq(&mut t, &mut b, &[(xc, -1.0)], -sb.lower);
                    }
                    Softness::Soft { l1, quadratic } => {
                        ineq(&mut t, &mut b, &[(xc, 1.0), (slack, -1.0)], sb.upper);
                        ineq(&mut t, &mut b, &[(xc, -1.0), (slack, -1.0)], -sb.lower);
                        ineq(&mut t, &mut b, &[(slack, -1.0)], 0.0);
                        p[(slack, slack)] = 2.0 * quadratic;
                        qv[slack] = l1;
                        slack += 1;
                    }
                }
            }
        }
        // If any point is feasible, so is the one with the smallest slacks `s_bk = max(0,
        // violation)`, whose inputs lie in the box: `||U_k||_1 <= sum_j umax_j`,
        // `||X_k||_1 <= ||A^k x||_1 + sum_{d<k} sum_{ij} |A^d B|_ij umax_j`, and
        // `s_bk <= ||X_k||_1 + max(|lo_b|, |hi_b|)`.
        let umax: Vec<f64> = (0..nu)
            .map(|j| bounds.lower[j].abs().max(bounds.upper[j].abs()))
            .collect();
        let (mut akx, mut adb) = (DVector::from_column_slice(x), sys.b.clone());
        let (mut reach, mut states) = (0.0, 0.0);
        for _ in 1..=n {
            akx = &sys.a * akx;
            reach += (0..nx)
                .map(|i| (0..nu).map(|j| adb[(i, j)].abs() * umax[j]).sum::<f64>())
                .sum::<f64>();
            adb = &sys.a * adb;
            states += akx.abs().sum() + reach;
        }
        let widest = settings
            .state_bounds
            .iter()
            .fold(0.0f64, |m, sb| m.max(sb.lower.abs()).max(sb.upper.abs()));
        let plan_bound = n as f64 * umax.iter().sum::<f64>()
            + states
            + n_soft as f64 * (states + n as f64 * widest);
        let m = b.len();
        Sparse {
            p: csc(&p, true),
            q: qv,
            a: CscMatrix::new_from_triplets(m, nw, t.i, t.j, t.v),
            b,
            n_eq,
            nu,
            p_dense: p,
            constant,
            plan_bound,
        }
    }

    /// The cost at `w`: `1/2 w'Pw + q'w + constant`, which is the MPC cost above.
    pub fn cost(&self, w: &[f64]) -> f64 {
        let w = DVector::from_column_slice(w);
        0.5 * w.dot(&(&self.p_dense * &w))
            + DVector::from_column_slice(&self.q).dot(&w)
            + self.constant
    }

    /// `A'y`.
    fn at_times(&self, y: &[f64]) -> Vec<f64> {
        let a = &self.a;
        (0..a.n)
            .map(|j| {
                (a.colptr[j]..a.colptr[j + 1])
                    .map(|k| a.nzval[k] * y[a.rowval[k]])
                    .sum()
            })
            .collect()
    }

    /// Solves with Clarabel at tight tolerances (gap and feasibility 1e-12); if that ends
    /// undecided (Clarabel can stall on a numerical error near an infeasible problem at these
    /// tolerances), again at its defaults. An infeasibility verdict is sound either way: its
    /// certificate is verified by [`Sparse::farkas_radius`], not taken from the status.
    pub fn solve(&self) -> Verdict {
        match self.solve_with(true) {
            Verdict::Undecided(_) => self.solve_with(false),
            verdict => verdict,
        }
    }

    fn solve_with(&self, tight: bool) -> Verdict {
        let settings = clarabel_settings(tight.then_some(1e-12));
        let cones: [SupportedConeT<f64>; 2] = [
            ZeroConeT(self.n_eq),
            NonnegativeConeT(self.b.len() - self.n_eq),
        ];
        let mut solver = DefaultSolver::new(&self.p, &self.q, &self.a, &self.b, &cones, settings)
            .expect("valid problem data");
        solver.solve();
        let sol = &solver.solution;
        match sol.status {
            SolverStatus::Solved => Verdict::Optimal(Optimum {
                u0: sol.x[..self.nu].to_vec(),
                cost: self.cost(&sol.x),
                dual_cost: sol.obj_val_dual + self.constant,
                w: sol.x.clone(),
                z: sol.z.clone(),
                s: sol.s.clone(),
            }),
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                Verdict::Infeasible {
                    margin: self.farkas_radius(&sol.z) / self.plan_bound,
                }
            }
            other => Verdict::Undecided(other),
        }
    }

    /// Polishes an interior-point solution to a vertex-exact one, verified here: the rows
    /// Clarabel found active (`z_i > s_i`) are made equalities with the dynamics, the KKT
    /// system `[P A_E'; A_E 0] [w; y] = [-q; b_E]` is solved by LU, and the result is kept
    /// only if it is an optimum by its own conditions: the linear solve's residual, every
    /// other row satisfied and every active row's multiplier `y_i >= 0`, all to 1e-11 of
    /// their scale. Near-degenerate problems leave an interior-point solution up to 1e-7
    /// away in weakly determined directions; a polished one is exact to round-off.
    pub fn polish(&self, raw: &Optimum) -> Option<Optimum> {
        let (n, m) = (self.a.n, self.a.m);
        let mut a = DMatrix::zeros(m, n);
        for j in 0..n {
            for k in self.a.colptr[j]..self.a.colptr[j + 1] {
                a[(self.a.rowval[k], j)] = self.a.nzval[k];
            }
        }
        let rows: Vec<usize> = (0..m)
            .filter(|&i| i < self.n_eq || raw.z[i] > raw.s[i])
            .collect();
        let ne = rows.len();
        let mut kkt = DMatrix::zeros(n + ne, n + ne);
        kkt.view_mut((0, 0), (n, n)).copy_from(&self.p_dense);
        let mut rhs = DVector::zeros(n + ne);
        for j in 0..n {
            rhs[j] = -self.q[j];
        }
        for (e, &i) in rows.iter().enumerate() {
            for j in 0..n {
                kkt[(n + e, j)] = a[(i, j)];
                kkt[(j, n + e)] = a[(i, j)];
            }
            rhs[n + e] = self.b[i];
        }
        let sol = kkt.clone().lu().solve(&rhs)?;
        let scale = 1.0 + rhs.amax() + sol.amax();
        if (&kkt * &sol - &rhs).amax() > 1e-11 * scale {
            return None;
        }
        let w = sol.rows(0, n).into_owned();
        let slack = DVector::from_column_slice(&self.b) - &a * &w;
        let feasible = (self.n_eq..m).all(|i| slack[i] >= -1e-11 * scale);
        let dual_ok = rows
            .iter()
            .enumerate()
            .all(|(e, &i)| i < self.n_eq || sol[n + e] >= -1e-11 * scale);
        if !(feasible && dual_ok) {
            return None;
        }
        let cost = self.cost(w.as_slice());
        Some(Optimum {
            u0: w.as_slice()[..self.nu].to_vec(),
            cost,
            dual_cost: cost,
            w: w.as_slice().to_vec(),
            z: raw.z.clone(),
            s: slack.as_slice().to_vec(),
        })
    }

    /// What a Farkas certificate `y` proves. With `y` clipped to `y >= 0` on the
    /// inequalities and `r = A'y`: every feasible `w` has `A w <= b` row-wise (equal on the
    /// dynamics), so `b'y >= y'A w = r'w >= -||r||_inf ||w||_1`. Hence no feasible point has
    /// `||w||_1 < -b'y / ||r||_inf` (the returned radius; 0 when `b'y >= 0`: no proof).
    pub fn farkas_radius(&self, y: &[f64]) -> f64 {
        let y: Vec<f64> = y
            .iter()
            .enumerate()
            .map(|(i, &v)| if i < self.n_eq { v } else { v.max(0.0) })
            .collect();
        let by: f64 = y.iter().zip(&self.b).map(|(a, b)| a * b).sum();
        let r = self.at_times(&y).iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if by >= 0.0 {
            0.0
        } else {
            -by / r
        }
    }
}

/// A certificate of optimality of `(z, lambda)` for a condensed QP that does not take `z`'s
/// derivation on trust. Weak duality: for any `z` satisfying the hard rows and any `lambda`
/// with `0 <= lambda_i <= w_i`, the primal cost with the L1 penalty,
/// `P(z) = 1/2 z'Hz + f'z + sum_soft w_i max(0, G_i z - h_i) + c`, is at least the dual
/// cost `D(lambda) = -1/2 (f + G'lambda)' H^-1 (f + G'lambda) - h'lambda + c`, with equality
/// if and only if both are optimal. `D` is evaluated here with its own factorization of `H`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Certificate {
    /// `||H z + f + G'lambda||_inf / (1 + ||Hz|| + ||f|| + ||G'lambda||)` at the given `z`.
    pub stationarity: f64,
    /// Largest hard-row violation `max(0, G_i z - h_i)`, over `1 + ||h||_inf`.
    pub primal: f64,
    /// Largest distance of a multiplier outside `[0, w_i]`, over `1 + max finite w`.
    pub dual: f64,
    /// `(P(z) - D(lambda)) / (1 + |P(z)|)` (>= 0 up to round-off when feasible).
    pub gap: f64,
}

impl Certificate {
    /// The largest residual (the gap by its absolute value).
    pub fn max(&self) -> f64 {
        self.stationarity
            .max(self.primal)
            .max(self.dual)
            .max(self.gap.abs())
    }
}

/// The certificate of `(z, lambda)` for `qp`.
pub fn certify(qp: &CondensedQp, z: &DVector<f64>, lambda: &DVector<f64>) -> Certificate {
    let hz = &qp.h * z;
    let gl = qp.g.transpose() * lambda;
    let stationarity = (&hz + &qp.f + &gl).amax() / (1.0 + hz.amax() + qp.f.amax() + gl.amax());
    let row = &qp.g * z - &qp.hvec;
    let (mut primal, mut penalty, mut dual, mut wmax) = (0.0f64, 0.0, 0.0f64, 0.0f64);
    for i in 0..row.len() {
        let w = qp.row_weight[i];
        if w.is_finite() {
            penalty += w * row[i].max(0.0);
            dual = dual.max(lambda[i] - w);
            wmax = wmax.max(w);
        } else {
            primal = primal.max(row[i]);
        }
        dual = dual.max(-lambda[i]);
    }
    let p_cost = 0.5 * z.dot(&hz) + qp.f.dot(z) + penalty + qp.constant;
    let rhs = &qp.f + &gl;
    let hinv_rhs =
        qp.h.clone()
            .cholesky()
            .expect("H is positive definite")
            .solve(&rhs);
    let d_cost = -0.5 * rhs.dot(&hinv_rhs) - qp.hvec.dot(lambda) + qp.constant;
    Certificate {
        stationarity,
        primal: primal / (1.0 + qp.hvec.amax()),
        dual: dual / (1.0 + wmax),
        gap: (p_cost - d_cost) / (1.0 + p_cost.abs()),
    }
}

/// Worst agreement over a class of problems.
#[derive(Debug, Default, Clone, Copy)]
pub struct Agreement {
    /// Problems compared.
    pub solved: usize,
    /// `max |U_0 - U_0^oracle|_inf` (absolute, in the inputs' units).
    pub u0: f64,
    /// `max |J - J^oracle| / max(1, |J^oracle|)`.
    pub cost: f64,
    /// Infeasible steps confirmed by a certificate.
    pub infeasible: usize,
    /// Smallest certified infeasibility margin (radius over plan bound, see [`Verdict`]).
    pub margin: f64,
    /// Steps with an active input bound in the oracle's `U_0`.
    pub input_active: usize,
    /// Steps where the oracle's plan violates a soft bound.
    pub soft_active: usize,
    /// Steps on which the interior-point solution needed polishing to meet the tolerances.
    pub polished: usize,
}

/// `|U_0 - U_0^oracle|` allowed, absolute (the README claims U exact to 1e-8 on fig5). The
/// worst seen: 7e-10 on the study's runs and random study states, 3e-10 on random systems,
/// against the polished oracle (raw Clarabel at 1e-12 reaches only 6e-9 on some steps).
pub const U0_TOLERANCE: f64 = 1e-8;
/// Relative cost difference allowed: the README's "cost to 1e-8" (the worst seen is 1.1e-9,
/// on a random system with a hard and a quadratic soft bound; Clarabel's own primal-dual gap there is 1e-13).
pub const COST_TOLERANCE: f64 = 1e-8;
/// Smallest margin a certificate must have: 10, so that round-off in `b'y` and `A'y`
/// cannot make the proof.
pub const MARGIN: f64 = 10.0;

impl Agreement {
    /// Compares one colift step (already taken on `mpc` at `x`, `x_ref`, reporting `info`
    /// and input `u`) with the oracle on the same problem; panics with `what` on a mismatch.
    pub fn check(
        &mut self,
        what: &str,
        mpc: &Mpc,
        sys: &DiscreteSs,
        bounds: &InputBounds,
        (x, x_ref): (&[f64], &[f64]),
        (info, u): (&StepInfo, &[f64]),
    ) {
        let s = mpc.settings().expect("built from MpcSettings");
        let oracle = Sparse::new(sys, bounds, s, x, x_ref, false);
        match oracle.solve() {
            Verdict::Optimal(raw) => {
                assert_eq!(
                    info.status,
                    StepStatus::Solved,
                    "{what}: Clarabel solves the problem (cost {}), colift says {:?}",
                    raw.cost,
                    info.status
                );
                let (z, _) = mpc.last_solution(x, x_ref);
                let qp = mpc.qp(x, x_ref);
                // colift poses a hard state bound as an exact L1 penalty of large weight; its
                // round-off violation (1e-15) times that weight (1e6) is not a cost of the
                // plan: leave it out and require the violation itself to be round-off.
                let soft_weights: Vec<f64> = s
                    .state_bounds
                    .iter()
                    .filter_map(|b| match b.softness {
                        Softness::Soft { l1, .. } => Some(l1),
                        Softness::Hard => None,
                    })
                    .collect();
                let row = &qp.g * &z - &qp.hvec;
                let (mut hard_penalty, mut hard_violation) = (0.0, 0.0f64);
                for (i, &w) in qp.row_weight.iter().enumerate() {
                    if w.is_finite() && !soft_weights.contains(&w) {
                        hard_penalty += w * row[i].max(0.0);
                        hard_violation = hard_violation.max(row[i]);
                    }
                }
                assert!(
                    hard_violation <= 1e-9 * (1.0 + qp.hvec.amax()),
                    "{what}: a hard bound violated by {hard_violation:e} on a feasible step"
                );
                let ours = qp.objective(&z) - hard_penalty;
                let gaps = |o: &Optimum| {
                    let du = u
                        .iter()
                        .zip(&o.u0)
                        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                    (du, (ours - o.cost).abs() / o.cost.abs().max(1.0))
                };
                let (mut du, mut dc) = gaps(&raw);
                let mut best = raw.clone();
                // Polished when within ten times the tolerance (a raw interior-point U_0
                // reaches 6e-9 on near-degenerate steps).
                if du > 0.1 * U0_TOLERANCE || dc > 0.1 * COST_TOLERANCE {
                    if let Some(p) = oracle.polish(&raw) {
                        (du, dc) = gaps(&p);
                        self.polished += 1;
                        best = p;
                    }
                }
                let Optimum {
                    u0,
                    cost,
                    dual_cost,
                    ..
                } = &best;
                assert!(
                    du <= U0_TOLERANCE && dc <= COST_TOLERANCE,
                    "{what}: U0 {u:?} vs oracle {u0:?} ({du:e}), cost {ours} vs {cost} ({dc:e}); raw Clarabel U0 {:?}",
                    raw.u0
                );
                // Weak duality: no cost below the oracle's dual bound.
                assert!(ours >= dual_cost - COST_TOLERANCE * cost.abs().max(1.0));
                let at_bound = u0.iter().enumerate().any(|(j, v)| {
                    (v - bounds.lower[j]).abs() < 1e-6 || (v - bounds.upper[j]).abs() < 1e-6
                });
                self.solved += 1;
                self.u0 = self.u0.max(du);
                self.cost = self.cost.max(dc);
                self.input_active += usize::from(at_bound);
                self.soft_active += usize::from(info.predicted_violation > 1e-6);
            }
            Verdict::Infeasible { margin } => {
                assert_eq!(
                    info.status,
                    StepStatus::Infeasible,
                    "{what}: Clarabel certifies infeasibility (margin {margin:e})"
                );
                self.confirm(what, margin);
            }
            Verdict::Undecided(status) => panic!("{what}: Clarabel ends {status:?}"),
        }
    }

    /// Counts a certified infeasible step; panics with `what` if the margin is too small.
    pub fn confirm(&mut self, what: &str, margin: f64) {
        assert!(
            margin >= MARGIN,
            "{what}: certificate margin only {margin:e}"
        );
        self.margin = if self.infeasible == 0 {
            margin
        } else {
            self.margin.min(margin)
        };
        self.infeasible += 1;
    }
}

/// `A = V blockdiag(r_i rot(theta_i)) V^-1` with chosen pole radii `r_i` (complex pairs as
/// 2x2 blocks), so the class (stable or not) is known without an eigenvalue routine.
fn random_system(rng: &mut Rng, nx: usize, nu: usize, unstable: bool) -> DiscreteSs {
    let mut d = DMatrix::zeros(nx, nx);
    let mut i = 0;
    while i < nx {
        let radius = if unstable && i == 0 {
            rng.range(1.02, 1.25)
        } else if unstable {
            rng.range(0.3, 1.25)
        } else {
            rng.range(0.3, 0.97)
        };
        if i + 1 < nx && rng.unit() < 0.5 {
            let th = rng.range(0.1, 2.5);
            d[(i, i)] = radius * th.cos();
            d[(i, i + 1)] = -radius * th.sin();
            d[(i + 1, i)] = radius * th.sin();
            d[(i + 1, i + 1)] = radius * th.cos();
            i += 2;
        } else {
            d[(i, i)] = if rng.unit() < 0.2 { -radius } else { radius };
            i += 1;
        }
    }
    let v = DMatrix::from_fn(nx, nx, |r, c| {
        rng.range(-0.5, 0.5) + if r == c { 1.5 } else { 0.0 }
    });
    let vinv = v.clone().try_inverse().expect("V is diagonally dominant");
    let b = DMatrix::from_fn(nx, nu, |_, _| rng.range(-1.0, 1.0));
    DiscreteSs::new(&v * d * vinv, b, 1.0).expect("finite matrices")
}

/// Which state bounds a random problem has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Bounds {
    None,
    Soft,
    Hard,
    Mixed,
}

fn random_problem(
    rng: &mut Rng,
    unstable: bool,
    kind: Bounds,
) -> (DiscreteSs, InputBounds, MpcSettings) {
    let nx = rng.int(2, 6);
    let nu = rng.int(1, nx.min(3));
    let sys = random_system(rng, nx, nu, unstable);
    let bounds = InputBounds {
        lower: (0..nu).map(|_| -rng.range(0.3, 3.0)).collect(),
        upper: (0..nu).map(|_| rng.range(0.3, 3.0)).collect(),
    };
    let riccati = rng.unit() < 0.3;
    let q: Vec<f64> = (0..nx)
        .map(|_| {
            if !riccati && rng.unit() < 0.15 {
                0.0
            } else {
                rng.log(0.1, 10.0)
            }
        })
        .collect();
    let r: Vec<f64> = (0..nu).map(|_| rng.log(1e-3, 1.0)).collect();
    let n_bounds = match kind {
        Bounds::None => 0,
        Bounds::Soft | Bounds::Hard => rng.int(1, 2),
        Bounds::Mixed => 2,
    };
    let state_bounds = (0..n_bounds)
        .map(|i| {
            let hard = kind == Bounds::Hard || (kind == Bounds::Mixed && i == 0);
            StateBound {
                index: rng.int(0, nx - 1),
                lower: -rng.range(0.2, 2.0),
                upper: rng.range(0.2, 2.0),
                softness: if hard {
                    Softness::Hard
                } else {
                    Softness::Soft {
                        l1: rng.log(0.5, 1e3),
                        quadratic: if rng.unit() < 0.5 {
                            0.0
                        } else {
                            rng.log(0.1, 100.0)
                        },
                    }
                },
            }
        })
        .collect();
    // The Riccati terminal weight only where the DARE is well conditioned, |P| <= 1e4 |Q|:
    // a nearly uncontrollable unstable mode (seen: two poles at 1.0934 and 1.0938, one
    // input, |P| = 1.6e7) costs colift's `dare` and the doubling up to 8 digits of P, and the
    // comparison would measure the DARE, not the MPC (the DARE has its own tests).
    let riccati = riccati && {
        let qm = DMatrix::from_diagonal(&DVector::from_column_slice(&q));
        let rm = DMatrix::from_diagonal(&DVector::from_column_slice(&r));
        doubling_p(&sys, &qm, &rm).amax() <= 1e4 * qm.amax()
    };
    let settings = MpcSettings {
        horizon: rng.int(1, 30),
        q,
        r,
        terminal: if riccati {
            Terminal::Riccati
        } else {
            Terminal::None
        },
        state_bounds,
        qp: Default::default(),
        check_hard_feasibility: false,
    };
    (sys, bounds, settings)
}

#[test]
fn the_doubling_terminal_weight_solves_the_riccati_equation() {
    let mut rng = Rng(5);
    for unstable in [false, true] {
        for _ in 0..20 {
            let (sys, _, s) = random_problem(&mut rng, unstable, Bounds::None);
            let q = DMatrix::from_diagonal(&DVector::from_column_slice(&s.q));
            let r = DMatrix::from_diagonal(&DVector::from_column_slice(&s.r));
            let p = doubling_p(&sys, &q, &r);
            let (a, b) = (&sys.a, &sys.b);
            let s_inv = (&r + b.transpose() * &p * b).try_inverse().unwrap();
            let k = &s_inv * b.transpose() * &p * a;
            let res = a.transpose() * &p * a - &p - a.transpose() * &p * b * &k + &q;
            assert!(res.amax() <= 1e-9 * p.amax(), "residual {}", res.amax());
            // Stabilizing: the closed loop's poles inside the unit circle.
            let acl = a - b * &k;
            let radius = acl
                .complex_eigenvalues()
                .iter()
                .fold(0.0f64, |m, l| m.max(l.norm()));
            assert!(radius < 1.0, "closed-loop spectral radius {radius}");
        }
    }
}

#[test]
fn sparse_oracle_agrees_on_random_systems() {
    let mut rng = Rng(2026);
    let mut table = std::collections::BTreeMap::new();
    let (mut most_iterations, mut over_cap) = (0, 0);
    for trial in 0..160 {
        let unstable = trial % 2 == 1;
        let kind = [Bounds::None, Bounds::Soft, Bounds::Hard, Bounds::Mixed][(trial / 2) % 4];
        let (sys, bounds, mut settings) = random_problem(&mut rng, unstable, kind);
        // The formulation is under test here, not the iteration budget (see
        // `random_problems_solve_within_the_default_iteration_cap`).
        settings.qp.max_iterations = 20_000;
        let mut mpc = Mpc::new("random", &sys, &bounds, settings.clone())
            .unwrap_or_else(|e| panic!("trial {trial}: {e} for {settings:?}"));
        let nx = sys.a.nrows();
        let agree: &mut Agreement = table
            .entry((if unstable { "unstable" } else { "stable" }, kind))
            .or_default();
        let mut u = vec![0.0; bounds.lower.len()];
        for state in 0..3 {
            let x: Vec<f64> = (0..nx).map(|_| rng.range(-2.0, 2.0)).collect();
            let x_ref: Vec<f64> = (0..nx)
                .map(|_| {
                    if rng.unit() < 0.5 {
                        0.0
                    } else {
                        rng.range(-0.5, 0.5)
                    }
                })
                .collect();
            if state == 0 {
                mpc.reset();
            }
            let info = mpc.step(&x, &x_ref, &mut u);
            most_iterations = most_iterations.max(info.iterations);
            over_cap += usize::from(info.iterations > 200);
            agree.check(
                &format!("trial {trial} state {state} ({settings:?})"),
                &mpc,
                &sys,
                &bounds,
                (&x, &x_ref),
                (&info, &u),
            );
        }
    }
    eprintln!("random systems (class: agreement): {table:#?}");
    eprintln!("most QP iterations {most_iterations}, steps over 200: {over_cap}");
    let total = |f: fn(&Agreement) -> usize| table.values().map(f).sum::<usize>();
    assert!(
        total(|a| a.input_active) > 50,
        "input bounds must be active often"
    );
    assert!(
        total(|a| a.soft_active) > 20,
        "soft bounds must be violated often"
    );
    assert!(
        total(|a| a.infeasible) > 10,
        "hard problems must include infeasible ones"
    );
    assert!(total(|a| a.solved) > 300);
}

/// An MPC whose every step is compared with the oracle (and whose hard-feasibility reports,
/// when it makes them, are checked against the all-hard sparse problem).
struct Checked<'a> {
    name: String,
    mpc: Mpc,
    sys: &'a DiscreteSs,
    bounds: &'a InputBounds,
    agree: Agreement,
    hard: Agreement,
    step: usize,
    /// Compare every `every`-th step.
    every: usize,
}

impl Controller for Checked<'_> {
    fn label(&self) -> &str {
        "checked"
    }
    fn reset(&mut self) {
        self.mpc.reset();
    }
    fn step(&mut self, x: &[f64], x_ref: &[f64], u: &mut [f64]) -> StepInfo {
        let info = self.mpc.step(x, x_ref, u);
        let what = format!("{} step {}", self.name, self.step);
        self.step += 1;
        if (self.step - 1) % self.every != 0 {
            return info;
        }
        self.agree.check(
            &what,
            &self.mpc,
            self.sys,
            self.bounds,
            (x, x_ref),
            (&info, u),
        );
        // A step whose soft plan meets the bounds is hard-feasible by that plan: only the
        // reports of a second (hard) solve are checked.
        if let (Some(feasible), true) = (info.hard_feasible, info.predicted_violation > 1e-9) {
            let hard = Sparse::new(
                self.sys,
                self.bounds,
                self.mpc.settings().unwrap(),
                x,
                x_ref,
                true,
            );
            match (feasible, hard.solve()) {
                (true, Verdict::Optimal(_)) => self.hard.solved += 1,
                (false, Verdict::Infeasible { margin }) => self.hard.confirm(&what, margin),
                (said, verdict) => {
                    panic!("{what}: colift says hard-feasible = {said}, Clarabel {verdict:?}")
                }
            }
        }
        info
    }
}

/// The study's MPC runs (colift's own fig3 and fig5, on the scenario's plant), with the
/// ball bound as the study has it (soft) or `variant`.
fn study_runs(
    variant: &str,
    figures: &[&str],
    every: usize,
    edit: impl Fn(&mut MpcSettings),
) -> Vec<(String, Agreement, Agreement)> {
    figures
        .iter()
        .map(|name| {
            let sc = builtin(name).unwrap();
            let name = *name;
            let design = sc.design(sc.ts).unwrap();
            let mut settings = sc
                .runs
                .iter()
                .find_map(|r| match &r.controller {
                    ControllerSpec::Mpc(s) => Some(s.clone()),
                    ControllerSpec::Lqr { .. }
                    | ControllerSpec::SparseMpc(_)
                    | ControllerSpec::Dmpc(_) => None,
                })
                .expect("the study's figures have an MPC run");
            edit(&mut settings);
            let mut c = Checked {
                name: format!("{name} {variant}"),
                mpc: Mpc::new("mpc", &design.discrete, &sc.input_bounds, settings).unwrap(),
                sys: &design.discrete,
                bounds: &sc.input_bounds,
                agree: Agreement::default(),
                hard: Agreement::default(),
                step: 0,
                every,
            };
            let run = sc.run_one(&mut c, &mut |_| {}).unwrap();
            if let Some(why) = &run.stopped {
                eprintln!("{} stopped after {} steps: {why}", c.name, c.step);
            } else {
                assert_eq!(c.step, (sc.duration / sc.ts).round() as usize);
            }
            (c.name, c.agree, c.hard)
        })
        .collect()
}

#[test]
fn sparse_oracle_agrees_on_the_study_runs() {
    // Every step of the study's runs; every sixth of two variants (for test time).
    let both = ["fig3", "fig5"];
    let mut all = study_runs("soft (the study's)", &both, 1, |s| {
        s.check_hard_feasibility = true
    });
    all.extend(study_runs("soft, quadratic 10", &both, 6, |s| {
        s.state_bounds[0].softness = Softness::Soft {
            l1: 100.0,
            quadratic: 10.0,
        }
    }));
    all.extend(study_runs("hard at 1.5 m", &both, 6, |s| {
        s.state_bounds[0].lower = -1.5;
        s.state_bounds[0].upper = 1.5;
        s.state_bounds[0].softness = Softness::Hard;
    }));
    eprintln!("study runs (agreement, hard-feasibility reports): {all:#?}");
    for (name, agree, _) in &all {
        assert!(agree.solved >= 25, "{name}: {agree:?}");
    }
    // The study's soft ball bound is active on fig3 and fig5, and the hard problem is
    // infeasible on some of those steps, each certified.
    assert!(all[0].1.soft_active > 0 && all[1].1.soft_active > 0);
    assert!(all[0].2.infeasible > 0, "{:?}", all[0].2);
}

/// fig3 with the ball bound hard at 1 m: from the study's start no admissible input keeps
/// `|x| <= 1` over the horizon, and the closed loop (on colift's fallback inputs) never gets
/// back to a feasible state. Every step is `Infeasible` in colift, and every third (for test
/// time) is checked to have a verified certificate of Clarabel's (a step Clarabel solved
/// would have to match instead).
#[test]
fn infeasible_steps_have_clarabel_certificates() {
    let runs = study_runs("hard at 1 m", &["fig3"], 3, |s| {
        s.state_bounds[0].softness = Softness::Hard
    });
    eprintln!("hard at 1 m (agreement): {runs:#?}");
    let agree = &runs[0].1;
    assert_eq!(agree.infeasible, 50, "{agree:?}");
    assert!(agree.margin >= MARGIN);
}

/// Two random problems (found by this module's generator) on which colift's QP stopped at
/// its former fixed 200-iteration cap (the budget now scales with the free-set rank): a 3-state, 1-input problem at N = 23 that needs 209
/// iterations, and a 4-state, 3-input one at N = 20 (hard and soft bounds) whose warm and
/// cold solves both stop at the cap, returning an input 0.31 away from the least-violating
/// plan that 281 iterations find (then `Infeasible`, as Clarabel certifies).
#[test]
fn random_problems_solve_within_the_default_iteration_cap() {
    let soft = |l1, quadratic| Softness::Soft { l1, quadratic };
    let bound = |index, lower, upper, softness| StateBound {
        index,
        lower,
        upper,
        softness,
    };
    let cases = [
        (
            DMatrix::from_column_slice(
                3,
                3,
                &[
                    -0.7774243429749957,
                    1.3812061554034842,
                    0.2795399672898241,
                    -0.45167030511514555,
                    -0.3996994459670953,
                    0.35292237004942917,
                    -0.26852617502500215,
                    0.0702327632133878,
                    0.4561302140079951,
                ],
            ),
            DMatrix::from_column_slice(
                3,
                1,
                &[0.2973122144542155, 0.7061055226533055, -0.20484302002574406],
            ),
            InputBounds {
                lower: vec![-1.7432882580767046],
                upper: vec![1.9757050882830003],
            },
            MpcSettings {
                horizon: 23,
                q: vec![0.6342269690298744, 0.15857346351722104, 0.0],
                r: vec![0.189008810299639],
                terminal: Terminal::None,
                state_bounds: vec![
                    bound(
                        0,
                        -1.075465698825458,
                        0.3967848881006988,
                        soft(216.70719272067723, 0.14554760616791873),
                    ),
                    bound(
                        1,
                        -0.49167099466436803,
                        1.7093674332631914,
                        soft(0.9840212490060568, 2.539092509874362),
                    ),
                ],
                qp: Default::default(),
                check_hard_feasibility: false,
            },
            vec![-0.8503893959711588, -1.7160482198859648, 0.1417306277301993],
            vec![0.0, 0.0, -0.35099912269875766],
            None,
        ),
        (
            DMatrix::from_column_slice(
                4,
                4,
                &[
                    1.1396782354119435,
                    0.12064690070431569,
                    0.3579523049629863,
                    0.0592096770529415,
                    -0.43849862117584565,
                    -0.11831348444992518,
                    0.6635171648457732,
                    -0.22101695034030583,
                    0.09535595771428404,
                    -1.0984127870507199,
                    -0.4325022318337149,
                    -0.37985001567212046,
                    -0.09314307152701809,
                    -0.5781336325087962,
                    -0.12248445556594412,
                    0.9942625655323994,
                ],
            ),
            DMatrix::from_column_slice(
                4,
                3,
                &[
                    0.17088945506855624,
                    -0.11348847345923985,
                    -0.689967942279818,
                    -0.41342486439892445,
                    0.9608148595676738,
                    0.4868917571101097,
                    -0.48277240507528396,
                    0.336484947433058,
                    0.42245331022295196,
                    0.9373056120620182,
                    -0.6104077314589893,
                    -0.39493606489143906,
                ],
            ),
            InputBounds {
                lower: vec![-0.627222421855353, -2.972702576635595, -1.239118041938444],
                upper: vec![0.9137308606241521, 0.5325071691714617, 0.3194616907143837],
            },
            MpcSettings {
                horizon: 20,
                q: vec![
                    7.989513337310535,
                    0.2484517701290326,
                    0.10494538425621888,
                    0.14091442983491995,
                ],
                r: vec![
                    0.007035620331340017,
                    0.0013174191344597923,
                    0.03903046389956677,
                ],
                terminal: Terminal::Riccati,
                state_bounds: vec![
                    bound(1, -0.5170241925141312, 0.3344711237141772, Softness::Hard),
                    bound(
                        2,
                        -0.8025158505462797,
                        0.7896649851273152,
                        soft(2.5424267530689937, 0.0),
                    ),
                ],
                qp: Default::default(),
                check_hard_feasibility: false,
            },
            vec![
                1.1600079683672546,
                1.6826080234773686,
                0.5048164127112882,
                1.6175594587511637,
            ],
            vec![0.0; 4],
            // The reference input (least-violating plan, 281 iterations), to 1e-8.
            Some(vec![
                0.002431145580424343,
                0.5325071691199119,
                0.3194616905828642,
            ]),
        ),
    ];
    for (i, (a, b, bounds, settings, x, x_ref, least_violating)) in cases.into_iter().enumerate() {
        let sys = DiscreteSs::new(a, b, 1.0).unwrap();
        let mut mpc = Mpc::new("capped", &sys, &bounds, settings).unwrap();
        let mut u = vec![0.0; bounds.lower.len()];
        let info = mpc.step(&x, &x_ref, &mut u);
        match least_violating {
            None => {
                assert_eq!(info.status, StepStatus::Solved, "case {i}: {info:?}");
                Agreement::default().check(
                    &format!("case {i}"),
                    &mpc,
                    &sys,
                    &bounds,
                    (&x, &x_ref),
                    (&info, &u),
                );
            }
            Some(want) => {
                assert_eq!(info.status, StepStatus::Infeasible, "case {i}: {info:?}");
                let du = u
                    .iter()
                    .zip(&want)
                    .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                assert!(du <= 1e-8, "case {i}: {u:?} vs {want:?}");
            }
        }
    }
}
