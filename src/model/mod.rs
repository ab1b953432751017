//! The load-carrying system: parameters, the table of state and input names,
//! the study's linear model in closed form, and the nonlinear multibody model.
//!
//! State order (study's eq. 20), used in every API:
//! `X = [x', z1', .., zn', phi1', .., phin', x, z1, .., zn, phi1, .., phin]`,
//! `U = [F1, .., Fn]` with `F_i = f_i - m_di g - (m_b + m_B) g / n`.

mod layout;
mod multibody;
mod paper;
mod params;

pub use layout::{Layout, Quantity};
pub use multibody::{
    Ball, Linearization, Multibody, MultibodyError, Slips, Variant, CONSTRAINT_DECAY,
};
pub use paper::paper_linear;
pub use params::{ParamError, Params, MAX_DRONES};
