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

/// A three-drone team on the exact plant for a few seconds (the ball set off centre at
/// 0.4 s), with `runs` as the file's runs.
fn dmpc_file(runs: &str) -> String {
    format!(
        r#"name = "team3-dmpc"
duration = 3.0
plant = "exact"
design = "exact"
seed = 5

[params]
m_ball = 0.1
m_beam = 6.0
half_length = 1.5
m_drones = [10.0, 10.0, 10.0]
cable = 1.0
damping = 0.5
gravity = 9.81

[initial]
z1 = 2.0
z2 = 2.0
z3 = 2.0

[reference]
z1 = 2.0
z2 = 2.0
z3 = 2.0

[[events]]
t = 0.4
set = "x"
value = 0.75

{runs}"#
    )
}

const DMPC_RUNS: &str = r#"[[runs]]
label = "jacobi"
controller = { type = "dmpc", scheme = "jacobi", horizon = 10, q = 1.0, r = 0.005, iterations = 7, tolerance = 1e-7, ball_quadratic = 800.0 }

[[runs]]
label = "admm-lossy"
controller = { type = "dmpc", scheme = "admm", iterations = 5, rho = 2.0, relaxation = 1.5, warm_start = false, mode = "threads", network = { latency = 1, drop = 0.3, seed = 9 } }
"#;

/// `type = "dmpc"` from a file: every key lands in its `DmpcSettings` field (defaults the
/// study's, the network's seed the scenario's unless given), the file round-trips, and the
/// run's controller is the `Dmpc` of those settings: the same inputs, bit for bit, as one
/// built directly; its outcome reports the team's rounds, traffic and losses.
#[test]
fn a_dmpc_from_a_file_is_the_dmpc_of_its_settings() {
    use colift::control::distributed::{Dmpc, DmpcSettings, Mode, Scheme};
    let text = dmpc_file(DMPC_RUNS);
    let sc = parse("team3.toml", &text).unwrap();
    let mut jacobi = DmpcSettings::study(Scheme::Jacobi, 3);
    jacobi.horizon = 10;
    jacobi.r = vec![0.005; 3];
    jacobi.iterations = 7;
    jacobi.tolerance = 1e-7;
    jacobi.ball_quadratic = 800.0;
    jacobi.network.seed = 5;
    let mut admm = DmpcSettings::study(Scheme::Admm, 3);
    admm.iterations = 5;
    admm.rho = 2.0;
    admm.relaxation = 1.5;
    admm.warm_start = false;
    admm.mode = Mode::Threads;
    admm.network.latency = 1;
    admm.network.drop = 0.3;
    admm.network.seed = 9;
    assert_eq!(sc.runs[0].controller, ControllerSpec::Dmpc(jacobi.clone()));
    assert_eq!(sc.runs[1].controller, ControllerSpec::Dmpc(admm.clone()));
    // The file of the scenario reads back as the scenario.
    let back = parse(
        "back.toml",
        &ScenarioFile::from_scenario(&sc).to_toml_for_people(),
    )
    .unwrap();
    assert_eq!(back, sc);

    let design = sc.design(sc.ts).unwrap();
    let mut controllers = sc.controllers().unwrap();
    for (k, settings) in [jacobi, admm].into_iter().enumerate() {
        let mut from_file = vec![];
        let run = sc
            .run_one(controllers[k].as_mut(), &mut |s| {
                from_file.push(s.u.to_vec())
            })
            .unwrap();
        assert!(run.stopped.is_none(), "{:?}", run.stopped);
        let mut direct = Dmpc::new(
            "direct",
            &design.discrete,
            &sc.input_bounds,
            sc.params.half_length,
            settings,
        )
        .unwrap();
        let mut by_hand = vec![];
        sc.run_one(&mut direct, &mut |s| by_hand.push(s.u.to_vec()))
            .unwrap();
        assert_eq!(from_file.len(), 15);
        assert_eq!(
            from_file, by_hand,
            "run {k}: the file's DMPC is not the direct one"
        );
        let outcome = controllers[k]
            .outcome()
            .expect("a DMPC reports its outcome");
        let stats = direct.stats();
        assert!(
            outcome.contains(&format!("{} samples", stats.samples))
                && outcome.contains("rounds per sample")
                && outcome.contains("messages"),
            "{outcome}"
        );
        if k == 1 {
            assert!(stats.traffic.dropped > 0);
            assert!(
                outcome.contains(&format!(
                    "{} of {} messages lost",
                    stats.traffic.dropped, stats.traffic.messages
                )),
                "{outcome}"
            );
        } else {
            assert_eq!(stats.traffic.dropped, 0);
            assert!(outcome.contains("no message lost"), "{outcome}");
        }
    }
}

