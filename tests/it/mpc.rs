//! The MPC and its QP solver, certified by the KKT conditions and a duality gap on every
//! solve, against Clarabel on the condensed problem, and against the sparse oracle of
//! `oracle.rs` (built from `A, B, Q, R`, which can see a formulation error).

#[path = "../../benches/support/oracle.rs"]
mod oracle;

use crate::oracle::{certify, Agreement, Certificate, Sparse, Verdict};
use colift::control::{
    dlqr, Controller, InputBounds, Mpc, MpcError, MpcSettings, Softness, StateBound, StepInfo,
    StepStatus, Terminal,
};
use colift::lti::{c2d, DiscreteSs};
use colift::model::{paper_linear, StateLayout, Params};
use colift::scenario::{builtin, ControllerSpec};
use colift::sim::{LinearPlant, Simulator};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

fn study() -> DiscreteSs {
    c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap()
}

fn settings() -> MpcSettings {
    MpcSettings::study(StateLayout::new(2), 1.0)
}

fn mpc(s: MpcSettings) -> Mpc {
    Mpc::new("mpc", &study(), &InputBounds::study(2), s).unwrap()
}

/// The KKT residuals (colift's [`colift::control::Kkt`]) and the duality-gap certificate of
/// the last solve at `x`, `x_ref`: the larger of the two maxima. The gap compares the primal
/// cost at `z` with the dual cost at `lambda`, each evaluated on its own, so it can fail
/// even though `Mpc::last_solution` derives `z` from `lambda` (which makes the
/// stationarity residual zero by construction).
fn residuals(m: &Mpc, x: &[f64], r: &[f64]) -> (f64, Certificate) {
    let (z, lambda) = m.last_solution(x, r);
    let qp = m.qp(x, r);
    let c = certify(&qp, &z, &lambda);
    (qp.kkt(&z, &lambda).max().max(c.max()), c)
}

/// Wraps an MPC and checks the KKT conditions and the duality gap of every solve.
struct Certified {
    mpc: Mpc,
    worst: f64,
    solved: usize,
}

impl Controller for Certified {
    fn label(&self) -> &str {
        "certified"
    }
    fn step(&mut self, x: &[f64], r: &[f64], u: &mut [f64]) -> StepInfo {
        let info = self.mpc.step(x, r, u);
        assert_eq!(info.status, StepStatus::Solved, "at x = {x:?}");
        let (worst, _) = residuals(&self.mpc, x, r);
        self.worst = self.worst.max(worst);
        self.solved += 1;
        info
    }
}

fn hard_at(bound: f64) -> MpcSettings {
    let mut s = settings();
    s.state_bounds[0] = StateBound {
        index: 5,
        lower: -bound,
        upper: bound,
        softness: Softness::Hard,
    };
    s
}

#[test]
fn kkt_holds_on_every_step_of_fig3_and_fig5() {
    let sys = paper_linear(&Params::study()).unwrap();
    for name in ["fig3", "fig5"] {
        let sc = builtin(name).unwrap();
        for variant in [settings(), hard_at(1.5), {
            let mut s = settings();
            s.state_bounds[0].softness = Softness::Soft {
                l1: 100.0,
                quadratic: 10.0,
            };
            s
        }] {
            let mut c = Certified {
                mpc: mpc(variant),
                worst: 0.0,
                solved: 0,
            };
            let mut plant = LinearPlant::new("p", &sys, 0.2, 1).unwrap();
            Simulator::new(&mut plant, &mut c, sc.sim_setup())
                .unwrap()
                .run();
            assert_eq!(c.solved, (sc.duration / 0.2).round() as usize);
            assert!(c.worst <= 1e-9, "{name}: worst KKT residual {}", c.worst);
        }
    }
}

