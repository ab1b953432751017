//! The Riccati solver by its residual and by the closed-loop poles, never by copied numbers.

use colift::control::{dare, dlqr, riccati_residual, LqrError};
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

    /// Random (generically controllable) systems: the stabilizing solution, to 1e-10 relative.
    #[test]
    fn random_systems_solve_riccati((a, b, q, r) in system()) {
        let sys = DiscreteSs::new(a, b, 1.0).unwrap();
        match dlqr(&sys, &q, &r) {
            Ok(lqr) => {
                prop_assert!(lqr.residual <= 1e-10, "residual {}", lqr.residual);
                prop_assert!(lqr.closed_loop_poles.iter().all(|p| p.norm() < 1.0));
            }
            // A random pair can be (numerically) unstabilizable; then the PBH test must say so.
            Err(LqrError::NotStabilizable(_)) => {}
            Err(e) => prop_assert!(false, "unexpected error {e:?}"),
        }
    }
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
