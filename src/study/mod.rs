//! The reference study as a library: its three experiments (fig3, fig4, fig5) in several
//! settings (plant / design model), the claims checked on every run, the effect of the
//! study's two slips, Table II (per-step controller time) and the sensitivity to the
//! softening of the ball bound, each as a typed, serializable result.
//!
//! A setting pairs the plant that advances the state with the model the controllers are
//! designed on; [`Setting::ALL`] is the study's own set-up (`paper-linear/paper`), its
//! controllers on the exact nonlinear plant (`exact/paper`), and controllers designed on
//! the exact model's linearization (`exact/exact`). [`reproduce`] runs them and returns a
//! [`Study`]; `REPORT.md` is [`Study::markdown`] and `summary.json` is the serde form of
//! the `Study` ([`Study::write`] writes both, with every run's CSV).
//!
//! ```
//! use colift::study::{reproduce, Setting, StudyOptions};
//! // The study's own set-up alone, without Table II or the slips (the full study is
//! // `StudyOptions::default()`).
//! let options = StudyOptions { settings: vec![Setting::STUDY], timing_repeat: 0, slips: false };
//! let study = reproduce(&options, &mut |_| {}).unwrap();
//! let fig3_lqr = &study.settings[0].claims[0];
//! assert_eq!(fig3_lqr.id.as_str(), "fig3-lqr-falls");
//! // The ball falls, as claimed, but at 0.79 s, not 1.75 s.
//! assert_eq!(fig3_lqr.verdict, colift::study::Outcome::Partly);
//! assert!(study.markdown().contains("## The study's claims on the study's model"));
//! let json = serde_json::to_value(&study).unwrap(); // summary.json
//! assert_eq!(json["settings"][0]["plant"], "paper-linear");
//! let dir = tempfile::tempdir().unwrap();
//! study.write(dir.path()).unwrap(); // REPORT.md, summary.json, runs/<setting>/<scenario>/<run>.csv
//! assert!(dir.path().join("runs/paper-linear-paper/fig5/mpc.csv").is_file());
//! ```

mod claims;
mod provenance;
mod render;
mod setup;
mod slips;
mod sweep;
mod timing;

pub use claims::{
    check_claims, Cause, Checker, Claim, ClaimId, ClaimValue, Evidence, Outcome, RunView, Tally,
    Verdict, CHECKERS, CROSSING_TOLERANCE, EARLY_FALL,
};
pub use provenance::{command_line, utc_date, Provenance, PROVENANCE_BEGIN, PROVENANCE_END};
pub use render::{
    claims_by_setting, claims_short, claims_table, compare_markdown, describe, runs_table,
    slips_table, summary_markdown, tally_table, verdicts_by_setting, TIMING_BEGIN, TIMING_END,
};
pub use setup::{BoundSetUp, MpcSetUp, SetUp, StateValue, Weights};
pub use slips::{slip_effects, SlipEffect, SLIP_CASES};
pub use sweep::{sweep_slack, SlackSweep, SweepFigures, SweepOptions, SweepRow, SweepSoftening};
pub use timing::{machine_name, Table2, STUDY_TABLE2_MS};

