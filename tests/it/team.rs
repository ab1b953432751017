//! Teams of 2 to 64 drones: the `team-N` built-ins (scaling, file round trip, names), the
//! exact plant's physics at team size (energy, closed chain), the design chain at 64 drones
//! (linearize, LQR/DARE, MPC build) and closed loops that keep the ball on the beam.

use colift::control::{dlqr, riccati_residual, StepStatus};
use colift::model::{Ball, Multibody, Quantity, StateLayout, Variant, MAX_DRONES};
use colift::ode::Tolerances;
use colift::scenario::team::{team_size, TeamSpec};
use colift::scenario::{builtin, parse, ControllerSpec, RunSpec, ScenarioError, ScenarioFile};
use colift::sim::{MultibodyPlant, Plant};
use nalgebra::DMatrix;

#[test]
fn the_family_scales_the_load_with_the_team() {
    assert_eq!(MAX_DRONES, 64);
    for n in [2, 3, 8, 64] {
        let sc = builtin(&format!("team-{n}")).unwrap();
        assert_eq!(sc.params.n_drones(), n);
        assert!((sc.params.half_length - 0.5 * n as f64).abs() < 1e-12);
        assert!((sc.params.m_beam - 2.0 * n as f64).abs() < 1e-12);
        // The beam per drone, hence its share of the hover lift, is the study's.
        let p = &sc.params;
        assert!((p.m_beam * p.gravity / n as f64 - 2.0 * p.gravity).abs() < 1e-9);
        assert_eq!(sc.x0.len(), StateLayout::new(n).n_states());
        assert_eq!(sc.events.len(), 2 + 2 * n);
        sc.validate().unwrap();
    }
    // team-2 is the study's system.
    let two = builtin("team-2").unwrap();
    assert_eq!(two.params, colift::model::Params::study());
    assert_eq!(team_size("team-12"), Some(12));
    assert_eq!(team_size("team-"), None);
    assert_eq!(team_size("team-+3"), None);
    assert!(matches!(
        builtin("team-1"),
        Err(ScenarioError::Invalid { .. })
    ));
    let e = builtin("team-65").unwrap_err();
    assert!(e.to_string().contains("2 to 64"), "{e}");
    let e = builtin("teams").unwrap_err();
    assert!(e.to_string().contains("team-2 to team-64"), "{e}");
}

#[test]
fn a_team_scenario_round_trips_through_its_file() {
    let sc = builtin("team-8").unwrap();
    let text = ScenarioFile::from_scenario(&sc).to_toml_for_people();
    let back = parse("team-8.toml", &text).unwrap();
    assert_eq!(back, sc);
}

const TIGHT: Tolerances = Tolerances {
    rtol: 1e-11,
    atol: 1e-11,
    max_step: 0.02,
};

/// Eight drones hovering (lift deviations 0) without damping, the load swung and the ball
/// off centre: the exact plant keeps the energy and the closed chain (15 closure equations).
#[test]
fn eight_drones_keep_energy_and_the_closed_chain() {
    let mut p = TeamSpec::new(8).params();
    p.damping = 0.0;
    let model = Multibody::new(&p, Variant::Exact, Ball::Sliding).unwrap();
    assert_eq!(model.n_constraints(), 1 + 2 * 6);
    let layout = StateLayout::new(8);
    let mut x = vec![0.0; layout.n_states()];
    for i in 0..8 {
        x[layout.position(Quantity::Altitude(i))] = 2.0;
    }
    x[layout.position(Quantity::BallPosition)] = 1.0;
    let mut x = model.hanging_start(&x).unwrap();
    // Rates: the ball rolling, the drones moving apart in altitude, the cables swinging;
    // projected onto the rates the closed chain allows.
    x[layout.rate(Quantity::BallPosition)] = 0.5;
    for i in 0..8 {
        x[layout.rate(Quantity::Altitude(i))] = 0.1 * i as f64 - 0.35;
        x[layout.rate(Quantity::CableAngle(i))] = 0.3;
    }
    model.project(&mut x).unwrap();
    let u = vec![0.0; 8];
    let e0 = model.energy(&x, &u);
    let mut plant = MultibodyPlant::new("t", model.clone(), 0.2, TIGHT);
    let (mut drift, mut residual) = (0.0f64, 0.0f64);
    for _ in 0..25 {
        plant
            .advance(&mut x, &u, &mut |_, xs| {
                drift = drift.max((model.energy(xs, &u) - e0).abs());
                residual = residual.max(model.constraint_residual(xs).0);
            })
            .unwrap();
    }
    let scale = e0.abs().max(1.0);
    assert!(drift <= 1e-7 * scale, "energy drift {drift:e} J of {e0} J");
    assert!(residual < 1e-8, "constraint residual {residual:e} m");
}

