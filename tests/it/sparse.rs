//! The sparse (stage-wise, Riccati interior-point) MPC against the dense condensed MPC and
//! against Clarabel on the sparse problem: fig5's QPs, random systems, KKT conditions,
//! property tests, no allocation per step.

use crate::alloc::peak_bytes;
use crate::oracle::{Sparse, Verdict};
use crate::support::fig5_states;
use crate::support::Rng;
use colift::control::{
    Controller, InputBounds, Mpc, MpcSettings, Reference, Softness, SparseMpc, StateBound,
    StepParams, StepStatus, Terminal,
};
use colift::lti::{c2d, DiscreteSs};
use colift::model::{paper_linear, Params, StateLayout};
use colift::qp::riccati::{RiccatiIpm, RiccatiSettings, StageBound, StageProblem};
use colift::qp::QpStatus;
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

fn study() -> DiscreteSs {
    c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap()
}

fn maxdiff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

/// Every fig5 QP (the 250 states of the MPC run, the dense MPC's warm sequence) at the
/// horizons 12 and 50: the sparse first input equals the dense one to 1e-8, and Clarabel's
/// on the sparse problem (polished where the raw interior point is not yet at 1e-8) on
/// every fifth state.
#[test]
fn fig5_qps_agree_with_dense_and_clarabel() {
    let sys = study();
    let bounds = InputBounds::study(2);
    let states = fig5_states();
    assert_eq!(states.len(), 250);
    for horizon in [12, 50] {
        let mut s = MpcSettings::study(StateLayout::new(2), 1.0);
        s.horizon = horizon;
        let mut dense = Mpc::new("dense", &sys, &bounds, s.clone()).unwrap();
        let mut sparse =
            SparseMpc::new("sparse", &sys, &bounds, &s, RiccatiSettings::default()).unwrap();
        let (mut ud, mut us) = ([0.0; 2], [0.0; 2]);
        let (mut worst, mut worst_c, mut active) = (0.0f64, 0.0f64, 0);
        for (i, (x, r)) in states.iter().enumerate() {
            let di = dense.step(x, r, &mut ud);
            let si = sparse.step(x, r, &mut us);
            assert_eq!(di.status, StepStatus::Solved);
            assert_eq!(si.status, StepStatus::Solved, "N = {horizon}, state {i}");
            let d = maxdiff(&ud, &us);
            worst = worst.max(d);
            assert!(
                d <= 1e-8,
                "N = {horizon}, state {i}: dense {ud:?} sparse {us:?}"
            );
            active +=
                usize::from(di.predicted_violation > 1e-6 || ud.iter().any(|u| u.abs() >= 29.999));
            // The soft bound's predicted violation agrees too.
            assert!((di.predicted_violation - si.predicted_violation).abs() <= 1e-7);
            if i % 5 == 0 {
                let oracle = Sparse::new(&sys, &bounds, &s, x, r, false);
                let Verdict::Optimal(raw) = oracle.solve() else {
                    panic!("Clarabel did not solve fig5 state {i}");
                };
                let mut dc = maxdiff(&raw.u0, &us);
                if dc > 1e-9 {
                    if let Some(p) = oracle.polish(&raw) {
                        dc = maxdiff(&p.u0, &us);
                    }
                }
                worst_c = worst_c.max(dc);
                assert!(
                    dc <= 1e-8,
                    "N = {horizon}, state {i}: Clarabel {:?} sparse {us:?}",
                    raw.u0
                );
                // The sparse objective is the oracle's cost.
                let obj = sparse.solver().objective();
                assert!(
                    (obj - raw.cost).abs() <= 1e-7 * raw.cost.abs().max(1.0),
                    "{obj} vs {}",
                    raw.cost
                );
            }
        }
        assert!(
            active > 10,
            "the fig5 QPs exercise the constraints ({active})"
        );
        eprintln!(
            "fig5 N = {horizon}: |U0 sparse - dense| <= {worst:e}, - Clarabel <= {worst_c:e}"
        );
    }
}

/// A random system of `nx` states (spectral radius about `radius`), `nu` inputs.
fn random_system(rng: &mut Rng, nx: usize, nu: usize, radius: f64) -> DiscreteSs {
    let a = rng.matrix(nx, nx, 1.0);
    let rho = colift::linalg::spectral_radius(&a).unwrap_or(1.0).max(1e-3);
    let a = a * (radius / rho);
    DiscreteSs::new(a, rng.matrix(nx, nu, 1.0), 0.1).unwrap()
}