use crate::model::{MultibodyError, ParamError, Variant};
use crate::qp::ColdStart;
use crate::report::{run_csv_with, write_atomic, Metrics, TensionColumns};
use crate::scenario::{builtin, ControllerSpec, PlantKind, Scenario, ScenarioError};
use crate::sim::Run;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// What went wrong while running or writing the study.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// A scenario could not be built or run.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The multibody model of a slip could not be built or linearized.
    #[error("the slips' model: {0}")]
    Multibody(#[from] MultibodyError),
    /// The parameters of a slip's model are invalid.
    #[error("the slips' model: {0}")]
    Params(#[from] ParamError),
    /// A built-in scenario's runs are not the experiment's (a programming error caught at
    /// run time instead of a wrong claim).
    #[error("scenario `{scenario}`: run {index} is `{found}`, the study expects `{expected}`")]
    RunMismatch {
        /// The scenario.
        scenario: String,
        /// Index of the run.
        index: usize,
        /// Its label.
        found: String,
        /// The label of the experiment's run at that index.
        expected: String,
    },
    /// A file could not be written.
    #[error("writing {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A JSON document could not be formed.
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A figure could not be drawn or written.
    #[cfg(feature = "plot")]
    #[error(transparent)]
    Plot(#[from] crate::report::PlotError),
}

/// One of the study's experiments (DESIGN.md section 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Experiment {
    /// LQR and MPC from the study's start, 30 s.
    Fig3,
    /// LQR with three input weights, each with and without saturation, 30 s.
    Fig4,
    /// MPC and saturated LQR with disturbances and reference steps, 50 s.
    Fig5,
}

impl Experiment {
    /// Every experiment, in the study's order.
    pub const ALL: [Experiment; 3] = [Experiment::Fig3, Experiment::Fig4, Experiment::Fig5];

    /// Name of the built-in scenario (`fig3`, ..).
    pub fn name(self) -> &'static str {
        match self {
            Experiment::Fig3 => "fig3",
            Experiment::Fig4 => "fig4",
            Experiment::Fig5 => "fig5",
        }
    }

    /// The built-in scenario, its MPC solving cold starts by [`ColdStart::Empty`].
    pub fn scenario(self) -> Result<Scenario, ScenarioError> {
        let mut scenario = builtin(self.name())?;
        for run in &mut scenario.runs {
            if let ControllerSpec::Mpc(m) = &mut run.controller {
                // The golden report's path, bit for bit (another cold start moves U's last bits).
                m.qp.cold_start = ColdStart::Empty;
            }
        }
        Ok(scenario)
    }

    /// The experiment's runs, in the order of its scenario's runs.
    pub fn runs(self) -> Vec<RunKey> {
        match self {
            Experiment::Fig3 => vec![RunKey::Fig3Lqr, RunKey::Fig3Mpc],
            Experiment::Fig4 => LqrWeight::ALL
                .into_iter()
                .flat_map(|weight| {
                    [false, true].map(|saturated| RunKey::Fig4Lqr { weight, saturated })
                })
                .collect(),
            Experiment::Fig5 => vec![RunKey::Fig5Mpc, RunKey::Fig5LqrSat],
        }
    }
}

/// fig4's LQR input weights `R = r I`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub enum LqrWeight {
    /// `r = 0.008`.
    R0008,
    /// `r = 0.004` (the study's design).
    R0004,
    /// `r = 0.001`.
    R0001,
}

impl LqrWeight {
    /// In the study's order.
    pub const ALL: [LqrWeight; 3] = [LqrWeight::R0008, LqrWeight::R0004, LqrWeight::R0001];

    /// The weight `r`.
    pub fn value(self) -> crate::Real {
        match self {
            LqrWeight::R0008 => 0.008,
            LqrWeight::R0004 => 0.004,
            LqrWeight::R0001 => 0.001,
        }
    }
}

/// A run of the study, by experiment and controller (never by its label).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub enum RunKey {
    /// fig3's LQR (`R = 0.004 I`).
    Fig3Lqr,
    /// fig3's MPC.
    Fig3Mpc,
    /// One of fig4's LQRs.
    Fig4Lqr {
        /// Its input weight.
        weight: LqrWeight,
        /// Whether its input is clipped to the bounds.
        saturated: bool,
    },
    /// fig5's MPC.
    Fig5Mpc,
    /// fig5's saturated LQR.
    Fig5LqrSat,
}

impl RunKey {
    /// The experiment the run belongs to.
    pub fn experiment(self) -> Experiment {
        match self {
            RunKey::Fig3Lqr | RunKey::Fig3Mpc => Experiment::Fig3,
            RunKey::Fig4Lqr { .. } => Experiment::Fig4,
            RunKey::Fig5Mpc | RunKey::Fig5LqrSat => Experiment::Fig5,
        }
    }

