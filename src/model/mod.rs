//! The load-carrying system: parameters, the table of state and input names,
//! the study's linear model in closed form, the general mechanism with its Lagrangian
//! engine, and the nonlinear multibody model of the study's system (one mechanism).
//!
//! State order (study's eq. 20), used in every API:
//! `X = [x', z1', .., zn', phi1', .., phin', x, z1, .., zn, phi1, .., phin]`,
//! `U = [F1, .., Fn]` with `F_i = f_i - m_di g - (m_b + m_B) g / n`.

mod layout;
pub mod mechanism;
mod multibody;
mod paper;
mod params;

pub use layout::{Quantity, StateLayout};
pub use mechanism::{Engine, Mechanism, PointMass, Scalar, Workspace};
pub use multibody::{
    Ball, Linearization, Multibody, MultibodyError, PaperSwitches, PositionLoop, Variant,
    CONSTRAINT_DECAY,
};
pub use paper::paper_linear;
pub use params::{
    ParamError, Params, DAMPING_RANGE, GRAVITY_RANGE, LENGTH_RANGE, MASS_RANGE, MAX_DRONES,
    MIN_DRONES,
};
