//! Scenarios: experiments as data (the study's three built in, others from TOML files), and
//! how to run them on a chosen plant with controllers designed on a chosen model.
//!
//! The built-ins start from `z1 = 4.5 m, z2 = 3.5 m`, everything else zero, with references
//! `z1 = z2 = 2 m`, on the study's model sampled at `Ts = 0.2 s` (DESIGN.md section 4).

mod file;

pub use file::{load, parse, LoadError, ScenarioFile};

use crate::control::{
    dlqr, Controller, InputBounds, LqrController, LqrError, Mpc, MpcError, MpcSettings,
};
use crate::lti::{c2d, ContinuousSs, DiscreteSs, LtiError};
use crate::model::{
    paper_linear, Ball, Layout, Multibody, MultibodyError, ParamError, Params, Quantity, Variant,
};
use crate::sim::{
    Event, EventAction, LinearPlant, MultibodyPlant, Plant, Run, Simulator, MULTIBODY_TOLERANCES,
};
use crate::Real;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// Why a scenario could not be run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// Bad physical parameter.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// Bad linear system or sampling period.
    #[error(transparent)]
    Lti(#[from] LtiError),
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
    /// The multibody model failed (linearization of the design model).
    #[error(transparent)]
    Multibody(#[from] MultibodyError),
    /// No built-in scenario has that name.
    #[error("unknown scenario `{0}`; built-ins: fig3, fig4, fig5")]
    Unknown(String),
}

impl ScenarioError {
    /// Where in a scenario file the error is: a dotted key path (`runs[1].controller.r`,
    /// `params.m_ball`, `events[2].t`), or `None` if no key is at fault.
    pub fn key_path(&self) -> Option<String> {
        let run = |i: &usize, key: &str| format!("runs[{i}].controller{key}");
        match self {
            ScenarioError::Param(e) => Some(format!("params.{}", e.field)),
            ScenarioError::Lti(_) => Some("ts".into()),
            ScenarioError::Lqr { index, source, .. } => Some(match source {
                LqrError::RNotPositiveDefinite => run(index, ".r"),
                LqrError::QNotPositiveSemidefinite => run(index, ".q"),
                LqrError::Dimension(_) => run(index, ""),
                _ => "design".into(),
            }),
            ScenarioError::Mpc { index, source, .. } => Some(match source {
                MpcError::Horizon(_) => run(index, ".horizon"),
                MpcError::Weight { key, .. } if key.starts_with("input_bounds") => key.clone(),
                MpcError::Weight { key, .. } => run(index, &format!(".{key}")),
                MpcError::Bound { key, .. } if key.starts_with("input_bounds") => key.clone(),
                MpcError::Bound { key, .. } => run(index, &format!(".{key}")),
                MpcError::Index(..) => run(index, ".state_bounds"),
                MpcError::Terminal(_) => run(index, ".terminal"),
                MpcError::Hessian => run(index, ".r"),
            }),
            ScenarioError::Invalid { key, .. } => Some(key.clone()),
            ScenarioError::Multibody(_) => Some("design".into()),
            ScenarioError::Unknown(_) => None,
        }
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
}

/// Which plant advances the state between samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum PlantKind {
    /// The study's linear model, discretized: exact at the samples, crossings interpolated.
    Discrete,
    /// The study's continuous linear model, integrated exactly in 40 sub-steps per hold.
    #[default]
    #[value(alias = "continuous")]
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

fn study_start(layout: Layout) -> (Vec<Real>, Vec<Real>) {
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
            Layout::new(2),
            Params::study().half_length,
        )),
    }
}

