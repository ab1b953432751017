//! Measurement noise on the fed-back state: the controller reads
//!
//! ```text
//! y_k = x_k + sigma .* n_k,   n_k ~ N(0, I), independent over states and samples
//! ```
//!
//! with one standard deviation per state (state order; 0: that state is read exactly),
//! while observers, the record and the CSV keep the true `x_k`. This is the baseline an
//! estimator has to beat.
//!
//! Random streams (see [`crate::random`]): the noise of the state named `<state>` (the
//! CSV names: `x`, `z1`, `phi2_dot`, ..) is the stream `measurement-noise-<state>` at
//! `(seed, sample)`; sample `k` of a run uses its `k`-th normal (drawn for every state
//! whose sigma is not 0).

use crate::model::StateLayout;
use crate::random::Stream;
use crate::Real;

/// Noise added to the state the controller reads, built once per run set-up.
#[derive(Debug, Clone)]
pub struct Sensing {
    sigma: Vec<Real>,
    names: Vec<String>,
    streams: Vec<Stream>,
    seed: u64,
    sample: u64,
}

/// A measurement noise standard deviation out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("sigma of state {index} (`{name}`) = {value}: must be finite and >= 0")]
pub struct SensingError {
    /// State index (state order).
    pub index: usize,
    /// Its name.
    pub name: String,
    /// Value given.
    pub value: Real,
}

impl Sensing {
    /// Noise of standard deviations `sigma` (state order, one per state of a layout of
    /// `sigma.len() / 2 - 1` positions) drawn from `measurement-noise-<state>` at `(seed, sample)`.
    pub fn new(sigma: &[Real], seed: u64, sample: u64) -> Result<Self, SensingError> {
        let n = sigma.len();
        let layout = StateLayout::new((n / 2).saturating_sub(1) / 2);
        let layout_names = layout.state_names();
        let names: Vec<String> = (0..n)
            .map(|i| {
                format!(
                    "measurement-noise-{}",
                    layout_names
                        .get(i)
                        .cloned()
                        .unwrap_or_else(|| format!("state{i}"))
                )
            })
            .collect();
        for (index, &value) in sigma.iter().enumerate() {
            if !(value.is_finite() && value >= 0.0) {
                return Err(SensingError {
                    index,
                    name: layout_names.get(index).cloned().unwrap_or_default(),
                    value,
                });
            }
        }
        Ok(Sensing {
            sigma: sigma.to_vec(),
            streams: names.iter().map(|s| Stream::new(seed, sample, s)).collect(),
            names,
            seed,
            sample,
        })
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.sigma.len()
    }

    /// Whether every sigma is 0 (the measurement is the state).
    pub fn is_exact(&self) -> bool {
        self.sigma.iter().all(|&s| s == 0.0)
    }

    /// The stream name of state `i`.
    pub fn stream_name(&self, i: usize) -> &str {
        &self.names[i]
    }

    /// Back to the start of a run (streams rewound).
    pub fn reset(&mut self) {
        for (s, n) in self.streams.iter_mut().zip(&self.names) {
            *s = Stream::new(self.seed, self.sample, n);
        }
    }

    /// The measurement of `x` into `y` (allocates nothing).
    pub fn measure(&mut self, x: &[Real], y: &mut [Real]) {
        for i in 0..x.len() {
            y[i] = if self.sigma[i] != 0.0 {
                x[i] + self.sigma[i] * self.streams[i].normal()
            } else {
                x[i]
            };
        }
    }
}

// ---------------------------------------------------------------------------------------
// Sensors of a team: readings of the true state at their own rates, late and lost.
// ---------------------------------------------------------------------------------------

