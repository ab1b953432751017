//! Scenarios: experiments as data (the study's three built in, others from TOML files), and
//! how to run them on a chosen plant with controllers designed on a chosen model.
//!
//! The built-ins start from `z1 = 4.5 m, z2 = 3.5 m`, everything else zero, with references
//! `z1 = z2 = 2 m`, on the study's model sampled at `Ts = 0.2 s` (DESIGN.md section 4).

mod actuator;
mod air;
pub mod distribution;
pub mod dmpc;
mod file;
mod names;
mod position_loop;
pub mod pretty;
mod sensors;
pub mod team;
mod work;

pub use actuator::{
    ActuatorFile, MeasurementFile, PerDrone, PerDroneCount, ACTUATOR_KEYS, MEASUREMENT_KEY_PREFIX,
};
pub use air::{AirSpec, DragSpec, TurbulenceSpec, AIR_KEYS, DRAG_KEYS, TURBULENCE_DT};
pub use distribution::{Distribution, Uncertainty};
pub use file::{
    load, load_uncertain, load_with, parse, parse_uncertain, parse_with, ControllerFile,
    ControllerKind, LoadError, ScenarioFile,
};
pub use names::{
    is_output_folder, is_path_name, output_rule, path_name_rule, OUTPUT_MAX, PATH_NAME_MAX,
};
pub use position_loop::{OffsetColumns, PositionLoopSpec, POSITION_LOOP_KEYS};
pub use sensors::{
    offset_free_outputs, EstimatorFile, EstimatorKind, SensorFile, DEFAULT_DISTURBANCE_INITIAL_SD,
    DEFAULT_DISTURBANCE_SD, ESTIMATOR_KINDS, SENSOR_KINDS,
};
pub use work::{
    WorkEstimate, WorkLimits, ALLOW_LARGE_OPTION, CSV_BYTES_PER_FIELD, MAX_CSV_BYTES,
    MAX_INTEGRATION_STEPS, MAX_RECORDED_STEPS, MAX_SAMPLES_PER_RUN,
};

