//! The scenario's sensors, an array of tables (DESIGN.md section 7 names):
//!
//! ```toml
//! [[sensor]]
//! kind = "altitude"        # altitude | climb_rate | cable_angle | tension | ball_camera
//! drone = 1                # the drone it is on (1..n); for ball_camera the carrier, or
//!                          # absent for a camera fixed on the beam
//! sigma = 0.02             # noise standard deviation in the reading's unit (m, m/s, rad, N)
//! rate = 5.0               # Hz (default: the control rate 1/Ts); must divide the control rate
//! latency = 0              # samples from taking a reading to its arrival (default 0)
//! dropout = 0.0            # probability that a reading is lost, [0, 1) (default 0)
//! ```
//!
//! Validated with every other key ([`Scenario::prepare`]); errors name `sensor[i].<field>`,
//! which the file reader locates at `file:line:column`. The readings are generated from the
//! plant's true state by [`crate::sim::SensorSuite`] (streams `sensor-noise-<name>`,
//! `sensor-dropout-<name>` at `(seed, sample)`); a load cell (`tension`) needs a multibody
//! plant. [`Scenario::sensor_set`] is the set the linear analysis
//! ([`crate::estimate::observability`]) and the filters take: every sensor but the load
//! cells.

use super::{PlantKind, Scenario, ScenarioError};
use crate::estimate::{EstimateError, KalmanEstimator, KalmanKind, Measured, Sensor, SensorSet};
use crate::sim::{Channel, Estimation, SensorSuite, TensionProbe};
use crate::Real;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// The kinds of sensor a `[[sensor]]` may name.
pub const SENSOR_KINDS: &[&str] = &[
    "altitude",
    "climb_rate",
    "cable_angle",
    "tension",
    "ball_camera",
];

/// One `[[sensor]]` table as written (module documentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorFile {
    /// `altitude`, `climb_rate`, `cable_angle`, `tension` or `ball_camera`.
    pub kind: String,
    /// The drone it is on, 1..n (the ball camera's carrier; absent: fixed on the beam).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drone: Option<u64>,
    /// Noise standard deviation, the reading's unit.
    pub sigma: Real,
    /// Rate, Hz (absent: the control rate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate: Option<Real>,
    /// Latency, samples.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub latency: u64,
    /// Dropout probability.
    #[serde(default, skip_serializing_if = "is_zero_real")]
    pub dropout: Real,
}

fn is_zero(v: &u64) -> bool {
    *v == 0
}

fn is_zero_real(v: &Real) -> bool {
    *v == 0.0
}

fn invalid(i: usize, field: &str, value: String, allowed: String) -> ScenarioError {
    ScenarioError::Invalid {
        key: if field.is_empty() {
            format!("sensor[{i}]")
        } else {
            format!("sensor[{i}].{field}")
        },
        value,
        allowed,
    }
}

