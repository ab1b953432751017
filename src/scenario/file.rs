//! Scenario files (TOML): what a user writes, its conversion to a [`Scenario`] and back, and
//! errors that name the file, the line and column, the key, the value and what is allowed.
//!
//! States are named as in the CSV header (`x`, `z1`, `phi2`, `x_dot`, ..); weights are a
//! number (times the identity) or a list (the diagonal). Everything but `name`, `duration`
//! and `runs` has a default: the study's parameters, `Ts = 0.2 s`, the study's force bounds,
//! a start at rest at the origin, the paper-linear plant and the study's design model.
//!
//! Rules a file is checked against (by `colift scenario check` exactly as by `simulate`,
//! [`Scenario::prepare`]):
//!
//! * `name`, every run `label` and each folder of `output` obey one path-name rule
//!   ([`path_name_rule`](super::path_name_rule)): 1 to
//!   [`PATH_NAME_MAX`](super::PATH_NAME_MAX) characters from `A-Z a-z 0-9 . _ -`, the first
//!   a letter or digit. `output` is relative (under the working directory); labels are
//!   unique ignoring case.
//! * An event is applied at a sample, before the controller reads the state: its `t` must
//!   be a sample time `k Ts` (within `1e-9 Ts`) that the run reaches, `0 <= t <= (K - 1) Ts`
//!   with `K = ceil(duration / Ts)` steps. An event between samples, or at the end of the
//!   run (`t = duration`, after the last sample), is rejected, not moved.
//! * The work is estimated first ([`Scenario::work_estimate`]) and refused above the
//!   [`WorkLimits`] ([`MAX_RECORDED_STEPS`](super::MAX_RECORDED_STEPS) CSV rows,
//!   [`MAX_CSV_BYTES`](super::MAX_CSV_BYTES) of CSV, [`MAX_INTEGRATION_STEPS`](super::MAX_INTEGRATION_STEPS)
//!   plant sub-steps over all runs) unless allowed
//!   ([`ALLOW_LARGE_OPTION`](super::ALLOW_LARGE_OPTION)).
//! * A controller table takes the keys of its `type` only (`lqr`: `q`, `r`, `saturate`;
//!   `mpc`: `horizon`, `q`, `r`, `terminal`, `state_bounds`, `qp`,
//!   `check_hard_feasibility`), with at most one state bound per state.
//! * The `discrete` and `paper-linear` plants have exactly two drones and the sliding ball.
//! * A key is given once (a duplicate names its first definition).

use super::actuator::{self as imperfect, ActuatorFile, MeasurementFile};
use super::{ControllerSpec, PlantKind, RunSpec, Scenario, ScenarioError, Uncertainty, WorkLimits};
use crate::control::{InputBounds, MpcSettings, Softness, StateBound, Terminal};
use crate::model::{Ball, Params, StateLayout, Variant};
use crate::qp::QpSettings;
use crate::sim::{Event, EventAction};
use crate::Real;
use indexmap::IndexMap;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A diagonal weight: one number for all (times the identity) or one per component.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Weights {
    /// `w I`.
    Scalar(Real),
    /// The diagonal.
    Diagonal(Vec<Real>),
}

impl<'de> Deserialize<'de> for Weights {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = Weights;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number (times the identity) or a list of numbers (the diagonal)")
            }
            fn visit_f64<E>(self, v: f64) -> Result<Weights, E> {
                Ok(Weights::Scalar(v))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Weights, E> {
                Ok(Weights::Scalar(v as Real))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Weights, E> {
                Ok(Weights::Scalar(v as Real))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Weights, A::Error> {
                let mut v = vec![];
                while let Some(x) = seq.next_element::<Real>()? {
                    v.push(x);
                }
                Ok(Weights::Diagonal(v))
            }
        }
        d.deserialize_any(Visitor)
    }
}

impl Weights {
    fn expand(&self, n: usize) -> Vec<Real> {
        match self {
            Weights::Scalar(w) => vec![*w; n],
            Weights::Diagonal(d) => d.clone(),
        }
    }

    fn compact(d: &[Real]) -> Self {
        match d.first() {
            Some(&w) if d.iter().all(|&v| v == w) => Weights::Scalar(w),
            _ => Weights::Diagonal(d.to_vec()),
        }
    }
}