/// Bad `dmpc` tables are located errors: the file, line and column of the key at fault,
/// the key, the value and what is allowed.
#[test]
fn a_bad_dmpc_key_or_value_is_a_located_error() {
    let cases: [(&str, &str, &[&str]); 7] = [
        (
            "controller = { type = \"dmpc\", rhoo = 1.0 }",
            "rhoo",
            &["unknown field `rhoo`"],
        ),
        (
            "controller = { type = \"dmpc\", scheme = \"gauss\" }",
            "scheme",
            &["gauss", "jacobi", "admm", "noncooperative"],
        ),
        (
            "controller = { type = \"dmpc\", network = { drop = 1.5 } }",
            "drop",
            &["network.drop", "1.5", "a probability from 0 to 1"],
        ),
        (
            "controller = { type = \"dmpc\", iterations = 0 }",
            "iterations",
            &["runs[0].controller.iterations", "1 to 100000"],
        ),
        (
            "controller = { type = \"dmpc\", relaxation = 2.5 }",
            "relaxation",
            &["relaxation", "[1, 2)"],
        ),
        (
            "controller = { type = \"dmpc\", saturate = true }",
            "saturate",
            &["saturate", "dmpc", "scheme, iterations"],
        ),
        (
            "controller = { type = \"mpc\", scheme = \"admm\" }",
            "scheme",
            &["scheme", "a key of `type = \"dmpc\"` only"],
        ),
    ];
    for (line, at, needles) in cases {
        let text = dmpc_file(&format!("[[runs]]\nlabel = \"d\"\n{line}\n"));
        let e = parse("bad.toml", &text).unwrap_err();
        let msg = e.to_string();
        let colift::scenario::LoadError::Invalid {
            line: l, column, ..
        } = e
        else {
            panic!("{line}: not located: {msg}");
        };
        // The line of the controller table, the column of the key (or value) at fault.
        let (want_line, text_line) = text
            .lines()
            .enumerate()
            .find(|(_, t)| t.starts_with("controller"))
            .unwrap();
        assert_eq!(l, want_line + 1, "{line}: {msg}");
        // The key's column, or its value's (`key = value`).
        let key = text_line.find(at).unwrap() + 1;
        assert!(
            column == key || column == key + at.len() + 3,
            "{line}: column {column}, key at {key}: {msg}"
        );
        assert!(
            msg.starts_with(&format!("bad.toml:{l}:{column}: ")),
            "{msg}"
        );
        for n in needles {
            assert!(msg.contains(n), "{line}: missing {n:?} in {msg}");
        }
    }
}