/// The channel of sensor `i` of a team of `n` drones at control period `ts`.
fn channel(i: usize, s: &SensorFile, n: usize, ts: Real) -> Result<Channel, ScenarioError> {
    let drone = match s.drone {
        None => None,
        Some(d) if (1..=n as u64).contains(&d) => Some(d as usize),
        Some(d) => {
            return Err(invalid(
                i,
                "drone",
                d.to_string(),
                format!("a drone number, 1 to {n} (numbered from -x to +x)"),
            ))
        }
    };
    let need = |drone: Option<usize>| {
        drone.ok_or_else(|| {
            invalid(
                i,
                "kind",
                format!("\"{}\" without `drone`", s.kind),
                format!("a {} sensor is on a drone: give `drone` (1 to {n})", s.kind),
            )
        })
    };
    let sensor = match s.kind.as_str() {
        "altitude" => Sensor::Altitude {
            drone: need(drone)?,
        },
        "climb_rate" => Sensor::ClimbRate {
            drone: need(drone)?,
        },
        "cable_angle" => Sensor::CableAngle {
            drone: need(drone)?,
        },
        "tension" => Sensor::Tension {
            drone: need(drone)?,
        },
        "ball_camera" => Sensor::BallCamera,
        other => {
            return Err(invalid(
                i,
                "kind",
                format!("\"{other}\""),
                format!("one of {}", SENSOR_KINDS.join(", ")),
            ))
        }
    };
    if !(s.sigma.is_finite() && s.sigma > 0.0) {
        return Err(invalid(
            i,
            "sigma",
            s.sigma.to_string(),
            "a noise standard deviation in the reading's unit (m, m/s, rad, N), finite and > 0"
                .into(),
        ));
    }
    let control = 1.0 / ts;
    let every = match s.rate {
        None => 1,
        Some(rate) => {
            let ratio = control / rate;
            let whole = ratio.round();
            if !(rate.is_finite()
                && rate > 0.0
                && whole >= 1.0
                && (ratio - whole).abs() <= 1e-9 * ratio)
            {
                let divisors: Vec<String> = (1..=4)
                    .map(|d| format!("{}", fmt_hz(control / d as Real)))
                    .collect();
                return Err(invalid(
                    i,
                    "rate",
                    format!("{rate} Hz"),
                    format!(
                        "the control rate 1/Ts = {} Hz divided by a whole number ({} Hz, ..)",
                        fmt_hz(control),
                        divisors.join(", ")
                    ),
                ));
            }
            whole as usize
        }
    };
    let latency = usize::try_from(s.latency).unwrap_or(usize::MAX);
    if latency > crate::sim::sensing::MAX_LATENCY {
        return Err(invalid(
            i,
            "latency",
            s.latency.to_string(),
            format!(
                "a whole number of samples, 0 to {}",
                crate::sim::sensing::MAX_LATENCY
            ),
        ));
    }
    if !(s.dropout.is_finite() && (0.0..1.0).contains(&s.dropout)) {
        return Err(invalid(
            i,
            "dropout",
            s.dropout.to_string(),
            "a probability, at least 0 and below 1".into(),
        ));
    }
    Ok(Channel {
        sensor,
        owner: drone,
        sigma: s.sigma,
        every,
        latency,
        dropout: s.dropout,
    })
}

