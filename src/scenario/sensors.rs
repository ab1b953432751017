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
use crate::estimate::{
    AugmentedNoise, DisturbanceModel, EkfEstimator, EstimateError, ExtendedKalman, KalmanEstimator,
    KalmanKind, LoadCell, Measured, OffsetFreeKalman, Sensor, SensorSet,
};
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
    sc.validate_estimators()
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
            if matches!(c.sensor, Sensor::Tension { .. }) && self.position_loop.is_some() {
                // The load cell's model reads the study's state on the rigid rail; with
                // position loops the cables hang from moving drones: refused, not guessed.
                return Err(invalid(
                    i,
                    "kind",
                    "\"tension\"".into(),
                    "a load cell without [position_loop]: its model is the rigid rail's".into(),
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

/// Kinds of `[estimator]` and of a run's `estimator`.
pub const ESTIMATOR_KINDS: &[&str] = &[
    "none",
    "kalman",
    "kalman-tv",
    "ekf",
    "offset-free",
    "consensus",
];

/// The `[estimator]` section: the controllers read the estimate of a filter fed by the
/// `[[sensor]]` readings instead of the true state.
///
/// ```toml
/// [estimator]
/// kind = "kalman-tv"     # none (the true state) | kalman (steady-state gain) | kalman-tv
///                        # (time-varying: multi-rate, dropouts, late readings) | ekf (extended,
///                        # on the exact nonlinear model, load cells used) | offset-free (MPC
///                        # runs: the disturbance-augmented filter and target) | consensus (a
///                        # filter on every drone, messages to its neighbours)
/// lift_sd = 1.0          # N: process noise Q_w = B diag(lift_sd^2) B' + state_sd^2 I
/// state_sd = 1e-4        # per-sample process noise on every state, the state's unit
/// initial_sd = 0.1       # P0 = initial_sd^2 I around the scenario's initial state
/// force_sd = [2.8, 0.041] # N: unmodelled horizontal forces on the load and on the ball
///                        # (the wind's drag) as process noise through their columns B_f:
///                        # Q_w += B_f diag(force_sd^2) B_f'
/// disturbance_sd = [10.0, 0.03, 1.0, 1.0]   # offset-free: random walk per sample of
///                        # [load_force_x, ball_force_x, bias1, bias<n>], N
/// disturbance_initial_sd = [20.0, 0.1, 5.0, 5.0]   # offset-free: P0 of the disturbances
///                        # around 0, N (how large they may be at the start)
/// rounds = 10           # consensus: exchange rounds per sample (0: each drone alone)
/// edges = [[1, 2]]       # consensus: the neighbour graph (default: the line of drones)
/// camera_drone = 1       # consensus: the node of a ball camera fixed on the beam
///
/// [[runs]]
/// label = "lqr-true-state"
/// estimator = "none"     # this run's choice, overriding [estimator].kind
/// controller = { type = "lqr" }
/// ```
///
/// * `kalman`, `kalman-tv`: [`KalmanEstimator`] on the design model at `Ts`,
///   `R = diag(sigma^2)` from the sensors; load cells are not used (they read no state of
///   the linear model).
/// * `ekf`: [`EkfEstimator`] ([`ExtendedKalman`]) on the exact multibody model of the
///   scenario's parameters and ball, without the air (the filter, like the design, knows
///   nothing of the wind), whatever `design` is: the controllers keep their gains from the
///   design model and only what they read changes, so a run with `ekf` and one with the true
///   state differ in the sensing alone. Load cells are rows (their Jacobian from the
///   mechanism's automatic differentiation); `Q_w`'s `B` is the exact model's, linearized at
///   rest. It allocates per sample.
/// * `offset-free`: only for `mpc` runs with `design = "exact"`: the run's MPC becomes
///   [`crate::control::OffsetFreeMpc`] on the exact model's linearization with the
///   disturbances `[load_force_x, ball_force_x, bias1, bias<n>]` (the outer drones' lift
///   biases: [`DisturbanceModel::load_and_bias_on`]), reading [`OffsetFreeKalman`]: the
///   disturbance-augmented time-varying Kalman filter on the `[[sensor]]` readings as
///   `kalman-tv` has them (noise, rates, dropouts, a late reading applied at its sample;
///   load cells left out; at least as many rows as disturbances), from `[initial]` and
///   `d = 0` with `P0_d = diag(disturbance_initial_sd^2)`; the controlled
///   outputs are [`offset_free_outputs`] (the ball's position and the mean altitude).
///
/// * `consensus`: [`crate::estimate::ConsensusEstimator`] on the design model, a node per
///   drone fed by the sensors it carries (a fixed camera: `camera_drone`'s), `rounds`
///   exchanges per sample with the neighbours of `edges`; each drone applies its own input
///   from its own node's estimate ([`crate::estimate::DroneWise`], one copy of the run's
///   controller per drone). With `rounds = 0` a drone whose own sensors are not detectable
///   is refused at `rounds`; with `rounds > 0` the graph must be connected.
///
/// A sensor set that leaves an unstable or marginal mode unobservable is refused, the
/// directions named; a run's unknown kind is an error at `runs[i].estimator`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorFile {
    /// One of [`ESTIMATOR_KINDS`].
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
    /// Process noise of unmodelled horizontal forces `[load_force_x, ball_force_x]`, N per
    /// sample (the air's drag on the beam and on the ball): `Q_w` gains
    /// `B_f diag(force_sd^2) B_f'` with `B_f` the forces' columns from the mechanism (default
    /// none; every filter: for offset-free on the plant states, beside the disturbances'
    /// random walk).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force_sd: Option<Vec<Real>>,
    /// Offset-free: the disturbances' random walk per sample, one standard deviation per
    /// disturbance `[load_force_x, ball_force_x, bias1, ..]`, N (default
    /// [`DEFAULT_DISTURBANCE_SD`], then 1 N per further bias).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disturbance_sd: Option<Vec<Real>>,
    /// Offset-free: the disturbances' initial standard deviations around 0 (`P0_d`), N
    /// (default [`DEFAULT_DISTURBANCE_INITIAL_SD`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disturbance_initial_sd: Option<Vec<Real>>,
    /// Consensus: exchange rounds per sample (default 10; 0: each drone its own filter,
    /// no messages).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rounds: Option<u64>,
    /// Consensus: the neighbour graph, pairs of drones `[i, j]` (default: the line, drone
    /// `i` with `i + 1`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edges: Option<Vec<[u64; 2]>>,
    /// Consensus: the drone whose node reads a ball camera fixed on the beam (default 1; a
    /// carried camera is its carrier's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_drone: Option<u64>,
    /// Per run: `(label, kind)` from the file's `[[runs]] estimator = ..` (not a key of
    /// `[estimator]`).
    #[serde(skip)]
    pub per_run: Vec<(String, String)>,
    /// The parameters the filters' models are built on (`None`: the scenario's). A
    /// campaign that draws the plant's parameters sets the nominal here, so that the filter
    /// knows the plant no better than the controllers' design does (not a file key).
    #[serde(skip)]
    pub model: Option<crate::model::Params>,
}

/// Default `lift_sd`, N.
pub const DEFAULT_LIFT_SD: Real = 1.0;
/// Default `state_sd`.
pub const DEFAULT_STATE_SD: Real = 1e-4;
/// Default `initial_sd`.
pub const DEFAULT_INITIAL_SD: Real = 0.1;
/// Default consensus `rounds` per sample.
pub const DEFAULT_ROUNDS: u64 = 10;
/// Largest consensus `rounds` per sample (the library's limit).
pub const MAX_ROUNDS: u64 = 10_000;
/// Default `disturbance_sd` of two drones, N: each disturbance's size per sample (a 5 m/s
/// wind is 9 N on the beam and 0.036 N on the ball; lift biases of a newton or two), so a
/// step is learned in a few samples (README, offset-free MPC).
pub const DEFAULT_DISTURBANCE_SD: [Real; 4] = [10.0, 0.03, 1.0, 1.0];
/// Default `disturbance_initial_sd`, N: `[load_force_x, ball_force_x, bias1, bias<n>]` at
/// the start (the time-varying filter learns a disturbance present from the start at this
/// size in its first samples, whatever its random walk).
pub const DEFAULT_DISTURBANCE_INITIAL_SD: [Real; 4] = [20.0, 0.1, 5.0, 5.0];

fn est_invalid(field: &str, value: String, allowed: String) -> ScenarioError {
    ScenarioError::Invalid {
        key: format!("estimator.{field}"),
        value,
        allowed,
    }
}

/// Which estimator a run reads (resolved from `[estimator]` and the run's override).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EstimatorKind {
    /// The true state.
    None,
    /// [`KalmanEstimator`], steady-state gain.
    Kalman,
    /// [`KalmanEstimator`], time-varying.
    KalmanTv,
    /// [`EkfEstimator`].
    Ekf,
    /// [`crate::control::OffsetFreeMpc`]'s own filter.
    OffsetFree,
    /// [`crate::estimate::ConsensusEstimator`]: a filter on every drone, exchanging with its
    /// neighbours; each drone's input from its own estimate ([`crate::estimate::DroneWise`]).
    Consensus,
}

impl EstimatorKind {
    /// The kind named `name` ([`ESTIMATOR_KINDS`]).
    pub fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "none" => EstimatorKind::None,
            "kalman" => EstimatorKind::Kalman,
            "kalman-tv" => EstimatorKind::KalmanTv,
            "ekf" => EstimatorKind::Ekf,
            "offset-free" => EstimatorKind::OffsetFree,
            "consensus" => EstimatorKind::Consensus,
            _ => return None,
        })
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            EstimatorKind::None => "none",
            EstimatorKind::Kalman => "kalman",
            EstimatorKind::KalmanTv => "kalman-tv",
            EstimatorKind::Ekf => "ekf",
            EstimatorKind::OffsetFree => "offset-free",
            EstimatorKind::Consensus => "consensus",
        }
    }

    /// An [`crate::estimate::Estimator`] in the simulator's hook (not the true state).
    pub fn in_the_loop(self) -> bool {
        self != EstimatorKind::None
    }
}

