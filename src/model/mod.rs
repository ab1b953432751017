//! The load-carrying system: parameters, the table of state and input names,
//! and the study's linear model.
//!
//! State order (study's eq. 20), used in every API:
//! `X = [x', z1', .., zn', phi1', .., phin', x, z1, .., zn, phi1, .., phin]`,
//! `U = [F1, .., Fn]` with `F_i = f_i - m_di g - (m_b + m_B) g / n`.

mod layout;
mod paper;
mod params;

pub use layout::{Layout, Quantity};
pub use paper::paper_linear;
pub use params::{ParamError, Params};