use crate::control::{
    dlqr, Controller, InputBounds, LqrController, LqrError, Mpc, MpcError, MpcSettings,
};
use crate::lti::{c2d, ContinuousSs, DiscreteSs, LtiError};
use crate::model::{
    paper_linear, Ball, Multibody, MultibodyError, ParamError, Params, Quantity, StateLayout,
    Variant,
};
use crate::sim::{
    BallBound, Event, EventAction, LinearPlant, Observer, OnSample, Plant, Run, Setup, SimError,
    Step, MULTIBODY_TOLERANCES,
};
use crate::Real;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// Why a scenario could not be run. Every variant maps to the scenario keys at fault
/// ([`ScenarioError::key_paths`]), which a file loader resolves to `file:line:column`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// Bad physical parameter.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// Discretizing a finite model at the sampling period failed (`Ts` out of range, or
    /// `exp(A Ts)` overflows).
    #[error("`ts` = {ts} s with these parameters: discretizing the {model} failed ({source}); its fastest rate |A| = {rate:e} 1/s: keep |A| Ts below about 700 with a smaller `ts` or parameters within physical ranges")]
    Sampling {
        /// The sampling period.
        ts: Real,
        /// `|A|` (largest absolute row sum) of the continuous model, 1/s.
        rate: Real,
        /// Which model (`design model`, `plant`).
        model: &'static str,
        /// Cause.
        source: LtiError,
    },
    /// The parameters give a model matrix with a NaN or infinite entry.
    #[error("the parameters give the {model} a non-finite matrix `{matrix}`: keep masses, lengths and gravity within physical ranges")]
    NonFiniteModel {
        /// Which model (`design model`, `plant`).
        model: &'static str,
        /// Which matrix (`A`, `B`).
        matrix: &'static str,
    },
    /// The LQR could not be designed.
    #[error("run `{run}`: {source}")]
    Lqr {
        /// Run label.
        run: String,
        /// Run index.
        index: usize,
        /// Cause.
        source: LqrError,
    },
    /// The MPC could not be built.
    #[error("run `{run}`: {source}")]
    Mpc {
        /// Run label.
        run: String,
        /// Run index.
        index: usize,
        /// Cause.
        source: MpcError,
    },
    /// A field of the scenario is out of range.
    #[error("`{key}` = {value}: {allowed}")]
    Invalid {
        /// Key of the offending field.
        key: String,
        /// Value given, as text.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// Two fields that cannot go together (`key` is blamed; `other` is where to look when
    /// `key` took its default).
    #[error("`{key}` = {value} with `{other}` = {other_value}: {allowed}")]
    Conflict {
        /// Key blamed.
        key: String,
        /// Its value.
        value: String,
        /// The other key.
        other: String,
        /// Its value.
        other_value: String,
        /// What is allowed.
        allowed: String,
    },
    /// The scenario asks for more work than allowed.
    #[error("`duration` = {duration} s at `ts` = {ts} s: {estimate}, {exceeded}; shorten the run or raise `ts`, or allow it ({ALLOW_LARGE_OPTION})")]
    TooMuchWork {
        /// Duration, s.
        duration: Real,
        /// Sampling period, s.
        ts: Real,
        /// The estimate.
        estimate: WorkEstimate,
        /// Which limit, in words.
        exceeded: String,
    },
    /// The multibody model failed (linearization of the design model).
    #[error(transparent)]
    Multibody(#[from] MultibodyError),
    /// No built-in scenario has that name.
    #[error("unknown scenario `{0}`; built-ins: {builtins}, team-2 to team-{max}", builtins = BUILTINS.join(", "), max = crate::model::MAX_DRONES)]
    Unknown(String),
    /// The simulator refused the set-up.
    #[error(transparent)]
    Sim(#[from] SimError),
}

/// Key of a parameter error: `params.<field>`.
fn param_key(e: &ParamError) -> String {
    format!("params.{}", e.field)
}

/// Key of an LQR error of run `index`: the weight at fault, or the design model.
fn lqr_key(index: usize, e: &LqrError) -> String {
    let run = |key: &str| format!("runs[{index}].controller{key}");
    match e {
        LqrError::RNotPositiveDefinite => run(".r"),
        LqrError::QNotPositiveSemidefinite => run(".q"),
        LqrError::Dimension(_) => run(""),
        LqrError::NonFinite("Q") => run(".q"),
        LqrError::NonFinite("R") => run(".r"),
        LqrError::Overflow(_) => run(""),
        LqrError::NotStabilizable(_)
        | LqrError::NoConvergence(_)
        | LqrError::NoStabilizingSolution { .. }
        | LqrError::SingularGain
        | LqrError::NonFinite(_)
        | LqrError::Linalg(_) => "design".into(),
    }
}

/// Key of an MPC error of run `index`: the setting at fault.
fn mpc_key(index: usize, e: &MpcError) -> String {
    let run = |key: &str| format!("runs[{index}].controller{key}");
    match e {
        MpcError::Horizon(_) => run(".horizon"),
        MpcError::Weight { key, .. } | MpcError::Bound { key, .. }
            if key.starts_with("input_bounds") =>
        {
            key.clone()
        }
        MpcError::Weight { key, .. } | MpcError::Bound { key, .. } => run(&format!(".{key}")),
        MpcError::Index(..) => run(".state_bounds"),
        MpcError::Terminal(_) => run(".terminal"),
        MpcError::Hessian => run(".r"),
        MpcError::Invalid { key, .. } => run(&format!(".{key}")),
        MpcError::Prestabilization(_) | MpcError::NoTarget { .. } => "design".into(),
    }
}

/// Key of a multibody error: the parameter at fault, or the design model.
fn multibody_key(e: &MultibodyError) -> String {
    match e {
        MultibodyError::Param(p) => param_key(p),
        _ => "design".into(),
    }
}

impl ScenarioError {
    /// Where in a scenario file the error is: the dotted key paths at fault, most specific
    /// first (`runs[1].controller.r`, `params.m_ball`, `events[2].t`); a loader points at the
    /// first one the file holds (a later one when the first took its default). Empty if no
    /// key is at fault. To map a new error cause, add an arm to the per-source function
    /// (`param_key`, `lqr_key`, `mpc_key`, `multibody_key`) of its variant.
    pub fn key_paths(&self) -> Vec<String> {
        match self {
            ScenarioError::Param(e) => vec![param_key(e)],
            // With `ts` at its default, the parameters made `exp(A Ts)` overflow.
            ScenarioError::Sampling { .. } => vec!["ts".into(), "params".into()],
            ScenarioError::NonFiniteModel { .. } => vec!["params".into()],
            ScenarioError::Lqr { index, source, .. } => match lqr_key(*index, source) {
                // Not stabilizable with the default design model: the parameters' doing.
                key if key == "design" => vec![key, "params".into()],
                key => vec![key],
            },
            ScenarioError::Mpc { index, source, .. } => vec![mpc_key(*index, source)],
            ScenarioError::Invalid { key, .. } => vec![key.clone()],
            ScenarioError::Conflict { key, other, .. } => vec![key.clone(), other.clone()],
            ScenarioError::TooMuchWork { .. } => vec!["duration".into(), "ts".into()],
            ScenarioError::Multibody(e) => match multibody_key(e) {
                key if key == "design" => vec![key, "params".into()],
                key => vec![key],
            },
            ScenarioError::Unknown(_) => vec![],
            ScenarioError::Sim(e) => vec![e.key()],
        }
    }

    /// The most specific key at fault ([`ScenarioError::key_paths`]), or `None`.
    pub fn key_path(&self) -> Option<String> {
        self.key_paths().into_iter().next()
    }
}

/// Which controller a run uses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ControllerSpec {
    /// LQR with `Q = diag(q)`, `R = diag(r)`, optionally saturated to the input bounds.
    Lqr {
        /// Diagonal of Q (one per state).
        q: Vec<Real>,
        /// Diagonal of R (one per input).
        r: Vec<Real>,
        /// Clip the input to the bounds.
        saturate: bool,
    },
    /// Constrained MPC.
    Mpc(MpcSettings),
    /// The same MPC solved on its sparse stage-wise form by the Riccati interior-point
    /// method ([`crate::control::SparseMpc`]; `qp` and `check_hard_feasibility` unused).
    SparseMpc(MpcSettings),
    /// The distributed MPC, a controller on every drone ([`dmpc`]).
    Dmpc(crate::control::distributed::DmpcSettings),
}

/// One closed-loop run of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// Label in tables, files and legends (also the CSV file stem).
    pub label: String,
    /// The controller.
    pub controller: ControllerSpec,
}