/// A rate in Hz at 4 significant figures.
fn fmt_hz(v: Real) -> String {
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// Checks the scenario's sensors (keys `sensor[i].<field>`): kinds, drones, sigmas, rates
/// dividing the control rate, latencies, dropouts, each sensor once, load cells only on the
/// multibody plants.
pub(super) fn validate(sc: &Scenario) -> Result<(), ScenarioError> {
    sc.sensor_channels()?;
    sc.estimation(0).map(|_| ())
}

impl Scenario {
    /// The channels of the scenario's `[[sensor]]` tables, validated (module documentation).
    pub fn sensor_channels(&self) -> Result<Vec<Channel>, ScenarioError> {
        let n = self.layout().n_drones;
        let mut out: Vec<Channel> = Vec::with_capacity(self.sensors.len());
        for (i, s) in self.sensors.iter().enumerate() {
            let c = channel(i, s, n, self.ts)?;
            if let Some(j) = out.iter().position(|o| o.sensor == c.sensor) {
                return Err(invalid(
                    i,
                    "kind",
                    format!(
                        "\"{}\" (drone {})",
                        s.kind,
                        c.sensor.drone().map_or("-".into(), |d| d.to_string())
                    ),
                    format!("each sensor once: `sensor[{j}]` is the same sensor"),
                ));
            }
            if matches!(c.sensor, Sensor::Tension { .. })
                && matches!(self.plant, PlantKind::Discrete | PlantKind::PaperLinear)
            {
                return Err(invalid(
                    i,
                    "kind",
                    "\"tension\"".into(),
                    format!(
                        "a load cell reads the multibody model's cable tension: plant \
                         paper-nonlinear or exact, not {}",
                        self.plant.name()
                    ),
                ));
            }
            out.push(c);
        }
        if out
            .iter()
            .filter(|c| c.sensor == Sensor::BallCamera)
            .count()
            > 1
        {
            return Err(invalid(
                0,
                "",
                "two ball cameras".into(),
                "at most one ball camera".into(),
            ));
        }
        Ok(out)
    }

    /// The sensors that generate readings of run sample `sample` (`None` when the scenario
    /// has none): streams at `(self.seed, sample)`, load cells on the plant's multibody model
    /// with its drag and wind.
    pub fn sensor_suite(&self, sample: u64) -> Result<Option<SensorSuite>, ScenarioError> {
        let channels = self.sensor_channels()?;
        if channels.is_empty() {
            return Ok(None);
        }
        let tension = match self.plant {
            PlantKind::Discrete | PlantKind::PaperLinear => None,
            PlantKind::PaperNonlinear | PlantKind::Exact => {
                let variant = if self.plant == PlantKind::Exact {
                    crate::model::Variant::Exact
                } else {
                    crate::model::Variant::Paper
                };
                let model = self.with_drag(crate::model::Multibody::new(
                    &self.params,
                    variant,
                    self.ball,
                )?)?;
                Some(TensionProbe::new(model, self.wind_field()?))
            }
        };
        SensorSuite::new(channels, self.layout().n_drones, tension, self.seed, sample)
            .map(Some)
            .map_err(|e| ScenarioError::Invalid {
                key: match &e {
                    crate::sim::SuiteError::Channel { index, .. }
                    | crate::sim::SuiteError::NoTensionModel { index, .. } => {
                        format!("sensor[{index}]")
                    }
                },
                value: String::new(),
                allowed: e.to_string(),
            })
    }

    /// The sensor set of the linear analysis and the filters: every sensor but the load
    /// cells (returned apart by name), the camera with its carrier.
    pub fn sensor_set(&self) -> Result<(SensorSet, Vec<String>), ScenarioError> {
        let channels = self.sensor_channels()?;
        let n = self.layout().n_drones;
        let mut left_out = vec![];
        let mut measured = vec![];
        let mut carrier = None;
        for c in &channels {
            match c.sensor {
                Sensor::Tension { .. } => left_out.push(c.sensor.to_string()),
                s => {
                    if s == Sensor::BallCamera {
                        carrier = c.owner;
                    }
                    measured.push(Measured {
                        sensor: s,
                        sigma: c.sigma,
                    })
                }
            }
        }
        let to_err = |e: EstimateError| ScenarioError::Invalid {
            key: "sensor".into(),
            value: String::new(),
            allowed: e.to_string(),
        };
        let mut set = SensorSet::new(n, measured).map_err(to_err)?;
        if let Some(d) = carrier {
            set = set.with_camera_on(d).map_err(to_err)?;
        }
        Ok((set, left_out))
    }
}

/// Kinds of `[estimator]`.
pub const ESTIMATOR_KINDS: &[&str] = &["kalman", "kalman-tv"];

/// The `[estimator]` section: the controllers read the estimate of a Kalman filter fed by
/// the `[[sensor]]` readings instead of the true state.
///
/// ```toml
/// [estimator]
/// kind = "kalman-tv"     # kalman (steady-state gain) | kalman-tv (time-varying: multi-rate,
///                        # dropouts, late readings)
/// lift_sd = 1.0          # N: process noise Q_w = B diag(lift_sd^2) B' + state_sd^2 I
/// state_sd = 1e-4        # per-sample process noise on every state, the state's unit
/// initial_sd = 0.1       # P0 = initial_sd^2 I around the scenario's initial state
/// ```
///
/// The filter runs on the design model at `Ts`; `R = diag(sigma^2)` from the sensors; load
/// cells are not used (they read no state). A sensor set that leaves an unstable or marginal
/// mode unobservable is refused, the directions named.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorFile {
    /// `kalman` or `kalman-tv`.
    pub kind: String,
    /// Lift noise of the process model, N (default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lift_sd: Option<Real>,
    /// Process noise on every state, per sample (default 1e-4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_sd: Option<Real>,
    /// Initial standard deviation of every state (default 0.1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_sd: Option<Real>,
}