    /// The run's label in its built-in scenario (`lqr`, `lqr-r0.004-sat`, ..).
    pub fn label(self) -> String {
        match self {
            RunKey::Fig3Lqr => "lqr".into(),
            RunKey::Fig3Mpc | RunKey::Fig5Mpc => "mpc".into(),
            RunKey::Fig4Lqr { weight, saturated } => format!(
                "lqr-r{}{}",
                weight.value(),
                if saturated { "-sat" } else { "" }
            ),
            RunKey::Fig5LqrSat => "lqr-sat".into(),
        }
    }
}

/// A plant and the model its controllers are designed on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Setting {
    /// The plant that advances the state.
    pub plant: PlantKind,
    /// The design model.
    pub design: Variant,
}

impl Setting {
    /// The study's own set-up: its linear model as plant and design model.
    pub const STUDY: Setting = Setting {
        plant: PlantKind::PaperLinear,
        design: Variant::Paper,
    };
    /// The study's controllers on the exact nonlinear plant.
    pub const EXACT_PLANT: Setting = Setting {
        plant: PlantKind::Exact,
        design: Variant::Paper,
    };
    /// Controllers designed on the exact model's linearization, on the exact plant.
    pub const EXACT_DESIGN: Setting = Setting {
        plant: PlantKind::Exact,
        design: Variant::Exact,
    };
    /// The settings `colift compare` and `colift reproduce` run.
    pub const ALL: [Setting; 3] = [Setting::STUDY, Setting::EXACT_PLANT, Setting::EXACT_DESIGN];

    /// Short name, plant / design: `exact/paper`.
    pub fn name(self) -> String {
        format!("{}/{}", self.plant.name(), design_name(self.design))
    }

    /// Folder name of the setting's CSV files: `exact-paper`.
    pub fn folder(self) -> String {
        format!("{}-{}", self.plant.name(), design_name(self.design))
    }

    /// File stem of an experiment's figure: the study's set-up keeps the experiment's
    /// name; the exact plant adds `-exact`, and `-exact-design` with the exact design.
    pub fn figure_stem(self, experiment: Experiment) -> String {
        let name = experiment.name();
        match (self.plant, self.design) {
            (PlantKind::Exact, Variant::Paper) => format!("{name}-exact"),
            (PlantKind::Exact, Variant::Exact) => format!("{name}-exact-design"),
            _ => name.to_string(),
        }
    }
}

/// Name of a design model as on the command line.
pub fn design_name(design: Variant) -> &'static str {
    match design {
        Variant::Paper => "paper",
        Variant::Exact => "exact",
    }
}

/// What [`reproduce`] runs.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyOptions {
    /// The settings, each running every experiment.
    pub settings: Vec<Setting>,
    /// Repetitions of Table II's timing runs (0: no Table II).
    pub timing_repeat: usize,
    /// Whether to measure the effect of each slip alone.
    pub slips: bool,
}

impl Default for StudyOptions {
    /// The whole study: every setting, the slips, Table II over 20 repetitions.
    fn default() -> Self {
        StudyOptions {
            settings: Setting::ALL.to_vec(),
            timing_repeat: 20,
            slips: true,
        }
    }
}

impl StudyOptions {
    /// Units of work [`reproduce`] reports through its progress callback.
    pub fn work(&self) -> usize {
        self.settings.len() * Experiment::ALL.len()
            + if self.slips {
                slips::SLIP_CASES.len()
            } else {
                0
            }
            + 2 * self.timing_repeat
    }
}

/// One unit of work, reported as it starts (for a progress display).
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    /// What is being done (`fig3 exact/paper`, ..).
    pub message: String,
}