/// SplitMix64: a seeded generator for reproducible random problems.
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn random_state(rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
    let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.unit();
    let x = vec![
        u(-1.0, 1.0),
        u(-2.0, 2.0),
        u(-2.0, 2.0),
        u(-0.5, 0.5),
        u(-0.5, 0.5),
        u(-1.3, 1.3),
        u(0.0, 6.0),
        u(0.0, 6.0),
        u(-0.3, 0.3),
        u(-0.3, 0.3),
    ];
    let mut r = vec![0.0; 10];
    r[6] = u(0.5, 5.0);
    let same = u(0.0, 1.0) < 0.5;
    r[7] = if same { r[6] } else { u(0.5, 5.0) };
    (x, r)
}

#[test]
fn kkt_and_clarabel_agree_on_random_states() {
    let mut rng = Rng(7);
    let variants = [
        ("soft", settings()),
        ("hard-1.5", hard_at(1.5)),
        ("quadratic", {
            let mut s = settings();
            s.state_bounds[0].softness = Softness::Soft {
                l1: 50.0,
                quadratic: 5.0,
            };
            s
        }),
    ];
    let mut counts = std::collections::BTreeMap::new();
    let (sys, bounds) = (study(), InputBounds::study(2));
    for (name, s) in variants {
        let mut m = mpc(s);
        let (mut worst, mut worst_gap, mut worst_obj, mut violating) = (0.0f64, 0.0f64, 0.0f64, 0);
        let (mut sparse, mut infeasible) = (Agreement::default(), 0);
        let mut u = [0.0; 2];
        for trial in 0..4000 {
            let (x, r) = random_state(&mut rng);
            if trial % 2 == 0 {
                m.reset();
            }
            let info = m.step(&x, &r, &mut u);
            if info.status == StepStatus::Infeasible {
                // Every twentieth (for test time; they are most of the hard variant's
                // steps) confirmed by Clarabel's certificate on the sparse hard problem.
                infeasible += 1;
                if infeasible % 20 == 1 {
                    let what = format!("{name} trial {trial} at {x:?} ref {r:?}");
                    match Sparse::new(&sys, &bounds, m.settings(), &x, &r, false).solve() {
                        Verdict::Infeasible { margin } => sparse.confirm(&what, margin),
                        other => panic!("{what}: colift says Infeasible, Clarabel {other:?}"),
                    }
                }
                continue;
            }
            assert_eq!(
                info.status,
                StepStatus::Solved,
                "{name} trial {trial} at {x:?} ref {r:?}"
            );
            violating += usize::from(info.predicted_violation > 1e-6);
            let (z, lambda) = m.last_solution(&x, &r);
            let qp = m.qp(&x, &r);
            let k = qp.kkt(&z, &lambda);
            let c = certify(&qp, &z, &lambda);
            worst = worst.max(k.max());
            worst_gap = worst_gap.max(c.max());
            assert!(k.max() <= 1e-9, "{name} trial {trial}: {k:?}");
            assert!(c.max() <= 1e-9, "{name} trial {trial}: {c:?}");
            if trial % 40 == 0 {
                let std = oracle::standard(&qp);
                let (zc, ok) = oracle::clarabel(
                    &std,
                    qp.h.nrows(),
                    oracle::clarabel_settings(Some(oracle::REFERENCE_TOLERANCE)),
                );
                assert!(ok);
                let (ours, theirs) = (qp.objective(&z), qp.objective(&zc));
                let gap = (ours - theirs) / theirs.abs().max(1.0);
                worst_obj = worst_obj.max(gap.abs());
                assert!(
                    gap.abs() <= 1e-7,
                    "{name} trial {trial}: objective {ours} vs Clarabel {theirs}"
                );
                // And the sparse problem built from A, B, Q, R (not from the condensed QP).
                sparse.check(
                    &format!("{name} trial {trial}"),
                    &m,
                    &sys,
                    &bounds,
                    (&x, &r),
                    (&info, &u),
                );
            }
        }
        counts.insert(
            name,
            (worst, worst_gap, worst_obj, violating, infeasible, sparse),
        );
    }
    eprintln!(
        "worst KKT, worst certificate, worst objective gap vs Clarabel, violating, infeasible, sparse oracle: {counts:#?}"
    );
    assert!(
        counts["hard-1.5"].5.infeasible > 0,
        "random starts must include infeasible hard problems"
    );
    assert!(
        counts["soft"].3 > 100,
        "random starts must include active soft bounds"
    );
}

