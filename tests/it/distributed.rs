//! Distributed MPC: convergence to the centralized MPC, feasible and monotone Jacobi
//! iterates, the message layer (threads = synchronous, bit for bit), drops and fallback.

use colift::control::distributed::{Dmpc, DmpcSettings, Mode, Prediction, Scheme};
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

/// The convergence tests' settings: no warm start, tolerance 1e-12, and the session-8
/// defaults the older tests were written for (`rho` fixed, the plain line search; the
/// named settings below set their own).
fn settings(scheme: Scheme, m: usize, iterations: u32) -> DmpcSettings {
    DmpcSettings {
        iterations,
        tolerance: 1e-12,
        warm_start: false,
        rho_balance: 0.0,
        jacobi_momentum: false,
        ..DmpcSettings::study(scheme, m)
    }
}

/// The probes' and tests' configurations by name: `jacobi-accel` (accelerated),
/// `jacobi-line` (the plain line search), `jacobi-conj` (conjugate directions,
/// `jacobi_momentum`), `jacobi-weight` (the fixed step `1/M`),
/// `admm` (`rho = 1` fixed), `admm-balance` (residual balancing, `mu = 10`),
/// `admm-balance-relax` (and over-relaxation 1.6), `admm-fast` (accelerated with restart,
/// `rho = 0.3`, `rho_ball = 100`).
fn named_settings(name: &str, m: usize, iterations: u32) -> DmpcSettings {
    let jacobi = |accel, plane| DmpcSettings {
        jacobi_acceleration: accel,
        jacobi_momentum: plane,
        ..settings(Scheme::Jacobi, m, iterations)
    };
    let admm = |balance, relaxation| DmpcSettings {
        rho_balance: balance,
        relaxation,
        ..settings(Scheme::Admm, m, iterations)
    };
    let on = |prediction, s| DmpcSettings { prediction, ..s };
    match name {
        "jacobi-accel" => jacobi(true, false),
        "jacobi-line" => jacobi(false, false),
        "jacobi-line-dense" => DmpcSettings {
            prediction: Prediction::Dense,
            ..jacobi(false, false)
        },
        "jacobi-line-channel" => DmpcSettings {
            prediction: Prediction::Channel,
            ..jacobi(false, false)
        },
        "jacobi-conj" => jacobi(false, true),
        // The fixed step `1/M` of session 5 (no line search).
        "jacobi-weight" => DmpcSettings {
            jacobi_weight: Some(1.0 / m as f64),
            ..jacobi(false, false)
        },
        "jacobi-conj-dense" => DmpcSettings {
            prediction: Prediction::Dense,
            ..jacobi(false, true)
        },
        "admm" => admm(0.0, 1.0),
        "admm-balance" => admm(10.0, 1.0),
        "admm-balance-relax" => admm(10.0, 1.6),
        // ADMM on the channel (what `auto` takes since session 11) and on the dense
        // prediction, named.
        "admm-channel" => on(Prediction::Channel, admm(0.0, 1.0)),
        "admm-balance-channel" => on(Prediction::Channel, admm(10.0, 1.0)),
        "admm-balance-relax-channel" => on(Prediction::Channel, admm(10.0, 1.6)),
        "admm-dense" => on(Prediction::Dense, admm(0.0, 1.0)),
        "admm-balance-dense" => on(Prediction::Dense, admm(10.0, 1.0)),
        "admm-fast" => DmpcSettings {
            rho: 0.3,
            rho_ball: 100.0,
            admm_acceleration: true,
            ..settings(Scheme::Admm, m, iterations)
        },
        // `admm-b<mu>-r<alpha>[-rho<rho>]`: any balancing factor, relaxation and rho.
        other if other.starts_with("admm-b") => {
            let parts: Vec<&str> = other.split('-').collect();
            let mut s = admm(
                parts[1][1..].parse().unwrap(),
                parts[2][1..].parse().unwrap(),
            );
            if let Some(rho) = parts.get(3) {
                s.rho = rho[3..].parse().unwrap();
            }
            s
        }
        other => panic!("no configuration {other}"),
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
    // 1.5e-6 after 3000 (session 7; slow as the block-preconditioned condition number
    // predicts, see the README); held to a tenth and to 1e-5.
    let line = |p| named_settings("jacobi-line", 2, p);
    let (coarse, _) = first_input_error(2, &line(300), 6);
    let (err, rounds) = first_input_error(2, &line(3000), 6);
    eprintln!("jacobi M = 2: {coarse:.1e} after 300 rounds, {err:.1e} after at most {rounds}");
    assert!(
        err < 1e-5 && err < 0.1 * coarse,
        "jacobi M = 2: {coarse:e} -> {err:e}"
    );
}

/// Beyond two drones, to 1e-6 of the centralized MPC's first inputs on seeded random states:
/// ADMM (`rho = 1`) on 4 drones within 800 rounds (measured by
/// `probe_rounds_to_a_micronewton`). Not yet shown: Jacobi at 3, 4 or 8 drones (the line
/// search needs more than 3200 rounds; the plane search reached 1e-6 within 400 rounds at 3
/// drones but was 9.3e-5 off after 1000: not asserted) and ADMM at 8.
#[test]
fn larger_teams_first_inputs_converge_to_the_centralized_mpc() {
    let (err, rounds) = first_input_error(4, &settings(Scheme::Admm, 4, 800), 3);
    eprintln!("admm M = 4: worst |U_0 - U_0*| = {err:.1e} after at most {rounds} rounds");
    assert!(err < 1e-6, "admm M = 4: {err:e} after {rounds} rounds");
}

/// Issue 14's convergence must-show beyond two drones: the accelerated Jacobi (Nesterov's
/// extrapolation with restarts) at 4 and 8 drones and ADMM with residual balancing (`mu =
/// 10`, over-relaxation 1.6) at 3 and 4 drones bring the first inputs within 1e-6 N of the
/// centralized MPC's on seeded random states within a stated round limit (the team stops
/// earlier at tolerance 1e-12); every plan within the input bounds (`first_input_error`).
/// Measured (`probe_errors_by_round`): accelerated Jacobi within 1e-6 after 400 rounds at 4
/// drones and 800 at 8 (the team stopped after at most 736); balanced ADMM after 3200 at 3
/// and 400 at 4. Limits about twice those. The accelerated Jacobi at 3 drones since session
/// 9's snap of the local QPs' inputs to their bounds (before: 4.4e-4 and 1.4e-5 N off after
/// 3200 rounds; now within 800).
#[test]
fn accelerated_jacobi_and_balanced_admm_converge_to_the_centralized_mpc() {
    let cases = [
        ("jacobi-accel", 3, 1600),
        ("jacobi-accel", 4, 800),
        ("jacobi-accel", 8, 1600),
        ("admm-balance-relax", 3, 6400),
        ("admm-balance-relax", 4, 800),
    ];
    assert_converges(&cases);
}

/// For each `(setting, drones, round limit)`: the first inputs within 1e-6 N of the
/// centralized MPC's on 3 seeded states, every plan within the input bounds
/// (`first_input_error`).
fn assert_converges(cases: &[(&str, usize, u32)]) {
    for &(name, m, limit) in cases {
        let (err, rounds) = first_input_error(m, &named_settings(name, m, limit), 3);
        eprintln!("{name} M = {m}: worst |U_0 - U_0*| = {err:.1e} after at most {rounds} rounds");
        assert!(err < 1e-6, "{name} M = {m}: {err:e} after {rounds} rounds");
    }
}

/// Issue 14's convergence must-show with ADMM on the channel prediction (session 11: the
/// consensus on the channel trajectory `W`, `q N` numbers, the stage prox in closed form): the
/// first inputs within 1e-6 N of the centralized MPC's on 3 seeded states at 2, 3, 4 and 8
/// drones within the stated round limits (the team stops earlier at tolerance 1e-12), every
/// plan within the input bounds (`first_input_error`).
#[test]
fn channel_admm_converges_to_the_centralized_mpc_at_2_3_4_and_8_drones() {
    for (name, m, _) in [("admm-channel", 2, 0), ("admm-balance", 8, 0)] {
        let d = Dmpc::new(
            "d",
            &team_sys(m),
            &InputBounds::study(m),
            1.0,
            named_settings(name, m, 1),
        )
        .unwrap();
        assert_eq!(d.prediction(), Prediction::Channel, "{name}");
    }
    assert_converges(&[
        ("admm-channel", 2, 20_000),
        ("admm-channel", 3, 20_000),
        ("admm-channel", 4, 2_000),
        ("admm-balance-relax-channel", 8, 20_000),
    ]);
}

/// Issue 14's convergence must-show with conjugate directions (`jacobi_momentum`, on the
/// channel prediction since session 10; at 3 drones also on the dense one): the first
/// inputs within 1e-6 N of the centralized MPC's at 2, 3, 4 and 8 drones on seeded random
/// states, every plan within the input bounds (`first_input_error`), within a stated round
/// limit (the team stops earlier at tolerance 1e-12).
#[test]
fn conjugate_jacobi_converges_to_the_centralized_mpc_at_2_3_4_and_8_drones() {
    // On the channel prediction (`auto`), and at 3 drones on the dense one.
    let c = "jacobi-conj";
    assert_converges(&[(c, 2, 200), (c, 3, 200), (c, 4, 200), (c, 8, 400)]);
    assert_converges(&[("jacobi-conj-dense", 3, 200)]);
}

/// Issue 14's convergence must-show with the accelerated ADMM (`admm_acceleration`, `rho =
/// 0.3`, `rho_ball = 100`): the first inputs within 1e-6 N of the centralized MPC's at 2, 3, 4
/// and 8 drones on seeded random states, every plan within the input bounds, within a stated
/// round limit.
#[test]
fn accelerated_admm_converges_to_the_centralized_mpc_at_2_3_4_and_8_drones() {
    let a = "admm-fast";
    assert_converges(&[(a, 2, 1600), (a, 3, 1600), (a, 4, 1600), (a, 8, 1600)]);
}

/// The diagnosis of the slow line search, as a test that can fail: colift's Jacobi with the
/// line search is, round for round, the dense block iteration written independently here
/// (block optima by projected Newton on the dense team cost, the step by bisection), and
/// the centralized MPC's plan is the optimum of that dense cost (natural residual). So the
/// slowness is the iteration's, not a defect of the agents.
#[test]
fn jacobi_line_search_is_the_dense_block_iteration() {
    for (m, sample) in [(3, 0), (4, 1)] {
        let sys = team_sys(m);
        let (x, r) = random_state(m, sample);
        let rounds = 40;
        let s = named_settings("jacobi-line", m, rounds);
        let dense = DenseTeam::new(&sys, &s, &x, &r);
        let mut central = centralized(&sys, &s);
        let mut u = vec![0.0; m];
        central.step(&x, &r, &mut u);
        let mut d = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s).unwrap();
        d.step(&x, &r, &mut u);
        let (ud, ustar) = plans(&d, &mut central, m, 12);
        let residual = dense.residual(&ustar);
        assert!(
            residual < 1e-8,
            "M = {m}: centralized residual {residual:e}"
        );
        let mut uref = vec![0.0; m * 12];
        for _ in 0..rounds {
            dense.jacobi_round(&mut uref);
        }
        let diff = ud
            .iter()
            .zip(&uref)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let far = ud
            .iter()
            .zip(&ustar)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        eprintln!("M = {m}: |colift - dense| {diff:.1e} after {rounds} rounds, |U - U*| {far:.1e}");
        // Measured 1.6e-9 and 2.5e-8 (round-off grows along the trajectory).
        assert!(diff < 1e-7 && far > 1e-3, "M = {m}: {diff:e}, {far:e}");
    }
}

