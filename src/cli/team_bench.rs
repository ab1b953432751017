//! `colift team-bench [--quick] [--teams ..] [--horizons ..] [--schemes ..] [--iterations ..]
//! [--duration S] [--max-central-inputs K] [--max-sparse-drones M] [--case-seconds S]
//! [--out DIR]` and `colift team-bench --replot DIR`: the distributed MPC against the
//! centralized dense and sparse MPC, over team sizes, horizons, schemes and iteration counts.
//!
//! Each case runs the built-in `team-N` (`colift::scenario::team`: the load scaled with the
//! team, the exact plant, the ball set to `L/2` at 2 s, drone 1 dropped 0.5 m at 8 s) over
//! its first `duration` seconds: the centralized dense MPC ([`Mpc`]) and sparse MPC
//! ([`SparseMpc`], Riccati interior point) first, then every scheme at 1, 3, 10 iterations
//! and to convergence (tolerance 1e-6 N, at most 200 rounds). Every controller solves the
//! same problem: `Q = I`, `R = 0.004 I`, the ball bound `|x| <= L` soft by the smooth
//! penalty `rho_b max(0, |x| - L)^2` (`rho_b = 1000`), no terminal weight.
//!
//! Limits, so that the full run ends: the dense centralized MPC is skipped when its
//! condensed QP has more than `--max-central-inputs` variables (`M N`; its prediction matrix
//! is `(4M + 2) N x M N`), the sparse one above `--max-sparse-drones` drones (its Newton
//! step is `O(N nx^3)`, `nx = 4M + 2`), and a scheme's larger iteration counts are skipped
//! for a team and horizon once one of its runs took longer than `--case-seconds`; the table
//! says which and why. The cost ratio is against the dense MPC's closed loop, or the
//! sparse one's where the dense did not run (the `reference` column); empty without either.
//! Per-drone compute time per sample is each agent's own work (its local QP, its products,
//! its sums; waiting excluded) in the synchronous scheduler; the team's total is their sum;
//! a centralized controller's "per-drone" time is its whole step (one computer).
//! The closed-loop cost is `sum_k e_k' Q e_k + u_k' R u_k` over the run.
//!
//! For instruction counts (a shared machine's times are noisy) run one scheme over a few
//! samples under callgrind, counting only `Dmpc::step` (`benches/team_callgrind.sh`).
//!
//! The figure `team-bench.svg` / `.png` (colift's figure layer: [`Painting`],
//! [`write_painting`]): per-drone median time against team size, log-log, one panel per
//! horizon, one line per controller and iteration count; `--replot DIR` draws it again from
//! `DIR/team-bench.json` (several folders merged: a grid run in parts).

use super::{input, internal, Failure};
use colift::control::distributed::{Dmpc, DmpcSettings, Prediction, Scheme};
use colift::control::{
    Controller, Mpc, MpcSettings, Softness, SparseMpc, StateBound, StepInfo, Terminal,
};
use colift::model::{Quantity, StateLayout, MAX_DRONES};
use colift::report::output::{self, OutputDir};
use colift::report::{write_atomic, write_painting, Format, Painting, PlotError, Table};
use colift::scenario::team::TeamSpec;
use colift::Real;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The controllers `--schemes` may name.
const CONTROLLERS: [&str; 5] = [
    "central-dense",
    "central-sparse",
    "jacobi",
    "admm",
    "noncooperative",
];

