//! Dense (condensed, dual active set) against sparse (stage-wise, Riccati interior point)
//! MPC steps, over horizons and team sizes, on the exact model's linearization of each
//! `team-N` (the study's weights and bounds, the soft ball bound), from the team
//! scenario's disturbed state (ball at `L/2`, drone 1 at 1.2 m, references 2 m). Every
//! step is cold (the controller reset first), so a step is one whole solve.
//!
//! ```text
//! cargo bench --bench sparse                 criterion, groups dense/sparse, ids teamN/hH
//! cargo bench --bench sparse -- table [REP]  a Markdown table: median per step of each
//!                                            solver, iterations, |U0 dense - sparse|
//! ```
//!
//! A combination is skipped where the dense set-up is out of reach (`nu N > 1600`, a
//! condensed Hessian above that size) or where one sparse solve costs more than about
//! 2e10 flops (`30 N nx^3`); the table says so.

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

fn median_time(ctl: &mut dyn Controller, c: &Case, reps: usize) -> Duration {
    let mut u = vec![0.0; c.bounds.lower.len()];
    let mut t: Vec<Duration> = (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            cold_step(ctl, c, &mut u);
            t0.elapsed()
        })
        .collect();
    t.sort();
    t[reps / 2]
}

fn table(reps: usize) {
    println!("| drones | horizon | dense set-up | dense step | dense iter | sparse step | sparse iter | sparse per stage | abs U0 diff |");
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for team in TEAMS {
        for horizon in HORIZONS {
            let (df, sf) = (dense_fits(team, horizon), sparse_fits(team, horizon));
            if !df && !sf {
                println!("| {team} | {horizon} | - | skipped | | skipped | | | |");
                continue;
            }
            let c = case(team, horizon);
            let t0 = Instant::now();
            let (mut d, mut s) = controllers(&c, df);
            let setup = t0.elapsed();
            let nu = c.bounds.lower.len();
            let (mut ud, mut us) = (vec![0.0; nu], vec![0.0; nu]);
            let reps_here = if sf && team >= 32 { 3 } else { reps };
            let (dt, di) = match d.as_mut() {
                Some(d) => {
                    let it = cold_step(d, &c, &mut ud);
                    (Some(median_time(d, &c, reps_here)), it)
                }
                None => (None, 0),
            };
            let (st, si) = if sf {
                let it = cold_step(&mut s, &c, &mut us);
                (Some(median_time(&mut s, &c, reps_here)), it)
            } else {
                (None, 0)
            };
            let diff = if d.is_some() && sf {
                format!(
                    "{:.1e}",
                    ud.iter()
                        .zip(&us)
                        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
                )
            } else {
                String::new()
            };
            let ms = |t: Option<Duration>| {
                t.map_or("skipped".into(), |t| {
                    format!("{:.3} ms", t.as_secs_f64() * 1e3)
                })
            };
            println!(
                "| {team} | {horizon} | {} | {} | {} | {} | {} | {} | {diff} |",
                if df {
                    format!("{:.1} ms", setup.as_secs_f64() * 1e3)
                } else {
                    "-".into()
                },
                ms(dt),
                if df { di.to_string() } else { String::new() },
                ms(st),
                if sf { si.to_string() } else { String::new() },
                st.map_or(String::new(), |t| format!(
                    "{:.1} us",
                    t.as_secs_f64() * 1e6 / horizon as f64
                )),
            );
        }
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
    let mut cr = Criterion::default().configure_from_args();
    criterion_benches(&mut cr);
    cr.final_summary();
}