#[test]
fn every_iterate_is_within_the_input_bounds_and_the_jacobi_cost_never_rises() {
    for m in [2, 4, 8] {
        let sys = team_sys(m);
        for sample in 0..3 {
            let (x, r) = random_state(m, 100 + sample);
            let names = [
                "jacobi-line",
                "jacobi-accel",
                "jacobi-conj",
                "admm",
                "admm-balance",
                "admm-fast",
                "admm-dense",
                "admm-balance-relax-channel",
            ];
            let mut last = [f64::INFINITY; 8];
            for p in 1..=30 {
                for (c, name) in names.iter().enumerate() {
                    let s = named_settings(name, m, p);
                    let jacobi = s.scheme == Scheme::Jacobi;
                    let mut d = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s).unwrap();
                    let mut u = vec![0.0; m];
                    d.step(&x, &r, &mut u);
                    for a in d.agents() {
                        for &v in a.plan() {
                            assert!((-35.0..=30.0).contains(&v), "{name} iterate {p}: {v}");
                        }
                    }
                    if jacobi {
                        let j = d.team_cost();
                        assert!(
                            j <= last[c] * (1.0 + 1e-12) + 1e-12,
                            "{name} M = {m}, state {sample}: cost rose at iterate {p}: {} -> {j}",
                            last[c]
                        );
                        // The line search's step is in [0, 1] (the conjugate one >= 0).
                        let top = if *name == "jacobi-conj" {
                            1e3 + 1.0
                        } else {
                            1.0
                        };
                        assert!(d
                            .agents()
                            .iter()
                            .all(|a| (0.0..=top).contains(&a.last_step())));
                        last[c] = j;
                    }
                }
            }
        }
    }
}

/// Every scheme and setting the message-layer tests run, at `iterations` rounds: the study's
/// three schemes and the named accelerated, conjugate and balanced settings.
fn every_setting(m: usize, iterations: u32) -> Vec<(&'static str, DmpcSettings)> {
    let study = |scheme| DmpcSettings {
        iterations,
        ..DmpcSettings::study(scheme, m)
    };
    let mut v = vec![
        ("jacobi", study(Scheme::Jacobi)),
        ("admm", study(Scheme::Admm)),
        ("noncooperative", study(Scheme::NonCooperative)),
    ];
    for name in [
        "jacobi-accel",
        "jacobi-conj",
        "admm-balance",
        "admm-fast",
        "admm-dense",
        "admm-balance-dense",
        "admm-balance-relax-channel",
    ] {
        v.push((name, named_settings(name, m, iterations)));
    }
    // The study's Jacobi runs on the channel (`prediction = "auto"`); the dense path too,
    // and the fixed step on the channel.
    v.push((
        "jacobi-dense",
        DmpcSettings {
            prediction: Prediction::Dense,
            ..study(Scheme::Jacobi)
        },
    ));
    v.push((
        "jacobi-weight-channel",
        DmpcSettings {
            prediction: Prediction::Channel,
            jacobi_weight: Some(0.25),
            ..study(Scheme::Jacobi)
        },
    ));
    v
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
    for (name, mut s) in every_setting(m, 5) {
        s.warm_start = true;
        s.tolerance = 1e-6;
        s.network.drop = 0.2;
        s.network.latency = 1;
        s.network.seed = 3;
        let mut sync = Dmpc::new("s", &sys, &InputBounds::study(m), 1.0, s.clone()).unwrap();
        s.mode = Mode::Threads;
        let mut threads = Dmpc::new("t", &sys, &InputBounds::study(m), 1.0, s).unwrap();
        let a = closed_loop(&sys, &mut sync, &x, &r, 15);
        let b = closed_loop(&sys, &mut threads, &x, &r, 15);
        let bits = |v: &[f64]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b), "{name}");
        assert_eq!(sync.stats(), threads.stats());
        // The same run again after a reset: the same inputs (the drop streams restart).
        sync.reset();
        let c = closed_loop(&sys, &mut sync, &x, &r, 15);
        assert_eq!(bits(&a), bits(&c), "{name} after a reset");
    }
}

#[test]
fn messages_are_counted_per_exchange() {
    let m = 5;
    let sys = team_sys(m);
    let (x, r) = random_state(m, 9);
    let n = StateLayout::new(m).n_states() as u64;
    // The line search's two scalars ride with the trajectory; the conjugate directions' six
    // sums and four minima instead with `jacobi_momentum`; the accelerated line search's six
    // (`grad'd`, `r d'd`, `r |Y|^2`, `r Y'd`, `grad's` summed, `-a_lo` by the minimum);
    // ADMM's residual balancing one
    // (its contribution's change, summed), plain ADMM none.
    // On the channel (`jacobi-line` and `jacobi-conj` under `auto`) a message is `2 q N + 1`
    // numbers (`W`'s and `h`'s stages, `c0`; `q = 8`) and the scheme's scalars, whatever the
    // team size.
    for (name, len) in [
        ("jacobi-line", 2 * 8 * 12 + 1 + 2),
        ("jacobi-line-channel", 195),
        ("jacobi-conj", 2 * 8 * 12 + 1 + 10),
        ("jacobi-accel", 2 * 8 * 12 + 1 + 6),
        // ADMM on the channel: its `c_i,k`, `h_i,k`, `c0_i`; with residual balancing its
        // change `|c_i^k - c_i^(k-1)|^2` summed.
        ("admm-channel", 2 * 8 * 12 + 1),
        ("admm-balance", 2 * 8 * 12 + 1 + 1),
    ] {
        let mut s = named_settings(name, m, 3);
        s.tolerance = 1e-300;
        let mut d = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s).unwrap();
        assert_eq!(d.prediction(), Prediction::Channel, "{name}");
        let mut u = vec![0.0; m];
        d.step(&x, &r, &mut u);
        assert_eq!(d.stats().traffic.messages, 32, "{name}");
        assert_eq!(d.stats().traffic.bytes, 32 * (8 * len + 16), "{name}");
    }
    for (name, extra) in [
        ("jacobi-line-dense", 2),
        ("jacobi-conj", 10),
        ("jacobi-accel", 6),
        ("admm", 0),
        ("admm-balance", 1),
        ("admm-fast", 1),
    ] {
        let mut s = named_settings(name, m, 3);
        s.tolerance = 1e-300;
        s.prediction = Prediction::Dense;
        let mut d = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s).unwrap();
        let mut u = vec![0.0; m];
        d.step(&x, &r, &mut u);
        // 3 rounds + the first exchange, 2 (M - 1) messages each.
        assert_eq!(d.stats().traffic.messages, 4 * 2 * 4, "{name}");
        assert_eq!(d.messages_last_sample(), 32, "{name}");
        assert_eq!(
            d.stats().traffic.bytes,
            32 * (8 * (n * 12 + extra) + 16),
            "{name}"
        );
        assert_eq!(d.stats().traffic.dropped, 0);
        assert_eq!(d.stats().outcome(), None);
    }
}

