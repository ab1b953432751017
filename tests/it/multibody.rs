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

use colift::ode::Tolerances;
use colift::sim::{MultibodyPlant, Plant};
use proptest::prelude::*;

const TIGHT: Tolerances = Tolerances {
    rtol: 1e-12,
    atol: 1e-12,
    max_step: 0.02,
};

/// `[q'; q]` from coordinates `q = [x, z1, z2, phi1, phi2]` at rest.
fn at_rest(q: [f64; 5]) -> Vec<f64> {
    let mut x = vec![0.0; 10];
    x[5..].copy_from_slice(&q);
    x
}

#[test]
fn energy_is_conserved_without_damping_and_the_chain_stays_closed() {
    let mut p = Params::study();
    p.damping = 0.0;
    for variant in [Variant::Exact, Variant::Paper] {
        let model = Multibody::new(&p, variant, Ball::Sliding).unwrap();
        // A large sideways swing (phi1 = -phi2 keeps the beam length exactly), ball off centre.
        let mut x = at_rest([0.3, 0.0, 0.0, 0.6, -0.6]);
        let u = [0.0, 0.0];
        let e0 = model.energy(&x, &u);
        let mut plant = MultibodyPlant::new("t", model.clone(), 0.2, TIGHT);
        let (mut drift, mut kinetic, mut residual) = (0.0f64, 0.0f64, 0.0f64);
        for _ in 0..100 {
            plant
                .advance(&mut x, &u, &mut |_, xs| {
                    drift = drift.max((model.energy(xs, &u) - e0).abs());
                    residual = residual.max(model.constraint_residual(xs).0);
                    let rest = at_rest([xs[5], xs[6], xs[7], xs[8], xs[9]]);
                    kinetic = kinetic.max(model.energy(xs, &u) - model.energy(&rest, &u));
                })
                .unwrap();
        }
        // Scale: the swing's initial potential energy above the hanging load (7.2 J); the
        // drones also sink and rise as the cable tension varies (the kinetic peak is larger).
        let swing = (p.m_beam + p.m_ball) * p.gravity * p.cable * (1.0 - 0.6f64.cos());
        assert!(
            kinetic > swing,
            "{variant:?}: the motion carries {kinetic} J"
        );
        assert!(
            drift <= 1e-8 * swing,
            "{variant:?}: energy drift {drift:e} J against a {swing} J swing"
        );
        assert!(
            residual < 1e-9,
            "{variant:?}: constraint residual {residual:e} m"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// Dual-number Jacobians and hyper-dual second derivatives against central differences.
    #[test]
    fn automatic_derivatives_match_finite_differences(
        q in prop::array::uniform5(-0.8..0.8f64),
        v in prop::array::uniform5(-1.0..1.0f64),
        rolling in any::<bool>(),
        exact in any::<bool>(),
    ) {
        let variant = if exact { Variant::Exact } else { Variant::Paper };
        let ball = if rolling { Ball::Rolling } else { Ball::Sliding };
        let model = Multibody::new(&Params::study(), variant, ball).unwrap();
        let (j, g) = model.jacobians(&q);
        let h = 1e-6;
        for col in 0..5 {
            let (mut qp, mut qm) = (q, q);
            qp[col] += h;
            qm[col] -= h;
            let (pp, cp) = model.positions(&qp);
            let (pm, cm) = model.positions(&qm);
            for r in 0..pp.len() {
                let fd = (pp[r] - pm[r]) / (2.0 * h);
                prop_assert!((fd - j[(r, col)]).abs() < 1e-8, "dp{r}/dq{col}: {fd} vs {}", j[(r, col)]);
            }
            for r in 0..cp.len() {
                let fd = (cp[r] - cm[r]) / (2.0 * h);
                prop_assert!((fd - g[(r, col)]).abs() < 1e-8);
            }
        }
        // v . d^2p/dq^2 . v = d^2/ds^2 p(q + s v) at s = 0.
        let (pv, cv) = model.second_derivatives(&q, &v, &v);
        let h = 1e-4;
        let shifted = |s: f64| {
            let qs: Vec<f64> = q.iter().zip(&v).map(|(a, b)| a + s * b).collect();
            model.positions(&qs)
        };
        let ((p1, c1), (p0, c0), (pm1, cm1)) = (shifted(h), shifted(0.0), shifted(-h));
        for r in 0..pv.len() {
            let fd = (p1[r] - 2.0 * p0[r] + pm1[r]) / (h * h);
            prop_assert!((fd - pv[r]).abs() < 1e-5, "second derivative {r}: {fd} vs {}", pv[r]);
        }
        for r in 0..cv.len() {
            let fd = (c1[r] - 2.0 * c0[r] + cm1[r]) / (h * h);
            prop_assert!((fd - cv[r]).abs() < 1e-5);
        }
    }
}

/// Complete elliptic integral of the first kind by the arithmetic-geometric mean.
fn elliptic_k(k: f64) -> f64 {
    let (mut a, mut b) = (1.0, (1.0 - k * k).sqrt());
    while (a - b).abs() > 1e-15 {
        (a, b) = (0.5 * (a + b), (a * b).sqrt());
    }
    std::f64::consts::PI / (2.0 * a)
}

#[test]
fn exact_load_swings_as_a_pendulum_between_fixed_drones() {
    // Drones so heavy they stay put, a ball too light to matter: the beam translates on
    // two parallel cables, a pendulum of length h: period 4 sqrt(h/g) K(sin(theta0/2)).
    let mut p = Params::study();
    p.m_drones = vec![1e9, 1e9];
    p.m_ball = 1e-9;
    p.damping = 0.0;
    let model = Multibody::new(&p, Variant::Exact, Ball::Sliding).unwrap();
    let theta0: f64 = 1.0;
    let mut x = at_rest([0.0, 0.0, 0.0, theta0, -theta0]);
    let mut plant = MultibodyPlant::new("t", model, 0.05, TIGHT);
    // Time of the first return of the angle rate through zero after the far turning point.
    let (mut t, mut prev) = (0.0, (0.0, 0.0));
    let mut turning = vec![];
    for _ in 0..200 {
        let t0 = t;
        plant
            .advance(&mut x, &[0.0, 0.0], &mut |tau, xs| {
                let (tp, rp) = prev;
                let rate = xs[3];
                if tp > 0.0 && rp * rate < 0.0 {
                    turning.push(tp + (t0 + tau - tp) * rp / (rp - rate));
                }
                prev = (t0 + tau, rate);
            })
            .unwrap();
        t += 0.05;
    }
    let period = 4.0 * (p.cable / p.gravity).sqrt() * elliptic_k((theta0 / 2.0).sin());
    // Turning points are half a period apart.
    let measured = turning[2] - turning[0];
    assert!(
        (measured - period).abs() < 1e-6 * period,
        "period {measured} s, closed form {period} s"
    );
    assert!(
        x[6].abs() < 1e-6 && x[7].abs() < 1e-6,
        "drones moved: {x:?}"
    );
}

#[test]
fn exact_model_shares_a_static_load_by_the_lever_rule() {
    let p = Params::study();
    let model = Multibody::new(&p, Variant::Exact, Ball::Sliding).unwrap();
    let (l, g) = (p.half_length, p.gravity);
    for ball in [-0.7, 0.0, 0.4, 0.95] {
        let x = at_rest([ball, 2.0, 2.0, 0.0, 0.0]);
        // Lever rule: the ball's weight splits in the ratio of its distances to the ends.
        let lift =
            |i: usize, share: f64| p.m_drones[i] * g + 0.5 * p.m_beam * g + p.m_ball * g * share;
        let f1 = lift(0, (l - ball) / (2.0 * l));
        let f2 = lift(1, (l + ball) / (2.0 * l));
        let u = [f1 - model.hover_lifts()[0], f2 - model.hover_lifts()[1]];
        let (acc, _) = model.accelerations(&x, &u).unwrap();
        assert!(acc.amax() < 1e-12, "ball at {ball}: accelerations {acc}");
        if ball != 0.0 {
            let (acc, _) = model.accelerations(&x, &[0.0, 0.0]).unwrap();
            assert!(
                acc.amax() > 1e-3,
                "an even split cannot hold the ball at {ball}"
            );
        }
    }
}

#[test]
fn small_motions_follow_the_linear_model_to_second_order() {
    // From a consistent offset of size eps the nonlinear and linear responses differ by
    // the quadratic remainder of the Taylor expansion: O(eps^2) over a fixed time, so
    // halving eps divides the difference by 4 (the bound: |x_nl - x_lin| <= C eps^2 with
    // C measured at the larger eps; checked here by the ratio, within 10 %).
    for variant in [Variant::Paper, Variant::Exact] {
        let model = Multibody::new(&Params::study(), variant, Ball::Sliding).unwrap();
        let lin = model.linearize().unwrap();
        let d = colift::lti::c2d(&lin.full, 0.01).unwrap();
        let error = |eps: f64| {
            let mut x = at_rest([eps, 0.0, 0.0, eps, -eps]);
            let mut xl = nalgebra::DVector::from_column_slice(&x);
            let mut plant = MultibodyPlant::new("t", model.clone(), 0.01, TIGHT);
            let mut worst = 0.0f64;
            for _ in 0..500 {
                plant.advance(&mut x, &[0.0, 0.0], &mut |_, _| {}).unwrap();
                xl = &d.a * &xl;
                let diff = (nalgebra::DVector::from_column_slice(&x) - &xl).amax();
                worst = worst.max(diff);
            }
            worst
        };
        let (e1, e2) = (error(1e-3), error(5e-4));
        let ratio = e1 / e2;
        assert!(
            (3.6..4.4).contains(&ratio),
            "{variant:?}: differences {e1:e} and {e2:e}, ratio {ratio}"
        );
        assert!(e1 < 1e-3 * 1e-3 * 100.0, "{variant:?}: {e1:e}");
    }
}

#[test]
fn more_drones_need_no_new_equations() {
    // Three drones on one beam: the middle cable hangs on the beam's centre (two constraints).
    let mut p = Params::study();
    p.m_drones = vec![10.0, 8.0, 10.0];
    let exact = Multibody::new(&p, Variant::Exact, Ball::Sliding).unwrap();
    assert_eq!((exact.n_coordinates(), exact.n_constraints()), (7, 3));
    let lin = exact.linearize().unwrap();
    // Four degrees of freedom whatever the number of drones: ball, the load's two rigid
    // motions left by the cables, and the common altitude.
    assert_eq!(lin.minimal.a.nrows(), 8);
    assert_eq!((lin.full.a.nrows(), lin.full.b.ncols()), (14, 3));
    // Hover is an equilibrium and a drop of the drones together moves nothing else.
    let mut x = vec![0.0; 14];
    for i in 0..3 {
        x[7 + 1 + i] = 2.0;
    }
    let (acc, _) = exact.accelerations(&x, &[0.0; 3]).unwrap();
    assert!(acc.amax() < 1e-12, "{acc}");
    // A swing stays on the mechanism.
    let mut plant = MultibodyPlant::new("t", exact.clone(), 0.2, TIGHT);
    let mut y = x.clone();
    y[7 + 4] = 0.3;
    y[7 + 6] = -0.3;
    let note = plant.prepare(&mut y, false).unwrap();
    assert!(note.is_some(), "the middle cable had to move");
    for _ in 0..10 {
        plant.advance(&mut y, &[0.0; 3], &mut |_, _| {}).unwrap();
    }
    assert!(exact.constraint_residual(&y).0 < 1e-9);
}

#[test]
fn ball_crossings_are_located_on_the_dense_output() {
    // The same fall, integrated with steps of at most 20 ms and 2 ms: the crossing times
    // agree far inside one step, so they are located, not snapped to the steps.
    use colift::control::{dlqr, InputBounds, LqrController};
    use colift::sim::{BallBound, Setup, Simulator};
    let p = Params::study();
    let model = Multibody::new(&p, Variant::Exact, Ball::Sliding).unwrap();
    let d = colift::lti::c2d(&paper_linear(&p).unwrap(), 0.2).unwrap();
    let k = dlqr(
        &d,
        &DMatrix::identity(10, 10),
        &(DMatrix::identity(2, 2) * 0.004),
    )
    .unwrap()
    .k;
    let mut times = vec![];
    for max_step in [0.02, 0.002] {
        let tol = Tolerances { max_step, ..TIGHT };
        let mut plant = MultibodyPlant::new("exact", model.clone(), 0.2, tol);
        let mut lqr = LqrController::new("lqr", &k, Some(InputBounds::study(2)));
        let (x0, x_ref) = (
            at_rest([0.0, 4.5, 3.5, 0.0, 0.0]),
            at_rest([0.0, 2.0, 2.0, 0.0, 0.0]),
        );
        let setup = Setup {
            ts: 0.2,
            duration: 3.0,
            x0: &x0,
            x_ref: &x_ref,
            events: &[],
            ball: BallBound {
                index: 5,
                half_length: 1.0,
            },
        };
        let run = Simulator::new(&mut plant, &mut lqr, setup).unwrap().run();
        assert_eq!(run.notes.len(), 1, "the start was made consistent");
        times.push(run.crossings[0].t);
    }
    assert!((times[0] - times[1]).abs() < 1e-7, "crossings at {times:?}");
}

/// A moving, consistent state of `model` with every coordinate away from rest.
fn moving_state(model: &Multibody) -> Vec<f64> {
    let nq = model.n_coordinates();
    let n = (nq - 1) / 2;
    let mut x = vec![0.0; 2 * nq];
    x[nq] = 0.3;
    for i in 0..n {
        // Two drones at different altitudes; three level (a slope across three drones is
        // not reached by the hanging start's projection: see the mech report).
        x[nq + 1 + i] = if n == 2 { 2.0 + 0.4 * i as f64 } else { 2.0 };
    }
    let mut x = model.hanging_start(&x).unwrap();
    for (i, v) in x[..nq].iter_mut().enumerate() {
        *v = 0.2 - 0.13 * i as f64;
    }
    model.project(&mut x).unwrap();
    x
}

#[test]
fn linearization_at_a_moving_point_matches_central_differences() {
    let mut three = Params::study();
    three.m_drones = vec![10.0, 8.0, 12.0];
    let cases = [
        (Params::study(), Variant::Exact, Ball::Sliding),
        (Params::study(), Variant::Paper, Ball::Rolling),
        (three, Variant::Exact, Ball::Sliding),
    ];
    for (p, variant, ball) in cases {
        let model = Multibody::new(&p, variant, ball).unwrap();
        let x0 = moving_state(&model);
        let (nx, nu) = (x0.len(), p.n_drones());
        let u0: Vec<f64> = (0..nu).map(|i| 3.0 - 2.5 * i as f64).collect();
        let lin = model.linearize_at(&x0, &u0).unwrap();
        assert_eq!(
            (lin.c.clone(), lin.d.clone()),
            (DMatrix::identity(nx, nx), DMatrix::zeros(nx, nu))
        );
        let f = |x: &[f64], u: &[f64]| {
            let mut dx = vec![0.0; nx];
            model.derivative(x, u, &mut dx).unwrap();
            dx
        };
        let h = 1e-6;
        let mut worst = 0.0f64;
        for s in 0..nx + nu {
            let (mut xp, mut xm, mut up, mut um) = (x0.clone(), x0.clone(), u0.clone(), u0.clone());
            if s < nx {
                xp[s] += h;
                xm[s] -= h;
            } else {
                up[s - nx] += h;
                um[s - nx] -= h;
            }
            let (fp, fm) = (f(&xp, &up), f(&xm, &um));
            for r in 0..nx {
                let fd = (fp[r] - fm[r]) / (2.0 * h);
                let exact = if s < nx {
                    lin.a[(r, s)]
                } else {
                    lin.b[(r, s - nx)]
                };
                worst = worst.max((fd - exact).abs() / (1.0 + exact.abs()));
            }
        }
        assert!(
            worst < 1e-6,
            "{variant:?}, {} drones: worst relative difference {worst:e}",
            nu
        );
        // Not the rest model: the motion couples what is decoupled at rest.
        let rest = model.linearize_at(&vec![0.0; nx], &vec![0.0; nu]).unwrap();
        assert!((&lin.a - &rest.a).amax() > 1e-3);
    }
}

#[test]
fn linearization_at_rest_agrees_with_the_study_coordinates_model_on_allowed_motions() {
    // At rest the Jacobian of the right-hand side, restricted to the motions the constraints
    // allow, is the minimal model: A N = N A_min on [xi'; xi].
    let model = Multibody::new(&Params::study(), Variant::Exact, Ball::Sliding).unwrap();
    let lin = model.linearize().unwrap();
    let jac = model.linearize_at(&[0.0; 10], &[0.0; 2]).unwrap();
    let nb = &lin.basis;
    let (nq, dof) = nb.shape();
    let mut big = DMatrix::zeros(2 * nq, 2 * dof);
    big.view_mut((0, 0), (nq, dof)).copy_from(nb);
    big.view_mut((nq, dof), (nq, dof)).copy_from(nb);
    let lhs = &jac.a * &big;
    let rhs = &big * &lin.minimal.a;
    assert!(
        (&lhs - &rhs).amax() < 1e-9 * rhs.amax(),
        "{}",
        (&lhs - &rhs).amax()
    );
    assert!((&jac.b - &big * &lin.minimal.b).amax() < 1e-12);
}

#[test]
fn hopeless_geometry_is_a_typed_error_not_a_hang() {
    // A cable of 1e300 m: the SVDs of the linearization used to loop for ever. The length is
    // now refused by its range, naming the parameter; at the longest allowed cable the
    // three-drone model linearizes (bounded SVDs).
    let mut p = Params::study();
    p.m_drones = vec![10.0; 3];
    p.cable = 1e300;
    let e = Multibody::new(&p, Variant::Exact, Ball::Sliding).unwrap_err();
    assert_eq!(e.field, "cable", "{e}");
    p.cable = colift::model::LENGTH_RANGE.1;
    let model = Multibody::new(&p, Variant::Exact, Ball::Sliding).unwrap();
    assert!(model.linearize().is_ok());
}

mod user_mechanisms {
    //! Mechanisms of the user's own through the `Mechanism` trait, against closed forms.
    use colift::model::{Engine, Mechanism, MultibodyError, PointMass, Scalar};
    use colift::ode::{Dopri5, Tolerances};

    const G: f64 = 9.81;

    /// A cart-pole: `q = [s, theta]`, the angle from the upward vertical (the example's kind).
    struct CartPole {
        length: f64,
        points: [PointMass; 2],
    }

    impl Mechanism for CartPole {
        fn n_coordinates(&self) -> usize {
            2
        }
        fn n_inputs(&self) -> usize {
            1
        }
        fn points(&self) -> &[PointMass] {
            &self.points
        }
        fn gravity(&self) -> f64 {
            G
        }
        fn evaluate<D: Scalar>(&self, q: &[D], p: &mut [D], _c: &mut [D]) {
            p[0] = q[0];
            p[1] = D::from(0.0);
            p[2] = q[0] + q[1].sin() * self.length;
            p[3] = q[1].cos() * self.length;
        }
        fn force<D: Scalar>(&self, _q: &[D], u: &[D], f: &mut [D]) {
            f[0] += u[0];
        }
    }

    /// A pendulum in Cartesian coordinates `q = [x, z]` held on `x^2 + z^2 = l^2` by a
    /// Lagrange multiplier.
    struct Cartesian {
        length: f64,
        points: [PointMass; 1],
    }

    impl Mechanism for Cartesian {
        fn n_coordinates(&self) -> usize {
            2
        }
        fn n_inputs(&self) -> usize {
            0
        }
        fn n_constraints(&self) -> usize {
            1
        }
        fn points(&self) -> &[PointMass] {
            &self.points
        }
        fn gravity(&self) -> f64 {
            G
        }
        fn evaluate<D: Scalar>(&self, q: &[D], p: &mut [D], c: &mut [D]) {
            p[0] = q[0];
            p[1] = q[1];
            c[0] = (q[0] * q[0] + q[1] * q[1] - self.length * self.length) * (0.5 / self.length);
        }
        fn force<D: Scalar>(&self, _q: &[D], _u: &[D], _f: &mut [D]) {}
    }

    fn mass(m: f64) -> PointMass {
        PointMass {
            kinetic: m,
            gravity: m,
        }
    }

    const TOL: Tolerances = Tolerances {
        rtol: 1e-11,
        atol: 1e-11,
        max_step: 0.01,
    };

    /// Times at which `x[i]` crosses zero upward, by linear interpolation between steps.
    fn upward_crossings<M: Mechanism>(
        engine: &mut Engine<M>,
        x: &mut [f64],
        i: usize,
        t_end: f64,
    ) -> Vec<f64> {
        let mut ode = Dopri5::new(x.len(), TOL);
        let nu = engine.mechanism().n_inputs();
        let u = vec![0.0; nu];
        let mut crossings = vec![];
        let mut prev = (0.0, x[i]);
        let mut f = |_t: f64, y: &[f64], dy: &mut [f64]| engine.derivative(y, &u, dy).is_ok();
        ode.integrate(&mut f, 0.0, t_end, x, &mut |t, y, _| {
            let (tp, vp) = prev;
            if vp < 0.0 && y[i] >= 0.0 {
                crossings.push(tp + (t - tp) * (-vp) / (y[i] - vp));
            }
            prev = (t, y[i]);
        })
        .unwrap();
        crossings
    }

    #[test]
    fn cart_pole_hangs_with_the_free_cart_frequency_and_keeps_its_energy() {
        // Hanging (theta = pi), small swing: omega^2 = g (m_c + m_p) / (m_c l) for a bob on a
        // massless rod with the cart free; the linearization's poles say the same.
        let (mc, mp, l) = (1.0, 0.2, 0.5);
        let mut engine = Engine::new(CartPole {
            length: l,
            points: [mass(mc), mass(mp)],
        });
        let omega = (G * (mc + mp) / (mc * l)).sqrt();
        let pi = std::f64::consts::PI;
        let lin = engine.linearize_at(&[0.0, 0.0, 0.0, pi], &[0.0]).unwrap();
        let top = lin.poles()[0];
        assert!(
            (top.im.abs() - omega).abs() < 1e-9 && top.re.abs() < 1e-9,
            "{top}"
        );
        // Upright: unstable, with the rate omega.
        let up = engine.linearize_at(&[0.0; 4], &[0.0]).unwrap();
        let fastest = up.poles().iter().map(|p| p.re).fold(f64::MIN, f64::max);
        assert!((fastest - omega).abs() < 1e-9, "{:?}", up.poles());
        let mut x = [0.0, 0.0, 0.0, pi + 1e-4];
        let e0 = engine.energy(&x);
        // theta - pi crosses zero upward once per period; the angle rate x[1] as well.
        let times = upward_crossings(&mut engine, &mut x, 1, 5.0);
        let period = times[2] - times[1];
        let want = 2.0 * pi / omega;
        assert!(
            (period - want).abs() < 1e-6 * want,
            "period {period} vs {want}"
        );
        assert!((engine.energy(&x) - e0).abs() < 1e-9 * e0.abs().max(1.0));
    }

    #[test]
    fn constrained_pendulum_has_the_small_angle_period() {
        let l = 0.8;
        let mut engine = Engine::new(Cartesian {
            length: l,
            points: [mass(2.0)],
        });
        // Hanging start from a guess off the circle: the point lands at the bottom, at rest.
        let start = engine.hanging_start(&[0.3, 0.1, 0.2, -0.5]).unwrap();
        assert!(
            (start[2]).abs() < 1e-9 && (start[3] + l).abs() < 1e-9,
            "{start:?}"
        );
        let theta0: f64 = 1e-3;
        let mut x = [0.0, 0.0, l * theta0.sin(), -l * theta0.cos()];
        let times = upward_crossings(&mut engine, &mut x, 0, 6.0);
        let period = times[1] - times[0];
        let want = 2.0 * std::f64::consts::PI * (l / G).sqrt();
        assert!(
            (period - want).abs() < 1e-6 * want,
            "period {period} vs {want}"
        );
        // The multiplier holds the weight plus the centripetal force: at the bottom at rest,
        // G' lambda balances m g.
        let (_, lambda) = engine.accelerations(&start, &[]).unwrap();
        assert!((lambda[0].abs() - 2.0 * G).abs() < 1e-9, "{lambda:?}");
        assert!(engine.constraint_residual(&x).0 < 1e-8);
    }

    #[test]
    fn a_coordinate_without_mass_is_singular_not_nan() {
        // The bob massless: theta carries no inertia and M is singular.
        let mut engine = Engine::new(CartPole {
            length: 0.5,
            points: [mass(1.0), mass(0.0)],
        });
        let mut dx = [0.0; 4];
        let err = engine.derivative(&[0.0, 0.0, 0.0, 0.1], &[0.0], &mut dx);
        assert!(
            matches!(err, Err(MultibodyError::Singular(_))),
            "{err:?} {dx:?}"
        );
        assert!(matches!(
            engine.linearize_at(&[0.0; 4], &[0.0]),
            Err(MultibodyError::Singular(_))
        ));
    }
}

#[test]
fn the_right_hand_side_allocates_nothing_in_its_workspace() {
    for variant in [Variant::Exact, Variant::Paper] {
        let model = Multibody::new(&Params::study(), variant, Ball::Rolling).unwrap();
        let x = moving_state(&model);
        let mut ws = model.workspace();
        let mut dx = vec![0.0; x.len()];
        model
            .derivative_in(&x, &[1.0, -2.0], &mut dx, &mut ws)
            .unwrap();
        let peak = crate::alloc::peak_bytes(|| {
            for _ in 0..10 {
                model
                    .derivative_in(&x, &[1.0, -2.0], &mut dx, &mut ws)
                    .unwrap();
            }
        });
        assert_eq!(
            peak, 0,
            "{variant:?}: the right-hand side allocated {peak} bytes"
        );
        let mut again = vec![0.0; x.len()];
        model.derivative(&x, &[1.0, -2.0], &mut again).unwrap();
        assert_eq!(dx, again, "the workspace changes nothing");
    }
}
