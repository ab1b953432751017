//! The `colift` command line: `reproduce`, `simulate`, `compare`, `scenario`, `sweep-slack`,
//! `bench`, `model`, `lqr`.
//!
//! Exit codes: 0 success, 2 bad input (including a bad output location and an output folder
//! another process is writing), 1 internal failure, 130 / 143 interrupted by SIGINT / SIGTERM
//! (temporary files and staging folders removed).

mod animate;
mod linear;
mod montecarlo;
mod observability;
mod plot;
mod progress;
mod study;
mod team_bench;
mod values;

use values::{BallArg, DesignArg, PlantArg};

use clap::{Parser, Subcommand};
use colift::control::Softness;
use colift::model::Quantity;
use colift::report::output::{self, OutputDir, OutputError};
use colift::report::{
    fmt, metric_cells, run_columns, write_atomic, AtomicFile, CsvWriter, Metrics,
    MetricsAccumulator, StepTimes, Table, TimingStats,
};
use colift::scenario::{
    builtin, load_with, ControllerSpec, PlantKind, Prepared, Scenario, ScenarioError, ScenarioFile,
    WorkEstimate, WorkLimits,
};
use colift::study::SweepOptions;
use colift::Real;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "colift",
    version,
    about = "Drones that carry a load together: model, control, simulate"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print the study's model: A_sys, B_sys, the discrete matrices and the eigenvalues.
    Model {
        /// Sampling period of the discrete model, s.
        #[arg(long, default_value_t = 0.2, allow_negative_numbers = true)]
        ts: Real,
        /// Print the matrices as JSON at full precision.
        #[arg(long)]
        json: bool,
    },
    /// Design the LQR (Q = q I, R = r I) and print K, the closed-loop poles and the residual.
    Lqr {
        /// Sampling period, s.
        #[arg(long, default_value_t = 0.2, allow_negative_numbers = true)]
        ts: Real,
        /// State weight multiple of the identity.
        #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
        q: Real,
        /// Input weight multiple of the identity.
        #[arg(long, default_value_t = 0.004, allow_negative_numbers = true)]
        r: Real,
        /// Print K, P and the poles as JSON at full precision.
        #[arg(long)]
        json: bool,
    },
    /// Run a built-in scenario (fig3, fig4, fig5) or a scenario file: CSV per run, a JSON
    /// summary, a table.
    Simulate {
        /// Built-in name (fig3, fig4, fig5) or path of a scenario file (.toml).
        scenario: String,
        #[command(flatten)]
        setup: Setup,
        /// Output folder, a sub-folder per scenario [default: the file's `output`, or `out`].
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        softening: Softening,
        /// Run even when the work estimate is above the limits (steps, CSV size).
        #[arg(long)]
        allow_large: bool,
        /// Also write the runs as an animation: `animation.html` (self-contained) and `.gif`.
        #[arg(long)]
        animate: bool,
    },
    /// Re-draw the figure of a run folder (simulate's or reproduce's), over a time range,
    /// as PNG, SVG or PDF.
    Plot(plot::PlotArgs),
    /// Scenario files: print a built-in as a file, or check a file.
    Scenario {
        #[command(subcommand)]
        action: ScenarioAction,
    },
    /// Softening sensitivity: fig3 and fig5 MPC over L1 weights and hard bounds.
    SweepSlack {
        #[command(flatten)]
        setup: Setup,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Run fig3, fig4 and fig5 on the exact nonlinear plant with controllers designed on the
    /// study's model and on the exact model, beside the study's own set-up; check every claim.
    Compare {
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// The study's report from one command: fig3, fig4, fig5 and Table II on the study's
    /// model and on the exact plant, figures, REPORT.md and summary.json.
    Reproduce {
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Repetitions of the timing runs.
        #[arg(long, default_value_t = 20)]
        repeat: usize,
        /// Also write every experiment as an animation in `animations/` (HTML and GIF).
        #[arg(long)]
        animate: bool,
    },
    /// QP files: a problem saved as JSON (`colift::qp::QpFile`, e.g. from one MPC step by
    /// `CondensedQp::to_problem`), replayed so that a bad step becomes a regression test.
    Qp {
        #[command(subcommand)]
        action: QpAction,
    },
    /// Monte Carlo campaign of a scenario with distributions (or a built-in campaign), or
    /// `merge` of its shards: per-sample table (CSV, Parquet), REPORT.md, report.json, figures.
    Montecarlo(montecarlo::MonteCarlo),
    /// Observability of a scenario's sensors (`[[sensor]]`): rank, unobservable directions
    /// named by state, Gramian condition, per drone, minimal sensor sets.
    Observability {
        /// Scenario file (or built-in name).
        scenario: String,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Distributed MPC against the centralized MPC: time per drone, messages, cost, by team size.
    TeamBench(team_bench::TeamBenchArgs),
    /// Time the controllers over the fig3 and fig5 loops (the study's Table II).
    Bench {
        /// Repetitions of each run.
        #[arg(long, default_value_t = 200)]
        repeat: usize,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
}

#[derive(Subcommand, Debug)]
enum QpAction {
    /// Solve a saved QP and print its status, iterations, objective, KKT residuals (from the
    /// primal solution) and the distance to the solution stored in the file, if any.
    Replay {
        /// The QP file (JSON).
        file: PathBuf,
        /// Print the result as JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand, Debug)]
enum ScenarioAction {
    /// List the built-in scenarios (fig3, fig4, fig5 and the team-N family).
    List,
    /// Print a built-in scenario (fig3, fig4, fig5, team-N) as a TOML file that runs identically.
    Show {
        /// Built-in name, or a scenario file.
        name: String,
    },
    /// Load a scenario file and build every controller, without running it.
    Check {
        /// The file.
        file: PathBuf,
        /// Accept a work estimate above the limits (steps, CSV size), as `simulate --allow-large`.
        #[arg(long)]
        allow_large: bool,
    },
}

/// Plant, design model and sampling period, overriding the scenario's.
#[derive(clap::Args, Debug, Clone, Copy)]
struct Setup {
    /// Plant that advances the state between samples [default: the scenario's, paper-linear].
    #[arg(long, value_enum)]
    plant: Option<PlantArg>,
    /// Model the controllers are designed on [default: the scenario's, paper].
    #[arg(long, value_enum)]
    design: Option<DesignArg>,
    /// Sampling period, s [default: the scenario's, 0.2].
    #[arg(long, allow_negative_numbers = true)]
    ts: Option<Real>,
    /// The ball of the nonlinear plants [default: the scenario's, sliding].
    #[arg(long, value_enum)]
    ball: Option<BallArg>,
}

impl Setup {
    /// The library's overrides.
    fn overrides(&self) -> SweepOptions {
        SweepOptions {
            plant: self.plant.map(Into::into),
            design: self.design.map(Into::into),
            ts: self.ts,
            ball: self.ball.map(Into::into),
        }
    }

    fn apply(&self, scenario: &mut Scenario) {
        self.overrides().apply(scenario);
    }
}

/// Softening of the MPC's ball bound, applied to every MPC run of a scenario.
#[derive(clap::Args, Debug, Clone, Copy, Default)]
struct Softening {
    /// L1 weight of the soft ball bound.
    #[arg(long, allow_negative_numbers = true)]
    slack_l1: Option<Real>,
    /// Quadratic weight of the soft ball bound.
    #[arg(long, allow_negative_numbers = true)]
    slack_quadratic: Option<Real>,
    /// Make the ball bound hard at this value, m (no slack; so no slack weight either).
    #[arg(long, allow_negative_numbers = true, conflicts_with_all = ["slack_l1", "slack_quadratic"])]
    hard_bound: Option<Real>,
    /// MPC horizon.
    #[arg(long, allow_negative_numbers = true)]
    horizon: Option<usize>,
    /// On steps with a predicted violation, also solve the hard problem to report whether it was feasible.
    #[arg(long)]
    check_feasibility: bool,
}

impl Softening {
    fn apply(&self, scenario: &mut Scenario) {
        for run in &mut scenario.runs {
            let ControllerSpec::Mpc(s) = &mut run.controller else {
                continue;
            };
            if let Some(n) = self.horizon {
                s.horizon = n;
            }
            s.check_hard_feasibility |= self.check_feasibility;
            for b in &mut s.state_bounds {
                if let Softness::Soft { l1, quadratic } = &mut b.softness {
                    *l1 = self.slack_l1.unwrap_or(*l1);
                    *quadratic = self.slack_quadratic.unwrap_or(*quadratic);
                }
                if let Some(h) = self.hard_bound {
                    (b.lower, b.upper, b.softness) = (-h, h, Softness::Hard);
                }
            }
        }
    }
}

/// A failure with the exit code it maps to.
#[derive(Debug)]
enum Failure {
    /// Bad input (exit 2).
    Input(anyhow::Error),
    /// Internal failure (exit 1).
    Internal(anyhow::Error),
}

impl From<ScenarioError> for Failure {
    fn from(e: ScenarioError) -> Self {
        Failure::Input(e.into())
    }
}

impl From<OutputError> for Failure {
    /// A bad location or a second writer is bad input; a failed write is internal.
    fn from(e: OutputError) -> Self {
        match e {
            OutputError::Io { .. } => Failure::Internal(e.into()),
            e => Failure::Input(e.into()),
        }
    }
}

/// Exit code of a run ended by a signal: `128 + signal`.
const SIGNAL_EXIT_BASE: i32 = 128;

/// On SIGINT or SIGTERM: remove this process's temporary files, staging folders and locks,
/// then exit `128 + signal` (130, 143). The handler runs on its own thread, so it may lock
/// and remove; it keeps the registry locked until the process is gone.
fn handle_signals() {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) else {
        return;
    };
    std::thread::spawn(move || {
        if let Some(signal) = signals.forever().next() {
            let _held = output::remove_registered();
            std::process::exit(SIGNAL_EXIT_BASE + signal);
        }
    });
}

/// An error and its causes, each printed once: a cause whose text its parent already shows
/// (a thiserror `{source}` in the message, or `#[error(transparent)]`) is skipped.
fn causes(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let c = cause.to_string();
        if text.contains(&c) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&c);
    }
    text
}

/// Entry point of the binary.
pub(crate) fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    handle_signals();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(e)) => {
            eprintln!("error: {}", causes(&e));
            ExitCode::from(2)
        }
        Err(Failure::Internal(e)) => {
            eprintln!("internal error: {}", causes(&e));
            ExitCode::from(1)
        }
    }
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Model { ts, json } => {
            check_range("--ts", ts, TS_RANGE, "s")?;
            linear::model(ts, json)
        }
        Command::Lqr { ts, q, r, json } => {
            check_range("--ts", ts, TS_RANGE, "s")?;
            check_range("--q", q, WEIGHT_RANGE, "")?;
            check_range("--r", r, WEIGHT_RANGE, "")?;
            linear::lqr(ts, q, r, json)
        }
        Command::Simulate {
            scenario,
            setup,
            out,
            softening,
            allow_large,
            animate,
        } => {
            setup.check()?;
            softening.check()?;
            let limits = WorkLimits::allowing_large(allow_large);
            let mut sc = scenario_by_name_or_file(&scenario, &limits)?;
            softening.check_applies(&sc)?;
            setup.apply(&mut sc);
            softening.apply(&mut sc);
            let out = out.unwrap_or_else(|| PathBuf::from(sc.output.as_deref().unwrap_or("out")));
            output::probe(&out)?;
            let prepared = sc
                .prepare(&limits)
                .map_err(|e| flag_error(e, &setup, &softening))?;
            simulate(&sc, prepared, &out, animate)
        }
        Command::Plot(args) => plot::plot(&args),
        Command::Scenario { action } => match action {
            ScenarioAction::List => {
                for name in colift::scenario::BUILTINS {
                    println!("{name}: {}", builtin(name)?.description);
                }
                println!("{}", colift::scenario::team::list_line());
                Ok(())
            }
            ScenarioAction::Show { name } => {
                // A built-in by name, or a file (written back whole, `[air]`/`[drag]` too).
                let sc = scenario_by_name_or_file(&name, &WorkLimits::default())?;
                print!("{}", ScenarioFile::from_scenario(&sc).to_toml_for_people());
                Ok(())
            }
            ScenarioAction::Check { file, allow_large } => {
                let limits = WorkLimits::allowing_large(allow_large);
                let sc = load_file(&file, &limits)?;
                let work = sc.check_work(&limits)?;
                println!(
                    "{}: scenario `{}`, {} runs, {} events, {} s on the {} plant: valid ({work})",
                    file.display(),
                    sc.name,
                    sc.runs.len(),
                    sc.events.len(),
                    fmt(sc.duration),
                    sc.plant.name()
                );
                Ok(())
            }
        },
        Command::SweepSlack { setup, out } => {
            setup.check()?;
            output::probe(&out)?;
            study::sweep_slack(&setup, &out)
        }
        Command::Compare { out } => {
            output::probe(&out)?;
            study::compare(&out)
        }
        Command::Reproduce {
            out,
            repeat,
            animate,
        } => {
            output::probe(&out)?;
            study::reproduce(&out, repeat.max(1), animate)
        }
        Command::Qp {
            action: QpAction::Replay { file, json },
        } => {
            let replay = colift::qp::replay(&file).map_err(input)?;
            if json {
                let text = serde_json::to_string_pretty(&replay).map_err(internal)?;
                println!("{text}");
            } else {
                print!("{replay}");
            }
            Ok(())
        }
        Command::Montecarlo(args) => montecarlo::run(args),
        Command::Observability { scenario, json } => observability::run(&scenario, json),
        Command::TeamBench(args) => team_bench::run(args),
        Command::Bench { repeat, out } => {
            output::probe(&out)?;
            study::bench(repeat.max(1), &out)
        }
    }
}