/// A fig5-like scenario for `m` drones on the exact plant: the ball displaced at 15 s,
/// drone 1 displaced at 20 s, a reference step at 30 s.
fn team_scenario(m: usize) -> colift::scenario::Scenario {
    parse("team.toml", &team_text(m)).unwrap()
}

/// The text of [`team_scenario`].
fn team_text(m: usize) -> String {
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
    text
}

/// `jacobi_acceleration` and `rho_balance` from a file land in their settings (omitted: the
/// study's), and a bad value is a located error naming the key and what is allowed.
#[test]
fn the_acceleration_and_balancing_keys_of_a_file_and_their_errors() {
    use colift::scenario::ControllerSpec;
    let runs = "[[runs]]\nlabel = \"a\"\ncontroller = { type = \"dmpc\", scheme = \"admm\", rho_balance = 4.0 }\n\
                [[runs]]\nlabel = \"j\"\ncontroller = { type = \"dmpc\", jacobi_acceleration = false }\n\
                [[runs]]\nlabel = \"d\"\ncontroller = { type = \"dmpc\" }\n\
                [[runs]]\nlabel = \"f\"\ncontroller = { type = \"dmpc\", scheme = \"admm\", admm_acceleration = true, rho_ball = 100.0, jacobi_momentum = true }\n";
    let sc = parse("t.toml", &(team_text(3) + runs)).unwrap();
    let dmpc = |k: usize| match &sc.runs[k].controller {
        ControllerSpec::Dmpc(s) => s.clone(),
        other => panic!("{other:?}"),
    };
    let study = DmpcSettings::study(Scheme::Jacobi, 3);
    assert_eq!(dmpc(1).rho_balance, 4.0);
    assert_eq!(dmpc(1).jacobi_acceleration, study.jacobi_acceleration);
    assert!(!dmpc(2).jacobi_acceleration);
    assert_eq!(dmpc(2).rho_balance, study.rho_balance);
    assert_eq!(dmpc(3).jacobi_acceleration, study.jacobi_acceleration);
    assert!(dmpc(4).admm_acceleration && dmpc(4).jacobi_momentum);
    assert_eq!(dmpc(4).rho_ball, 100.0);
    assert_eq!(dmpc(3).rho_ball, study.rho_ball);
    for (line, needles) in [
        (
            "controller = { type = \"dmpc\", scheme = \"admm\", rho_balance = 0.5 }",
            [
                "runs[1].controller.rho_balance",
                "0.5",
                "0 (rho fixed) or a finite factor > 1",
            ],
        ),
        (
            "controller = { type = \"dmpc\", jacobi_acceleration = 1 }",
            ["jacobi_acceleration", "1", "bool"],
        ),
        (
            "controller = { type = \"lqr\", rho_balance = 10.0 }",
            ["rho_balance", "dmpc", "only"],
        ),
    ] {
        assert_located_error(line, &needles);
    }
}

/// A run with controller line `line` after `team_text(3)` is an error located on that line
/// whose message holds every one of `needles`.
fn assert_located_error(line: &str, needles: &[&str]) {
    let text = team_text(3) + &format!("[[runs]]\nlabel = \"d\"\n{line}\n");
    let msg = parse("bad.toml", &text).unwrap_err().to_string();
    let want_line = text.lines().count();
    assert!(
        msg.starts_with(&format!("bad.toml:{want_line}:")),
        "{line}: not located on line {want_line}: {msg}"
    );
    for n in needles {
        assert!(msg.contains(n), "{line}: `{n}` not in {msg}");
    }
}