/// An experiment: a system, a start, references, events and the runs to compare.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name (the output sub-folder).
    pub name: String,
    /// What the study claims about it.
    pub description: String,
    /// Physical parameters.
    pub params: Params,
    /// Sampling period, s.
    pub ts: Real,
    /// Duration, s.
    pub duration: Real,
    /// Initial state, state order.
    pub x0: Vec<Real>,
    /// Initial reference, state order.
    pub x_ref: Vec<Real>,
    /// Input bounds (used by saturation, the MPC and the bound checks).
    pub input_bounds: InputBounds,
    /// Timed events, in increasing time.
    pub events: Vec<Event>,
    /// The plant the runs are simulated on.
    #[serde(default)]
    pub plant: PlantKind,
    /// The model the controllers are designed on.
    #[serde(default = "paper_design")]
    pub design: Variant,
    /// The ball of the nonlinear plants: sliding (the study's) or rolling.
    #[serde(default)]
    pub ball: Ball,
    /// Folder the results go to (a command-line `--out` overrides it; default `out`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output: Option<String>,
    /// Runs to compare.
    pub runs: Vec<RunSpec>,
    /// Wind, turbulence and gusts (multibody plants only; see [`AirSpec`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub air: Option<AirSpec>,
    /// Drag of the bodies (multibody plants only; see [`DragSpec`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drag: Option<DragSpec>,
    /// The run seed: every random stream is `(seed, sample, name)` (default 0).
    #[serde(default, skip_serializing_if = "actuator::skip_seed")]
    pub seed: u64,
    /// Imperfect drones, one per drone (empty: perfect drones; [`crate::sim::actuator`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub actuator: Vec<crate::sim::DroneActuator>,
    /// Measurement noise sigma per state, state order (empty: none; [`crate::sim::sensing`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub measurement: Vec<Real>,
    /// Sensors, `[[sensor]]` (empty: none; [`SensorFile`]).
    #[serde(default, rename = "sensor", skip_serializing_if = "Vec::is_empty")]
    pub sensors: Vec<SensorFile>,
    /// The estimator the controllers read (`None`: the true state; [`EstimatorFile`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimator: Option<EstimatorFile>,
    /// The drones' horizontal position loops (`None`: rigid rails; [`PositionLoopSpec`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_loop: Option<PositionLoopSpec>,
}

/// Which plant advances the state between samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlantKind {
    /// The study's linear model, discretized: exact at the samples, crossings interpolated.
    Discrete,
    /// The study's continuous linear model, integrated exactly in 40 sub-steps per hold.
    #[default]
    #[serde(alias = "continuous")]
    PaperLinear,
    /// The study's nonlinear model (beam kinetic mass twice, no closure), integrated.
    PaperNonlinear,
    /// The physical nonlinear model (true beam inertia, closed chain), integrated.
    Exact,
}

impl PlantKind {
    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            PlantKind::Discrete => "discrete",
            PlantKind::PaperLinear => "paper-linear",
            PlantKind::PaperNonlinear => "paper-nonlinear",
            PlantKind::Exact => "exact",
        }
    }
}

/// Sub-steps per hold of the continuous linear plant (5 ms at Ts = 0.2 s).
pub const CONTINUOUS_SUBSTEPS: usize = 40;

fn paper_design() -> Variant {
    Variant::Paper
}

fn study_start(layout: StateLayout) -> (Vec<Real>, Vec<Real>) {
    let mut x0 = vec![0.0; layout.n_states()];
    x0[layout.position(Quantity::Altitude(0))] = 4.5;
    x0[layout.position(Quantity::Altitude(1))] = 3.5;
    let mut r = vec![0.0; layout.n_states()];
    r[layout.position(Quantity::Altitude(0))] = 2.0;
    r[layout.position(Quantity::Altitude(1))] = 2.0;
    (x0, r)
}

