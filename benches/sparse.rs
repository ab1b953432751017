//! Dense (condensed, dual active set) against sparse (stage-wise, Riccati interior point)
//! MPC steps, over horizons and team sizes, on the exact model's linearization of each
//! `team-N` (the study's weights and bounds, the soft ball bound).
//!
//! ```text
//! cargo bench --bench sparse                 criterion, groups dense/sparse, ids teamN/hH
//!                                            (every step cold: the controller reset first)
//! cargo bench --bench sparse -- table [REP]  a Markdown table per configuration: set-up
//!                                            time of each controller, per-step time median
//!                                            and p99, sparse time per stage, IPM iterations,
//!                                            max |U0 dense - sparse| over the run
//! cargo bench --bench sparse -- callgrind    the same steps once, for
//!                                            benches/sparse_callgrind.sh (instructions)
//! ```
//!
//! The table's configurations: horizons 12, 25, 50, 100, 200 at 2 drones, and 2, 4, 8, 16
//! drones at horizons 12 and 50. Each runs a closed loop of [`RUN`] samples on the
//! discrete model from the team scenario's disturbed state (ball at `L/2`, drone 1 at
//! 1.2 m, references 2 m), driven by the sparse MPC; both controllers then step through
//! the same states in run order (warm starts as in operation), `REP` passes; a step's time
//! is its median over the passes, and the table gives the median and p99 over the steps.
//!
//! The criterion groups skip a combination where the dense set-up is out of reach
//! (`nu N > 1600`, a condensed Hessian above that size) or where one sparse solve costs
//! more than about 2e10 flops (`30 N nx^3`).

use colift::control::{Controller, InputBounds, Mpc, MpcSettings, SparseMpc};
use colift::lti::{c2d, DiscreteSs};
use colift::model::{Ball, Multibody, Quantity, StateLayout, Variant};
use colift::qp::riccati::RiccatiSettings;
use colift::scenario::team::TeamSpec;
use criterion::Criterion;
use std::hint::black_box;
use std::time::{Duration, Instant};

const TEAMS: [usize; 6] = [2, 4, 8, 16, 32, 64];
const HORIZONS: [usize; 5] = [12, 25, 50, 100, 200];

struct Case {
    sys: DiscreteSs,
    settings: MpcSettings,
    bounds: InputBounds,
    x: Vec<f64>,
    r: Vec<f64>,
}

fn case(team: usize, horizon: usize) -> Case {
    let sc = TeamSpec::new(team).scenario().unwrap();
    let lin = Multibody::new(&sc.params, Variant::Exact, Ball::Sliding)
        .unwrap()
        .linearize()
        .unwrap();
    let sys = c2d(&lin.full, sc.ts).unwrap();
    let layout = StateLayout::new(team);
    let mut settings = MpcSettings::study(layout, sc.params.half_length);
    settings.horizon = horizon;
    let mut x = sc.x0.clone();
    x[layout.position(Quantity::BallPosition)] = 0.5 * sc.params.half_length;
    x[layout.position(Quantity::Altitude(0))] = 1.2;
    Case {
        sys,
        settings,
        bounds: sc.input_bounds.clone(),
        x,
        r: sc.x_ref.clone(),
    }
}

fn dense_fits(team: usize, horizon: usize) -> bool {
    team * horizon <= 1600
}

fn sparse_fits(team: usize, horizon: usize) -> bool {
    let nx = StateLayout::new(team).n_states() as f64;
    30.0 * horizon as f64 * nx.powi(3) <= 2e10
}

fn controllers(c: &Case, dense: bool) -> (Option<Mpc>, SparseMpc) {
    let d = dense.then(|| Mpc::new("dense", &c.sys, &c.bounds, c.settings.clone()).unwrap());
    let s = SparseMpc::new(
        "sparse",
        &c.sys,
        &c.bounds,
        &c.settings,
        RiccatiSettings::default(),
    )
    .unwrap();
    (d, s)
}

fn cold_step(ctl: &mut dyn Controller, c: &Case, u: &mut [f64]) -> u32 {
    ctl.reset();
    ctl.step(black_box(&c.x), black_box(&c.r), u).iterations
}

/// Samples of the closed loop of each table configuration.
const RUN: usize = 40;

/// The table's configurations `(drones, horizon)`.
fn table_configs() -> Vec<(usize, usize)> {
    let mut v: Vec<(usize, usize)> = HORIZONS.iter().map(|&h| (2, h)).collect();
    for h in [12, 50] {
        for n in [4, 8, 16] {
            v.push((n, h));
        }
    }
    v
}

/// The states of the closed loop on the discrete model driven by `ctl`.
fn run_states(c: &Case, ctl: &mut dyn Controller) -> Vec<Vec<f64>> {
    let nu = c.bounds.lower.len();
    let (mut x, mut u) = (c.x.clone(), vec![0.0; nu]);
    let mut states = vec![];
    ctl.reset();
    for _ in 0..RUN {
        states.push(x.clone());
        ctl.step(&x, &c.r, &mut u);
        let next = &c.sys.a * nalgebra::DVector::from_column_slice(&x)
            + &c.sys.b * nalgebra::DVector::from_column_slice(&u);
        x = next.as_slice().to_vec();
    }
    states
}

