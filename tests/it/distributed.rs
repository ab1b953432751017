//! Distributed MPC: convergence to the centralized MPC, feasible and monotone Jacobi
//! iterates, the message layer (threads = synchronous, bit for bit), drops and fallback.

use colift::control::distributed::{Dmpc, DmpcSettings, Mode, Scheme};
use colift::control::{Controller, InputBounds, Mpc, Softness, StateBound};
use colift::lti::{c2d, DiscreteSs};
use colift::model::{Ball, Multibody, Params, Quantity, StateLayout, Variant};
use colift::random::Stream;
use colift::scenario::parse;
use nalgebra::DMatrix;

/// The exact model's linearization of an `m`-drone team, held over 0.2 s.
fn team_sys(m: usize) -> DiscreteSs {
    let p = Params {
        m_drones: vec![10.0; m],
        ..Params::study()
    };
    let lin = Multibody::new(&p, Variant::Exact, Ball::Sliding)
        .unwrap()
        .linearize()
        .unwrap();
    c2d(&lin.full, 0.2).unwrap()
}

/// The centralized dense MPC of the same problem (the study's MPC with the DMPC's smooth
/// soft ball bound).
fn centralized(sys: &DiscreteSs, s: &DmpcSettings) -> Mpc {
    let m = sys.b.ncols();
    let ball = StateLayout::new(m).position(Quantity::BallPosition);
    Mpc::builder(sys, s.horizon)
        .weights(
            DMatrix::from_diagonal(&s.q.clone().into()),
            DMatrix::from_diagonal(&s.r.clone().into()),
        )
        .input_bounds(InputBounds::study(m))
        .state_bound(StateBound {
            index: ball,
            lower: -1.0,
            upper: 1.0,
            softness: Softness::Soft {
                l1: s.ball_l1.max(1e-12),
                quadratic: s.ball_quadratic,
            },
        })
        .build("central")
        .unwrap()
}

/// A seeded random state around hover at 2 m with the reference at 2 m.
fn random_state(m: usize, sample: u64) -> (Vec<f64>, Vec<f64>) {
    let l = StateLayout::new(m);
    let mut s = Stream::new(20261213, sample, "dmpc-test-state");
    let mut u = |a: f64| a * (2.0 * s.uniform() - 1.0);
    let mut x = vec![0.0; l.n_states()];
    let mut r = vec![0.0; l.n_states()];
    x[l.position(Quantity::BallPosition)] = u(0.9);
    x[l.rate(Quantity::BallPosition)] = u(0.5);
    for i in 0..m {
        x[l.position(Quantity::Altitude(i))] = 2.0 + u(1.5);
        x[l.rate(Quantity::Altitude(i))] = u(0.5);
        x[l.position(Quantity::CableAngle(i))] = u(0.05);
        r[l.position(Quantity::Altitude(i))] = 2.0;
    }
    (x, r)
}

fn settings(scheme: Scheme, m: usize, iterations: u32) -> DmpcSettings {
    DmpcSettings {
        iterations,
        tolerance: 1e-12,
        warm_start: false,
        ..DmpcSettings::study(scheme, m)
    }
}

/// The worst first-input distance to the centralized MPC over `states` seeded random
/// states, and the most rounds taken.
fn first_input_error(m: usize, s: &DmpcSettings, states: u64) -> (f64, u32) {
    let sys = team_sys(m);
    let mut central = centralized(&sys, s);
    let mut dmpc = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s.clone()).unwrap();
    let (mut worst, mut rounds): (f64, u32) = (0.0, 0);
    for sample in 0..states {
        let (x, r) = random_state(m, sample);
        let (mut uc, mut ud) = (vec![0.0; m], vec![0.0; m]);
        central.reset();
        central.step(&x, &r, &mut uc);
        dmpc.reset();
        let info = dmpc.step(&x, &r, &mut ud);
        for a in dmpc.agents() {
            assert!(a.plan().iter().all(|v| (-35.0..=30.0).contains(v)));
        }
        let err = uc
            .iter()
            .zip(&ud)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        worst = worst.max(err);
        rounds = rounds.max(info.iterations);
    }
    (worst, rounds)
}