/// Backward Riccati recursion for the first gain of the horizon-N problem with `Q_N`.
fn finite_horizon_gain(
    sys: &DiscreteSs,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    qn: &DMatrix<f64>,
    n: usize,
) -> DMatrix<f64> {
    let (a, b) = (&sys.a, &sys.b);
    let mut p = qn.clone();
    for _ in 1..n {
        let k = (r + b.transpose() * &p * b)
            .cholesky()
            .unwrap()
            .solve(&(b.transpose() * &p * a));
        p = q + a.transpose() * &p * (a - b * &k);
        p = (&p + p.transpose()) * 0.5;
    }
    (r + b.transpose() * &p * b)
        .cholesky()
        .unwrap()
        .solve(&(b.transpose() * &p * a))
}

fn unconstrained(horizon: usize, terminal: Terminal) -> Mpc {
    let mut s = settings();
    s.horizon = horizon;
    s.terminal = terminal;
    s.state_bounds.clear();
    Mpc::new(
        "free",
        &study(),
        &InputBounds {
            lower: vec![-1e6; 2],
            upper: vec![1e6; 2],
        },
        s,
    )
    .unwrap()
}

/// The unconstrained MPC's first input against the backward Riccati recursion from `Q_N`:
/// with `Q_N = Q` the horizon-N gain; with `Q_N = P` (Terminal::Riccati) the recursion stays
/// at `P`, so the MPC is the infinite-horizon LQR at every N.
#[test]
fn unconstrained_mpc_is_the_finite_horizon_lqr() {
    let sys = study();
    let (q, r) = (DMatrix::identity(10, 10), DMatrix::identity(2, 2) * 0.004);
    let lqr = dlqr(&sys, &q, &r).unwrap();
    let mut rng = Rng(11);
    for terminal in [Terminal::None, Terminal::Riccati] {
        for n in [1, 2, 12, 30] {
            let qn = if terminal == Terminal::None {
                &q
            } else {
                &lqr.p
            };
            let k = finite_horizon_gain(&sys, &q, &r, qn, n);
            if terminal == Terminal::Riccati {
                let dk = (&k - &lqr.k).amax();
                assert!(dk <= 1e-9 * lqr.k.amax(), "N = {n}: |K_N - K_LQR| = {dk:e}");
            }
            let mut m = unconstrained(n, terminal);
            for _ in 0..20 {
                // Equal altitude references: only those are equilibria (a tilt moves the ball).
                let (x, mut xr) = random_state(&mut rng);
                xr[7] = xr[6];
                let mut u = [0.0; 2];
                assert_eq!(m.step(&x, &xr, &mut u).status, StepStatus::Solved);
                let e = DVector::from_vec(x.iter().zip(&xr).map(|(a, b)| a - b).collect());
                let want = -&k * e;
                assert!(
                    (u[0] - want[0]).abs() <= 1e-9 * want.amax().max(1.0)
                        && (u[1] - want[1]).abs() <= 1e-9 * want.amax().max(1.0),
                    "{terminal:?}, N = {n}: {u:?} vs {want}"
                );
            }
        }
    }
}