/// One run of an experiment in a setting, with its figures.
#[derive(Debug, Clone, Serialize)]
pub struct RunResult {
    /// Which run.
    #[serde(skip)]
    pub key: RunKey,
    /// Scenario name.
    pub scenario: String,
    /// Run label.
    pub run: String,
    /// Figures of merit.
    pub metrics: Metrics,
    /// What the plant changed to make states consistent (start, events).
    pub notes: Vec<String>,
    /// Why the run stopped before its end, if it did.
    pub stopped: Option<String>,
    /// The trajectory (in the CSV files, not in the summary).
    #[serde(skip)]
    pub trajectory: Run,
}

/// An experiment's scenario as a setting runs it.
#[derive(Debug, Clone)]
pub struct ExperimentScenario {
    /// The experiment.
    pub experiment: Experiment,
    /// Its built-in scenario with the setting's plant and design model.
    pub scenario: Scenario,
}

/// Every experiment of one setting, run, and the claims checked on them.
#[derive(Debug, Clone, Serialize)]
pub struct SettingResult {
    /// The plant.
    pub plant: PlantKind,
    /// The design model.
    pub design: Variant,
    /// The claims these runs can check.
    pub claims: Vec<Claim>,
    /// Every run, experiment by experiment.
    pub runs: Vec<RunResult>,
    /// The scenarios as run (plant and design set), in [`Experiment::ALL`] order.
    #[serde(skip)]
    pub scenarios: Vec<ExperimentScenario>,
}

impl SettingResult {
    /// The setting.
    pub fn setting(&self) -> Setting {
        Setting {
            plant: self.plant,
            design: self.design,
        }
    }

    /// A run by key.
    pub fn run(&self, key: RunKey) -> Option<&RunResult> {
        self.runs.iter().find(|r| r.key == key)
    }

    /// The scenario of an experiment, as run.
    pub fn scenario(&self, experiment: Experiment) -> Option<&Scenario> {
        self.scenarios
            .iter()
            .find(|s| s.experiment == experiment)
            .map(|s| &s.scenario)
    }

    /// The runs of an experiment, in its scenario's order.
    pub fn runs_of(&self, experiment: Experiment) -> impl Iterator<Item = &RunResult> {
        self.runs
            .iter()
            .filter(move |r| r.key.experiment() == experiment)
    }
}

/// One setting's verdicts, counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct SettingTally {
    /// The plant.
    pub plant: PlantKind,
    /// The design model.
    pub design: Variant,
    /// The counts.
    #[serde(flatten)]
    pub tally: Tally,
}

impl SettingTally {
    /// The verdicts of one setting's claims, counted.
    pub fn of(set: &SettingResult) -> SettingTally {
        SettingTally {
            plant: set.plant,
            design: set.design,
            tally: Tally::of(&set.claims),
        }
    }
}

/// The study, reproduced: `summary.json` is its serde form, `REPORT.md` its
/// [`Study::markdown`].
#[derive(Debug, Clone, Serialize)]
pub struct Study {
    /// colift's version.
    pub colift_version: &'static str,
    /// Version, commit, compiler, command line and date (they differ between runs).
    pub provenance: Provenance,
    /// The set-up, read from the scenarios.
    pub setup: SetUp,
    /// Every setting's runs and claims.
    pub settings: Vec<SettingResult>,
    /// The verdicts counted, per setting (in `settings`' order).
    pub summary: Vec<SettingTally>,
    /// The effect of each slip alone (empty if not measured).
    pub slips: Vec<SlipEffect>,
    /// The figure files, relative to the output folder (PNG; an SVG beside each).
    pub figures: Vec<String>,
    /// Table II (machine-dependent), if measured.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub timing: Option<Table2>,
}