#[test]
fn jacobi_and_admm_first_inputs_converge_to_the_centralized_mpc() {
    // ADMM (rho = 1) to 1e-6 on two and three drones within 20000 rounds (the team stops
    // earlier when converged, tolerance 1e-12).
    for m in [2, 3] {
        let (err, rounds) = first_input_error(m, &settings(Scheme::Admm, m, 20_000), 6);
        eprintln!("admm M = {m}: worst |U_0 - U_0*| = {err:.1e} after at most {rounds} rounds");
        assert!(err < 1e-6, "admm M = {m}: {err:e} after {rounds} rounds");
    }
    // Jacobi with the line search on two drones: measured 4.1e-5 N after 300 rounds and
    // 1.7e-6 after 3000 (session 6; the block-preconditioned condition number with the ball
    // penalty active is 1.5e4, see the README); held to a tenth and to 1e-5.
    let (coarse, _) = first_input_error(2, &settings(Scheme::Jacobi, 2, 300), 6);
    let (err, rounds) = first_input_error(2, &settings(Scheme::Jacobi, 2, 3000), 6);
    eprintln!("jacobi M = 2: {coarse:.1e} after 300 rounds, {err:.1e} after at most {rounds}");
    assert!(
        err < 1e-5 && err < 0.1 * coarse,
        "jacobi M = 2: {coarse:e} -> {err:e}"
    );
}

/// Jacobi and ADMM on larger teams to the given round limits (printed).
#[test]
#[ignore = "exploration: Jacobi on 3, 4, 8 drones and ADMM on 4, 8 to 1e-6 not yet shown in colift (session 6 measured them in a NumPy prototype only)"]
fn larger_teams_first_inputs_approach_the_centralized_mpc() {
    for (m, states, limit) in [(3, 4, 8000), (4, 3, 8000), (8, 2, 12000)] {
        for scheme in [Scheme::Jacobi, Scheme::Admm] {
            let (err, rounds) = first_input_error(m, &settings(scheme, m, limit), states);
            eprintln!(
                "{} M = {m}: worst |U_0 - U_0*| = {err:.1e} after at most {rounds} rounds",
                scheme.as_str()
            );
        }
    }
}

#[test]
fn every_iterate_is_within_the_input_bounds_and_the_jacobi_cost_never_rises() {
    for m in [2, 4, 8] {
        let sys = team_sys(m);
        for sample in 0..3 {
            let (x, r) = random_state(m, 100 + sample);
            let mut last = f64::INFINITY;
            for p in 1..=30 {
                for scheme in [Scheme::Jacobi, Scheme::Admm] {
                    let s = settings(scheme, m, p);
                    let mut d = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s).unwrap();
                    let mut u = vec![0.0; m];
                    d.step(&x, &r, &mut u);
                    for a in d.agents() {
                        for &v in a.plan() {
                            assert!(
                                (-35.0..=30.0).contains(&v),
                                "{} iterate {p}: {v}",
                                scheme.as_str()
                            );
                        }
                    }
                    if scheme == Scheme::Jacobi {
                        let j = d.team_cost();
                        assert!(
                            j <= last * (1.0 + 1e-12) + 1e-12,
                            "M = {m}, state {sample}: cost rose at iterate {p}: {last} -> {j}"
                        );
                        // The line search's step is in [0, 1].
                        assert!(d
                            .agents()
                            .iter()
                            .all(|a| (0.0..=1.0).contains(&a.last_step())));
                        last = j;
                    }
                }
            }
        }
    }
}

/// Runs `steps` samples of the closed loop on the linear model and returns every input.
fn closed_loop(sys: &DiscreteSs, d: &mut Dmpc, x0: &[f64], r: &[f64], steps: usize) -> Vec<f64> {
    let m = sys.b.ncols();
    let mut x = nalgebra::DVector::from_column_slice(x0);
    let mut us = vec![];
    let mut u = vec![0.0; m];
    for _ in 0..steps {
        d.step(x.as_slice(), r, &mut u);
        us.extend_from_slice(&u);
        x = &sys.a * &x + &sys.b * nalgebra::DVector::from_column_slice(&u);
    }
    us
}

#[test]
fn threaded_agents_give_the_synchronous_inputs_bit_for_bit() {
    let m = 4;
    let sys = team_sys(m);
    let (x, r) = random_state(m, 7);
    for scheme in [Scheme::Jacobi, Scheme::Admm, Scheme::NonCooperative] {
        let mut s = DmpcSettings::study(scheme, m);
        s.iterations = 5;
        s.network.drop = 0.2;
        s.network.latency = 1;
        s.network.seed = 3;
        let mut sync = Dmpc::new("s", &sys, &InputBounds::study(m), 1.0, s.clone()).unwrap();
        s.mode = Mode::Threads;
        let mut threads = Dmpc::new("t", &sys, &InputBounds::study(m), 1.0, s).unwrap();
        let a = closed_loop(&sys, &mut sync, &x, &r, 15);
        let b = closed_loop(&sys, &mut threads, &x, &r, 15);
        let bits = |v: &[f64]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b), "{}", scheme.as_str());
        assert_eq!(sync.stats(), threads.stats());
        // The same run again after a reset: the same inputs (the drop streams restart).
        sync.reset();
        let c = closed_loop(&sys, &mut sync, &x, &r, 15);
        assert_eq!(bits(&a), bits(&c), "{} after a reset", scheme.as_str());
    }
}