/// The validated noise levels of `[estimator]`.
struct Noise {
    lift: Real,
    state: Real,
    initial: Real,
    /// `[load_force_x, ball_force_x]`, N (`None`: no force noise).
    force: Option<[Real; 2]>,
}

impl Noise {
    /// The process noise `Q_w = B diag(lift^2) B' + state^2 I (+ B_f diag(force^2) B_f')` of a
    /// model with input columns `b` and the load and ball force columns `b_f` (its first two
    /// columns are used; `None`: no force noise, as without `force_sd`).
    fn process(&self, b: &DMatrix<Real>, b_f: Option<&DMatrix<Real>>) -> DMatrix<Real> {
        let n = b.nrows();
        let mut q = b
            * DMatrix::from_diagonal_element(b.ncols(), b.ncols(), self.lift * self.lift)
            * b.transpose()
            + DMatrix::from_diagonal_element(n, n, self.state * self.state);
        if let (Some(b_f), Some(sd)) = (b_f, self.force) {
            for (j, s) in sd.iter().enumerate() {
                q.ger(s * s, &b_f.column(j), &b_f.column(j), 1.0);
            }
        }
        q
    }
}

impl Scenario {
    /// The estimator run `run` reads: its `estimator` override, else `[estimator].kind`, else
    /// the true state. An unknown name is an error at `runs[i].estimator` or
    /// `estimator.kind`.
    pub fn run_estimator(&self, run: usize) -> Result<EstimatorKind, ScenarioError> {
        let Some(e) = &self.estimator else {
            return Ok(EstimatorKind::None);
        };
        let label = self.runs.get(run).map(|r| r.label.as_str());
        if let Some((_, kind)) = e.per_run.iter().find(|(l, _)| Some(l.as_str()) == label) {
            return EstimatorKind::parse(kind).ok_or_else(|| ScenarioError::Invalid {
                key: format!("runs[{run}].estimator"),
                value: format!("\"{kind}\""),
                allowed: format!("one of {}", ESTIMATOR_KINDS.join(", ")),
            });
        }
        self.scenario_estimator()
    }