/// Arguments of `colift team-bench`.
#[derive(clap::Args, Debug)]
pub struct TeamBenchArgs {
    /// A quick run for tests: 2 and 4 drones, horizon 12, 1 and 3 iterations, 10 s.
    #[arg(long)]
    quick: bool,
    /// Team sizes (default 2, 4, 8, 16, 32, 64).
    #[arg(long, value_delimiter = ',')]
    teams: Option<Vec<usize>>,
    /// Horizons (default 12, 50).
    #[arg(long, value_delimiter = ',')]
    horizons: Option<Vec<usize>>,
    /// Controllers (default all): central-dense, central-sparse, jacobi, admm,
    /// noncooperative.
    #[arg(long, value_delimiter = ',')]
    schemes: Option<Vec<String>>,
    /// Iteration counts of the distributed schemes (default 1, 3, 10, conv; `conv`: to the
    /// tolerance 1e-6 N, at most 200 rounds).
    #[arg(long, value_delimiter = ',')]
    iterations: Option<Vec<String>>,
    /// Predictions of the distributed schemes (default auto): auto, dense, channel. The
    /// `prediction` column says which ran (`auto`'s choice); the figure draws a scheme on the
    /// channel as `<scheme>-channel`; `channel` where it does not apply is a skipped case.
    #[arg(long, value_delimiter = ',')]
    predictions: Option<Vec<String>>,
    /// Simulated seconds of each run (default 10: both disturbances).
    #[arg(long)]
    duration: Option<Real>,
    /// Largest dense centralized QP, in condensed inputs `M N`.
    #[arg(long, default_value_t = 1600)]
    max_central_inputs: usize,
    /// Largest team the sparse centralized MPC runs on.
    #[arg(long, default_value_t = 16)]
    max_sparse_drones: usize,
    /// Wall-clock seconds after which a scheme's larger iteration counts are skipped.
    #[arg(long, default_value_t = 120.0)]
    case_seconds: Real,
    /// Write the table, CSV, JSON and figure again from DIR/team-bench.json (several
    /// folders: their cases together, in order) into `--out`; nothing is run.
    #[arg(long, value_name = "DIR", value_delimiter = ',')]
    replot: Option<Vec<PathBuf>>,
    /// Output folder (team-bench.csv, team-bench.json, team-bench.svg, team-bench.png).
    #[arg(long, default_value = "out/team-bench")]
    out: PathBuf,
}

/// A number that JSON holds as `null` when not a number (a skipped case's times).
fn nan_from_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Real, D::Error> {
    Ok(Option::<Real>::deserialize(d)?.unwrap_or(Real::NAN))
}

/// One case's figures.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Case {
    drones: usize,
    horizon: usize,
    controller: String,
    /// The distributed schemes' prediction, `dense` or `channel` (empty: centralized, or
    /// a table written before the setting).
    #[serde(default)]
    prediction: String,
    iterations: String,
    #[serde(deserialize_with = "nan_from_null")]
    per_drone_median_us: Real,
    #[serde(deserialize_with = "nan_from_null")]
    per_drone_p99_us: Real,
    #[serde(deserialize_with = "nan_from_null")]
    per_drone_max_us: Real,
    #[serde(deserialize_with = "nan_from_null")]
    team_total_median_us: Real,
    #[serde(deserialize_with = "nan_from_null")]
    messages_per_sample: Real,
    #[serde(deserialize_with = "nan_from_null")]
    bytes_per_sample: Real,
    #[serde(deserialize_with = "nan_from_null")]
    mean_rounds: Real,
    #[serde(deserialize_with = "nan_from_null")]
    cost: Real,
    #[serde(deserialize_with = "nan_from_null")]
    cost_vs_central: Real,
    /// The centralized run the cost is relative to (empty: none ran).
    #[serde(default)]
    reference: String,
    falls: usize,
    ball_on_beam: bool,
    /// Why a case was skipped (empty when it ran).
    note: String,
}

impl Case {
    /// The figure's series: the controller, `-channel` appended on the channel prediction.
    fn series(&self) -> String {
        if self.prediction == "channel" {
            format!("{}-channel", self.controller)
        } else {
            self.controller.clone()
        }
    }

    fn skipped(
        drones: usize,
        horizon: usize,
        controller: &str,
        iterations: &str,
        note: String,
    ) -> Self {
        Case {
            drones,
            horizon,
            controller: controller.into(),
            prediction: String::new(),
            iterations: iterations.into(),
            per_drone_median_us: Real::NAN,
            per_drone_p99_us: Real::NAN,
            per_drone_max_us: Real::NAN,
            team_total_median_us: Real::NAN,
            messages_per_sample: Real::NAN,
            bytes_per_sample: Real::NAN,
            mean_rounds: Real::NAN,
            cost: Real::NAN,
            cost_vs_central: Real::NAN,
            reference: String::new(),
            falls: 0,
            ball_on_beam: false,
            note,
        }
    }
}

/// Records every step's per-drone compute time.
struct Recorded {
    inner: Dmpc,
    per_drone_ns: Vec<u64>,
    team_ns: Vec<u64>,
}

