//! The closed-loop simulator: exactness at the samples, events, crossings, validation at
//! construction, the observer hooks, and the last CSV row of a failed run.

use colift::control::{Controller, StepInfo};
use colift::lti::c2d;
use colift::model::{paper_linear, Params};
use colift::report::CsvWriter;
use colift::sim::{
    BallBound, End, Event, EventAction, Held, LinearPlant, Observer, Setup, SimError, Simulator,
    Start, Step, StopReason, Substep,
};
use std::ops::ControlFlow;

/// A constant input: the simulator's plant can then be checked against the closed form.
struct Constant(Vec<f64>);

impl Controller for Constant {
    fn label(&self) -> &str {
        "constant"
    }
    fn step(&mut self, _x: &[f64], _r: &[f64], u: &mut [f64]) -> StepInfo {
        u.copy_from_slice(&self.0);
        StepInfo::static_law(false)
    }
}

const BALL: BallBound = BallBound {
    index: 5,
    half_length: 1.0,
};

/// `Ts = 0.2 s`, no events, the study's ball.
fn setup<'s>(x0: &'s [f64], x_ref: &'s [f64], duration: f64) -> Setup<'s> {
    Setup {
        ts: 0.2,
        duration,
        x0,
        x_ref,
        events: &[],
        ball: BALL,
    }
}

fn study_start() -> Vec<f64> {
    let mut x0 = vec![0.0; 10];
    x0[6] = 4.5;
    x0[7] = 3.5;
    x0
}

#[test]
fn fine_and_coarse_plants_agree_at_the_samples() {
    let sys = paper_linear(&Params::study()).unwrap();
    let d = c2d(&sys, 0.2).unwrap();
    let x0 = study_start();
    let u = vec![3.0, -2.0];
    let mut runs = vec![];
    for substeps in [1, 40] {
        let mut plant = LinearPlant::new("p", &sys, 0.2, substeps).unwrap();
        let mut c = Constant(u.clone());
        let mut sim = Simulator::new(&mut plant, &mut c, setup(&x0, &x0, 2.0)).unwrap();
        runs.push(sim.run());
    }
    // Closed form at the samples: x[k+1] = Ad x[k] + Bd u.
    let mut x = nalgebra::DVector::from_vec(x0.clone());
    let uu = nalgebra::DVector::from_vec(u);
    for k in 0..=10 {
        for r in &runs {
            let got = match r.samples.get(k) {
                Some(s) => s.x.clone(),
                None => r.final_state.clone(),
            };
            let err = (nalgebra::DVector::from_vec(got) - &x).amax();
            assert!(err < 1e-12, "step {k}: {err}");
        }
        x = &d.a * &x + &d.b * &uu;
    }
    for r in &runs {
        assert_eq!(
            (r.samples.len(), r.final_sample, r.final_time),
            (10, Some(10), 2.0)
        );
        assert!(r.stopped.is_none() && r.notes.is_empty());
    }
}

#[test]
fn events_overwrite_state_before_the_controller_reads() {
    struct Probe(Vec<(f64, f64)>);
    impl Controller for Probe {
        fn label(&self) -> &str {
            "probe"
        }
        fn step(&mut self, x: &[f64], r: &[f64], u: &mut [f64]) -> StepInfo {
            self.0.push((x[5], r[6]));
            u.fill(0.0);
            StepInfo::static_law(false)
        }
    }
    let sys = paper_linear(&Params::study()).unwrap();
    let mut plant = LinearPlant::new("p", &sys, 0.2, 1).unwrap();
    let mut probe = Probe(vec![]);
    let events = [
        Event {
            t: 0.4,
            action: EventAction::SetState {
                index: 5,
                value: 0.5,
            },
        },
        Event {
            t: 0.6,
            action: EventAction::SetReference {
                index: 6,
                value: 3.5,
            },
        },
    ];
    let zero = [0.0; 10];
    let run = Simulator::new(
        &mut plant,
        &mut probe,
        Setup {
            events: &events,
            ..setup(&zero, &zero, 1.0)
        },
    )
    .unwrap()
    .run();
    assert_eq!(run.samples.len(), 5);
    let ball: Vec<f64> = probe.0.iter().map(|p| p.0).collect();
    let reference: Vec<f64> = probe.0.iter().map(|p| p.1).collect();
    assert_eq!(
        ball[..3],
        [0.0, 0.0, 0.5],
        "the controller at 0.4 s reads the overwritten ball"
    );
    assert_eq!(
        reference,
        [0.0, 0.0, 0.0, 3.5, 3.5],
        "reference in force from 0.6 s"
    );
    assert_eq!(run.samples[2].x[5], 0.5);
}