    /// `[estimator].kind` (the true state without the section).
    pub fn scenario_estimator(&self) -> Result<EstimatorKind, ScenarioError> {
        let Some(e) = &self.estimator else {
            return Ok(EstimatorKind::None);
        };
        EstimatorKind::parse(&e.kind).ok_or_else(|| {
            est_invalid(
                "kind",
                format!("\"{}\"", e.kind),
                format!("one of {}", ESTIMATOR_KINDS.join(", ")),
            )
        })
    }

    /// The run whose label is `label` (the controllers of [`Scenario::prepare`] carry their
    /// run's label).
    pub fn run_index(&self, label: &str) -> Option<usize> {
        self.runs.iter().position(|r| r.label == label)
    }

    /// Checks `[estimator]`, every run's choice and builds each estimator once (sample 0).
    pub(super) fn validate_estimators(&self) -> Result<(), ScenarioError> {
        let Some(e) = &self.estimator else {
            return Ok(());
        };
        self.scenario_estimator()?;
        for (label, _) in &e.per_run {
            if self.run_index(label).is_none() {
                return Err(est_invalid(
                    "kind",
                    format!("an estimator for run {label:?}"),
                    "a run of the scenario".into(),
                ));
            }
        }
        let consensus = (0..self.runs.len())
            .map(|i| self.run_estimator(i))
            .collect::<Result<Vec<_>, _>>()?
            .contains(&EstimatorKind::Consensus)
            || self.scenario_estimator()? == EstimatorKind::Consensus;
        for (field, given) in [
            ("rounds", e.rounds.is_some()),
            ("edges", e.edges.is_some()),
            ("camera_drone", e.camera_drone.is_some()),
        ] {
            if given && !consensus {
                return Err(est_invalid(
                    field,
                    format!("`{field}` with no run reading \"consensus\""),
                    "a key of the consensus filter: set kind = \"consensus\" (or a run's \
                     estimator), or drop it"
                        .into(),
                ));
            }
        }
        let mut built = vec![];
        for i in 0..self.runs.len() {
            let kind = self.run_estimator(i)?;
            if kind == EstimatorKind::OffsetFree {
                self.check_offset_free(i)?;
            }
            if !built.contains(&kind) {
                self.estimation_of(kind, 0)
                    .map_err(|err| at_run(err, i, kind, e))?;
                built.push(kind);
            }
        }
        Ok(())
    }