impl Controller for Recorded {
    fn label(&self) -> &str {
        self.inner.label()
    }
    fn reset(&mut self) {
        self.inner.reset();
        self.per_drone_ns.clear();
        self.team_ns.clear();
    }
    fn step(&mut self, x: &[Real], x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        let info = self.inner.step(x, x_ref, u);
        let ns = self.inner.last_compute_ns();
        self.per_drone_ns.extend_from_slice(ns);
        self.team_ns.push(ns.iter().sum());
        info
    }
}

/// Times a centralized MPC's steps.
struct Timed {
    inner: Box<dyn Controller>,
    ns: Vec<u64>,
}

impl Controller for Timed {
    fn label(&self) -> &str {
        self.inner.label()
    }
    fn reset(&mut self) {
        self.inner.reset();
        self.ns.clear();
    }
    fn step(&mut self, x: &[Real], x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        let t0 = Instant::now();
        let info = self.inner.step(x, x_ref, u);
        self.ns.push(t0.elapsed().as_nanos() as u64);
        info
    }
}

fn team_scenario(m: usize, duration: Real) -> Result<colift::scenario::Scenario, Failure> {
    let mut spec = TeamSpec::new(m);
    spec.duration = duration;
    spec.scenario().map_err(input)
}

fn quantile(v: &mut [u64], q: Real) -> Real {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_unstable();
    let i = ((v.len() - 1) as Real * q).round() as usize;
    v[i] as Real / 1e3
}

fn closed_loop_cost(samples: &[colift::sim::Sample], q: &[Real], r: &[Real]) -> Real {
    samples
        .iter()
        .map(|s| {
            let e: Real =
                s.x.iter()
                    .zip(&s.x_ref)
                    .zip(q)
                    .map(|((x, xr), w)| w * (x - xr) * (x - xr))
                    .sum();
            e + s.u.iter().zip(r).map(|(u, w)| w * u * u).sum::<Real>()
        })
        .sum()
}

/// The team sizes, horizons, controllers and iteration counts of a run.
struct Grid {
    teams: Vec<usize>,
    horizons: Vec<usize>,
    controllers: Vec<String>,
    counts: Vec<Option<u32>>,
    predictions: Vec<Prediction>,
}

fn grid(args: &TeamBenchArgs) -> Result<Grid, Failure> {
    let (teams, horizons, counts): (Vec<usize>, Vec<usize>, Vec<Option<u32>>) = if args.quick {
        (vec![2, 4], vec![12], vec![Some(1), Some(3)])
    } else {
        (
            [2, 4, 8, 16, 32, 64]
                .into_iter()
                .filter(|&n| n <= MAX_DRONES)
                .collect(),
            vec![12, 50],
            vec![Some(1), Some(3), Some(10), None],
        )
    };
    let teams = args.teams.clone().unwrap_or(teams);
    let horizons = args.horizons.clone().unwrap_or(horizons);
    if let Some(&h) = horizons.iter().find(|&&h| !(1..=500).contains(&h)) {
        return Err(input(anyhow::anyhow!(
            "--horizons {h}: horizons from 1 to 500"
        )));
    }
    let controllers = args
        .schemes
        .clone()
        .unwrap_or_else(|| CONTROLLERS.iter().map(|s| s.to_string()).collect());
    if let Some(c) = controllers
        .iter()
        .find(|c| !CONTROLLERS.contains(&c.as_str()))
    {
        return Err(input(anyhow::anyhow!(
            "--schemes {c:?}: one of {}",
            CONTROLLERS.join(", ")
        )));
    }
    let counts = match &args.iterations {
        None => counts,
        Some(list) => list
            .iter()
            .map(|c| match c.as_str() {
                "conv" => Ok(None),
                _ => match c.parse::<u32>() {
                    Ok(k) if (1..=100_000).contains(&k) => Ok(Some(k)),
                    _ => Err(input(anyhow::anyhow!(
                        "--iterations {c:?}: a count from 1 to 100000, or conv"
                    ))),
                },
            })
            .collect::<Result<_, _>>()?,
    };
    let predictions = match &args.predictions {
        None => vec![Prediction::Auto],
        Some(list) => list
            .iter()
            .map(|p| match p.as_str() {
                "auto" => Ok(Prediction::Auto),
                "dense" => Ok(Prediction::Dense),
                "channel" => Ok(Prediction::Channel),
                _ => Err(input(anyhow::anyhow!(
                    "--predictions {p:?}: auto, dense or channel"
                ))),
            })
            .collect::<Result<_, _>>()?,
    };
    Ok(Grid {
        teams,
        horizons,
        controllers,
        counts,
        predictions,
    })
}