/// A scenario as written in a file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Name (the output sub-folder).
    pub name: String,
    /// What the scenario is about.
    #[serde(default)]
    pub description: String,
    /// Duration, s.
    pub duration: Real,
    /// Sampling period, s.
    #[serde(default = "default_ts")]
    pub ts: Real,
    /// Plant: `discrete`, `paper-linear`, `paper-nonlinear` or `exact`.
    #[serde(default)]
    pub plant: PlantKind,
    /// Design model of the controllers: `paper` or `exact`.
    #[serde(default = "super::paper_design")]
    pub design: Variant,
    /// Ball of the nonlinear plants: `sliding` or `rolling`.
    #[serde(default)]
    pub ball: Ball,
    /// Folder the results go to (`out` by default; the command line's `--out` overrides it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output: Option<String>,
    /// Physical parameters.
    #[serde(default)]
    pub params: Params,
    /// Initial state by name (others 0).
    #[serde(default)]
    pub initial: IndexMap<String, Real>,
    /// Reference by name (others 0).
    #[serde(default)]
    pub reference: IndexMap<String, Real>,
    /// Force bounds, N (default: the study's `[-35, 30]` for every drone).
    #[serde(default)]
    pub input_bounds: Option<BoundsFile>,
    /// Events in time order.
    #[serde(default)]
    pub events: Vec<EventFile>,
    /// The runs to compare.
    pub runs: Vec<RunFile>,
    /// Wind, turbulence and gusts (`[air]`, see [`super::AirSpec`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub air: Option<super::AirSpec>,
    /// Drag per body (`[drag]`, see [`super::DragSpec`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drag: Option<super::DragSpec>,
    /// The run seed of every random stream (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Imperfect drones (`[actuator]`, see [`ActuatorFile`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actuator: Option<ActuatorFile>,
    /// Measurement noise (`[measurement]`, see [`MeasurementFile`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measurement: Option<MeasurementFile>,
    /// Sensors (`[[sensor]]`, see [`super::SensorFile`]).
    #[serde(default, rename = "sensor", skip_serializing_if = "Vec::is_empty")]
    pub sensors: Vec<super::SensorFile>,
    /// The estimator (`[estimator]`, see [`super::EstimatorFile`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimator: Option<super::EstimatorFile>,
    /// The drones' position loops (`[position_loop]`, see [`super::PositionLoopSpec`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_loop: Option<super::PositionLoopSpec>,
}

fn default_ts() -> Real {
    0.2
}

/// Force bounds: one number for every drone, or one per drone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundsFile {
    /// Lower bounds, N.
    pub lower: Weights,
    /// Upper bounds, N.
    pub upper: Weights,
}

/// An event: at `t`, set a state (`set = "z1"`) or a reference (`reference = "z1"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EventFile {
    /// Time, s.
    pub t: Real,
    /// State overwritten.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub set: Option<String>,
    /// Reference overwritten.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<String>,
    /// New value.
    pub value: Real,
}

/// One run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunFile {
    /// Label (the CSV file stem).
    pub label: String,
    /// The controller.
    pub controller: ControllerFile,
    /// What the controller reads: `none` (the true state), `kalman`, `kalman-tv`, `ekf` or
    /// `offset-free`, overriding `[estimator].kind` for this run (absent: the scenario's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimator: Option<String>,
}

/// Which controller a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// LQR, `U = -K (X - X_ref)`.
    #[default]
    Lqr,
    /// Constrained MPC.
    Mpc,
    /// The same MPC on its sparse form (Riccati interior point).
    SparseMpc,
    /// The distributed MPC, a controller on every drone ([`super::dmpc`]).
    Dmpc,
}