#[test]
fn a_ball_rolling_off_is_timed_inside_the_step() {
    // Beam tilted by a 1 m altitude offset, no control: the ball rolls toward the low drone 2.
    let sys = paper_linear(&Params::study()).unwrap();
    let x0 = study_start();
    let mut times = vec![];
    for substeps in [1, 40, 400] {
        let mut plant = LinearPlant::new("p", &sys, 0.2, substeps).unwrap();
        let mut c = Constant(vec![0.0, 0.0]);
        let run = Simulator::new(&mut plant, &mut c, setup(&x0, &x0, 5.0))
            .unwrap()
            .run();
        assert_eq!(
            run.crossings.len(),
            1,
            "keeps simulating after the fall, one crossing"
        );
        assert_eq!(run.crossings[0].side, 1);
        times.push(run.crossings[0].t);
    }
    // Sub-stepping refines the crossing time; the fine ones agree closely.
    assert!((times[1] - times[2]).abs() < 1e-6, "{times:?}");
    assert!((times[0] - times[2]).abs() < 1e-2, "{times:?}");
}

#[test]
fn a_bad_setup_is_refused_at_construction_naming_the_field() {
    let sys = paper_linear(&Params::study()).unwrap();
    let mut plant = LinearPlant::new("p", &sys, 0.2, 1).unwrap();
    let mut c = Constant(vec![0.0, 0.0]);
    let x0 = study_start();
    let short = [0.0; 8];
    let mut nan = x0.clone();
    nan[3] = f64::NAN;
    let ev = |t, index, value| Event {
        t,
        action: EventAction::SetState { index, value },
    };
    let late_then_early = [ev(1.0, 5, 0.1), ev(0.5, 5, 0.1)];
    let (beyond, infinite_t, infinite_v) = (
        [ev(0.4, 10, 0.1)],
        [ev(f64::INFINITY, 5, 0.1)],
        [ev(0.4, 5, f64::NAN)],
    );
    let base = setup(&x0, &x0, 1.0);
    let cases: Vec<(Setup, &str, &str)> = vec![
        (
            Setup { ts: 0.0, ..base },
            "`ts` = 0.0: must be finite and > 0",
            "ts",
        ),
        (
            Setup {
                ts: f64::NAN,
                ..base
            },
            "`ts` = NaN: must be finite and > 0",
            "ts",
        ),
        (
            Setup {
                duration: -1.0,
                ..base
            },
            "`duration` = -1.0: must be finite and >= 0",
            "duration",
        ),
        (
            Setup {
                x0: &short,
                x_ref: &short,
                ..base
            },
            "`x0` has 8 components: must have 10",
            "x0",
        ),
        (
            Setup {
                x_ref: &short,
                ..base
            },
            "`x_ref` has 8 components: must have 10",
            "x_ref",
        ),
        (
            Setup { x0: &nan, ..base },
            "`x0[3]` = NaN: must be finite",
            "x0",
        ),
        (
            Setup {
                events: &late_then_early,
                ..base
            },
            "`events[1].t` = 0.5: must be finite, >= 0 and not before the previous event (1 s)",
            "events[1].t",
        ),
        (
            Setup {
                events: &infinite_t,
                ..base
            },
            "`events[0].t` = inf: must be finite, >= 0 and not before the previous event (0 s)",
            "events[0].t",
        ),
        (
            Setup {
                events: &beyond,
                ..base
            },
            "`events[0]`: state index 10: must be below 10",
            "events[0]",
        ),
        (
            Setup {
                events: &infinite_v,
                ..base
            },
            "`events[0].value` = NaN: must be finite",
            "events[0].value",
        ),
        (
            Setup {
                ball: BallBound {
                    index: 2,
                    half_length: 1.0,
                },
                ..base
            },
            "`ball.index` = 2: must be a position index, 5 to 9",
            "params",
        ),
        (
            Setup {
                ball: BallBound {
                    index: 5,
                    half_length: 0.0,
                },
                ..base
            },
            "`ball.half_length` = 0.0: must be finite and > 0",
            "params.half_length",
        ),
    ];
    for (s, message, key) in cases {
        let e: SimError = Simulator::new(&mut plant, &mut c, s).err().expect(message);
        assert_eq!((e.to_string().as_str(), e.key().as_str()), (message, key));
    }
    assert!(Simulator::new(&mut plant, &mut c, base).is_ok());
}