    fn noise(&self) -> Result<Noise, ScenarioError> {
        let e = self.estimator.as_ref();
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
        Ok(Noise {
            lift: check("lift_sd", e.and_then(|e| e.lift_sd), DEFAULT_LIFT_SD, true)?,
            state: check(
                "state_sd",
                e.and_then(|e| e.state_sd),
                DEFAULT_STATE_SD,
                true,
            )?,
            initial: check(
                "initial_sd",
                e.and_then(|e| e.initial_sd),
                DEFAULT_INITIAL_SD,
                false,
            )?,
            force: match e.and_then(|e| e.force_sd.as_ref()) {
                None => None,
                Some(v) if v.len() == 2 && v.iter().all(|v| v.is_finite() && *v >= 0.0) => {
                    Some([v[0], v[1]])
                }
                Some(v) => {
                    return Err(est_invalid(
                        "force_sd",
                        format!("{v:?}"),
                        "two standard deviations, finite and >= 0, N: [load_force_x, \
                         ball_force_x]"
                            .into(),
                    ))
                }
            },
        })
    }

    /// The estimator of run sample `sample` with the sensors that feed it (`None` without
    /// `[estimator]`, or when its kind is `none` or `offset-free`); refused when the sensors
    /// are not detectable, naming the directions. The scenario's own kind: a run's override
    /// is [`Scenario::run_estimation`].
    pub fn estimation(&self, sample: u64) -> Result<Option<Estimation>, ScenarioError> {
        self.estimation_of(self.scenario_estimator()?, sample)
    }

    /// The estimator run `run` reads on sample `sample` ([`Scenario::estimation`]).
    pub fn run_estimation(
        &self,
        run: usize,
        sample: u64,
    ) -> Result<Option<Estimation>, ScenarioError> {
        self.estimation_of(self.run_estimator(run)?, sample)
    }