/// A controller as written in a file: `type` and the keys of that type (one flat table, so
/// that an error inside it points at its key). An omitted key takes the study's value.
///
/// * `lqr`: `q`, `r`, `saturate`.
/// * `mpc`: `horizon`, `q`, `r`, `terminal`, `state_bounds`, `qp`, `check_hard_feasibility`.
/// * `dmpc`: `horizon`, `q`, `r` and the keys of [`super::dmpc`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ControllerFile {
    /// `lqr` or `mpc`.
    #[serde(rename = "type")]
    pub kind: ControllerKind,
    /// Horizon (MPC).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon: Option<usize>,
    /// State weight (default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q: Option<Weights>,
    /// Input weight (default 0.004).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r: Option<Weights>,
    /// Clip to the force bounds (LQR; default false).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub saturate: Option<bool>,
    /// Terminal weight: `none` (default) or `riccati` (MPC).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub terminal: Option<Terminal>,
    /// State bounds (MPC; default: the ball on the beam, soft, L1 weight 100).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_bounds: Option<Vec<StateBoundFile>>,
    /// QP solver settings (MPC).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub qp: Option<QpSettings>,
    /// Also solve the hard problem on violating steps to report its feasibility (MPC).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub check_hard_feasibility: Option<bool>,
    /// DMPC scheme: `jacobi`, `admm` or `noncooperative`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scheme: Option<crate::control::distributed::Scheme>,
    /// DMPC iteration limit per sample.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iterations: Option<u32>,
    /// DMPC stopping tolerance, N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tolerance: Option<Real>,
    /// DMPC warm start from the previous sample.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_start: Option<bool>,
    /// DMPC ball bound's L1 weight.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ball_l1: Option<Real>,
    /// DMPC ball bound's quadratic weight.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ball_quadratic: Option<Real>,
    /// DMPC ADMM penalty.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rho: Option<Real>,
    /// DMPC ADMM over-relaxation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relaxation: Option<Real>,
    /// DMPC Jacobi step weight (absent: the exact line search).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jacobi_weight: Option<Real>,
    /// DMPC Jacobi acceleration (Nesterov extrapolation with restart).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jacobi_acceleration: Option<bool>,
    /// DMPC ADMM residual balancing factor (0: `rho` fixed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rho_balance: Option<Real>,
    /// DMPC ADMM penalty on the ball's rows, a factor of `rho`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rho_ball: Option<Real>,
    /// DMPC ADMM acceleration (fast ADMM with restart).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub admm_acceleration: Option<bool>,
    /// DMPC Jacobi conjugate directions.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jacobi_momentum: Option<bool>,
    /// DMPC prediction: `auto`, `dense` or `channel`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prediction: Option<crate::control::distributed::Prediction>,
    /// DMPC agents: `synchronous` or `threads`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mode: Option<crate::control::distributed::Mode>,
    /// DMPC network: `latency`, `drop`, `seed`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub network: Option<super::dmpc::NetworkFile>,
}

impl ControllerKind {
    /// The name in files (`type = "sparse_mpc"`).
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Lqr => "lqr",
            ControllerKind::Mpc => "mpc",
            ControllerKind::SparseMpc => "sparse_mpc",
            ControllerKind::Dmpc => "dmpc",
        }
    }
}

impl ControllerFile {
    /// The keys given that do not apply to the controller's type.
    fn inapplicable(&self) -> Vec<&'static str> {
        let c = self;
        let mut keys = match c.kind {
            ControllerKind::Lqr => vec![
                ("horizon", c.horizon.is_some()),
                ("terminal", c.terminal.is_some()),
                ("state_bounds", c.state_bounds.is_some()),
                ("qp", c.qp.is_some()),
                ("check_hard_feasibility", c.check_hard_feasibility.is_some()),
            ],
            ControllerKind::Mpc => vec![("saturate", c.saturate.is_some())],
            ControllerKind::SparseMpc => vec![
                ("saturate", c.saturate.is_some()),
                ("qp", c.qp.is_some()),
                ("check_hard_feasibility", c.check_hard_feasibility.is_some()),
            ],
            ControllerKind::Dmpc => vec![
                ("saturate", c.saturate.is_some()),
                ("terminal", c.terminal.is_some()),
                ("state_bounds", c.state_bounds.is_some()),
                ("qp", c.qp.is_some()),
                ("check_hard_feasibility", c.check_hard_feasibility.is_some()),
            ],
        };
        if c.kind != ControllerKind::Dmpc {
            keys.extend(super::dmpc::keys_given(c).into_iter().map(|k| (k, true)));
        }
        keys.into_iter().filter(|k| k.1).map(|k| k.0).collect()
    }
}

/// A bound on a named state, hard, or soft with an L1 and a quadratic weight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateBoundFile {
    /// The state (`x`, `z1`, ..).
    pub state: String,
    /// Lower bound.
    pub lower: Real,
    /// Upper bound.
    pub upper: Real,
    /// No slack: the QP may be infeasible.
    #[serde(default)]
    pub hard: bool,
    /// L1 slack weight (soft bounds).
    #[serde(default = "default_l1")]
    pub l1: Real,
    /// Quadratic slack weight (soft bounds).
    #[serde(default)]
    pub quadratic: Real,
}

/// The study's input weight, the default `r`.
const STUDY_R: Real = 0.004;

fn default_l1() -> Real {
    crate::control::DEFAULT_BALL_L1
}

/// Why a scenario file could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The file could not be read.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// Cause.
        source: std::io::Error,
    },
    /// The file is not a valid scenario.
    #[error("{file}:{line}:{column}: {}{message}", key_prefix(key.as_deref(), message))]
    Invalid {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// Dotted key path, where known.
        key: Option<String>,
        /// What is wrong and what is allowed.
        message: String,
    },
}

/// "`key`: " before a message that does not already name the key.
fn key_prefix(key: Option<&str>, message: &str) -> String {
    match key {
        Some(k) if !message.contains(&format!("`{k}`")) => format!("`{k}`: "),
        _ => String::new(),
    }
}

