//! The QP solver on problems with many active constraints: the oscillating-masses MPC
//! benchmark (Wang and Boyd, "Fast model predictive control using online optimization",
//! 2010), every step's first input checked against Clarabel on the sparse problem.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};
use colift::control::{Controller, InputBounds, Mpc, MpcSettings, Softness, StateBound, Terminal};
use colift::lti::{c2d, ContinuousSs, DiscreteSs};
use colift::qp::QpSettings;
use nalgebra::DMatrix;

/// SplitMix64: seeded, reproducible.
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

/// Six unit masses in a chain of unit springs between two walls, no damping; state
/// `(positions, velocities)`; three actuators exert tensions between masses 1-2, 3-5 and
/// 4-6 (as in Wang and Boyd's `masses_example`); zero-order hold at `Ts = 0.5`.
pub fn masses() -> DiscreteSs {
    let (p, nx, nu) = (6, 12, 3);
    let mut a = DMatrix::zeros(nx, nx);
    for i in 0..p {
        a[(i, p + i)] = 1.0;
        a[(p + i, i)] = -2.0;
        if i > 0 {
            a[(p + i, i - 1)] = 1.0;
        }
        if i + 1 < p {
            a[(p + i, i + 1)] = 1.0;
        }
    }
    let mut b = DMatrix::zeros(nx, nu);
    for (col, (plus, minus)) in [(0, 1), (2, 4), (3, 5)].into_iter().enumerate() {
        b[(p + plus, col)] = 1.0;
        b[(p + minus, col)] = -1.0;
    }
    c2d(&ContinuousSs::new(a, b).unwrap(), 0.5).unwrap()
}

/// How the 24 state bounds `|x_i| <= 4` (every position and velocity) are enforced.
#[derive(Debug, Clone, Copy)]
pub enum Variant {
    /// L1 weight 100 (the study's ball bound weight).
    Soft,
    /// Hard (infeasible on many steps from the disturbed start).
    Hard,
}

pub fn masses_mpc(horizon: usize, variant: Variant, qp: QpSettings) -> Mpc {
    let softness = match variant {
        Variant::Soft => Softness::Soft {
            l1: 100.0,
            quadratic: 0.0,
        },
        Variant::Hard => Softness::Hard,
    };
    let settings = MpcSettings {
        horizon,
        q: vec![1.0; 12],
        r: vec![1.0; 3],
        terminal: Terminal::None,
        state_bounds: (0..12)
            .map(|index| StateBound {
                index,
                lower: -4.0,
                upper: 4.0,
                softness,
            })
            .collect(),
        qp,
        check_hard_feasibility: false,
    };
    Mpc::new("masses", &masses(), &bounds(), settings).unwrap()
}

fn bounds() -> InputBounds {
    InputBounds {
        lower: vec![-0.5; 3],
        upper: vec![0.5; 3],
    }
}

