//! Estimation, first step: sensors as data, observability on the study's model, the
//! steady-state and time-varying Kalman filters (Riccati residual, an independent solution,
//! gain convergence, NEES/NIS consistency over a seeded Monte Carlo run), and the typed
//! refusal of an undetectable sensor set.

use colift::estimate::{
    chi_square_95, minimal_sensor_sets, observability, EstimateError, Measured, Requirement,
    Sensor, SensorSet, SteadyStateKalman, TimeVaryingKalman,
};
use colift::lti::{c2d, matrix_rank, obsv, DiscreteSs};
use colift::model::{paper_linear, Params};
use colift::random::Stream;
use nalgebra::{DMatrix, DVector};

fn study() -> DiscreteSs {
    c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap()
}

/// Every sensor: altitude 1 cm, climb rate 2 cm/s, cable angle 5 mrad, camera 1 cm.
fn full() -> SensorSet {
    SensorSet::full(2, 0.01, 0.02, 0.005, 0.01).unwrap()
}

/// Process noise: 1e-4 on the rates, 1e-6 on the positions (per sample).
fn q_w() -> DMatrix<f64> {
    DMatrix::from_diagonal(&DVector::from_fn(
        10,
        |i, _| if i < 5 { 1e-4 } else { 1e-6 },
    ))
}

fn rank(sys: &DiscreteSs, s: &SensorSet) -> usize {
    if s.is_empty() {
        return 0;
    }
    matrix_rank(&obsv(&sys.a, &s.c()).unwrap()).unwrap()
}

#[test]
fn sensor_set_builds_c_and_r_in_state_order_and_validates() {
    let s = full();
    let (c, r) = (s.c(), s.r());
    assert_eq!(c.shape(), (7, 10));
    // Rows: altitude1, climb_rate1, cable_angle1, altitude2, climb_rate2, cable_angle2, camera;
    // X = [x', z1', z2', phi1', phi2', x, z1, z2, phi1, phi2].
    let cols = [6, 1, 8, 7, 2, 9, 5];
    for (i, &j) in cols.iter().enumerate() {
        assert_eq!(c[(i, j)], 1.0, "row {i} ({})", s.names()[i]);
        assert_eq!(c.row(i).sum(), 1.0);
    }
    let sig = [0.01, 0.02, 0.005, 0.01, 0.02, 0.005, 0.01];
    for i in 0..7 {
        assert!((r[(i, i)] - sig[i] * sig[i]).abs() < 1e-18);
    }
    assert_eq!(r.sum(), r.trace());
    let m = |sensor, sigma| Measured { sensor, sigma };
    let e = SensorSet::new(2, vec![m(Sensor::Altitude { drone: 3 }, 0.1)]).unwrap_err();
    assert_eq!(e.to_string(), "sensor `altitude3`: drone 3: must be 1 to 2");
    let e = SensorSet::new(2, vec![m(Sensor::BallCamera, 0.0)]).unwrap_err();
    assert!(matches!(e, EstimateError::SensorSigma { .. }), "{e}");
    let e = SensorSet::new(
        2,
        vec![m(Sensor::BallCamera, 0.1), m(Sensor::BallCamera, 0.2)],
    );
    assert!(matches!(e, Err(EstimateError::DuplicateSensor(_))));
    assert!(full().with_camera_on(3).is_err());
    // Local sensors: the camera counts for its carrier only.
    let s = full().with_camera_on(2).unwrap();
    assert_eq!(
        s.local(1).names(),
        ["altitude1", "climb_rate1", "cable_angle1"]
    );
    assert_eq!(
        s.local(2).names(),
        ["altitude2", "climb_rate2", "cable_angle2", "ball_camera"]
    );
}