/// At 64 drones (258 states in the 10-coordinate form): the exact linearization, a
/// stabilizing LQR with a small Riccati residual, and the MPC of team-64 build.
#[test]
fn sixty_four_drones_linearize_and_stabilize() {
    let sc = builtin("team-64").unwrap();
    let design = sc.design(sc.ts).unwrap();
    let nx = StateLayout::new(64).n_states();
    assert_eq!(design.discrete.a.nrows(), nx);
    let q = DMatrix::identity(nx, nx);
    let r = DMatrix::identity(64, 64) * 0.004;
    let lqr = dlqr(&design.discrete, &q, &r).unwrap();
    assert!(lqr.closed_loop_poles.iter().all(|p| p.norm() < 1.0));
    let res = riccati_residual(&design.discrete, &q, &r, &lqr.p);
    assert!(res < 1e-8, "Riccati residual {res:e}");
    let ctl = sc.controller(0, &design).unwrap();
    assert_eq!(ctl.label(), "mpc");
}

fn with_sparse(mut sc: colift::scenario::Scenario) -> colift::scenario::Scenario {
    let ControllerSpec::Mpc(m) = sc.runs[0].controller.clone() else {
        unreachable!()
    };
    sc.runs.push(RunSpec {
        label: "sparse-mpc".into(),
        controller: ControllerSpec::SparseMpc(m),
    });
    sc
}

/// The team scenarios on the exact plant: the dense and the sparse MPC keep the ball on the
/// beam through every disturbance, with every step solved, the same inputs (to the
/// solvers' tolerance), the chain closed and altitudes back at the reference.
///
/// (With fig5's 0.8 m drop of drone 1 the study's MPC lost the ball at 8.95 s on `team-2`;
/// the built-in drops it 0.5 m, see `colift::scenario::team`.)
#[test]
fn team_scenarios_keep_the_ball_on_the_beam() {
    for n in [2, 4, 8] {
        let sc = with_sparse(builtin(&format!("team-{n}")).unwrap());
        let model = Multibody::new(&sc.params, Variant::Exact, Ball::Sliding).unwrap();
        let layout = sc.layout();
        let runs = sc.execute().unwrap();
        let mut inputs = vec![];
        for (label, run) in &runs {
            if label == "lqr-sat" {
                continue;
            }
            assert!(run.stopped.is_none(), "team-{n} {label}: {:?}", run.stopped);
            assert!(
                run.crossings.is_empty(),
                "team-{n} {label}: ball falls {:?}",
                run.crossings
            );
            assert!(run.peak_ball.value < sc.params.half_length);
            for s in &run.samples {
                assert_eq!(
                    s.info.status,
                    StepStatus::Solved,
                    "team-{n} {label} at {}",
                    s.t
                );
                assert!(model.constraint_residual(&s.x).0 < 1e-6);
            }
            let last = run.samples.last().unwrap();
            for i in 0..n {
                let z = last.x[layout.position(Quantity::Altitude(i))];
                assert!((z - 2.0).abs() < 0.1, "team-{n} {label}: z{} = {z}", i + 1);
            }
            inputs.push(run.samples.iter().map(|s| s.u.clone()).collect::<Vec<_>>());
        }
        // Dense and sparse MPC give the same closed loop.
        let worst = inputs[0]
            .iter()
            .zip(&inputs[1])
            .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
            .fold(0.0f64, f64::max);
        assert!(
            worst < 1e-6,
            "team-{n}: dense and sparse inputs differ by {worst:e}"
        );
    }
}

/// Sixteen and 64 drones over a shorter run (the ball displacement and drone 1's drop):
/// the sparse MPC keeps the ball on the beam on the exact plant.
#[test]
fn large_teams_keep_the_ball_on_the_beam() {
    for (n, duration) in [(16, 12.0), (64, 4.0)] {
        let mut spec = TeamSpec::new(n);
        spec.duration = duration;
        let mut sc = with_sparse(spec.scenario().unwrap());
        sc.runs.retain(|r| r.label == "sparse-mpc");
        let runs = sc.execute().unwrap();
        let (_, run) = &runs[0];
        assert!(run.stopped.is_none(), "team-{n}: {:?}", run.stopped);
        assert!(run.crossings.is_empty(), "team-{n}: {:?}", run.crossings);
        assert!(run
            .samples
            .iter()
            .all(|s| s.info.status == StepStatus::Solved));
    }
}