/// The built-in `team-N` on the exact plant with the DMPC (10 rounds per sample): the same
/// run without losses and with a fifth of the messages lost.
#[test]
fn with_a_fifth_of_the_messages_lost_the_run_completes_and_reports_the_losses() {
    for m in [2, 4] {
        let sc = colift::scenario::builtin(&format!("team-{m}")).unwrap();
        let design = sc.design(sc.ts).unwrap();
        for (scheme, prediction) in [
            (Scheme::Jacobi, Prediction::Auto),
            (Scheme::Admm, Prediction::Auto),
            (Scheme::Admm, Prediction::Dense),
        ] {
            let mut falls = vec![];
            for drop in [0.0, 0.2] {
                let mut s = DmpcSettings::study(scheme, m);
                s.prediction = prediction;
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
                // `auto`: both schemes on the channel.
                let on = d.prediction();
                assert_eq!(on == Prediction::Dense, prediction == Prediction::Dense);
                let run = sc.run_one(&mut d, &mut |_| {}).unwrap();
                let stats = d.stats();
                assert!(run.stopped.is_none(), "{:?}", run.stopped);
                eprintln!(
                    "team-{m} {} {} drop {drop}: falls {:?}, peak |x| {:.3} m of {}; {:?}",
                    scheme.as_str(),
                    on.as_str(),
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
            eprintln!(
                "team-{m} {} {}: falls without / with 20 % lost: {falls:?}",
                scheme.as_str(),
                prediction.as_str()
            );
            // Issue 14's must-show, on this seeded run: the ball stays on the beam with a
            // fifth of the messages lost, under the default settings (with conjugate
            // directions, `jacobi_momentum`, it fell on team-2 and team-4: README).
            assert_eq!(falls, [0, 0], "team-{m} {} {prediction:?}", scheme.as_str());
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
    for (name, mut s) in every_setting(m, 10) {
        s.warm_start = true;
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
        assert_eq!(peak, 0, "{name} allocated {peak} bytes");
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
        ("rho_balance", |s| s.rho_balance = 0.5),
        ("rho_balance", |s| s.rho_balance = f64::NAN),
        ("rho_ball", |s| s.rho_ball = 0.0),
        ("rho_ball", |s| s.rho_ball = f64::INFINITY),
        // The accelerated ADMM is on the dense prediction only.
        ("prediction", |s| {
            s.prediction = Prediction::Channel;
            s.admm_acceleration = true;
        }),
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

/// The team problem as dense matrices, independent of the agents' code: `Gamma` built
/// column by column from the prediction, `J(U)`, its gradient and Hessian piece, the
/// box-projected natural residual `|U - clip(U - grad J)|` (zero exactly at the optimum).
struct DenseTeam {
    m: usize,
    nh: usize,
    n: usize,
    ball: usize,
    gamma: DMatrix<f64>,
    e0: nalgebra::DVector<f64>,
    q: Vec<f64>,
    r: Vec<f64>,
    rb: f64,
    lo: f64,
    hi: f64,
}

impl DenseTeam {
    fn new(sys: &DiscreteSs, s: &DmpcSettings, x: &[f64], x_ref: &[f64]) -> Self {
        use colift::control::distributed::TeamPrediction;
        let pred = TeamPrediction::new(sys, s.horizon);
        let (n, m, nh) = (pred.n, pred.m, pred.horizon);
        let mut gamma = DMatrix::zeros(n * nh, m * nh);
        let mut unit = vec![0.0; nh];
        let mut col = vec![0.0; n * nh];
        for i in 0..m {
            for j in 0..nh {
                unit.fill(0.0);
                unit[j] = 1.0;
                pred.apply(i, &unit, &mut col);
                gamma.column_mut(i * nh + j).copy_from_slice(&col);
            }
        }
        let xv = nalgebra::DVector::from_column_slice(x);
        let mut e0 = &pred.phi * xv;
        for k in 0..nh {
            for c in 0..n {
                e0[k * n + c] -= x_ref[c];
            }
        }
        DenseTeam {
            m,
            nh,
            n,
            ball: StateLayout::new(m).position(Quantity::BallPosition),
            gamma,
            e0,
            q: s.q.clone(),
            r: s.r.clone(),
            rb: s.ball_quadratic,
            lo: -35.0,
            hi: 30.0,
        }
    }

    fn e(&self, u: &[f64]) -> nalgebra::DVector<f64> {
        &self.e0 + &self.gamma * nalgebra::DVector::from_column_slice(u)
    }

    /// Ball violation `s_k` and its sign at every stage (the ball's reference is 0 here).
    fn ball(&self, e: &nalgebra::DVector<f64>, k: usize) -> (f64, f64) {
        let y = e[k * self.n + self.ball];
        ((y.abs() - 1.0).max(0.0), y.signum())
    }

    fn cost(&self, u: &[f64]) -> f64 {
        let e = self.e(u);
        let mut j = 0.0;
        for (c, v) in e.iter().enumerate() {
            j += self.q[c % self.n] * v * v;
        }
        for (c, v) in u.iter().enumerate() {
            j += self.r[c / self.nh] * v * v;
        }
        for k in 0..self.nh {
            let (s, _) = self.ball(&e, k);
            j += self.rb * s * s;
        }
        j
    }

    fn grad(&self, u: &[f64]) -> Vec<f64> {
        let e = self.e(u);
        let mut w = nalgebra::DVector::zeros(e.len());
        for (c, v) in e.iter().enumerate() {
            w[c] = 2.0 * self.q[c % self.n] * v;
        }
        for k in 0..self.nh {
            let (s, sg) = self.ball(&e, k);
            w[k * self.n + self.ball] += 2.0 * self.rb * s * sg;
        }
        let g = self.gamma.transpose() * w;
        (0..u.len())
            .map(|c| g[c] + 2.0 * self.r[c / self.nh] * u[c])
            .collect()
    }

    /// The Hessian of the quadratic piece at `u` (ball stages violated there active).
    fn hessian(&self, u: &[f64]) -> DMatrix<f64> {
        let e = self.e(u);
        let mut wg = self.gamma.clone();
        for c in 0..e.len() {
            let mut w = 2.0 * self.q[c % self.n];
            if c % self.n == self.ball && self.ball(&e, c / self.n).0 > 0.0 {
                w += 2.0 * self.rb;
            }
            wg.row_mut(c).scale_mut(w);
        }
        let mut h = self.gamma.transpose() * wg;
        for c in 0..u.len() {
            h[(c, c)] += 2.0 * self.r[c / self.nh];
        }
        h
    }

    fn residual(&self, u: &[f64]) -> f64 {
        let g = self.grad(u);
        u.iter()
            .zip(&g)
            .map(|(v, gv)| (v - (v - gv).clamp(self.lo, self.hi)).abs())
            .fold(0.0, f64::max)
    }

    /// Drone `i`'s block optimum with the others fixed, by projected Newton steps with
    /// backtracking on the exact cost (independent of the agents' local QP).
    fn block_optimum(&self, u: &[f64], i: usize) -> Vec<f64> {
        let nh = self.nh;
        let mut z = u.to_vec();
        for _ in 0..200 {
            let g = self.grad(&z);
            let b = &g[i * nh..(i + 1) * nh];
            let blk = &z[i * nh..(i + 1) * nh];
            let res = blk
                .iter()
                .zip(b)
                .map(|(v, gv)| (v - (v - gv).clamp(self.lo, self.hi)).abs())
                .fold(0.0, f64::max);
            if res < 1e-13 {
                break;
            }
            let free: Vec<usize> = (0..nh)
                .filter(|&j| {
                    !((blk[j] <= self.lo && b[j] > 0.0) || (blk[j] >= self.hi && b[j] < 0.0))
                })
                .collect();
            let h = self.hessian(&z);
            let hf = DMatrix::from_fn(free.len(), free.len(), |a, c| {
                h[(i * nh + free[a], i * nh + free[c])]
            });
            let gf = nalgebra::DVector::from_iterator(free.len(), free.iter().map(|&j| b[j]));
            let p = hf.cholesky().unwrap().solve(&gf);
            let j0 = self.cost(&z);
            let mut t = 1.0;
            let mut best = z.clone();
            for _ in 0..60 {
                let mut y = z.clone();
                for (a, &j) in free.iter().enumerate() {
                    y[i * nh + j] = (z[i * nh + j] - t * p[a]).clamp(self.lo, self.hi);
                }
                if self.cost(&y) < j0 {
                    best = y;
                    break;
                }
                t *= 0.5;
            }
            if best == z {
                break;
            }
            z = best;
        }
        z[i * nh..(i + 1) * nh].to_vec()
    }

    /// One Jacobi round with the exact line search on `[0, 1]` (bisection on `phi'`).
    fn jacobi_round(&self, u: &mut [f64]) -> f64 {
        let nh = self.nh;
        let mut d = vec![0.0; u.len()];
        for i in 0..self.m {
            let v = self.block_optimum(u, i);
            for j in 0..nh {
                d[i * nh + j] = v[j] - u[i * nh + j];
            }
        }
        let dphi = |a: f64| {
            let y: Vec<f64> = u.iter().zip(&d).map(|(v, dv)| v + a * dv).collect();
            self.grad(&y)
                .iter()
                .zip(&d)
                .map(|(g, dv)| g * dv)
                .sum::<f64>()
        };
        let a = if dphi(0.0) >= 0.0 {
            0.0
        } else if dphi(1.0) <= 0.0 {
            1.0
        } else {
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..80 {
                let mid = 0.5 * (lo + hi);
                if dphi(mid) < 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            0.5 * (lo + hi)
        };
        for (v, dv) in u.iter_mut().zip(&d) {
            *v += a * dv;
        }
        a
    }

    /// The condition number of the Hessian piece at `u` on the inputs off their bounds,
    /// preconditioned by its drone blocks (`D^-1/2 H D^-1/2`): what governs Jacobi.
    fn block_condition(&self, u: &[f64]) -> f64 {
        let h = self.hessian(u);
        let free: Vec<usize> = (0..u.len())
            .filter(|&c| u[c] > self.lo + 1e-7 && u[c] < self.hi - 1e-7)
            .collect();
        let nf = free.len();
        let mut d = DMatrix::zeros(nf, nf);
        for a in 0..nf {
            for b in 0..nf {
                if free[a] / self.nh == free[b] / self.nh {
                    d[(a, b)] = h[(free[a], free[b])];
                }
            }
        }
        let hf = DMatrix::from_fn(nf, nf, |a, b| h[(free[a], free[b])]);
        let l = d.cholesky().unwrap().l();
        let li = l.try_inverse().unwrap();
        let p = &li * hf * li.transpose();
        let ev = nalgebra::SymmetricEigen::new(p).eigenvalues;
        ev.max() / ev.min()
    }
}

/// The whole plan of the team (drone after drone) and of the centralized MPC.
fn plans(dmpc: &Dmpc, central: &mut Mpc, m: usize, nh: usize) -> (Vec<f64>, Vec<f64>) {
    let ud: Vec<f64> = dmpc
        .agents()
        .iter()
        .flat_map(|a| a.plan().to_vec())
        .collect();
    let plan = central.plan().unwrap();
    let mut uc = vec![0.0; m * nh];
    for k in 0..nh {
        for i in 0..m {
            uc[i * nh + k] = plan.input(k)[i];
        }
    }
    (ud, uc)
}

/// Exploration (printed): colift's Jacobi against the dense reference iteration, the
/// centralized optimum's natural residual, the cost gap and the block condition number.
#[test]
#[ignore = "exploration: prints the Jacobi diagnosis"]
fn probe_jacobi_against_a_dense_reference() {
    let teams: Vec<usize> = std::env::var("DMPC_PROBE_M")
        .unwrap_or("2,3".into())
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let checkpoints = [10u32, 50, 200, 1000];
    for m in teams {
        let sys = team_sys(m);
        for sample in 0..2 {
            let (x, r) = random_state(m, sample);
            let s0 = settings(Scheme::Jacobi, m, 1);
            let dense = DenseTeam::new(&sys, &s0, &x, &r);
            let mut central = centralized(&sys, &s0);
            let mut uc0 = vec![0.0; m];
            central.step(&x, &r, &mut uc0);
            let (_, ustar) = plans(
                &Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s0.clone()).unwrap(),
                &mut central,
                m,
                12,
            );
            let jstar = dense.cost(&ustar);
            eprintln!(
                "M = {m} state {sample}: central residual {:.1e}, J* = {jstar:.6}, block kappa {:.3e}, active ball stages {}",
                dense.residual(&ustar),
                dense.block_condition(&ustar),
                (0..12).filter(|&k| dense.ball(&dense.e(&ustar), k).0 > 0.0).count()
            );
            let mut uref = vec![0.0; m * 12];
            let mut done = 0;
            for &p in &checkpoints {
                while done < p {
                    dense.jacobi_round(&mut uref);
                    done += 1;
                }
                let mut s = settings(Scheme::Jacobi, m, p);
                s.jacobi_momentum = false;
                s.jacobi_acceleration = false;
                let mut d = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s.clone()).unwrap();
                let mut u = vec![0.0; m];
                d.step(&x, &r, &mut u);
                let (ud, _) = plans(&d, &mut central, m, 12);
                s.jacobi_momentum = true;
                let mut d = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s).unwrap();
                d.step(&x, &r, &mut u);
                let (up, _) = plans(&d, &mut central, m, 12);
                let err_plane = up
                    .iter()
                    .zip(&ustar)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                let diff = ud
                    .iter()
                    .zip(&uref)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                let err = ud
                    .iter()
                    .zip(&ustar)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                let err_ref = uref
                    .iter()
                    .zip(&ustar)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                eprintln!(
                    "  {p:5} rounds: colift-dense {diff:.1e}; |U-U*| colift {err:.1e} dense {err_ref:.1e}; J-J* colift {:.2e} dense {:.2e}; residual colift {:.1e}; plane |U-U*| {err_plane:.1e} J-J* {:.2e}",
                    dense.cost(&ud) - jstar,
                    dense.cost(&uref) - jstar,
                    dense.residual(&ud),
                    dense.cost(&up) - jstar
                );
            }
        }
    }
}

/// Exploration (printed): the first round at which colift's Jacobi (line search) leaves the
/// dense reference's round from the same plan, with the step, the local QPs' statuses.
#[test]
#[ignore = "exploration: prints where colift's round differs from the reference's"]
fn probe_jacobi_round_by_round() {
    let m: usize = std::env::var("DMPC_PROBE_M")
        .unwrap_or("4".into())
        .parse()
        .unwrap();
    let sample: u64 = std::env::var("DMPC_PROBE_STATE")
        .unwrap_or("0".into())
        .parse()
        .unwrap();
    let sys = team_sys(m);
    let (x, r) = random_state(m, sample);
    let s0 = named_settings("jacobi-line", m, 1);
    let dense = DenseTeam::new(&sys, &s0, &x, &r);
    let run = |p: u32| {
        let s = DmpcSettings {
            iterations: p,
            ..s0.clone()
        };
        let mut d = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s).unwrap();
        let mut u = vec![0.0; m];
        d.step(&x, &r, &mut u);
        d
    };
    let flat =
        |d: &Dmpc| -> Vec<f64> { d.agents().iter().flat_map(|a| a.plan().to_vec()).collect() };
    let mut shown = 0;
    for p in 1..400u32 {
        let up = flat(&run(p));
        let next = run(p + 1);
        let un = flat(&next);
        let mut uref = up.clone();
        let a = dense.jacobi_round(&mut uref);
        let diff = un
            .iter()
            .zip(&uref)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        if diff > 1e-8 || p % 50 == 0 {
            eprintln!(
                "round {}: |colift - reference| {diff:.1e}; step colift {:?} reference {a:.6}; statuses {:?}; J {:.10} vs {:.10}",
                p + 1,
                next.agents().iter().map(|a| a.last_step()).collect::<Vec<_>>(),
                next.agents().iter().map(|a| a.last_status()).collect::<Vec<_>>(),
                dense.cost(&un),
                dense.cost(&uref)
            );
            if diff > 1e-8 {
                shown += 1;
                if shown > 5 {
                    break;
                }
            }
        }
    }
}

/// Exploration (printed): rounds to first inputs within 1e-6 of the centralized MPC's, per
/// team size and scheme, worst over seeded states (limits doubled from 25 up to
/// `DMPC_PROBE_CAP`, default 3200; `>cap` when not reached). Rerun:
/// `cargo test --test it distributed::probe_rounds_to -- --ignored --nocapture`.
#[test]
#[ignore = "exploration: prints rounds to 1e-6 per team size and scheme"]
fn probe_rounds_to_a_micronewton() {
    let cap: u32 = std::env::var("DMPC_PROBE_CAP")
        .unwrap_or("3200".into())
        .parse()
        .unwrap();
    let teams: Vec<usize> = std::env::var("DMPC_PROBE_M")
        .unwrap_or("2,3,4,8".into())
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let names: Vec<String> = std::env::var("DMPC_PROBE_SCHEMES")
        .unwrap_or(
            "jacobi-conj,admm-fast,jacobi-accel,jacobi-line,admm,admm-balance,admm-balance-relax"
                .into(),
        )
        .split(',')
        .map(String::from)
        .collect();
    for m in teams {
        let states = if m >= 8 { 2 } else { 3 };
        for name in &names {
            let mut worst = 0;
            for sample in 0..states {
                let mut p = 25;
                let found = loop {
                    let s = named_settings(name, m, p);
                    let sys = team_sys(m);
                    let mut central = centralized(&sys, &s);
                    let mut d = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s).unwrap();
                    let (x, r) = random_state(m, sample);
                    let (mut uc, mut ud) = (vec![0.0; m], vec![0.0; m]);
                    central.step(&x, &r, &mut uc);
                    let info = d.step(&x, &r, &mut ud);
                    let err = uc
                        .iter()
                        .zip(&ud)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max);
                    if err < 1e-6 {
                        break Some(info.iterations);
                    }
                    if p >= cap {
                        break None;
                    }
                    p *= 2;
                };
                worst = match (found, worst) {
                    (None, _) | (_, u32::MAX) => u32::MAX,
                    (Some(k), w) => w.max(k),
                };
            }
            let text = if worst == u32::MAX {
                format!(">{cap}")
            } else {
                format!("<= {worst}")
            };
            eprintln!("M = {m} {name}: rounds to 1e-6 (worst of {states} states): {text}");
        }
    }
}

/// Exploration (printed): per seeded state, the first-input error against the centralized
/// MPC after 50, 100, .. 3200 rounds, the accelerated Jacobi's refused steps and ADMM's final
/// `rho`. `DMPC_PROBE_M`, `DMPC_PROBE_SCHEMES` (names of `named_settings`), `DMPC_PROBE_STATES`.
#[test]
#[ignore = "exploration: prints the error by round per state"]
fn probe_errors_by_round() {
    let env = |k: &str, d: &str| std::env::var(k).unwrap_or(d.into());
    let teams: Vec<usize> = env("DMPC_PROBE_M", "3")
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let states: u64 = env("DMPC_PROBE_STATES", "3").parse().unwrap();
    let names = env("DMPC_PROBE_SCHEMES", "jacobi-accel,admm-balance");
    for m in teams {
        let sys = team_sys(m);
        for name in names.split(',') {
            for sample in 0..states {
                let (x, r) = random_state(m, sample);
                let s0 = named_settings(name, m, 1);
                let mut line = format!("M = {m} {name} state {sample}:");
                for p in [50, 100, 200, 400, 800, 1600, 3200] {
                    let s = named_settings(name, m, p);
                    let mut central = centralized(&sys, &s);
                    let mut d = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s).unwrap();
                    let (mut uc, mut ud) = (vec![0.0; m], vec![0.0; m]);
                    central.step(&x, &r, &mut uc);
                    let info = d.step(&x, &r, &mut ud);
                    let err = uc
                        .iter()
                        .zip(&ud)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max);
                    let a = &d.agents()[0];
                    line += &format!(
                        " {p}:{err:.1e} ({} r, {} ref, rho {}, a {:.1e}",
                        info.iterations,
                        a.restarts(),
                        a.rho(),
                        a.last_step()
                    );
                    if std::env::var("DMPC_PROBE_RESIDUAL").is_ok() {
                        let dense = DenseTeam::new(&sys, &s0, &x, &r);
                        let (ud, uc) = plans(&d, &mut central, m, 12);
                        let mut un = ud.clone();
                        let a_dense = dense.jacobi_round(&mut un);
                        line += &format!(
                            ", res {:.1e} central {:.1e}, J-J* {:.1e}, dense round a {a_dense:.1e} res {:.1e}, qp {:?}",
                            dense.residual(&ud),
                            dense.residual(&uc),
                            dense.cost(&ud) - dense.cost(&uc),
                            dense.residual(&un),
                            d.agents().iter().map(|a| a.last_status()).collect::<Vec<_>>()
                        );
                    }
                    line += ")";
                }
                eprintln!("{line}");
            }
        }
    }
}

