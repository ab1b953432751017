//! The "1-cosine" discrete gust of MIL-F-8785C, as an event in time.
//!
//! Over the gust length `d_m` (here its rise time `T = d_m / V` at the convection speed `V`)
//! the gust speed rises to its amplitude `V_m` and stays there:
//!
//! ```text
//! v(t) = 0                                   t < t0
//! v(t) = V_m / 2 (1 - cos(pi (t - t0) / T))  t0 <= t <= t0 + T
//! v(t) = V_m                                 t > t0 + T
//! ```
//!
//! An optional `hold` ends the gust: after `hold` seconds at `V_m` it falls back to zero by
//! the mirrored shape over another `T` (a pulse). The gust blows along the direction
//! `(cos theta, sin theta)` in the XZ plane (`theta` in degrees from `+x` toward `+z`: 0 is
//! a wind toward drone 2, 90 an updraught).

use super::AirError;
use crate::Real;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// One discrete gust.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gust {
    /// Start time `t0`, s.
    pub t: Real,
    /// Rise time `T = d_m / V`, s.
    pub duration: Real,
    /// Amplitude `V_m`, m/s (negative: against the direction).
    pub amplitude: Real,
    /// Direction `theta`, degrees from `+x` toward `+z`.
    #[serde(default)]
    pub direction: Real,
    /// Time at the amplitude before the gust falls back, s (absent: it stays).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold: Option<Real>,
}

impl Gust {
    /// Checks the fields: `t >= 0`, `duration > 0`, `hold >= 0`, all finite.
    pub fn validate(&self) -> Result<(), AirError> {
        let bad = |key, value, allowed| {
            Err(AirError::Value {
                key,
                value,
                allowed,
            })
        };
        if !(self.t.is_finite() && self.t >= 0.0) {
            return bad("t", self.t, "finite and >= 0");
        }
        if !(self.duration.is_finite() && self.duration > 0.0) {
            return bad("duration", self.duration, "finite and > 0");
        }
        if !self.amplitude.is_finite() {
            return bad("amplitude", self.amplitude, "finite");
        }
        if !self.direction.is_finite() {
            return bad("direction", self.direction, "finite (degrees)");
        }
        if let Some(h) = self.hold {
            if !(h.is_finite() && h >= 0.0) {
                return bad("hold", h, "finite and >= 0");
            }
        }
        Ok(())
    }

    /// Gust speed `v(t)` along its direction, m/s.
    pub fn speed(&self, t: Real) -> Real {
        let rise = |s: Real| {
            if s <= 0.0 {
                0.0
            } else if s >= self.duration {
                1.0
            } else {
                0.5 * (1.0 - (PI * s / self.duration).cos())
            }
        };
        let s = t - self.t;
        let up = rise(s);
        let down = match self.hold {
            Some(h) => rise(s - self.duration - h),
            None => 0.0,
        };
        self.amplitude * (up - down)
    }

    /// Gust velocity `(v_x, v_z)` at `t`, m/s.
    pub fn velocity(&self, t: Real) -> [Real; 2] {
        let v = self.speed(t);
        let th = self.direction.to_radians();
        [v * th.cos(), v * th.sin()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shape_of_mil_f_8785c() {
        let g = Gust {
            t: 2.0,
            duration: 1.0,
            amplitude: 4.0,
            direction: 90.0,
            hold: None,
        };
        assert_eq!(g.speed(1.9), 0.0);
        assert!((g.speed(2.5) - 2.0).abs() < 1e-12, "half way: V_m / 2");
        assert_eq!(g.speed(3.0), 4.0);
        assert_eq!(g.speed(100.0), 4.0);
        let v = g.velocity(2.5);
        assert!(
            v[0].abs() < 1e-12 && (v[1] - 2.0).abs() < 1e-12,
            "an updraught"
        );
        let pulse = Gust {
            hold: Some(0.5),
            ..g
        };
        assert_eq!(pulse.speed(3.25), 4.0);
        assert!((pulse.speed(4.0) - 2.0).abs() < 1e-12, "falling: mirrored");
        assert_eq!(pulse.speed(4.6), 0.0);
        assert!(Gust { duration: 0.0, ..g }.validate().is_err());
    }
}