/// Sampling periods `--ts` accepts, s: from 10 us (a hundred thousand steps a second) to 2 s
/// (ten times the study's; beyond, the study's model is no longer controllable from samples
/// that far apart).
const TS_RANGE: (Real, Real) = (1e-5, 2.0);

/// Weights `--q` and `--r` accept (multiples of the identity): six decades either side of 1,
/// so `Q` and `R` stay within the range where the Riccati equation is well conditioned.
const WEIGHT_RANGE: (Real, Real) = (1e-6, 1e6);

/// `value` of `flag` within `[lo, hi]`, else bad input naming the flag, the value and the range.
fn check_range(flag: &str, value: Real, (lo, hi): (Real, Real), unit: &str) -> Result<(), Failure> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        return Ok(());
    }
    let unit = if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    };
    Err(input(anyhow::anyhow!(
        "`{flag}` = {value:?}: allowed from {lo:?} to {hi:?}{unit}"
    )))
}

/// A scenario file, with "is a directory" and "no such file" said as such.
fn load_file(path: &Path, limits: &WorkLimits) -> Result<Scenario, Failure> {
    if path.is_dir() {
        return Err(input(anyhow::anyhow!(
            "`{}` is a directory, not a scenario file",
            path.display()
        )));
    }
    load_with(path, limits).map_err(input)
}