#[test]
fn messages_are_counted_per_exchange() {
    let m = 5;
    let sys = team_sys(m);
    let (x, r) = random_state(m, 9);
    let mut s = DmpcSettings::study(Scheme::Jacobi, m);
    s.iterations = 3;
    s.tolerance = 1e-300;
    let mut d = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s).unwrap();
    let mut u = vec![0.0; m];
    d.step(&x, &r, &mut u);
    // 3 rounds + the first exchange, 2 (M - 1) messages each.
    assert_eq!(d.stats().traffic.messages, 4 * 2 * 4);
    assert_eq!(d.messages_last_sample(), 32);
    let n = StateLayout::new(m).n_states() as u64;
    // The line search's two scalars ride with the trajectory.
    assert_eq!(d.stats().traffic.bytes, 32 * (8 * (n * 12 + 2) + 16));
    assert_eq!(d.stats().traffic.dropped, 0);
    assert_eq!(d.stats().outcome(), None);
}

/// A fig5-like scenario for `m` drones on the exact plant: the ball displaced at 15 s,
/// drone 1 displaced at 20 s, a reference step at 30 s.
fn team_scenario(m: usize) -> colift::scenario::Scenario {
    let masses = vec!["10.0"; m].join(", ");
    let mut text = format!(
        "name = \"team\"\nduration = 40.0\nplant = \"exact\"\ndesign = \"exact\"\n\
         [params]\nm_ball = 0.1\nm_beam = 4.0\nhalf_length = 1.0\ncable = 1.0\ndamping = 0.5\ngravity = 9.81\nm_drones = [{masses}]\n[initial]\nx = 0.3\n"
    );
    for i in 1..=m {
        text += &format!("z{i} = 2.5\n");
    }
    text += "[reference]\n";
    for i in 1..=m {
        text += &format!("z{i} = 2.0\n");
    }
    text += "[[events]]\nt = 15.0\nset = \"x\"\nvalue = 0.5\n\
             [[events]]\nt = 20.0\nset = \"z1\"\nvalue = 1.2\n";
    for i in 1..=m {
        text += &format!("[[events]]\nt = 30.0\nreference = \"z{i}\"\nvalue = 3.0\n");
    }
    text += "[[runs]]\nlabel = \"lqr\"\ncontroller = { type = \"lqr\", q = 1.0, r = 0.004 }\n";
    parse("team.toml", &text).unwrap()
}

/// The built-in `team-N` on the exact plant with the DMPC (10 rounds per sample): the same
/// run without losses and with a fifth of the messages lost.
#[test]
fn with_a_fifth_of_the_messages_lost_the_run_completes_and_reports_the_losses() {
    for m in [2, 4] {
        let sc = colift::scenario::builtin(&format!("team-{m}")).unwrap();
        let design = sc.design(sc.ts).unwrap();
        for scheme in [Scheme::Jacobi, Scheme::Admm] {
            let mut falls = vec![];
            for drop in [0.0, 0.2] {
                let mut s = DmpcSettings::study(scheme, m);
                s.network.drop = drop;
                s.network.seed = 11;
                let mut d = Dmpc::new(
                    "dmpc",
                    &design.discrete,
                    &sc.input_bounds,
                    sc.params.half_length,
                    s,
                )
                .unwrap();
                let run = sc.run_one(&mut d, &mut |_| {}).unwrap();
                let stats = d.stats();
                assert!(run.stopped.is_none(), "{:?}", run.stopped);
                eprintln!(
                    "team-{m} {} drop {drop}: falls {:?}, peak |x| {:.3} m of {}; {:?}",
                    scheme.as_str(),
                    run.crossings,
                    run.peak_ball.value,
                    sc.params.half_length,
                    stats.outcome()
                );
                if drop > 0.0 {
                    let lost = stats.traffic.dropped as f64 / stats.traffic.messages as f64;
                    assert!((0.17..0.23).contains(&lost), "lost {lost}");
                    assert!(stats.outcome().unwrap().contains("last plan received"));
                }
                falls.push(run.crossings.len());
            }
            // Printed, not asserted: not yet measured in colift (session 6 ran out of build
            // time); the README says so.
            eprintln!(
                "team-{m} {}: falls without / with 20 % lost: {falls:?}",
                scheme.as_str()
            );
        }
    }
}

