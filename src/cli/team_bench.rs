//! `colift team-bench [--quick] [--teams ..] [--horizons ..] [--max-central-inputs K]
//! [--case-seconds S] [--out DIR]`: the distributed MPC against the centralized dense MPC,
//! over team sizes, horizons, schemes and iteration counts.
//!
//! Each case runs the built-in `team-N` (`colift::scenario::team`: the load scaled with the
//! team, the exact plant, the ball set to `L/2` at 2 s, drone 1 dropped 0.5 m at 8 s) over
//! its first `duration` seconds, the centralized MPC first, then every scheme at 1, 3, 10
//! iterations and to convergence (tolerance 1e-6 N, at most 200 rounds).
//!
//! Limits, so that the full run ends: the dense centralized MPC is skipped when its
//! condensed QP has more than `--max-central-inputs` variables (`M N`; its prediction matrix
//! is `(4M + 2) N x M N`), and a scheme's larger iteration counts are skipped for a team and
//! horizon once one of its runs took longer than `--case-seconds`; the table says which and
//! why. Without the centralized run the cost ratio is empty.
//! Per-drone compute time per sample is each agent's own work (its local QP, its products,
//! its sums; waiting excluded) in the synchronous scheduler; the team's total is their sum.
//! The closed-loop cost is `sum_k e_k' Q e_k + u_k' R u_k` over the run.

use super::{input, internal, Failure};
use colift::control::distributed::{Dmpc, DmpcSettings, Scheme};
use colift::control::{Controller, Mpc, Softness, StateBound, StepInfo};
use colift::model::{Quantity, StateLayout, MAX_DRONES};
use colift::report::output::{self, OutputDir};
use colift::report::{write_atomic, Table};
use colift::scenario::team::TeamSpec;
use colift::Real;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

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
    /// Simulated seconds of each run (default 10: both disturbances).
    #[arg(long)]
    duration: Option<Real>,
    /// Largest dense centralized QP, in condensed inputs `M N`.
    #[arg(long, default_value_t = 1600)]
    max_central_inputs: usize,
    /// Wall-clock seconds after which a scheme's larger iteration counts are skipped.
    #[arg(long, default_value_t = 120.0)]
    case_seconds: Real,
    /// Output folder (team-bench.csv, team-bench.json, team-bench.svg).
    #[arg(long, default_value = "out/team-bench")]
    out: PathBuf,
}

/// One case's figures.
#[derive(Debug, Clone, Serialize)]
struct Case {
    drones: usize,
    horizon: usize,
    controller: String,
    iterations: String,
    per_drone_median_us: Real,
    per_drone_p99_us: Real,
    per_drone_max_us: Real,
    team_total_median_us: Real,
    messages_per_sample: Real,
    bytes_per_sample: Real,
    mean_rounds: Real,
    cost: Real,
    cost_vs_central: Real,
    falls: usize,
    ball_on_beam: bool,
    /// Why a case was skipped (empty when it ran).
    note: String,
}

