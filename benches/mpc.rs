//! Controller step benchmarks on the QPs of the fig5 run: colift's solver beside Clarabel,
//! each with its accuracy against a tight Clarabel reference; and horizon scaling.
//!
//! Run: `cargo bench --bench mpc`, or `cargo bench --bench mpc --features osqp` to add OSQP
//! (its C sources build with cmake). The group `mpc_setup` times `Mpc::new` against the
//! horizon and the team size; two modes outside criterion measure the same set-ups:
//!
//! ```text
//! cargo bench --bench mpc -- setup-times [REPEAT]   Mpc::new median and min (ms) over REPEAT
//!                                                   builds (default 7) of each design
//! cargo bench --bench mpc -- setup-once horizon N   one Mpc::new (fig5 at horizon N), for
//! cargo bench --bench mpc -- setup-once drones N    valgrind --toggle-collect='*setup_once*'
//! cargo bench --bench mpc -- dual-storage [N ..]    the dual Hessian stored and implicit
//!                                                   (fig5, default N = 50 100 200 400):
//!                                                   bytes, Mpc::new, steps, U_0 agreement
//! cargo bench --bench mpc -- setup-once-implicit N  one Mpc::new, fig5, implicit dual Hessian
//! ```

#[path = "support/oracle.rs"]
mod oracle;

use colift::control::{
    dlqr, CondensedQp, Controller, DualStorage, InputBounds, LqrController, Mpc, MpcSettings,
    StepStatus,
};
use colift::lti::{c2d, DiscreteSs};
use colift::model::{paper_linear, Ball, Multibody, Params, Quantity, StateLayout, Variant};
use colift::sim::{BallBound, LinearPlant, Setup, Simulator};
use criterion::{criterion_group, Criterion};
use nalgebra::DVector;
use std::hint::black_box;

type States = Vec<(Vec<f64>, Vec<f64>)>;

#[path = "support/fig5.rs"]
mod fig5;
use fig5::fig5_states;

/// What `Mpc::new` takes: the system, its input bounds and the settings.
type Design = (DiscreteSs, InputBounds, MpcSettings);

/// The fig5 MPC (the study's settings, soft ball bound) at horizon `horizon`.
fn fig5_design(horizon: usize) -> Design {
    let sys = c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap();
    let mut s = MpcSettings::study(StateLayout::new(2), 1.0);
    s.horizon = horizon;
    (sys, InputBounds::study(2), s)
}

/// The MPC of `n` drones on the exact model's linearization (`2 (1 + 2n)` states, `n`
/// inputs, N = 12, soft ball bound), and the continuous model it was discretized from.
fn team_design(n: usize) -> (Design, colift::lti::ContinuousSs) {
    let mut p = Params::study();
    p.m_drones = vec![10.0; n];
    let layout = StateLayout::new(n);
    let model = Multibody::new(&p, Variant::Exact, Ball::Sliding).unwrap();
    let full = model.linearize().unwrap().full;
    let sys = c2d(&full, 0.2).unwrap();
    let settings = MpcSettings::study(layout, p.half_length);
    ((sys, InputBounds::study(n), settings), full)
}

fn build(d: &Design) -> Mpc {
    Mpc::new("mpc", &d.0, &d.1, d.2.clone()).unwrap()
}

fn mpc(horizon: usize) -> Mpc {
    build(&fig5_design(horizon))
}

/// A solve of one standard-form QP: the condensed variables and whether the solver said
/// it solved the problem.
type Solve = Box<dyn FnMut(&oracle::Standard) -> (DVector<f64>, bool)>;

