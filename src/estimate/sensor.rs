//! Sensors as data: which state component each one reads, its noise, and the output
//! matrix `C` and noise covariance `R = diag(sigma^2)` of a set of them.

use super::EstimateError;
use crate::model::{Quantity, StateLayout};
use crate::Real;
use nalgebra::DMatrix;
use std::fmt;

/// One sensor (names of DESIGN.md section 7; drones numbered 1..n from -x to +x).
///
/// Each reads one state of `X = [x', z', phi', x, z, phi]` linearly:
/// `y = e_j' X + v`, `v ~ N(0, sigma^2)`, except the load cell ([`Sensor::Tension`]): the
/// cable tension is a constraint force, whose linearization depends on the inputs (a `D`
/// term) and on the mechanism, not on the study's linear model alone, so a [`SensorSet`]
/// refuses it ([`EstimateError::NotAState`]); the simulator measures it on the multibody
/// plants ([`crate::sim::sensing`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Sensor {
    /// The drone's altitude `z_i` (barometer, GNSS), m.
    Altitude {
        /// Drone number, 1..n.
        drone: usize,
    },
    /// The drone's vertical velocity `z_i'`, m/s.
    ClimbRate {
        /// Drone number, 1..n.
        drone: usize,
    },
    /// The cable angle `phi_i` from an encoder at the attachment, rad.
    CableAngle {
        /// Drone number, 1..n.
        drone: usize,
    },
    /// The tension of the drone's cable from a load cell at the attachment, N.
    Tension {
        /// Drone number, 1..n.
        drone: usize,
    },
    /// The ball's position `x` along the beam (a camera), m.
    BallCamera,
}

impl Sensor {
    /// The drone the sensor is on (`None` for the ball camera, whose carrier is a property of
    /// the [`SensorSet`]).
    pub fn drone(&self) -> Option<usize> {
        match *self {
            Sensor::Altitude { drone }
            | Sensor::ClimbRate { drone }
            | Sensor::CableAngle { drone }
            | Sensor::Tension { drone } => Some(drone),
            Sensor::BallCamera => None,
        }
    }

    /// The state index read (for a team of layout `layout`; the drone must be in range),
    /// `None` for the load cell, which reads a constraint force.
    pub fn state(&self, layout: &StateLayout) -> Option<usize> {
        Some(match *self {
            Sensor::Altitude { drone } => layout.position(Quantity::Altitude(drone - 1)),
            Sensor::ClimbRate { drone } => layout.rate(Quantity::Altitude(drone - 1)),
            Sensor::CableAngle { drone } => layout.position(Quantity::CableAngle(drone - 1)),
            Sensor::Tension { .. } => return None,
            Sensor::BallCamera => layout.position(Quantity::BallPosition),
        })
    }

    /// The kind's name without the drone (`altitude`, `climb_rate`, `cable_angle`,
    /// `tension`, `ball_camera`: DESIGN.md section 7).
    pub fn kind(&self) -> &'static str {
        match *self {
            Sensor::Altitude { .. } => "altitude",
            Sensor::ClimbRate { .. } => "climb_rate",
            Sensor::CableAngle { .. } => "cable_angle",
            Sensor::Tension { .. } => "tension",
            Sensor::BallCamera => "ball_camera",
        }
    }
}

impl fmt::Display for Sensor {
    /// `altitude1`, `climb_rate2`, `cable_angle1`, `tension2`, `ball_camera`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Sensor::Altitude { drone } => write!(f, "altitude{drone}"),
            Sensor::ClimbRate { drone } => write!(f, "climb_rate{drone}"),
            Sensor::CableAngle { drone } => write!(f, "cable_angle{drone}"),
            Sensor::Tension { drone } => write!(f, "tension{drone}"),
            Sensor::BallCamera => write!(f, "ball_camera"),
        }
    }
}

/// A sensor with its noise standard deviation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    /// What is measured.
    pub sensor: Sensor,
    /// Noise standard deviation (the state's unit), > 0.
    pub sigma: Real,
}

/// A validated set of sensors on a team of `n_drones` drones: distinct sensors, drones in
/// `1..=n`, every `sigma` finite and > 0; the ball camera carried by a drone or fixed on the
/// beam (`camera_carrier = None`).
#[derive(Debug, Clone, PartialEq)]
pub struct SensorSet {
    n_drones: usize,
    sensors: Vec<Measured>,
    camera_carrier: Option<usize>,
}