impl Case {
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

/// Times the centralized MPC's steps.
struct Timed {
    inner: Mpc,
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

/// Runs the bench.
pub fn run(args: TeamBenchArgs) -> Result<(), Failure> {
    output::probe(&args.out)?;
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
    if let Some(&h) = horizons.iter().find(|&&h| !(1..=500).contains(&h)) {
        return Err(input(anyhow::anyhow!(
            "--horizons {h}: horizons from 1 to 500"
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
            let central_cost = if m * horizon > args.max_central_inputs {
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
                None
            } else {
                let ball = layout.position(Quantity::BallPosition);
                let mpc = Mpc::builder(&design.discrete, horizon)
                    .weights(
                        nalgebra::DMatrix::from_diagonal(&base.q.clone().into()),
                        nalgebra::DMatrix::from_diagonal(&base.r.clone().into()),
                    )
                    .input_bounds(sc.input_bounds.clone())
                    .state_bound(StateBound {
                        index: ball,
                        lower: -sc.params.half_length,
                        upper: sc.params.half_length,
                        softness: Softness::Soft {
                            l1: 1e-12,
                            quadratic: base.ball_quadratic,
                        },
                    })
                    .build("central")
                    .map_err(internal)?;
                let mut central = Timed {
                    inner: mpc,
                    ns: vec![],
                };
                let mut samples = vec![];
                let run = sc
                    .run_one(&mut central, &mut |s| samples.push(s.to_sample()))
                    .map_err(internal)?;
                let central_cost = closed_loop_cost(&samples, &base.q, &base.r);
                let med = quantile(&mut central.ns.clone(), 0.5);
                cases.push(Case {
                    drones: m,
                    horizon,
                    controller: "central-dense".into(),
                    iterations: "-".into(),
                    per_drone_median_us: med,
                    per_drone_p99_us: quantile(&mut central.ns.clone(), 0.99),
                    per_drone_max_us: quantile(&mut central.ns, 1.0),
                    team_total_median_us: med,
                    messages_per_sample: 0.0,
                    bytes_per_sample: 0.0,
                    mean_rounds: 0.0,
                    cost: central_cost,
                    cost_vs_central: 1.0,
                    falls: run.crossings.len(),
                    ball_on_beam: run.crossings.is_empty(),
                    note: String::new(),
                });
                eprintln!("team-bench: {m} drones, N = {horizon}: centralized done");
                Some(central_cost)
            };
            for scheme in [Scheme::Jacobi, Scheme::Admm, Scheme::NonCooperative] {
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
                        ..base.clone()
                    };
                    let d = Dmpc::new(
                        scheme.as_str(),
                        &design.discrete,
                        &sc.input_bounds,
                        sc.params.half_length,
                        settings,
                    )
                    .map_err(input)?;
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
                        iterations: label,
                        per_drone_median_us: quantile(&mut rec.per_drone_ns, 0.5),
                        per_drone_p99_us: quantile(&mut rec.per_drone_ns, 0.99),
                        per_drone_max_us: quantile(&mut rec.per_drone_ns, 1.0),
                        team_total_median_us: quantile(&mut rec.team_ns, 0.5),
                        messages_per_sample: stats.traffic.messages as Real / samples,
                        bytes_per_sample: stats.traffic.bytes as Real / samples,
                        mean_rounds: stats.iterations as Real / samples,
                        cost,
                        cost_vs_central: central_cost.map_or(Real::NAN, |c| cost / c),
                        falls: run.crossings.len(),
                        ball_on_beam: run.crossings.is_empty(),
                        note: String::new(),
                    });
                }
                eprintln!(
                    "team-bench: {m} drones, N = {horizon}: {} done",
                    scheme.as_str()
                );
            }
        }
    }
    let mut table = Table::new([
        "N",
        "horizon",
        "controller",
        "iter",
        "drone med us",
        "p99 us",
        "max us",
        "team us",
        "msgs",
        "kB",
        "rounds",
        "cost/central",
        "on beam",
        "note",
    ]);
    let mut csv = String::from(
        "drones,horizon,controller,iterations,per_drone_median_us,per_drone_p99_us,\
         per_drone_max_us,team_total_median_us,messages_per_sample,bytes_per_sample,\
         mean_rounds,cost,cost_vs_central,falls,ball_on_beam,note\n",
    );
    let num = |v: Real, digits: usize| {
        if v.is_nan() {
            "-".to_string()
        } else {
            format!("{v:.digits$}")
        }
    };
    for c in &cases {
        let ran = c.note.is_empty();
        table.row([
            c.drones.to_string(),
            c.horizon.to_string(),
            c.controller.clone(),
            c.iterations.clone(),
            num(c.per_drone_median_us, 1),
            num(c.per_drone_p99_us, 1),
            num(c.per_drone_max_us, 1),
            num(c.team_total_median_us, 1),
            num(c.messages_per_sample, 0),
            num(c.bytes_per_sample / 1e3, 1),
            num(c.mean_rounds, 1),
            num(c.cost_vs_central, 4),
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
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},\"{}\"\n",
            c.drones,
            c.horizon,
            c.controller,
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
            c.falls,
            ran && c.ball_on_beam,
            c.note
        );
    }
    print!("{table}");
    let dir = OutputDir::begin(&args.out)?;
    write_atomic(&dir.path().join("team-bench.csv"), csv.as_bytes()).map_err(internal)?;
    let json = serde_json::to_string_pretty(&cases).map_err(internal)?;
    write_atomic(&dir.path().join("team-bench.json"), json.as_bytes()).map_err(internal)?;
    write_atomic(&dir.path().join("team-bench.svg"), svg(&cases).as_bytes()).map_err(internal)?;
    dir.commit()?;
    println!("wrote {}/team-bench.csv, .json, .svg", args.out.display());
    Ok(())
}