/// Every hook with its arguments, in call order.
#[derive(Default)]
struct Trace {
    hooks: Vec<String>,
    substeps: usize,
    stop_at: Option<usize>,
}

impl Observer for Trace {
    fn init(&mut self, start: &Start<'_>) {
        self.hooks.push(format!("init z1={}", start.x[6]));
    }
    fn sample(&mut self, s: &Step<'_>) {
        self.hooks.push(format!("sample {} {}", s.k, s.t));
    }
    fn substep(&mut self, sub: &Substep<'_>) {
        assert!(sub.tau > 0.0 && sub.tau <= 0.2 + 1e-15, "tau {}", sub.tau);
        self.substeps += 1;
    }
    fn held(&mut self, h: &Held<'_>) -> ControlFlow<StopReason> {
        self.hooks.push(format!("held {} {}", h.k, h.t));
        match self.stop_at {
            Some(k) if h.k == k => ControlFlow::Break(StopReason::Diverged {
                state: 6,
                name: "z1".into(),
                value: h.x[6],
                bound: 0.0,
                t: h.t,
            }),
            _ => ControlFlow::Continue(()),
        }
    }
    fn finish(&mut self, e: &End<'_>) {
        self.hooks.push(format!(
            "finish {} {} {:?} {}",
            e.steps,
            e.t,
            e.sample,
            e.stopped.is_some()
        ));
    }
}

#[test]
fn observers_see_init_every_step_every_substep_and_the_end() {
    let sys = paper_linear(&Params::study()).unwrap();
    let mut plant = LinearPlant::new("p", &sys, 0.2, 4).unwrap();
    let mut c = Constant(vec![0.0, 0.0]);
    let x0 = study_start();
    let mut sim = Simulator::new(&mut plant, &mut c, setup(&x0, &x0, 0.6)).unwrap();
    let mut trace = Trace::default();
    let run = sim.run_with(&mut [&mut trace]);
    assert_eq!(
        trace.hooks,
        [
            "init z1=4.5",
            "sample 0 0",
            "held 1 0.2",
            "sample 1 0.2",
            "held 2 0.4",
            "sample 2 0.4",
            "held 3 0.6",
            "finish 3 0.6 Some(3) false",
        ]
    );
    assert_eq!(trace.substeps, 12, "4 sub-steps in each of 3 holds");
    assert!(run.samples.is_empty(), "observed runs keep no samples");
    // An observer stops the run: the stop reason is its, the end state the last held one.
    let mut stopper = Trace {
        stop_at: Some(2),
        ..Trace::default()
    };
    let run = sim.run_with(&mut [&mut stopper]);
    assert_eq!(stopper.hooks.last().unwrap(), "finish 2 0.4 Some(2) true");
    assert_eq!((run.final_time, run.final_sample), (0.4, Some(2)));
    assert_eq!(
        run.stopped.unwrap().to_string(),
        format!(
            "t = 0.4 s: diverged: z1 = {:e} (beyond 0e0)",
            run.final_state[6]
        )
    );
}

#[test]
fn a_diverging_linear_run_stops_with_the_state_named() {
    // Open loop with a large constant input: z1 passes 1e6 m; the run stops at that sample.
    let sys = paper_linear(&Params::study()).unwrap();
    let mut plant = LinearPlant::new("p", &sys, 0.2, 1).unwrap();
    let mut c = Constant(vec![1e9, 0.0]);
    let x0 = study_start();
    let run = Simulator::new(&mut plant, &mut c, setup(&x0, &x0, 100.0))
        .unwrap()
        .run();
    let Some(StopReason::Diverged {
        state, value, t, ..
    }) = run.stopped.clone()
    else {
        panic!("{:?}", run.stopped)
    };
    let k = run.samples.len();
    assert!(k < 500 && value.abs() > 1e6 && run.final_state[state] == value);
    assert_eq!(
        (t, run.final_time, run.final_sample),
        (run.final_time, t, Some(k))
    );
    assert!(run
        .samples
        .iter()
        .all(|s| s.x.iter().all(|v| v.abs() <= 1e6)));
}

/// The CSV rows of the scenario file `text` (one LQR run) and the run itself.
fn csv_of(text: &str) -> (Vec<Vec<String>>, colift::sim::Run) {
    let sc = colift::scenario::parse("case.toml", text).unwrap();
    let mut controllers = sc.controllers().unwrap();
    let mut csv = CsvWriter::new(Vec::new(), sc.layout(), sc.ts).unwrap();
    let run = sc
        .run_observed(controllers[0].as_mut(), &mut [&mut csv])
        .unwrap();
    let text = String::from_utf8(csv.into_inner().unwrap()).unwrap();
    let rows = text
        .lines()
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (rows, run)
}