/// Runs every experiment in `setting`, checks the claims.
pub fn run_setting(
    setting: Setting,
    progress: &mut dyn FnMut(Progress),
) -> Result<SettingResult, StudyError> {
    let mut runs = vec![];
    let mut scenarios = vec![];
    for experiment in Experiment::ALL {
        progress(Progress {
            message: format!("{} {}", experiment.name(), setting.name()),
        });
        let mut sc = experiment.scenario()?;
        sc.plant = setting.plant;
        sc.design = setting.design;
        let keys = experiment.runs();
        for (index, spec) in sc.runs.iter().enumerate() {
            let expected = keys.get(index).map(|k| k.label());
            if expected.as_deref() != Some(spec.label.as_str()) {
                return Err(StudyError::RunMismatch {
                    scenario: sc.name.clone(),
                    index,
                    found: spec.label.clone(),
                    expected: expected.unwrap_or_else(|| "no run".into()),
                });
            }
        }
        for ((label, run), key) in sc.execute()?.into_iter().zip(keys) {
            runs.push(RunResult {
                key,
                scenario: sc.name.clone(),
                run: label,
                metrics: Metrics::of(&run, sc.layout(), &sc.input_bounds),
                notes: run.notes.iter().map(|n| n.to_string()).collect(),
                stopped: run.stopped.as_ref().map(|s| s.to_string()),
                trajectory: run,
            });
        }
        scenarios.push(ExperimentScenario {
            experiment,
            scenario: sc,
        });
    }
    let mut evidence = Evidence::default();
    for r in &runs {
        if let Some(sc) = scenarios
            .iter()
            .find(|s| s.experiment == r.key.experiment())
            .map(|s| &s.scenario)
        {
            evidence.insert_measured(r.key, &r.trajectory, sc.layout(), r.metrics.clone());
        }
    }
    let claims = check_claims(&evidence);
    Ok(SettingResult {
        plant: setting.plant,
        design: setting.design,
        claims,
        runs,
        scenarios,
    })
}

/// Reproduces the study as `options` say, reporting each unit of work
/// ([`StudyOptions::work`] in all) to `progress`.
pub fn reproduce(
    options: &StudyOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<Study, StudyError> {
    let settings = options
        .settings
        .iter()
        .map(|&s| run_setting(s, progress))
        .collect::<Result<Vec<_>, _>>()?;
    let slips = if options.slips {
        slip_effects(progress)?
    } else {
        vec![]
    };
    let timing = match options.timing_repeat {
        0 => None,
        n => Some(Table2::measure(n, progress)?),
    };
    let figures = settings
        .iter()
        .flat_map(|s| {
            Experiment::ALL.map(|e| format!("figures/{}.png", s.setting().figure_stem(e)))
        })
        .collect();
    let summary = settings.iter().map(SettingTally::of).collect();
    Ok(Study {
        summary,
        colift_version: env!("CARGO_PKG_VERSION"),
        provenance: Provenance::current(),
        setup: SetUp::of(&Experiment::Fig3.scenario()?, &Experiment::Fig4.scenario()?),
        settings,
        slips,
        figures,
        timing,
    })
}

/// Writes `value` as pretty JSON, atomically.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<(), StudyError> {
    let json = serde_json::to_string_pretty(value)?;
    write(path, json.as_bytes())
}