#[test]
fn wilson_hilferty_against_chi_square_tables() {
    // (dof, q_0.025, q_0.975, tolerance of the lower, of the upper quantile).
    let table = [
        (3, 0.2158, 9.3484, 0.2, 0.01),
        (10, 3.2470, 20.4832, 0.01, 0.005),
        (100, 74.2219, 129.5612, 1e-3, 1e-3),
        (1000, 914.2572, 1089.5309, 1e-4, 1e-4),
    ];
    for (k, lo, hi, tol_lo, tol_hi) in table {
        let (a, b) = chi_square_95(k);
        println!(
            "k = {k}: relative errors {:.1e}, {:.1e}",
            (a - lo).abs() / lo,
            (b - hi).abs() / hi
        );
        assert!((a - lo).abs() / lo < tol_lo, "k = {k}: {a} vs {lo}");
        assert!((b - hi).abs() / hi < tol_hi, "k = {k}: {b} vs {hi}");
    }
}

#[test]
fn ball_camera_alone_misses_the_common_altitude_and_swing_and_no_filter_runs() {
    let sys = study();
    let cam = SensorSet::new(
        2,
        vec![Measured {
            sensor: Sensor::BallCamera,
            sigma: 0.01,
        }],
    )
    .unwrap();
    let rep = observability(&sys, &cam).unwrap();
    assert_eq!(rep.team.rank, 6);
    assert_eq!(rank(&sys, &cam), 6);
    assert!(!rep.team.detectable);
    assert_eq!(rep.gramian.condition, None);
    // The camera sees the ball relative to the beam: the team moving up together and both
    // cables swinging inward together (the beam stays level) leave it unchanged.
    let dirs: Vec<Vec<&str>> = rep.team.directions.iter().map(|d| d.states()).collect();
    let mut sorted: Vec<Vec<&str>> = dirs
        .iter()
        .map(|d| {
            let mut d = d.clone();
            d.sort();
            d
        })
        .collect();
    sorted.sort();
    assert_eq!(
        sorted,
        [
            vec!["phi1", "phi2"],
            vec!["phi1_dot", "phi2_dot"],
            vec!["z1", "z2"],
            vec!["z1_dot", "z2_dot"]
        ]
    );
    for d in &rep.team.directions {
        // Equal weights: common modes, 1/sqrt(2) each.
        for (_, v) in &d.dominant {
            assert!((v - 0.5f64.sqrt()).abs() < 1e-9, "{d}");
        }
    }
    // Two modes at z = 1 (the common altitude's double integrator), two damped (the swing).
    let on_circle = rep
        .team
        .modes
        .iter()
        .filter(|z| (z.norm() - 1.0).abs() < 1e-6)
        .count();
    assert_eq!(on_circle, 2, "{:?}", rep.team.modes);
    let e = SteadyStateKalman::new(&sys, &cam, &q_w(), &[0.0; 10]).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, EstimateError::Undetectable { .. }), "{msg}");
    assert!(
        msg.contains("0.707 z1_dot + 0.707 z2_dot") && msg.contains("ball_camera"),
        "{msg}"
    );
    let p0 = DMatrix::identity(10, 10);
    assert!(matches!(
        TimeVaryingKalman::new(&sys, &cam, &q_w(), &[0.0; 10], &p0),
        Err(EstimateError::Undetectable { .. })
    ));
}