fn random_case(rng: &mut Rng) -> (DiscreteSs, InputBounds, MpcSettings, Vec<f64>, Vec<f64>) {
    let (nx, nu) = (rng.int(2, 6), rng.int(1, 3));
    let radius = rng.range(0.5, 1.3);
    let sys = random_system(rng, nx, nu, radius);
    let umax = rng.range(0.3, 3.0);
    let bounds = InputBounds {
        lower: vec![-umax; nu],
        upper: vec![umax; nu],
    };
    let index = rng.below(nx);
    let softness = match rng.below(3) {
        0 => Softness::Hard,
        1 => Softness::Soft {
            l1: rng.log(1.0, 1e3),
            quadratic: 0.0,
        },
        _ => Softness::Soft {
            l1: rng.log(1.0, 1e3),
            quadratic: rng.log(0.1, 10.0),
        },
    };
    let settings = MpcSettings {
        horizon: rng.int(1, 30),
        q: (0..nx).map(|_| rng.range(0.0, 2.0)).collect(),
        r: (0..nu).map(|_| rng.log(1e-2, 1.0)).collect(),
        terminal: if rng.below(2) == 0 {
            Terminal::None
        } else {
            Terminal::Riccati
        },
        state_bounds: vec![StateBound {
            index,
            lower: -rng.range(0.2, 2.0),
            upper: rng.range(0.2, 2.0),
            softness,
        }],
        qp: Default::default(),
        check_hard_feasibility: false,
    };
    let x = rng.vector(nx, 2.0);
    let r = rng.vector(nx, 0.5);
    (sys, bounds, settings, x, r)
}

/// Random stable and unstable systems, horizons 1 to 30, hard, L1 and quadratic soft
/// bounds, terminal cost or none: the sparse plan (every input and state) equals the dense
/// one to 1e-8 relative, the statuses agree, and the IPM's own residuals are below 1e-9.
#[test]
fn random_systems_agree_with_dense() {
    let mut rng = Rng(20261213);
    let (mut solved, mut infeasible, mut worst) = (0, 0, 0.0f64);
    for trial in 0..300 {
        let (sys, bounds, s, x, r) = random_case(&mut rng);
        let Ok(mut dense) = Mpc::new("dense", &sys, &bounds, s.clone()) else {
            continue; // not stabilizable: no pre-stabilizing gain for the dense MPC
        };
        let mut sparse =
            SparseMpc::new("sparse", &sys, &bounds, &s, RiccatiSettings::default()).unwrap();
        let nu = sys.n_inputs();
        let (mut ud, mut us) = (vec![0.0; nu], vec![0.0; nu]);
        let di = dense.step(&x, &r, &mut ud);
        let si = sparse.step(&x, &r, &mut us);
        assert_eq!(di.status, si.status, "trial {trial}: {s:?}");
        if di.status == StepStatus::Infeasible {
            infeasible += 1;
            continue;
        }
        assert_eq!(si.status, StepStatus::Solved, "trial {trial}");
        let info = sparse.last_info().unwrap();
        assert!(
            info.residual <= 1e-9 && info.mu <= 1e-9,
            "trial {trial}: {info:?}"
        );
        let plan = dense.plan().unwrap();
        let scale = 1.0
            + plan
                .inputs
                .iter()
                .chain(plan.states)
                .fold(0.0f64, |m, v| m.max(v.abs()));
        let d = maxdiff(plan.inputs, sparse.solver().inputs())
            .max(maxdiff(plan.states, sparse.solver().states()))
            / scale;
        worst = worst.max(d);
        assert!(
            d <= 1e-8,
            "trial {trial}: plans differ by {d:e} (N = {})",
            s.horizon
        );
        solved += 1;
    }
    assert!(
        solved > 150 && infeasible > 0,
        "{solved} solved, {infeasible} infeasible"
    );
    eprintln!("random systems: {solved} solved, {infeasible} infeasible, plans within {worst:e}");
}

