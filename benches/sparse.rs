//! Dense (condensed, dual active set) against sparse (stage-wise, Riccati interior point)
//! MPC steps, over horizons and team sizes, on the exact model's linearization of each
//! `team-N` (the study's weights and bounds, the soft ball bound).
//!
//! ```text
//! cargo bench --bench sparse                 criterion, groups dense/sparse, ids teamN/hH
//!                                            (every step cold: the controller reset first)
//! cargo bench --bench sparse -- table [REP]  a Markdown table per configuration: set-up
//!                                            time and heap of each controller, per-step
//!                                            time median, p99 and cold first step, sparse
//!                                            time per stage, IPM iterations, the time of a
//!                                            sample when the model changes every sample
//!                                            (controller built + step), max |U0 dense -
//!                                            sparse| over the run
//! cargo bench --bench sparse -- callgrind    the same steps once, for
//!                                            benches/sparse_callgrind.sh (instructions)
//! ```
//!
//! The table's configurations: horizons 12, 25, 50, 100, 200 at 2 drones, and 2, 4, 8, 16
//! drones at horizons 12 and 50. Each runs a closed loop of 40 (`SPARSE_RUN`) samples on the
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
use std::alloc::{GlobalAlloc, Layout, System};
use std::hint::black_box;
use std::sync::atomic::{AtomicUsize, Ordering};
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

/// The interior point's settings: the defaults, with the shifted warm start when the
/// environment variable `SPARSE_WARM` is `1`.
fn ipm_settings() -> RiccatiSettings {
    RiccatiSettings {
        warm_start: std::env::var("SPARSE_WARM").is_ok_and(|v| v == "1"),
        ..RiccatiSettings::default()
    }
}

/// The sparse MPC of case `c` on model `sys`; the portable kernels when the environment
/// variable `SPARSE_PORTABLE` is `1` (to count the AVX2 build's gain).
fn sparse_mpc(c: &Case, sys: &DiscreteSs) -> SparseMpc {
    let mut s = SparseMpc::new("sparse", sys, &c.bounds, &c.settings, ipm_settings()).unwrap();
    if std::env::var("SPARSE_PORTABLE").is_ok_and(|v| v == "1") {
        s.solver_mut().set_avx2(false);
    }
    s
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
    let s = sparse_mpc(c, &c.sys);
    (d, s)
}

fn cold_step(ctl: &mut dyn Controller, c: &Case, u: &mut [f64]) -> u32 {
    ctl.reset();
    ctl.step(black_box(&c.x), black_box(&c.r), u).iterations
}

/// Samples of the closed loop of each table configuration (the environment variable
/// `SPARSE_RUN` sets another number).
fn run_len() -> usize {
    std::env::var("SPARSE_RUN")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(40)
}

/// The table's configurations `(drones, horizon)`; the environment variable
/// `SPARSE_CONFIGS` (e.g. `2x12,16x50`) selects others.
fn table_configs() -> Vec<(usize, usize)> {
    if let Ok(list) = std::env::var("SPARSE_CONFIGS") {
        return list
            .split(',')
            .map(|c| {
                let (t, h) = c
                    .trim()
                    .split_once('x')
                    .expect("SPARSE_CONFIGS: TEAMxHORIZON");
                (t.parse().expect("team"), h.parse().expect("horizon"))
            })
            .collect();
    }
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
    for _ in 0..run_len() {
        states.push(x.clone());
        ctl.step(&x, &c.r, &mut u);
        let next = &c.sys.a * nalgebra::DVector::from_column_slice(&x)
            + &c.sys.b * nalgebra::DVector::from_column_slice(&u);
        x = next.as_slice().to_vec();
    }
    states
}

/// Per-step time (s): each step's median over `reps` passes, then median and p99 over the
/// steps, and the first (cold: after `reset`) step's; and the first inputs of the last pass.
fn step_times(
    ctl: &mut dyn Controller,
    c: &Case,
    states: &[Vec<f64>],
    reps: usize,
) -> ([f64; 3], Vec<f64>) {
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
    let cold = med[0];
    med.sort_by(f64::total_cmp);
    let q = |p: f64| med[((med.len() - 1) as f64 * p).round() as usize];
    ([q(0.5), q(0.99), cold], first)
}

