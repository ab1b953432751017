//! Controllers: a common [`Controller`] interface, the LQR and the constrained MPC.
//!
//! A controller maps the measured state `X` and the reference `X_ref` to the lift
//! deviations `U`, writing into the caller's buffer; all work memory is allocated
//! when the controller is built, so a step allocates nothing.
//!
//! The Riccati solution checked against the scalar closed form: for `x+ = a x + b u` the
//! DARE `p = a^2 p - a^2 b^2 p^2 / (r + b^2 p) + q` is the quadratic
//! `b^2 p^2 + (r - a^2 r - q b^2) p - q r = 0`, whose positive root is the stabilizing `p`.
//!
//! ```
//! use colift::control::{dare, dlqr, riccati_residual};
//! use colift::lti::DiscreteSs;
//! use nalgebra::DMatrix;
//!
//! let (a, b, q, r) = (1.2, 0.5, 2.0, 0.1); // an unstable scalar plant
//! let m = |v: f64| DMatrix::from_element(1, 1, v);
//! let sys = DiscreteSs::new(m(a), m(b), 0.1).unwrap();
//! let d = dare(&sys, &m(q), &m(r)).unwrap();
//! let h = r - a * a * r - q * b * b;
//! let p = (-h + (h * h + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b);
//! assert!((d.p[(0, 0)] - p).abs() < 1e-12 * p);
//! assert!(riccati_residual(&sys, &m(q), &m(r), &d.p) < 1e-14);
//!
//! // The gain K = (r + b^2 p)^-1 b p a puts the closed-loop pole a - b K inside the unit circle.
//! let lqr = dlqr(&sys, &m(q), &m(r)).unwrap();
//! assert!((lqr.k[(0, 0)] - b * p * a / (r + b * b * p)).abs() < 1e-12);
//! assert!(lqr.closed_loop_poles[0].norm() < 1.0);
//! ```

pub mod distributed;
mod lqr;
mod mpc;
mod offset_free;

pub use lqr::{
    dare, dare_cross, dlqr, dlqr_cross, riccati_residual, Dare, DareProblem, Lqr, LqrController,
    LqrError,
};
pub use mpc::{
    CondensedQp, DualStorage, Kkt, Mpc, MpcBuilder, MpcError, MpcSettings, Plan, Reference,
    Softness, SparseMpc, StateBound, SteadyState, StepParams, Terminal, TerminalWeight,
    DEFAULT_BALL_L1, HARD_PENALTY, MAX_HORIZON, TARGET_TOLERANCE,
};

pub use offset_free::OffsetFreeMpc;

use crate::Real;
use serde::Serialize;

/// Outcome of one control step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StepStatus {
    /// The control law was evaluated as designed (an optimal QP solution for the MPC).
    Solved,
    /// The QP solver stopped at its iteration limit; the documented fallback was used.
    MaxIterations,
    /// The hard-constrained QP has no solution; the documented fallback was used.
    Infeasible,
    /// The solver met a numerical failure; the documented fallback was used.
    NumericalError,
    /// The state or reference given was not finite; the documented fallback was used.
    BadInput,
}

/// What a control step reports beside the input.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepInfo {
    /// Status of the step.
    pub status: StepStatus,
    /// Solver iterations (0 for a static feedback).
    pub iterations: u32,
    /// Whether the input was clipped to its bounds (LQR with saturation).
    pub saturated: bool,
    /// Largest violation of a soft state bound over the predicted horizon (0 if none).
    pub predicted_violation: Real,
    /// Violation of the state bounds by the current state (0 if none).
    pub current_violation: Real,
    /// Whether the problem with every soft bound made hard is feasible (`None`: not checked).
    pub hard_feasible: Option<bool>,
}

impl StepInfo {
    /// A step of a static feedback law.
    pub fn static_law(saturated: bool) -> Self {
        StepInfo {
            status: StepStatus::Solved,
            iterations: 0,
            saturated,
            predicted_violation: 0.0,
            current_violation: 0.0,
            hard_feasible: None,
        }
    }
}

/// A sampled feedback law `U = kappa(X, X_ref)`.
pub trait Controller {
    /// Short label used in tables, files and legends.
    fn label(&self) -> &str;
    /// Computes the input for state `x` and reference `x_ref` into `u`.
    ///
    /// # Panics
    /// If the slice lengths do not match the controller's dimensions (a programming error).
    fn step(&mut self, x: &[Real], x_ref: &[Real], u: &mut [Real]) -> StepInfo;
    /// Forgets any warm-start memory (before a new run).
    fn reset(&mut self) {}
    /// What the controller did over the run, in one sentence for the run's outcome (a
    /// distributed MPC's rounds, messages and fallbacks); `None` by default.
    fn outcome(&self) -> Option<String> {
        None
    }

    /// The disturbances estimated by the loop's estimator at this sample, given just before
    /// [`Controller::step`] when it estimates any ([`crate::estimate::Estimator::disturbance`]):
    /// an offset-free controller's target reads them; ignored by default.
    fn read_disturbance(&mut self, _d_hat: &[Real]) {}
}

/// Input bounds `lower[i] <= U[i] <= upper[i]`.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct InputBounds {
    /// Lower bounds, N.
    pub lower: Vec<Real>,
    /// Upper bounds, N.
    pub upper: Vec<Real>,
}

impl InputBounds {
    /// The study's lift bounds `F_i in [-35, 30] N` for `n` drones.
    pub fn study(n: usize) -> Self {
        InputBounds {
            lower: vec![-35.0; n],
            upper: vec![30.0; n],
        }
    }

    /// Clips `u` in place; returns whether any component moved.
    pub fn clip(&self, u: &mut [Real]) -> bool {
        let mut moved = false;
        for ((ui, &lo), &hi) in u.iter_mut().zip(&self.lower).zip(&self.upper) {
            let c = ui.clamp(lo, hi);
            moved |= c != *ui;
            *ui = c;
        }
        moved
    }
}