/// Index of every state name (`x`, `z1`, `x_dot`, ..) in state order.
fn state_index(layout: StateLayout, name: &str) -> Option<usize> {
    layout.state_names().iter().position(|n| n == name)
}

fn names(layout: StateLayout) -> String {
    layout.state_names().join(", ")
}

impl ScenarioFile {
    /// The scenario this file describes, checked as a run checks it ([`Scenario::prepare`])
    /// under the default [`WorkLimits`].
    pub fn to_scenario(&self) -> Result<Scenario, ScenarioError> {
        self.to_scenario_with(&WorkLimits::default())
    }

    /// The scenario this file describes, checked as a run checks it under `limits`.
    pub fn to_scenario_with(&self, limits: &WorkLimits) -> Result<Scenario, ScenarioError> {
        let scenario = self.convert()?;
        scenario.check(limits)?;
        Ok(scenario)
    }

    /// The scenario this file describes, unchecked but for what the conversion needs.
    fn convert(&self) -> Result<Scenario, ScenarioError> {
        self.params.validate()?;
        let layout = StateLayout::new(self.params.n_drones());
        let (n, m) = (layout.n_states(), layout.n_inputs());
        let invalid = |key: String, value: String, allowed: String| ScenarioError::Invalid {
            key,
            value,
            allowed,
        };
        let vector =
            |table: &IndexMap<String, Real>, key: &str| -> Result<Vec<Real>, ScenarioError> {
                let mut v = vec![0.0; n];
                for (name, &value) in table {
                    let i = state_index(layout, name).ok_or_else(|| {
                        invalid(
                            format!("{key}.{name}"),
                            value.to_string(),
                            format!("a state name: {}", names(layout)),
                        )
                    })?;
                    if !value.is_finite() {
                        return Err(invalid(
                            format!("{key}.{name}"),
                            value.to_string(),
                            "finite".into(),
                        ));
                    }
                    v[i] = value;
                }
                Ok(v)
            };
        let x0 = vector(&self.initial, "initial")?;
        let x_ref = vector(&self.reference, "reference")?;
        let input_bounds = match &self.input_bounds {
            None => InputBounds::study(m),
            Some(b) => InputBounds {
                lower: b.lower.expand(m),
                upper: b.upper.expand(m),
            },
        };
        let mut events = vec![];
        for (i, e) in self.events.iter().enumerate() {
            let (name, kind) = match (&e.set, &e.reference) {
                (Some(s), None) => (s, "set"),
                (None, Some(r)) => (r, "reference"),
                _ => {
                    return Err(invalid(
                        format!("events[{i}]"),
                        format!("set = {:?}, reference = {:?}", e.set, e.reference),
                        "exactly one of `set` (a state) or `reference`".into(),
                    ))
                }
            };
            let index = state_index(layout, name).ok_or_else(|| {
                invalid(
                    format!("events[{i}].{kind}"),
                    format!("{name:?}"),
                    format!("a state name: {}", names(layout)),
                )
            })?;
            let action = if kind == "set" {
                EventAction::SetState {
                    index,
                    value: e.value,
                }
            } else {
                EventAction::SetReference {
                    index,
                    value: e.value,
                }
            };
            events.push(Event { t: e.t, action });
        }
        let mut runs = vec![];
        for (i, r) in self.runs.iter().enumerate() {
            let c = &r.controller;
            if let Some(key) = c.inapplicable().first() {
                let (kind, other) = match c.kind {
                    _ if super::dmpc::keys_given(c).contains(key) => (c.kind.name(), "dmpc"),
                    ControllerKind::Lqr => ("lqr", "mpc"),
                    ControllerKind::Mpc => ("mpc", "lqr"),
                    ControllerKind::SparseMpc => ("sparse_mpc", "mpc"),
                    ControllerKind::Dmpc => ("dmpc", "mpc"),
                };
                return Err(invalid(
                    format!("runs[{i}].controller.{key}"),
                    format!("given for `type = \"{kind}\"`"),
                    format!(
                        "a key of `type = \"{other}\"` only; `{kind}` takes {}",
                        match c.kind {
                            ControllerKind::Lqr => "q, r, saturate",
                            ControllerKind::Mpc =>
                                "horizon, q, r, terminal, state_bounds, qp, check_hard_feasibility",
                            ControllerKind::SparseMpc => "horizon, q, r, terminal, state_bounds",
                            ControllerKind::Dmpc => super::dmpc::DMPC_KEYS,
                        }
                    ),
                ));
            }
            let q = c.q.as_ref().map_or_else(|| vec![1.0; n], |w| w.expand(n));
            let r_diag =
                c.r.as_ref()
                    .map_or_else(|| vec![STUDY_R; m], |w| w.expand(m));
            let controller = match c.kind {
                ControllerKind::Lqr => ControllerSpec::Lqr {
                    q,
                    r: r_diag,
                    saturate: c.saturate.unwrap_or(false),
                },
                ControllerKind::Dmpc => ControllerSpec::Dmpc(super::dmpc::settings_from_file(
                    c,
                    layout,
                    q,
                    r_diag,
                    self.seed.unwrap_or(0),
                )),
                ControllerKind::Mpc | ControllerKind::SparseMpc => {
                    let mut s = MpcSettings::study(layout, self.params.half_length);
                    s.horizon = c.horizon.unwrap_or(s.horizon);
                    (s.q, s.r) = (q, r_diag);
                    s.terminal = c.terminal.unwrap_or(s.terminal);
                    s.qp = c.qp.unwrap_or(s.qp);
                    s.check_hard_feasibility = c.check_hard_feasibility.unwrap_or(false);
                    if let Some(bounds) = &c.state_bounds {
                        s.state_bounds = vec![];
                        for (j, b) in bounds.iter().enumerate() {
                            let index = state_index(layout, &b.state).ok_or_else(|| {
                                invalid(
                                    format!("runs[{i}].controller.state_bounds[{j}].state"),
                                    format!("{:?}", b.state),
                                    format!("a state name: {}", names(layout)),
                                )
                            })?;
                            s.state_bounds.push(StateBound {
                                index,
                                lower: b.lower,
                                upper: b.upper,
                                softness: if b.hard {
                                    Softness::Hard
                                } else {
                                    Softness::Soft {
                                        l1: b.l1,
                                        quadratic: b.quadratic,
                                    }
                                },
                            });
                        }
                    }
                    if c.kind == ControllerKind::SparseMpc {
                        ControllerSpec::SparseMpc(s)
                    } else {
                        ControllerSpec::Mpc(s)
                    }
                }
            };
            runs.push(RunSpec {
                label: r.label.clone(),
                controller,
            });
        }
        Ok(Scenario {
            name: self.name.clone(),
            description: self.description.clone(),
            params: self.params.clone(),
            ts: self.ts,
            duration: self.duration,
            x0,
            x_ref,
            input_bounds,
            events,
            plant: self.plant,
            design: self.design,
            ball: self.ball,
            output: self.output.clone(),
            runs,
            air: self.air.clone(),
            drag: self.drag,
            seed: self.seed.unwrap_or(0),
            actuator: imperfect::actuator_from_file(self.actuator.as_ref(), layout.n_drones)?,
            measurement: imperfect::measurement_from_file(self.measurement.as_ref(), layout)?,
            sensors: self.sensors.clone(),
            estimator: super::sensors::estimator_with_runs(
                self.estimator.as_ref(),
                self.runs
                    .iter()
                    .filter_map(|r| Some((r.label.clone(), r.estimator.clone()?)))
                    .collect(),
            ),
            position_loop: self.position_loop.clone(),
        })
    }