/// A probe's setting `k` from the environment, `d` when unset.
fn probe_env(k: &str, d: &str) -> String {
    std::env::var(k).unwrap_or(d.into())
}

/// A probe's comma-separated list `k` from the environment, `d` when unset.
fn probe_list(k: &str, d: &str) -> Vec<String> {
    probe_env(k, d).split(',').map(String::from).collect()
}

/// `named_settings(name, m, rounds)` for the closed loop: warm start, tolerance 1e-6,
/// horizon `nh`.
fn closed_loop_settings(name: &str, m: usize, rounds: u32, nh: usize) -> DmpcSettings {
    DmpcSettings {
        warm_start: true,
        tolerance: 1e-6,
        horizon: nh,
        ..named_settings(name, m, rounds)
    }
}

/// The DMPC of `s` on a scenario's design model `sys`, input bounds and beam.
fn scenario_dmpc(sc: &colift::scenario::Scenario, sys: &DiscreteSs, s: DmpcSettings) -> Dmpc {
    Dmpc::new("d", sys, &sc.input_bounds, sc.params.half_length, s).unwrap()
}

/// The closed-loop cost `sum_k e_k' Q e_k + u_k' R u_k` of a run's samples (team-bench's).
fn closed_loop_cost(samples: &[colift::sim::Sample], q: &[f64], r: &[f64]) -> f64 {
    samples
        .iter()
        .map(|s| {
            let e: f64 =
                s.x.iter()
                    .zip(&s.x_ref)
                    .zip(q)
                    .map(|((x, xr), w)| w * (x - xr) * (x - xr))
                    .sum();
            e + s.u.iter().zip(r).map(|(u, w)| w * u * u).sum::<f64>()
        })
        .sum()
}

