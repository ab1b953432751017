//! Controller step benchmarks on the QPs of the fig5 run: colift's solver beside Clarabel,
//! each with its accuracy against a tight Clarabel reference; and horizon scaling.
//!
//! Run: `cargo bench --bench mpc`. (OSQP is not compared: the osqp crate needs cmake or
//! network access at build time, neither of which a fresh machine here has.)

#[path = "support/oracle.rs"]
mod oracle;

use colift::control::{dlqr, Controller, InputBounds, LqrController, Mpc, MpcSettings};
use colift::lti::c2d;
use colift::model::{paper_linear, Params};
use colift::scenario::{builtin, PlantKind};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::hint::black_box;

type States = Vec<(Vec<f64>, Vec<f64>)>;

fn fig5_states() -> States {
    let sc = builtin("fig5").unwrap();
    sc.execute(PlantKind::Discrete, None).unwrap()[0]
        .1
        .samples
        .iter()
        .map(|s| (s.x.clone(), s.x_ref.clone()))
        .collect()
}

fn mpc(horizon: usize) -> Mpc {
    let sys = c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap();
    let mut s = MpcSettings::study(5, 1.0);
    s.horizon = horizon;
    Mpc::new("mpc", &sys, &InputBounds::study(2), s).unwrap()
}

/// Max |U_0 - U_0 reference| and max relative objective gap of a solver over the states.
fn accuracy(
    states: &States,
    mut solve: impl FnMut(&colift::control::CondensedQp, &[f64], &[f64]) -> nalgebra::DVector<f64>,
) -> (f64, f64) {
    let m = mpc(12);
    let (mut du, mut gap) = (0.0f64, 0.0f64);
    for (x, r) in states {
        let qp = m.qp(x, r);
        let std = oracle::standard(&qp);
        let (z_ref, _) = oracle::clarabel(&std, qp.h.nrows(), oracle::clarabel_settings(true));
        let z = solve(&qp, x, r);
        du = du.max((z[0] - z_ref[0]).abs()).max((z[1] - z_ref[1]).abs());
        gap = gap
            .max((qp.objective(&z) - qp.objective(&z_ref)) / qp.objective(&z_ref).abs().max(1.0));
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
    let mut u = [0.0; 2];
    let mut i = 0;
    group.bench_function("lqr_step", |b| {
        b.iter(|| {
            let (x, r) = &states[i % states.len()];
            i += 1;
            black_box(lqr.step(black_box(x), r, &mut u))
        })
    });
    // colift: the whole step (forming d, warm-started solve, input), states in run order.
    let mut m = mpc(12);
    let mut i = 0;
    group.bench_function("mpc_step/colift", |b| {
        b.iter(|| {
            let (x, r) = &states[i % states.len()];
            i += 1;
            black_box(m.step(black_box(x), r, &mut u))
        })
    });
    let qps: Vec<_> = states
        .iter()
        .map(|(x, r)| oracle::standard(&m.qp(x, r)))
        .collect();
    let nz = m.qp(&states[0].0, &states[0].1).h.nrows();
    let mut i = 0;
    group.bench_function("mpc_solve/clarabel-default", |b| {
        b.iter(|| {
            let q = &qps[i % qps.len()];
            i += 1;
            black_box(oracle::clarabel(q, nz, oracle::clarabel_settings(false)))
        })
    });
    group.finish();

    // Accuracy, printed beside the timings.
    let mut m = mpc(12);
    let colift = accuracy(&states, |_, x, r| {
        let mut u = [0.0; 2];
        m.step(x, r, &mut u);
        m.last_solution(x, r).0
    });
    let clarabel = accuracy(&states, |qp, _, _| {
        oracle::clarabel(
            &oracle::standard(qp),
            qp.h.nrows(),
            oracle::clarabel_settings(false),
        )
        .0
    });
    eprintln!("accuracy over {} fig5 QPs vs tight Clarabel (max |v0 - v0_ref| N, max objective gap): colift {colift:?}, clarabel-default {clarabel:?}", states.len());
}

fn horizon(c: &mut Criterion) {
    let states = fig5_states();
    let mut group = c.benchmark_group("mpc_step_horizon");
    for n in [6, 12, 25, 50, 100, 200] {
        let mut m = mpc(n);
        let mut u = [0.0; 2];
        let mut i = 0;
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                let (x, r) = &states[i % states.len()];
                i += 1;
                black_box(m.step(x, r, &mut u))
            })
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3)).warm_up_time(std::time::Duration::from_secs(1));
    targets = steps, horizon
}
criterion_main!(benches);