#[test]
fn full_set_observable_and_each_drone_alone_observes_the_team() {
    let sys = study();
    let rep = observability(&sys, &full()).unwrap();
    assert!(rep.observable());
    assert_eq!(rep.team.rank, 10);
    let cond = rep
        .gramian
        .condition
        .expect("observable: a finite condition");
    assert!(cond > 1.0 && cond.is_finite());
    println!(
        "full set: Gramian over {} samples, condition {cond:.3e}, weakest direction {}",
        rep.gramian.horizon, rep.gramian.weakest
    );
    for d in &rep.per_drone {
        assert_eq!(d.unobservable.rank, 10, "drone {}", d.drone);
        assert_eq!(rank(&sys, &full().local(d.drone)), 10);
    }
    // One altitude alone: detectable, not observable; the directions it misses.
    let alt = full().subset(&[0]);
    let r = observability(&sys, &alt).unwrap();
    println!(
        "altitude1 alone: rank {}, misses {:?}, modes {:?}",
        r.team.rank,
        r.team
            .directions
            .iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>(),
        r.team.modes
    );
    assert_eq!(r.team.rank, rank(&sys, &alt));
    assert!(r.team.detectable && !r.observable());
    // Detectable: a filter runs, keeps the unobservable (damped) directions on record, and
    // its error dynamics (I - L C) A are stable.
    let kf = SteadyStateKalman::new(&sys, &alt, &q_w(), &[0.0; 10]).unwrap();
    assert_eq!(kf.unobservable().directions.len(), 2);
    let e = (DMatrix::identity(10, 10) - kf.gain() * alt.c()) * &sys.a;
    assert!(colift::linalg::spectral_radius(&e).unwrap() < 1.0);
}

#[test]
fn minimal_sensor_sets_of_the_study_model() {
    let sys = study();
    let cand = full();
    let obs = minimal_sensor_sets(&sys, &cand, Requirement::Observable).unwrap();
    let det = minimal_sensor_sets(&sys, &cand, Requirement::Detectable).unwrap();
    let names = |v: &[SensorSet]| v.iter().map(|s| s.names()).collect::<Vec<_>>();
    println!(
        "observable: {:?}\ndetectable: {:?}",
        names(&obs),
        names(&det)
    );
    // Independent check by the rank of obsv: each is observable, none without one sensor.
    for s in &obs {
        let g = observability(&sys, s).unwrap().gramian;
        println!(
            "{:?}: Gramian condition {:.2e}, weakest {}",
            s.names(),
            g.condition.unwrap(),
            g.weakest
        );
        assert_eq!(rank(&sys, s), 10, "{:?}", s.names());
        for drop in 0..s.len() {
            let keep: Vec<usize> = (0..s.len()).filter(|&i| i != drop).collect();
            assert!(
                rank(&sys, &s.subset(&keep)) < 10,
                "{:?} not minimal",
                s.names()
            );
        }
    }
    // Every observable subset of the 7 candidates contains one of them.
    for m in 1u32..128 {
        let idx: Vec<usize> = (0..7).filter(|i| m & (1 << i) != 0).collect();
        let s = cand.subset(&idx);
        if rank(&sys, &s) == 10 {
            assert!(
                obs.iter()
                    .any(|o| o.names().iter().all(|n| s.names().contains(n))),
                "{:?} observable but contains no listed set",
                s.names()
            );
        }
    }
    assert_eq!(
        names(&obs),
        [
            vec!["altitude1", "cable_angle1"],
            vec!["altitude1", "cable_angle2"],
            vec!["cable_angle1", "altitude2"],
            vec!["altitude2", "cable_angle2"],
        ]
    );
    assert_eq!(names(&det), [vec!["altitude1"], vec!["altitude2"]]);
    // 22 candidates (seven drones) are refused before anything is enumerated.
    let sys7 = DiscreteSs::new(DMatrix::identity(30, 30), DMatrix::zeros(30, 7), 0.2).unwrap();
    let seven = SensorSet::full(7, 0.01, 0.02, 0.005, 0.01).unwrap();
    let e = minimal_sensor_sets(&sys7, &seven, Requirement::Observable).unwrap_err();
    assert_eq!(e, EstimateError::TooManyCandidates { given: 22, max: 20 });
}

