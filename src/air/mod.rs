//! Air: steady wind, Dryden turbulence, discrete gusts, and the quadratic drag they exert.
//!
//! * [`dryden`]: the MIL-HDBK-1797 low-altitude Dryden spectra, their forming filters and
//!   their exact discretization (Van Loan), sampled from a [`crate::random::Stream`];
//! * [`gust`]: the MIL-F-8785C "1-cosine" discrete gust as an event in time;
//! * [`wind`]: their sum with a steady wind, uniform over the team, a deterministic
//!   function of time once seeded, streamed in bounded memory;
//! * [`drag`]: `F = -1/2 rho Cd A |v - w| (v - w)` per body.
//!
//! **Convection speed.** Dryden's spectra are spatial; a vehicle flying at `V` through frozen
//! turbulence sees them in time with `omega = V Omega`. Hovering drones fly at no speed: the
//! turbulence is carried past them by the mean wind. colift takes
//! `V = max(|(w_x, w_z)|, MIN_CONVECTION_SPEED)` (the mean wind speed, floored at
//! [`MIN_CONVECTION_SPEED`] = 1 m/s), unless a speed is given.
//!
//! Random streams: [`wind::TURBULENCE_STREAM`] (`"air.turbulence"`), one per
//! `(seed, sample)`.
//!
//! The drag enters the multibody equations as generalized forces through the Jacobians of
//! the points ([`crate::model::Mechanism::point_forces`]): `Q = sum_k J_k' F_k`. The linear
//! plants (`discrete`, `paper-linear`) have no air: a scenario with air or drag on them is
//! refused (see [`crate::scenario`]).

pub mod drag;
pub mod dryden;
pub mod gust;
pub mod wind;

pub use drag::{BodyDrag, TeamDrag, RHO_SEA_LEVEL};
pub use dryden::{Dryden, DrydenGenerator, Intensity};
pub use gust::Gust;
pub use wind::{WindField, WindSpec};

use crate::Real;

/// Floor of the convection speed of the turbulence past hovering drones, m/s.
pub const MIN_CONVECTION_SPEED: Real = 1.0;

/// The convection speed for a mean wind `(w_x, w_z)`: its speed, at least
/// [`MIN_CONVECTION_SPEED`].
pub fn convection_speed(steady: [Real; 2]) -> Real {
    steady[0].hypot(steady[1]).max(MIN_CONVECTION_SPEED)
}

/// A bad air model: the field, its value and what is allowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AirError {
    /// A number out of range.
    #[error("`{key}` = {value}: must be {allowed}")]
    Value {
        /// The field.
        key: &'static str,
        /// The value given.
        value: Real,
        /// What is allowed.
        allowed: &'static str,
    },
    /// A matrix computation failed (non-finite result).
    #[error("the turbulence filter's {0} failed (non-finite result)")]
    Numerics(&'static str),
}