    /// The estimator of kind `kind` for sample `sample` (`None`: the true state).
    pub fn estimation_of(
        &self,
        kind: EstimatorKind,
        sample: u64,
    ) -> Result<Option<Estimation>, ScenarioError> {
        if !kind.in_the_loop() {
            return Ok(None);
        }
        let noise = self.noise()?;
        let name = kind.name();
        if !self.measurement.is_empty() {
            return Err(ScenarioError::Conflict {
                key: "estimator".into(),
                value: format!("\"{name}\""),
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
                format!("\"{name}\""),
                "an estimator needs sensors: add `[[sensor]]` tables".into(),
            ));
        };
        let (set, _) = self.sensor_set()?;
        let n_lin = set.len();
        let mut rows = Vec::with_capacity(suite.channels().len());
        let mut cells = vec![];
        let (mut row, mut latency, mut every_sample) = (0, 0, true);
        for c in suite.channels() {
            if let Sensor::Tension { drone } = c.sensor {
                if kind == EstimatorKind::Ekf {
                    rows.push(Some(n_lin + cells.len()));
                    cells.push(LoadCell {
                        drone,
                        sigma: c.sigma,
                    });
                    latency = latency.max(c.latency);
                } else {
                    rows.push(None);
                }
            } else {
                rows.push(Some(row));
                row += 1;
                latency = latency.max(c.latency);
                every_sample &= c.every == 1 && c.dropout == 0.0;
            }
        }
        let to_err = |err: EstimateError| ScenarioError::Invalid {
            key: match err {
                EstimateError::Undetectable { .. } => "sensor".into(),
                _ => "estimator.kind".into(),
            },
            value: format!("\"{name}\""),
            allowed: err.to_string(),
        };
        let n = self.layout().n_states();
        let params = self
            .estimator
            .as_ref()
            .and_then(|e| e.model.as_ref())
            .unwrap_or(&self.params);
        // The force columns of the filter's model (the design's variant, or the exact one
        // for the EKF), when `force_sd` asks for them.
        let force_columns = |variant: crate::model::Variant| -> Result<_, ScenarioError> {
            let Some(sd) = noise.force else {
                return Ok(None);
            };
            let model = crate::model::Multibody::new(params, variant, self.ball)?;
            let dm = DisturbanceModel::load_and_bias_on(&model, self.ts, &[])
                .map_err(|e| est_invalid("force_sd", format!("{sd:?}"), e.to_string()))?;
            Ok(Some(dm.b_d().clone()))
        };
        let q_w = |b: &DMatrix<Real>, b_f: &Option<DMatrix<Real>>| noise.process(b, b_f.as_ref());
        let p0 = DMatrix::from_diagonal_element(n, n, noise.initial * noise.initial);
        let m = self.layout().n_inputs();
        if kind == EstimatorKind::Consensus {
            let design = self.filter_design(params)?;
            let f = force_columns(self.design)?;
            let filter = self.consensus_filter(&design, set, &q_w(&design.b, &f), &p0)?;
            let estimator = crate::estimate::ConsensusEstimator::new(filter, rows, n_lin, latency)
                .map_err(to_err)?;
            return Ok(Some(Estimation::new(suite, Box::new(estimator), m)));
        }
        let estimator: Box<dyn crate::estimate::Estimator> = if kind == EstimatorKind::OffsetFree {
            Box::new(self.offset_free_estimator(&set, rows, latency)?)
        } else if kind == EstimatorKind::Ekf {
            let model =
                crate::model::Multibody::new(params, crate::model::Variant::Exact, self.ball)?;
            let b = crate::lti::c2d(&model.linearize()?.full, self.ts)
                .map_err(|e| est_invalid("kind", format!("\"{name}\""), e.to_string()))?
                .b;
            let f = force_columns(crate::model::Variant::Exact)?;
            let filter =
                ExtendedKalman::new(model, self.ts, &set, &cells, &q_w(&b, &f), &self.x0, &p0)
                    .map_err(to_err)?;
            Box::new(EkfEstimator::new(filter, rows, latency).map_err(to_err)?)
        } else {
            let design = self.filter_design(params)?;
            let f = force_columns(self.design)?;
            let filter = KalmanEstimator::new(
                if kind == EstimatorKind::Kalman {
                    KalmanKind::SteadyState
                } else {
                    KalmanKind::TimeVarying
                },
                &design,
                &set,
                &q_w(&design.b, &f),
                &self.x0,
                &p0,
                rows,
                latency,
                every_sample,
            )
            .map_err(to_err)?;
            Box::new(filter)
        };
        Ok(Some(Estimation::new(suite, estimator, m)))
    }

    /// The design model at `Ts` on the filters' parameters `params`.
    fn filter_design(
        &self,
        params: &crate::model::Params,
    ) -> Result<crate::lti::DiscreteSs, ScenarioError> {
        Ok(if params == &self.params {
            self.design(self.ts)?.discrete
        } else {
            let mut nominal = self.clone();
            nominal.params = params.clone();
            nominal.design(self.ts)?.discrete
        })
    }

