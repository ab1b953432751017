//! The QP solver on problems with many active constraints: the oscillating-masses MPC
//! benchmark (Wang and Boyd, "Fast model predictive control using online optimization",
//! 2010), every step's first input checked against Clarabel on the sparse problem.

use crate::support::condensed::{clarabel_settings, csc};
use crate::support::{clarabel_solve, Rng};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, NonnegativeConeT, ZeroConeT};
use colift::control::{Controller, InputBounds, Mpc, MpcSettings, Softness, StateBound, Terminal};
use colift::lti::{c2d, ContinuousSs, DiscreteSs};
use colift::qp::{QpError, QpFile, QpProblem, QpSettings, QpStatus, RowSoftness};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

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
    let settings = DefaultSettings {
        tol_gap_rel: 1e-14,
        ..clarabel_settings(Some(1e-12))
    };
    let cones = [ZeroConeT(n_eq), NonnegativeConeT(row - n_eq)];
    clarabel_solve(&p, &q, &a, &b, &cones, settings)[..nu].to_vec()
}

/// One closed-loop run's convergence figures.
#[derive(Debug, Clone, Copy)]
#[allow(dead_code)] // read through Debug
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
    let mut x: Vec<f64> = (0..12).map(|_| rng.range(-start, start)).collect();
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
            next[i] += rng.range(-0.5, 0.5);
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
        for (n, steps) in [(10, 40), (30, 40), (100, 12)] {
            let start = std::env::var("START").map_or(8.0, |s| s.parse().unwrap());
            let mut qp = QpSettings::default();
            // The base commit's budget: MAXIT=200 PER_RANK=0.
            if let Ok(v) = std::env::var("MAXIT") {
                qp.max_iterations = v.parse().unwrap();
            }
            if let Ok(v) = std::env::var("PER_RANK") {
                qp.iterations_per_rank = v.parse().unwrap();
            }
            let c = closed_loop(n, steps, variant, qp, 1, start);
            eprintln!("{variant:?} {c:?}");
        }
    }
}

/// The fig5 closed loop's MPC steps, for instruction counts:
/// `valgrind --tool=callgrind --toggle-collect='*fig5_one_step*' --dump-after='*fig5_one_step*' target/debug/deps/it-* qp::fig5_steps_for_callgrind --ignored --exact`
#[test]
#[ignore]
fn fig5_steps_for_callgrind() {
    use colift::control::Controller;
    let mut sc = colift::scenario::builtin("fig5").unwrap();
    sc.plant = colift::scenario::PlantKind::Discrete;
    let states: Vec<(Vec<f64>, Vec<f64>)> = sc.execute().unwrap()[0]
        .1
        .samples
        .iter()
        .map(|s| (s.x.clone(), s.x_ref.clone()))
        .collect();
    let sys = colift::lti::c2d(
        &colift::model::paper_linear(&colift::model::Params::study()).unwrap(),
        0.2,
    )
    .unwrap();
    let mut mpc = colift::control::Mpc::new(
        "mpc",
        &sys,
        &colift::control::InputBounds::study(2),
        colift::control::MpcSettings::study(colift::model::StateLayout::new(2), 1.0),
    )
    .unwrap();
    #[inline(never)]
    fn fig5_one_step(mpc: &mut dyn Controller, x: &[f64], r: &[f64], u: &mut [f64]) {
        mpc.step(x, r, u);
    }
    let mut u = [0.0; 2];
    let mut sum = 0.0;
    for (x, r) in &states {
        fig5_one_step(&mut mpc, x, r, &mut u);
        sum += u[0] + u[1];
    }
    eprintln!("{} steps, sum of inputs {sum:e}", states.len());
}

/// Every step's `U_0` equals Clarabel's to 1e-8 with KKT residuals below 1e-9, at
/// horizons 10, 30 and 100, soft and hard (few steps at N = 100 to stay fast in CI).
#[test]
fn masses_benchmark_converges_and_matches_clarabel() {
    for variant in [Variant::Soft, Variant::Hard] {
        for (n, steps) in [(10, 12), (30, 6), (100, 2)] {
            let c = closed_loop(n, steps, variant, QpSettings::default(), 1, 8.0);
            eprintln!("{variant:?} {c:?}");
            assert_eq!(c.not_solved, 0, "{variant:?} N = {n}: {c:?}");
            assert!(c.max_u0_error <= 1e-8, "{variant:?} N = {n}: {c:?}");
            assert!(c.max_kkt <= 1e-9, "{variant:?} N = {n}: {c:?}");
        }
    }
}