/// A built-in scenario by name, or a scenario file by path (`*.toml`, anything with a path
/// separator, or any existing path), checked under `limits`.
fn scenario_by_name_or_file(arg: &str, limits: &WorkLimits) -> Result<Scenario, Failure> {
    let path = Path::new(arg);
    if arg.ends_with(".toml") || arg.contains(std::path::MAIN_SEPARATOR) || path.exists() {
        load_file(path, limits)
    } else {
        Ok(builtin(arg)?)
    }
}

impl Setup {
    /// `--ts` finite, above 0 and at most the top of [`TS_RANGE`]; a small one is bounded by
    /// the work limits instead (its estimate, and `--allow-large` to lift them).
    fn check(&self) -> Result<(), Failure> {
        match self.ts {
            Some(ts) if !(ts.is_finite() && ts > 0.0 && ts <= TS_RANGE.1) => Err(input(
                anyhow::anyhow!("`--ts` = {ts:?}: allowed above 0 up to {:?} s", TS_RANGE.1),
            )),
            _ => Ok(()),
        }
    }
}

impl Softening {
    /// `--hard-bound` positive and finite (a bound `|x| <= h`).
    fn check(&self) -> Result<(), Failure> {
        match self.hard_bound {
            Some(h) if !(h.is_finite() && h > 0.0) => Err(input(anyhow::anyhow!(
                "`--hard-bound` = {h:?}: the bound |x| <= h needs a finite h > 0, m"
            ))),
            _ => Ok(()),
        }
    }

