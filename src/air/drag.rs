//! Quadratic aerodynamic drag from the velocity relative to the air (DESIGN.md section 7):
//!
//! ```text
//! F = -1/2 rho Cd A |v - w| (v - w)
//! ```
//!
//! with `rho` the air density (1.225 kg/m^3 unless given), `Cd A` the body's drag area,
//! `v` its velocity and `w` the wind. The drag is isotropic (one `Cd A` for every direction
//! of the relative velocity). On the beam it is a distributed load: the drag area spread
//! uniformly over the length `2L`, each element feeling its own relative velocity
//! `S'(s) - w`, `S(s) = O + s c`; its resultant and first moment
//! `int f ds`, `int s f ds` act on the beam's points `O` and `c`
//! (Gauss-Legendre, [`BEAM_NODES`] nodes).

use super::AirError;
use crate::model::Scalar;
use crate::Real;
use serde::{Deserialize, Serialize};

/// Sea-level air density, kg/m^3.
pub const RHO_SEA_LEVEL: Real = 1.225;

/// Nodes of the Gauss-Legendre rule along the beam.
pub const BEAM_NODES: usize = 8;

/// 8-point Gauss-Legendre nodes and weights on `[-1, 1]`.
pub(crate) const GAUSS_8: [(Real, Real); 8] = [
    (-0.960_289_856_497_536_2, 0.101_228_536_290_376_3),
    (-0.796_666_477_413_626_8, 0.222_381_034_453_374_5),
    (-0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (-0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (0.796_666_477_413_626_8, 0.222_381_034_453_374_5),
    (0.960_289_856_497_536_2, 0.101_228_536_290_376_3),
];

/// Drag coefficient and reference area of one body.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyDrag {
    /// Drag coefficient `Cd` (dimensionless).
    #[serde(default)]
    pub cd: Real,
    /// Reference area `A`, m^2.
    #[serde(default)]
    pub area: Real,
}

impl BodyDrag {
    /// `Cd A`, m^2.
    pub fn drag_area(&self) -> Real {
        self.cd * self.area
    }

    /// Checks `cd` and `area` finite and `>= 0` (the key names the field at fault).
    pub fn validate(&self) -> Result<(), AirError> {
        for (key, v) in [("cd", self.cd), ("area", self.area)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(AirError::Value {
                    key,
                    value: v,
                    allowed: "finite and >= 0",
                });
            }
        }
        Ok(())
    }
}

/// Drag of every body of the team: the drones (each the same), the beam and the ball, in
/// air of density `rho`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TeamDrag {
    /// Air density, kg/m^3.
    pub rho: Real,
    /// Each drone.
    pub drone: BodyDrag,
    /// The beam (its area spread along its length).
    pub beam: BodyDrag,
    /// The ball.
    pub ball: BodyDrag,
}

impl TeamDrag {
    /// Whether any body has a drag area.
    pub fn is_active(&self) -> bool {
        [self.drone, self.beam, self.ball]
            .iter()
            .any(|b| b.drag_area() > 0.0)
    }
}

/// `-k |r| r` for the relative velocity `r = v - w`, `k = 1/2 rho Cd A` (exactly zero, with
/// zero derivatives, at `r = 0`, where `|r| r` is differentiable with derivative zero).
pub fn quadratic<D: Scalar>(k: Real, r: [D; 2]) -> [D; 2] {
    let s = r[0] * r[0] + r[1] * r[1];
    if k == 0.0 || s.re() == 0.0 {
        return [D::zero(), D::zero()];
    }
    let m = s.sqrt() * (-k);
    [m * r[0], m * r[1]]
}

/// The drag force on a body of drag `body` moving at `v` in wind `w`, in air of density
/// `rho`, N.
pub fn force(rho: Real, body: &BodyDrag, v: [Real; 2], w: [Real; 2]) -> [Real; 2] {
    quadratic(0.5 * rho * body.drag_area(), [v[0] - w[0], v[1] - w[1]])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_force_is_the_formula() {
        let b = BodyDrag {
            cd: 1.2,
            area: 0.05,
        };
        // v - w = (3, -4): |r| = 5; F = -1/2 1.225 0.06 5 (3, -4).
        let f = force(1.225, &b, [1.0, -1.0], [-2.0, 3.0]);
        let k = 0.5 * 1.225 * 0.06 * 5.0;
        assert!((f[0] + 3.0 * k).abs() < 1e-15 && (f[1] - 4.0 * k).abs() < 1e-15);
        assert_eq!(force(1.225, &b, [2.0, 1.0], [2.0, 1.0]), [0.0, 0.0]);
        let nodes: Real = GAUSS_8.iter().map(|n| n.1).sum();
        assert!((nodes - 2.0).abs() < 1e-14);
        // The rule integrates s^14 exactly: 2/15.
        let m: Real = GAUSS_8.iter().map(|n| n.1 * n.0.powi(14)).sum();
        assert!((m - 2.0 / 15.0).abs() < 1e-14);
    }
}
