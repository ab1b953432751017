//! The Riccati solver by its residual and by the closed-loop poles, never by copied numbers.

use colift::control::{
    dare, dare_cross, dlqr, dlqr_cross, riccati_residual, DareProblem, LqrError,
};
use colift::lti::{c2d, DiscreteSs};
use colift::model::{paper_linear, Params};
use nalgebra::DMatrix;
use proptest::prelude::*;

fn study() -> DiscreteSs {
    c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap()
}

#[test]
fn study_lqr_solves_riccati_and_stabilizes() {
    let sys = study();
    for r in [0.008, 0.004, 0.001] {
        let q = DMatrix::identity(10, 10);
        let r = DMatrix::identity(2, 2) * r;
        let lqr = dlqr(&sys, &q, &r).unwrap();
        assert!(lqr.residual <= 1e-10, "residual {}", lqr.residual);
        assert!((riccati_residual(&sys, &q, &r, &lqr.p) - lqr.residual).abs() < 1e-14);
        assert!(lqr.closed_loop_poles.iter().all(|p| p.norm() < 1.0));
        // P is symmetric positive definite.
        assert!((&lqr.p - lqr.p.transpose()).amax() < 1e-9 * lqr.p.amax());
        assert!(lqr.p.clone().cholesky().is_some());
    }
}

#[test]
fn scalar_dare_matches_closed_form() {
    // x+ = a x + b u, cost q x^2 + r u^2: p solves b^2 p^2 + (r - a^2 r - q b^2) p - q r = 0.
    let (a, b, q, r) = (1.3, 0.5, 2.0, 0.7);
    let sys = DiscreteSs::new(
        DMatrix::from_element(1, 1, a),
        DMatrix::from_element(1, 1, b),
        1.0,
    )
    .unwrap();
    let d = dare(
        &sys,
        &DMatrix::from_element(1, 1, q),
        &DMatrix::from_element(1, 1, r),
    )
    .unwrap();
    let (qa, qb, qc) = (b * b, r - a * a * r - q * b * b, -q * r);
    let p = (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
    assert!((d.p[(0, 0)] - p).abs() < 1e-12 * p);
}

#[test]
fn unstabilizable_pair_is_a_typed_error() {
    let sys = DiscreteSs::new(
        DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 0.5]),
        DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        1.0,
    )
    .unwrap();
    let e = dlqr(&sys, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1)).unwrap_err();
    assert!(
        matches!(e, LqrError::NotStabilizable(l) if (l.re - 2.0).abs() < 1e-12),
        "{e:?}"
    );
}

#[test]
fn non_positive_definite_r_is_a_typed_error() {
    let sys = study();
    for r in [
        DMatrix::identity(2, 2) * 0.0,
        DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]),
        DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0]),
    ] {
        assert!(matches!(
            dlqr(&sys, &DMatrix::identity(10, 10), &r),
            Err(LqrError::RNotPositiveDefinite)
        ));
    }
    assert!(matches!(
        dlqr(
            &sys,
            &(DMatrix::identity(10, 10) * -1.0),
            &DMatrix::identity(2, 2)
        ),
        Err(LqrError::QNotPositiveSemidefinite)
    ));
    assert!(matches!(
        dlqr(&sys, &DMatrix::identity(3, 3), &DMatrix::identity(2, 2)),
        Err(LqrError::Dimension(_))
    ));
}

