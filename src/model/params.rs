//! Physical parameters (the study's Table I by default), validated at the boundary.

use crate::Real;
use serde::{Deserialize, Serialize};

/// Most drones a model may have (the dense linear algebra grows as the cube).
pub const MAX_DRONES: usize = 16;

/// A parameter that is out of its allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("parameter `{field}` = {value}: must be {allowed}")]
pub struct ParamError {
    /// Name of the offending field, as in the configuration files.
    pub field: String,
    /// The value given.
    pub value: Real,
    /// What is allowed, in words.
    pub allowed: &'static str,
}

/// Masses in kg, lengths in m, damping in 1/s, gravity in m/s^2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    /// Ball mass `m_b`.
    pub m_ball: Real,
    /// Beam mass `m_B`.
    pub m_beam: Real,
    /// Half the beam length, `L` (the beam is `2L` long; the drones fly at `x = -L, +L`).
    pub half_length: Real,
    /// Drone masses `m_d1, m_d2, ..`; their number is the number of drones.
    pub m_drones: Vec<Real>,
    /// Cable length `h`.
    pub cable: Real,
    /// Viscous damping `mu` on the cable angles.
    pub damping: Real,
    /// Gravity `g`.
    pub gravity: Real,
}

impl Default for Params {
    fn default() -> Self {
        Self::study()
    }
}

impl Params {
    /// The study's Table I.
    pub fn study() -> Self {
        Params {
            m_ball: 0.1,
            m_beam: 4.0,
            half_length: 1.0,
            m_drones: vec![10.0, 10.0],
            cable: 1.0,
            damping: 0.5,
            gravity: 9.81,
        }
    }

    /// Number of drones.
    pub fn n_drones(&self) -> usize {
        self.m_drones.len()
    }

    /// Checks every field: masses and lengths finite and > 0, damping finite and >= 0,
    /// gravity finite and > 0, 2 to [`MAX_DRONES`] drones.
    pub fn validate(&self) -> Result<(), ParamError> {
        let positive = |field: String, value: Real| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(ParamError {
                    field,
                    value,
                    allowed: "finite and > 0",
                })
            }
        };
        positive("m_ball".into(), self.m_ball)?;
        positive("m_beam".into(), self.m_beam)?;
        positive("half_length".into(), self.half_length)?;
        positive("cable".into(), self.cable)?;
        positive("gravity".into(), self.gravity)?;
        if !(2..=MAX_DRONES).contains(&self.m_drones.len()) {
            return Err(ParamError {
                field: "m_drones".into(),
                value: self.m_drones.len() as Real,
                allowed: "a list of 2 to 16 drone masses",
            });
        }
        for (i, &m) in self.m_drones.iter().enumerate() {
            positive(format!("m_drones[{i}]"), m)?;
        }
        if !(self.damping.is_finite() && self.damping >= 0.0) {
            return Err(ParamError {
                field: "damping".into(),
                value: self.damping,
                allowed: "finite and >= 0",
            });
        }
        Ok(())
    }

    /// Lift of drone `i` at hover: `m_di g + (m_b + m_B) g / n` (the load shared evenly).
    pub fn hover_lift(&self, i: usize) -> Real {
        let n = self.n_drones() as Real;
        self.m_drones[i] * self.gravity + (self.m_ball + self.m_beam) * self.gravity / n
    }
}