/// Per-step time (s): each step's median over `reps` passes, then median and p99 over the
/// steps; and the first inputs of the last pass.
fn step_times(
    ctl: &mut dyn Controller,
    c: &Case,
    states: &[Vec<f64>],
    reps: usize,
) -> ([f64; 2], Vec<f64>) {
    let nu = c.bounds.lower.len();
    let mut u = vec![0.0; nu];
    let mut first = vec![0.0; nu * states.len()];
    let mut per = vec![Vec::with_capacity(reps); states.len()];
    for _ in 0..reps {
        ctl.reset();
        for (k, x) in states.iter().enumerate() {
            let t = Instant::now();
            black_box(ctl.step(black_box(x), black_box(&c.r), &mut u));
            per[k].push(t.elapsed().as_secs_f64());
            first[k * nu..(k + 1) * nu].copy_from_slice(&u);
        }
    }
    let mut med: Vec<f64> = per
        .iter_mut()
        .map(|v| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        })
        .collect();
    med.sort_by(f64::total_cmp);
    let q = |p: f64| med[((med.len() - 1) as f64 * p).round() as usize];
    ([q(0.5), q(0.99)], first)
}

fn us(t: f64) -> String {
    if t >= 1e-3 {
        format!("{:.2} ms", t * 1e3)
    } else {
        format!("{:.1} us", t * 1e6)
    }
}

fn table(reps: usize) {
    println!("| drones | horizon | dense `Mpc::new` | sparse `new` | dense median | dense p99 | sparse median | sparse p99 | sparse median / N | sparse iterations (median) | max abs U0 dense - sparse |");
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (team, horizon) in table_configs() {
        let c = case(team, horizon);
        let t0 = Instant::now();
        let mut d = Mpc::new("dense", &c.sys, &c.bounds, c.settings.clone()).unwrap();
        let dense_setup = t0.elapsed().as_secs_f64();
        let t0 = Instant::now();
        let mut s = SparseMpc::new(
            "sparse",
            &c.sys,
            &c.bounds,
            &c.settings,
            RiccatiSettings::default(),
        )
        .unwrap();
        let sparse_setup = t0.elapsed().as_secs_f64();
        let states = run_states(&c, &mut s);
        let mut iters: Vec<u32> = vec![];
        s.reset();
        let mut u = vec![0.0; c.bounds.lower.len()];
        for x in &states {
            iters.push(s.step(x, &c.r, &mut u).iterations);
        }
        iters.sort();
        let reps_here = if horizon >= 100 || team >= 16 {
            reps.div_ceil(3)
        } else {
            reps
        };
        let ([dm, dp], ud) = step_times(&mut d, &c, &states, reps_here);
        let ([sm, sp], usp) = step_times(&mut s, &c, &states, reps_here);
        let diff = ud
            .iter()
            .zip(&usp)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        println!(
            "| {team} | {horizon} | {} | {} | {} | {} | {} | {} | {:.2} us | {} | {diff:.1e} |",
            us(dense_setup),
            us(sparse_setup),
            us(dm),
            us(dp),
            us(sm),
            us(sp),
            sm * 1e6 / horizon as f64,
            iters[iters.len() / 2],
        );
    }
}

/// One dense step, never inlined, so callgrind's `--dump-after` sees it return.
#[inline(never)]
fn callgrind_dense_step(c: &mut dyn Controller, x: &[f64], r: &[f64], u: &mut [f64]) -> u32 {
    black_box(c.step(black_box(x), black_box(r), u).iterations)
}

/// One sparse step (a separate symbol).
#[inline(never)]
fn callgrind_sparse_step(c: &mut dyn Controller, x: &[f64], r: &[f64], u: &mut [f64]) -> u32 {
    black_box(c.step(black_box(x), black_box(r), u).iterations)
}

/// Every table configuration's run once through each controller (dense first), in the
/// order of [`table_configs`]; prints the configurations for the script.
fn callgrind() {
    for (team, horizon) in table_configs() {
        let c = case(team, horizon);
        let mut d = Mpc::new("dense", &c.sys, &c.bounds, c.settings.clone()).unwrap();
        let mut s = SparseMpc::new(
            "sparse",
            &c.sys,
            &c.bounds,
            &c.settings,
            RiccatiSettings::default(),
        )
        .unwrap();
        let states = run_states(&c, &mut s);
        let mut u = vec![0.0; c.bounds.lower.len()];
        d.reset();
        for x in &states {
            callgrind_dense_step(&mut d, x, &c.r, &mut u);
        }
        s.reset();
        for x in &states {
            callgrind_sparse_step(&mut s, x, &c.r, &mut u);
        }
        println!("{team} {horizon} {}", states.len());
    }
}

fn criterion_benches(cr: &mut Criterion) {
    for (name, dense) in [("dense", true), ("sparse", false)] {
        let mut g = cr.benchmark_group(name);
        g.sample_size(10)
            .warm_up_time(Duration::from_millis(300))
            .measurement_time(Duration::from_secs(1));
        for team in TEAMS {
            for horizon in HORIZONS {
                let fits = if dense {
                    dense_fits(team, horizon)
                } else {
                    sparse_fits(team, horizon) && team <= 16
                };
                if !fits {
                    continue;
                }
                let c = case(team, horizon);
                let (d, s) = controllers(&c, dense);
                let mut ctl: Box<dyn Controller> = match d {
                    Some(d) => Box::new(d),
                    None => Box::new(s),
                };
                let mut u = vec![0.0; c.bounds.lower.len()];
                g.bench_function(format!("team{team}/h{horizon}"), |b| {
                    b.iter(|| cold_step(ctl.as_mut(), &c, &mut u))
                });
            }
        }
        g.finish();
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "table") {
        let reps = args.get(i + 1).and_then(|r| r.parse().ok()).unwrap_or(9);
        table(reps);
        return;
    }
    if args.iter().any(|a| a == "callgrind") {
        callgrind();
        return;
    }
    let mut cr = Criterion::default().configure_from_args();
    criterion_benches(&mut cr);
    cr.final_summary();
}