/// One sensor of a [`SensorSuite`]: what it reads, who carries it, its noise, its rate as a
/// whole number of control samples between readings, its latency and its dropout
/// probability.
///
/// A reading taken at sample `k` (when `k` is a multiple of `every`) is
/// `y = h(x_k) + sigma n`, `n ~ N(0, 1)` from the stream `sensor-noise-<name>`; it is lost
/// with probability `dropout` (a uniform of `sensor-dropout-<name>` below it) and arrives
/// at sample `k + latency`. `h` reads one state, or for the load cell the cable tension
/// `T_i = (f_i + D_zi - m_di (g + z_i'')) / cos phi_i` of the multibody model
/// ([`crate::model::Multibody::cable_tensions_in`]) with the command held over the hold
/// that ends at `t_k` (the lift before the new command; an imperfect drone's true lift is
/// not the command, [`crate::sim::actuator`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Channel {
    /// What is read.
    pub sensor: crate::estimate::Sensor,
    /// The drone that carries it (1..n; `None`: a ball camera fixed on the beam).
    pub owner: Option<usize>,
    /// Noise standard deviation, the reading's unit (> 0).
    pub sigma: Real,
    /// Control samples between readings (>= 1: the control rate divided by the sensor's).
    pub every: usize,
    /// Samples from taking a reading to its arrival (0: at once).
    pub latency: usize,
    /// Probability that a reading is lost, `[0, 1)`.
    pub dropout: Real,
}

/// Largest latency of a [`Channel`], samples.
pub const MAX_LATENCY: usize = 1000;

pub use crate::estimate::Reading;

/// Why a [`SensorSuite`] could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SuiteError {
    /// A channel out of range.
    #[error("sensor {index} (`{name}`): {what}")]
    Channel {
        /// Channel index.
        index: usize,
        /// Its name (`altitude1`, `ball_camera`).
        name: String,
        /// What is wrong and what is allowed.
        what: String,
    },
    /// A load cell on a plant without a multibody model.
    #[error("sensor {index} (`{name}`): a load cell needs the multibody model (plants paper-nonlinear, exact)")]
    NoTensionModel {
        /// Channel index.
        index: usize,
        /// Its name.
        name: String,
    },
}

/// The cable tensions of a multibody model at a state (the load cells' `h`).
#[derive(Debug, Clone)]
pub struct TensionProbe {
    model: crate::model::Multibody,
    ws: crate::model::Workspace<Real>,
    wind: Option<crate::air::WindField>,
    input: Vec<Real>,
    out: Vec<Real>,
}

impl TensionProbe {
    /// The tensions of `model` flying in `wind` (`None`: still air).
    pub fn new(model: crate::model::Multibody, wind: Option<crate::air::WindField>) -> Self {
        let n = model.layout().n_drones;
        let m = n + if wind.is_some() { 2 } else { 0 };
        TensionProbe {
            ws: model.workspace(),
            model,
            wind,
            input: vec![0.0; m],
            out: vec![0.0; n],
        }
    }

    /// Every cable's tension at time `t`, state `x`, under the held lift deviations `u`
    /// (NaN where the model cannot be evaluated).
    pub fn tensions(&mut self, t: Real, x: &[Real], u: &[Real]) -> &[Real] {
        let n = self.out.len();
        self.input[..n].copy_from_slice(&u[..n]);
        if let Some(field) = &mut self.wind {
            let w = field.at(t);
            self.input[n..n + 2].copy_from_slice(&w);
        }
        if self
            .model
            .cable_tensions_in(x, &self.input, &mut self.ws, &mut self.out)
            .is_err()
        {
            self.out.fill(Real::NAN);
        }
        &self.out
    }
}

/// The sensors of a team ([`Channel`]), generating readings of the true state sample by
/// sample; the readings arriving at each sample are in [`SensorSuite::arrived`].
///
/// Random streams (per channel named `<name>`: `altitude1`, `climb_rate2`, `cable_angle1`,
/// `tension2`, `ball_camera`): `sensor-noise-<name>` (one normal per reading taken, lost or
/// not) and `sensor-dropout-<name>` (one uniform per reading taken, only when the dropout
/// probability is above 0), at `(seed, sample)`. After construction, `measure` allocates
/// nothing.
#[derive(Debug, Clone)]
pub struct SensorSuite {
    channels: Vec<Channel>,
    names: Vec<String>,
    index: Vec<Option<usize>>,
    noise: Vec<Stream>,
    dropouts: Vec<Stream>,
    pending: Vec<std::collections::VecDeque<Reading>>,
    arrived: Vec<Option<Reading>>,
    tension: Option<TensionProbe>,
    seed: u64,
    sample: u64,
}

