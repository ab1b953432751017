//! An LQR on a system of one's own: a mass-spring-damper `m p'' + c p' + k p = u` in
//! continuous time, discretized by zero-order hold, controlled by a discrete LQR and
//! simulated by `colift::sim::Simulator` from a released displacement.
//!
//! It shows the pipeline a control engineer knows (python-control's names):
//! `ContinuousSs::with_output` (`ss(A, B, C, D)`) -> `c2d` -> `ctrb`/`obsv` ranks -> `dlqr`
//! (gain, closed-loop poles, Riccati residual, checked again by `riccati_residual`) ->
//! `LqrController` on a `LinearPlant` in a `Simulator`, and checks the simulated samples
//! against a plain loop `x+ = (A - B K) x` on the discrete model.
//!
//! State order is colift's (velocities first): `x = [p', p]`, so
//! `A = [[-c/m, -k/m], [1, 0]]`, `B = [1/m, 0]'`, and the measured output is `y = p`.
//!
//! Run: `cargo run --release --example lqr_own_system`

use colift::control::{dlqr, riccati_residual, LqrController};
use colift::lti::{c2d, ctrb, matrix_rank, obsv, ContinuousSs};
use colift::sim::{BallBound, LinearPlant, Setup, Simulator};
use nalgebra::{DMatrix, DVector};

pub fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (m, c, k) = (1.0, 0.4, 4.0); // kg, N s/m, N/m
    let sys = ContinuousSs::with_output(
        DMatrix::from_row_slice(2, 2, &[-c / m, -k / m, 1.0, 0.0]),
        DMatrix::from_row_slice(2, 1, &[1.0 / m, 0.0]),
        DMatrix::from_row_slice(1, 2, &[0.0, 1.0]),
        DMatrix::zeros(1, 1),
    )?;
    let ts = 0.05;
    let dsys = c2d(&sys, ts)?;
    let rank = |mat: &DMatrix<f64>| matrix_rank(mat).ok_or("rank: SVD did not converge");
    println!(
        "mass-spring-damper: open-loop poles {}, ctrb rank {} of 2, obsv rank {} of 2",
        show(&sys.poles()),
        rank(&ctrb(&dsys.a, &dsys.b)?)?,
        rank(&obsv(&dsys.a, &dsys.c)?)?
    );

    // Weights: position error 100, velocity 1, force 0.1.
    let q = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 100.0]));
    let r = DMatrix::from_element(1, 1, 0.1);
    let lqr = dlqr(&dsys, &q, &r)?;
    let recomputed = riccati_residual(&dsys, &q, &r, &lqr.p);
    println!(
        "LQR at Ts = {ts} s: K = [{:.4}, {:.4}], closed-loop poles {} (|z| max {:.4})",
        lqr.k[(0, 0)],
        lqr.k[(0, 1)],
        show(&lqr.closed_loop_poles),
        lqr.closed_loop_poles[0].norm()
    );
    println!(
        "Riccati residual {:.1e} (recomputed {recomputed:.1e}) after {} doubling steps",
        lqr.residual, lqr.iterations
    );

    // Released from p = 0.2 m at rest; the plant resolves each hold in 10 exact sub-steps.
    let x0 = [0.0, 0.2];
    let mut plant = LinearPlant::new("msd", &sys, ts, 10)?;
    let mut controller = LqrController::new("lqr", &lqr.k, None);
    let setup = Setup {
        ts,
        duration: 3.0,
        x0: &x0,
        x_ref: &[0.0, 0.0],
        events: &[],
        // The position watched for leaving |p| <= 1 m (index 1: a position).
        ball: BallBound {
            index: 1,
            half_length: 1.0,
        },
    };
    let run = Simulator::new(&mut plant, &mut controller, setup)?.run();
    if let Some(stop) = &run.stopped {
        return Err(format!("the run stopped early: {stop:?}").into());
    }

    // The same closed loop on the discrete model, independently of the simulator.
    let a_cl = &dsys.a - &dsys.b * &lqr.k;
    let mut x = DVector::from_column_slice(&x0);
    let mut worst = 0.0f64;
    println!("{:>5} {:>9} {:>9} {:>9} {:>9}", "t", "p", "p'", "u", "|dx|");
    for (i, s) in run.samples.iter().enumerate() {
        let dx = (DVector::from_column_slice(&s.x) - &x).amax();
        worst = worst.max(dx);
        if i % 6 == 0 {
            println!(
                "{:>5.2} {:>9.5} {:>9.5} {:>9.4} {:>9.1e}",
                s.t, s.x[1], s.x[0], s.u[0], dx
            );
        }
        x = &a_cl * x;
    }
    let settled = run.final_state.iter().all(|v| v.abs() < 1e-3);
    println!(
        "after {:.1} s: |x| max {:.1e} ({}); simulator vs plain loop: {worst:.1e}",
        run.final_time,
        run.final_state.iter().fold(0.0f64, |m, v| m.max(v.abs())),
        if settled { "settled" } else { "NOT settled" },
    );
    if !settled || worst > 1e-9 {
        return Err("the closed loop did not behave as designed".into());
    }
    Ok(())
}

/// Poles as `re±im i`, comma separated.
fn show(poles: &[nalgebra::Complex<f64>]) -> String {
    let text: Vec<String> = poles
        .iter()
        .map(|p| format!("{:.3}{:+.3}i", p.re, p.im))
        .collect();
    format!("[{}]", text.join(", "))
}
