//! The closed-loop simulator: exactness at the samples, events, crossings.

use colift::control::{Controller, StepInfo};
use colift::lti::c2d;
use colift::model::{paper_linear, Params};
use colift::sim::{Event, EventAction, LinearPlant, Simulator};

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

#[test]
fn fine_and_coarse_plants_agree_at_the_samples() {
    let sys = paper_linear(&Params::study()).unwrap();
    let d = c2d(&sys, 0.2).unwrap();
    let mut x0 = vec![0.0; 10];
    x0[6] = 4.5;
    x0[7] = 3.5;
    let u = vec![3.0, -2.0];
    let mut runs = vec![];
    for substeps in [1, 40] {
        let mut plant = LinearPlant::new("p", &sys, 0.2, substeps).unwrap();
        let mut c = Constant(u.clone());
        let mut sim = Simulator {
            plant: &mut plant,
            controller: &mut c,
            ts: 0.2,
            ball: (5, 1.0),
        };
        runs.push(sim.run(&x0, &x0, 2.0, &[]));
    }
    // Closed form at the samples: x[k+1] = Ad x[k] + Bd u.
    let mut x = nalgebra::DVector::from_vec(x0.clone());
    let uu = nalgebra::DVector::from_vec(u);
    for k in 0..10 {
        for r in &runs {
            let err = (nalgebra::DVector::from_vec(r.samples[k].x.clone()) - &x).amax();
            assert!(err < 1e-12, "step {k}: {err}");
        }
        x = &d.a * &x + &d.b * &uu;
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
    let run = Simulator {
        plant: &mut plant,
        controller: &mut probe,
        ts: 0.2,
        ball: (5, 1.0),
    }
    .run(&[0.0; 10], &[0.0; 10], 1.0, &events);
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
    let mut x0 = vec![0.0; 10];
    x0[6] = 4.5;
    x0[7] = 3.5;
    let mut times = vec![];
    for substeps in [1, 40, 400] {
        let mut plant = LinearPlant::new("p", &sys, 0.2, substeps).unwrap();
        let mut c = Constant(vec![0.0, 0.0]);
        let run = Simulator {
            plant: &mut plant,
            controller: &mut c,
            ts: 0.2,
            ball: (5, 1.0),
        }
        .run(&x0, &x0, 5.0, &[]);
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