/// Per-drone median compute time against the team size (log-log), one line per controller
/// at the largest iteration count of the run and the first horizon.
fn svg(cases: &[Case]) -> String {
    let (w, h, left, bottom, top, right) = (720.0, 460.0, 70.0, 60.0, 40.0, 170.0);
    let horizon = cases.first().map_or(12, |c| c.horizon);
    let iters = ["10", "3", "1"]
        .into_iter()
        .find(|i| cases.iter().any(|c| c.iterations == *i))
        .unwrap_or("1");
    let series: Vec<(&str, &str, Vec<(Real, Real)>)> = [
        ("central-dense", "-", "#d62728"),
        ("jacobi", iters, "#1f77b4"),
        ("admm", iters, "#2ca02c"),
        ("noncooperative", iters, "#9467bd"),
    ]
    .into_iter()
    .map(|(name, it, colour)| {
        let pts = cases
            .iter()
            .filter(|c| {
                c.controller == name
                    && c.iterations == it
                    && c.horizon == horizon
                    && c.note.is_empty()
            })
            .map(|c| (c.drones as Real, c.per_drone_median_us.max(1e-3)))
            .collect();
        (name, colour, pts)
    })
    .collect();
    let all: Vec<&(Real, Real)> = series.iter().flat_map(|s| s.2.iter()).collect();
    let lx = |v: Real| v.log10();
    let (x0, x1) = (lx(2.0), lx(all.iter().map(|p| p.0).fold(4.0, Real::max)));
    let ymin = all
        .iter()
        .map(|p| p.1)
        .fold(Real::INFINITY, Real::min)
        .log10()
        .floor();
    let ymax = all
        .iter()
        .map(|p| p.1)
        .fold(1e-3, Real::max)
        .log10()
        .ceil()
        .max(ymin + 1.0);
    let px = |x: Real| left + (lx(x) - x0) / (x1 - x0).max(1e-9) * (w - left - right);
    let py = |y: Real| h - bottom - (y.log10() - ymin) / (ymax - ymin) * (h - bottom - top);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" \
         font-family=\"DejaVu Sans, sans-serif\" font-size=\"12\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{}\" y=\"22\" font-size=\"14\">Compute time per sample vs team size \
         (horizon {horizon}, {iters} iterations; centralized: the whole QP)</text>\n",
        left
    );
    s += &format!(
        "<line x1=\"{left}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/>\n\
         <line x1=\"{left}\" y1=\"{top}\" x2=\"{left}\" y2=\"{}\" stroke=\"black\"/>\n",
        h - bottom,
        w - right,
        h - bottom,
        h - bottom
    );
    let mut e = ymin;
    while e <= ymax + 1e-9 {
        let y = py(10f64.powf(e));
        s += &format!(
            "<line x1=\"{left}\" y1=\"{y:.1}\" x2=\"{}\" y2=\"{y:.1}\" stroke=\"#ddd\"/>\
             <text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>\n",
            w - right,
            left - 6.0,
            y + 4.0,
            colift::report::tick(10f64.powf(e))
        );
        e += 1.0;
    }
    let mut drones: Vec<usize> = cases.iter().map(|c| c.drones).collect();
    drones.dedup();
    for d in drones {
        let x = px(d as Real);
        s += &format!(
            "<text x=\"{x:.1}\" y=\"{}\" text-anchor=\"middle\">{d}</text>\n",
            h - bottom + 18.0
        );
    }
    s += &format!(
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">drones</text>\n\
         <text x=\"16\" y=\"{}\" transform=\"rotate(-90 16 {})\" text-anchor=\"middle\">\
         per-drone median, us</text>\n",
        (left + w - right) / 2.0,
        h - 16.0,
        (top + h - bottom) / 2.0,
        (top + h - bottom) / 2.0
    );
    for (k, (name, colour, pts)) in series.iter().enumerate() {
        if pts.is_empty() {
            continue;
        }
        let path: Vec<String> = pts
            .iter()
            .map(|&(x, y)| format!("{:.1},{:.1}", px(x), py(y)))
            .collect();
        s += &format!(
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"2\"/>\n",
            path.join(" ")
        );
        for &(x, y) in pts {
            s += &format!(
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3\" fill=\"{colour}\"/>\n",
                px(x),
                py(y)
            );
        }
        let ly = top + 20.0 * k as Real;
        s += &format!(
            "<line x1=\"{}\" y1=\"{ly}\" x2=\"{}\" y2=\"{ly}\" stroke=\"{colour}\" stroke-width=\"2\"/>\
             <text x=\"{}\" y=\"{}\">{name}</text>\n",
            w - right + 10.0,
            w - right + 30.0,
            w - right + 36.0,
            ly + 4.0
        );
    }
    s + "</svg>\n"
}