    /// The file that describes `scenario` (its inverse: the two run identically).
    pub fn from_scenario(sc: &Scenario) -> Self {
        let layout = sc.layout();
        let state_names = layout.state_names();
        let named = |v: &[Real]| -> IndexMap<String, Real> {
            // Reading order (positions, then rates), non-zero entries only.
            layout
                .reading_order()
                .into_iter()
                .filter(|&(_, i)| v[i] != 0.0)
                .map(|(name, i)| (name, v[i]))
                .collect()
        };
        let events = sc
            .events
            .iter()
            .map(|e| match e.action {
                EventAction::SetState { index, value } => EventFile {
                    t: e.t,
                    set: Some(state_names[index].clone()),
                    reference: None,
                    value,
                },
                EventAction::SetReference { index, value } => EventFile {
                    t: e.t,
                    set: None,
                    reference: Some(state_names[index].clone()),
                    value,
                },
            })
            .collect();
        let runs = sc
            .runs
            .iter()
            .map(|r| RunFile {
                estimator: sc.estimator.as_ref().and_then(|e| {
                    e.per_run
                        .iter()
                        .find(|(l, _)| *l == r.label)
                        .map(|(_, k)| k.clone())
                }),
                label: r.label.clone(),
                controller: match &r.controller {
                    ControllerSpec::Lqr { q, r, saturate } => ControllerFile {
                        kind: ControllerKind::Lqr,
                        horizon: None,
                        q: Some(Weights::compact(q)),
                        r: Some(Weights::compact(r)),
                        saturate: Some(*saturate),
                        terminal: None,
                        state_bounds: None,
                        qp: None,
                        check_hard_feasibility: None,
                        ..Default::default()
                    },
                    ControllerSpec::Dmpc(s) => {
                        let mut c = ControllerFile {
                            kind: ControllerKind::Dmpc,
                            q: Some(Weights::compact(&s.q)),
                            r: Some(Weights::compact(&s.r)),
                            ..Default::default()
                        };
                        super::dmpc::to_file(&mut c, s, sc.seed);
                        c
                    }
                    ControllerSpec::SparseMpc(s) => ControllerFile {
                        qp: None,
                        check_hard_feasibility: None,
                        kind: ControllerKind::SparseMpc,
                        ..mpc_file(s, &state_names)
                    },
                    ControllerSpec::Mpc(s) => mpc_file(s, &state_names),
                },
            })
            .collect();
        ScenarioFile {
            name: sc.name.clone(),
            description: sc.description.clone(),
            duration: sc.duration,
            ts: sc.ts,
            plant: sc.plant,
            design: sc.design,
            ball: sc.ball,
            output: sc.output.clone(),
            params: sc.params.clone(),
            initial: named(&sc.x0),
            reference: named(&sc.x_ref),
            input_bounds: Some(BoundsFile {
                lower: Weights::compact(&sc.input_bounds.lower),
                upper: Weights::compact(&sc.input_bounds.upper),
            }),
            events,
            runs,
            air: sc.air.clone(),
            drag: sc.drag,
            seed: (sc.seed != 0).then_some(sc.seed),
            actuator: imperfect::actuator_to_file(&sc.actuator),
            measurement: imperfect::measurement_to_file(&sc.measurement, layout),
            sensors: sc.sensors.clone(),
            estimator: super::sensors::estimator_without_runs(sc.estimator.as_ref()),
            position_loop: sc.position_loop.clone(),
        }
    }

