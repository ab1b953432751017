//! The scenario sections of imperfect drones and noisy measurements, and the run seed:
//!
//! ```toml
//! seed = 7                 # the run seed: every random stream is (seed, sample, name)
//!
//! [actuator]               # each key one number for every drone, or a list, one per drone
//! tau = 0.05               # lift time constant, s (0: no lag)
//! rate_limit = 400.0       # lift rate limit, N/s (inf: none)
//! bias = [0.5, -0.5]       # additive lift bias, N (> 0: more lift than commanded)
//! noise_sd = 0.2           # white lift noise per sample, N
//! delay = 1                # computation delay, samples
//!
//! [measurement]
//! sigma = { x = 0.01, z1 = 0.02, z2 = 0.02 }   # noise on the state the controller reads
//! ```
//!
//! Everything is off when absent; a scenario without these sections runs exactly as
//! before. The physics is in [`crate::sim::actuator`] and [`crate::sim::sensing`]. The
//! numeric keys are plain numbers so a distribution may replace them: [`ACTUATOR_KEYS`]
//! (each also per drone, `actuator.tau[1]`) and `measurement.sigma.<state>`
//! ([`MEASUREMENT_KEY_PREFIX`]). Sample `i` of a campaign runs [`Scenario::run_sample`]
//! with `sample = i`; a plain run is sample 0.

use super::{Scenario, ScenarioError};
use crate::control::Controller;
use crate::model::StateLayout;
use crate::sim::{Actuator, DroneActuator, Observer, Run, Sensing, Simulator};
use crate::Real;
use indexmap::IndexMap;
use serde::{Deserialize, Serialize};

/// Key paths of the numeric actuator keys (each a number for all drones or a list, so
/// `actuator.tau[1]` addresses drone 2's).
pub const ACTUATOR_KEYS: &[&str] = &[
    "actuator.tau",
    "actuator.rate_limit",
    "actuator.bias",
    "actuator.noise_sd",
];

/// Key path prefix of the measurement noise: `measurement.sigma.<state>` for every state
/// name of the layout.
pub const MEASUREMENT_KEY_PREFIX: &str = "measurement.sigma";

/// One number for every drone, or one per drone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(
    untagged,
    expecting = "a number (every drone) or a list of numbers (one per drone)"
)]
pub enum PerDrone {
    /// The same for every drone.
    All(Real),
    /// One per drone.
    Each(Vec<Real>),
}

/// One whole number for every drone, or one per drone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(
    untagged,
    expecting = "a whole number of samples >= 0 (every drone) or a list of them (one per drone)"
)]
pub enum PerDroneCount {
    /// The same for every drone.
    All(u64),
    /// One per drone.
    Each(Vec<u64>),
}

/// The `[actuator]` section.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorFile {
    /// Lift time constant, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tau: Option<PerDrone>,
    /// Lift rate limit, N/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_limit: Option<PerDrone>,
    /// Additive lift bias, N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bias: Option<PerDrone>,
    /// Lift noise standard deviation, N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_sd: Option<PerDrone>,
    /// Computation delay, samples.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay: Option<PerDroneCount>,
}

/// The `[measurement]` section.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasurementFile {
    /// Noise standard deviation by state name (others 0), in the state's unit.
    #[serde(default)]
    pub sigma: IndexMap<String, Real>,
}

fn invalid(key: String, value: String, allowed: String) -> ScenarioError {
    ScenarioError::Invalid {
        key,
        value,
        allowed,
    }
}

fn expand(v: &Option<PerDrone>, key: &str, n: usize) -> Result<Option<Vec<Real>>, ScenarioError> {
    match v {
        None => Ok(None),
        Some(PerDrone::All(x)) => Ok(Some(vec![*x; n])),
        Some(PerDrone::Each(list)) if list.len() == n => Ok(Some(list.clone())),
        Some(PerDrone::Each(list)) => Err(invalid(
            format!("actuator.{key}"),
            format!("{} numbers", list.len()),
            format!("one number for every drone, or a list of {n}, one per drone"),
        )),
    }
}

