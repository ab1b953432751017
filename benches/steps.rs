//! Per-step measurement tools on the fig5 run (not a criterion bench; `benches/mpc.rs` is):
//!
//! ```text
//! cargo bench --bench steps -- times [REPEAT]     per-step wall times: median, p99, worst, cold, worst warm
//! cargo bench --bench steps -- callgrind [each-cold]
//!                                                 the steps for benches/callgrind.sh (per-step
//!                                                 instruction counts under valgrind); with
//!                                                 each-cold every MPC step is solved cold
//!                                                 (the controller reset before it)
//! cargo bench --bench steps -- iterations         active-set iterations per fig5 step, warm
//!                                                 (the run) and each solved cold; the slowest
//!                                                 warm steps
//! cargo bench --bench steps -- setup              Mpc::new time against the horizon
//! cargo bench --bench steps -- heap               the QP solver's storage against N
//! cargo bench --bench steps -- drones [REPEAT]    per-step wall times against the team size
//! cargo bench --bench steps -- export DIR         the 250 fig5 QPs as qp::QpFile JSON with
//!                                                 colift's U_0 (for benches/daqp/run.sh)
//! ```
//!
//! The word `normalized` among the arguments (`times 10 normalized`, `callgrind each-cold
//! normalized`, `iterations normalized`) builds every MPC with the QP solver's
//! `Entering::Normalized` instead of the default rule.
//!
//! The states are those of the fig5 run on the discrete plant, in run order, so the warm
//! starts are the run's.

use colift::control::{dlqr, Controller, InputBounds, LqrController, Mpc, MpcSettings};
use colift::lti::c2d;
use colift::model::{paper_linear, Ball, Multibody, Params, Quantity, StateLayout, Variant};
use colift::qp::Entering;
use colift::sim::{BallBound, LinearPlant, Setup, Simulator};
use std::hint::black_box;
use std::time::Instant;

type States = Vec<(Vec<f64>, Vec<f64>)>;

#[path = "support/fig5.rs"]
mod fig5;
use fig5::fig5_states;

/// The QP entering rule of every MPC built here (set once from the arguments).
static ENTERING: std::sync::OnceLock<Entering> = std::sync::OnceLock::new();

fn mpc(horizon: usize) -> Mpc {
    let sys = c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap();
    let mut s = MpcSettings::study(StateLayout::new(2), 1.0);
    s.horizon = horizon;
    let mut m = Mpc::new("mpc", &sys, &InputBounds::study(2), s).unwrap();
    m.set_entering(ENTERING.get().copied().unwrap_or_default());
    m
}

fn lqr() -> LqrController {
    let sys = c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap();
    let k = dlqr(
        &sys,
        &nalgebra::DMatrix::identity(10, 10),
        &(nalgebra::DMatrix::identity(2, 2) * 0.004),
    )
    .unwrap()
    .k;
    LqrController::new("lqr", &k, Some(InputBounds::study(2)))
}

/// One MPC step, never inlined and not a tail call, so callgrind's `--dump-after` sees it
/// return (one profile dump per step).
#[inline(never)]
fn fig5_one_step(c: &mut dyn Controller, x: &[f64], r: &[f64], u: &mut [f64]) -> u32 {
    let info = c.step(black_box(x), black_box(r), u);
    black_box(info.iterations)
}

/// The same for the LQR (a separate symbol, so its dumps can be told apart).
#[inline(never)]
fn fig5_one_lqr_step(c: &mut dyn Controller, x: &[f64], r: &[f64], u: &mut [f64]) -> u32 {
    let info = c.step(black_box(x), black_box(r), u);
    black_box(info.iterations)
}