    /// The MPC options given, by flag.
    fn given(&self) -> Vec<&'static str> {
        let mut v = vec![];
        if self.horizon.is_some() {
            v.push("--horizon");
        }
        if self.slack_l1.is_some() {
            v.push("--slack-l1");
        }
        if self.slack_quadratic.is_some() {
            v.push("--slack-quadratic");
        }
        if self.hard_bound.is_some() {
            v.push("--hard-bound");
        }
        if self.check_feasibility {
            v.push("--check-feasibility");
        }
        v
    }

    /// Every MPC option given applies to something in `sc`: an MPC run for all of them, a
    /// soft state bound for the slack weights, a state bound for `--hard-bound`; otherwise
    /// the option would be ignored, so it is refused, naming it and the scenario.
    fn check_applies(&self, sc: &Scenario) -> Result<(), Failure> {
        let mpcs: Vec<_> = sc
            .runs
            .iter()
            .filter_map(|r| match &r.controller {
                ControllerSpec::Mpc(s) => Some(s),
                ControllerSpec::Lqr { .. }
                | ControllerSpec::SparseMpc(_)
                | ControllerSpec::Dmpc(_) => None,
            })
            .collect();
        let refuse = |flag: &str, why: String| {
            Err(input(anyhow::anyhow!(
                "`{flag}` does not apply to scenario `{}`: {why}",
                sc.name
            )))
        };
        if let Some(flag) = self.given().first() {
            if mpcs.is_empty() {
                let labels: Vec<&str> = sc.runs.iter().map(|r| r.label.as_str()).collect();
                return refuse(
                    flag,
                    format!(
                        "it has no MPC run (its runs {} are LQR), so the option would be ignored",
                        labels.join(", ")
                    ),
                );
            }
        }
        let soft = mpcs.iter().any(|s| {
            s.state_bounds
                .iter()
                .any(|b| matches!(b.softness, Softness::Soft { .. }))
        });
        for (flag, given) in [
            ("--slack-l1", self.slack_l1.is_some()),
            ("--slack-quadratic", self.slack_quadratic.is_some()),
        ] {
            if given && !soft {
                return refuse(
                    flag,
                    "its MPC runs have no soft state bound, so the weight would be ignored".into(),
                );
            }
        }
        if self.hard_bound.is_some() && mpcs.iter().all(|s| s.state_bounds.is_empty()) {
            return refuse(
                "--hard-bound",
                "its MPC runs bound no state, so there is no bound to make hard".into(),
            );
        }
        Ok(())
    }
}