/// The MPC's problem posed sparsely (states as variables, dynamics as equalities, one
/// slack per soft row) and solved by Clarabel: the optimal `U_0`. Hard bounds are the
/// MPC's exact penalty with weight `colift::control::mpc::HARD_PENALTY`.
pub fn clarabel_u0(sys: &DiscreteSs, horizon: usize, variant: Variant, x0: &[f64]) -> Vec<f64> {
    let (nx, nu, n) = (12, 3, horizon);
    let w = match variant {
        Variant::Soft => 100.0,
        Variant::Hard => 1e6, // the MPC's HARD_PENALTY (not exported)
    };
    // Variables: u_0..u_{N-1}, x_1..x_N, slacks s_{k,i,side} >= 0.
    let (ui, xi) = (
        |k: usize, j: usize| k * nu + j,
        |k: usize, i: usize| n * nu + (k - 1) * nx + i,
    );
    let si = |k: usize, i: usize, side: usize| n * (nu + nx) + ((k - 1) * nx + i) * 2 + side;
    let nvar = n * (nu + nx + 2 * nx);
    let (mut pi, mut pj, mut pv) = (vec![], vec![], vec![]);
    let mut q = vec![0.0; nvar];
    for k in 0..n {
        for j in 0..nu {
            pi.push(ui(k, j));
            pj.push(ui(k, j));
            pv.push(2.0);
        }
    }
    for k in 1..=n {
        for i in 0..nx {
            pi.push(xi(k, i));
            pj.push(xi(k, i));
            pv.push(2.0);
            q[si(k, i, 0)] = w;
            q[si(k, i, 1)] = w;
        }
    }
    let (mut ai, mut aj, mut av, mut b) = (vec![], vec![], vec![], vec![]);
    let mut row = 0;
    // x_{k+1} - A x_k - B u_k = 0 (x_0 given).
    for k in 0..n {
        for i in 0..nx {
            ai.push(row);
            aj.push(xi(k + 1, i));
            av.push(1.0);
            let mut rhs = 0.0;
            for c in 0..nx {
                if k == 0 {
                    rhs += sys.a[(i, c)] * x0[c];
                } else if sys.a[(i, c)] != 0.0 {
                    ai.push(row);
                    aj.push(xi(k, c));
                    av.push(-sys.a[(i, c)]);
                }
            }
            for j in 0..nu {
                if sys.b[(i, j)] != 0.0 {
                    ai.push(row);
                    aj.push(ui(k, j));
                    av.push(-sys.b[(i, j)]);
                }
            }
            b.push(rhs);
            row += 1;
        }
    }
    let n_eq = row;
    let mut ineq = |entries: &[(usize, f64)], rhs: f64| {
        for &(c, v) in entries {
            ai.push(row);
            aj.push(c);
            av.push(v);
        }
        b.push(rhs);
        row += 1;
    };
    for k in 0..n {
        for j in 0..nu {
            ineq(&[(ui(k, j), 1.0)], 0.5);
            ineq(&[(ui(k, j), -1.0)], 0.5);
        }
    }
    for k in 1..=n {
        for i in 0..nx {
            ineq(&[(xi(k, i), 1.0), (si(k, i, 0), -1.0)], 4.0);
            ineq(&[(xi(k, i), -1.0), (si(k, i, 1), -1.0)], 4.0);
            ineq(&[(si(k, i, 0), -1.0)], 0.0);
            ineq(&[(si(k, i, 1), -1.0)], 0.0);
        }
    }
    let p = CscMatrix::new_from_triplets(nvar, nvar, pi, pj, pv);
    let a = CscMatrix::new_from_triplets(row, nvar, ai, aj, av);
    let tol = 1e-12;
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        .tol_feas(tol)
        .tol_ktratio(1e-10)
        .max_iter(400)
        .build()
        .unwrap();
    let cones = [ZeroConeT(n_eq), NonnegativeConeT(row - n_eq)];
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).unwrap();
    solver.solve();
    assert!(
        matches!(
            solver.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ),
        "Clarabel: {:?}",
        solver.solution.status
    );
    solver.solution.x[..nu].to_vec()
}

/// One closed-loop run's convergence figures.
#[derive(Debug, Clone, Copy)]
pub struct Convergence {
    pub horizon: usize,
    pub steps: usize,
    pub not_solved: usize,
    pub max_iterations: u32,
    pub max_u0_error: f64,
    pub max_kkt: f64,
}

/// A closed loop from a disturbed start (positions and velocities uniform in +-3.5) with
/// velocity disturbances uniform in +-0.5 each step, seeded; every step's `U_0` against
/// Clarabel and its KKT residuals.
pub fn closed_loop(
    horizon: usize,
    steps: usize,
    variant: Variant,
    qp: QpSettings,
    seed: u64,
    start: f64,
) -> Convergence {
    let sys = masses();
    let mut mpc = masses_mpc(horizon, variant, qp);
    let mut rng = Rng(seed);
    let mut x: Vec<f64> = (0..12).map(|_| rng.uniform(-start, start)).collect();
    let x_ref = vec![0.0; 12];
    let mut out = Convergence {
        horizon,
        steps,
        not_solved: 0,
        max_iterations: 0,
        max_u0_error: 0.0,
        max_kkt: 0.0,
    };
    let mut u = [0.0; 3];
    for _ in 0..steps {
        let info = mpc.step(&x, &x_ref, &mut u);
        out.max_iterations = out.max_iterations.max(info.iterations);
        if info.status != colift::control::StepStatus::Solved
            && info.status != colift::control::StepStatus::Infeasible
        {
            out.not_solved += 1;
        }
        let (z, lambda) = mpc.last_solution(&x, &x_ref);
        out.max_kkt = out.max_kkt.max(mpc.qp(&x, &x_ref).kkt(&z, &lambda).max());
        let want = clarabel_u0(&sys, horizon, variant, &x);
        let err = u
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        out.max_u0_error = out.max_u0_error.max(err);
        let mut next = &sys.a * nalgebra::DVector::from_column_slice(&x)
            + &sys.b * nalgebra::DVector::from_column_slice(&u);
        for i in 6..12 {
            next[i] += rng.uniform(-0.5, 0.5);
        }
        x = next.as_slice().to_vec();
    }
    out
}

/// The convergence table (`cargo test --test it qp::convergence_table -- --ignored --nocapture`).
#[test]
#[ignore]
fn convergence_table() {
    for variant in [Variant::Soft, Variant::Hard] {
        for (n, steps) in [(10, 30), (30, 30), (100, 10)] {
            let start = std::env::var("START").map_or(8.0, |s| s.parse().unwrap());
            let mut qp = QpSettings::default();
            if let Ok(v) = std::env::var("MAXIT") {
                qp.max_iterations = v.parse().unwrap();
            }
            let c = closed_loop(n, steps, variant, qp, 1, start);
            eprintln!("{variant:?} {c:?}");
        }
    }
}