#[test]
fn first_input_converges_to_the_infinite_horizon_lqr() {
    let sys = study();
    let (q, r) = (DMatrix::identity(10, 10), DMatrix::identity(2, 2) * 0.004);
    let k_inf = dlqr(&sys, &q, &r).unwrap().k;
    let mut x = vec![0.0; 10];
    x[5] = 0.3;
    x[6] = 4.5;
    x[7] = 3.5;
    let mut xr = vec![0.0; 10];
    xr[6] = 2.0;
    xr[7] = 2.0;
    let e = DVector::from_vec(x.iter().zip(&xr).map(|(a, b)| a - b).collect());
    let lqr_u = -&k_inf * &e;
    let mut gaps = vec![];
    for n in [6, 12, 25, 50, 100, 200] {
        let mut u = [0.0; 2];
        assert_eq!(
            unconstrained(n, Terminal::None)
                .step(&x, &xr, &mut u)
                .status,
            StepStatus::Solved
        );
        gaps.push((n, (u[0] - lqr_u[0]).abs().max((u[1] - lqr_u[1]).abs())));
        // With the Riccati terminal weight the MPC is the LQR at any horizon.
        let mut u = [0.0; 2];
        assert_eq!(
            unconstrained(n, Terminal::Riccati)
                .step(&x, &xr, &mut u)
                .status,
            StepStatus::Solved
        );
        let gap = (u[0] - lqr_u[0]).abs().max((u[1] - lqr_u[1]).abs());
        assert!(
            gap <= 1e-9 * lqr_u.amax().max(1.0),
            "terminal P, N = {n}: U_0 {u:?} vs LQR {lqr_u} ({gap:e})"
        );
    }
    eprintln!("max |U_0(N) - U_LQR| in N: {gaps:?}");
    assert!(gaps.windows(2).all(|w| w[1].1 <= w[0].1 + 1e-9), "{gaps:?}");
    assert!(gaps.last().unwrap().1 < 1e-6, "{gaps:?}");
}

/// The certificate can fail: a multiplier moved off the optimum (with `z` derived from it,
/// as `Mpc::last_solution` does) leaves the stationarity residual at round-off but opens a
/// duality gap; a `z` moved off `-H^-1 (f + G'lambda)` fails stationarity.
#[test]
fn a_perturbed_multiplier_is_caught() {
    let sc = builtin("fig3").unwrap();
    let mut m = mpc(settings());
    let mut u = [0.0; 2];
    assert_eq!(m.step(&sc.x0, &sc.x_ref, &mut u).status, StepStatus::Solved);
    let qp = m.qp(&sc.x0, &sc.x_ref);
    let (z, lambda) = m.last_solution(&sc.x0, &sc.x_ref);
    let exact = certify(&qp, &z, &lambda);
    assert!(exact.max() <= 1e-12, "{exact:?}");
    let z_of = |l: &DVector<f64>| {
        let rhs = -(&qp.f + qp.g.transpose() * l);
        qp.h.clone().cholesky().unwrap().solve(&rhs)
    };
    let slack = &qp.hvec - &qp.g * &z;
    let active = (0..lambda.len())
        .find(|&i| lambda[i] > 1e-6 && lambda[i] < qp.row_weight[i] - 1e-6)
        .expect("the study's start has a free multiplier");
    let inactive = (0..lambda.len())
        .find(|&i| lambda[i] == 0.0 && slack[i] > 1e-3)
        .expect("and an inactive row");
    for (what, i, delta) in [
        ("active +1e-6 relative", active, 1e-6 * lambda[active]),
        ("active -1e-6 relative", active, -1e-6 * lambda[active]),
        ("inactive row given 1e-6", inactive, 1e-6),
    ] {
        let mut l = lambda.clone();
        l[i] += delta;
        let zl = z_of(&l);
        let c = certify(&qp, &zl, &l);
        let k = qp.kkt(&zl, &l);
        assert!(
            c.stationarity <= 1e-12 && k.stationarity <= 1e-12,
            "{what}: {c:?}"
        );
        assert!(c.max() > 1e-9, "{what}: not caught: {c:?}");
        eprintln!("{what}: certificate {c:?}");
    }
    let mut zp = z.clone();
    zp[0] += 1e-6;
    let c = certify(&qp, &zp, &lambda);
    assert!(c.stationarity > 1e-9, "a perturbed z: {c:?}");
}