/// The command-line flag that set a scenario key, if one was given: an error after the
/// flags were applied names the flag (`--ts`), not the file key (`ts`).
fn flag_of(key: &str, setup: &Setup, softening: &Softening) -> Option<(&'static str, String)> {
    let shown = |v: Option<Real>| v.map(|v| v.to_string());
    match key {
        "ts" | "duration" => shown(setup.ts).map(|v| ("--ts", v)),
        "plant" => setup
            .plant
            .map(|p| ("--plant", PlantKind::from(p).name().into())),
        "design" => setup
            .design
            .map(|d| ("--design", format!("{d:?}").to_lowercase())),
        "ball" => setup
            .ball
            .map(|b| ("--ball", format!("{b:?}").to_lowercase())),
        _ if key.ends_with(".controller.horizon") => {
            softening.horizon.map(|n| ("--horizon", n.to_string()))
        }
        _ if key.contains(".controller.state_bounds") && key.ends_with(".l1") => {
            shown(softening.slack_l1).map(|v| ("--slack-l1", v))
        }
        _ if key.contains(".controller.state_bounds") && key.ends_with(".quadratic") => {
            shown(softening.slack_quadratic).map(|v| ("--slack-quadratic", v))
        }
        _ if key.contains(".controller.state_bounds") => {
            shown(softening.hard_bound).map(|v| ("--hard-bound", v))
        }
        _ => None,
    }
}