/// Runs a centralized controller over the scenario; its case and closed-loop cost.
fn central_case(
    sc: &colift::scenario::Scenario,
    name: &str,
    controller: Box<dyn Controller>,
    (q, r): (&[Real], &[Real]),
    reference: Option<(&str, Real)>,
) -> Result<(Case, Real), Failure> {
    let mut timed = Timed {
        inner: controller,
        ns: vec![],
    };
    let mut samples = vec![];
    let run = sc
        .run_one(&mut timed, &mut |s| samples.push(s.to_sample()))
        .map_err(internal)?;
    let cost = closed_loop_cost(&samples, q, r);
    let med = quantile(&mut timed.ns, 0.5);
    let (reference, ratio) = match reference {
        Some((r, c)) => (r.to_string(), cost / c),
        None => (name.to_string(), 1.0),
    };
    let m = sc.params.n_drones();
    Ok((
        Case {
            drones: m,
            horizon: 0,
            controller: name.into(),
            prediction: String::new(),
            iterations: "-".into(),
            per_drone_median_us: med,
            per_drone_p99_us: quantile(&mut timed.ns, 0.99),
            per_drone_max_us: quantile(&mut timed.ns, 1.0),
            team_total_median_us: med,
            messages_per_sample: 0.0,
            bytes_per_sample: 0.0,
            mean_rounds: 0.0,
            cost,
            cost_vs_central: ratio,
            reference,
            falls: run.crossings.len(),
            ball_on_beam: run.crossings.is_empty() && run.stopped.is_none(),
            note: String::new(),
        },
        cost,
    ))
}

