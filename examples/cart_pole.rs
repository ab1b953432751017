//! A mechanism of one's own: a cart-pole defined through `colift::model::Mechanism`,
//! linearized at its upright equilibrium, stabilized by a discrete LQR and simulated on the
//! nonlinear model from a small tilt.
//!
//! Coordinates `q = [s, theta]`: the cart's position and the pole's angle from the upward
//! vertical. Points: the cart `(s, 0)` (mass `m_c`) and the bob `(s + l sin theta,
//! l cos theta)` (mass `m_p`, on a massless rod). Input: the horizontal force on the cart.
//!
//! Run: `cargo run --release --example cart_pole`

use colift::control::dlqr;
use colift::lti::{c2d, ctrb, matrix_rank};
use colift::model::{Engine, Mechanism, PointMass, Scalar};
use colift::ode::{Dopri5, Tolerances};
use nalgebra::DMatrix;

/// A cart on a horizontal rail with a pole hinged on it.
struct CartPole {
    length: f64,
    gravity: f64,
    points: [PointMass; 2],
}

impl CartPole {
    fn new(cart: f64, bob: f64, length: f64, gravity: f64) -> Self {
        let point = |m| PointMass {
            kinetic: m,
            gravity: m,
        };
        CartPole {
            length,
            gravity,
            points: [point(cart), point(bob)],
        }
    }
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
        self.gravity
    }

    fn evaluate<D: Scalar>(&self, q: &[D], p: &mut [D], _c: &mut [D]) {
        let (s, theta) = (q[0], q[1]);
        p[0] = s;
        p[1] = D::from(0.0);
        p[2] = s + theta.sin() * self.length;
        p[3] = theta.cos() * self.length;
    }

    fn force<D: Scalar>(&self, _q: &[D], u: &[D], force: &mut [D]) {
        force[0] += u[0];
    }
}

pub fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut engine = Engine::new(CartPole::new(1.0, 0.2, 0.5, 9.81));
    // x = [s', theta', s, theta]; the upright equilibrium is x = 0, u = 0.
    let lin = engine.linearize_at(&[0.0; 4], &[0.0])?;
    let poles: Vec<String> = lin
        .poles()
        .iter()
        .map(|p| format!("{:.3}{:+.3}i", p.re, p.im))
        .collect();
    let rank = matrix_rank(&ctrb(&lin.a, &lin.b)?).ok_or("rank: SVD did not converge")?;
    println!(
        "upright cart-pole: open-loop poles [{}], controllability rank {rank} of 4",
        poles.join(", ")
    );

    let ts = 0.02;
    let sys = c2d(&lin, ts)?;
    let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 1.0, 10.0, 100.0]));
    let r = DMatrix::from_element(1, 1, 0.1);
    let lqr = dlqr(&sys, &q, &r)?;
    let radius = lqr.closed_loop_poles[0].norm();
    println!(
        "LQR at Ts = {ts} s: K = [{}], closed-loop spectral radius {radius:.4}",
        lqr.k
            .iter()
            .map(|k| format!("{k:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    );

    // The nonlinear model from a 0.2 rad tilt, the force held over each sample.
    let tol = Tolerances {
        rtol: 1e-9,
        atol: 1e-9,
        max_step: ts,
    };
    let mut ode = Dopri5::new(4, tol);
    let mut x = [0.0, 0.0, 0.0, 0.2];
    let mut failure = None;
    let horizon = 8.0;
    let steps = (horizon / ts).round() as usize;
    for k in 0..=steps {
        let u = -(lqr.k.row(0) * nalgebra::DVector::from_column_slice(&x))[0];
        if k % 100 == 0 {
            println!(
                "t = {:4.1} s  cart {:+.4} m  pole {:+.5} rad  force {:+8.3} N",
                k as f64 * ts,
                x[2],
                x[3],
                u
            );
        }
        if k == steps {
            break;
        }
        let mut f = |_t: f64, y: &[f64], dy: &mut [f64]| match engine.derivative(y, &[u], dy) {
            Ok(()) => true,
            Err(e) => {
                failure.get_or_insert(e);
                false
            }
        };
        ode.restart();
        ode.integrate(&mut f, 0.0, ts, &mut x, &mut |_, _, _| {})?;
        if let Some(e) = failure.take() {
            return Err(e.into());
        }
    }
    let settled = x.iter().all(|v| v.abs() < 1e-3);
    println!(
        "after {horizon} s the pole is {} (|x| max {:.2e})",
        if settled { "upright" } else { "NOT settled" },
        x.iter().fold(0.0f64, |m, v| m.max(v.abs()))
    );
    if !settled {
        return Err("the LQR did not settle the cart-pole".into());
    }
    Ok(())
}