fn study_scenario(name: &str, description: &str, duration: Real, runs: Vec<RunSpec>) -> Scenario {
    let layout = Layout::new(2);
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
            let l = Layout::new(2);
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
        other => Err(ScenarioError::Unknown(other.into())),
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

impl Scenario {
    /// Number-of-drones layout.
    pub fn layout(&self) -> Layout {
        Layout::new(self.params.n_drones())
    }

    /// Checks sizes and ranges that the types do not.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        self.params.validate()?;
        let invalid = |key: &str, value: String, allowed: &str| ScenarioError::Invalid {
            key: key.into(),
            value,
            allowed: allowed.into(),
        };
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
        let mut previous = 0.0;
        for (i, e) in self.events.iter().enumerate() {
            let key = format!("events[{i}].t");
            if !(e.t.is_finite() && e.t >= 0.0 && e.t <= self.duration) {
                return Err(invalid(
                    &key,
                    e.t.to_string(),
                    &format!("a time inside the run, 0 to {} s", self.duration),
                ));
            }
            if e.t < previous {
                return Err(invalid(
                    &key,
                    e.t.to_string(),
                    &format!("not before the previous event ({previous} s): events in time order"),
                ));
            }
            previous = e.t;
            let (EventAction::SetState { index, value }
            | EventAction::SetReference { index, value }) = e.action;
            if index >= n {
                return Err(invalid(
                    &format!("events[{i}]"),
                    index.to_string(),
                    &format!("a state index below {n}"),
                ));
            }
            if !value.is_finite() {
                return Err(invalid(
                    &format!("events[{i}].value"),
                    value.to_string(),
                    "finite",
                ));
            }
        }
        if self.runs.is_empty() {
            return Err(invalid("runs", "[]".into(), "at least one run"));
        }
        for (i, r) in self.runs.iter().enumerate() {
            if r.label.is_empty() || r.label.contains(['/', '\\']) || r.label.starts_with('.') {
                return Err(invalid(
                    &format!("runs[{i}].label"),
                    format!("{:?}", r.label),
                    "a non-empty file name (no '/', not starting with '.')",
                ));
            }
            if self.runs[..i].iter().any(|o| o.label == r.label) {
                return Err(invalid(
                    &format!("runs[{i}].label"),
                    format!("{:?}", r.label),
                    "unique among the runs",
                ));
            }
        }
        Ok(())
    }

    /// Validates the scenario and builds its design model and every run's controller, so
    /// that a bad setting is reported before anything runs.
    pub fn controllers(&self) -> Result<Vec<Box<dyn Controller>>, ScenarioError> {
        self.validate()?;
        let design = self.design(self.ts)?;
        (0..self.runs.len())
            .map(|i| self.controller(i, &design))
            .collect()
    }

    /// [`Scenario::controllers`] for its errors alone.
    pub fn check(&self) -> Result<(), ScenarioError> {
        self.controllers().map(|_| ())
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
        let discrete = c2d(&continuous, ts)?;
        Ok(Design {
            continuous,
            discrete,
        })
    }

    /// Builds the controller of a run on the design model.
    pub fn controller(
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
            Ok(Box::new(LinearPlant::new(
                self.plant.name(),
                &paper_linear(&self.params)?,
                ts,
                substeps,
            )?))
        };
        let nonlinear = |variant| -> Result<Box<dyn Plant>, ScenarioError> {
            let model = Multibody::new(&self.params, variant, self.ball)?;
            Ok(Box::new(MultibodyPlant::new(
                self.plant.name(),
                model,
                ts,
                MULTIBODY_TOLERANCES,
            )))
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
                let mut run = self.run_one(c.as_mut(), &mut |s| samples.push(s.clone()))?;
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
        sink: &mut dyn FnMut(&crate::sim::Sample),
    ) -> Result<Run, ScenarioError> {
        let mut plant = self.build_plant(self.ts)?;
        let layout = self.layout();
        let mut sim = Simulator {
            plant: plant.as_mut(),
            controller,
            ts: self.ts,
            ball: (
                layout.position(Quantity::BallPosition),
                self.params.half_length,
            ),
        };
        Ok(sim.run_streaming(&self.x0, &self.x_ref, self.duration, &self.events, sink))
    }
}