    /// The file as TOML text, with a comment on how to run it.
    pub fn to_toml(&self) -> String {
        let body = toml::to_string_pretty(self).expect("a scenario serializes to TOML");
        format!(
            "# colift scenario `{}`: run it with `colift simulate <this file>`.\n# States by name: {}.\n\n{body}",
            self.name,
            names(StateLayout::new(self.params.n_drones()))
        )
    }
}

impl ScenarioFile {
    /// [`ScenarioFile::to_toml`] as a person writes it (`colift scenario show`): numbers in
    /// their shortest usual form and units as comments ([`super::pretty`]); it parses back
    /// to the same scenario.
    pub fn to_toml_for_people(&self) -> String {
        super::pretty::humanize(&self.to_toml())
    }
}

/// `line:column` (1-based) of a byte offset.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before
        .rfind('\n')
        .map_or(before.len(), |p| before.len() - p - 1)
        + 1;
    (line, column)
}

/// A dotted key path split into keys and indices: `runs[1].controller.r`.
fn segments(path: &str) -> Vec<Result<&str, usize>> {
    let mut out = vec![];
    for part in path.split('.') {
        let mut rest = part;
        if let Some(b) = rest.find('[') {
            out.push(Ok(&rest[..b]));
            rest = &rest[b..];
            while let Some(end) = rest.find(']') {
                if let Ok(i) = rest[1..end].parse() {
                    out.push(Err(i));
                }
                rest = &rest[end + 1..];
            }
        } else {
            out.push(Ok(rest));
        }
    }
    out
}

/// Byte offset of the deepest item of `path` present in the document.
fn locate(doc: &toml_edit::Document<String>, path: &str) -> Option<usize> {
    let mut item: Option<&toml_edit::Item> = None;
    let mut best = None;
    for seg in segments(path) {
        let next = match (item, seg) {
            (None, Ok(k)) => doc.get(k),
            (Some(it), Ok(k)) => it.get(k),
            (Some(it), Err(i)) => it.get(i),
            (None, Err(_)) => None,
        };
        let Some(next) = next else { break };
        if let Some(span) = next.span() {
            best = Some(span.start);
        }
        item = Some(next);
    }
    best
}

/// Dotted path of the innermost item whose span holds `offset`.
fn path_at(doc: &toml_edit::Document<String>, offset: usize) -> Option<String> {
    fn walk(item: &toml_edit::Item, offset: usize, path: String, best: &mut Option<String>) {
        if item.span().is_some_and(|s| s.contains(&offset)) {
            *best = Some(path.clone());
        }
        if let Some(t) = item.as_table_like() {
            for (k, v) in t.iter() {
                let p = if path.is_empty() {
                    k.to_string()
                } else {
                    format!("{path}.{k}")
                };
                walk(v, offset, p, best);
            }
        } else if let Some(a) = item.as_array_of_tables() {
            for (i, t) in a.iter().enumerate() {
                walk(
                    &toml_edit::Item::Table(t.clone()),
                    offset,
                    format!("{path}[{i}]"),
                    best,
                );
            }
        } else if let Some(a) = item.as_array() {
            for (i, v) in a.iter().enumerate() {
                walk(
                    &toml_edit::Item::Value(v.clone()),
                    offset,
                    format!("{path}[{i}]"),
                    best,
                );
            }
        }
    }
    let mut best = None;
    for (k, v) in doc.iter() {
        walk(v, offset, k.to_string(), &mut best);
    }
    best
}