/// Writes `bytes` atomically, naming the file in an error.
fn write(path: &Path, bytes: &[u8]) -> Result<(), StudyError> {
    write_atomic(path, bytes).map_err(|source| StudyError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes every run's trajectory as `dir/<plant>-<design>/<scenario>/<run>.csv`.
pub fn write_run_csvs(settings: &[SettingResult], dir: &Path) -> Result<(), StudyError> {
    for set in settings {
        let sub = dir.join(set.setting().folder());
        for r in &set.runs {
            if let Some(sc) = set.scenario(r.key.experiment()) {
                let path = sub.join(&r.scenario).join(format!("{}.csv", r.run));
                let tensions = TensionColumns::columns_of(sc)?;
                write(
                    &path,
                    run_csv_with(sc.layout(), &r.trajectory, tensions).as_bytes(),
                )?;
            }
        }
    }
    Ok(())
}

impl Study {
    /// Writes `REPORT.md`, `summary.json` and every run's CSV under `runs/` into `out`
    /// (the figures the report links are `Study::write_figures`, feature `plot`).
    pub fn write(&self, out: &Path) -> Result<(), StudyError> {
        write_run_csvs(&self.settings, &out.join("runs"))?;
        write(&out.join("REPORT.md"), self.markdown().as_bytes())?;
        write_json(&out.join("summary.json"), self)
    }

    /// Draws every experiment of every setting as `out/figures/<stem>.png` and `.svg`.
    #[cfg(feature = "plot")]
    pub fn write_figures(
        &self,
        out: &Path,
        progress: &mut dyn FnMut(Progress),
    ) -> Result<(), StudyError> {
        for set in &self.settings {
            for ExperimentScenario {
                experiment,
                scenario: sc,
            } in &set.scenarios
            {
                let stem = set.setting().figure_stem(*experiment);
                progress(Progress {
                    message: format!("figure {stem}"),
                });
                use crate::report::{FigureData, FigureRun, FigureSpec, Format, RunTable};
                let runs: Vec<&RunResult> = set.runs_of(*experiment).collect();
                let tables: Vec<RunTable> = runs
                    .iter()
                    .map(|r| {
                        let tensions = TensionColumns::columns_of(sc)?;
                        Ok(RunTable::of_run_with(sc.layout(), &r.trajectory, tensions))
                    })
                    .collect::<Result<_, StudyError>>()?;
                let mut figure_runs = vec![];
                for (r, table) in runs.iter().zip(&tables) {
                    let Some(spec) = sc.runs.iter().find(|s| s.label == r.run) else {
                        continue;
                    };
                    figure_runs.push(FigureRun {
                        label: r.run.as_str(),
                        controller: &spec.controller,
                        table,
                        crossings: Some(&r.trajectory.crossings),
                    });
                }
                let fig = FigureData::build(&FigureSpec {
                    title: crate::report::figure::title_of(sc),
                    scenario: sc,
                    runs: figure_runs,
                    range: None,
                })
                .map_err(|e| crate::report::PlotError::from(e))?;
                crate::report::write_figure(
                    &out.join("figures").join(&stem),
                    &fig,
                    &[Format::Png, Format::Svg],
                )?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_run_key_names_its_built_in_run() {
        for e in Experiment::ALL {
            let sc = e.scenario().unwrap();
            let labels: Vec<String> = sc.runs.iter().map(|r| r.label.clone()).collect();
            let keys: Vec<String> = e.runs().into_iter().map(RunKey::label).collect();
            assert_eq!(labels, keys, "{}", e.name());
            assert!(e.runs().iter().all(|k| k.experiment() == e));
        }
    }

    #[test]
    fn progress_reports_every_unit_of_work_once() {
        let options = StudyOptions {
            settings: vec![Setting::STUDY],
            timing_repeat: 1,
            slips: false,
        };
        let mut messages = vec![];
        let study = reproduce(&options, &mut |p| messages.push(p.message)).unwrap();
        assert_eq!(messages.len(), options.work(), "{messages:?}");
        assert_eq!(messages[0], "fig3 paper-linear/paper");
        let t2 = study.timing.as_ref().unwrap();
        // fig3 (150 steps) and fig5 (250 steps): one LQR and one MPC run each.
        assert_eq!((t2.lqr.steps, t2.mpc.steps), (400, 400));
        assert_eq!(study.figures.len(), 3);
        assert!(study.markdown().contains(TIMING_BEGIN));
    }

    #[test]
    fn settings_name_their_files() {
        assert_eq!(Setting::EXACT_PLANT.name(), "exact/paper");
        assert_eq!(Setting::EXACT_DESIGN.folder(), "exact-exact");
        assert_eq!(Setting::STUDY.figure_stem(Experiment::Fig4), "fig4");
        assert_eq!(
            Setting::EXACT_DESIGN.figure_stem(Experiment::Fig5),
            "fig5-exact-design"
        );
    }
}