fn scenario(plant: &str, duration: f64, event: &str) -> String {
    format!(
        "name = \"case\"\ndescription = \"\"\nduration = {duration}\nts = 0.2\nplant = \"{plant}\"\n\
         [initial]\nz1 = 4.5\nz2 = 3.5\n[reference]\nz1 = 2.0\nz2 = 2.0\n{event}\n\
         [[runs]]\nlabel = \"lqr\"\ncontroller = {{ type = \"lqr\", q = 1.0, r = 0.004, saturate = false }}\n"
    )
}

#[test]
fn a_failed_run_ends_with_the_last_accepted_state_at_its_true_time() {
    // A drone kicked to 1e5 m/s at 0.2 s: the integrator gives up inside the hold. The last
    // row is the last state the plant accepted, at its time inside the hold, with no sample
    // index (before the fix: stamped 0.4 s, the end of the hold).
    let kick = "[[events]]\nt = 0.2\nset = \"z1_dot\"\nvalue = 1e5";
    let (rows, run) = csv_of(&scenario("exact", 1.0, kick));
    let Some(StopReason::PlantFailed { t, .. }) = &run.stopped else {
        panic!("{:?}", run.stopped)
    };
    assert_eq!(*t, 0.2, "the hold that failed starts at 0.2 s");
    assert_eq!(rows[0].last().unwrap(), "k");
    assert_eq!(
        rows.len(),
        1 + 2 + 1,
        "header, the samples at 0 and 0.2 s, the last state"
    );
    let last = rows.last().unwrap();
    let t_last: f64 = last[0].parse().unwrap();
    assert!(t_last > 0.2 && t_last < 0.4, "{t_last}");
    assert_eq!((t_last, run.final_sample), (run.final_time, None));
    assert_eq!(last.last().unwrap(), "", "not a sample time: no index");
    assert!(
        last[11..13].iter().all(String::is_empty),
        "no input after the end"
    );
    let z1: f64 = last[2].parse().unwrap();
    assert_eq!(z1, run.final_state[6]);
    assert!(rows[1..]
        .iter()
        .flatten()
        .all(|v| v.parse::<f64>().map_or(true, f64::is_finite)));

    // An event the mechanism cannot absorb (z1 = 100 m at 0.4 s): the run stops at 0.4 s and
    // its last row is the state before the event, at 0.4 s, sample 2 (before the fix: the
    // failed projection's state, phi1 in the thousands of radians).
    let lift = "[[events]]\nt = 0.4\nset = \"z1\"\nvalue = 100.0";
    let (rows, run) = csv_of(&scenario("exact", 1.0, lift));
    assert!(
        matches!(run.stopped, Some(StopReason::Inconsistent { t, .. }) if t == 0.4),
        "{:?}",
        run.stopped
    );
    assert_eq!(rows.len(), 1 + 2 + 1);
    let last = rows.last().unwrap();
    assert_eq!(
        (last[0].as_str(), last.last().unwrap().as_str()),
        ("0.4", "2")
    );
    let phi1: f64 = last[4].parse().unwrap();
    let z1: f64 = last[2].parse().unwrap();
    assert!(
        phi1.abs() < 1.0 && (z1 - 4.0).abs() < 0.5,
        "phi1 {phi1}, z1 {z1}"
    );
    assert_eq!((run.final_time, run.final_sample), (0.4, Some(2)));
}

#[test]
fn csv_times_are_on_the_grid_with_the_sample_index() {
    // 3 * 0.2 = 0.6000000000000001 in floating point; the row says 0.6, index 3.
    let (rows, run) = csv_of(&scenario("discrete", 20.0, ""));
    assert_eq!(rows.len(), 1 + 100 + 1);
    for (k, row) in rows[1..].iter().enumerate() {
        let want = format!("{}.{}", k / 5, (k % 5) * 2);
        let t: f64 = row[0].parse().unwrap();
        assert_eq!(t, want.parse::<f64>().unwrap(), "row {k}: {}", row[0]);
        assert!(
            !row[0].contains("9999") && !row[0].contains("0000"),
            "{}",
            row[0]
        );
        assert_eq!(row.last().unwrap(), &k.to_string());
    }
    assert_eq!(rows[78][0], "15.4");
    assert_eq!(run.final_time, 20.0);
}