/// The KKT conditions of the sparse problem, checked from the solver's primal and dual
/// variables by dense matrices built here from `A, B, Q, R` and the bounds (not by the
/// solver's own residuals): stationarity, dynamics, row feasibility, complementarity.
#[test]
fn kkt_conditions_hold_at_the_solution() {
    let mut rng = Rng(99);
    for trial in 0..40 {
        let (sys, bounds, s, x, r) = random_case(&mut rng);
        let (nx, nu, n) = (sys.n_states(), sys.n_inputs(), s.horizon);
        let diag = |v: &[f64]| DMatrix::from_diagonal(&DVector::from_column_slice(v));
        let (q, rw) = (diag(&s.q), diag(&s.r));
        let qn = match s.terminal {
            Terminal::None => q.clone(),
            Terminal::Riccati => match colift::control::dare(&sys, &q, &rw) {
                Ok(d) => d.p,
                Err(_) => continue,
            },
        };
        let b0 = s.state_bounds[0];
        let (l1, quad) = match b0.softness {
            Softness::Hard => (colift::control::HARD_PENALTY, 0.0),
            Softness::Soft { l1, quadratic } => (l1, quadratic),
        };
        let problem = StageProblem {
            a: sys.a.clone(),
            b: sys.b.clone(),
            q: q.clone(),
            qn: qn.clone(),
            r: rw.clone(),
            horizon: n,
            u_lower: bounds.lower.clone(),
            u_upper: bounds.upper.clone(),
            bounds: vec![StageBound {
                index: b0.index,
                lower: b0.lower,
                upper: b0.upper,
                l1,
                quadratic: quad,
                hard: b0.softness == Softness::Hard,
            }],
        };
        let mut ipm = RiccatiIpm::new(&problem, RiccatiSettings::default()).unwrap();
        let ur = vec![0.0; nu];
        let info = ipm.solve(&x, &r, &ur, false);
        assert!(
            matches!(info.status, QpStatus::Solved | QpStatus::Infeasible),
            "{info:?}"
        );
        let (u, xs, sl, nud, z) = (
            ipm.inputs(),
            ipm.states(),
            ipm.slacks(),
            ipm.dynamics_multipliers(),
            ipm.row_multipliers(),
        );
        // Dense variable vector w = [u_0..u_{N-1}, x_1..x_N, s_1..s_N].
        let (xo, so) = (n * nu, n * (nu + nx));
        let nw = so + n;
        let mut w = DVector::zeros(nw);
        w.rows_mut(0, xo).copy_from_slice(u);
        w.rows_mut(xo, n * nx).copy_from_slice(xs);
        w.rows_mut(so, n).copy_from_slice(sl);
        let mut h = DMatrix::zeros(nw, nw);
        let mut g = DVector::zeros(nw);
        for k in 0..n {
            h.view_mut((k * nu, k * nu), (nu, nu))
                .copy_from(&(&rw * 2.0));
            let qk = if k + 1 == n { &qn } else { &q };
            h.view_mut((xo + k * nx, xo + k * nx), (nx, nx))
                .copy_from(&(qk * 2.0));
            let lin = qk * DVector::from_column_slice(&r) * -2.0;
            g.rows_mut(xo + k * nx, nx).copy_from(&lin);
            h[(so + k, so + k)] = 2.0 * quad;
            g[so + k] = l1;
        }
        // Dynamics E w = e.
        let mut e = DMatrix::zeros(n * nx, nw);
        let mut rhs = DVector::zeros(n * nx);
        rhs.rows_mut(0, nx)
            .copy_from(&(&sys.a * DVector::from_column_slice(&x)));
        for k in 0..n {
            e.view_mut((k * nx, xo + k * nx), (nx, nx))
                .fill_with_identity();
            e.view_mut((k * nx, k * nu), (nx, nu)).copy_from(&(-&sys.b));
            if k >= 1 {
                e.view_mut((k * nx, xo + (k - 1) * nx), (nx, nx))
                    .copy_from(&(-&sys.a));
            }
        }
        // Rows C w <= d in the solver's order: inputs (stage, upper then lower), then the
        // bound (stage, upper, lower, s >= 0).
        let mut crow: Vec<DVector<f64>> = vec![];
        let mut d = vec![];
        for k in 0..n {
            for j in 0..nu {
                for (sign, v) in [(1.0, bounds.upper[j]), (-1.0, -bounds.lower[j])] {
                    let mut c = DVector::zeros(nw);
                    c[k * nu + j] = sign;
                    crow.push(c);
                    d.push(v);
                }
            }
        }
        for k in 0..n {
            for (sign, v) in [(1.0, b0.upper), (-1.0, -b0.lower), (0.0, 0.0)] {
                let mut c = DVector::zeros(nw);
                c[xo + k * nx + b0.index] = sign;
                c[so + k] = -1.0;
                crow.push(c);
                d.push(v);
            }
        }
        assert_eq!(z.len(), crow.len());
        let mut stat = &h * &w + &g + e.transpose() * DVector::from_column_slice(nud);
        let mut worst_row = 0.0f64;
        let mut worst_comp = 0.0f64;
        for (i, c) in crow.iter().enumerate() {
            stat += c * z[i];
            let slack = d[i] - c.dot(&w);
            worst_row = worst_row.max(-slack);
            assert!(z[i] >= 0.0);
            worst_comp = worst_comp.max((slack * z[i]).abs());
        }
        let dyn_res = (&e * &w - &rhs).amax();
        let scale = 1.0 + g.amax() + (&h * &w).amax();
        assert!(
            stat.amax() <= 1e-8 * scale,
            "trial {trial}: stationarity {:e}",
            stat.amax()
        );
        assert!(
            dyn_res <= 1e-9 * (1.0 + rhs.amax()),
            "trial {trial}: dynamics {dyn_res:e}"
        );
        assert!(
            worst_row <= 1e-9,
            "trial {trial}: a row violated by {worst_row:e}"
        );
        assert!(
            worst_comp <= 1e-8,
            "trial {trial}: complementarity {worst_comp:e}"
        );
    }
}

