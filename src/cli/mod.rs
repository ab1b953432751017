//! The `colift` command line: `reproduce`, `simulate`, `compare`, `scenario`, `sweep-slack`,
//! `bench`, `model`, `lqr`.
//!
//! Exit codes: 0 success, 2 bad input, 1 internal failure.

mod study;
mod values;

use values::{BallArg, DesignArg, PlantArg};

use clap::{Parser, Subcommand};
use colift::control::dlqr;
use colift::control::Softness;
use colift::lti::c2d;
use colift::model::{paper_linear, StateLayout, Params};
use colift::report::{
    fmt, metric_cells, run_columns, write_atomic, AtomicFile, CsvWriter, Metrics,
    MetricsAccumulator, StepTimes, Table, TimingStats,
};
use colift::scenario::{builtin, load, ControllerSpec, Scenario, ScenarioError, ScenarioFile};
use colift::study::SweepOptions;
use colift::Real;
use nalgebra::{Complex, DMatrix};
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
        #[arg(long, default_value_t = 0.2)]
        ts: Real,
    },
    /// Design the LQR (Q = q I, R = r I) and print K, the closed-loop poles and the residual.
    Lqr {
        /// Sampling period, s.
        #[arg(long, default_value_t = 0.2)]
        ts: Real,
        /// State weight multiple of the identity.
        #[arg(long, default_value_t = 1.0)]
        q: Real,
        /// Input weight multiple of the identity.
        #[arg(long, default_value_t = 0.004)]
        r: Real,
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
    },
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
    },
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
enum ScenarioAction {
    /// Print a built-in scenario (fig3, fig4, fig5) as a TOML file that runs identically.
    Show {
        /// Built-in name.
        name: String,
    },
    /// Load a scenario file and build every controller, without running it.
    Check {
        /// The file.
        file: PathBuf,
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
    #[arg(long)]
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
#[derive(clap::Args, Debug, Clone, Copy)]
struct Softening {
    /// L1 weight of the soft ball bound.
    #[arg(long)]
    slack_l1: Option<Real>,
    /// Quadratic weight of the soft ball bound.
    #[arg(long)]
    slack_quadratic: Option<Real>,
    /// Make the ball bound hard at this value, m (no slack).
    #[arg(long)]
    hard_bound: Option<Real>,
    /// MPC horizon.
    #[arg(long)]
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
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
        Err(Failure::Internal(e)) => {
            eprintln!("internal error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Model { ts } => model(ts),
        Command::Lqr { ts, q, r } => lqr(ts, q, r),
        Command::Simulate {
            scenario,
            setup,
            out,
            softening,
        } => {
            let mut sc = scenario_by_name_or_file(&scenario)?;
            setup.apply(&mut sc);
            softening.apply(&mut sc);
            let out = out.unwrap_or_else(|| PathBuf::from(sc.output.as_deref().unwrap_or("out")));
            simulate(&sc, &out)
        }
        Command::Scenario { action } => match action {
            ScenarioAction::Show { name } => {
                print!(
                    "{}",
                    ScenarioFile::from_scenario(&builtin(&name)?).to_toml()
                );
                Ok(())
            }
            ScenarioAction::Check { file } => {
                let sc = load(&file).map_err(input)?;
                println!(
                    "{}: scenario `{}`, {} runs, {} events, {} s on the {} plant: valid",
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
        Command::SweepSlack { setup, out } => study::sweep_slack(&setup.overrides(), &out),
        Command::Compare { out } => study::compare(&out),
        Command::Reproduce { out, repeat } => study::reproduce(&out, repeat.max(1)),
        Command::Bench { repeat, out } => study::bench(repeat.max(1), &out),
    }
}

/// A built-in scenario by name, or a scenario file by path (`*.toml`, or any existing file).
fn scenario_by_name_or_file(arg: &str) -> Result<Scenario, Failure> {
    let path = Path::new(arg);
    if arg.ends_with(".toml") || path.is_file() {
        load(path).map_err(input)
    } else {
        Ok(builtin(arg)?)
    }
}

fn input<E: Into<anyhow::Error>>(e: E) -> Failure {
    Failure::Input(e.into())
}

fn matrix(name: &str, m: &DMatrix<Real>) -> String {
    let mut s = format!("{name} ({}x{}):\n", m.nrows(), m.ncols());
    for row in m.row_iter() {
        let cells: Vec<String> = row.iter().map(|v| format!("{v:>11.5}")).collect();
        s.push_str(&format!("  {}\n", cells.join(" ")));
    }
    s
}

fn complex(c: &Complex<Real>) -> String {
    format!(
        "{:>10.6} {} {:.6}i   |.| = {:.6}",
        c.re,
        if c.im < 0.0 { '-' } else { '+' },
        c.im.abs(),
        c.norm()
    )
}

fn model(ts: Real) -> Result<(), Failure> {
    let sys = paper_linear(&Params::study()).map_err(input)?;
    let d = c2d(&sys, ts).map_err(input)?;
    let names = StateLayout::new(2).state_names();
    println!(
        "The study's linear model (Table I parameters), state order [{}], U = [F1, F2]\n",
        names.join(", ")
    );
    print!("{}\n{}", matrix("A_sys", &sys.a), matrix("B_sys", &sys.b));
    println!("\nZOH at Ts = {ts} s:");
    print!("{}\n{}", matrix("A_d", &d.a), matrix("B_d", &d.b));
    println!("\nEigenvalues of A_sys:");
    sys.poles()
        .iter()
        .for_each(|p| println!("  {}", complex(p)));
    println!("Eigenvalues of A_d:");
    d.poles().iter().for_each(|p| println!("  {}", complex(p)));
    println!(
        "Controllability rank: {} of {}",
        sys.controllability_rank(),
        sys.a.nrows()
    );
    Ok(())
}

fn lqr(ts: Real, q: Real, r: Real) -> Result<(), Failure> {
    let d = c2d(&paper_linear(&Params::study()).map_err(input)?, ts).map_err(input)?;
    let lqr = dlqr(
        &d,
        &(DMatrix::identity(10, 10) * q),
        &(DMatrix::identity(2, 2) * r),
    )
    .map_err(input)?;
    println!("Discrete LQR on the study's model, Ts = {ts} s, Q = {q} I, R = {r} I\n");
    print!("{}", matrix("K", &lqr.k));
    println!("\nClosed-loop poles (eig(A_d - B_d K)):");
    lqr.closed_loop_poles
        .iter()
        .for_each(|p| println!("  {}", complex(p)));
    println!(
        "\nRiccati residual (relative): {:.3e} after {} doubling steps",
        lqr.residual, lqr.iterations
    );
    Ok(())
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
    /// Machine-dependent: excluded from golden comparisons.
    timing: TimingStats,
}

#[derive(Serialize)]
struct Summary<'a> {
    scenario: &'a Scenario,
    runs: Vec<RunSummary<'a>>,
}

/// Runs every run of a scenario, streaming each trajectory to its CSV file (memory does
/// not grow with the duration: CSV, metrics and step times are observers).
fn simulate(scenario: &Scenario, out: &Path) -> Result<(), Failure> {
    let mut controllers = scenario.controllers()?;
    let layout = scenario.layout();
    let dir = out.join(&scenario.name);
    let mut table =
        Table::new(std::iter::once("run".to_string()).chain(run_columns(layout.n_drones)));
    let mut runs = vec![];
    let mut messages = vec![];
    for (spec, controller) in scenario.runs.iter().zip(&mut controllers) {
        let label = spec.label.as_str();
        let csv_name = format!("{label}.csv");
        let file = AtomicFile::create(&dir.join(&csv_name)).map_err(internal)?;
        let mut csv = CsvWriter::new(file, layout, scenario.ts).map_err(internal)?;
        let mut metrics = MetricsAccumulator::new(layout, &scenario.input_bounds);
        let mut timing = StepTimes::new();
        let run = scenario.run_observed(
            controller.as_mut(),
            &mut [&mut csv, &mut metrics, &mut timing],
        )?;
        csv.into_inner()
            .map_err(internal)?
            .commit()
            .map_err(internal)?;
        let m = metrics.finish(&run);
        table.row(std::iter::once(label.to_string()).chain(metric_cells(&m)));
        messages.extend(run.notes.iter().map(|n| format!("note ({label}): {n}")));
        if let Some(why) = &run.stopped {
            messages.push(format!(
                "stopped ({label}): {why}; {csv_name} holds the steps before"
            ));
        }
        runs.push(RunSummary {
            label,
            csv: csv_name,
            metrics: m,
            notes: run.notes.clone(),
            stopped: run.stopped.clone(),
            timing: timing.stats(),
        });
    }
    write_json(&dir.join("summary.json"), &Summary { scenario, runs })?;
    println!(
        "{}: {}\nplant: {}, design model: {:?}, Ts = {} s; bounds F in [{}, {}] N, |x| <= {} m\n",
        scenario.name,
        scenario.description,
        scenario.plant.name(),
        scenario.design,
        fmt(scenario.ts),
        fmt(scenario.input_bounds.lower[0]),
        fmt(scenario.input_bounds.upper[0]),
        fmt(scenario.params.half_length)
    );
    print!("{table}");
    for m in &messages {
        println!("{m}");
    }
    println!("\nwrote {}", dir.display());
    Ok(())
}

fn internal<E: Into<anyhow::Error>>(e: E) -> Failure {
    Failure::Internal(e.into())
}

/// Writes `value` as pretty JSON, atomically.
fn write_json(path: &Path, value: &impl Serialize) -> Result<(), Failure> {
    let json = serde_json::to_string_pretty(value).map_err(internal)?;
    write_atomic(path, json.as_bytes()).map_err(internal)
}
