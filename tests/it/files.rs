//! Scenario files: round trips, commented examples, one test per class of bad input (the
//! message names the key and the value), a fuzz test of the loader, and robust runs.

use super::alloc::peak_bytes;
use super::cli::colift;
use colift::scenario::{builtin, parse, LoadError, ScenarioFile, BUILTINS};
use proptest::prelude::*;

fn fig5_text() -> String {
    ScenarioFile::from_scenario(&builtin("fig5").unwrap()).to_toml()
}

#[test]
fn every_builtin_round_trips_through_a_file() {
    for name in BUILTINS {
        let sc = builtin(name).unwrap();
        let text = ScenarioFile::from_scenario(&sc).to_toml();
        let back = parse("shown.toml", &text).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(back, sc, "{name}");
    }
    // And as a user runs it: the shown file simulates to the same trajectories.
    let dir = tempfile::tempdir().unwrap();
    let shown = colift(&["scenario", "show", "fig3"]);
    assert!(shown.status.success());
    let file = dir.path().join("fig3.toml");
    std::fs::write(&file, &shown.stdout).unwrap();
    for (arg, sub) in [(file.to_str().unwrap(), "a"), ("fig3", "b")] {
        let o = colift(&[
            "simulate",
            arg,
            "--out",
            dir.path().join(sub).to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    for run in ["lqr", "mpc"] {
        let a = std::fs::read(dir.path().join(format!("a/fig3/{run}.csv"))).unwrap();
        let b = std::fs::read(dir.path().join(format!("b/fig3/{run}.csv"))).unwrap();
        assert!(a == b, "{run} differs");
    }
}

#[test]
fn the_examples_load() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let path = e.unwrap().path();
        if path.extension().is_some_and(|x| x == "toml") {
            let o = colift(&["scenario", "check", path.to_str().unwrap()]);
            assert!(
                o.status.success(),
                "{}: {}",
                path.display(),
                String::from_utf8_lossy(&o.stderr)
            );
            n += 1;
        }
    }
    assert!(n >= 3);
}

/// Loads `text` with `from` replaced by `to` (which must occur), expecting an error that
/// names the file position, `key` and every `needle`.
fn rejects(from: &str, to: &str, key: &str, needles: &[&str]) {
    let text = fig5_text();
    assert!(text.contains(from), "the fixture has no {from:?}");
    let bad = text.replacen(from, to, 1);
    let err = parse("bad.toml", &bad).expect_err("must be rejected");
    let msg = err.to_string();
    let LoadError::Invalid { line, column, .. } = &err else {
        panic!("not a located error: {msg}");
    };
    assert!(*line > 1 && *column >= 1, "{msg}");
    assert!(
        msg.starts_with(&format!("bad.toml:{line}:{column}: ")),
        "{msg}"
    );
    assert!(msg.contains(key), "{msg} does not name {key}");
    for n in needles {
        assert!(msg.contains(n), "{msg} does not say {n}");
    }
    // The position is the key's own line.
    let at = bad.lines().nth(line - 1).unwrap();
    let last = key.rsplit('.').next().unwrap();
    let last = last.split('[').next().unwrap();
    assert!(
        at.contains(last) || at.starts_with('['),
        "line {line} is {at:?}, not {key}"
    );
}

#[test]
fn unknown_keys_are_named() {
    rejects(
        "horizon = 12",
        "horizn = 12",
        "horizn",
        &["unknown field", "horizon"],
    );
    rejects(
        "m_ball = 0.1",
        "m_bal = 0.1",
        "m_bal",
        &["unknown field", "m_ball"],
    );
}

#[test]
fn wrong_types_are_named() {
    rejects(
        "duration = 50.0",
        "duration = \"long\"",
        "duration",
        &["\"long\"", "f64"],
    );
    rejects(
        "r = 0.004\nterminal",
        "r = \"small\"\nterminal",
        "runs[0].controller",
        &["\"small\"", "a number"],
    );
}

#[test]
fn non_finite_and_out_of_range_numbers_are_named() {
    rejects(
        "m_ball = 0.1",
        "m_ball = nan",
        "params.m_ball",
        &["NaN", "finite and > 0"],
    );
    rejects(
        "m_ball = 0.1",
        "m_ball = -0.1",
        "params.m_ball",
        &["-0.1", "finite and > 0"],
    );
    rejects("ts = 0.2", "ts = inf", "ts", &["inf", "> 0"]);
    rejects("z1 = 4.5", "z1 = -inf", "initial.z1", &["-inf", "finite"]);
    rejects(
        "damping = 0.5",
        "damping = -1.0",
        "params.damping",
        &["-1", ">= 0"],
    );
    rejects(
        "l1 = 100.0",
        "l1 = -5.0",
        "state_bounds[0].l1",
        &["-5", "> 0"],
    );
}

#[test]
fn empty_bound_intervals_are_named() {
    rejects(
        "lower = -35.0",
        "lower = 40.0",
        "input_bounds.lower[0]",
        &["40", "below the upper"],
    );
    rejects(
        "upper = 1.0",
        "upper = -2.0",
        "state_bounds[0]",
        &["-1", "-2", "below upper"],
    );
}

#[test]
fn events_outside_the_run_or_out_of_order_are_named() {
    rejects(
        "t = 15.0",
        "t = 60.0",
        "events[0].t",
        &["60", "inside the run"],
    );
    rejects(
        "t = 20.0",
        "t = 10.0",
        "events[1].t",
        &["10", "previous event"],
    );
    rejects(
        "set = \"z1\"",
        "set = \"z7\"",
        "events[1].set",
        &["z7", "a state name"],
    );
}

#[test]
fn bad_horizons_and_weights_are_named() {
    rejects(
        "horizon = 12",
        "horizon = 0",
        "runs[0].controller.horizon",
        &["N = 0", "1 to 500"],
    );
    rejects(
        "q = 1.0\nr = 0.004\nterminal",
        "q = -1.0\nr = 0.004\nterminal",
        "runs[0].controller.q",
        &["-1", ">= 0"],
    );
    rejects(
        "r = 0.004\nsaturate",
        "r = 0.0\nsaturate",
        "runs[1].controller.r",
        &["not symmetric positive definite"],
    );
}

#[test]
fn a_design_model_that_cannot_be_stabilized_is_named() {
    // Without cable damping the two uncontrollable cable modes sit on the unit circle.
    rejects(
        "damping = 0.5",
        "damping = 0.0",
        "design",
        &["not stabilizable"],
    );
}

#[test]
fn exit_codes_separate_bad_input_from_success() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("bad.toml");
    std::fs::write(
        &file,
        fig5_text().replacen("horizon = 12", "horizon = 0", 1),
    )
    .unwrap();
    let o = colift(&[
        "simulate",
        file.to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.toml:") && err.contains("horizon"),
        "{err}"
    );
    // A bad run found before anything ran: no output at all.
    assert!(!dir.path().join("fig5").exists(), "partial output left");
    let o = colift(&["simulate", "/no/such/file.toml"]);
    assert_eq!(o.status.code(), Some(2));
}

/// Small edits of a valid file: delete, insert or replace a character, drop a line.
fn mutate(text: &str, ops: &[(u8, usize, char)]) -> String {
    let mut s: Vec<char> = text.chars().collect();
    for &(op, at, c) in ops {
        if s.is_empty() {
            break;
        }
        let i = at % s.len();
        match op % 4 {
            0 => {
                s.remove(i);
            }
            1 => s.insert(i, c),
            2 => s[i] = c,
            _ => {
                let start = s[..i].iter().rposition(|&c| c == '\n').map_or(0, |p| p + 1);
                let end = s[i..]
                    .iter()
                    .position(|&c| c == '\n')
                    .map_or(s.len(), |p| i + p);
                s.drain(start..end);
            }
        }
    }
    s.into_iter().collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]
    /// Mutated files: a typed error or a valid scenario, never a panic.
    #[test]
    fn mutated_files_never_panic(ops in prop::collection::vec((any::<u8>(), any::<usize>(), prop::char::range(' ', '~')), 1..6)) {
        let text = mutate(&fig5_text(), &ops);
        match parse("fuzz.toml", &text) {
            Ok(sc) => prop_assert!(sc.validate().is_ok()),
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    /// Arbitrary text.
    #[test]
    fn random_text_never_panics(text in "[ -~\n]{0,200}") {
        let _ = parse("fuzz.toml", &text);
    }
}

#[test]
fn a_diverging_run_stops_and_keeps_what_it_recorded() {
    // The hard bound at 1.2 m drives fig5's MPC into a diverging bang-bang cycle.
    let dir = tempfile::tempdir().unwrap();
    let o = colift(&[
        "simulate",
        "fig5",
        "--plant",
        "discrete",
        "--hard-bound",
        "1.2",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("stopped (mpc)") && out.contains("diverged"),
        "{out}"
    );
    let csv = std::fs::read_to_string(dir.path().join("fig5/mpc.csv")).unwrap();
    let rows = csv.lines().count() - 1;
    assert!(rows > 10 && rows < 251, "{rows} rows");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("fig5/summary.json")).unwrap())
            .unwrap();
    assert!(summary["runs"][0]["stopped"]
        .as_str()
        .unwrap()
        .contains("diverged"));
}

#[test]
fn an_hour_of_simulated_time_runs_in_bounded_memory() {
    // 18,000 MPC steps streamed: the simulator keeps no samples (a record would be ~10 MB).
    let mut sc = builtin("fig5").unwrap();
    sc.plant = colift::scenario::PlantKind::Discrete;
    sc.duration = 3600.0;
    sc.runs.truncate(1);
    let mut controllers = sc.controllers().unwrap();
    let mut steps = 0usize;
    let peak = peak_bytes(|| {
        let run = sc
            .run_one(controllers[0].as_mut(), &mut |_| steps += 1)
            .unwrap();
        assert!(run.samples.is_empty() && run.stopped.is_none());
    });
    assert_eq!(steps, 18_000);
    assert!(peak < 2_000_000, "peak {peak} bytes");
}

#[test]
fn an_abandoned_output_file_leaves_nothing_behind() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.csv");
    {
        let mut f = colift::report::AtomicFile::create(&path).unwrap();
        f.write_all(b"t,x\n0,0\n").unwrap();
        // Dropped without a commit: the run failed or was interrupted.
    }
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "something was left"
    );
    let mut f = colift::report::AtomicFile::create(&path).unwrap();
    f.write_all(b"t,x\n").unwrap();
    assert!(!path.exists(), "visible before the commit");
    f.commit().unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "t,x\n");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}