/// A scenario error after the flags were applied, naming the flag that caused it.
fn flag_error(e: ScenarioError, setup: &Setup, softening: &Softening) -> Failure {
    let keys = e.key_paths();
    let Some((key, (flag, value))) = keys
        .iter()
        .find_map(|k| flag_of(k, setup, softening).map(|f| (k, f)))
    else {
        return e.into();
    };
    // The file key the flag sets (`duration` is blamed with `ts`: the flag is `--ts`).
    let key = match flag {
        "--ts" | "--plant" | "--design" | "--ball" => &flag[2..],
        _ => key.as_str(),
    };
    let message = e
        .to_string()
        .replace(&format!("`{key}`"), &format!("`{flag}`"));
    if message.contains(&format!("`{flag}`")) {
        input(anyhow::anyhow!("{message}"))
    } else {
        input(anyhow::anyhow!("`{flag}` = {value}: {message}"))
    }
}

fn input<E: Into<anyhow::Error>>(e: E) -> Failure {
    Failure::Input(e.into())
}

/// One run's figures in the JSON summary.
#[derive(Serialize)]
struct RunSummary<'a> {
    label: &'a str,
    csv: String,
    metrics: Metrics,
    /// What the plant changed to make states consistent.
    notes: Vec<colift::sim::Note>,
    /// Why the run stopped early, if it did.
    stopped: Option<colift::sim::StopReason>,
    /// Steps whose problem with every soft bound made hard was infeasible, of those that
    /// checked it (`--check-feasibility`, `check_hard_feasibility`); absent when none did.
    #[serde(skip_serializing_if = "Option::is_none")]
    hard_infeasible_steps: Option<usize>,
    /// Cable tensions (multibody plants): each cable's minimum, and where one would push.
    #[serde(skip_serializing_if = "Option::is_none")]
    tension: Option<colift::sim::TensionSummary>,
    /// What the controller did over the run (a distributed MPC's rounds, messages, losses
    /// and fallbacks); absent for the others.
    #[serde(skip_serializing_if = "Option::is_none")]
    controller_outcome: Option<String>,
    /// Machine-dependent: excluded from golden comparisons.
    timing: TimingStats,
}

#[derive(Serialize)]
struct Summary<'a> {
    scenario: &'a Scenario,
    /// The work estimated before the run.
    work: WorkEstimate,
    runs: Vec<RunSummary<'a>>,
}

/// Counts the steps whose hard problem was infeasible, when steps checked it.
#[derive(Default)]
struct HardFeasibility {
    checked: usize,
    infeasible: usize,
}

impl colift::sim::Observer for HardFeasibility {
    fn sample(&mut self, step: &colift::sim::Step<'_>) {
        if let Some(feasible) = step.info.hard_feasible {
            self.checked += 1;
            self.infeasible += usize::from(!feasible);
        }
    }
}