/// Exploration (printed): what the defaults are chosen from. On team-bench's runs (the
/// built-in `team-N`, its first 10 s, horizon 12, the exact plant), per setting of
/// `named_settings` in the closed loop (warm start, tolerance 1e-6) at 1, 3 and 10 rounds
/// per sample: the closed-loop cost relative to the centralized dense MPC's, the ball's
/// falls, the rounds per sample. `DMPC_PROBE_M` (default 2,4,8), `DMPC_PROBE_SCHEMES`,
/// `DMPC_PROBE_ROUNDS` (default 1,3,10), `DMPC_PROBE_DURATION` (s, default 10),
/// `DMPC_PROBE_HORIZON` (the centralized MPC's and the agents', default 12). Rerun:
/// `cargo test --test it distributed::probe_closed_loop -- --ignored --nocapture`.
#[test]
#[ignore = "exploration: prints closed-loop costs per setting"]
fn probe_closed_loop_of_the_settings() {
    use colift::scenario::team::TeamSpec;
    let (env, list) = (probe_env, probe_list);
    let duration: f64 = env("DMPC_PROBE_DURATION", "10").parse().unwrap();
    let rounds: Vec<u32> = list("DMPC_PROBE_ROUNDS", "1,3,10")
        .iter()
        .map(|v| v.parse().unwrap())
        .collect();
    let names = list(
        "DMPC_PROBE_SCHEMES",
        "jacobi-line,jacobi-accel,jacobi-conj,admm,admm-balance,admm-balance-relax,admm-fast",
    );
    // The horizon of the centralized MPC and of the agents (default: the study's, 12).
    let horizon: Option<usize> = std::env::var("DMPC_PROBE_HORIZON")
        .ok()
        .map(|v| v.parse().unwrap());
    for m in list("DMPC_PROBE_M", "2,4,8") {
        let m: usize = m.parse().unwrap();
        let mut spec = TeamSpec::new(m);
        spec.duration = duration;
        let sc = spec.scenario().unwrap();
        let design = sc.design(sc.ts).unwrap();
        let mut study = DmpcSettings::study(Scheme::Jacobi, m);
        study.horizon = horizon.unwrap_or(study.horizon);
        let ball = StateBound {
            index: StateLayout::new(m).position(Quantity::BallPosition),
            lower: -sc.params.half_length,
            upper: sc.params.half_length,
            softness: Softness::Soft {
                l1: 1e-12,
                quadratic: study.ball_quadratic,
            },
        };
        let mut central = Mpc::builder(&design.discrete, study.horizon)
            .weights(
                DMatrix::from_diagonal(&study.q.clone().into()),
                DMatrix::from_diagonal(&study.r.clone().into()),
            )
            .input_bounds(sc.input_bounds.clone())
            .state_bound(ball)
            .build("central")
            .unwrap();
        let mut samples = vec![];
        let run = sc
            .run_one(&mut central, &mut |s| samples.push(s.to_sample()))
            .unwrap();
        let reference = closed_loop_cost(&samples, &study.q, &study.r);
        eprintln!(
            "team-{m} central-dense: cost {reference:.6}, falls {}",
            run.crossings.len()
        );
        for name in &names {
            let mut line = format!("team-{m} {name}:");
            for &p in &rounds {
                let s = closed_loop_settings(name, m, p, study.horizon);
                let mut d = scenario_dmpc(&sc, &design.discrete, s);
                let mut samples = vec![];
                let run = sc
                    .run_one(&mut d, &mut |s| samples.push(s.to_sample()))
                    .unwrap();
                let cost = closed_loop_cost(&samples, &study.q, &study.r);
                let st = d.stats();
                line += &format!(
                    "  {p}: cost/central {:.4}, falls {}{}, {:.1} rounds",
                    cost / reference,
                    run.crossings.len(),
                    if run.stopped.is_some() {
                        " (stopped)"
                    } else {
                        ""
                    },
                    st.iterations as f64 / st.samples.max(1) as f64
                );
            }
            eprintln!("{line}");
        }
    }
}

/// The agents on the channel prediction (issue 14): Jacobi with the exact line search on
/// `W` (`8 N`) and `h` instead of `E` (`(4M + 2) N`) is the same iteration. On seeded random
/// states at 3, 4 and 8 drones, after every round count from 1 to 30, the plans equal the
/// dense prediction's to 1e-8 relative (both run exactly that many rounds), every plan
/// within the input bounds; the accelerated line search at 4 drones likewise; the
/// conjugate directions at 4 drones to 1e-7 for 26 rounds (measured 6.3e-9; after the
/// refresh of round 25 their restarts amplify the rounding: 1.7e-4 relative at round 30,
/// where the team cost still agrees to 1e-7, asserted to 1e-6). Measured worst for the line
/// search: 1.4e-10, 4.6e-12, 8.2e-14 relative at 3, 4, 8 drones; the accelerated 4.5e-13.
#[test]
fn channel_jacobi_iterates_equal_the_dense_jacobis_round_by_round() {
    // (setting, drones, state, plans compared up to this round, their tolerance)
    for (name, m, sample, exact, tol) in [
        ("jacobi-line", 3, 30, 30, 1e-8),
        ("jacobi-line", 4, 31, 30, 1e-8),
        ("jacobi-line", 8, 32, 30, 1e-8),
        ("jacobi-conj", 4, 33, 26, 1e-7),
        ("jacobi-accel", 4, 34, 30, 1e-8),
    ] {
        let sys = team_sys(m);
        let (x, r) = random_state(m, sample);
        let (mut worst, mut worst_j): (f64, f64) = (0.0, 0.0);
        for rounds in 1..=30 {
            let run = |prediction| {
                let mut s = named_settings(name, m, rounds);
                s.tolerance = 1e-300;
                s.prediction = prediction;
                let mut d = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s).unwrap();
                let mut u = vec![0.0; m];
                d.step(&x, &r, &mut u);
                assert_eq!(d.prediction(), prediction);
                assert_eq!(d.last_rounds(), rounds);
                let plans: Vec<f64> = d.agents().iter().flat_map(|a| a.plan().to_vec()).collect();
                assert!(plans.iter().all(|v| (-35.0..=30.0).contains(v)));
                (plans, d.team_cost())
            };
            let (dense, jd) = run(Prediction::Dense);
            let (chan, jc) = run(Prediction::Channel);
            let scale = dense.iter().fold(1.0_f64, |a, v| a.max(v.abs()));
            let diff = dense
                .iter()
                .zip(&chan)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            worst_j = worst_j.max((jc - jd).abs() / jd.abs());
            // The team cost from W, h, c0 is E'QE + ..: the same to 1e-9 relative (the
            // conjugate directions' to 1e-6 beyond their exact rounds).
            let tol_j = if rounds <= exact { 1e-9 } else { 1e-6 };
            assert!(
                (jc - jd).abs() <= tol_j * jd.abs(),
                "{name} M = {m}, {rounds} rounds: J {jc} vs {jd}"
            );
            if rounds > exact {
                continue;
            }
            worst = worst.max(diff / scale);
            assert!(
                diff <= tol * scale,
                "{name} M = {m}, {rounds} rounds: |U_channel - U_dense| = {diff:e} (scale {scale})"
            );
        }
        eprintln!(
            "{name} M = {m}: worst relative |U_channel - U_dense| over 30 rounds {worst:.1e}, cost {worst_j:.1e}"
        );
    }
}