    /// The consensus filter of `[estimator]` (keys `rounds`, `edges`, `camera_drone`) on
    /// `design` for the sensor set `set` (a fixed camera given to `camera_drone`): refused
    /// when the team's set is not detectable, and with `rounds = 0` when a drone's own
    /// sensors are not (each drone is then its own filter), the directions named.
    fn consensus_filter(
        &self,
        design: &crate::lti::DiscreteSs,
        set: SensorSet,
        q_w: &DMatrix<Real>,
        p0: &DMatrix<Real>,
    ) -> Result<crate::estimate::ConsensusKalman, ScenarioError> {
        let e = self.estimator.as_ref();
        let n = self.layout().n_drones;
        let rounds = e.and_then(|e| e.rounds).unwrap_or(DEFAULT_ROUNDS);
        if rounds > MAX_ROUNDS {
            return Err(est_invalid(
                "rounds",
                rounds.to_string(),
                format!("exchange rounds per sample, 0 to {MAX_ROUNDS}"),
            ));
        }
        let edges: Vec<(usize, usize)> = match e.and_then(|e| e.edges.as_ref()) {
            None => (1..n).map(|i| (i, i + 1)).collect(),
            Some(list) => {
                let mut out = Vec::with_capacity(list.len());
                for (i, &[a, b]) in list.iter().enumerate() {
                    if a == b || !(1..=n as u64).contains(&a) || !(1..=n as u64).contains(&b) {
                        return Err(est_invalid(
                            &format!("edges[{i}]"),
                            format!("[{a}, {b}]"),
                            format!("a pair of distinct drones, each 1 to {n}"),
                        ));
                    }
                    out.push((a as usize, b as usize));
                }
                out
            }
        };
        let set = match (set.camera_carrier(), e.and_then(|e| e.camera_drone)) {
            (Some(_), Some(d)) => {
                return Err(est_invalid(
                    "camera_drone",
                    d.to_string(),
                    format!(
                        "only for a ball camera fixed on the beam: this camera is carried by \
                         drone {} (its node reads it)",
                        set.camera_carrier().unwrap_or(0)
                    ),
                ))
            }
            (Some(_), None) => set,
            (None, d) => {
                let d = d.unwrap_or(1);
                if !(1..=n as u64).contains(&d) {
                    return Err(est_invalid(
                        "camera_drone",
                        d.to_string(),
                        format!("the drone (1 to {n}) whose node reads the fixed camera"),
                    ));
                }
                if set.sensors().iter().any(|m| m.sensor == Sensor::BallCamera) {
                    set.with_camera_on(d as usize).map_err(|err| {
                        est_invalid("camera_drone", d.to_string(), err.to_string())
                    })?
                } else {
                    set
                }
            }
        };
        let x0 = &self.x0;
        // The team's sensors must be detectable (the centralized filter's check); with no
        // messages every drone's own.
        crate::estimate::TimeVaryingKalman::new(design, &set, q_w, x0, p0).map_err(|err| {
            ScenarioError::Invalid {
                key: "sensor".into(),
                value: "\"consensus\"".into(),
                allowed: err.to_string(),
            }
        })?;
        if rounds == 0 {
            for d in 1..=n {
                let local = set.local(d);
                let why = if local.is_empty() {
                    "it carries no sensor".to_string()
                } else {
                    match crate::estimate::TimeVaryingKalman::new(design, &local, q_w, x0, p0) {
                        Ok(_) => continue,
                        Err(err) => err.to_string(),
                    }
                };
                return Err(est_invalid(
                    "rounds",
                    "0".into(),
                    format!(
                        "with no messages each drone is its own filter, and drone {d}'s own \
                         sensors do not do: {why}; give rounds >= 1 or drone {d} more sensors"
                    ),
                ));
            }
        }
        crate::estimate::ConsensusKalman::new(design, &set, &edges, rounds as usize, q_w, x0, p0)
            .map_err(|err| est_invalid("edges", format!("{edges:?}"), err.to_string()))
    }