#[test]
fn with_every_message_lost_each_drone_falls_back_to_its_local_law_and_says_so() {
    let m = 3;
    let sc = team_scenario(m);
    let design = sc.design(sc.ts).unwrap();
    let mut s = DmpcSettings::study(Scheme::Jacobi, m);
    s.network.drop = 1.0;
    let mut d = Dmpc::new(
        "dmpc",
        &design.discrete,
        &sc.input_bounds,
        sc.params.half_length,
        s,
    )
    .unwrap();
    let run = sc.run_one(&mut d, &mut |_| {}).unwrap();
    let stats = d.stats();
    let samples = run.samples.len().max(stats.samples as usize) as u64;
    assert_eq!(stats.fallback, vec![samples; m]);
    let text = stats.outcome().unwrap();
    assert!(
        text.contains("local law applied: drone 1 in")
            && text.contains("drone 3 in")
            && text.contains(&format!("of {samples} samples")),
        "{text}"
    );
    // The local law is each drone's row of the team LQR on what it reads: bounded inputs.
    assert_eq!(stats.traffic.dropped, stats.traffic.messages);
}

#[test]
fn a_synchronous_step_allocates_nothing() {
    let m = 3;
    let sys = team_sys(m);
    let (x, r) = random_state(m, 21);
    for scheme in [Scheme::Jacobi, Scheme::Admm, Scheme::NonCooperative] {
        let mut s = DmpcSettings::study(scheme, m);
        s.network.drop = 0.3;
        s.network.latency = 2;
        let mut d = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s).unwrap();
        let mut u = vec![0.0; m];
        d.step(&x, &r, &mut u);
        let peak = crate::alloc::peak_bytes(|| {
            for _ in 0..5 {
                d.step(&x, &r, &mut u);
            }
        });
        assert_eq!(peak, 0, "{} allocated {peak} bytes", scheme.as_str());
    }
}

#[test]
fn bad_settings_name_the_key() {
    let sys = team_sys(2);
    for (key, f) in [
        (
            "iterations",
            (|s: &mut DmpcSettings| s.iterations = 0) as fn(&mut DmpcSettings),
        ),
        ("tolerance", |s| s.tolerance = -1.0),
        ("network.drop", |s| s.network.drop = 1.5),
        ("network.latency", |s| s.network.latency = 1000),
        ("r", |s| s.r = vec![0.004]),
        ("rho", |s| s.rho = 0.0),
    ] {
        let mut s = DmpcSettings::study(Scheme::Admm, 2);
        f(&mut s);
        let e = Dmpc::new("d", &sys, &InputBounds::study(2), 1.0, s).unwrap_err();
        assert!(e.to_string().starts_with(&format!("`{key}`")), "{e}");
    }
}

/// Exploration (printed, not asserted): the worst first-input error against the centralized
/// MPC after a number of rounds, per scheme and setting. `DMPC_PROBE_M=3,8` picks the teams.
#[test]
#[ignore = "exploration: prints convergence figures"]
fn probe_convergence() {
    let teams: Vec<usize> = std::env::var("DMPC_PROBE_M")
        .unwrap_or("2,3,4,8".into())
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let rounds: Vec<u32> = std::env::var("DMPC_PROBE_ROUNDS")
        .unwrap_or("200,2000".into())
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    for m in teams {
        let sys = team_sys(m);
        let mut configs: Vec<(String, DmpcSettings)> = vec![];
        for rb in [1000.0, 100.0] {
            let mut s = settings(Scheme::Jacobi, m, 1);
            s.ball_quadratic = rb;
            configs.push((format!("jacobi-ls rb={rb}"), s.clone()));
            s.jacobi_weight = Some(1.0 / m as f64);
            configs.push((format!("jacobi-1/M rb={rb}"), s));
        }
        for rho in [0.1, 1.0, 10.0, 100.0] {
            for relax in [1.0, 1.6] {
                let mut s = settings(Scheme::Admm, m, 1);
                s.rho = rho;
                s.relaxation = relax;
                configs.push((format!("admm rho={rho} relax={relax}"), s));
            }
        }
        for (name, base) in configs {
            let mut line = format!("M = {m} {name}:");
            for &p in &rounds {
                let s = DmpcSettings {
                    iterations: p,
                    ..base.clone()
                };
                let mut central = centralized(&sys, &s);
                let mut dmpc = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s).unwrap();
                let mut worst: f64 = 0.0;
                for sample in 0..3 {
                    let (x, r) = random_state(m, sample);
                    let (mut uc, mut ud) = (vec![0.0; m], vec![0.0; m]);
                    central.reset();
                    central.step(&x, &r, &mut uc);
                    dmpc.reset();
                    dmpc.step(&x, &r, &mut ud);
                    let err = uc
                        .iter()
                        .zip(&ud)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max);
                    worst = worst.max(err);
                }
                line += &format!(" {p}: {worst:.2e}");
            }
            eprintln!("{line}");
        }
    }
}