/// The filter Riccati recursion `P+ = A P A' - A P C' (C P C' + R)^-1 C P A' + Q` iterated
/// from `P = Q` to a fixed point (a different method from the DARE solver's doubling and
/// Newton steps).
fn iterate_riccati(sys: &DiscreteSs, s: &SensorSet, q: &DMatrix<f64>) -> (DMatrix<f64>, usize) {
    let (a, c, r) = (&sys.a, s.c(), s.r());
    let mut p = q.clone();
    for it in 0..100_000 {
        let apc = a * &p * c.transpose();
        let sm = &c * &p * c.transpose() + &r;
        let next = a * &p * a.transpose() - &apc * sm.try_inverse().unwrap() * apc.transpose() + q;
        let next = (&next + next.transpose()) * 0.5;
        if (&next - &p).amax() <= 1e-15 * p.amax() {
            return (next, it);
        }
        p = next;
    }
    panic!("Riccati recursion did not converge");
}

#[test]
fn steady_state_gain_solves_the_filter_riccati_equation_and_agrees_with_the_recursion() {
    let sys = study();
    for s in [
        full(),
        full().subset(&[0, 2]),
        full().subset(&[0, 1, 3, 4, 6]),
    ] {
        let kf = SteadyStateKalman::new(&sys, &s, &q_w(), &[0.0; 10]).unwrap();
        let p = kf.prior_covariance();
        let (a, c, r, q) = (&sys.a, s.c(), s.r(), q_w());
        let apc = a * p * c.transpose();
        let sm = &c * p * c.transpose() + &r;
        let f =
            a * p * a.transpose() - p - &apc * sm.clone().try_inverse().unwrap() * apc.transpose()
                + &q;
        let rel = f.norm() / p.norm();
        assert!(rel < 1e-10, "{:?}: residual {rel:e}", s.names());
        assert!(kf.riccati_residual() < 1e-10);
        let (pi, its) = iterate_riccati(&sys, &s, &q);
        let diff = (&pi - p).amax() / p.amax();
        println!(
            "{:?}: residual {rel:.1e}, recursion {its} steps, difference {diff:.1e}",
            s.names()
        );
        assert!(diff < 1e-8, "{:?}: {diff:e}", s.names());
        // L = P C' S^-1, and the estimator error dynamics (I - L C) A are stable.
        let l = p * c.transpose() * sm.try_inverse().unwrap();
        assert!((&l - kf.gain()).amax() < 1e-9 * l.amax());
        let e = (DMatrix::identity(10, 10) - kf.gain() * &c) * a;
        assert!(colift::linalg::spectral_radius(&e).unwrap() < 1.0);
    }
}

#[test]
fn time_varying_gain_converges_to_the_steady_state_gain_and_sequential_equals_batch() {
    let sys = study();
    let s = full();
    let ss = SteadyStateKalman::new(&sys, &s, &q_w(), &[0.0; 10]).unwrap();
    let p0 = DMatrix::identity(10, 10) * 10.0;
    let mut tv = TimeVaryingKalman::new(&sys, &s, &q_w(), &[0.0; 10], &p0).unwrap();
    let y = [0.0; 7];
    let all = [true; 7];
    let mut gaps = Vec::new();
    for k in 0..400 {
        tv.predict(&[0.0, 0.0]);
        tv.update(&y, &all);
        let gap = (tv.last_gain().unwrap() - ss.gain()).amax() / ss.gain().amax();
        if [0, 10, 50, 100, 399].contains(&k) {
            gaps.push((k, gap));
        }
    }
    println!("relative gain gap by step: {gaps:?}");
    assert!(gaps[0].1 > 1e-3, "starts away from the steady state");
    assert!(gaps.last().unwrap().1 < 1e-10, "{gaps:?}");
    assert!(
        (tv.covariance() - ss.posterior_covariance()).amax()
            < 1e-10 * ss.posterior_covariance().amax()
    );

    // One update with all rows, sequential, against the batch formula from the same prior.
    let mut tv = TimeVaryingKalman::new(&sys, &s, &q_w(), &[0.1; 10], &p0).unwrap();
    tv.predict(&[1.0, -2.0]);
    let (x_prior, p_prior) = (
        DVector::from_column_slice(tv.state()),
        tv.covariance().clone(),
    );
    let yv = DVector::from_column_slice(&[0.3, -0.1, 0.02, 0.2, 0.05, -0.01, 0.1]);
    let info = tv.update(yv.as_slice(), &all);
    let (c, r) = (s.c(), s.r());
    let sm = &c * &p_prior * c.transpose() + r;
    let si = sm.try_inverse().unwrap();
    let l = &p_prior * c.transpose() * &si;
    let nu = &yv - &c * &x_prior;
    let x_batch = &x_prior + &l * &nu;
    let p_batch = &p_prior - &l * &c * &p_prior;
    assert!((DVector::from_column_slice(tv.state()) - x_batch).amax() < 1e-10);
    assert!((tv.covariance() - p_batch).amax() < 1e-10 * p_prior.amax());
    assert!((info.nis - (nu.transpose() * &si * &nu)[0]).abs() < 1e-9 * info.nis);
    assert_eq!((info.rows_used, info.rows_rejected), (7, 0));
}