/// The ball bounds of a scenario in words: the beam's `|x| <= L` and every MPC bound on `x`.
fn ball_bounds(scenario: &Scenario) -> String {
    let x = scenario.layout().position(Quantity::BallPosition);
    let mut mpc: Vec<String> = vec![];
    for run in &scenario.runs {
        if let ControllerSpec::Mpc(s) = &run.controller {
            for b in s.state_bounds.iter().filter(|b| b.index == x) {
                let kind = match b.softness {
                    Softness::Hard => "hard",
                    Softness::Soft { .. } => "soft",
                };
                let text = if b.lower == -b.upper {
                    format!("|x| <= {} m {kind}", fmt(b.upper))
                } else {
                    format!("x in [{}, {}] m {kind}", fmt(b.lower), fmt(b.upper))
                };
                if !mpc.contains(&text) {
                    mpc.push(text);
                }
            }
        }
    }
    let beam = format!("beam |x| <= {} m", fmt(scenario.params.half_length));
    if mpc.is_empty() {
        beam
    } else {
        format!("{beam}, MPC bound {}", mpc.join(" / "))
    }
}

/// Runs every run of a scenario, streaming each trajectory to its CSV file (memory does
/// not grow with the duration: CSV, metrics and step times are observers). The scenario's
/// folder is built beside its place and renamed into place at the end ([`OutputDir`]), so it
/// appears whole or not at all.
fn simulate(
    scenario: &Scenario,
    prepared: Prepared,
    out: &Path,
    animate: bool,
) -> Result<(), Failure> {
    let Prepared {
        mut controllers,
        work,
    } = prepared;
    let layout = scenario.layout();
    let folder = OutputDir::begin(&out.join(&scenario.name))?;
    for note in folder.notes() {
        eprintln!("note: {note}");
    }
    let dir = folder.path().to_path_buf();
    let checks_feasibility = scenario
        .runs
        .iter()
        .any(|r| matches!(&r.controller, ControllerSpec::Mpc(s) if s.check_hard_feasibility));
    let mut columns: Vec<String> = std::iter::once("run".to_string())
        .chain(run_columns(layout.n_drones))
        .collect();
    columns.push("unsolved".into());
    if checks_feasibility {
        columns.push("hard infeasible".into());
    }
    let mut table = Table::new(columns);
    let mut runs = vec![];
    let mut messages = vec![];
    let steps = colift::sim::step_count(scenario.duration, scenario.ts) as u64;
    let mut bar = progress::StepProgress::new(steps * scenario.runs.len() as u64, &scenario.name);
    let mut recorded = animate::Recorded::new(animate);
    for (spec, controller) in scenario.runs.iter().zip(&mut controllers) {
        let label = spec.label.as_str();
        bar.run(label);
        let csv_name = format!("{label}.csv");
        let file = AtomicFile::create(&dir.join(&csv_name)).map_err(internal)?;
        let tensions = colift::report::TensionColumns::columns_of(scenario)?;
        let estimated = scenario.run_index(label).map_or(Ok(false), |i| {
            scenario.run_estimator(i).map(|k| k.in_the_loop())
        })?;
        let mut csv = match estimated {
            true => CsvWriter::with_estimates(file, layout, scenario.ts, tensions),
            false => CsvWriter::with_columns(file, layout, scenario.ts, tensions),
        }
        .map_err(internal)?;
        let mut metrics = MetricsAccumulator::new(layout, &scenario.input_bounds);
        let mut timing = StepTimes::new();
        let mut hard = HardFeasibility::default();
        let mut tension = scenario.tension_watch()?;
        let mut readings = observability::measurement_log(scenario, &dir, label)?;
        let mut recorder = recorded.recorder();
        let mut traffic = colift::sim::TrafficWatch::default();
        let mut observers: Vec<&mut dyn colift::sim::Observer> = vec![
            &mut traffic,
            &mut csv,
            &mut metrics,
            &mut timing,
            &mut hard,
            &mut bar,
            &mut recorder,
        ];
        observers.extend(
            tension
                .as_mut()
                .map(|t| t as &mut dyn colift::sim::Observer),
        );
        observers.extend(
            readings
                .as_mut()
                .map(|t| t as &mut dyn colift::sim::Observer),
        );
        let run = scenario.run_observed(controller.as_mut(), &mut observers)?;
        if let Some(r) = readings {
            r.into_inner()
                .map_err(internal)?
                .commit()
                .map_err(internal)?;
        }
        let tension = tension.map(|t| t.into_summary());
        messages.extend(colift_tension_lines(label, tension.as_ref()));
        messages.extend(traffic.per_sample().map(|(m, b)| {
            format!("consensus ({label}): {m} messages and {b} bytes per sample between the drones")
        }));
        csv.into_inner()
            .map_err(internal)?
            .commit()
            .map_err(internal)?;
        let m = metrics.finish(&run);
        let mut cells: Vec<String> = std::iter::once(label.to_string())
            .chain(metric_cells(&m))
            .collect();
        cells.push(m.unsolved_steps.to_string());
        if checks_feasibility {
            cells.push(if hard.checked > 0 {
                format!("{} of {}", hard.infeasible, hard.checked)
            } else {
                "-".into()
            });
        }
        table.row(cells);
        messages.extend(run.notes.iter().map(|n| format!("note ({label}): {n}")));
        let controller_outcome = controller.outcome();
        messages.extend(
            controller_outcome
                .iter()
                .map(|o| format!("outcome ({label}): {o}")),
        );
        if let Some(why) = &run.stopped {
            messages.push(format!(
                "stopped ({label}): {why}; {csv_name} holds the steps before"
            ));
        }
        recorded.keep(label, &run, recorder);
        runs.push(RunSummary {
            label,
            csv: csv_name,
            metrics: m,
            notes: run.notes.clone(),
            stopped: run.stopped.clone(),
            hard_infeasible_steps: (hard.checked > 0).then_some(hard.infeasible),
            tension,
            controller_outcome,
            timing: timing.stats(),
        });
    }
    bar.finish();
    write_json(
        &dir.join("summary.json"),
        &Summary {
            scenario,
            work,
            runs,
        },
    )?;
    // The figure, from the files just written (as `colift plot` draws it).
    plot::simulate_figure(&dir)?;
    let animation = recorded.write(scenario, &dir)?;
    folder.commit()?;
    println!(
        "{}: {}\nplant: {}, design model: {:?}, Ts = {} s; bounds F in [{}, {}] N, {}\nwork: {work}\n",
        scenario.name,
        scenario.description,
        scenario.plant.name(),
        scenario.design,
        fmt(scenario.ts),
        fmt(scenario.input_bounds.lower[0]),
        fmt(scenario.input_bounds.upper[0]),
        ball_bounds(scenario)
    );
    print!("{table}");
    for m in &messages {
        println!("{m}");
    }
    if let Some(w) = animation {
        println!("{}", animate::describe(&w, &out.join(&scenario.name)));
    }
    println!("\nwrote {}", out.join(&scenario.name).display());
    Ok(())
}

/// The tension lines of a run: its least tension, and every interval a cable would push.
fn colift_tension_lines(label: &str, t: Option<&colift::sim::TensionSummary>) -> Vec<String> {
    let Some(t) = t else { return vec![] };
    let mut lines: Vec<String> = t
        .least()
        .map(|p| {
            format!(
                "tension ({label}): least {:.4} N (cable {} at t = {:.3} s)",
                p.value, p.cable, p.t
            )
        })
        .into_iter()
        .collect();
    lines.extend(t.pushes.iter().map(|p| format!("warning ({label}): {p}")));
    lines
}

fn internal<E: Into<anyhow::Error>>(e: E) -> Failure {
    Failure::Internal(e.into())
}

/// Writes `value` as pretty JSON, atomically.
fn write_json(path: &Path, value: &impl Serialize) -> Result<(), Failure> {
    let json = serde_json::to_string_pretty(value).map_err(internal)?;
    write_atomic(path, json.as_bytes()).map_err(internal)
}