/// Parses scenario text (`file` names it in errors) and checks it as a run does under the
/// default [`WorkLimits`].
///
/// ```
/// use colift::scenario::{parse, LoadError};
///
/// let text = r#"
/// name = "settle"
/// duration = 4.0
/// plant = "discrete"
/// initial = { z1 = 2.5, z2 = 2.5 }
/// reference = { z1 = 2.0, z2 = 2.0 }
/// [[runs]]
/// label = "lqr"
/// controller = { type = "lqr" }
/// "#;
/// let scenario = parse("settle.toml", text).unwrap();
/// let runs = scenario.execute().unwrap();
/// let (label, run) = &runs[0];
/// assert_eq!((label.as_str(), run.samples.len(), run.stopped.is_none()), ("lqr", 20, true));
///
/// // Errors are located: file, line and column of the key at fault.
/// let err = parse("bad.toml", &text.replace("4.0", "-4.0")).unwrap_err();
/// assert!(matches!(err, LoadError::Invalid { line: 3, .. }), "{err}");
/// ```
pub fn parse(file: &str, text: &str) -> Result<Scenario, LoadError> {
    parse_with(file, text, &WorkLimits::default())
}

/// Parses scenario text and checks it as a run does ([`Scenario::prepare`]) under `limits`;
/// every error is located: `file:line:column` of the first key at fault that the file holds
/// ([`ScenarioError::key_paths`]), else of the nearest table around it.
pub fn parse_with(file: &str, text: &str, limits: &WorkLimits) -> Result<Scenario, LoadError> {
    parse_uncertain(file, text, limits).map(|(scenario, _)| scenario)
}

/// [`parse_with`] that also returns the uncertain parameters: every distribution
/// ([`super::distribution`]) is checked, located on error, and replaced by its nominal
/// value in the returned scenario.
pub fn parse_uncertain(
    file: &str,
    text: &str,
    limits: &WorkLimits,
) -> Result<(Scenario, Uncertainty), LoadError> {
    let original = text;
    let at = |offset: usize, key: Option<String>, message: String| {
        let text = original;
        let (line, column) = line_column(text, offset);
        LoadError::Invalid {
            file: file.to_string(),
            line,
            column,
            key,
            message,
        }
    };
    let (nominal, uncertainty) = super::distribution::nominal_text(text)
        .map_err(|e| at(e.offset, Some(e.key), e.message))?;
    let text = nominal.as_str();
    let doc = toml_edit::Document::parse(text.to_string()).map_err(|e| {
        let offset = e.span().map_or(0, |s| s.start);
        let message = if e.message() == "duplicate key" {
            duplicate_key(file, text, offset)
        } else {
            e.message().to_string()
        };
        at(offset, None, message)
    })?;
    let parsed: ScenarioFile = toml::from_str(text).map_err(|e| {
        let offset = e.span().map_or(0, |s| s.start);
        at(offset, path_at(&doc, offset), e.message().to_string())
    })?;
    let locate_error = |e: ScenarioError| {
        let keys = e.key_paths();
        let offset = keys
            .iter()
            .find_map(|k| exact(&doc, k))
            .or_else(|| keys.iter().find_map(|k| locate(&doc, k)))
            .unwrap_or(0);
        at(offset, keys.into_iter().next(), e.to_string())
    };
    let scenario = parsed.convert().map_err(locate_error)?;
    scenario.check(limits).map_err(locate_error)?;
    let mut probe = scenario.clone();
    uncertainty
        .apply(&mut probe, &uncertainty.nominal())
        .map_err(|message| {
            let key = message.split('`').nth(1).unwrap_or("").to_string();
            at(exact(&doc, &key).unwrap_or(0), Some(key), message)
        })?;
    Ok((scenario, uncertainty))
}

/// Byte offset of the item at exactly `path`, if the document holds it.
fn exact(doc: &toml_edit::Document<String>, path: &str) -> Option<usize> {
    let mut item: Option<&toml_edit::Item> = None;
    for seg in segments(path) {
        item = Some(match (item, seg) {
            (None, Ok(k)) => doc.get(k)?,
            (Some(it), Ok(k)) => it.get(k)?,
            (Some(it), Err(i)) => it.get(i)?,
            (None, Err(_)) => return None,
        });
    }
    item?.span().map(|s| s.start)
}