fn us(t: f64) -> String {
    if t >= 1.0 {
        format!("{t:.2} s")
    } else if t >= 1e-3 {
        format!("{:.2} ms", t * 1e3)
    } else {
        format!("{:.1} us", t * 1e6)
    }
}

fn mb(bytes: usize) -> String {
    if bytes >= 1 << 20 {
        format!("{:.1} MB", bytes as f64 / (1 << 20) as f64)
    } else {
        format!("{:.0} kB", bytes as f64 / 1024.0)
    }
}

/// Heap bytes live now (the bench's counting allocator).
fn live() -> usize {
    LIVE.load(Ordering::Relaxed)
}

/// A controller built by `build`, with its time (s), the heap it keeps (bytes) and the peak
/// heap above the start while it was built.
fn built<T>(build: impl FnOnce() -> T) -> (T, f64, usize, usize) {
    let before = live();
    PEAK.store(before, Ordering::Relaxed);
    let t0 = Instant::now();
    let v = build();
    let t = t0.elapsed().as_secs_f64();
    let kept = live().saturating_sub(before);
    let peak = PEAK.load(Ordering::Relaxed).saturating_sub(before);
    (v, t, kept, peak)
}

/// The model of sample `k` of a time-varying (re-linearized) run: `A (1 + 1e-4 (k + 1))`.
fn varied(sys: &DiscreteSs, k: usize) -> DiscreteSs {
    let mut s = sys.clone();
    s.a *= 1.0 + 1e-4 * (k + 1) as f64;
    s
}