/// Runs the bench.
pub fn run(args: TeamBenchArgs) -> Result<(), Failure> {
    if let Some(dirs) = &args.replot {
        return replot(dirs, &args.out);
    }
    output::probe(&args.out)?;
    let Grid {
        teams,
        horizons,
        controllers,
        counts,
        predictions,
    } = grid(&args)?;
    let wants = |c: &str| controllers.iter().any(|x| x == c);
    let duration = args.duration.unwrap_or(10.0);
    if !(duration.is_finite() && duration > 0.0) {
        return Err(input(anyhow::anyhow!(
            "--duration {duration}: a number of seconds > 0"
        )));
    }
    if !(args.case_seconds.is_finite() && args.case_seconds > 0.0) {
        return Err(input(anyhow::anyhow!(
            "--case-seconds {}: a number of seconds > 0",
            args.case_seconds
        )));
    }
    let mut cases = vec![];
    for &m in &teams {
        let sc = team_scenario(m, duration)?;
        let design = sc.design(sc.ts).map_err(internal)?;
        let layout = StateLayout::new(m);
        for &horizon in &horizons {
            let base = DmpcSettings {
                horizon,
                ..DmpcSettings::study(Scheme::Jacobi, m)
            };
            let ball = StateBound {
                index: layout.position(Quantity::BallPosition),
                lower: -sc.params.half_length,
                upper: sc.params.half_length,
                softness: Softness::Soft {
                    l1: 1e-12,
                    quadratic: base.ball_quadratic,
                },
            };
            let weights = (base.q.as_slice(), base.r.as_slice());
            let mut reference: Option<(&str, Real)> = None;
            if wants("central-dense") {
                if m * horizon > args.max_central_inputs {
                    cases.push(Case::skipped(
                        m,
                        horizon,
                        "central-dense",
                        "-",
                        format!(
                            "skipped: M N = {} condensed inputs > {} (--max-central-inputs)",
                            m * horizon,
                            args.max_central_inputs
                        ),
                    ));
                } else {
                    let mpc = Mpc::builder(&design.discrete, horizon)
                        .weights(
                            nalgebra::DMatrix::from_diagonal(&base.q.clone().into()),
                            nalgebra::DMatrix::from_diagonal(&base.r.clone().into()),
                        )
                        .input_bounds(sc.input_bounds.clone())
                        .state_bound(ball.clone())
                        .build("central")
                        .map_err(internal)?;
                    let (mut case, cost) =
                        central_case(&sc, "central-dense", Box::new(mpc), weights, None)?;
                    case.horizon = horizon;
                    eprintln!("{}", progress_line(&case));
                    cases.push(case);
                    reference = Some(("central-dense", cost));
                }
            }
            if wants("central-sparse") {
                if m > args.max_sparse_drones {
                    cases.push(Case::skipped(
                        m,
                        horizon,
                        "central-sparse",
                        "-",
                        format!(
                            "skipped: {m} drones > {} (--max-sparse-drones)",
                            args.max_sparse_drones
                        ),
                    ));
                } else {
                    let settings = MpcSettings {
                        horizon,
                        q: base.q.clone(),
                        r: base.r.clone(),
                        terminal: Terminal::None,
                        state_bounds: vec![ball.clone()],
                        ..MpcSettings::study(layout, sc.params.half_length)
                    };
                    let mpc = SparseMpc::new(
                        "central-sparse",
                        &design.discrete,
                        &sc.input_bounds,
                        &settings,
                        Default::default(),
                    )
                    .map_err(internal)?;
                    let (mut case, cost) =
                        central_case(&sc, "central-sparse", Box::new(mpc), weights, reference)?;
                    case.horizon = horizon;
                    eprintln!("{}", progress_line(&case));
                    cases.push(case);
                    reference = reference.or(Some(("central-sparse", cost)));
                }
            }
            for (scheme, &prediction) in [Scheme::Jacobi, Scheme::Admm, Scheme::NonCooperative]
                .into_iter()
                .flat_map(|s| predictions.iter().map(move |p| (s, p)))
            {
                if !wants(scheme.as_str()) {
                    continue;
                }
                let mut too_slow: Option<String> = None;
                for &count in &counts {
                    let label = count.map_or("conv".into(), |c| c.to_string());
                    if let Some(why) = &too_slow {
                        cases.push(Case::skipped(
                            m,
                            horizon,
                            scheme.as_str(),
                            &label,
                            why.clone(),
                        ));
                        continue;
                    }
                    let settings = DmpcSettings {
                        scheme,
                        iterations: count.unwrap_or(200),
                        tolerance: 1e-6,
                        prediction,
                        ..base.clone()
                    };
                    let d = match Dmpc::new(
                        scheme.as_str(),
                        &design.discrete,
                        &sc.input_bounds,
                        sc.params.half_length,
                        settings,
                    ) {
                        Ok(d) => d,
                        Err(e) if prediction == Prediction::Channel => {
                            let mut case = Case::skipped(
                                m,
                                horizon,
                                scheme.as_str(),
                                &label,
                                format!("skipped: {e}"),
                            );
                            case.prediction = "channel".into();
                            cases.push(case);
                            continue;
                        }
                        Err(e) => return Err(input(e)),
                    };
                    let used = d.prediction().as_str().to_string();
                    let mut rec = Recorded {
                        inner: d,
                        per_drone_ns: vec![],
                        team_ns: vec![],
                    };
                    let mut samples = vec![];
                    let wall = Instant::now();
                    let run = sc
                        .run_one(&mut rec, &mut |s| samples.push(s.to_sample()))
                        .map_err(internal)?;
                    let wall = wall.elapsed().as_secs_f64();
                    if wall > args.case_seconds {
                        too_slow = Some(format!(
                            "skipped: {label} iterations took {wall:.0} s > {} s (--case-seconds)",
                            args.case_seconds
                        ));
                    }
                    let cost = closed_loop_cost(&samples, &base.q, &base.r);
                    let stats = rec.inner.stats();
                    let samples = stats.samples.max(1) as Real;
                    cases.push(Case {
                        drones: m,
                        horizon,
                        controller: scheme.as_str().into(),
                        prediction: used,
                        iterations: label,
                        per_drone_median_us: quantile(&mut rec.per_drone_ns, 0.5),
                        per_drone_p99_us: quantile(&mut rec.per_drone_ns, 0.99),
                        per_drone_max_us: quantile(&mut rec.per_drone_ns, 1.0),
                        team_total_median_us: quantile(&mut rec.team_ns, 0.5),
                        messages_per_sample: stats.traffic.messages as Real / samples,
                        bytes_per_sample: stats.traffic.bytes as Real / samples,
                        mean_rounds: stats.iterations as Real / samples,
                        cost,
                        cost_vs_central: reference.map_or(Real::NAN, |(_, c)| cost / c),
                        reference: reference.map_or(String::new(), |(r, _)| r.to_string()),
                        falls: run.crossings.len(),
                        ball_on_beam: run.crossings.is_empty() && run.stopped.is_none(),
                        note: String::new(),
                    });
                    eprintln!("{}", progress_line(cases.last().expect("just pushed")));
                }
            }
        }
    }
    write_outputs(&cases, &args.out)
}