/// Default `lift_sd`, N.
pub const DEFAULT_LIFT_SD: Real = 1.0;
/// Default `state_sd`.
pub const DEFAULT_STATE_SD: Real = 1e-4;
/// Default `initial_sd`.
pub const DEFAULT_INITIAL_SD: Real = 0.1;

fn est_invalid(field: &str, value: String, allowed: String) -> ScenarioError {
    ScenarioError::Invalid {
        key: format!("estimator.{field}"),
        value,
        allowed,
    }
}

impl Scenario {
    /// The estimator of run sample `sample` with the sensors that feed it (`None` without
    /// `[estimator]`); refused when the sensors are not detectable, naming the directions.
    pub fn estimation(&self, sample: u64) -> Result<Option<Estimation>, ScenarioError> {
        let Some(e) = &self.estimator else {
            return Ok(None);
        };
        let kind = match e.kind.as_str() {
            "kalman" => KalmanKind::SteadyState,
            "kalman-tv" => KalmanKind::TimeVarying,
            other => {
                return Err(est_invalid(
                    "kind",
                    format!("\"{other}\""),
                    format!("one of {}", ESTIMATOR_KINDS.join(", ")),
                ))
            }
        };
        let check = |field: &str, v: Option<Real>, default: Real, zero_ok: bool| {
            let v = v.unwrap_or(default);
            if v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0)) {
                Ok(v)
            } else {
                Err(est_invalid(
                    field,
                    v.to_string(),
                    format!(
                        "a standard deviation, finite and {}",
                        if zero_ok { ">= 0" } else { "> 0" }
                    ),
                ))
            }
        };
        let lift = check("lift_sd", e.lift_sd, DEFAULT_LIFT_SD, true)?;
        let state = check("state_sd", e.state_sd, DEFAULT_STATE_SD, true)?;
        let initial = check("initial_sd", e.initial_sd, DEFAULT_INITIAL_SD, false)?;
        if !self.measurement.is_empty() {
            return Err(ScenarioError::Conflict {
                key: "estimator".into(),
                value: format!("\"{}\"", e.kind),
                other: "measurement".into(),
                other_value: "a noise table".into(),
                allowed: "an estimator reads the `[[sensor]]` readings; drop `[measurement]` \
                          (noise on the state itself)"
                    .into(),
            });
        }
        let Some(suite) = self.sensor_suite(sample)? else {
            return Err(est_invalid(
                "kind",
                format!("\"{}\"", e.kind),
                "an estimator needs sensors: add `[[sensor]]` tables".into(),
            ));
        };
        let (set, _) = self.sensor_set()?;
        let design = self.design(self.ts)?.discrete;
        let n = design.n_states();
        let mut rows = Vec::with_capacity(suite.channels().len());
        let (mut row, mut latency, mut every_sample) = (0, 0, true);
        for c in suite.channels() {
            if matches!(c.sensor, Sensor::Tension { .. }) {
                rows.push(None);
            } else {
                rows.push(Some(row));
                row += 1;
                latency = latency.max(c.latency);
                every_sample &= c.every == 1 && c.dropout == 0.0;
            }
        }
        let b = &design.b;
        let q_w =
            b * DMatrix::from_diagonal_element(b.ncols(), b.ncols(), lift * lift) * b.transpose()
                + DMatrix::from_diagonal_element(n, n, state * state);
        let p0 = DMatrix::from_diagonal_element(n, n, initial * initial);
        let filter = KalmanEstimator::new(
            kind,
            &design,
            &set,
            &q_w,
            &self.x0,
            &p0,
            rows,
            latency,
            every_sample,
        )
        .map_err(|err| ScenarioError::Invalid {
            key: match err {
                EstimateError::Undetectable { .. } => "sensor".into(),
                _ => "estimator.kind".into(),
            },
            value: format!("\"{}\"", e.kind),
            allowed: err.to_string(),
        })?;
        Ok(Some(Estimation::new(suite, Box::new(filter), b.ncols())))
    }
}