#[test]
fn missing_and_multi_rate_measurements() {
    let sys = study();
    let s = full();
    let p0 = DMatrix::identity(10, 10);
    let mut tv = TimeVaryingKalman::new(&sys, &s, &q_w(), &[0.0; 10], &p0).unwrap();
    tv.predict(&[0.0, 0.0]);
    let (x, p) = (tv.state().to_vec(), tv.covariance().clone());
    // No valid row: nothing changes. A NaN on a valid row is skipped and counted.
    let info = tv.update(&[f64::NAN; 7], &[false; 7]);
    assert_eq!((info.rows_used, info.nis), (0, 0.0));
    assert_eq!(tv.state(), &x[..]);
    assert_eq!(tv.covariance(), &p);
    let mut y = [0.0; 7];
    y[6] = f64::NAN;
    let info = tv.update(&y, &[true; 7]);
    assert_eq!((info.rows_used, info.rows_rejected), (6, 1));
    // The camera every 5th sample and drone 2's sensors dropping every 3rd: the covariance
    // stays bounded and above the all-sensor steady state.
    let ss = SteadyStateKalman::new(&sys, &s, &q_w(), &[0.0; 10]).unwrap();
    for k in 0..500usize {
        tv.predict(&[0.0, 0.0]);
        let d2 = k % 3 != 0;
        tv.update(&[0.0; 7], &[true, true, true, d2, d2, d2, k % 5 == 0]);
    }
    let tr = tv.covariance().trace();
    assert!(tr.is_finite() && tr < 1.0, "{tr}");
    assert!(tr > ss.posterior_covariance().trace());
}

/// A seeded Monte Carlo run of the linear model with the filter: mean NEES (state error
/// against the posterior covariance) and mean NIS over `runs` runs and `steps` samples.
fn monte_carlo(
    q_true: &DMatrix<f64>,
    q_filter: &DMatrix<f64>,
    runs: u64,
    steps: usize,
) -> (f64, f64) {
    let sys = study();
    let s = full();
    let (n, p) = (10, s.len());
    let p0 = DMatrix::from_diagonal(&DVector::from_fn(n, |i, _| if i < 5 { 0.01 } else { 0.04 }));
    let lq = q_true.clone().cholesky().unwrap().l();
    let lp0 = p0.clone().cholesky().unwrap().l();
    let sig: Vec<f64> = s.sensors().iter().map(|m| m.sigma).collect();
    let (mut nees, mut nis) = (0.0, 0.0);
    for run in 0..runs {
        let mut g0 = Stream::new(20261213, run, "estimate-initial");
        let mut gw = Stream::new(20261213, run, "estimate-process");
        let mut gv = Stream::new(20261213, run, "estimate-measurement");
        let x0_hat = DVector::from_fn(n, |i, _| if i == 6 || i == 7 { 2.0 } else { 0.0 });
        let mut x = &x0_hat + &lp0 * DVector::from_fn(n, |_, _| g0.normal());
        let mut kf = TimeVaryingKalman::new(&sys, &s, q_filter, x0_hat.as_slice(), &p0).unwrap();
        let c = s.c();
        for k in 0..steps {
            // A deterministic input exercising B.
            let u = [0.5 * (0.1 * k as f64).sin(), -0.5 * (0.07 * k as f64).cos()];
            if k > 0 {
                x = &sys.a * &x
                    + &sys.b * DVector::from_column_slice(&u)
                    + &lq * DVector::from_fn(n, |_, _| gw.normal());
                kf.predict(&u);
            }
            let y = &c * &x + DVector::from_fn(p, |i, _| sig[i] * gv.normal());
            nis += kf.update(y.as_slice(), &[true; 7]).nis;
            let e = &x - DVector::from_column_slice(kf.state());
            let pinv = kf.covariance().clone().cholesky().unwrap().inverse();
            nees += (e.transpose() * pinv * &e)[0];
        }
    }
    let count = (runs as usize * steps) as f64;
    (nees / count, nis / count)
}