fn system() -> impl Strategy<Value = (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> {
    (2usize..7, 1usize..4).prop_flat_map(|(n, m)| {
        (
            proptest::collection::vec(-1.5f64..1.5, n * n),
            proptest::collection::vec(-1.0f64..1.0, n * m),
            proptest::collection::vec(-1.0f64..1.0, n * n),
            proptest::collection::vec(-1.0f64..1.0, m * m),
        )
            .prop_map(move |(a, b, c, d)| {
                let c = DMatrix::from_vec(n, n, c);
                let d = DMatrix::from_vec(m, m, d);
                (
                    DMatrix::from_vec(n, n, a),
                    DMatrix::from_vec(n, m, b),
                    c.transpose() * &c + DMatrix::identity(n, n) * 1e-3,
                    d.transpose() * &d + DMatrix::identity(m, m) * 1e-2,
                )
            })
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Random (generically controllable) systems: the stabilizing solution, to 1e-10 relative
    /// or to what the problem's conditioning allows ([`attainable_residual`]).
    #[test]
    fn random_systems_solve_riccati((a, b, q, r) in system()) {
        let sys = DiscreteSs::new(a, b, 1.0).unwrap();
        match dlqr(&sys, &q, &r) {
            Ok(lqr) => {
                let bound = attainable_residual(&sys, &lqr.k);
                prop_assert!(lqr.residual <= bound, "residual {} > {bound}", lqr.residual);
                prop_assert!(lqr.closed_loop_poles.iter().all(|p| p.norm() < 1.0));
            }
            // A random pair can be (numerically) unstabilizable; then the PBH test must say so.
            Err(LqrError::NotStabilizable(_)) => {}
            Err(e) => prop_assert!(false, "unexpected error {e:?}"),
        }
    }
}

/// The residual bound of the random-system test: 1e-10 relative, raised to `1e-10 eps
/// cond(I - A_cl' (x) A_cl')` where that is above 1. Newton's correction comes from the
/// Stein equation `A_cl' X A_cl - X = -F`, solved in floating point with a forward error of
/// about `eps cond` relative, so no polish reaches below that (where `eps cond` is below 1
/// the bound is the plain 1e-10).
fn attainable_residual(sys: &DiscreteSs, k: &DMatrix<f64>) -> f64 {
    let n = sys.n_states();
    let acl = &sys.a - &sys.b * k;
    let stein =
        DMatrix::<f64>::identity(n * n, n * n) - acl.transpose().kronecker(&acl.transpose());
    let sv = stein.singular_values();
    let cond = sv.max() / sv.min();
    1e-10 * (f64::EPSILON * cond).max(1.0)
}

/// An instance proptest found (1 in about 10,000 random systems): a nearly uncontrollable
/// unstable pair, `|P|` 1.4e9 against `|Q|` 3 (`cond(P)` 1.4e9), whose Stein operator at the
/// solution has condition 3e17. colift reaches 1.8e-10 relative; scipy's
/// `solve_discrete_are` 6.1e-9 on the same data. Below the conditioning bound, and stable.
#[test]
fn nearly_uncontrollable_instance_reaches_its_attainable_residual() {
    #[rustfmt::skip]
    let a = DMatrix::from_vec(4, 4, vec![
        0.3348226210050131, -0.2731624702718456, -1.2124650709201061, 0.4243601847935955,
        -0.7454770461370129, 1.0998094941471488, -1.3385084651247465, -1.3301585251109538,
        1.3957549449035616, -1.403776377895418, -1.4065128032705587, -1.120833829971694,
        -0.40991790213069423, -0.7332914956058821, 0.16100880407820792, 1.3291168485902645]);
    let b = DMatrix::from_vec(
        4,
        1,
        vec![
            -0.9027673510938272,
            -0.7485904058114421,
            -0.04490257921761091,
            -0.9149335011639861,
        ],
    );
    #[rustfmt::skip]
    let q = DMatrix::from_vec(4, 4, vec![
        0.27631397570063665, 0.19683303756413373, 0.32116949486448526, 0.1701678275092994,
        0.19683303756413373, 1.2037637705429887, 0.13040229835598238, 0.07621586195785968,
        0.32116949486448526, 0.13040229835598238, 1.1673977818829784, 1.1585145594374187,
        0.1701678275092994, 0.07621586195785968, 1.1585145594374187, 1.5278124263901467]);
    let r = DMatrix::from_element(1, 1, 0.1158692032550614);
    let sys = DiscreteSs::new(a, b, 1.0).unwrap();
    let lqr = dlqr(&sys, &q, &r).unwrap();
    let bound = attainable_residual(&sys, &lqr.k);
    assert!(
        bound > 1e-9,
        "the instance is ill-conditioned: bound {bound:e}"
    );
    assert!(lqr.residual <= 1e-9, "residual {:e}", lqr.residual);
    assert!(
        lqr.residual <= bound,
        "residual {:e} > {bound:e}",
        lqr.residual
    );
    assert!(lqr.closed_loop_poles.iter().all(|p| p.norm() < 1.0));
    assert!(
        lqr.p.amax() > 1e8,
        "the solution is large: {:e}",
        lqr.p.amax()
    );
}

/// An instance proptest found: P ~ 1e5 against Q = 1e-3 I, where a 1e-9 relative error in P
/// already gives a residual of 1e-3; Newton's correction form still reaches 1e-11.
#[test]
fn ill_conditioned_instance_is_polished() {
    #[rustfmt::skip]
    let a = DMatrix::from_vec(3, 3, vec![
        0.9663195619911933, -0.3879808394190035, -1.4222078596435996,
        -1.2876212596310816, 1.4029524237462072, 0.06848877394385505,
        -0.8368477723857601, 0.27815118580129083, 1.4001892230468638]);
    let b = DMatrix::from_vec(
        3,
        1,
        vec![0.37401480114479846, 0.7113679424704796, -0.4342060377781121],
    );
    let sys = DiscreteSs::new(a, b, 1.0).unwrap();
    let l = dlqr(
        &sys,
        &(DMatrix::identity(3, 3) * 1e-3),
        &(DMatrix::identity(1, 1) * 0.01),
    )
    .unwrap();
    assert!(l.residual <= 1e-11, "residual {:e}", l.residual);
}

fn scalar(a: f64, b: f64) -> DiscreteSs {
    DiscreteSs::new(
        DMatrix::from_element(1, 1, a),
        DMatrix::from_element(1, 1, b),
        1.0,
    )
    .unwrap()
}

fn one(v: f64) -> DMatrix<f64> {
    DMatrix::from_element(1, 1, v)
}

/// Stabilizing root of the scalar DARE `b^2 p^2 + (r - a^2 r - q b^2) p - q r = 0`.
fn scalar_root(a: f64, b: f64, q: f64, r: f64) -> f64 {
    let (qa, qb, qc) = (b * b, r - a * a * r - q * b * b, -q * r);
    (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa)
}

/// R = 0 on the study: singular R, but R + B'PB > 0 (B has full column rank, P >= Q > 0);
/// the classic `dlqr` refuses it, the general problem solves it.
#[test]
fn singular_r_on_the_study_solves() {
    let sys = study();
    let (q, r) = (DMatrix::identity(10, 10), DMatrix::zeros(2, 2));
    let l = dlqr_cross(DareProblem {
        sys: &sys,
        q: &q,
        r: &r,
        s: None,
    })
    .unwrap();
    assert!(l.residual <= 1e-10, "residual {:e}", l.residual);
    assert!((riccati_residual(&sys, &q, &r, &l.p) - l.residual).abs() <= 1e-10);
    assert!(l.closed_loop_poles.iter().all(|p| p.norm() < 1.0));
}

/// x+ = 2x + u with Q = 0: the mode is unstable and unweighted. P = 0 solves the equation but
/// leaves the closed loop at 2; the stabilizing solution is p = 3 (p^2 - 3p = 0).
#[test]
fn unweighted_unstable_mode_gets_the_stabilizing_solution() {
    let d = dare(&scalar(2.0, 1.0), &one(0.0), &one(1.0)).unwrap();
    assert!((d.p[(0, 0)] - 3.0).abs() < 1e-12, "p = {}", d.p[(0, 0)]);
    assert!((d.spectral_radius - 0.5).abs() < 1e-12);
    let l = dlqr(&scalar(2.0, 1.0), &one(0.0), &one(1.0)).unwrap();
    assert!((l.k[(0, 0)] - 1.5).abs() < 1e-12);
}

/// x+ = x + u with Q = 0: the only solution is p = 0 with the closed loop at 1: no
/// stabilizing solution, a typed error (also on the study with Q = 0, its altitudes being
/// integrators).
#[test]
fn unit_circle_mode_without_weight_has_no_stabilizing_solution() {
    let e = dare(&scalar(1.0, 1.0), &one(0.0), &one(1.0)).unwrap_err();
    assert!(matches!(e, LqrError::NoStabilizingSolution { .. }), "{e:?}");
    let e = dlqr(
        &study(),
        &DMatrix::zeros(10, 10),
        &(DMatrix::identity(2, 2) * 0.004),
    )
    .unwrap_err();
    assert!(matches!(e, LqrError::NoStabilizingSolution { .. }), "{e:?}");
}

/// Cross term: with `u = v - (s/r) x` the problem becomes `a_s = a - b s / r`,
/// `q_s = q - s^2 / r` without cross term, whose closed form is known.
#[test]
fn cross_term_matches_the_transformed_closed_form() {
    let (a, b, q, r, s) = (1.3, 0.5, 2.0, 0.7, 0.4);
    let sys = scalar(a, b);
    let d = dare_cross(DareProblem {
        sys: &sys,
        q: &one(q),
        r: &one(r),
        s: Some(&one(s)),
    })
    .unwrap();
    let p = scalar_root(a - b * s / r, b, q - s * s / r, r);
    assert!(
        (d.p[(0, 0)] - p).abs() < 1e-12 * p,
        "{} vs {p}",
        d.p[(0, 0)]
    );
    // s = 2 makes the cost indefinite: both real roots (-2.99, -3.48) leave r + b^2 p < 0, so
    // no admissible solution exists.
    let e = dare_cross(DareProblem {
        sys: &sys,
        q: &one(q),
        r: &one(r),
        s: Some(&one(2.0)),
    })
    .unwrap_err();
    assert!(
        matches!(
            e,
            LqrError::SingularGain | LqrError::NoStabilizingSolution { .. }
        ),
        "{e:?}"
    );
}

/// Weights near the overflow limit are solved in scale (the residual stays finite) and
/// non-finite data are named.
#[test]
fn extreme_weights_are_solved_or_named() {
    let sys = study();
    let r = DMatrix::identity(2, 2) * 0.004;
    let l = dlqr(&sys, &(DMatrix::identity(10, 10) * 1e300), &r).unwrap();
    assert!(l.residual <= 1e-10 && l.p.iter().all(|v| v.is_finite()));
    assert!(l.closed_loop_poles.iter().all(|p| p.norm() < 1.0));
    let e = dlqr(&sys, &(DMatrix::identity(10, 10) * 1e308), &(&r * 1e308)).unwrap_err();
    assert!(matches!(e, LqrError::Overflow(_)), "{e:?}");
    let e = dlqr(&sys, &(DMatrix::identity(10, 10) * f64::INFINITY), &r).unwrap_err();
    assert_eq!(e, LqrError::NonFinite("Q"));
}

/// `gravity = 1e-300` looped forever in nalgebra's Schur form (the PBH test): every
/// decomposition is bounded now, so the design returns (an error: the ball no longer feels
/// the beam's tilt).
#[test]
fn vanishing_gravity_returns() {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        // The study's model at g = 1e-300: its gravity terms are linear in g.
        let mut a = paper_linear(&Params::study()).unwrap().a;
        a.view_mut((0, 5), (5, 5)).scale_mut(1e-300 / 9.81);
        let sys =
            colift::lti::ContinuousSs::new(a, paper_linear(&Params::study()).unwrap().b).unwrap();
        let d = c2d(&sys, 0.2).unwrap();
        let q = DMatrix::identity(10, 10);
        let r = DMatrix::identity(2, 2) * 0.004;
        let _ = tx.send(dlqr(&d, &q, &r).map(|l| l.residual));
    });
    let res = rx
        .recv_timeout(std::time::Duration::from_secs(60))
        .expect("dlqr did not return within 60 s");
    // Without gravity the ball's mode is a double integrator B cannot reach.
    assert!(matches!(res, Err(LqrError::NotStabilizable(_))), "{res:?}");
}

/// A short sampling period makes `B` small but not zero: the PBH tolerance counts round-offs
/// of the data, so `Ts = 1e-9` was "not stabilizable" and now solves.
#[test]
fn short_sampling_period_is_not_called_unstabilizable() {
    let sys = c2d(&paper_linear(&Params::study()).unwrap(), 1e-9).unwrap();
    let l = dlqr(
        &sys,
        &DMatrix::identity(10, 10),
        &(DMatrix::identity(2, 2) * 0.004),
    )
    .unwrap();
    assert!(l.residual <= 1e-12, "residual {:e}", l.residual);
    assert!(l.closed_loop_poles.iter().all(|p| p.norm() < 1.0));
}