fn lqr_run(label: &str, r: Real, saturate: bool) -> RunSpec {
    RunSpec {
        label: label.into(),
        controller: ControllerSpec::Lqr {
            q: vec![1.0; 10],
            r: vec![r; 2],
            saturate,
        },
    }
}

fn mpc_run() -> RunSpec {
    RunSpec {
        label: "mpc".into(),
        controller: ControllerSpec::Mpc(MpcSettings::study(
            StateLayout::new(2),
            Params::study().half_length,
        )),
    }
}

fn study_scenario(name: &str, description: &str, duration: Real, runs: Vec<RunSpec>) -> Scenario {
    let layout = StateLayout::new(2);
    let (x0, x_ref) = study_start(layout);
    Scenario {
        name: name.into(),
        description: description.into(),
        params: Params::study(),
        ts: 0.2,
        duration,
        x0,
        x_ref,
        input_bounds: InputBounds::study(2),
        events: vec![],
        plant: PlantKind::default(),
        design: Variant::Paper,
        ball: Ball::Sliding,
        output: None,
        runs,
        air: None,
        drag: None,
        seed: 0,
        actuator: vec![],
        measurement: vec![],
        sensors: vec![],
        estimator: None,
        position_loop: None,
    }
}

/// The names of the built-in scenarios.
pub const BUILTINS: [&str; 3] = ["fig3", "fig4", "fig5"];

/// A built-in scenario by name.
pub fn builtin(name: &str) -> Result<Scenario, ScenarioError> {
    match name {
        "fig3" => Ok(study_scenario(
            "fig3",
            "LQR (R = 0.004 I) and MPC (N = 12) from the study's start, 30 s. Study: the LQR's ball falls at 1.75 s and its F1 exceeds the bounds at the start; the MPC keeps every bound, with slightly slower altitudes.",
            30.0,
            vec![lqr_run("lqr", 0.004, false), mpc_run()],
        )),
        "fig4" => {
            let mut runs = vec![];
            for r in [0.008, 0.004, 0.001] {
                for sat in [false, true] {
                    runs.push(lqr_run(&format!("lqr-r{r}{}", if sat { "-sat" } else { "" }), r, sat));
                }
            }
            Ok(study_scenario(
                "fig4",
                "LQR with R = 0.008, 0.004, 0.001 (x I), each with and without saturation to [-35, 30] N, 30 s. Study: only R = 0.004 without saturation keeps the ball on the beam, with F1 out of bounds.",
                30.0,
                runs,
            ))
        }
        "fig5" => {
            let l = StateLayout::new(2);
            let (x, z1, z2) = (l.position(Quantity::BallPosition), l.position(Quantity::Altitude(0)), l.position(Quantity::Altitude(1)));
            let mut s = study_scenario(
                "fig5",
                "MPC and saturated LQR, 50 s, with events: ball set to 0.5 m at 15 s, z1 set to 1.2 m at 20 s and 2.7 m at 28 s, references to 3.5 m at 30 s and back to 2 m at 40 s. Study: the LQR's ball falls at 1.75, 21 and 29 s; the MPC keeps the bounds throughout and recovers faster.",
                50.0,
                vec![mpc_run(), lqr_run("lqr-sat", 0.004, true)],
            );
            let set = |t, index, value| Event { t, action: EventAction::SetState { index, value } };
            let reference = |t, index, value| Event { t, action: EventAction::SetReference { index, value } };
            s.events = vec![
                set(15.0, x, 0.5),
                set(20.0, z1, 1.2),
                set(28.0, z1, 2.7),
                reference(30.0, z1, 3.5),
                reference(30.0, z2, 3.5),
                reference(40.0, z1, 2.0),
                reference(40.0, z2, 2.0),
            ];
            Ok(s)
        }
        other => match team::team_size(other) {
            Some(n) => team::TeamSpec::new(n).scenario(),
            None => Err(ScenarioError::Unknown(other.into())),
        },
    }
}

/// The design model: the study's continuous and discrete state space.
#[derive(Debug, Clone)]
pub struct Design {
    /// Continuous model.
    pub continuous: ContinuousSs,
    /// Its ZOH discretization at the scenario's `Ts`.
    pub discrete: DiscreteSs,
}

/// What [`Scenario::prepare`] hands back: every run's controller, built and checked, and the
/// work estimate that was within the limits.
pub struct Prepared {
    /// One controller per run, in run order.
    pub controllers: Vec<Box<dyn Controller>>,
    /// The work the scenario asks for.
    pub work: WorkEstimate,
}

/// `t` rounded to the nanosecond, as sample times are written.
fn on_grid(t: Real) -> Real {
    (t * 1e9).round() / 1e9
}