/// The MPC of `n` drones on the exact model's linearization (`2 (1 + 2n)` states, `n`
/// inputs, N = 12, soft ball bound) and the states of its closed-loop run from all drones
/// 2.5 m above their references with the ball at 0.5 m (as `benches/mpc.rs`'s `drones`).
fn team(n: usize) -> (Mpc, States) {
    let mut p = Params::study();
    p.m_drones = vec![10.0; n];
    let layout = StateLayout::new(n);
    let model = Multibody::new(&p, Variant::Exact, Ball::Sliding).unwrap();
    let full = model.linearize().unwrap().full;
    let sys = c2d(&full, 0.2).unwrap();
    let settings = MpcSettings::study(layout, p.half_length);
    let mut m = Mpc::new("mpc", &sys, &InputBounds::study(n), settings).unwrap();
    let mut plant = LinearPlant::new("exact-linear", &full, 0.2, 1).unwrap();
    let (mut x0, mut r) = (vec![0.0; layout.n_states()], vec![0.0; layout.n_states()]);
    x0[layout.position(Quantity::BallPosition)] = 0.5;
    for i in 0..n {
        x0[layout.position(Quantity::Altitude(i))] = 4.5;
        r[layout.position(Quantity::Altitude(i))] = 2.0;
    }
    let ball = BallBound {
        index: layout.position(Quantity::BallPosition),
        half_length: p.half_length,
    };
    let setup = Setup {
        ts: 0.2,
        duration: 30.0,
        x0: &x0,
        x_ref: &r,
        events: &[],
        ball,
    };
    let run = Simulator::new(&mut plant, &mut m, setup).unwrap().run();
    let states = run
        .samples
        .iter()
        .map(|s| (s.x.clone(), s.x_ref.clone()))
        .collect();
    (m, states)
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

/// Per-step wall time (ns): each step's median over `repeat` passes of the whole run, then
/// median, p99 and worst over the steps, the cold first step, and the worst of the warm
/// steps (every step but the first).
fn times(c: &mut dyn Controller, states: &States, nu: usize, repeat: usize) -> [f64; 5] {
    let mut u = vec![0.0; nu];
    let u = &mut u[..];
    let mut per_step = vec![Vec::with_capacity(repeat); states.len()];
    for _ in 0..repeat {
        c.reset();
        for (k, (x, r)) in states.iter().enumerate() {
            let t = Instant::now();
            black_box(c.step(black_box(x), black_box(r), u));
            per_step[k].push(t.elapsed().as_nanos() as f64);
        }
    }
    let mut med: Vec<f64> = per_step
        .iter_mut()
        .map(|v| {
            v.sort_by(f64::total_cmp);
            quantile(v, 0.5)
        })
        .collect();
    let cold = med[0];
    let worst_warm = med[1..].iter().copied().fold(0.0, f64::max);
    med.sort_by(f64::total_cmp);
    [
        quantile(&med, 0.5),
        quantile(&med, 0.99),
        *med.last().unwrap(),
        cold,
        worst_warm,
    ]
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let normalized = args.iter().any(|a| a == "normalized");
    let rule = if normalized {
        Entering::Normalized
    } else {
        Entering::MostViolated
    };
    ENTERING.set(rule).unwrap();
    let args: Vec<String> = args.into_iter().filter(|a| a != "normalized").collect();
    let mode = args.first().map_or("times", String::as_str);
    let states = fig5_states();
    let mut u = [0.0; 2];
    match mode {
        "callgrind" => {
            let mut m = mpc(12);
            let each_cold = args.get(1).is_some_and(|a| a == "each-cold");
            for (x, r) in &states {
                if each_cold {
                    m.reset();
                }
                fig5_one_step(&mut m, x, r, &mut u);
            }
            let mut l = lqr();
            for (x, r) in &states {
                fig5_one_lqr_step(&mut l, x, r, &mut u);
            }
            eprintln!("{} steps of each", states.len());
        }
        "iterations" => {
            let (mut warm, mut cold) = (mpc(12), mpc(12));
            let (mut it_w, mut it_c) = (vec![], vec![]);
            for (x, r) in &states {
                it_w.push(warm.step(x, r, &mut u).iterations);
                cold.reset();
                it_c.push(cold.step(x, r, &mut u).iterations);
            }
            let stats = |v: &[u32]| {
                let mut s = v.to_vec();
                s.sort_unstable();
                let mean = s.iter().map(|&i| f64::from(i)).sum::<f64>() / s.len() as f64;
                let (med, max) = (s[s.len() / 2], s[s.len() - 1]);
                format!(
                    "first step {}, median {med}, max {max}, mean {mean:.2}",
                    v[0]
                )
            };
            println!("fig5 N = 12, active-set iterations per step");
            println!("warm (the run):          {}", stats(&it_w));
            println!("each solved cold:        {}", stats(&it_c));
            let mut order: Vec<usize> = (0..states.len()).collect();
            order.sort_by_key(|&k| (std::cmp::Reverse(it_w[k]), k));
            for &k in &order[..8] {
                println!(
                    "step {k:3} (t = {:4.1} s): {:2} iterations warm, {:2} cold",
                    k as f64 * 0.2,
                    it_w[k],
                    it_c[k]
                );
            }
        }
        "times" => {
            let repeat = args.get(1).map_or(200, |s| s.parse().unwrap());
            println!("per-step ns over {repeat} passes: median p99 worst cold warm-worst");
            let [a, b, c, d, e] = times(&mut lqr(), &states, 2, repeat);
            println!("lqr        {a:8.0} {b:8.0} {c:8.0} {d:8.0} {e:8.0}");
            for n in [12, 6, 25, 50, 100, 200] {
                let rep = if n >= 100 { repeat / 4 } else { repeat }.max(3);
                let [a, b, c, d, e] = times(&mut mpc(n), &states, 2, rep);
                println!("mpc N={n:<4} {a:8.0} {b:8.0} {c:8.0} {d:8.0} {e:8.0}");
            }
        }
        "drones" => {
            let repeat = args.get(1).map_or(50, |s| s.parse().unwrap());
            println!(
                "per-step ns over {repeat} passes (N = 12): median p99 worst cold warm-worst; Mpc::new"
            );
            for n in [2, 3, 4, 6, 8, 12, 16] {
                let t = Instant::now();
                let (mut m, states) = team(n);
                let built = t.elapsed().as_secs_f64();
                let [a, b, c, d, e] = times(&mut m, &states, n, repeat);
                println!(
                    "drones {n:<3} {a:8.0} {b:8.0} {c:8.0} {d:8.0} {e:8.0}  (set-up and run {:.1} ms)",
                    built * 1e3
                );
            }
        }
        "heap" => {
            println!("QP solver storage (D as stored, its factor's workspace, work vectors):");
            for n in [12, 50, 100, 200] {
                let m = mpc(n);
                println!("  N = {n:<4} {:>12} bytes", m.solver_bytes());
            }
        }
        "setup" => {
            for n in [12, 50, 100, 200] {
                let mut best = f64::INFINITY;
                for _ in 0..3 {
                    let t = Instant::now();
                    black_box(mpc(n));
                    best = best.min(t.elapsed().as_secs_f64());
                }
                println!("Mpc::new N = {n}: {:.2} ms (best of 3)", best * 1e3);
            }
        }
        "export" => {
            let dir = std::path::PathBuf::from(args.get(1).expect("export DIR"));
            std::fs::create_dir_all(&dir).unwrap();
            let mut m = mpc(12);
            for (k, (x, r)) in states.iter().enumerate() {
                // The QP of this step (its U_prev is the last step's input), then the step.
                let qp = m.qp(x, r);
                m.step(x, r, &mut u);
                let z = m.last_solution(x, r).0;
                let problem = qp.to_problem(Default::default()).unwrap();
                let mut file = colift::qp::QpFile::from_problem(&problem, None, Some(z.as_slice()));
                file.description = format!("fig5 step {k}, N = 12; solution: colift's z");
                let path = dir.join(format!("{k:03}.json"));
                std::fs::write(&path, serde_json::to_string(&file).unwrap()).unwrap();
            }
            eprintln!("{} QPs written to {}", states.len(), dir.display());
        }
        other => {
            eprintln!(
                "unknown mode {other}: times | drones | callgrind | iterations | heap | setup | export DIR"
            );
            std::process::exit(2);
        }
    }
}