/// On the channel, Jacobi with the plain line search still converges to the centralized
/// MPC: at 2 drones within 1e-5 N of its first inputs after 3000 rounds on the convergence
/// tests' states (the dense line search's measured floor, `jacobi_and_admm_first_inputs_..`),
/// every plan within the bounds (`first_input_error`). (At 3 drones and more the plain line
/// search is slow on either prediction, 5.9 -> 0.69 N from 30 to 1000 rounds at 3; the
/// channel's conjugate directions converge there: `conjugate_jacobi_converges_..` runs on
/// the channel.)
#[test]
fn channel_jacobi_converges_to_the_centralized_mpc() {
    let line = |m, p| named_settings("jacobi-line-channel", m, p);
    let (err, rounds) = first_input_error(2, &line(2, 3000), 6);
    eprintln!("channel jacobi M = 2: {err:.1e} after at most {rounds} rounds");
    assert!(err < 1e-5, "channel jacobi M = 2: {err:e}");
}

/// `prediction = "auto"` takes the channel only where it applies: the study's Jacobi, its
/// conjugate directions and the accelerated one on the exact team model are on it; ADMM and
/// the Nash scheme, and a model
/// whose coupling is not through a channel, are on the dense prediction (and say why);
/// `"channel"` there is an error naming the key.
#[test]
fn the_prediction_setting_takes_the_channel_where_it_applies() {
    let m = 3;
    let sys = team_sys(m);
    let b = InputBounds::study(m);
    let build = |sys: &DiscreteSs, s: DmpcSettings| Dmpc::new("d", sys, &b, 1.0, s);
    for s in [
        DmpcSettings::study(Scheme::Jacobi, m),
        named_settings("jacobi-conj", m, 3),
        named_settings("jacobi-accel", m, 3),
        DmpcSettings::study(Scheme::Admm, m),
        named_settings("admm-balance-relax", m, 3),
        named_settings("admm-channel", m, 3),
    ] {
        let d = build(&sys, s).unwrap();
        assert_eq!(d.prediction(), Prediction::Channel);
        assert_eq!(d.dense_because(), None);
    }
    for s in [
        named_settings("admm-fast", m, 3),
        DmpcSettings::study(Scheme::NonCooperative, m),
    ] {
        let d = build(&sys, s.clone()).unwrap();
        assert_eq!(d.prediction(), Prediction::Dense, "{s:?}");
        assert!(d.dense_because().unwrap().contains("not on the channel"));
        let e = build(
            &sys,
            DmpcSettings {
                prediction: Prediction::Channel,
                ..s
            },
        )
        .unwrap_err();
        assert!(e.to_string().starts_with("`prediction`"), "{e}");
    }
    // Drone 1's altitude rate driven by drone 3's angle: no longer block diagonal plus a
    // channel.
    let mut bent = sys.clone();
    let l = StateLayout::new(m);
    bent.a[(
        l.rate(Quantity::Altitude(0)),
        l.position(Quantity::CableAngle(2)),
    )] += 1e-3;
    let d = build(&bent, DmpcSettings::study(Scheme::Jacobi, m)).unwrap();
    assert_eq!(d.prediction(), Prediction::Dense);
    assert!(d
        .dense_because()
        .unwrap()
        .contains("not block diagonal plus a channel"));
    let s = DmpcSettings {
        prediction: Prediction::Channel,
        ..DmpcSettings::study(Scheme::Jacobi, m)
    };
    let e = build(&bent, s).unwrap_err().to_string();
    assert!(
        e.starts_with("`prediction`") && e.contains("exact channel"),
        "{e}"
    );
}

/// `prediction` in a scenario file: `auto` when omitted, `dense` and `channel` as given; a
/// bad value, and `channel` with a scheme not on it, are located errors naming the key.
#[test]
fn the_prediction_key_of_a_file_and_its_errors() {
    use colift::scenario::ControllerSpec;
    let runs = "[[runs]]\nlabel = \"a\"\ncontroller = { type = \"dmpc\" }\n\
                [[runs]]\nlabel = \"d\"\ncontroller = { type = \"dmpc\", prediction = \"dense\" }\n\
                [[runs]]\nlabel = \"c\"\ncontroller = { type = \"dmpc\", prediction = \"channel\" }\n\
                [[runs]]\nlabel = \"e\"\ncontroller = { type = \"dmpc\", scheme = \"admm\", prediction = \"channel\" }\n";
    let sc = parse("t.toml", &(team_text(3) + runs)).unwrap();
    let got: Vec<Prediction> = sc
        .runs
        .iter()
        .skip(1)
        .map(|r| match &r.controller {
            ControllerSpec::Dmpc(s) => s.prediction,
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(
        got,
        [
            Prediction::Auto,
            Prediction::Dense,
            Prediction::Channel,
            Prediction::Channel
        ]
    );
    for (line, needles) in [
        (
            "controller = { type = \"dmpc\", prediction = \"sparse\" }",
            ["prediction", "sparse", "channel"],
        ),
        (
            "controller = { type = \"dmpc\", scheme = \"admm\", admm_acceleration = true, prediction = \"channel\" }",
            [
                "runs[1].controller.prediction",
                "admm_acceleration",
                "\"auto\" or \"dense\"",
            ],
        ),
    ] {
        assert_located_error(line, &needles);
    }
}

/// Exploration (printed): the distributed MPC's step alone on the linear team model, for
/// instruction counts per drone per sample (`bash benches/team_callgrind.sh step`, which
/// counts only `Dmpc::step` under callgrind) and the per-drone compute time.
/// `DMPC_STEP_M` drones (8), `DMPC_STEP_ITERS` rounds per sample (3, every sample runs them
/// all: tolerance 1e-300), `DMPC_STEP_PRED` (`dense` or `channel`, default `auto`),
/// `DMPC_STEP_SCHEME` (`jacobi`), `DMPC_STEP_SAMPLES` (5; from a seeded random state, warm
/// started).
#[test]
#[ignore = "exploration: the step's work for callgrind"]
fn probe_step_work() {
    let env = |k: &str, d: &str| std::env::var(k).unwrap_or_else(|_| d.into());
    let m: usize = env("DMPC_STEP_M", "8").parse().unwrap();
    let iters: u32 = env("DMPC_STEP_ITERS", "3").parse().unwrap();
    let samples: usize = env("DMPC_STEP_SAMPLES", "5").parse().unwrap();
    let prediction = match env("DMPC_STEP_PRED", "auto").as_str() {
        "dense" => Prediction::Dense,
        "channel" => Prediction::Channel,
        _ => Prediction::Auto,
    };
    let scheme = match env("DMPC_STEP_SCHEME", "jacobi").as_str() {
        "admm" => Scheme::Admm,
        "noncooperative" => Scheme::NonCooperative,
        _ => Scheme::Jacobi,
    };
    let sys = team_sys(m);
    let s = DmpcSettings {
        iterations: iters,
        tolerance: 1e-300,
        prediction,
        ..DmpcSettings::study(scheme, m)
    };
    let mut d = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s).unwrap();
    let (x0, r) = random_state(m, 5);
    let mut x = nalgebra::DVector::from_column_slice(&x0);
    let mut u = vec![0.0; m];
    let mut ns = vec![];
    for _ in 0..samples {
        d.step(x.as_slice(), &r, &mut u);
        ns.extend_from_slice(d.last_compute_ns());
        x = &sys.a * &x + &sys.b * nalgebra::DVector::from_column_slice(&u);
    }
    ns.sort_unstable();
    println!(
        "M = {m}, {} prediction, {iters} rounds, {samples} samples: per-drone median {:.1} us; {} bytes per sample",
        d.prediction().as_str(),
        ns[ns.len() / 2] as f64 / 1e3,
        d.stats().traffic.bytes / samples as u64
    );
}

/// One seeded lossy run of [`lossy_runs`]: the ball's falls, peak `|x|`, the closed-loop
/// cost, the team's counts, and the diagnosis of [`Diagnosed`].
struct LossyRun {
    falls: usize,
    first_fall: Option<f64>,
    peak: f64,
    cost: f64,
    stats: colift::control::distributed::DmpcStats,
    disagree: u64,
    gap: f64,
}

/// A lossy case: `team-m`, horizon `nh`, `named_settings(name, m, rounds)`, the network's
/// `(drop, latency)`, the drop seeds.
#[derive(Clone, Copy)]
struct LossyCase<'a> {
    m: usize,
    nh: usize,
    name: &'a str,
    rounds: u32,
    network: (f64, usize),
    seeds: &'a [u64],
}

