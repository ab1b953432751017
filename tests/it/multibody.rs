//! The nonlinear multibody model: its study variant against the study's matrices, the
//! integrator against closed forms, energy and constraints, hand-derivable physics.

use colift::model::{paper_linear, Ball, Multibody, Params, Variant};
use nalgebra::DMatrix;

fn rel_diff(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).amax() / b.amax()
}

#[test]
fn paper_variant_linearizes_to_the_study_matrices() {
    let mut other = Params::study();
    other.m_ball = 0.35;
    other.m_beam = 2.5;
    other.half_length = 1.4;
    other.m_drones = vec![7.0, 12.5];
    other.cable = 0.6;
    other.damping = 0.8;
    other.gravity = 9.7;
    for p in [Params::study(), other] {
        let lin = Multibody::new(&p, Variant::Paper, Ball::Sliding)
            .unwrap()
            .linearize()
            .unwrap();
        let want = paper_linear(&p).unwrap();
        let (da, db) = (
            rel_diff(&lin.full.a, &want.a),
            rel_diff(&lin.full.b, &want.b),
        );
        assert!(
            da < 1e-9 && db < 1e-9,
            "A off by {da:e}, B by {db:e} (relative)"
        );
        assert_eq!(lin.minimal.a.nrows(), 10);
    }
}