    /// Run `index`'s controller as [`crate::estimate::DroneWise`]: one copy of it per drone
    /// (each reading its own node's estimate), when the run reads the consensus filter.
    pub(super) fn drone_wise_controller(
        &self,
        index: usize,
        design: &super::Design,
    ) -> Result<Box<dyn crate::control::Controller>, ScenarioError> {
        let layout = self.layout();
        if layout.n_inputs() != layout.n_drones {
            return Err(ScenarioError::Invalid {
                key: format!("runs[{index}].estimator"),
                value: "\"consensus\"".into(),
                allowed: format!(
                    "one lift per drone: this team has {} inputs for {} drones",
                    layout.n_inputs(),
                    layout.n_drones
                ),
            });
        }
        let drones = (0..layout.n_drones)
            .map(|_| self.single_controller(index, design))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Box::new(crate::estimate::DroneWise::new(
            drones,
            layout.n_inputs(),
        )))
    }

    /// What an offset-free run needs (module documentation of [`EstimatorFile`]).
    fn check_offset_free(&self, run: usize) -> Result<(), ScenarioError> {
        let bad = |value: String, allowed: &str| ScenarioError::Invalid {
            key: format!("runs[{run}].estimator"),
            value,
            allowed: allowed.into(),
        };
        if !matches!(self.runs[run].controller, super::ControllerSpec::Mpc(_)) {
            return Err(bad(
                "\"offset-free\" for a run that is not `type = \"mpc\"`".into(),
                "offset-free is the MPC's: give this run another estimator (none, kalman, \
                 kalman-tv, ekf)",
            ));
        }
        if self.design != crate::model::Variant::Exact {
            return Err(ScenarioError::Conflict {
                key: format!("runs[{run}].estimator"),
                value: "\"offset-free\"".into(),
                other: "design".into(),
                other_value: format!("{:?}", self.design).to_lowercase(),
                allowed: "the offset-free MPC runs on the exact model's linearization (its \
                          disturbance columns come from the mechanism): set design = \"exact\""
                    .into(),
            });
        }
        Ok(())
    }

    /// The disturbance model of the offset-free runs ([`DisturbanceModel::load_and_bias_on`]
    /// the outer drones `[1, n]`, on the exact model of the scenario's parameters: with more
    /// drones the other bias combinations move nothing) and the validated `disturbance_sd`
    /// and `disturbance_initial_sd`.
    fn offset_free_model(&self) -> Result<(DisturbanceModel, Vec<Real>, Vec<Real>), ScenarioError> {
        // The filter's and the controller's model: a campaign's nominal parameters when it
        // draws the plant's (`EstimatorFile::model`), else the scenario's.
        let params = self
            .estimator
            .as_ref()
            .and_then(|e| e.model.as_ref())
            .unwrap_or(&self.params);
        let model = crate::model::Multibody::new(params, crate::model::Variant::Exact, self.ball)?;
        let outer = [1, self.layout().n_drones];
        let dm = DisturbanceModel::load_and_bias_on(&model, self.ts, &outer)
            .map_err(|e| est_invalid("kind", "\"offset-free\"".into(), e.to_string()))?;
        let nd = dm.n_disturbances();
        let names = dm.names().join(", ");
        let e = self.estimator.as_ref();
        let sds = |field: &str, given: Option<&Vec<Real>>, default: &[Real]| {
            let v = given.cloned().unwrap_or_else(|| default.to_vec());
            if v.len() != nd || v.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(est_invalid(
                    field,
                    format!("{v:?}"),
                    format!("{nd} standard deviations, finite and > 0, N: [{names}]"),
                ));
            }
            Ok(v)
        };
        let d_sd = sds(
            "disturbance_sd",
            e.and_then(|e| e.disturbance_sd.as_ref()),
            &DEFAULT_DISTURBANCE_SD,
        )?;
        let d0_sd = sds(
            "disturbance_initial_sd",
            e.and_then(|e| e.disturbance_initial_sd.as_ref()),
            &DEFAULT_DISTURBANCE_INITIAL_SD,
        )?;
        Ok((dm, d_sd, d0_sd))
    }

    /// The offset-free runs' filter ([`OffsetFreeKalman`]) on the sensor rows `set`, fed by
    /// the suite's channels (`rows`), late by at most `latency` samples: `Q_x = B
    /// diag(lift_sd^2) B' + state_sd^2 I` with the exact model's `B` (plus `B_f
    /// diag(force_sd^2) B_f'` with the load and ball force columns, given `force_sd`), `Q_d =
    /// diag(disturbance_sd^2)`, from `[initial]` with `P0_x = initial_sd^2 I` and `d = 0`
    /// with `P0_d = diag(disturbance_initial_sd^2)`.
    fn offset_free_estimator(
        &self,
        set: &SensorSet,
        rows: Vec<Option<usize>>,
        latency: usize,
    ) -> Result<OffsetFreeKalman, ScenarioError> {
        let noise = self.noise()?;
        let (dm, d_sd, d0_sd) = self.offset_free_model()?;
        let n = self.layout().n_states();
        // The load and ball forces are the model's first two disturbance columns.
        let q_x = noise.process(&dm.plant().b, Some(dm.b_d()));
        let diag = |sd: &[Real]| {
            DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
                sd.len(),
                sd.iter().map(|v| v * v),
            ))
        };
        let augmented = AugmentedNoise {
            r: set.sensors().iter().map(|s| s.sigma * s.sigma).collect(),
            q_x,
            q_d: diag(&d_sd),
            x0: self.x0.clone(),
            p0_x: DMatrix::from_diagonal_element(n, n, noise.initial * noise.initial),
            p0_d: diag(&d0_sd),
        };
        OffsetFreeKalman::new(&dm, &set.c(), &set.names(), &augmented, rows, latency).map_err(
            |err| ScenarioError::Invalid {
                key: "sensor".into(),
                value: "\"offset-free\"".into(),
                allowed: err.to_string(),
            },
        )
    }

    /// The offset-free MPC of run `run` (its settings) on the exact model, reading the
    /// loop's [`OffsetFreeKalman`] ([`crate::control::OffsetFreeMpc::reading_the_loop`]; the
    /// module documentation of [`EstimatorFile`]).
    pub fn offset_free_controller(
        &self,
        run: usize,
        settings: &crate::control::MpcSettings,
    ) -> Result<crate::control::OffsetFreeMpc, ScenarioError> {
        self.check_offset_free(run)?;
        let label = self.runs[run].label.clone();
        let (dm, _, _) = self.offset_free_model()?;
        let mpc = crate::control::Mpc::new(
            label.clone(),
            dm.plant(),
            &self.input_bounds,
            settings.clone(),
        )
        .map_err(|source| ScenarioError::Mpc {
            run: label.clone(),
            index: run,
            source,
        })?;
        crate::control::OffsetFreeMpc::reading_the_loop(
            label.clone(),
            mpc,
            self.input_bounds.clone(),
            &dm,
            offset_free_outputs(self.layout()),
        )
        .map_err(|source| ScenarioError::Mpc {
            run: label,
            index: run,
            source,
        })
    }
}