impl SensorSet {
    /// Validates `sensors` for a team of `n_drones`; their order is the order of the rows
    /// of `C` and of a measurement vector. A load cell is refused
    /// ([`EstimateError::NotAState`]).
    pub fn new(n_drones: usize, sensors: Vec<Measured>) -> Result<Self, EstimateError> {
        if n_drones == 0 {
            return Err(EstimateError::Drones(n_drones));
        }
        for (i, m) in sensors.iter().enumerate() {
            if let Sensor::Tension { .. } = m.sensor {
                return Err(EstimateError::NotAState(m.sensor.to_string()));
            }
            if let Some(d) = m.sensor.drone() {
                if d == 0 || d > n_drones {
                    return Err(EstimateError::SensorDrone {
                        sensor: m.sensor.to_string(),
                        drone: d,
                        n_drones,
                    });
                }
            }
            if !(m.sigma.is_finite() && m.sigma > 0.0) {
                return Err(EstimateError::SensorSigma {
                    sensor: m.sensor.to_string(),
                    sigma: m.sigma,
                });
            }
            if sensors[..i].iter().any(|o| o.sensor == m.sensor) {
                return Err(EstimateError::DuplicateSensor(m.sensor.to_string()));
            }
        }
        Ok(SensorSet {
            n_drones,
            sensors,
            camera_carrier: None,
        })
    }

    /// Every sensor of every drone and the ball camera, each with its sigma
    /// (`altitude`, `climb_rate`, `cable_angle`, `camera` in that order of arguments).
    pub fn full(
        n_drones: usize,
        altitude: Real,
        climb_rate: Real,
        cable_angle: Real,
        camera: Real,
    ) -> Result<Self, EstimateError> {
        let mut s = Vec::with_capacity(3 * n_drones + 1);
        for drone in 1..=n_drones {
            s.push(Measured {
                sensor: Sensor::Altitude { drone },
                sigma: altitude,
            });
            s.push(Measured {
                sensor: Sensor::ClimbRate { drone },
                sigma: climb_rate,
            });
            s.push(Measured {
                sensor: Sensor::CableAngle { drone },
                sigma: cable_angle,
            });
        }
        s.push(Measured {
            sensor: Sensor::BallCamera,
            sigma: camera,
        });
        SensorSet::new(n_drones, s)
    }

    /// The same set with the ball camera carried by drone `carrier` (1..n), so that it counts
    /// among that drone's local sensors.
    pub fn with_camera_on(mut self, carrier: usize) -> Result<Self, EstimateError> {
        if carrier == 0 || carrier > self.n_drones {
            return Err(EstimateError::SensorDrone {
                sensor: Sensor::BallCamera.to_string(),
                drone: carrier,
                n_drones: self.n_drones,
            });
        }
        self.camera_carrier = Some(carrier);
        Ok(self)
    }

    /// Number of drones.
    pub fn n_drones(&self) -> usize {
        self.n_drones
    }

    /// Number of states `2 (1 + 2n)`.
    pub fn n_states(&self) -> usize {
        StateLayout::new(self.n_drones).n_states()
    }

    /// The sensors, in row order.
    pub fn sensors(&self) -> &[Measured] {
        &self.sensors
    }

    /// Number of measurements (rows of `C`).
    pub fn len(&self) -> usize {
        self.sensors.len()
    }

    /// No sensor at all.
    pub fn is_empty(&self) -> bool {
        self.sensors.is_empty()
    }

    /// The drone carrying the ball camera, if any.
    pub fn camera_carrier(&self) -> Option<usize> {
        self.camera_carrier
    }

    /// The drone owning sensor `s` (the camera's carrier for the ball camera).
    pub fn owner(&self, s: &Sensor) -> Option<usize> {
        s.drone().or(if *s == Sensor::BallCamera {
            self.camera_carrier
        } else {
            None
        })
    }

    /// The sub-set of the sensors whose indices are given (in that order), with the same
    /// camera carrier.
    pub fn subset(&self, indices: &[usize]) -> SensorSet {
        SensorSet {
            n_drones: self.n_drones,
            sensors: indices.iter().map(|&i| self.sensors[i]).collect(),
            camera_carrier: self.camera_carrier,
        }
    }

    /// The sensors drone `drone` (1..n) owns.
    pub fn local(&self, drone: usize) -> SensorSet {
        let idx: Vec<usize> = (0..self.sensors.len())
            .filter(|&i| self.owner(&self.sensors[i].sensor) == Some(drone))
            .collect();
        self.subset(&idx)
    }

    /// Output matrix `C` (p x n): row `i` is `e_j'` for the state `j` sensor `i` reads, in the
    /// state order `[x', z1', .., phi1', .., x, z1, .., phi1, ..]`.
    pub fn c(&self) -> DMatrix<Real> {
        let layout = StateLayout::new(self.n_drones);
        let mut c = DMatrix::zeros(self.sensors.len(), layout.n_states());
        for (i, m) in self.sensors.iter().enumerate() {
            if let Some(j) = m.sensor.state(&layout) {
                c[(i, j)] = 1.0;
            }
        }
        c
    }

    /// Measurement noise covariance `R = diag(sigma_i^2)` (p x p).
    pub fn r(&self) -> DMatrix<Real> {
        let mut r = DMatrix::zeros(self.sensors.len(), self.sensors.len());
        for (i, m) in self.sensors.iter().enumerate() {
            r[(i, i)] = m.sigma * m.sigma;
        }
        r
    }

    /// Names of the sensors, in row order.
    pub fn names(&self) -> Vec<String> {
        self.sensors.iter().map(|m| m.sensor.to_string()).collect()
    }
}