#[test]
fn identical_inputs_give_bit_identical_results() {
    let sc = builtin("fig5").unwrap();
    let sys = paper_linear(&Params::study()).unwrap();
    let runs: Vec<Vec<f64>> = (0..2)
        .map(|_| {
            let ControllerSpec::Mpc(s) = &sc.runs[0].controller else {
                panic!("fig5 starts with the MPC")
            };
            let mut m = mpc(s.clone());
            let mut plant = LinearPlant::new("p", &sys, 0.2, 1).unwrap();
            let run = Simulator::new(&mut plant, &mut m, sc.sim_setup())
                .unwrap()
                .run();
            run.samples.iter().flat_map(|s| s.u.clone()).collect()
        })
        .collect();
    assert!(runs[0]
        .iter()
        .zip(&runs[1])
        .all(|(a, b)| a.to_bits() == b.to_bits()));
}

#[test]
fn bad_settings_are_typed_errors() {
    let sys = study();
    let b = InputBounds::study(2);
    let build = |s: MpcSettings| Mpc::new("m", &sys, &b, s).unwrap_err();
    let mut s = settings();
    s.horizon = 0;
    assert_eq!(build(s), MpcError::Horizon(0));
    let mut s = settings();
    s.r = vec![0.004, 0.0];
    assert!(matches!(build(s), MpcError::Weight { key, .. } if key == "r"));
    let mut s = settings();
    s.q[3] = f64::NAN;
    assert!(matches!(build(s), MpcError::Weight { key, .. } if key == "q"));
    let mut s = settings();
    s.state_bounds[0].lower = 2.0;
    let e = build(s);
    assert!(
        matches!(e, MpcError::Bound { .. }) && e.to_string().contains("state_bounds[0]"),
        "{e}"
    );
    let mut s = settings();
    s.state_bounds[0].softness = Softness::Soft {
        l1: -1.0,
        quadratic: 0.0,
    };
    assert!(matches!(build(s), MpcError::Weight { key, .. } if key == "state_bounds[0].l1"));
    let mut s = settings();
    s.state_bounds[0].index = 10;
    assert_eq!(build(s), MpcError::Index(10, 10));
    let e = Mpc::new(
        "m",
        &sys,
        &InputBounds {
            lower: vec![30.0, -35.0],
            upper: vec![-35.0, 30.0],
        },
        settings(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("input_bounds[0]"), "{e}");
    // A non-finite state is a typed status with a finite, in-bounds input.
    let mut m = mpc(settings());
    let mut u = [1.0; 2];
    let mut x = vec![0.0; 10];
    x[5] = f64::NAN;
    let info = m.step(&x, &[0.0; 10], &mut u);
    assert_eq!(info.status, StepStatus::BadInput);
    assert!(u.iter().all(|v| v.is_finite()));
}

#[test]
fn iteration_limit_gives_the_fallback() {
    let mut s = settings();
    s.qp.max_iterations = 1;
    let mut m = mpc(s);
    let sc = builtin("fig3").unwrap();
    let mut u = [0.0; 2];
    let info = m.step(&sc.x0, &sc.x_ref, &mut u);
    assert_eq!(info.status, StepStatus::MaxIterations);
    assert!(
        u.iter()
            .zip([-35.0, -35.0])
            .all(|(v, lo)| v.is_finite() && *v >= lo && *v <= 30.0),
        "{u:?}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Any horizon and weights: KKT to 1e-9 from the study's start.
    #[test]
    fn kkt_for_any_horizon_and_weight(n in 1usize..40, w in 1.0f64..1e5, r in 1e-3f64..1e-1) {
        let mut s = settings();
        s.horizon = n;
        s.r = vec![r; 2];
        s.state_bounds[0].softness = Softness::Soft { l1: w, quadratic: 0.0 };
        let mut m = mpc(s);
        let sc = builtin("fig3").unwrap();
        let mut u = [0.0; 2];
        let info = m.step(&sc.x0, &sc.x_ref, &mut u);
        prop_assert_eq!(info.status, StepStatus::Solved);
        let (worst, c) = residuals(&m, &sc.x0, &sc.x_ref);
        prop_assert!(worst <= 1e-9, "{:?}", c);
    }
}