impl SensorSuite {
    /// The suite of `channels` on a team of `n_drones`, its streams at `(seed, sample)`;
    /// `tension` evaluates the load cells (required when there is one).
    pub fn new(
        channels: Vec<Channel>,
        n_drones: usize,
        tension: Option<TensionProbe>,
        seed: u64,
        sample: u64,
    ) -> Result<Self, SuiteError> {
        let layout = StateLayout::new(n_drones);
        let names: Vec<String> = channels.iter().map(|c| c.sensor.to_string()).collect();
        for (index, c) in channels.iter().enumerate() {
            let bad = |what: String| SuiteError::Channel {
                index,
                name: names[index].clone(),
                what,
            };
            if let Some(d) = c.sensor.drone().or(c.owner) {
                if d == 0 || d > n_drones {
                    return Err(bad(format!("drone {d}: must be 1 to {n_drones}")));
                }
            }
            if !(c.sigma.is_finite() && c.sigma > 0.0) {
                return Err(bad(format!("sigma = {}: must be finite and > 0", c.sigma)));
            }
            if c.every == 0 {
                return Err(bad("every = 0 samples: must be at least 1".into()));
            }
            if c.latency > MAX_LATENCY {
                return Err(bad(format!(
                    "latency = {} samples: must be 0 to {MAX_LATENCY}",
                    c.latency
                )));
            }
            if !(c.dropout.is_finite() && (0.0..1.0).contains(&c.dropout)) {
                return Err(bad(format!(
                    "dropout = {}: a probability, at least 0 and below 1",
                    c.dropout
                )));
            }
            if names[..index].contains(&names[index]) {
                return Err(bad("listed twice: each sensor once".into()));
            }
            if matches!(c.sensor, crate::estimate::Sensor::Tension { .. }) && tension.is_none() {
                return Err(SuiteError::NoTensionModel {
                    index,
                    name: names[index].clone(),
                });
            }
        }
        let stream = |prefix: &str| -> Vec<Stream> {
            names
                .iter()
                .map(|n| Stream::new(seed, sample, &format!("{prefix}-{n}")))
                .collect()
        };
        Ok(SensorSuite {
            index: channels.iter().map(|c| c.sensor.state(&layout)).collect(),
            noise: stream("sensor-noise"),
            dropouts: stream("sensor-dropout"),
            pending: channels
                .iter()
                .map(|c| std::collections::VecDeque::with_capacity(c.latency / c.every + 2))
                .collect(),
            arrived: vec![None; channels.len()],
            channels,
            names,
            tension,
            seed,
            sample,
        })
    }

    /// The channels, in order.
    pub fn channels(&self) -> &[Channel] {
        &self.channels
    }

    /// The channels' names (`altitude1`, `ball_camera`), in order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Back to the start of a run (streams rewound, nothing pending).
    pub fn reset(&mut self) {
        for (i, n) in self.names.iter().enumerate() {
            self.noise[i] = Stream::new(self.seed, self.sample, &format!("sensor-noise-{n}"));
            self.dropouts[i] = Stream::new(self.seed, self.sample, &format!("sensor-dropout-{n}"));
            self.pending[i].clear();
        }
        self.arrived.fill(None);
    }