/// The controlled outputs of the offset-free MPC: the ball's position and the mean altitude
/// (with more than two drones the target's lifts are then the least-norm ones:
/// [`crate::control::SteadyState`]).
pub fn offset_free_outputs(layout: crate::model::StateLayout) -> DMatrix<Real> {
    use crate::model::Quantity;
    let n = layout.n_drones;
    let mut h = DMatrix::zeros(2, layout.n_states());
    h[(0, layout.position(Quantity::BallPosition))] = 1.0;
    for i in 0..n {
        h[(1, layout.position(Quantity::Altitude(i)))] = 1.0 / n as Real;
    }
    h
}

/// An estimator error of run `run`'s kind located at the run when the run chose it.
fn at_run(err: ScenarioError, run: usize, kind: EstimatorKind, e: &EstimatorFile) -> ScenarioError {
    let overridden = e.per_run.iter().any(|(_, k)| k == kind.name()) && e.kind != kind.name();
    match err {
        ScenarioError::Invalid {
            key,
            value,
            allowed,
        } if overridden && key == "estimator.kind" => ScenarioError::Invalid {
            key: format!("runs[{run}].estimator"),
            value,
            allowed,
        },
        other => other,
    }
}

/// `[estimator]` with the runs' choices of the file's `[[runs]] estimator` (a section of kind
/// `none` when only runs choose).
pub(super) fn estimator_with_runs(
    section: Option<&EstimatorFile>,
    per_run: Vec<(String, String)>,
) -> Option<EstimatorFile> {
    if section.is_none() && per_run.is_empty() {
        return None;
    }
    let mut e = section.cloned().unwrap_or(EstimatorFile {
        kind: "none".into(),
        lift_sd: None,
        state_sd: None,
        initial_sd: None,
        force_sd: None,
        disturbance_sd: None,
        disturbance_initial_sd: None,
        rounds: None,
        edges: None,
        camera_drone: None,
        per_run: vec![],
        model: None,
    });
    e.per_run = per_run;
    Some(e)
}

/// The `[estimator]` section as written (the runs' choices go to `[[runs]]`; a section of
/// kind `none` with nothing else is left out).
pub(super) fn estimator_without_runs(e: Option<&EstimatorFile>) -> Option<EstimatorFile> {
    let mut e = e?.clone();
    e.per_run.clear();
    e.model = None;
    let empty = e.kind == "none"
        && e.lift_sd.is_none()
        && e.state_sd.is_none()
        && e.initial_sd.is_none()
        && e.force_sd.is_none()
        && e.disturbance_sd.is_none()
        && e.disturbance_initial_sd.is_none()
        && e.rounds.is_none()
        && e.edges.is_none()
        && e.camera_drone.is_none();
    (!empty).then_some(e)
}