/// NEES and NIS consistency. Bounds: the mean of `M = runs x steps` values of `chi2(k)` lies
/// in `chi_square_95(M k) / M` with 95 % probability if they were independent (Wilson-Hilferty,
/// relative error < 1e-4 at these degrees of freedom); values of one run are correlated in
/// time, so the bound used is that of the `runs` independent values at one sample
/// (`chi_square_95(runs k) / runs`), which the time average (of smaller variance) meets
/// with at least that probability in practice. Seeded: the run is reproducible.
#[test]
fn nees_and_nis_lie_in_their_chi_square_bounds_and_a_mistuned_filter_does_not() {
    let (runs, steps) = (100u64, 60usize);
    let (nees, nis) = monte_carlo(&q_w(), &q_w(), runs, steps);
    let (n, p) = (10usize, 7usize);
    let (lo_x, hi_x) = chi_square_95(runs as usize * n);
    let (lo_y, hi_y) = chi_square_95(runs as usize * p);
    let (lo_x, hi_x, lo_y, hi_y) = (
        lo_x / runs as f64,
        hi_x / runs as f64,
        lo_y / runs as f64,
        hi_y / runs as f64,
    );
    println!("NEES {nees:.3} in [{lo_x:.3}, {hi_x:.3}], NIS {nis:.3} in [{lo_y:.3}, {hi_y:.3}]");
    assert!(
        lo_x <= nees && nees <= hi_x,
        "NEES {nees} outside [{lo_x}, {hi_x}]"
    );
    assert!(
        lo_y <= nis && nis <= hi_y,
        "NIS {nis} outside [{lo_y}, {hi_y}]"
    );
    // The same test catches a filter that trusts its model 100 times too much.
    let (nees_bad, nis_bad) = monte_carlo(&q_w(), &(q_w() * 0.01), runs, steps);
    println!("mistuned (Q_w / 100): NEES {nees_bad:.3}, NIS {nis_bad:.3}");
    assert!(nees_bad > hi_x && nis_bad > hi_y);
}

#[test]
fn filter_steps_allocate_nothing() {
    let sys = study();
    let s = full();
    let mut ss = SteadyStateKalman::new(&sys, &s, &q_w(), &[0.0; 10]).unwrap();
    let p0 = DMatrix::identity(10, 10);
    let mut tv = TimeVaryingKalman::new(&sys, &s, &q_w(), &[0.0; 10], &p0).unwrap();
    let y = [0.1, 0.0, 0.01, 0.2, 0.0, -0.01, 0.05];
    let mask = [true, false, true, true, true, false, true];
    let bytes = crate::alloc::peak_bytes(|| {
        for _ in 0..50 {
            ss.predict(&[1.0, 2.0]);
            ss.update(&y);
            tv.predict(&[1.0, 2.0]);
            tv.update(&y, &mask);
        }
    });
    assert_eq!(bytes, 0);
}
