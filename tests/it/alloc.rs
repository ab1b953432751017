//! A control step allocates nothing: a counting allocator (per thread, so parallel tests
//! do not interfere) around steps of the MPC and the LQR over the fig5 run.

use colift::control::{Controller, InputBounds, LqrController, Mpc, MpcSettings};
use colift::lti::c2d;
use colift::model::{paper_linear, Params, StateLayout};
use colift::scenario::{builtin, PlantKind};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
    /// Bytes allocated and not freed by this thread, and their peak.
    static LIVE: Cell<(isize, isize)> = const { Cell::new((0, 0)) };
}

fn track(delta: isize) {
    let _ = LIVE.try_with(|c| {
        let (live, peak) = c.get();
        c.set((live + delta, peak.max(live + delta)));
    });
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        track(layout.size() as isize);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        track(-(layout.size() as isize));
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        track(size as isize - layout.size() as isize);
        unsafe { System.realloc(ptr, layout, size) }
    }
}

/// Peak bytes held by this thread while `f` runs, above what it held before.
pub fn peak_bytes<F: FnOnce()>(f: F) -> usize {
    let (start, _) = LIVE.with(|c| c.get());
    LIVE.with(|c| c.set((start, start)));
    f();
    let (_, peak) = LIVE.with(|c| c.get());
    (peak - start).max(0) as usize
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by this thread while `f` runs.
pub fn count<F: FnMut()>(mut f: F) -> usize {
    let before = ALLOCATIONS.with(|c| c.get());
    f();
    ALLOCATIONS.with(|c| c.get()) - before
}

#[test]
fn control_steps_allocate_nothing() {
    // The states the controllers see over fig5 (recorded beforehand: recording allocates).
    let states = super::support::fig5_states();
    let sys = study_sys();
    let mut soft = Mpc::new(
        "mpc",
        &sys,
        &InputBounds::study(2),
        MpcSettings::study(StateLayout::new(2), 1.0),
    )
    .unwrap();
    let mut quadratic_settings = MpcSettings::study(StateLayout::new(2), 1.0);
    quadratic_settings.state_bounds[0].softness = colift::control::Softness::Soft {
        l1: 100.0,
        quadratic: 10.0,
    };
    let mut quadratic =
        Mpc::new("mpc-q", &sys, &InputBounds::study(2), quadratic_settings).unwrap();
    let mut lqr = study_lqr(Some(InputBounds::study(2)));
    let controllers: [&mut dyn Controller; 3] = [&mut soft, &mut quadratic, &mut lqr];
    assert_eq!(
        count(|| drop(std::hint::black_box(vec![1u8]))),
        1,
        "the counter sees allocations"
    );
    for c in controllers {
        let mut u = [0.0; 2];
        let n = count(|| {
            for (x, r) in &states {
                c.step(x, r, &mut u);
            }
        });
        assert_eq!(
            n,
            0,
            "{} allocated {n} times over {} steps",
            c.label(),
            states.len()
        );
    }
}

/// Every fig5 step solved cold (the controller reset before it) allocates nothing under
/// either cold start ([`colift::qp::ColdStart`]).
#[test]
fn cold_solves_allocate_nothing_under_either_cold_start() {
    use colift::qp::ColdStart;
    let states = super::support::fig5_states();
    for cold in [ColdStart::Empty, ColdStart::Bulk] {
        let mut settings = MpcSettings::study(StateLayout::new(2), 1.0);
        settings.qp.cold_start = cold;
        let mut mpc = Mpc::new("mpc", &study_sys(), &InputBounds::study(2), settings).unwrap();
        let mut u = [0.0; 2];
        let n = count(|| {
            for (x, r) in &states {
                mpc.reset();
                mpc.step(x, r, &mut u);
            }
        });
        assert_eq!(
            n,
            0,
            "{cold:?}: {n} allocations over {} cold steps",
            states.len()
        );
    }
}

/// Bytes this thread holds now.
fn live_bytes() -> isize {
    LIVE.with(|c| c.get().0)
}

/// The study's plant, held over `Ts = 0.2`.
fn study_sys() -> colift::lti::DiscreteSs {
    c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap()
}

/// The study's LQR (`Q = I`, `R = 0.004 I`), saturated at `saturation` if given (without:
/// the ball stays on the beam).
fn study_lqr(saturation: Option<InputBounds>) -> LqrController {
    let k = colift::control::dlqr(
        &study_sys(),
        &nalgebra::DMatrix::identity(10, 10),
        &(nalgebra::DMatrix::identity(2, 2) * 0.004),
    )
    .unwrap()
    .k;
    LqrController::new("lqr", &k, saturation)
}

#[test]
fn a_linear_run_allocates_nothing_per_step() {
    use colift::report::{CsvWriter, MetricsAccumulator, StepTimes};
    use colift::sim::{LinearPlant, Observer, Simulator};
    let sc = builtin("fig3").unwrap();
    let sys = paper_linear(&Params::study()).unwrap();
    let layout = StateLayout::new(2);
    let mut counts = vec![];
    for substeps in [1, 40] {
        for duration in [10.0, 1000.0] {
            let mut plant = LinearPlant::new("p", &sys, 0.2, substeps).unwrap();
            let mut lqr = study_lqr(None);
            // 0.5 m above the reference: the ball stays on the beam (no crossing to record).
            let mut x0 = sc.x_ref.clone();
            x0[6] += 0.5;
            let setup = colift::sim::Setup {
                duration,
                x0: &x0,
                ..sc.sim_setup()
            };
            let mut sim = Simulator::new(&mut plant, &mut lqr, setup).unwrap();
            // The bare executor: the run's result (its final state) is all it allocates.
            let bare = count(|| {
                let run = sim.run_with(&mut []);
                assert!(run.stopped.is_none() && run.crossings.is_empty());
            });
            // With the streaming observers (CSV to nowhere, metrics, step times) built
            // beforehand: their buffers grow on the first rows, then never again.
            let mut csv = CsvWriter::new(std::io::sink(), layout, 0.2).unwrap();
            let mut metrics = MetricsAccumulator::new(layout, &sc.input_bounds);
            let mut timing = StepTimes::new();
            let observed = count(|| {
                let observers: &mut [&mut dyn Observer] =
                    &mut [&mut csv, &mut metrics, &mut timing];
                sim.run_with(observers);
            });
            assert_eq!(timing.stats().steps, sim.steps());
            counts.push((substeps, duration, bare, observed));
        }
    }
    for w in counts.chunks(2) {
        let ((s, d0, bare0, obs0), (_, d1, bare1, obs1)) = (w[0], w[1]);
        assert_eq!(
            (bare0, obs0),
            (bare1, obs1),
            "{s} sub-steps: allocations over {d0} s and {d1} s differ: {counts:?}"
        );
        assert!(bare0 <= 1 && obs0 <= 16, "{counts:?}");
    }
}

#[test]
fn memory_of_a_streamed_run_is_independent_of_its_length() {
    // fig5 (MPC and saturated LQR, events) on the paper-linear plant, streamed as
    // `colift simulate` streams it: the bytes held at the end of the run, and the peak, are
    // the same for 60 s and for 3000 s (15,000 steps; a step-time list would hold 120 kB).
    use colift::report::{CsvWriter, MetricsAccumulator, StepTimes};
    use colift::sim::Observer;
    let mut held = vec![];
    for duration in [60.0, 3000.0] {
        let mut sc = builtin("fig5").unwrap();
        sc.plant = PlantKind::PaperLinear;
        sc.duration = duration;
        let mut controllers = sc.controllers().unwrap();
        let layout = sc.layout();
        for c in &mut controllers {
            let before = live_bytes();
            let mut at_end = 0;
            let peak = peak_bytes(|| {
                let mut csv = CsvWriter::new(std::io::sink(), layout, sc.ts).unwrap();
                let mut metrics = MetricsAccumulator::new(layout, &sc.input_bounds);
                let mut timing = StepTimes::new();
                let observers: &mut [&mut dyn Observer] =
                    &mut [&mut csv, &mut metrics, &mut timing];
                let run = sc.run_observed(c.as_mut(), observers).unwrap();
                assert!(run.stopped.is_none());
                assert_eq!(timing.stats().steps, (duration / 0.2).round() as usize);
                at_end = live_bytes() - before;
                drop(run);
            });
            held.push((c.label().to_string(), duration, at_end, peak));
        }
    }
    assert_eq!(held.len(), 4);
    assert!(
        peak_bytes(|| drop(std::hint::black_box(vec![0u64; 15_000]))) >= 120_000,
        "the counter sees a step-time list"
    );
    for i in 0..2 {
        let (a, b) = (&held[i], &held[i + 2]);
        assert_eq!((a.2, a.3), (b.2, b.3), "{}: {held:?}", a.0);
    }
}

/// A builder-made MPC with output, rate and soft state bounds and a rate weight: its
/// steps (both entry points) and its plan allocate nothing.
#[test]
fn builder_mpc_steps_allocate_nothing() {
    use colift::control::{Reference, Softness, StateBound, StepParams};
    use nalgebra::DMatrix;
    let sys = study_sys();
    let bound = |index, lower, upper, softness| StateBound {
        index,
        lower,
        upper,
        softness,
    };
    let mut c = DMatrix::zeros(2, 10);
    c[(0, 5)] = 1.0;
    c[(1, 6)] = 1.0;
    let mut mpc = Mpc::builder(&sys, 12)
        .weights(DMatrix::identity(10, 10), DMatrix::identity(2, 2) * 0.004)
        .outputs(c, DMatrix::zeros(2, 2))
        .input_bounds(InputBounds::study(2))
        .state_bound(bound(
            5,
            -1.0,
            1.0,
            Softness::Soft {
                l1: 100.0,
                quadratic: 10.0,
            },
        ))
        .output_bound(bound(
            1,
            0.5,
            f64::INFINITY,
            Softness::Soft {
                l1: 50.0,
                quadratic: 0.0,
            },
        ))
        .rate_bound(bound(0, -8.0, 8.0, Softness::Hard))
        .rate_bound(bound(
            1,
            -8.0,
            8.0,
            Softness::Soft {
                l1: 20.0,
                quadratic: 1.0,
            },
        ))
        .rate_weight(DMatrix::identity(2, 2) * 0.001)
        .build("builder")
        .unwrap();
    let x = [0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 4.5, 3.5, 0.0, 0.0];
    let mut x_ref = [0.0; 10];
    (x_ref[6], x_ref[7]) = (2.0, 2.0);
    let mut u = [0.0; 2];
    let n = count(|| {
        for _ in 0..20 {
            mpc.step(&x, &x_ref, &mut u);
            let _ = mpc.plan().map(|p| p.inputs[0]);
            let _ = mpc.step_with(
                &StepParams {
                    x: &x,
                    reference: Reference::Output(&[0.0, 2.0]),
                    u_prev: &[1.0, -1.0],
                },
                &mut u,
            );
        }
    });
    assert_eq!(n, 0, "the builder-made MPC allocated {n} times");
}

/// An LQR designed for a one-sample delay: on `[x; u_prev]`, `u = -K [x - r; u_prev]`.
struct DelayLqr {
    k: nalgebra::DMatrix<f64>,
    prev: [f64; 2],
}

impl DelayLqr {
    fn new() -> Self {
        use nalgebra::DMatrix;
        let sys = study_sys();
        let mut a = DMatrix::zeros(12, 12);
        a.view_mut((0, 0), (10, 10)).copy_from(&sys.a);
        a.view_mut((0, 10), (10, 2)).copy_from(&sys.b);
        let mut b = DMatrix::zeros(12, 2);
        b[(10, 0)] = 1.0;
        b[(11, 1)] = 1.0;
        let d = colift::lti::DiscreteSs::new(a, b, 0.2).unwrap();
        let mut q = DMatrix::identity(12, 12);
        (q[(10, 10)], q[(11, 11)]) = (0.0, 0.0);
        let k = colift::control::dlqr(&d, &q, &(DMatrix::identity(2, 2) * 0.004))
            .unwrap()
            .k;
        DelayLqr { k, prev: [0.0; 2] }
    }
}

impl Controller for DelayLqr {
    fn label(&self) -> &str {
        "delay-lqr"
    }
    fn step(&mut self, x: &[f64], r: &[f64], u: &mut [f64]) -> colift::control::StepInfo {
        for (i, ui) in u.iter_mut().enumerate() {
            let mut v = 0.0;
            for j in 0..10 {
                v -= self.k[(i, j)] * (x[j] - r[j]);
            }
            for j in 0..2 {
                v -= self.k[(i, 10 + j)] * self.prev[j];
            }
            *ui = v;
        }
        self.prev = [u[0], u[1]];
        colift::control::StepInfo::static_law(false)
    }
    fn reset(&mut self) {
        self.prev = [0.0; 2];
    }
}

/// Imperfect drones and noisy measurements on the linear plants: a lift lag with a rate
/// limit (ramps split sub-steps at their kinks), bias, lift noise, a one-sample delay and
/// noise on every state, under an LQR designed for the delay. The loop allocates nothing
/// per step: the counts over 10 s and 1000 s are the same.
#[test]
fn a_run_with_imperfect_drones_and_noise_allocates_nothing_per_step() {
    use colift::sim::{Actuator, DroneActuator, LinearPlant, Sensing, Simulator};
    let sc = builtin("fig3").unwrap();
    let sys = paper_linear(&Params::study()).unwrap();
    let drone = DroneActuator {
        tau: 0.02,
        rate_limit: 200.0,
        bias: 0.4,
        noise_sd: 0.3,
        delay: 1,
    };
    let mut counts = vec![];
    for substeps in [1, 40] {
        for duration in [10.0, 1000.0] {
            let mut plant = LinearPlant::new("p", &sys, 0.2, substeps).unwrap();
            let mut lqr = DelayLqr::new();
            let mut x0 = sc.x_ref.clone();
            x0[6] += 0.2;
            let setup = colift::sim::Setup {
                duration,
                x0: &x0,
                ..sc.sim_setup()
            };
            let actuator = Actuator::new(&[drone; 2], 0.2, 3, 0).unwrap();
            let sensing = Sensing::new(&[1e-3; 10], 3, 0).unwrap();
            let mut sim = Simulator::new(&mut plant, &mut lqr, setup)
                .unwrap()
                .with_actuator(actuator)
                .unwrap()
                .with_sensing(sensing)
                .unwrap();
            let n = count(|| {
                let run = sim.run_with(&mut []);
                assert!(
                    run.stopped.is_none() && run.crossings.is_empty(),
                    "{:?} {:?} {:?}",
                    run.stopped,
                    run.crossings.first(),
                    run.peak_ball
                );
            });
            counts.push((substeps, duration, n));
        }
    }
    for w in counts.chunks(2) {
        assert_eq!(w[0].2, w[1].2, "{counts:?}");
        assert!(w[0].2 <= 1, "{counts:?}");
    }
}