/// The drones' actuators of an `[actuator]` section (empty when there is none or when every
/// drone is perfect).
pub(super) fn actuator_from_file(
    file: Option<&ActuatorFile>,
    n: usize,
) -> Result<Vec<DroneActuator>, ScenarioError> {
    let Some(f) = file else { return Ok(vec![]) };
    let mut drones = vec![DroneActuator::default(); n];
    let fields: [(&str, &Option<PerDrone>, fn(&mut DroneActuator, Real)); 4] = [
        ("tau", &f.tau, |d, v| d.tau = v),
        ("rate_limit", &f.rate_limit, |d, v| d.rate_limit = v),
        ("bias", &f.bias, |d, v| d.bias = v),
        ("noise_sd", &f.noise_sd, |d, v| d.noise_sd = v),
    ];
    for (key, value, set) in fields {
        if let Some(v) = expand(value, key, n)? {
            for (d, x) in drones.iter_mut().zip(v) {
                set(d, x);
            }
        }
    }
    let delays = match &f.delay {
        None => None,
        Some(PerDroneCount::All(d)) => Some(vec![*d; n]),
        Some(PerDroneCount::Each(l)) if l.len() == n => Some(l.clone()),
        Some(PerDroneCount::Each(l)) => {
            return Err(invalid(
                "actuator.delay".into(),
                format!("{} numbers", l.len()),
                format!("one number for every drone, or a list of {n}, one per drone"),
            ))
        }
    };
    if let Some(v) = delays {
        for (j, (d, x)) in drones.iter_mut().zip(v).enumerate() {
            d.delay = usize::try_from(x).unwrap_or(usize::MAX);
            if d.delay > crate::sim::actuator::MAX_DELAY {
                return Err(invalid(
                    format!("actuator.delay[{j}]"),
                    x.to_string(),
                    format!(
                        "a whole number of samples, 0 to {}",
                        crate::sim::actuator::MAX_DELAY
                    ),
                ));
            }
        }
    }
    if drones.iter().all(DroneActuator::is_ideal) {
        drones.clear();
    }
    Ok(drones)
}

/// The `[actuator]` section of the drones' actuators (`None` for perfect drones), each key
/// written once when every drone shares it.
pub(super) fn actuator_to_file(drones: &[DroneActuator]) -> Option<ActuatorFile> {
    if drones.iter().all(DroneActuator::is_ideal) {
        return None;
    }
    let default = DroneActuator::default();
    let per = |get: fn(&DroneActuator) -> Real| -> Option<PerDrone> {
        let v: Vec<Real> = drones.iter().map(get).collect();
        if v.iter().all(|&x| x == get(&default)) {
            None
        } else if v.iter().all(|&x| x == v[0]) {
            Some(PerDrone::All(v[0]))
        } else {
            Some(PerDrone::Each(v))
        }
    };
    let delays: Vec<u64> = drones.iter().map(|d| d.delay as u64).collect();
    Some(ActuatorFile {
        tau: per(|d| d.tau),
        rate_limit: per(|d| d.rate_limit),
        bias: per(|d| d.bias),
        noise_sd: per(|d| d.noise_sd),
        delay: if delays.iter().all(|&d| d == 0) {
            None
        } else if delays.iter().all(|&d| d == delays[0]) {
            Some(PerDroneCount::All(delays[0]))
        } else {
            Some(PerDroneCount::Each(delays))
        },
    })
}

/// The measurement noise of a `[measurement]` section, state order (empty when none).
pub(super) fn measurement_from_file(
    file: Option<&MeasurementFile>,
    layout: StateLayout,
) -> Result<Vec<Real>, ScenarioError> {
    let Some(f) = file else { return Ok(vec![]) };
    let names = layout.state_names();
    let mut sigma = vec![0.0; layout.n_states()];
    for (name, &value) in &f.sigma {
        let i = names.iter().position(|n| n == name).ok_or_else(|| {
            invalid(
                format!("{MEASUREMENT_KEY_PREFIX}.{name}"),
                value.to_string(),
                format!("a state name: {}", names.join(", ")),
            )
        })?;
        sigma[i] = value;
    }
    if sigma.iter().all(|&s| s == 0.0) {
        sigma.clear();
    }
    Ok(sigma)
}

/// The `[measurement]` section of a noise vector (`None` when there is no noise).
pub(super) fn measurement_to_file(sigma: &[Real], layout: StateLayout) -> Option<MeasurementFile> {
    if sigma.iter().all(|&s| s == 0.0) {
        return None;
    }
    Some(MeasurementFile {
        sigma: layout
            .reading_order()
            .into_iter()
            .filter(|&(_, i)| sigma[i] != 0.0)
            .map(|(name, i)| (name, sigma[i]))
            .collect(),
    })
}

