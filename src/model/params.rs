//! Physical parameters (the study's Table I by default), validated at the boundary.

use crate::Real;
use serde::{Deserialize, Serialize};

/// Most drones a model may have (issue 14's teams; the dense linear algebra grows as the
/// cube of the team, the sparse MPC as the cube per stage).
pub const MAX_DRONES: usize = 64;
/// Fewest drones a model may have.
pub const MIN_DRONES: usize = 2;
/// Allowed masses (ball, beam, drones), kg: wide enough for the limit cases the models are
/// checked in (a massless ball, drones so heavy they stay put), narrow enough that every
/// derived quantity stays finite.
pub const MASS_RANGE: (Real, Real) = (1e-9, 1e9);
/// Allowed lengths (half beam length, cable), m.
pub const LENGTH_RANGE: (Real, Real) = (1e-3, 1e3);
/// Allowed gravity, m/s^2: a small asteroid's 0.01 to ten times Jupiter's.
pub const GRAVITY_RANGE: (Real, Real) = (1e-2, 250.0);
/// Allowed viscous damping on the cable angles, 1/s.
pub const DAMPING_RANGE: (Real, Real) = (0.0, 1e3);

/// A parameter that is out of its allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("parameter `{field}` = {value:?}: must be {allowed}")]
pub struct ParamError {
    /// Name of the offending field, as in the configuration files.
    pub field: String,
    /// The value given.
    pub value: Real,
    /// What is allowed, in words.
    pub allowed: String,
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

    /// Checks every field against its physical range: masses in [`MASS_RANGE`], lengths in
    /// [`LENGTH_RANGE`], gravity in [`GRAVITY_RANGE`], damping in [`DAMPING_RANGE`],
    /// [`MIN_DRONES`] to [`MAX_DRONES`] drones. The message spells the range.
    pub fn validate(&self) -> Result<(), ParamError> {
        let within = |field: String, value: Real, (lo, hi): (Real, Real), unit: &str| {
            if value.is_finite() && (lo..=hi).contains(&value) {
                Ok(())
            } else {
                Err(ParamError {
                    field,
                    value,
                    allowed: if lo > 0.0 {
                        format!("finite and > 0, from {lo:e} to {hi:e} {unit}")
                    } else {
                        format!("finite and >= 0, from {lo} to {hi:e} {unit}")
                    },
                })
            }
        };
        within("m_ball".into(), self.m_ball, MASS_RANGE, "kg")?;
        within("m_beam".into(), self.m_beam, MASS_RANGE, "kg")?;
        within("half_length".into(), self.half_length, LENGTH_RANGE, "m")?;
        within("cable".into(), self.cable, LENGTH_RANGE, "m")?;
        within("gravity".into(), self.gravity, GRAVITY_RANGE, "m/s^2")?;
        if !(MIN_DRONES..=MAX_DRONES).contains(&self.m_drones.len()) {
            return Err(ParamError {
                field: "m_drones".into(),
                value: self.m_drones.len() as Real,
                allowed: format!("a list of {MIN_DRONES} to {MAX_DRONES} drone masses"),
            });
        }
        for (i, &m) in self.m_drones.iter().enumerate() {
            within(format!("m_drones[{i}]"), m, MASS_RANGE, "kg")?;
        }
        within("damping".into(), self.damping, DAMPING_RANGE, "1/s")?;
        Ok(())
    }

    /// Lift of drone `i` at hover: `m_di g + (m_b + m_B) g / n` (the load shared evenly).
    pub fn hover_lift(&self, i: usize) -> Real {
        let n = self.n_drones() as Real;
        self.m_drones[i] * self.gravity + (self.m_ball + self.m_beam) * self.gravity / n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn study_is_inside_every_range() {
        assert!(Params::study().validate().is_ok());
        let mut three = Params::study();
        three.m_drones = vec![10.0; 3];
        assert!(three.validate().is_ok());
    }

    #[test]
    fn out_of_range_values_name_the_field_and_the_range() {
        for (field, set) in [
            (
                "m_ball",
                (|p: &mut Params| p.m_ball = 1e160) as fn(&mut Params),
            ),
            ("gravity", |p| p.gravity = 1e-300),
            ("cable", |p| p.cable = 1e300),
            ("damping", |p| p.damping = -1.0),
            ("m_drones[1]", |p| p.m_drones[1] = 0.0),
        ] {
            let mut p = Params::study();
            set(&mut p);
            let e = p.validate().unwrap_err();
            assert_eq!(e.field, field);
            assert!(e.to_string().contains(" to "), "{e}");
        }
        let e = Params {
            m_drones: vec![1.0; MAX_DRONES + 1],
            ..Params::study()
        }
        .validate()
        .unwrap_err();
        assert!(e.allowed.contains(&MAX_DRONES.to_string()));
    }
}