/// An output reference goes through the same steady-state target as the dense MPC's.
#[test]
fn output_reference_matches_the_dense_target() {
    let sys = study();
    let bounds = InputBounds::study(2);
    let s = MpcSettings::study(StateLayout::new(2), 1.0);
    // Outputs: the two altitudes.
    let mut c = DMatrix::zeros(2, 10);
    c[(0, 6)] = 1.0;
    c[(1, 7)] = 1.0;
    let d = DMatrix::zeros(2, 2);
    let mut dense = s
        .builder(&sys, &bounds)
        .outputs(c.clone(), d.clone())
        .build("d")
        .unwrap();
    let mut sparse = SparseMpc::new("s", &sys, &bounds, &s, RiccatiSettings::default())
        .unwrap()
        .with_outputs(&sys, &c, &d)
        .unwrap();
    let mut x = vec![0.0; 10];
    (x[6], x[7], x[5]) = (4.5, 3.5, 0.3);
    let (mut ud, mut us) = ([0.0; 2], [0.0; 2]);
    let p = StepParams {
        x: &x,
        reference: Reference::Output(&[2.5, 2.5]),
        u_prev: &[0.0, 0.0],
    };
    dense.step_with(&p, &mut ud).unwrap();
    sparse.step_with(&p, &mut us).unwrap();
    assert!(maxdiff(&ud, &us) <= 1e-8, "{ud:?} vs {us:?}");
}

/// A step of the sparse MPC allocates nothing (the counting allocator's peak stays 0).
#[test]
fn a_sparse_step_allocates_nothing() {
    let sys = study();
    let s = MpcSettings::study(StateLayout::new(2), 1.0);
    let mut sparse = SparseMpc::new(
        "s",
        &sys,
        &InputBounds::study(2),
        &s,
        RiccatiSettings::default(),
    )
    .unwrap();
    let states = fig5_states();
    let mut u = [0.0; 2];
    sparse.step(&states[0].0, &states[0].1, &mut u);
    let peak = peak_bytes(|| {
        for (x, r) in &states[..40] {
            sparse.step(x, r, &mut u);
        }
    });
    assert_eq!(peak, 0);
}

/// The shifted warm start (`RiccatiSettings::warm_start`) on fig5's 250 states in run
/// order at N = 12 and 50: the first inputs equal the dense MPC's to 1e-8 as the cold
/// start's do, every step solved, in fewer interior-point iterations in total.
#[test]
fn warm_start_agrees_with_dense_in_fewer_iterations() {
    let sys = study();
    let bounds = InputBounds::study(2);
    let states = fig5_states();
    for horizon in [12, 50] {
        let mut s = MpcSettings::study(StateLayout::new(2), 1.0);
        s.horizon = horizon;
        let mut dense = Mpc::new("dense", &sys, &bounds, s.clone()).unwrap();
        let warm = RiccatiSettings {
            warm_start: true,
            ..Default::default()
        };
        let mut hot = SparseMpc::new("w", &sys, &bounds, &s, warm).unwrap();
        let mut cold = SparseMpc::new("c", &sys, &bounds, &s, RiccatiSettings::default()).unwrap();
        let (mut ud, mut uw, mut uc) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        let (mut iw, mut ic, mut worst) = (0u32, 0u32, 0.0f64);
        for (i, (x, r)) in states.iter().enumerate() {
            dense.step(x, r, &mut ud);
            let wi = hot.step(x, r, &mut uw);
            let ci = cold.step(x, r, &mut uc);
            assert_eq!(wi.status, StepStatus::Solved, "N = {horizon}, state {i}");
            let d = maxdiff(&ud, &uw);
            worst = worst.max(d);
            assert!(
                d <= 1e-8,
                "N = {horizon}, state {i}: dense {ud:?} warm {uw:?}"
            );
            iw += wi.iterations;
            ic += ci.iterations;
        }
        eprintln!(
            "fig5 N = {horizon}: warm start {iw} iterations, cold {ic}; |U0 warm - dense| <= {worst:e}"
        );
        assert!(iw < ic, "warm {iw} vs cold {ic}");
    }
}