/// One line of a finished case, for the log while the bench runs.
fn progress_line(c: &Case) -> String {
    format!(
        "team-bench: {} drones, N = {}, {} {}: per drone median {:.1} us, p99 {:.1}, max {:.1}; team {:.1} us; {:.0} messages; {:.1} rounds; cost/central {:.4}; on beam {}{}",
        c.drones,
        c.horizon,
        c.series(),
        c.iterations,
        c.per_drone_median_us,
        c.per_drone_p99_us,
        c.per_drone_max_us,
        c.team_total_median_us,
        c.messages_per_sample,
        c.mean_rounds,
        c.cost_vs_central,
        c.ball_on_beam,
        if c.note.is_empty() { String::new() } else { format!("; {}", c.note) }
    )
}

/// The table on stdout; the CSV, JSON and figure into `out` (whole or not at all).
fn write_outputs(cases: &[Case], out: &Path) -> Result<(), Failure> {
    output::probe(out)?;
    let mut table = Table::new([
        "N",
        "horizon",
        "controller",
        "prediction",
        "iter",
        "drone med us",
        "p99 us",
        "max us",
        "team us",
        "msgs",
        "kB",
        "rounds",
        "cost/central",
        "vs",
        "on beam",
        "note",
    ]);
    let mut csv = String::from(
        "drones,horizon,controller,prediction,iterations,per_drone_median_us,per_drone_p99_us,\
         per_drone_max_us,team_total_median_us,messages_per_sample,bytes_per_sample,\
         mean_rounds,cost,cost_vs_central,reference,falls,ball_on_beam,note\n",
    );
    let num = |v: Real, digits: usize| {
        if v.is_nan() {
            "-".to_string()
        } else {
            format!("{v:.digits$}")
        }
    };
    for c in cases {
        let ran = c.note.is_empty();
        table.row([
            c.drones.to_string(),
            c.horizon.to_string(),
            c.controller.clone(),
            c.prediction.clone(),
            c.iterations.clone(),
            num(c.per_drone_median_us, 1),
            num(c.per_drone_p99_us, 1),
            num(c.per_drone_max_us, 1),
            num(c.team_total_median_us, 1),
            num(c.messages_per_sample, 0),
            num(c.bytes_per_sample / 1e3, 1),
            num(c.mean_rounds, 1),
            num(c.cost_vs_central, 4),
            c.reference.clone(),
            if !ran {
                "-".into()
            } else if c.ball_on_beam {
                "yes".into()
            } else {
                format!("no ({})", c.falls)
            },
            c.note.clone(),
        ]);
        csv += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},\"{}\"\n",
            c.drones,
            c.horizon,
            c.controller,
            c.prediction,
            c.iterations,
            c.per_drone_median_us,
            c.per_drone_p99_us,
            c.per_drone_max_us,
            c.team_total_median_us,
            c.messages_per_sample,
            c.bytes_per_sample,
            c.mean_rounds,
            c.cost,
            c.cost_vs_central,
            c.reference,
            c.falls,
            ran && c.ball_on_beam,
            c.note
        );
    }
    print!("{table}");
    let dir = OutputDir::begin(out)?;
    write_atomic(&dir.path().join("team-bench.csv"), csv.as_bytes()).map_err(internal)?;
    let json = serde_json::to_string_pretty(&cases).map_err(internal)?;
    write_atomic(&dir.path().join("team-bench.json"), json.as_bytes()).map_err(internal)?;
    write_painting(
        &dir.path().join("team-bench"),
        &TeamFigure::new(cases),
        &[Format::Svg, Format::Png],
    )
    .map_err(internal)?;
    dir.commit()?;
    println!("wrote {}/team-bench.csv, .json, .svg, .png", out.display());
    Ok(())
}