    /// Takes the readings due at sample `k` (time `t`) of the true state `x` under the held
    /// lift deviations `u_held`, and sets [`SensorSuite::arrived`] to those arriving now.
    /// Samples must come in order from 0 (after [`SensorSuite::reset`]).
    pub fn measure(&mut self, k: usize, t: Real, x: &[Real], u_held: &[Real]) {
        let tensions = match &mut self.tension {
            Some(p)
                if self.channels.iter().any(|c| {
                    c.every > 0 && k.is_multiple_of(c.every) && c.sensor.kind() == "tension"
                }) =>
            {
                Some(p.tensions(t, x, u_held))
            }
            _ => None,
        };
        for (i, c) in self.channels.iter().enumerate() {
            if k.is_multiple_of(c.every) {
                let truth = match (self.index[i], c.sensor, tensions) {
                    (Some(j), _, _) => x[j],
                    (None, crate::estimate::Sensor::Tension { drone }, Some(tn)) => tn[drone - 1],
                    _ => Real::NAN,
                };
                let value = truth + c.sigma * self.noise[i].normal();
                let lost = c.dropout > 0.0 && self.dropouts[i].uniform() < c.dropout;
                let valid = !lost && value.is_finite();
                self.pending[i].push_back(Reading {
                    taken: k,
                    arrives: k + c.latency,
                    value: if valid { value } else { Real::NAN },
                    valid,
                });
            }
            self.arrived[i] = match self.pending[i].front() {
                Some(r) if r.arrives == k => self.pending[i].pop_front(),
                _ => None,
            };
        }
    }

    /// Per channel, the reading that arrived at the last [`SensorSuite::measure`] (`None`:
    /// nothing arrived).
    pub fn arrived(&self) -> &[Option<Reading>] {
        &self.arrived
    }

    /// The arrived readings as a measurement vector and its mask (`valid[i]` false where
    /// nothing valid arrived; `y[i]` is then NaN).
    pub fn fill(&self, y: &mut [Real], valid: &mut [bool]) {
        for (i, r) in self.arrived.iter().enumerate() {
            match r {
                Some(r) if r.valid => {
                    y[i] = r.value;
                    valid[i] = true;
                }
                _ => {
                    y[i] = Real::NAN;
                    valid[i] = false;
                }
            }
        }
    }
}

/// Header of the measurement CSV (DESIGN.md section 7, then the arrival time).
pub const MEASUREMENT_CSV_HEADER: &str = "sensor,drone,t,value,valid,t_arrived";

/// Writes a run's readings as CSV, one row per reading as it arrives (an observer):
/// `sensor` the kind (`altitude`, .., `ball_camera`), `drone` the drone that carries it
/// (empty for a camera fixed on the beam), `t` the time it was taken (the state it reads),
/// `value` (empty when lost), `valid` 1 or 0, `t_arrived` the time it arrived. Times are
/// the grid's ([`super::SampleClock`]). The first write error is kept and returned by
/// [`MeasurementLog::into_inner`].
pub struct MeasurementLog<W: std::io::Write> {
    suite: SensorSuite,
    out: W,
    clock: super::SampleClock,
    u_prev: Vec<Real>,
    error: Option<std::io::Error>,
}

impl<W: std::io::Write> MeasurementLog<W> {
    /// A log of `suite`'s readings (reset here) on a run of period `ts`, `n_inputs` lifts.
    pub fn new(
        mut suite: SensorSuite,
        mut out: W,
        ts: Real,
        n_inputs: usize,
    ) -> std::io::Result<Self> {
        writeln!(out, "{MEASUREMENT_CSV_HEADER}")?;
        suite.reset();
        Ok(MeasurementLog {
            suite,
            out,
            clock: super::SampleClock::new(ts),
            u_prev: vec![0.0; n_inputs],
            error: None,
        })
    }

    /// The writer, or the first write error.
    pub fn into_inner(mut self) -> std::io::Result<W> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        self.out.flush()?;
        Ok(self.out)
    }

    fn write(&mut self) -> std::io::Result<()> {
        for (i, r) in self.suite.arrived.iter().enumerate() {
            let Some(r) = r else { continue };
            let c = &self.suite.channels[i];
            let drone = c
                .sensor
                .drone()
                .or(c.owner)
                .map(|d| d.to_string())
                .unwrap_or_default();
            let value = if r.valid {
                r.value.to_string()
            } else {
                String::new()
            };
            writeln!(
                self.out,
                "{},{drone},{},{value},{},{}",
                c.sensor.kind(),
                self.clock.time(r.taken),
                u8::from(r.valid),
                self.clock.time(r.arrives)
            )?;
        }
        Ok(())
    }
}

