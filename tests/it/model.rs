//! The study's model against an independent symbolic Lagrangian derivation
//! (sympy, paper variant: beam kinetic mass counted twice, closure off), evaluated to 17 digits.

use colift::model::{paper_linear, Params};

fn check(p: &Params, a_pos: [[f64; 5]; 5], b_pos: [[f64; 2]; 5]) {
    let sys = paper_linear(p).unwrap();
    for i in 0..5 {
        for j in 0..5 {
            let want = a_pos[i][j];
            let got = sys.a[(i, 5 + j)];
            assert!(
                (got - want).abs() <= 1e-13 * want.abs().max(1.0),
                "A[{i},{}] = {got}, symbolic {want}",
                5 + j
            );
            // The rate block is M = diag(0, 0, 0, -mu, -mu); the position rows integrate the rates.
            let m = if i == j && i >= 3 { -p.damping } else { 0.0 };
            assert_eq!(sys.a[(i, j)], m);
            assert_eq!(sys.a[(5 + i, j)], if i == j { 1.0 } else { 0.0 });
            assert_eq!(sys.a[(5 + i, 5 + j)], 0.0);
        }
        for j in 0..2 {
            let want = b_pos[i][j];
            assert!(
                (sys.b[(i, j)] - want).abs() <= 1e-15,
                "B[{i},{j}] = {}, symbolic {want}",
                sys.b[(i, j)]
            );
            assert_eq!(sys.b[(5 + i, j)], 0.0);
        }
    }
}

#[test]
fn study_parameters_match_symbolic_derivation() {
    #[rustfmt::skip]
    check(&Params::study(),
        [[0.0, 4.9663125, -4.9663125, 2.5138125, -2.5138125],
         [0.043279411764705879, 0.0, 0.0, 0.0, 0.0],
         [-0.043279411764705886, 0.0, 0.0, 0.0, 0.0],
         [0.0, -0.0613125, 0.0613125, -10.05525, -5.027625],
         [0.0, 0.0613125, -0.0613125, -5.027625, -10.05525]],
        [[0.0, 0.0], [0.079704835670923180, -0.0085304584467238848], [-0.0085304584467238848, 0.079704835670923180], [0.0, 0.0], [0.0, 0.0]]);
}

#[test]
fn other_parameters_match_symbolic_derivation() {
    let p = Params {
        m_ball: 0.3,
        m_beam: 2.5,
        half_length: 1.4,
        m_drones: vec![8.0, 12.0],
        cable: 0.7,
        damping: 0.3,
        gravity: 9.81,
    };
    #[rustfmt::skip]
    check(&p,
        [[0.0, 3.7137857142857147, -3.7137857142857147, 2.7468000000000004, -2.7468000000000004],
         [0.11573965370676927, 0.0, 0.0, 0.0, 0.0],
         [-0.084138383070108708, 0.0, 0.0, 0.0, 0.0],
         [0.0, -0.30030612244897964, 0.30030612244897964, -15.696000000000002, -7.8480000000000008],
         [0.0, 0.30030612244897964, -0.30030612244897964, -7.8480000000000008, -15.696000000000002]],
        [[0.0, 0.0], [0.10328844347009081, -0.0068274350140933287], [-0.0068274350140933287, 0.073222674600689000], [0.0, 0.0], [0.0, 0.0]]);
}

#[test]
fn bad_parameters_name_field_and_value() {
    let cases: Vec<(Params, &str)> = vec![
        (
            Params {
                m_ball: -0.1,
                ..Params::study()
            },
            "m_ball",
        ),
        (
            Params {
                m_beam: f64::NAN,
                ..Params::study()
            },
            "m_beam",
        ),
        (
            Params {
                half_length: 0.0,
                ..Params::study()
            },
            "half_length",
        ),
        (
            Params {
                cable: f64::INFINITY,
                ..Params::study()
            },
            "cable",
        ),
        (
            Params {
                damping: -1.0,
                ..Params::study()
            },
            "damping",
        ),
        (
            Params {
                m_drones: vec![10.0, -3.0],
                ..Params::study()
            },
            "m_drones[1]",
        ),
        (
            Params {
                m_drones: vec![10.0],
                ..Params::study()
            },
            "m_drones",
        ),
    ];
    for (p, field) in cases {
        let e = paper_linear(&p).unwrap_err();
        assert_eq!(e.field, field);
        assert!(
            e.to_string().contains(field) && e.to_string().contains("must be"),
            "{e}"
        );
    }
    let e = paper_linear(&Params {
        m_drones: vec![10.0; 3],
        ..Params::study()
    })
    .unwrap_err();
    assert!(e.to_string().contains("exactly two drones"), "{e}");
}

#[test]
fn study_model_is_stabilizable_but_not_controllable() {
    // Two modes of the study's model are uncontrollable (found by the rank test; they are
    // damped cable modes, so the LQR still exists).
    let sys = paper_linear(&Params::study()).unwrap();
    assert_eq!(sys.controllability_rank(), 8);
    // One unstable real pole: the ball rolling off the tilted beam, sqrt(c1 * a1 ...) ~ 0.81 1/s.
    let unstable: Vec<_> = sys.poles().into_iter().filter(|p| p.re > 1e-6).collect();
    assert_eq!(unstable.len(), 1);
    assert!((unstable[0].re - 0.80765).abs() < 1e-4);
}