impl Scenario {
    /// Number-of-drones layout.
    pub fn layout(&self) -> StateLayout {
        StateLayout::new(self.params.n_drones())
    }

    /// Control steps of each run, `K = ceil(duration / Ts - 1e-9)`: samples at `k Ts` for
    /// `k = 0 .. K - 1` (the simulator's count), saturating.
    pub fn samples(&self) -> u64 {
        work::saturating(crate::sim::step_count(self.duration, self.ts))
    }

    /// Checks sizes, ranges, names and combinations that the types do not, without building
    /// any model (cheap; [`Scenario::prepare`] runs it first).
    ///
    /// * `name`, every run label and `output` obey the path-name rule
    ///   ([`path_name_rule`], [`output_rule`]); labels are unique ignoring case.
    /// * Every event falls on a sample time `k Ts` (within `1e-9 Ts`) with `k < K`
    ///   ([`Scenario::samples`]): an event between samples or at or after the end of the
    ///   run would be moved or never applied, so it is rejected.
    /// * The `discrete` and `paper-linear` plants need exactly two drones; a rolling ball
    ///   needs a nonlinear plant.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        self.params.validate()?;
        let invalid = |key: &str, value: String, allowed: &str| ScenarioError::Invalid {
            key: key.into(),
            value,
            allowed: allowed.into(),
        };
        if !is_path_name(&self.name) {
            return Err(invalid(
                "name",
                names::quoted(&self.name),
                &path_name_rule(),
            ));
        }
        if let Some(out) = &self.output {
            if !is_output_folder(out) {
                return Err(invalid("output", names::quoted(out), &output_rule()));
            }
        }
        if !(self.ts.is_finite() && self.ts > 0.0) {
            return Err(invalid("ts", self.ts.to_string(), "finite and > 0"));
        }
        if !(self.duration.is_finite() && self.duration > 0.0) {
            return Err(invalid(
                "duration",
                self.duration.to_string(),
                "finite and > 0",
            ));
        }
        if self.ts > self.duration {
            return Err(invalid(
                "ts",
                self.ts.to_string(),
                &format!(
                    "at most the duration ({} s): a run has at least one sample",
                    self.duration
                ),
            ));
        }
        if self.samples() > MAX_SAMPLES_PER_RUN {
            // No allowance lifts this one; the sample times below would not be exact.
            self.check_work(&WorkLimits::unlimited())?;
        }
        let n_drones = self.params.n_drones();
        if matches!(self.plant, PlantKind::Discrete | PlantKind::PaperLinear) && n_drones != 2 {
            return Err(ScenarioError::Conflict {
                key: "plant".into(),
                value: format!("{:?}", self.plant.name()),
                other: "params.m_drones".into(),
                other_value: format!("{n_drones} masses"),
                allowed: "the `discrete` and `paper-linear` plants are the study's closed-form model of exactly 2 drones; for more use `paper-nonlinear` or `exact`".into(),
            });
        }
        if self.ball == Ball::Rolling
            && matches!(self.plant, PlantKind::Discrete | PlantKind::PaperLinear)
        {
            return Err(ScenarioError::Conflict {
                key: "ball".into(),
                value: "\"rolling\"".into(),
                other: "plant".into(),
                other_value: format!("{:?}", self.plant.name()),
                allowed: "the ball model applies to the nonlinear plants only (`paper-nonlinear`, `exact`); the linear plants have the study's sliding ball".into(),
            });
        }
        let n = self.layout().n_states();
        for (key, v) in [("x0", &self.x0), ("x_ref", &self.x_ref)] {
            if v.len() != n || v.iter().any(|x| !x.is_finite()) {
                return Err(invalid(
                    key,
                    format!("{v:?}"),
                    &format!("{n} finite numbers in state order"),
                ));
            }
        }
        let b = &self.input_bounds;
        let m = self.layout().n_inputs();
        for (key, v) in [
            ("input_bounds.lower", &b.lower),
            ("input_bounds.upper", &b.upper),
        ] {
            if v.len() != m {
                return Err(invalid(
                    key,
                    format!("{v:?}"),
                    &format!("{m} numbers, one per drone"),
                ));
            }
        }
        for j in 0..m {
            let (l, u) = (b.lower[j], b.upper[j]);
            if !(l.is_finite() && u.is_finite() && l < u) {
                return Err(invalid(
                    &format!("input_bounds.lower[{j}]"),
                    format!("{l} (upper {u})"),
                    "finite, below the upper bound",
                ));
            }
        }
        self.validate_events()?;
        self.validate_air()?;
        self.validate_position_loop()?;
        actuator::validate(self)?;
        sensors::validate(self)?;
        if self.runs.is_empty() {
            return Err(invalid("runs", "[]".into(), "at least one run"));
        }
        for (i, r) in self.runs.iter().enumerate() {
            let key = format!("runs[{i}].label");
            if !is_path_name(&r.label) {
                return Err(invalid(&key, names::quoted(&r.label), &path_name_rule()));
            }
            if let Some(j) = self.runs[..i]
                .iter()
                .position(|o| o.label.eq_ignore_ascii_case(&r.label))
            {
                return Err(invalid(
                    &key,
                    format!("{:?}", r.label),
                    &format!(
                        "unique among the runs, ignoring case as some file systems do (runs[{j}] is {:?})",
                        self.runs[j].label
                    ),
                ));
            }
            if let ControllerSpec::Dmpc(s) = &r.controller {
                dmpc::check(s, i, self.layout())?;
            }
            if let ControllerSpec::Mpc(s) = &r.controller {
                for (j, bound) in s.state_bounds.iter().enumerate() {
                    if let Some(first) = s.state_bounds[..j]
                        .iter()
                        .position(|o| o.index == bound.index)
                    {
                        let name = self.layout().state_names().get(bound.index).cloned();
                        return Err(invalid(
                            &format!("runs[{i}].controller.state_bounds[{j}].state"),
                            format!("{:?}", name.unwrap_or_else(|| bound.index.to_string())),
                            &format!(
                                "one bound per state (state_bounds[{first}] bounds it already)"
                            ),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// Events: finite, in time order, each on a sample time that the run reaches.
    fn validate_events(&self) -> Result<(), ScenarioError> {
        let invalid = |key: String, value: String, allowed: String| ScenarioError::Invalid {
            key,
            value,
            allowed,
        };
        let n = self.layout().n_states();
        let ts = self.ts;
        let last = self.samples().saturating_sub(1) as Real * ts;
        let mut previous = 0.0;
        for (i, e) in self.events.iter().enumerate() {
            let key = format!("events[{i}].t");
            let k = (e.t / ts).round();
            if !(e.t.is_finite() && e.t >= 0.0 && k * ts <= last + 1e-9 * ts) {
                return Err(invalid(
                    key,
                    e.t.to_string(),
                    format!(
                        "a sample time inside the run, 0 to {} s (the last sample: the run ends at {} s, where nothing is applied)",
                        on_grid(last),
                        self.duration
                    ),
                ));
            }
            if (e.t - k * ts).abs() > 1e-9 * ts {
                let below = (e.t / ts).floor() * ts;
                return Err(invalid(
                    key,
                    e.t.to_string(),
                    format!(
                        "a sample time k Ts (Ts = {ts} s): events apply at samples, not between them; the nearest are {} s and {} s",
                        on_grid(below),
                        on_grid(below + ts)
                    ),
                ));
            }
            if e.t < previous {
                return Err(invalid(
                    key,
                    e.t.to_string(),
                    format!("not before the previous event ({previous} s): events in time order"),
                ));
            }
            previous = e.t;
            let (EventAction::SetState { index, value }
            | EventAction::SetReference { index, value }) = e.action;
            if index >= n {
                return Err(invalid(
                    format!("events[{i}]"),
                    index.to_string(),
                    format!("a state index below {n}"),
                ));
            }
            if !value.is_finite() {
                return Err(invalid(
                    format!("events[{i}].value"),
                    value.to_string(),
                    "finite".into(),
                ));
            }
        }
        Ok(())
    }

    /// The work the scenario asks for (see [`WorkEstimate`]): `K` steps per run, their CSV
    /// rows and bytes, and the plant's sub-steps (`1` discrete, [`CONTINUOUS_SUBSTEPS`]
    /// paper-linear, at least `Ts / h_max` with the integrator's largest step `h_max` on the
    /// nonlinear plants).
    pub fn work_estimate(&self) -> WorkEstimate {
        let layout = self.layout();
        let substeps = match self.plant {
            PlantKind::Discrete => 1.0,
            PlantKind::PaperLinear => CONTINUOUS_SUBSTEPS as Real,
            PlantKind::PaperNonlinear | PlantKind::Exact => self.ts / MULTIBODY_TOLERANCES.max_step,
        };
        // The CSV row, as the run's CSV writer lays it out.
        let fields = crate::report::csv_header(layout).len();
        WorkEstimate::new(self.runs.len(), self.duration, self.ts, substeps, fields)
    }

    /// The work estimate if it is within `limits`, else [`ScenarioError::TooMuchWork`] with
    /// the estimate and the option that allows it ([`ALLOW_LARGE_OPTION`]).
    pub fn check_work(&self, limits: &WorkLimits) -> Result<WorkEstimate, ScenarioError> {
        let estimate = self.work_estimate();
        match limits.exceeded(&estimate) {
            None => Ok(estimate),
            Some(exceeded) => Err(ScenarioError::TooMuchWork {
                duration: self.duration,
                ts: self.ts,
                estimate,
                exceeded,
            }),
        }
    }

    /// Everything a run checks before it starts, in order: [`Scenario::validate`], the work
    /// within `limits` ([`Scenario::check_work`]), the design model, the plant and every
    /// run's controller. `scenario check` and `simulate` both run exactly this, so a scenario
    /// that passes one passes the other.
    pub fn prepare(&self, limits: &WorkLimits) -> Result<Prepared, ScenarioError> {
        self.validate()?;
        let work = self.check_work(limits)?;
        let design = self.design(self.ts)?;
        self.build_plant(self.ts)?;
        let controllers = (0..self.runs.len())
            .map(|i| self.controller(i, &design))
            .collect::<Result<_, _>>()?;
        Ok(Prepared { controllers, work })
    }

    /// [`Scenario::prepare`] for its errors and the estimate alone.
    pub fn check(&self, limits: &WorkLimits) -> Result<WorkEstimate, ScenarioError> {
        self.prepare(limits).map(|p| p.work)
    }

    /// The controllers of [`Scenario::prepare`] under the default [`WorkLimits`].
    pub fn controllers(&self) -> Result<Vec<Box<dyn Controller>>, ScenarioError> {
        Ok(self.prepare(&WorkLimits::default())?.controllers)
    }

    /// The design model at the scenario's sampling period: the study's linear model in
    /// closed form, or the exact model's linearization in the study's coordinates.
    pub fn design(&self, ts: Real) -> Result<Design, ScenarioError> {
        let continuous = match self.design {
            Variant::Paper if self.params.n_drones() == 2 => paper_linear(&self.params)?,
            Variant::Paper => {
                Multibody::new(&self.params, Variant::Paper, Ball::Sliding)?
                    .linearize()?
                    .full
            }
            Variant::Exact => {
                Multibody::new(&self.params, Variant::Exact, Ball::Sliding)?
                    .linearize()?
                    .full
            }
        };
        let discrete = discretize(&continuous, ts, "design model")?;
        Ok(Design {
            continuous,
            discrete,
        })
    }

    /// Builds the controller of a run on the design model (one per drone when the run
    /// reads the consensus filter, [`crate::estimate::DroneWise`]).
    pub fn controller(
        &self,
        index: usize,
        design: &Design,
    ) -> Result<Box<dyn Controller>, ScenarioError> {
        if self.run_estimator(index)? == sensors::EstimatorKind::Consensus {
            return self.drone_wise_controller(index, design);
        }
        self.single_controller(index, design)
    }

    /// The controller of a run on the design model, one for the whole team.
    fn single_controller(
        &self,
        index: usize,
        design: &Design,
    ) -> Result<Box<dyn Controller>, ScenarioError> {
        let run = &self.runs[index];
        match &run.controller {
            ControllerSpec::Lqr { q, r, saturate } => {
                let lqr = dlqr(
                    &design.discrete,
                    &DMatrix::from_diagonal(&q.clone().into()),
                    &DMatrix::from_diagonal(&r.clone().into()),
                )
                .map_err(|source| ScenarioError::Lqr {
                    run: run.label.clone(),
                    index,
                    source,
                })?;
                let sat = saturate.then(|| self.input_bounds.clone());
                Ok(Box::new(LqrController::new(run.label.clone(), &lqr.k, sat)))
            }
            ControllerSpec::Dmpc(settings) => Ok(Box::new(dmpc::RunDmpc::new(
                &run.label,
                index,
                &design.discrete,
                &self.input_bounds,
                self.params.half_length,
                settings,
            )?)),
            ControllerSpec::SparseMpc(settings) => Ok(Box::new(
                crate::control::SparseMpc::new(
                    run.label.clone(),
                    &design.discrete,
                    &self.input_bounds,
                    settings,
                    Default::default(),
                )
                .map_err(|source| ScenarioError::Mpc {
                    run: run.label.clone(),
                    index,
                    source,
                })?,
            )),
            ControllerSpec::Mpc(settings)
                if self.run_estimator(index)? == sensors::EstimatorKind::OffsetFree =>
            {
                Ok(Box::new(self.offset_free_controller(index, settings)?))
            }
            ControllerSpec::Mpc(settings) => Ok(Box::new(
                Mpc::new(
                    run.label.clone(),
                    &design.discrete,
                    &self.input_bounds,
                    settings.clone(),
                )
                .map_err(|source| ScenarioError::Mpc {
                    run: run.label.clone(),
                    index,
                    source,
                })?,
            )),
        }
    }

    /// The plant of the scenario at sampling period `ts`.
    pub fn build_plant(&self, ts: Real) -> Result<Box<dyn Plant>, ScenarioError> {
        let linear = |substeps| -> Result<Box<dyn Plant>, ScenarioError> {
            let sys = paper_linear(&self.params)?;
            check_finite(&sys, "plant")?;
            let plant =
                LinearPlant::new(self.plant.name(), &sys, ts, substeps).map_err(|source| {
                    ScenarioError::Sampling {
                        ts,
                        rate: rate(&sys),
                        model: "plant",
                        source,
                    }
                })?;
            Ok(Box::new(plant))
        };
        let nonlinear = |variant| -> Result<Box<dyn Plant>, ScenarioError> {
            let model = Multibody::new(&self.params, variant, self.ball)?;
            let model = self.with_position_loop(model)?;
            Ok(Box::new(self.air_plant(self.plant.name(), model, ts)?))
        };
        match self.plant {
            PlantKind::Discrete => linear(1),
            PlantKind::PaperLinear => linear(CONTINUOUS_SUBSTEPS),
            PlantKind::PaperNonlinear => nonlinear(Variant::Paper),
            PlantKind::Exact => nonlinear(Variant::Exact),
        }
    }

    /// Runs every run of the scenario on its plant.
    pub fn execute(&self) -> Result<Vec<(String, Run)>, ScenarioError> {
        let mut controllers = self.controllers()?;
        controllers
            .iter_mut()
            .zip(&self.runs)
            .map(|(c, spec)| {
                let mut samples = vec![];
                let mut run = self.run_one(c.as_mut(), &mut |s| samples.push(s.to_sample()))?;
                run.samples = samples;
                Ok((spec.label.clone(), run))
            })
            .collect()
    }

    /// Runs `controller` (one of [`Scenario::controllers`]; it is reset first) on the
    /// scenario's plant, handing every step to `sink` (the returned run keeps no samples).
    pub fn run_one(
        &self,
        controller: &mut dyn Controller,
        sink: &mut dyn FnMut(&Step<'_>),
    ) -> Result<Run, ScenarioError> {
        self.run_observed(controller, &mut [&mut OnSample::new(sink)])
    }

    /// Runs `controller` (reset first) on the scenario's plant with `observers`.
    pub fn run_observed(
        &self,
        controller: &mut dyn Controller,
        observers: &mut [&mut dyn Observer],
    ) -> Result<Run, ScenarioError> {
        self.run_sample(controller, observers, 0)
    }

    /// The simulator's set-up of the scenario: `Ts`, duration, start, reference, events
    /// and the ball's bound `|x| <= L`.
    pub fn sim_setup(&self) -> Setup<'_> {
        Setup {
            ts: self.ts,
            duration: self.duration,
            x0: &self.x0,
            x_ref: &self.x_ref,
            events: &self.events,
            ball: BallBound {
                index: self.layout().position(Quantity::BallPosition),
                half_length: self.params.half_length,
            },
        }
    }
}

/// A continuous model with a NaN or infinite entry is the parameters' fault.
fn check_finite(sys: &ContinuousSs, model: &'static str) -> Result<(), ScenarioError> {
    for (matrix, m) in [("A", &sys.a), ("B", &sys.b)] {
        if m.iter().any(|v| !v.is_finite()) {
            return Err(ScenarioError::NonFiniteModel { model, matrix });
        }
    }
    Ok(())
}

/// `|A|`: the largest absolute row sum of the model's `A`, 1/s.
fn rate(sys: &ContinuousSs) -> Real {
    sys.a
        .row_iter()
        .map(|r| r.iter().map(|v| v.abs()).sum::<Real>())
        .fold(0.0, Real::max)
}

/// ZOH discretization of a model at `ts`, the failure blamed on the parameters when the
/// model itself is not finite and on `ts` when `exp(A Ts)` is not.
fn discretize(
    sys: &ContinuousSs,
    ts: Real,
    model: &'static str,
) -> Result<DiscreteSs, ScenarioError> {
    check_finite(sys, model)?;
    c2d(sys, ts).map_err(|source| ScenarioError::Sampling {
        ts,
        rate: rate(sys),
        model,
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_non_finite_model_is_blamed_on_the_parameters_and_an_overflow_on_ts() {
        let sys = paper_linear(&Params::study()).unwrap();
        let mut bad = sys.clone();
        bad.a[(5, 0)] = Real::INFINITY;
        let e = discretize(&bad, 0.2, "design model").unwrap_err();
        assert_eq!(e.key_paths(), ["params"]);
        assert!(e.to_string().contains("non-finite matrix `A`"), "{e}");
        // The study's model has unstable modes: exp(A Ts) overflows at Ts = 1e6 s.
        let e = discretize(&sys, 1e6, "design model").unwrap_err();
        assert_eq!(e.key_paths(), ["ts", "params"]);
        assert!(
            e.to_string()
                .starts_with("`ts` = 1000000 s with these parameters"),
            "{e}"
        );
        let e = discretize(&sys, -1.0, "design model").unwrap_err();
        assert_eq!(e.key_path().as_deref(), Some("ts"));
    }
}