impl<W: std::io::Write> super::Observer for MeasurementLog<W> {
    fn sample(&mut self, step: &super::Step<'_>) {
        self.suite.measure(step.k, step.t, step.x, &self.u_prev);
        let m = self.u_prev.len();
        self.u_prev.copy_from_slice(&step.u[..m]);
        if self.error.is_none() {
            self.error = self.write().err();
        }
    }
}

/// An estimator in the loop with the sensors that feed it ([`super::Simulator::with_estimator`]).
pub struct Estimation {
    suite: SensorSuite,
    estimator: Box<dyn crate::estimate::Estimator>,
    u_prev: Vec<Real>,
    x_hat: Vec<Real>,
    sd: Vec<Real>,
    update: crate::estimate::UpdateInfo,
}

impl Estimation {
    /// `estimator` fed by `suite`'s readings, for a plant of `n_inputs` inputs.
    pub fn new(
        suite: SensorSuite,
        estimator: Box<dyn crate::estimate::Estimator>,
        n_inputs: usize,
    ) -> Self {
        let n = estimator.n_states();
        Estimation {
            suite,
            estimator,
            u_prev: vec![0.0; n_inputs],
            x_hat: vec![0.0; n],
            sd: vec![0.0; n],
            update: crate::estimate::UpdateInfo {
                nis: 0.0,
                rows_used: 0,
                rows_rejected: 0,
            },
        }
    }

    /// Number of states of the estimator.
    pub fn n_states(&self) -> usize {
        self.x_hat.len()
    }

    /// Back to the start of a run.
    pub fn reset(&mut self) {
        self.suite.reset();
        self.estimator.reset();
        self.u_prev.fill(0.0);
    }

    /// Sample `k`: readings of the true `x`, the measurement update; returns what the
    /// controller reads: `x_hat_k|k`, or for an estimator of several nodes (a distributed
    /// filter, [`crate::estimate::Estimator::nodes`]) every node's estimate stacked node by
    /// node, for a controller that gives each drone its own
    /// ([`crate::estimate::DroneWise`]). Observers see node 1's ([`Estimation::step`]).
    pub fn observe(&mut self, k: usize, t: Real, x: &[Real]) -> &[Real] {
        self.suite.measure(k, t, x, &self.u_prev);
        self.update = self.estimator.update(k, self.suite.arrived());
        self.x_hat.copy_from_slice(self.estimator.state());
        self.estimator.sd(&mut self.sd);
        if self.estimator.nodes() > 1 {
            return self.estimator.node_states();
        }
        &self.x_hat
    }

    /// The estimator's disturbances after the last [`Estimation::observe`]
    /// ([`crate::estimate::Estimator::disturbance`]; empty for most filters).
    pub fn disturbance(&self) -> &[Real] {
        self.estimator.disturbance()
    }
    /// Number of nodes of the estimator (1: centralized).
    pub fn nodes(&self) -> usize {
        self.estimator.nodes()
    }

    /// The estimate of the last [`Estimation::observe`] as observers see it.
    pub fn step(&self, k: usize) -> super::observer::EstimateStep<'_> {
        super::observer::EstimateStep {
            k,
            x_hat: &self.x_hat,
            sd: &self.sd,
            update: self.update,
            covariance: self.estimator.covariance(),
            traffic: self.estimator.traffic(),
        }
    }

    /// After the controller: the time update with its command `u`.
    pub fn command(&mut self, u: &[Real]) {
        self.estimator.predict(u);
        let m = self.u_prev.len();
        self.u_prev.copy_from_slice(&u[..m]);
    }
}
