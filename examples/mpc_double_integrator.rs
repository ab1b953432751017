//! An MPC on a double integrator: position and velocity, a force input bounded to
//! `[-1, 1]`, its rate bounded to `0.25` per step, and a soft bound `v <= 0.6` on the
//! velocity; the loop moves the mass from `p = -3` to the origin.
//!
//! Run: `cargo run --release --example mpc_double_integrator`

use colift::control::{Controller, InputBounds, Mpc, Softness, StateBound, StepStatus};
use colift::lti::DiscreteSs;
use nalgebra::{DMatrix, DVector};

pub fn main() -> Result<(), Box<dyn std::error::Error>> {
    let ts = 0.2;
    // x = [p, v], x+ = A x + B u (zero-order hold of p'' = u).
    let sys = DiscreteSs::new(
        DMatrix::from_row_slice(2, 2, &[1.0, ts, 0.0, 1.0]),
        DMatrix::from_row_slice(2, 1, &[0.5 * ts * ts, ts]),
        ts,
    )?;
    let mut mpc = Mpc::builder(&sys, 25)
        .weights(
            DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.1]),
            DMatrix::from_row_slice(1, 1, &[0.05]),
        )
        .input_bounds(InputBounds {
            lower: vec![-1.0],
            upper: vec![1.0],
        })
        .state_bound(StateBound {
            index: 1,
            lower: f64::NEG_INFINITY,
            upper: 0.6,
            softness: Softness::Soft {
                l1: 50.0,
                quadratic: 10.0,
            },
        })
        .rate_bound(StateBound {
            index: 0,
            lower: -0.25,
            upper: 0.25,
            softness: Softness::Hard,
        })
        .build("mpc")?;
    let (x_ref, mut x) = ([0.0, 0.0], DVector::from_vec(vec![-3.0, 0.0]));
    println!(
        "{:>5} {:>8} {:>8} {:>8} {:>10} {:>5}",
        "t", "p", "v", "u", "violation", "iter"
    );
    // What the run must show: every step solved, the hard input and rate bounds held, the
    // soft velocity bound met (it is feasible here) and the mass at the origin.
    let (mut u_prev, mut worst) = (0.0, 0.0f64);
    for k in 0..40 {
        let mut u = [0.0];
        let info = mpc.step(x.as_slice(), &x_ref, &mut u);
        if info.status != StepStatus::Solved {
            return Err(format!("step {k}: {:?}", info.status).into());
        }
        worst = worst
            .max(u[0].abs() - 1.0)
            .max((u[0] - u_prev).abs() - 0.25)
            .max(x[1] - 0.6);
        u_prev = u[0];
        if k % 2 == 0 {
            println!(
                "{:>5.1} {:>8.4} {:>8.4} {:>8.4} {:>10.2e} {:>5}",
                k as f64 * ts,
                x[0],
                x[1],
                u[0],
                info.predicted_violation,
                info.iterations
            );
        }
        x = &sys.a * &x + &sys.b * u[0];
    }
    println!(
        "after {:.0} s: p = {:.4}, largest bound excess {worst:.1e}",
        40.0 * ts,
        x[0]
    );
    if worst > 1e-9 || x[0].abs() > 0.02 {
        return Err("the MPC did not move the mass within its bounds".into());
    }
    Ok(())
}