/// An established solver on the recorded QPs: its name and its solve (called on the QPs in
/// run order, so a solver may warm-start).
type Reference = (&'static str, Solve);

fn references(first: &oracle::Standard, nz: usize) -> Vec<Reference> {
    let clarabel = |tol: Option<f64>| {
        Box::new(move |q: &oracle::Standard| {
            oracle::clarabel(q, nz, oracle::clarabel_settings(tol))
        }) as Solve
    };
    #[allow(unused_mut)]
    let mut solvers: Vec<Reference> = vec![
        ("clarabel-default", clarabel(None)),
        ("clarabel-1e-10", clarabel(Some(1e-10))),
    ];
    #[cfg(feature = "osqp")]
    for (name, tight) in [("osqp-default", false), ("osqp-1e-10-polish", true)] {
        let mut s = oracle::Osqp::new(first, nz, tight);
        solvers.push((name, Box::new(move |q: &oracle::Standard| s.solve(q))));
    }
    #[cfg(not(feature = "osqp"))]
    let _ = first;
    solvers
}

/// Max |U_0 - U_0 reference| (N) and max relative objective gap of the solutions `z`
/// against the tight references (a non-finite solution counts as infinitely far).
fn accuracy(qps: &[CondensedQp], z: &[DVector<f64>], z_ref: &[DVector<f64>]) -> (f64, f64) {
    // The larger of the two, a NaN counting as infinitely large.
    let worse = |a: f64, b: f64| a.max(if b.is_nan() { f64::INFINITY } else { b });
    let (mut du, mut gap) = (0.0f64, 0.0f64);
    for ((qp, z), z_ref) in qps.iter().zip(z).zip(z_ref) {
        du = worse(worse(du, (z[0] - z_ref[0]).abs()), (z[1] - z_ref[1]).abs());
        let reference = qp.objective(z_ref);
        gap = worse(
            gap,
            (qp.objective(z) - reference) / reference.abs().max(1.0),
        );
    }
    (du, gap)
}

fn steps(c: &mut Criterion) {
    let states = fig5_states();
    let sys = c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap();
    let k = dlqr(
        &sys,
        &nalgebra::DMatrix::identity(10, 10),
        &(nalgebra::DMatrix::identity(2, 2) * 0.004),
    )
    .unwrap()
    .k;
    let mut group = c.benchmark_group("fig5_step");
    let mut lqr = LqrController::new("lqr", &k, Some(InputBounds::study(2)));
    bench_steps(&mut group, "lqr_step", &mut lqr, &states, 2);
    // colift: the whole step (forming d, warm-started solve, input), states in run order.
    let mut m = mpc(12);
    bench_steps(&mut group, "mpc_step/colift", &mut m, &states, 2);
    // The established solvers on the same QPs, in run order (solve only: the QP data are
    // formed outside the timing).
    let qps: Vec<CondensedQp> = states.iter().map(|(x, r)| m.qp(x, r)).collect();
    let std: Vec<oracle::Standard> = qps.iter().map(oracle::standard).collect();
    let nz = qps[0].h.nrows();
    for (name, mut solve) in references(&std[0], nz) {
        let mut i = 0;
        group.bench_function(format!("mpc_solve/{name}"), |b| {
            b.iter(|| {
                let q = &std[i % std.len()];
                i += 1;
                black_box(solve(q))
            })
        });
    }
    group.finish();

    // Accuracy over the whole run, against tight Clarabel, printed beside the timings.
    let z_ref: Vec<DVector<f64>> = std
        .iter()
        .map(|q| {
            let (z, ok) = oracle::clarabel(
                q,
                nz,
                oracle::clarabel_settings(Some(oracle::REFERENCE_TOLERANCE)),
            );
            assert!(ok, "reference solve failed");
            z
        })
        .collect();
    let mut m = mpc(12);
    let mut u = [0.0; 2];
    let mut colift_unsolved = 0;
    let ours: Vec<DVector<f64>> = states
        .iter()
        .map(|(x, r)| {
            let info = m.step(x, r, &mut u);
            colift_unsolved += usize::from(info.status != StepStatus::Solved);
            m.last_solution(x, r).0
        })
        .collect();
    eprintln!(
        "\naccuracy over {} fig5 QPs against Clarabel at {:e}: max |U0 - U0_ref| N, max relative objective gap, QPs not reported solved",
        qps.len(),
        oracle::REFERENCE_TOLERANCE
    );
    let (du, gap) = accuracy(&qps, &ours, &z_ref);
    eprintln!(
        "  {:<20} {du:>10.2e} {gap:>10.2e} {colift_unsolved:>5}",
        "colift"
    );
    for (name, mut solve) in references(&std[0], nz) {
        let (z, ok): (Vec<DVector<f64>>, Vec<bool>) = std.iter().map(&mut solve).unzip();
        let (du, gap) = accuracy(&qps, &z, &z_ref);
        let unsolved = ok.iter().filter(|&&o| !o).count();
        eprintln!("  {name:<20} {du:>10.2e} {gap:>10.2e} {unsolved:>5}");
    }
}

fn horizon(c: &mut Criterion) {
    let states = fig5_states();
    let mut group = c.benchmark_group("mpc_step_horizon");
    for n in [6, 12, 25, 50, 100, 200] {
        let mut m = mpc(n);
        bench_steps(&mut group, &n.to_string(), &mut m, &states, 2);
    }
    group.finish();
}

/// Times whole controller steps over `states` in run order (warm starts as in the run).
fn bench_steps(
    group: &mut criterion::BenchmarkGroup<criterion::measurement::WallTime>,
    name: &str,
    controller: &mut dyn Controller,
    states: &States,
    n_inputs: usize,
) {
    let mut u = vec![0.0; n_inputs];
    let mut i = 0;
    group.bench_function(name, |b| {
        b.iter(|| {
            let (x, r) = &states[i % states.len()];
            i += 1;
            black_box(controller.step(black_box(x), r, &mut u))
        })
    });
}

/// Step time against the number of drones: the exact model's linearization in the study's
/// coordinates (`2 (1 + 2n)` states, `n` inputs), N = 12, soft ball bound, over a closed-loop
/// run from all drones 2.5 m above their references with the ball at 0.5 m.
fn drones(c: &mut Criterion) {
    let mut group = c.benchmark_group("mpc_step_drones");
    for n in [2, 3, 4, 6, 8] {
        let p = Params::study();
        let layout = StateLayout::new(n);
        let (design, full) = team_design(n);
        let mut m = build(&design);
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
        let states: States = run
            .samples
            .iter()
            .map(|s| (s.x.clone(), s.x_ref.clone()))
            .collect();
        bench_steps(&mut group, &n.to_string(), &mut m, &states, n);
    }
    group.finish();
}

/// The designs whose set-up is measured: fig5 against the horizon, then the team sizes.
fn setup_designs() -> Vec<(String, Design)> {
    let mut out: Vec<(String, Design)> = [12, 25, 50, 100, 200]
        .into_iter()
        .map(|n| (format!("horizon/{n}"), fig5_design(n)))
        .collect();
    for n in [2, 4, 8, 16] {
        out.push((format!("drones/{n}"), team_design(n).0));
    }
    out
}

/// `Mpc::new` against the horizon (fig5) and the team size (N = 12).
fn setup(c: &mut Criterion) {
    let mut group = c.benchmark_group("mpc_setup");
    group.sample_size(10);
    for (name, design) in setup_designs() {
        group.bench_function(name, |b| b.iter(|| black_box(build(black_box(&design)))));
    }
    group.finish();
}

/// One `Mpc::new`, never inlined, for callgrind's `--toggle-collect`.
#[inline(never)]
fn setup_once(d: &Design) -> Mpc {
    build(black_box(d))
}

/// One fig5 set-up at horizon `n` with `storage`, never inlined (callgrind).
#[inline(never)]
fn setup_once_with(n: usize, storage: DualStorage) -> Mpc {
    build_with(black_box(n), storage).0
}

/// `Mpc::new`'s median and min over `repeat` builds of each design (ms).
fn setup_times(repeat: usize) {
    println!("Mpc::new over {repeat} builds: median, min (ms)");
    for (name, design) in setup_designs() {
        let mut t: Vec<f64> = (0..repeat)
            .map(|_| {
                let start = std::time::Instant::now();
                black_box(build(black_box(&design)));
                start.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        t.sort_by(f64::total_cmp);
        println!("{name:<12} {:10.3} {:10.3}", t[t.len() / 2], t[0]);
    }
}

/// The fig5 MPC at horizon `n` with the dual Hessian kept as `storage`, and its set-up time.
fn build_with(n: usize, storage: DualStorage) -> (Mpc, f64) {
    let (sys, bounds, s) = fig5_design(n);
    let start = std::time::Instant::now();
    let m = s
        .builder(&sys, &bounds)
        .dual_hessian(storage)
        .build("mpc")
        .unwrap();
    (m, start.elapsed().as_secs_f64() * 1e3)
}

/// Step times (us) of `m` over `states` in order: the first (cold), the median, the worst;
/// and every `U_0`.
fn timed_steps(m: &mut Mpc, states: &States) -> (f64, f64, f64, Vec<[f64; 2]>) {
    let mut u = [0.0; 2];
    let mut us = Vec::with_capacity(states.len());
    let mut t: Vec<f64> = states
        .iter()
        .map(|(x, r)| {
            let start = std::time::Instant::now();
            black_box(m.step(black_box(x), r, &mut u));
            let dt = start.elapsed().as_secs_f64() * 1e6;
            us.push(u);
            dt
        })
        .collect();
    let first = t[0];
    t.sort_by(f64::total_cmp);
    (first, t[t.len() / 2], t[t.len() - 1], us)
}

/// The states of a closed loop of the fig5 MPC at horizon `n` (stored `D`) on the linear
/// plant from the ball at 0.9 m moving at 0.8 m/s, the drones 0.5 m apart in altitude:
/// the soft ball bound active on the first steps.
fn hard_states(n: usize, steps: usize) -> States {
    let sys = c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap();
    let layout = StateLayout::new(2);
    let (mut m, _) = build_with(n, DualStorage::Stored);
    let mut x = DVector::zeros(10);
    x[layout.position(Quantity::BallPosition)] = 0.9;
    x[layout.rate(Quantity::BallPosition)] = 0.8;
    x[layout.position(Quantity::Altitude(0))] = 0.5;
    x[layout.position(Quantity::Altitude(1))] = -0.5;
    let r = vec![0.0; 10];
    let mut u = [0.0; 2];
    let mut out = vec![];
    for _ in 0..steps {
        out.push((x.as_slice().to_vec(), r.clone()));
        m.step(x.as_slice(), &r, &mut u);
        x = &sys.a * &x + &sys.b * DVector::from_column_slice(&u);
    }
    out
}

/// The dual Hessian stored (its distinct block) and implicit (columns on demand, the
/// default cache) on fig5 at each horizon: its bytes and the solver's, `Mpc::new` (median
/// of 3), the steps over the fig5 run's states and over a closed loop that makes the ball
/// bound active (cold first step, median, worst; us), and the largest `U_0` difference.
fn dual_storage(horizons: &[usize]) {
    let fig5 = fig5_states();
    println!(
        "fig5, dual Hessian stored | implicit ({} cached columns)",
        DualStorage::DEFAULT_SLOTS
    );
    println!(
        "{:>4} {:>7} {:>10} {:>10} {:>9} | {:>8} {:>8} {:>8} | {:>8} {:>8} {:>8} | {:>8}",
        "N",
        "storage",
        "D bytes",
        "solver B",
        "setup ms",
        "cold us",
        "med us",
        "worst us",
        "hard 1st",
        "hard med",
        "hard max",
        "dU0 N"
    );
    for &n in horizons {
        let hard = hard_states(n, 40);
        let mut first: Option<(Vec<[f64; 2]>, Vec<[f64; 2]>)> = None;
        for storage in [
            DualStorage::Stored,
            DualStorage::Implicit {
                slots: DualStorage::DEFAULT_SLOTS,
            },
        ] {
            let mut setup: Vec<f64> = (0..3).map(|_| build_with(n, storage).1).collect();
            setup.sort_by(f64::total_cmp);
            let (mut m, _) = build_with(n, storage);
            let bytes = (m.dual_hessian_bytes(), m.solver_bytes());
            let (c, med, worst, u_fig5) = timed_steps(&mut m, &fig5);
            let cols = m.dual_columns_formed();
            let (mut m, _) = build_with(n, storage);
            let (hc, hmed, hworst, u_hard) = timed_steps(&mut m, &hard);
            let hcols = m.dual_columns_formed();
            let diff = match &first {
                None => {
                    first = Some((u_fig5, u_hard));
                    0.0
                }
                Some((a, b)) => a
                    .iter()
                    .zip(&u_fig5)
                    .chain(b.iter().zip(&u_hard))
                    .flat_map(|(p, q)| (0..2).map(move |j| (p[j] - q[j]).abs()))
                    .fold(0.0, f64::max),
            };
            let name = if matches!(storage, DualStorage::Stored) {
                "stored"
            } else {
                "implicit"
            };
            println!(
                "{n:>4} {name:>7} {:>10} {:>10} {:>9.2} | {c:>8.2} {med:>8.2} {worst:>8.2} {cols:>5} | {hc:>8.2} {hmed:>8.2} {hworst:>8.2} {hcols:>5} | {diff:>8.1e}",
                bytes.0, bytes.1, setup[1]
            );
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3)).warm_up_time(std::time::Duration::from_secs(1));
    targets = steps, horizon, drones, setup
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let usage = "setup-once horizon N | setup-once drones N";
    match args.first().map(String::as_str) {
        Some("setup-times") => {
            setup_times(args.get(1).map_or(7, |s| s.parse().expect("REPEAT")));
        }
        Some("dual-storage") => {
            let horizons: Vec<usize> = args[1..]
                .iter()
                .map(|s| s.parse().expect("dual-storage [N ..]"))
                .collect();
            if horizons.is_empty() {
                dual_storage(&[50, 100, 200, 400]);
            } else {
                dual_storage(&horizons);
            }
        }
        Some("setup-once-implicit") => {
            let n: usize = args
                .get(1)
                .and_then(|s| s.parse().ok())
                .expect("setup-once-implicit N");
            black_box(setup_once_with(
                n,
                DualStorage::Implicit {
                    slots: DualStorage::DEFAULT_SLOTS,
                },
            ));
        }
        Some("setup-once") => {
            let n: usize = args.get(2).and_then(|s| s.parse().ok()).expect(usage);
            let design = match args.get(1).map(String::as_str) {
                Some("horizon") => fig5_design(n),
                Some("drones") => team_design(n).0,
                _ => panic!("{usage}"),
            };
            black_box(setup_once(&design));
        }
        _ => {
            benches();
            Criterion::default().configure_from_args().final_summary();
        }
    }
}