/// The AVX2 build of the kernels gives the same bits as the portable one (every sum the
/// same operations in the same order), on every tenth fig5 state at N = 50.
#[test]
fn avx2_and_portable_kernels_agree_to_the_bit() {
    let sys = study();
    let bounds = InputBounds::study(2);
    let mut s = MpcSettings::study(StateLayout::new(2), 1.0);
    s.horizon = 50;
    let mut fast = SparseMpc::new("f", &sys, &bounds, &s, RiccatiSettings::default()).unwrap();
    let mut plain = fast.clone();
    plain.solver_mut().set_avx2(false);
    let (mut uf, mut up) = ([0.0; 2], [0.0; 2]);
    for (x, r) in fig5_states().iter().step_by(10) {
        let (a, b) = (fast.step(x, r, &mut uf), plain.step(x, r, &mut up));
        assert_eq!(a.iterations, b.iterations);
        assert_eq!(uf.map(f64::to_bits), up.map(f64::to_bits));
        let (pf, pp) = (fast.solver().inputs(), plain.solver().inputs());
        assert!(pf.iter().zip(pp).all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}

/// Bad data is a typed error naming the key.
#[test]
fn bad_settings_are_errors() {
    let sys = study();
    let mut s = MpcSettings::study(StateLayout::new(2), 1.0);
    s.horizon = 0;
    assert!(SparseMpc::new(
        "s",
        &sys,
        &InputBounds::study(2),
        &s,
        RiccatiSettings::default()
    )
    .is_err());
    let s = MpcSettings::study(StateLayout::new(2), 1.0);
    let bad = RiccatiSettings {
        max_iterations: 0,
        ..Default::default()
    };
    let e = SparseMpc::new("s", &sys, &InputBounds::study(2), &s, bad).unwrap_err();
    assert!(e.to_string().contains("max_iterations"), "{e}");
    // The iteration limit is a status, with the documented fallback inside the bounds.
    let few = RiccatiSettings {
        max_iterations: 2,
        ..Default::default()
    };
    let mut m = SparseMpc::new("s", &sys, &InputBounds::study(2), &s, few).unwrap();
    let mut x = vec![0.0; 10];
    (x[6], x[7]) = (4.5, 3.5);
    let mut r = vec![0.0; 10];
    (r[6], r[7]) = (2.0, 2.0);
    let mut u = [0.0; 2];
    let info = m.step(&x, &r, &mut u);
    assert_eq!(info.status, StepStatus::MaxIterations);
    assert!(u.iter().all(|v| (-35.0..=30.0).contains(v)));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Random stable and unstable systems with input and state bounds: the sparse first
    /// input equals the dense one to 1e-8 (relative), statuses agree.
    #[test]
    fn sparse_equals_dense(seed in 0u64..1_000_000) {
        let mut rng = Rng(seed);
        let (sys, bounds, s, x, r) = random_case(&mut rng);
        if let Ok(mut dense) = Mpc::new("dense", &sys, &bounds, s.clone()) {
            let mut sparse = SparseMpc::new("sparse", &sys, &bounds, &s, RiccatiSettings::default()).unwrap();
            let nu = sys.n_inputs();
            let (mut ud, mut us) = (vec![0.0; nu], vec![0.0; nu]);
            let di = dense.step(&x, &r, &mut ud);
            let si = sparse.step(&x, &r, &mut us);
            // The dense solver's own iteration limit is no comparison (1 of 3000 random
            // cases, an infeasible hard bound where Clarabel agrees with the sparse plan).
            prop_assume!(di.status != StepStatus::MaxIterations);
            prop_assert_eq!(di.status, si.status);
            if di.status == StepStatus::Solved {
                let scale = 1.0 + ud.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                prop_assert!(maxdiff(&ud, &us) <= 1e-8 * scale, "{:?} vs {:?}", ud, us);
            }
        }
    }
}