/// `--replot DIR[,DIR..]`: the cases of every `DIR/team-bench.json` (in order), written
/// again as one table, CSV, JSON and figure into `out`.
fn replot(dirs: &[PathBuf], out: &Path) -> Result<(), Failure> {
    let mut cases: Vec<Case> = vec![];
    for dir in dirs {
        let path = dir.join("team-bench.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| input(anyhow::anyhow!("--replot: {}: {e}", path.display())))?;
        let more: Vec<Case> = serde_json::from_str(&text).map_err(|e| {
            input(anyhow::anyhow!(
                "--replot: {}: not a team-bench.json ({e})",
                path.display()
            ))
        })?;
        cases.extend(more);
    }
    write_outputs(&cases, out)
}

/// A colour, red, green, blue.
type Rgb = (u8, u8, u8);

/// One line of the figure: a controller at one iteration count.
#[derive(Debug, Clone, PartialEq)]
struct FigureLine {
    label: String,
    colour: Rgb,
    /// `(drones, per-drone median us)`, by team size.
    points: Vec<(Real, Real)>,
}

/// One panel: a horizon.
#[derive(Debug, Clone, PartialEq)]
struct FigurePanel {
    horizon: usize,
    lines: Vec<FigureLine>,
}

/// The figure's data: per-drone median compute time per sample against team size, log-log,
/// one panel per horizon, one line per controller and iteration count (the cases that ran).
#[derive(Debug, Clone, PartialEq)]
struct TeamFigure {
    panels: Vec<FigurePanel>,
    /// Every line's label and colour, once, in drawing order.
    legend: Vec<(String, Rgb)>,
    x_range: (Real, Real),
    y_range: (Real, Real),
    teams: Vec<Real>,
}

/// The colour of a controller at an iteration count: a hue per scheme, darker with more
/// iterations; the centralized solvers red (dense) and orange (sparse).
fn line_colour(controller: &str, iterations: &str) -> Rgb {
    let shade = match iterations {
        "1" => 0,
        "3" => 1,
        "10" => 2,
        "conv" => 3,
        _ => 2,
    };
    match controller {
        "central-dense" => (214, 39, 40),
        "central-sparse" => (255, 127, 14),
        "jacobi" => [(107, 174, 214), (49, 130, 189), (8, 81, 156), (8, 38, 84)][shade],
        "admm" => [(116, 196, 118), (49, 163, 84), (0, 109, 44), (0, 60, 24)][shade],
        "jacobi-channel" => [(253, 174, 107), (230, 85, 13), (166, 54, 3), (100, 30, 0)][shade],
        _ => [
            (188, 189, 220),
            (158, 154, 200),
            (117, 107, 177),
            (63, 0, 125),
        ][shade],
    }
}

impl TeamFigure {
    fn new(cases: &[Case]) -> Self {
        let ran = |c: &&Case| {
            c.note.is_empty() && c.per_drone_median_us.is_finite() && c.per_drone_median_us > 0.0
        };
        let mut horizons: Vec<usize> = cases.iter().filter(ran).map(|c| c.horizon).collect();
        horizons.sort_unstable();
        horizons.dedup();
        let mut keys: Vec<(String, String)> = vec![];
        for c in cases.iter().filter(ran) {
            let k = (c.series(), c.iterations.clone());
            if !keys.contains(&k) {
                keys.push(k);
            }
        }
        // Centralized first, then the schemes in the order 1, 3, 10, conv.
        let rank = |(c, i): &(String, String)| {
            let c = CONTROLLERS.iter().position(|x| x == c).unwrap_or(9);
            let i = ["-", "1", "3", "10", "conv"]
                .iter()
                .position(|x| x == i)
                .unwrap_or(9);
            (c, i)
        };
        keys.sort_by_key(rank);
        let label = |(c, i): &(String, String)| {
            if i == "-" {
                format!("{c} (whole step)")
            } else {
                format!("{c} {i}")
            }
        };
        let panels = horizons
            .iter()
            .map(|&h| FigurePanel {
                horizon: h,
                lines: keys
                    .iter()
                    .map(|k| {
                        let mut points: Vec<(Real, Real)> = cases
                            .iter()
                            .filter(ran)
                            .filter(|c| c.horizon == h && c.series() == k.0 && c.iterations == k.1)
                            .map(|c| (c.drones as Real, c.per_drone_median_us))
                            .collect();
                        points.sort_by(|a, b| a.0.total_cmp(&b.0));
                        FigureLine {
                            label: label(k),
                            colour: line_colour(&k.0, &k.1),
                            points,
                        }
                    })
                    .filter(|l| !l.points.is_empty())
                    .collect(),
            })
            .collect();
        let legend = keys
            .iter()
            .map(|k| (label(k), line_colour(&k.0, &k.1)))
            .collect();
        let mut teams: Vec<Real> = cases.iter().filter(ran).map(|c| c.drones as Real).collect();
        teams.sort_by(Real::total_cmp);
        teams.dedup();
        let (lo, hi) = teams
            .iter()
            .fold((Real::INFINITY, 0.0 as Real), |(a, b), &t| {
                (a.min(t), b.max(t))
            });
        let x_range = if lo.is_finite() {
            (lo / 1.25, hi * 1.25)
        } else {
            (1.5, 80.0)
        };
        let (ylo, yhi) = cases
            .iter()
            .filter(ran)
            .map(|c| c.per_drone_median_us)
            .fold((Real::INFINITY, 0.0 as Real), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        let y_range = if ylo.is_finite() {
            let (a, b) = (
                ylo.log10().floor(),
                yhi.log10().ceil().max(ylo.log10().floor() + 1.0),
            );
            (10f64.powf(a), 10f64.powf(b))
        } else {
            (1.0, 10.0)
        };
        TeamFigure {
            panels,
            legend,
            x_range,
            y_range,
            teams,
        }
    }
}

/// Width of the legend column, px.
const LEGEND_WIDTH: u32 = 250;

impl Painting for TeamFigure {
    fn size(&self) -> (u32, u32) {
        (1200, 620)
    }

    fn paint<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let fail = |e: &dyn std::fmt::Debug| PlotError::new(format!("{e:?}"));
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let (title, body) = root.split_vertically(44);
        title
            .draw(&Text::new(
                "Compute time per sample against team size (distributed: per drone; centralized: the whole step)",
                (600, 22),
                ("sans-serif", 18).into_font().color(&BLACK).pos(
                    plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    ),
                ),
            ))
            .map_err(|e| fail(&e))?;
        let (charts, legend) = body.split_horizontally(1200 - LEGEND_WIDTH);
        let cells = charts.split_evenly((1, self.panels.len().max(1)));
        for (k, (p, area)) in self.panels.iter().zip(cells.iter()).enumerate() {
            let caption = format!("({}) horizon N = {}", (b'a' + k as u8) as char, p.horizon);
            let (x0, x1) = self.x_range;
            let (y0, y1) = self.y_range;
            let mut chart = ChartBuilder::on(area)
                .caption(caption, ("sans-serif", 16))
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(64)
                .build_cartesian_2d(
                    (x0..x1).log_scale().with_key_points(self.teams.clone()),
                    (y0..y1).log_scale(),
                )
                .map_err(|e| fail(&e))?;
            chart
                .configure_mesh()
                .x_desc("drones M")
                .y_desc("median compute time per sample [us]")
                .x_label_formatter(&|v| colift::report::tick(*v))
                .y_label_formatter(&|v| colift::report::tick(*v))
                .label_style(("sans-serif", 13))
                .axis_desc_style(("sans-serif", 14))
                .light_line_style(WHITE.mix(0.0))
                .bold_line_style(RGBColor(225, 225, 225))
                .draw()
                .map_err(|e| fail(&e))?;
            for line in &p.lines {
                let (r, g, b) = line.colour;
                let c = RGBColor(r, g, b);
                chart
                    .draw_series(LineSeries::new(line.points.clone(), c.stroke_width(2)))
                    .map_err(|e| fail(&e))?;
                chart
                    .draw_series(line.points.iter().map(|&pt| Circle::new(pt, 3, c.filled())))
                    .map_err(|e| fail(&e))?;
            }
        }
        let font = ("sans-serif", 14).into_font();
        for (i, (label, (r, g, b))) in self.legend.iter().enumerate() {
            let y = 60 + 24 * i as i32;
            let c = RGBColor(*r, *g, *b);
            legend
                .draw(&PathElement::new(vec![(10, y), (38, y)], c.stroke_width(2)))
                .map_err(|e| fail(&e))?;
            legend
                .draw(&Circle::new((24, y), 3, c.filled()))
                .map_err(|e| fail(&e))?;
            legend
                .draw(&Text::new(
                    label.as_str(),
                    (46, y),
                    font.color(&BLACK)
                        .pos(plotters::style::text_anchor::Pos::new(
                            plotters::style::text_anchor::HPos::Left,
                            plotters::style::text_anchor::VPos::Center,
                        )),
                ))
                .map_err(|e| fail(&e))?;
        }
        Ok(())
    }
}