/// `colift simulate` on a `dmpc` file, every message lost: the run completes, each drone
/// applies its local law in every sample, and the table's outcome line and the summary's
/// `controller_outcome` say so; a bad key exits 2 with file:line:column.
#[test]
fn simulate_runs_a_dmpc_file_and_reports_the_team_in_its_outcome() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("team3.toml");
    std::fs::write(
        &path,
        dmpc_file(
            "[[runs]]\nlabel = \"cut-off\"\ncontroller = { type = \"dmpc\", network = { drop = 1.0 } }\n",
        ),
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = crate::cli::colift(&[
        "simulate",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let want = "no message arrived, local law applied: drone 1 in 15, drone 2 in 15, drone 3 in 15 of 15 samples";
    assert!(
        stdout.contains("outcome (cut-off): distributed MPC (jacobi, 3 drones), 15 samples"),
        "{stdout}"
    );
    assert!(stdout.contains(want), "{stdout}");
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("team3-dmpc/summary.json")).unwrap(),
    )
    .unwrap();
    let text = json["runs"][0]["controller_outcome"].as_str().unwrap();
    assert!(text.contains(want), "{text}");

    let bad =
        dmpc_file("[[runs]]\nlabel = \"d\"\ncontroller = { type = \"dmpc\", tolerance = -1.0 }\n");
    let line = bad
        .lines()
        .position(|l| l.starts_with("controller"))
        .unwrap()
        + 1;
    let key = bad
        .lines()
        .nth(line - 1)
        .unwrap()
        .find("tolerance")
        .unwrap()
        + 1;
    std::fs::write(&path, bad).unwrap();
    let o = crate::cli::colift(&["simulate", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        (e.contains(&format!("team3.toml:{line}:{key}: "))
            || e.contains(&format!(
                "team3.toml:{line}:{}: ",
                key + "tolerance".len() + 3
            )))
            && e.contains("runs[0].controller.tolerance")
            && e.contains("finite and > 0"),
        "{e}"
    );
}

/// `colift team-bench` on a small grid: every controller's row, the sparse and the dense
/// centralized MPC on the same problem (the same closed-loop cost to 1e-6), the
/// distributed schemes' traffic (`2 (M - 1)` messages per exchange), the figure in both
/// formats; `--replot` writes the same CSV again from the JSON; a bad `--schemes` is
/// refused.
#[test]
fn team_bench_runs_a_small_grid_and_replots_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tb");
    let o = crate::cli::colift(&[
        "team-bench",
        "--teams",
        "2,3",
        "--horizons",
        "8",
        "--iterations",
        "3",
        "--duration",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("team-bench.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2 * 5, "{csv}");
    for m in ["2", "3"] {
        let of = |c: &str| {
            rows.iter()
                .find(|r| r[col("drones")] == m && r[col("controller")] == c)
                .unwrap_or_else(|| panic!("no {c} row for {m} drones: {csv}"))
        };
        let sparse: f64 = of("central-sparse")[col("cost_vs_central")]
            .parse()
            .unwrap();
        assert!(
            (sparse - 1.0).abs() < 1e-6,
            "{m} drones: sparse / dense {sparse}"
        );
        let jacobi = of("jacobi");
        let msgs: f64 = jacobi[col("messages_per_sample")].parse().unwrap();
        let rounds: f64 = jacobi[col("mean_rounds")].parse().unwrap();
        let m: f64 = m.parse().unwrap();
        // One exchange per round plus the first, 2 (M - 1) messages each.
        assert!(
            (msgs - 2.0 * (m - 1.0) * (rounds + 1.0)).abs() < 1e-9,
            "{msgs} {rounds}"
        );
        assert_eq!(jacobi[col("reference")], "central-dense");
    }
    for f in ["team-bench.svg", "team-bench.png", "team-bench.json"] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 1000, "{f}");
    }
    let png = std::fs::read(out.join("team-bench.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");

    let again = dir.path().join("again");
    let o = crate::cli::colift(&[
        "team-bench",
        "--replot",
        out.to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The same table (numbers to JSON's round trip, 1e-12 relative).
    let csv2 = std::fs::read_to_string(again.join("team-bench.csv")).unwrap();
    assert_eq!(csv2.lines().count(), csv.lines().count());
    for (a, b) in csv.lines().zip(csv2.lines()) {
        for (x, y) in a.split(',').zip(b.split(',')) {
            match (x.parse::<f64>(), y.parse::<f64>()) {
                (Ok(x), Ok(y)) if x.is_finite() => {
                    assert!((x - y).abs() <= 1e-12 * x.abs(), "{a} / {b}")
                }
                _ => assert_eq!(x, y),
            }
        }
    }
    let o = crate::cli::colift(&["team-bench", "--schemes", "gauss"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--schemes \"gauss\""));
}