/// The built-in `team-m` (its whole run, the exact plant) under `named_settings(name, m,
/// rounds)` with horizon `nh`, warm start, tolerance 1e-6: without losses, then per seed
/// with `drop` and `latency`.
fn lossy_runs(case: &LossyCase) -> (LossyRun, Vec<LossyRun>) {
    let LossyCase {
        m,
        nh,
        name,
        rounds,
        network,
        seeds,
    } = *case;
    let sc = colift::scenario::builtin(&format!("team-{m}")).unwrap();
    let design = sc.design(sc.ts).unwrap();
    let base = closed_loop_settings(name, m, rounds, nh);
    let run = |s: DmpcSettings| {
        let mut d = scenario_dmpc(&sc, &design.discrete, s);
        let mut samples = vec![];
        let mut w = Diagnosed {
            d: &mut d,
            disagree: 0,
            gap: 0.0,
        };
        let run = sc
            .run_one(&mut w, &mut |s| samples.push(s.to_sample()))
            .unwrap();
        assert!(run.stopped.is_none(), "{:?}", run.stopped);
        let (disagree, gap) = (w.disagree, w.gap);
        LossyRun {
            falls: run.crossings.len(),
            first_fall: run.crossings.first().map(|c| c.t),
            peak: run.peak_ball.value,
            cost: closed_loop_cost(&samples, &base.q, &base.r),
            stats: d.stats().clone(),
            disagree,
            gap,
        }
    };
    let lossless = run(base.clone());
    let lossy = seeds
        .iter()
        .map(|&seed| {
            let mut s = base.clone();
            (s.network.drop, s.network.latency) = network;
            s.network.seed = seed;
            run(s)
        })
        .collect();
    (lossless, lossy)
}

/// Prints [`lossy_runs`] and returns how many seeds kept the ball and the worst cost
/// relative to the run without losses.
fn report_lossy(case: &LossyCase) -> (usize, f64) {
    let (r0, lossy) = lossy_runs(case);
    let (network, seeds) = (case.network, case.seeds);
    let label = format!("team-{} N={} {}", case.m, case.nh, case.name);
    eprintln!(
        "{label} {} rounds lossless: falls {}, peak {:.3}, cost {:.3}",
        case.rounds, r0.falls, r0.peak, r0.cost
    );
    let (mut kept, mut worst) = (0, 0.0f64);
    for (r, seed) in lossy.iter().zip(seeds) {
        kept += (r.falls == 0) as usize;
        worst = worst.max(r.cost / r0.cost);
        eprintln!(
            "  drop {} latency {} seed {seed}: falls {} (first {:?}), peak {:.3}, cost/lossless {:.4}; steps disagree in {} of {} samples, worst copy gap {:.3e}; {:?}",
            network.0,
            network.1,
            r.falls,
            r.first_fall,
            r.peak,
            r.cost / r0.cost,
            r.disagree,
            r.stats.samples,
            r.gap,
            r.stats.outcome()
        );
    }
    eprintln!(
        "{label}: kept {kept} of {}, worst cost/lossless {worst:.3}",
        seeds.len()
    );
    (kept, worst)
}

/// Exploration (printed): [`report_lossy`] for `LOSSY_M` (4), `LOSSY_N` (12),
/// `LOSSY_SCHEMES` (jacobi-line), `LOSSY_ROUNDS` (10), `LOSSY_DROP` (0.2), `LOSSY_LATENCY`
/// (0), `LOSSY_SEEDS` (11,12,13,14,15). Rerun:
/// `cargo test --release --test it distributed::probe_lossy -- --ignored --nocapture`.
#[test]
#[ignore = "exploration: prints lossy closed loops"]
fn probe_lossy() {
    let (env, list) = (probe_env, probe_list);
    let m: usize = env("LOSSY_M", "4").parse().unwrap();
    let nh: usize = env("LOSSY_N", "12").parse().unwrap();
    let rounds: u32 = env("LOSSY_ROUNDS", "10").parse().unwrap();
    let drop: f64 = env("LOSSY_DROP", "0.2").parse().unwrap();
    let latency: usize = env("LOSSY_LATENCY", "0").parse().unwrap();
    let seeds: Vec<u64> = list("LOSSY_SEEDS", "11,12,13,14,15")
        .iter()
        .map(|v| v.parse().unwrap())
        .collect();
    for name in list("LOSSY_SCHEMES", "jacobi-line") {
        report_lossy(&LossyCase {
            m,
            nh,
            name: &name,
            rounds,
            network: (drop, latency),
            seeds: &seeds,
        });
    }
}

/// Issue 14's must-show at the long horizons: the built-in `team-4`, a fifth of the
/// messages lost, drop seeds 11 to 15, 10 rounds per sample. Since session 11 an
/// incomplete exchange makes the whole team take the safe step and resynchronize its copies
/// (`Agent::after_exchange`); before, every run here but one lost the ball (README).
#[test]
fn with_a_fifth_of_the_messages_lost_team_4_keeps_the_ball_at_horizons_25_and_50() {
    let seeds = [11, 12, 13, 14, 15];
    // (horizon, setting, seeds that keep the ball), measured.
    for (nh, name, want) in [
        (25, "jacobi-line", 5),
        (25, "jacobi-conj", 5),
        (50, "jacobi-line", 5),
        (50, "jacobi-conj", 5),
    ] {
        let (kept, _) = report_lossy(&LossyCase {
            m: 4,
            nh,
            name,
            rounds: 10,
            network: (0.2, 0),
            seeds: &seeds,
        });
        assert_eq!(kept, want, "N = {nh} {name}");
    }
}

/// A latency of one sample, nothing lost: `team-4` at N = 12 should keep the ball (the line
/// search's rounds are fixed-step rounds on the sums of the sample before, one step per
/// sample, the right sweep carrying right partial sums so each drone's own contribution is
/// the current one). It does not yet: the ball survives the displacement at 2 s (before
/// session 11 it fell at 2.47 s) but falls at 9.24 s, after drone 1's drop (README).
#[test]
#[ignore = "fails: with a latency of one sample the ball falls at 9.24 s (README, Teams)"]
fn with_a_latency_of_one_sample_team_4_keeps_the_ball() {
    let (kept, _) = report_lossy(&LossyCase {
        m: 4,
        nh: 12,
        name: "jacobi-line",
        rounds: 10,
        network: (0.0, 1),
        seeds: &[0],
    });
    assert_eq!(kept, 1);
}

/// With messages lost the counts say what the team did: incomplete exchanges, safe steps,
/// fixed-step rounds, in the outcome; with none lost, none of them.
#[test]
fn incomplete_rounds_and_safe_steps_are_counted_and_reported() {
    let m = 3;
    let sys = team_sys(m);
    let (x, r) = random_state(m, 5);
    for drop in [0.0, 0.3] {
        let mut s = DmpcSettings::study(Scheme::Jacobi, m);
        s.network.drop = drop;
        s.network.seed = 4;
        let mut d = Dmpc::new("d", &sys, &InputBounds::study(m), 1.0, s).unwrap();
        closed_loop(&sys, &mut d, &x, &r, 10);
        let st = d.stats();
        if drop == 0.0 {
            assert_eq!((st.incomplete, st.safe_steps, st.fixed_rounds), (0, 0, 0));
            assert_eq!(st.outcome(), None);
        } else {
            assert!(st.incomplete > 0 && st.incomplete <= st.samples + st.iterations);
            assert!(st.safe_steps > 0 && st.fixed_rounds > 0, "{st:?}");
            // Every incomplete round of a team in sync is a safe step; a fixed-step round
            // follows an incomplete exchange.
            assert!(st.safe_steps + st.fixed_rounds <= st.iterations);
            let text = st.outcome().unwrap();
            assert!(
                text.contains("exchanges incomplete") && text.contains("safe steps"),
                "{text}"
            );
            for a in d.agents() {
                assert!(a.plan().iter().all(|v| (-35.0..=30.0).contains(v)));
            }
        }
    }
}

/// [`probe_lossy`]'s diagnosis: a `Dmpc` whose every step is followed by a look at the
/// agents (their last steps, their copies of the sums against the sum of their
/// contributions at their plans).
struct Diagnosed<'a> {
    d: &'a mut Dmpc,
    disagree: u64,
    gap: f64,
}

impl Controller for Diagnosed<'_> {
    fn label(&self) -> &str {
        self.d.label()
    }
    fn reset(&mut self) {
        self.d.reset()
    }
    fn step(&mut self, x: &[f64], x_ref: &[f64], u: &mut [f64]) -> colift::control::StepInfo {
        let info = self.d.step(x, x_ref, u);
        let a = self.d.agents();
        let s0 = a[0].last_step();
        self.disagree += a.iter().any(|g| g.last_step() != s0) as u64;
        // The contributions at the plans (the trajectory part; the scalars differ by design).
        let traj = a[0].message_stage() * self.d.settings().horizon;
        for k in 0..traj {
            let sum: f64 = a.iter().map(|g| g.contribution()[k]).sum();
            for g in a {
                let gap = (g.total()[k] - sum).abs() / (1.0 + sum.abs());
                self.gap = self.gap.max(gap);
            }
        }
        info
    }
}