/// Checks the actuators and the measurement noise of a scenario: one actuator per drone
/// (or none), each in range ([`DroneActuator::validate`]); one sigma per state (or none),
/// finite and `>= 0`. Keys: `actuator.<field>[j]`, `measurement.sigma.<state>`.
pub(super) fn validate(sc: &Scenario) -> Result<(), ScenarioError> {
    let layout = sc.layout();
    let n = layout.n_drones;
    if !sc.actuator.is_empty() && sc.actuator.len() != n {
        return Err(invalid(
            "actuator".into(),
            format!("{} drones", sc.actuator.len()),
            format!("none, or one per drone ({n})"),
        ));
    }
    for (j, d) in sc.actuator.iter().enumerate() {
        if let Err(e) = d.validate() {
            return Err(invalid(
                format!("actuator.{}[{j}]", e.field),
                e.value,
                format!("drone {}: {}", j + 1, e.allowed),
            ));
        }
    }
    let names = layout.state_names();
    if !sc.measurement.is_empty() && sc.measurement.len() != names.len() {
        return Err(invalid(
            "measurement".into(),
            format!("{} sigmas", sc.measurement.len()),
            format!("none, or one per state ({})", names.len()),
        ));
    }
    for (i, &s) in sc.measurement.iter().enumerate() {
        if !(s.is_finite() && s >= 0.0) {
            return Err(invalid(
                format!("{MEASUREMENT_KEY_PREFIX}.{}", names[i]),
                s.to_string(),
                "a standard deviation in the state's unit, finite and >= 0".into(),
            ));
        }
    }
    Ok(())
}

/// Serde helper of [`Scenario::seed`]: skipped when 0.
pub(super) fn skip_seed(seed: &u64) -> bool {
    *seed == 0
}

impl Scenario {
    /// Runs `controller` (reset first) on the scenario's plant with `observers` as sample
    /// `sample` of a campaign: the actuator noise and the measurement noise come from the
    /// streams `(self.seed, sample, name)` ([`crate::sim::actuator`], [`crate::sim::sensing`]).
    /// [`Scenario::run_observed`] is sample 0.
    pub fn run_sample(
        &self,
        controller: &mut dyn Controller,
        observers: &mut [&mut dyn Observer],
        sample: u64,
    ) -> Result<Run, ScenarioError> {
        validate(self)?;
        // The run is the one whose label the controller carries (the scenario's estimator
        // for a controller of no run).
        let estimation = match self.run_index(controller.label()) {
            Some(run) => self.run_estimation(run, sample)?,
            None => self.estimation(sample)?,
        };
        let mut plant = self.build_plant(self.ts)?;
        // A plant with extra states (the drones' offsets on a position loop) starts them at 0.
        let extra = plant.n_extra_states();
        let extend = |v: &[Real]| [v, &vec![0.0; extra][..]].concat();
        let (x0, x_ref) = (extend(&self.x0), extend(&self.x_ref));
        let setup = crate::sim::Setup {
            x0: &x0,
            x_ref: &x_ref,
            ..self.sim_setup()
        };
        let mut sim = Simulator::new(plant.as_mut(), controller, setup)?;
        if !self.actuator.is_empty() && !self.actuator.iter().all(DroneActuator::is_ideal) {
            let actuator =
                Actuator::new(&self.actuator, self.ts, self.seed, sample).map_err(|(j, e)| {
                    invalid(
                        format!("actuator.{}[{j}]", e.field),
                        e.value,
                        e.allowed.into(),
                    )
                })?;
            sim = sim.with_actuator(actuator)?;
        }
        if self.measurement.iter().any(|&s| s != 0.0) {
            let sensing = Sensing::new(&self.measurement, self.seed, sample).map_err(|e| {
                invalid(
                    format!("{MEASUREMENT_KEY_PREFIX}.{}", e.name),
                    e.value.to_string(),
                    "finite and >= 0".into(),
                )
            })?;
            sim = sim.with_sensing(sensing)?;
        }
        if let Some(estimation) = estimation {
            sim = sim.with_estimator(estimation)?;
        }
        Ok(sim.run_with(observers))
    }
}
