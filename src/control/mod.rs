//! Controllers: a common [`Controller`] interface, the LQR and the constrained MPC.
//!
//! A controller maps the measured state `X` and the reference `X_ref` to the lift
//! deviations `U`, writing into the caller's buffer; all work memory is allocated
//! when the controller is built, so a step allocates nothing.

mod lqr;
mod mpc;

pub use lqr::{
    dare, dare_cross, dlqr, dlqr_cross, riccati_residual, Dare, DareProblem, Lqr, LqrController,
    LqrError,
};
pub use mpc::{
    CondensedQp, Kkt, Mpc, MpcBuilder, MpcError, MpcSettings, Plan, Reference, Softness,
    StateBound, SteadyState, StepParams, Terminal, TerminalWeight, DEFAULT_BALL_L1, HARD_PENALTY,
    MAX_HORIZON, TARGET_TOLERANCE,
};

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
