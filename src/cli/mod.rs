//! The `colift` command line: `model`, `lqr`, `simulate`.
//!
//! Exit codes: 0 success, 2 bad input, 1 internal failure.

use crate::control::dlqr;
use crate::lti::c2d;
use crate::model::{paper_linear, Layout, Params};
use crate::report::{fmt, run_csv, write_atomic, Metrics, Table, TimingStats};
use crate::scenario::{builtin, PlantKind, Scenario, ScenarioError};
use crate::Real;
use clap::{Parser, Subcommand};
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
    /// Run a built-in scenario (fig3, fig4, fig5): CSV per run, a JSON summary, a table.
    Simulate {
        /// Scenario name.
        scenario: String,
        /// Plant that advances the state between samples.
        #[arg(long, value_enum, default_value_t = PlantKind::Continuous)]
        plant: PlantKind,
        /// Override the sampling period, s.
        #[arg(long)]
        ts: Option<Real>,
        /// Output folder (a sub-folder per scenario is created).
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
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
pub fn main() -> ExitCode {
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
            plant,
            ts,
            out,
        } => simulate(&builtin(&scenario)?, plant, ts, &out),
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
    let names = Layout::new(2).state_names();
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
    /// Machine-dependent: excluded from golden comparisons.
    timing: TimingStats,
}

#[derive(Serialize)]
struct Summary<'a> {
    scenario: &'a Scenario,
    plant: PlantKind,
    ts: Real,
    runs: Vec<RunSummary<'a>>,
}

fn opt(v: Option<Real>, digits: usize) -> String {
    v.map_or("-".into(), |t| format!("{t:.digits$}"))
}

fn simulate(
    scenario: &Scenario,
    plant: PlantKind,
    ts: Option<Real>,
    out: &Path,
) -> Result<(), Failure> {
    let results = scenario.execute(plant, ts)?;
    let layout = scenario.layout();
    let dir = out.join(&scenario.name);
    let mut table = Table::new([
        "run",
        "1st fall s",
        "falls",
        "peak|x| m",
        "at s",
        "F1 min",
        "F1 max",
        "F2 min",
        "F2 max",
        "F out",
        "track err m",
    ]);
    let mut runs = vec![];
    for (label, run) in &results {
        let csv_name = format!("{label}.csv");
        write_atomic(&dir.join(&csv_name), run_csv(layout, run).as_bytes())
            .map_err(|e| Failure::Internal(e.into()))?;
        let m = Metrics::of(run, layout, &scenario.input_bounds);
        let mut cells = vec![
            label.clone(),
            opt(m.first_crossing, 2),
            m.crossings.len().to_string(),
            format!("{:.3}", m.peak_ball.value),
            format!("{:.2}", m.peak_ball.t),
        ];
        for r in &m.input_range {
            cells.extend([format!("{:.1}", r[0]), format!("{:.1}", r[1])]);
        }
        cells.push(if m.input_bounds_exceeded { "yes" } else { "no" }.into());
        cells.push(format!("{:.2e}", m.final_tracking_error));
        table.row(cells);
        let ns: Vec<u64> = run.samples.iter().map(|s| s.step_ns).collect();
        runs.push(RunSummary {
            label,
            csv: csv_name,
            metrics: m,
            timing: TimingStats::from_ns(&ns),
        });
    }
    let summary = Summary {
        scenario,
        plant,
        ts: ts.unwrap_or(scenario.ts),
        runs,
    };
    let json = serde_json::to_string_pretty(&summary).map_err(|e| Failure::Internal(e.into()))?;
    write_atomic(&dir.join("summary.json"), json.as_bytes())
        .map_err(|e| Failure::Internal(e.into()))?;
    println!(
        "{}: {}\nplant: {:?}, Ts = {} s; bounds F in [{}, {}] N, |x| <= {} m\n",
        scenario.name,
        scenario.description,
        plant,
        fmt(summary.ts),
        fmt(scenario.input_bounds.lower[0]),
        fmt(scenario.input_bounds.upper[0]),
        fmt(scenario.params.half_length)
    );
    print!("{table}");
    println!("\nwrote {}", dir.display());
    Ok(())
}