/// The message of a duplicate key at `offset`: the key and where it was first defined.
fn duplicate_key(file: &str, text: &str, offset: usize) -> String {
    let line_start = text[..offset.min(text.len())]
        .rfind('\n')
        .map_or(0, |p| p + 1);
    let line = &text[line_start..];
    let line = &line[..line.find('\n').unwrap_or(line.len())];
    let trimmed = line.trim_start();
    // The duplicate: a table header, a `key = value` line, or a key inside an inline table.
    let (key, first) = if trimmed.starts_with('[') {
        let header = &trimmed[..trimmed.find(']').map_or(trimmed.len(), |p| p + 1)];
        // The latest earlier definition (`[runs.controller]` recurs once per run).
        let first = text[..line_start]
            .match_indices(header)
            .filter(|&(p, _)| p == 0 || text.as_bytes()[p - 1] == b'\n')
            .last()
            .map(|(p, _)| p);
        (header.trim_matches(['[', ']']).trim().to_string(), first)
    } else {
        let from = offset - line_start;
        let rest = &line[from.min(line.len())..];
        let end = rest
            .find(|c: char| c == '=' || c == ',')
            .unwrap_or(rest.len());
        let key = rest[..end].trim().to_string();
        let prefix = line[..line.find('=').unwrap_or(line.len())]
            .trim()
            .to_string();
        // Earlier in the same inline table, else on an earlier line of the same table.
        let inline = line[..from.min(line.len())]
            .rfind(&format!("{key} ="))
            .or_else(|| line[..from.min(line.len())].rfind(&format!("{key}=")))
            .filter(|&p| p > 0 && line[..p].contains('{'))
            .map(|p| line_start + p);
        let section = text[..line_start]
            .match_indices("\n[")
            .last()
            .map_or(0, |(p, _)| p + 1);
        let earlier = inline.or_else(|| {
            let mut at = section;
            text[section..line_start]
                .split_inclusive('\n')
                .find_map(|l| {
                    let here = at;
                    at += l.len();
                    let k = l[..l.find('=').unwrap_or(0)].trim();
                    (!k.is_empty() && (k == prefix || k == key))
                        .then(|| here + (l.len() - l.trim_start().len()))
                })
        });
        (key, earlier)
    };
    match first {
        Some(p) => {
            let (l, c) = line_column(text, p);
            format!("duplicate key `{key}`: first defined at {file}:{l}:{c}; a key is given once")
        }
        None => format!("duplicate key `{key}`: it is defined earlier; a key is given once"),
    }
}

/// Reads a scenario file and checks it as a run does under the default [`WorkLimits`].
pub fn load(path: &Path) -> Result<Scenario, LoadError> {
    load_with(path, &WorkLimits::default())
}

/// Reads a scenario file and checks it as a run does under `limits` ([`parse_with`]).
pub fn load_with(path: &Path, limits: &WorkLimits) -> Result<Scenario, LoadError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| LoadError::Io {
        file: file.clone(),
        source,
    })?;
    parse_with(&file, &text, limits)
}

/// Reads a scenario file with its uncertain parameters ([`parse_uncertain`]).
pub fn load_uncertain(
    path: &Path,
    limits: &WorkLimits,
) -> Result<(Scenario, Uncertainty), LoadError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| LoadError::Io {
        file: file.clone(),
        source,
    })?;
    parse_uncertain(&file, &text, limits)
}

/// The file form of an MPC's settings (`type = "mpc"`).
fn mpc_file(s: &MpcSettings, state_names: &[String]) -> ControllerFile {
    ControllerFile {
        kind: ControllerKind::Mpc,
        horizon: Some(s.horizon),
        q: Some(Weights::compact(&s.q)),
        r: Some(Weights::compact(&s.r)),
        saturate: None,
        terminal: Some(s.terminal),
        state_bounds: Some(
            s.state_bounds
                .iter()
                .map(|b| {
                    let (hard, l1, quadratic) = match b.softness {
                        Softness::Hard => (true, default_l1(), 0.0),
                        Softness::Soft { l1, quadratic } => (false, l1, quadratic),
                    };
                    StateBoundFile {
                        state: state_names[b.index].clone(),
                        lower: b.lower,
                        upper: b.upper,
                        hard,
                        l1,
                        quadratic,
                    }
                })
                .collect(),
        ),
        qp: Some(s.qp),
        check_hard_feasibility: Some(s.check_hard_feasibility),
        ..Default::default()
    }
}