/// The QP of a condensed MPC problem through the front door.
fn front_door(qp: &colift::control::CondensedQp, settings: QpSettings) -> QpProblem {
    let m = qp.g.nrows();
    QpProblem::new(
        qp.h.clone(),
        qp.f.clone(),
        qp.g.clone(),
        vec![f64::NEG_INFINITY; m],
        qp.hvec.as_slice().to_vec(),
        qp.row_weight
            .iter()
            .map(|&w| {
                if w.is_finite() {
                    RowSoftness::Soft {
                        l1: w,
                        quadratic: 0.0,
                    }
                } else {
                    RowSoftness::Hard
                }
            })
            .collect(),
        settings,
    )
    .unwrap()
}

/// A general QP `min 1/2 z'Hz + f'z + sum (w t + rho t^2)`, `lower - t <= G z <= upper + t`,
/// solved by Clarabel: `z`.
fn clarabel_general(
    h: &DMatrix<f64>,
    f: &DVector<f64>,
    g: &DMatrix<f64>,
    lower: &[f64],
    upper: &[f64],
    softness: &[RowSoftness],
) -> Vec<f64> {
    let (n, m) = (h.nrows(), g.nrows());
    let soft: Vec<usize> = (0..m)
        .filter(|&i| softness[i] != RowSoftness::Hard)
        .collect();
    let nv = n + soft.len();
    let mut p = DMatrix::zeros(nv, nv);
    p.view_mut((0, 0), (n, n)).copy_from(h);
    let mut q: Vec<f64> = f.iter().copied().chain(soft.iter().map(|_| 0.0)).collect();
    let (mut ai, mut aj, mut av, mut b) = (vec![], vec![], vec![], vec![]);
    let mut row = 0;
    for i in 0..m {
        let t = soft.iter().position(|&s| s == i).map(|k| n + k);
        if let (Some(t), RowSoftness::Soft { l1, quadratic }) = (t, softness[i]) {
            q[t] = l1;
            p[(t, t)] = 2.0 * quadratic;
            ai.push(row);
            aj.push(t);
            av.push(-1.0);
            b.push(0.0);
            row += 1;
        }
        for (sign, bound) in [(1.0, upper[i]), (-1.0, -lower[i])] {
            if !bound.is_finite() {
                continue;
            }
            for c in 0..n {
                ai.push(row);
                aj.push(c);
                av.push(sign * g[(i, c)]);
            }
            if let Some(t) = t {
                ai.push(row);
                aj.push(t);
                av.push(-1.0);
            }
            b.push(bound);
            row += 1;
        }
    }
    let p = csc(&p, true);
    let a = CscMatrix::new_from_triplets(row, nv, ai, aj, av);
    let settings = DefaultSettings {
        tol_gap_rel: 1e-13,
        ..clarabel_settings(Some(1e-12))
    };
    clarabel_solve(&p, &q, &a, &b, &[NonnegativeConeT(row)], settings)[..n].to_vec()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Random strictly convex QPs (two-sided, one-sided and free rows; hard, L1 and
    /// quadratic softness; hard rows feasible by construction): KKT residuals below
    /// 1e-9 and the same `z` as Clarabel.
    #[test]
    fn random_convex_qps_match_clarabel(
        n in 1usize..7,
        m in 1usize..10,
        seed in any::<u64>(),
    ) {
        let mut rng = Rng(seed);
        let l = DMatrix::from_fn(n, n, |_, _| rng.range(-1.0, 1.0));
        let h = &l * l.transpose() + DMatrix::identity(n, n) * 0.1;
        let f = DVector::from_fn(n, |_, _| rng.range(-5.0, 5.0));
        let g = DMatrix::from_fn(m, n, |_, _| rng.range(-1.0, 1.0));
        let z0 = DVector::from_fn(n, |_, _| rng.range(-1.0, 1.0));
        let gz0 = &g * &z0;
        let (mut lower, mut upper, mut softness) = (vec![], vec![], vec![]);
        for i in 0..m {
            let kind = rng.unit();
            let (lo, up) = (gz0[i] - rng.range(0.0, 1.0), gz0[i] + rng.range(0.0, 1.0));
            let (lo, up) = if kind < 0.25 { (f64::NEG_INFINITY, up) }
                else if kind < 0.5 { (lo, f64::INFINITY) }
                else if kind < 0.55 { (f64::NEG_INFINITY, f64::INFINITY) }
                else { (lo, up) };
            lower.push(lo);
            upper.push(up);
            let s = rng.unit();
            softness.push(if s < 0.4 { RowSoftness::Hard }
                else if s < 0.7 { RowSoftness::Soft { l1: rng.range(0.1, 10.0), quadratic: 0.0 } }
                else { RowSoftness::Soft { l1: rng.range(0.1, 10.0), quadratic: rng.range(0.1, 5.0) } });
        }
        let mut p = QpProblem::new(h.clone(), f.clone(), g.clone(), lower.clone(), upper.clone(),
            softness.clone(), QpSettings::default()).unwrap();
        let sol = p.solve();
        prop_assert_eq!(sol.status(), QpStatus::Solved);
        let k = sol.kkt();
        prop_assert!(k.max() <= 1e-9, "{:?}", k);
        let z = sol.z().to_vec();
        let zc = clarabel_general(&h, &f, &g, &lower, &upper, &softness);
        let dist = z.iter().zip(&zc).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        prop_assert!(dist <= 1e-6, "z {:?} vs Clarabel {:?}", z, zc);
        let (ours, theirs) = (p.objective(&z), p.objective(&zc));
        prop_assert!(ours <= theirs + 1e-9 * (1.0 + theirs.abs()), "{} vs {}", ours, theirs);
    }
}

#[test]
fn bad_data_are_typed_errors_naming_the_field() {
    let ok = || {
        (
            DMatrix::<f64>::identity(2, 2),
            DVector::from_vec(vec![1.0, -1.0]),
            DMatrix::from_row_slice(1, 2, &[1.0, 1.0]),
            vec![-1.0],
            vec![1.0],
            vec![RowSoftness::Hard],
        )
    };
    let build = |(h, f, g, lo, up, s): (
        DMatrix<f64>,
        DVector<f64>,
        DMatrix<f64>,
        Vec<f64>,
        Vec<f64>,
        Vec<RowSoftness>,
    )| { QpProblem::new(h, f, g, lo, up, s, QpSettings::default()).map(|_| ()) };
    let field = |e: Result<(), QpError>| match e {
        Err(QpError::Field { field, .. }) => field,
        other => panic!("{other:?}"),
    };
    assert!(build(ok()).is_ok());
    let mut d = ok();
    d.0[(1, 1)] = -1.0;
    assert_eq!(field(build(d)), "h");
    let mut d = ok();
    d.0[(0, 1)] = 0.5;
    assert_eq!(field(build(d)), "h");
    let mut d = ok();
    d.1 = DVector::from_vec(vec![1.0]);
    assert_eq!(field(build(d)), "f");
    let mut d = ok();
    d.3 = vec![2.0];
    let e = build(d).unwrap_err();
    assert!(
        e.to_string().contains("lower[0]") && e.to_string().contains("2"),
        "{e}"
    );
    let mut d = ok();
    d.5 = vec![RowSoftness::Soft {
        l1: -1.0,
        quadratic: 0.0,
    }];
    assert_eq!(field(build(d)), "softness[0].l1");
    let mut d = ok();
    d.2 = DMatrix::from_row_slice(1, 3, &[1.0, 1.0, 1.0]);
    assert_eq!(field(build(d)), "g");
    let s = QpSettings {
        tolerance: f64::NAN,
        ..QpSettings::default()
    };
    assert!(matches!(s.validate(), Err(QpError::Field { field, .. }) if field == "tolerance"));
    // Structure is fixed: a finite side cannot become infinite in an update.
    let (h, f, g, lo, up, sf) = ok();
    let mut p = QpProblem::new(h, f, g, lo, up, sf, QpSettings::default()).unwrap();
    assert_eq!(
        field(p.set_bounds(&[f64::NEG_INFINITY], &[1.0])),
        "lower[0]"
    );
}

/// Updating `f` and the bounds and solving allocates nothing.
#[test]
fn updates_and_solves_allocate_nothing() {
    let sys = masses();
    let mpc = masses_mpc(10, Variant::Soft, QpSettings::default());
    let x: Vec<f64> = (0..12)
        .map(|i| if i % 2 == 0 { 6.0 } else { -5.0 })
        .collect();
    let qp = mpc.qp(&x, &[0.0; 12]);
    let mut p = front_door(&qp, QpSettings::default());
    let lower = vec![f64::NEG_INFINITY; qp.g.nrows()];
    let upper: Vec<f64> = qp.hvec.iter().map(|v| v + 0.1).collect();
    let f: Vec<f64> = qp.f.iter().map(|v| v * 0.9).collect();
    p.solve();
    let bytes = crate::alloc::peak_bytes(|| {
        p.set_f(&f).unwrap();
        p.set_bounds(&lower, &upper).unwrap();
        let s = p.solve();
        assert_eq!(s.status(), QpStatus::Solved);
    });
    assert_eq!(bytes, 0);
    let _ = sys;
}

/// The condensed MPC problem through the front door: same `z` as the MPC's own solve.
#[test]
fn front_door_agrees_with_the_mpc() {
    let mut mpc = masses_mpc(10, Variant::Hard, QpSettings::default());
    let x: Vec<f64> = (0..12)
        .map(|i| if i % 3 == 0 { 6.0 } else { -3.0 })
        .collect();
    let mut u = [0.0; 3];
    mpc.step(&x, &[0.0; 12], &mut u);
    let (z, _) = mpc.last_solution(&x, &[0.0; 12]);
    let mut p = front_door(&mpc.qp(&x, &[0.0; 12]), QpSettings::default());
    let s = p.solve();
    assert_eq!(s.status(), QpStatus::Solved);
    assert!(s.kkt().max() <= 1e-9, "{:?}", s.kkt());
    let dist = s
        .z()
        .iter()
        .zip(z.iter())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(dist <= 1e-9, "{dist}");
}

const REGRESSION: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/qp/masses_hard_n4.json");

/// The masses MPC problem at N = 4 from a start far outside the bounds (hard bounds as
/// exact penalties, most rows active), with Clarabel's solution stored.
fn regression_problem() -> QpFile {
    let mpc = masses_mpc(4, Variant::Hard, QpSettings::default());
    let x: Vec<f64> = (0..12)
        .map(|i| if i % 2 == 0 { 7.0 } else { -6.0 })
        .collect();
    let qp = mpc.qp(&x, &[0.0; 12]);
    let p = front_door(&qp, QpSettings::default());
    let zc = clarabel_general(&p.h(), p.f(), p.g(), p.lower(), p.upper(), p.softness());
    let mut file = QpFile::from_problem(&p, None, Some(&zc));
    file.description = "oscillating masses MPC, N = 4, hard |x_i| <= 4 as L1 penalties 1e6, \
        start x = (7, -6, ...); solution by Clarabel"
        .into();
    file
}

/// Rewrites the regression file (`cargo test --test it qp::write_regression -- --ignored`).
#[test]
#[ignore]
fn write_regression() {
    std::fs::write(REGRESSION, regression_problem().to_json()).unwrap();
}

#[test]
fn replayed_regression_problem_solves_to_its_stored_solution() {
    let r = colift::qp::replay(REGRESSION).unwrap();
    eprintln!("{r}");
    assert_eq!(r.status, QpStatus::Solved);
    assert!(r.kkt.max() <= 1e-9, "{:?}", r.kkt);
    assert!(r.distance.unwrap() <= 1e-8, "{r}");
    // A file round-trips, and a broken one is a typed error naming the file.
    let file = QpFile::from_json(&std::fs::read_to_string(REGRESSION).unwrap(), "f").unwrap();
    assert_eq!(QpFile::from_json(&file.to_json(), "g").unwrap(), file);
    assert!(matches!(
        colift::qp::replay_str("{\"h\": 1}", "broken.json"),
        Err(QpError::File { path, .. }) if path == "broken.json"
    ));
}