/// Time (s) of one sample when the model changes every sample: the controller built for
/// that sample's model, then its step; the median over `samples` samples of the run.
fn varying_time(c: &Case, states: &[Vec<f64>], samples: usize, dense: bool) -> f64 {
    let mut u = vec![0.0; c.bounds.lower.len()];
    let mut t: Vec<f64> = states
        .iter()
        .take(samples)
        .enumerate()
        .map(|(k, x)| {
            let sys = varied(&c.sys, k);
            let t0 = Instant::now();
            if dense {
                let mut d = Mpc::new("dense", &sys, &c.bounds, c.settings.clone()).unwrap();
                black_box(d.step(x, &c.r, &mut u));
            } else {
                let mut s = sparse_mpc(c, &sys);
                black_box(s.step(x, &c.r, &mut u));
            }
            t0.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn table(reps: usize) {
    println!("| drones | horizon | states | dense `Mpc::new` | sparse `new` | dense memory (kept / peak in `new`) | sparse memory | dense step median / p99 / cold | sparse step median / p99 / cold | sparse median / N | sparse iterations (median) | model changing every step: dense / sparse | max abs U0 dense - sparse |");
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (team, horizon) in table_configs() {
        let c = case(team, horizon);
        let dense_ok = dense_fits(team, horizon);
        let big = horizon >= 100 || team >= 16;
        let reps_here = if big { reps.div_ceil(3) } else { reps };
        let (mut s, sparse_setup, sparse_kept, _) = built(|| sparse_mpc(&c, &c.sys));
        let states = run_states(&c, &mut s);
        let mut iters: Vec<u32> = vec![];
        s.reset();
        let mut u = vec![0.0; c.bounds.lower.len()];
        for x in &states {
            iters.push(s.step(x, &c.r, &mut u).iterations);
        }
        iters.sort();
        let ([sm, sp, sc], usp) = step_times(&mut s, &c, &states, reps_here);
        let samples = if big { 3 } else { 9 };
        let sv = varying_time(&c, &states, samples, false);
        let dense_cols = if dense_ok {
            let (mut d, dense_setup, dense_kept, dense_peak) =
                built(|| Mpc::new("dense", &c.sys, &c.bounds, c.settings.clone()).unwrap());
            let ([dm, dp, dc], ud) = step_times(&mut d, &c, &states, reps_here);
            drop(d);
            let dv = varying_time(&c, &states, samples, true);
            let diff = ud
                .iter()
                .zip(&usp)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            [
                us(dense_setup),
                format!("{} / {}", mb(dense_kept), mb(dense_peak)),
                format!("{} / {} / {}", us(dm), us(dp), us(dc)),
                us(dv),
                format!("{diff:.1e}"),
            ]
        } else {
            ["-".into(), "-".into(), "-".into(), "-".into(), "-".into()]
        };
        println!(
            "| {team} | {horizon} | {} | {} | {} | {} | {} | {} | {} / {} / {} | {:.2} us | {} | {} / {} | {} |",
            c.sys.a.nrows(),
            dense_cols[0],
            us(sparse_setup),
            dense_cols[1],
            mb(sparse_kept),
            dense_cols[2],
            us(sm),
            us(sp),
            us(sc),
            sm * 1e6 / horizon as f64,
            iters[iters.len() / 2],
            dense_cols[3],
            us(sv),
            dense_cols[4],
        );
    }
}

/// Counts the heap bytes live and their peak (for the memory columns).
struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is forwarded to the system allocator unchanged; only counters are kept.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let now = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
        PEAK.fetch_max(now, Ordering::Relaxed);
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        System.dealloc(ptr, layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size >= layout.size() {
            let now = LIVE.fetch_add(new_size - layout.size(), Ordering::Relaxed) + new_size
                - layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        } else {
            LIVE.fetch_sub(layout.size() - new_size, Ordering::Relaxed);
        }
        System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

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

/// A sample whose model changed: the dense MPC built for `sys` and its (cold) step.
#[inline(never)]
fn callgrind_dense_varying(c: &Case, sys: &DiscreteSs, x: &[f64], u: &mut [f64]) -> u32 {
    let mut d = Mpc::new("dense", sys, &c.bounds, c.settings.clone()).unwrap();
    black_box(d.step(black_box(x), black_box(&c.r), u).iterations)
}

/// The same for the sparse MPC.
#[inline(never)]
fn callgrind_sparse_varying(c: &Case, sys: &DiscreteSs, x: &[f64], u: &mut [f64]) -> u32 {
    let mut s = sparse_mpc(c, sys);
    black_box(s.step(black_box(x), black_box(&c.r), u).iterations)
}

/// Samples of each configuration with a changing model in the callgrind mode.
const VARYING: usize = 3;

/// Every table configuration's run once through each controller (dense first), in the
/// order of [`table_configs`], then [`VARYING`] samples with a changing model (each
/// controller built for that sample's model, then its step; the dense one only where it
/// fits); prints the configurations for the script (`drones horizon steps varying`).
fn callgrind() {
    for (team, horizon) in table_configs() {
        let c = case(team, horizon);
        let fits = dense_fits(team, horizon);
        let mut s = sparse_mpc(&c, &c.sys);
        let states = run_states(&c, &mut s);
        let mut u = vec![0.0; c.bounds.lower.len()];
        if fits {
            let mut d = Mpc::new("dense", &c.sys, &c.bounds, c.settings.clone()).unwrap();
            d.reset();
            for x in &states {
                callgrind_dense_step(&mut d, x, &c.r, &mut u);
            }
        }
        s.reset();
        for x in &states {
            callgrind_sparse_step(&mut s, x, &c.r, &mut u);
        }
        let varying = VARYING.min(states.len());
        for (k, x) in states.iter().take(varying).enumerate() {
            let sys = varied(&c.sys, k);
            if fits {
                callgrind_dense_varying(&c, &sys, x, &mut u);
            }
            callgrind_sparse_varying(&c, &sys, x, &mut u);
        }
        let (nd, vd) = if fits {
            (states.len(), varying)
        } else {
            (0, 0)
        };
        println!("{team} {horizon} {nd} {} {vd} {varying}", states.len());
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
