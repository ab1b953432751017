//! Scenario files: round trips, commented examples, one test per class of bad input (the
//! message names the key and the value), a fuzz test of the loader, and robust runs.

use super::alloc::peak_bytes;
use super::cli::colift;
use super::support::Rng;
use colift::scenario::{
    builtin, parse, parse_with, LoadError, PlantKind, ScenarioFile, WorkLimits, BUILTINS,
    MAX_RECORDED_STEPS, PATH_NAME_MAX,
};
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

fn example(name: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples")
        .join(name);
    std::fs::read_to_string(path).unwrap()
}

/// Loads `text` with `from` replaced by `to` (which must occur), expecting an error that
/// names the file position, `key` and every `needle`; returns the error's line, its column
/// and the mutated text.
fn rejects_in(
    text: &str,
    from: &str,
    to: &str,
    key: &str,
    needles: &[&str],
) -> (String, usize, String) {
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
    (at.to_string(), *column, bad)
}

/// [`rejects_in`] on the shown fig5 file.
fn rejects(from: &str, to: &str, key: &str, needles: &[&str]) -> (String, usize, String) {
    rejects_in(&fig5_text(), from, to, key, needles)
}

#[test]
fn unknown_keys_are_named() {
    let (line, ..) = rejects(
        "horizon = 12",
        "horizn = 12",
        "horizn",
        &["unknown field", "horizon"],
    );
    assert_eq!(line, "horizn = 12", "the key's own line, not its table's");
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
    let (line, ..) = rejects(
        "r = 0.004\nterminal",
        "r = \"small\"\nterminal",
        "runs[0].controller.r",
        &["\"small\"", "a number"],
    );
    assert_eq!(line, "r = \"small\"");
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
        &["60", "inside the run", "49.8 s"],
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

/// Names that would leave the output folder, land in its parent or in `--out` itself, nest
/// folders, or make odd file names (issue 11, item 3), as TOML string contents.
fn bad_path_names() -> Vec<String> {
    [
        "../../x",
        "/tmp/colift-absolute",
        "..",
        ".",
        "",
        "x y/z",
        "a\\u0000b",
        "a\\nb",
        "-rf",
        ".hidden",
    ]
    .into_iter()
    .map(String::from)
    .chain(["l".repeat(300), "a".repeat(PATH_NAME_MAX + 1)])
    .collect()
}

#[test]
fn every_name_that_becomes_a_path_obeys_one_rule() {
    let rule = format!("1 to {PATH_NAME_MAX} characters from A-Z a-z 0-9 . _ -");
    for b in bad_path_names() {
        rejects(
            "name = \"fig5\"",
            &format!("name = \"{b}\""),
            "name",
            &[&rule],
        );
        rejects(
            "label = \"mpc\"",
            &format!("label = \"{b}\""),
            "runs[0].label",
            &[&rule],
        );
        rejects(
            "ball = \"sliding\"",
            &format!("ball = \"sliding\"\noutput = \"{b}\""),
            "output",
            &["relative folder", &rule],
        );
    }
    // The longest name passes; labels differing only in case would share a file on some
    // file systems.
    let long = "n".repeat(PATH_NAME_MAX);
    parse(
        "ok.toml",
        &fig5_text().replacen("name = \"fig5\"", &format!("name = \"{long}\""), 1),
    )
    .unwrap();
    rejects(
        "label = \"lqr-sat\"",
        "label = \"MPC\"",
        "runs[1].label",
        &["unique among the runs, ignoring case"],
    );
}

#[test]
fn a_bad_name_writes_nothing_anywhere() {
    let dir = tempfile::tempdir().unwrap();
    let deep = dir.path().join("a/b/c");
    std::fs::create_dir_all(&deep).unwrap();
    let abs = dir.path().join("absolute");
    for name in ["../../x", abs.to_str().unwrap(), "..", "x y/z"] {
        let file = deep.join("bad.toml");
        std::fs::write(
            &file,
            fig5_text().replacen("name = \"fig5\"", &format!("name = {name:?}"), 1),
        )
        .unwrap();
        let out = deep.join("out");
        let o = colift(&[
            "simulate",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{name}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("bad.toml:") && err.contains("`name`"), "{err}");
        assert!(
            !out.exists() && !abs.exists(),
            "{name}: something was written"
        );
        assert!(!dir.path().join("a/x").exists() && !dir.path().join("x").exists());
    }
}

#[test]
fn check_rejects_what_simulate_rejects() {
    // Three drones on the study's closed-form plants: `check` used to pass, `simulate` then
    // failed without a location.
    let three = example("three-drones.toml");
    for plant in ["paper-linear", "discrete"] {
        rejects_in(
            &three,
            "plant = \"exact\"",
            &format!("plant = \"{plant}\""),
            "plant",
            &[plant, "3 masses", "exactly 2 drones"],
        );
    }
    // The default plant is paper-linear: the error points at the drones instead.
    let bad = three.replacen("plant = \"exact\"\n", "", 1);
    let err = parse("three.toml", &bad).unwrap_err();
    let LoadError::Invalid { line, .. } = &err else {
        panic!("{err}")
    };
    assert!(
        bad.lines().nth(line - 1).unwrap().starts_with("m_drones"),
        "{err}"
    );
    // And the binary: `scenario check` and `simulate` both say so, with the location.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("three.toml");
    std::fs::write(
        &file,
        three.replacen("plant = \"exact\"", "plant = \"discrete\"", 1),
    )
    .unwrap();
    let out = dir.path().join("out");
    for args in [
        vec!["scenario", "check", file.to_str().unwrap()],
        vec![
            "simulate",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    ] {
        let o = colift(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("three.toml:") && err.contains("`plant`"),
            "{err}"
        );
    }
    assert!(!out.exists(), "an empty folder was left");
    // A rolling ball on a linear plant would do nothing.
    rejects(
        "ball = \"sliding\"",
        "ball = \"rolling\"",
        "ball",
        &["nonlinear plants only"],
    );
}

#[test]
fn events_apply_at_samples_that_the_run_reaches_or_are_rejected() {
    // At the end of the run (50 s) nothing is applied: the last sample is 49.8 s.
    rejects(
        "t = 15.0",
        "t = 50.0",
        "events[0].t",
        &["50", "inside the run", "0 to 49.8 s"],
    );
    // Between samples: rejected with the nearest sample times.
    rejects(
        "t = 15.0",
        "t = 15.1",
        "events[0].t",
        &["15.1", "a sample time k Ts", "15 s and 15.2 s"],
    );
    // The last sample is accepted and applied: the reference steps at 49.8 s.
    let text = fig5_text().replace("t = 40.0", "t = 49.8");
    let mut sc = parse("late.toml", &text).unwrap();
    sc.plant = PlantKind::Discrete;
    sc.runs.truncate(1);
    let (_, run) = sc.execute().unwrap().remove(0);
    let last = run.samples.last().unwrap();
    assert!((last.t - 49.8).abs() < 1e-9, "{}", last.t);
    let z1 = sc.layout().position(colift::model::Quantity::Altitude(0));
    assert_eq!(last.x_ref[z1], 2.0);
    assert_eq!(run.samples[run.samples.len() - 2].x_ref[z1], 3.5);
}

/// 1-based line of the first line of `text` that is `line`.
fn line_of(text: &str, line: &str) -> usize {
    text.lines().position(|l| l == line).unwrap() + 1
}

#[test]
fn duplicate_keys_name_the_key_and_its_first_definition() {
    let text = fig5_text();
    let first = line_of(&text, "horizon = 12");
    rejects(
        "horizon = 12",
        "horizon = 12\nhorizon = 13",
        "horizon",
        &[
            "duplicate key `horizon`",
            &format!("first defined at bad.toml:{first}:1"),
        ],
    );
    let first = line_of(&text, "[params]");
    rejects(
        "[input_bounds]",
        "[params]\n[input_bounds]",
        "params",
        &[
            "duplicate key `params`",
            &format!("first defined at bad.toml:{first}:1"),
        ],
    );
    // Inside an inline table.
    let three = example("three-drones.toml");
    let first = line_of(
        &three,
        "controller = { type = \"lqr\", q = 1.0, r = 0.004, saturate = true }",
    );
    let column = "controller = { type = \"lqr\", ".len() + 1;
    rejects_in(
        &three,
        "saturate = true }",
        "saturate = true, q = 2.0 }",
        "q",
        &[
            "duplicate key `q`",
            &format!("first defined at bad.toml:{first}:{column}"),
        ],
    );
}

#[test]
fn errors_inside_controller_tables_point_at_the_key() {
    let three = example("three-drones.toml");
    let inline = "controller = { type = \"lqr\", q = 1.0, r = 0.004, saturate = true }";
    // A wrong type and a key of the other controller type, in an inline table: the column
    // is the key's value, not the table's start.
    for (from, to, key, needle) in [
        (
            "r = 0.004, saturate",
            "r = \"x\", saturate",
            "runs[1].controller.r",
            "\"x\"",
        ),
        (
            "saturate = true }",
            "saturate = true, horizon = 5 }",
            "runs[1].controller.horizon",
            "`type = \"mpc\"` only",
        ),
    ] {
        let (line, column, _) = rejects_in(&three, from, to, key, &[needle]);
        assert!(line.starts_with("controller = {"), "{line}");
        let at = line.find(to.split(' ').next().unwrap()).unwrap();
        assert!(column > at, "column {column} is before {to:?} in {line:?}");
    }
    assert!(three.contains(inline));
    // In a standard table: the key's line.
    let (line, ..) = rejects(
        "check_hard_feasibility = false",
        "check_hard_feasibility = false\nsaturate = true",
        "runs[0].controller.saturate",
        &["`type = \"lqr\"` only"],
    );
    assert_eq!(line, "saturate = true");
    let (line, ..) = rejects(
        "horizon = 12",
        "horizon = -3",
        "runs[0].controller.horizon",
        &["-3"],
    );
    assert_eq!(line, "horizon = -3");
}

#[test]
fn runs_too_large_are_refused_with_the_estimate_and_the_option() {
    let (line, ..) = rejects(
        "duration = 50.0",
        "duration = 1e9",
        "duration",
        &[
            "recorded steps",
            "--allow-large",
            "above the limit of 10,000,000 recorded steps",
        ],
    );
    assert_eq!(line, "duration = 1e9");
    assert_eq!(MAX_RECORDED_STEPS, 10_000_000, "update the needle above");
    rejects(
        "ts = 0.2",
        "ts = 1e-6",
        "duration",
        &["ts` = 0.000001", "--allow-large"],
    );
    // Allowed, it passes the check (nothing runs here).
    let big = fig5_text().replacen("duration = 50.0", "duration = 1e9", 1);
    let sc = parse_with("big.toml", &big, &WorkLimits::unlimited()).unwrap();
    assert_eq!(sc.work_estimate().samples_per_run, 5_000_000_000);
    // Beyond exact sample times no option allows it.
    let tiny = fig5_text().replacen("ts = 0.2", "ts = 5e-324", 1);
    let err = parse_with("tiny.toml", &tiny, &WorkLimits::unlimited()).unwrap_err();
    assert!(err.to_string().contains("no option allows it"), "{err}");
}

#[test]
fn simulate_refuses_a_huge_run_before_writing_anything() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = colift(&[
        "simulate",
        "fig5",
        "--ts",
        "1e-6",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("recorded steps") && err.contains("--allow-large"),
        "{err}"
    );
    assert!(!out.exists(), "something was written");
}

#[test]
fn the_work_estimate_matches_what_simulate_writes() {
    let dir = tempfile::tempdir().unwrap();
    let o = colift(&["simulate", "fig5", "--out", dir.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let e = builtin("fig5").unwrap().work_estimate();
    let mut rows = 0;
    let mut bytes = 0;
    for run in ["mpc", "lqr-sat"] {
        let csv = std::fs::read_to_string(dir.path().join(format!("fig5/{run}.csv"))).unwrap();
        let mut lines = csv.lines();
        let header = lines.next().unwrap();
        assert_eq!(header.split(',').count() as u64, e.csv_fields, "{header}");
        rows += lines.count() as u64;
        bytes += csv.len() as u64;
    }
    assert_eq!(rows, e.recorded_steps);
    assert_eq!(
        e.integration_steps,
        2 * 250 * colift::scenario::CONTINUOUS_SUBSTEPS as u64
    );
    // An estimate, a little above the truth (fields average 15 bytes here).
    assert!(
        bytes <= e.csv_bytes && e.csv_bytes <= 2 * bytes,
        "{bytes} vs {}",
        e.csv_bytes
    );
}

/// Extreme numbers for the fuzz: tiny, huge, subnormal, negative zero, huge counts.
const EXTREMES: [&str; 12] = [
    "1e-300",
    "1e300",
    "5e-324",
    "2.2e-308",
    "-0.0",
    "0",
    "-1",
    "1e9",
    "1000000000",
    "1e19",
    "-1e300",
    "0.30000000000000004",
];

/// Byte ranges of the numbers in `text` (values of `key = number` lines and list items),
/// with whether they lie in the `[params]` table.
fn number_spans(text: &str) -> Vec<(std::ops::Range<usize>, bool)> {
    let mut out = vec![];
    let (mut at, mut params) = (0, false);
    for line in text.split_inclusive('\n') {
        let body = line.trim_end();
        if body.starts_with('[') {
            params = body == "[params]";
        }
        let value_start = body.find(" = ").map_or(0, |p| p + 3);
        let value = body[value_start..].trim_start().trim_end_matches(',');
        if !value.is_empty() && value.parse::<f64>().is_ok() {
            let start = at + value_start + body[value_start..].len()
                - body[value_start..].trim_start().len();
            out.push((start..start + value.len(), params));
        }
        at += line.len();
    }
    out
}

/// The fuzz's mutants of the shown fig5 file: every number outside `[params]` (inside it
/// when `params`) set to every extreme, pairs of them, every bad path name as `name`,
/// label and `output`, and huge counts.
fn mutants(params: bool) -> Vec<(String, String)> {
    let text = fig5_text();
    let spans: Vec<_> = number_spans(&text)
        .into_iter()
        .filter(|(_, p)| *p == params)
        .map(|(s, _)| s)
        .collect();
    assert!(spans.len() >= 8, "{} numbers", spans.len());
    let put = |t: &str, s: &std::ops::Range<usize>, v: &str| {
        format!("{}{v}{}", &t[..s.start], &t[s.end..])
    };
    let mut out = vec![];
    for s in &spans {
        for v in EXTREMES {
            out.push((format!("{} -> {v}", &text[s.clone()]), put(&text, s, v)));
        }
    }
    // A fixed seed: the fuzz is reproducible without proptest's.
    let mut rng = Rng(20261212);
    for _ in 0..100 {
        // Two numbers at once (the later span first, so offsets stay valid).
        let (a, b) = (rng.below(spans.len()), rng.below(spans.len()));
        let (lo, hi) = (a.min(b), a.max(b));
        if lo == hi {
            continue;
        }
        let (va, vb) = (
            EXTREMES[rng.below(EXTREMES.len())],
            EXTREMES[rng.below(EXTREMES.len())],
        );
        let t = put(&put(&text, &spans[hi], vb), &spans[lo], va);
        out.push((format!("#{lo} -> {va}, #{hi} -> {vb}"), t));
    }
    if params {
        return out;
    }
    for b in bad_path_names() {
        for (from, to) in [
            ("name = \"fig5\"", format!("name = \"{b}\"")),
            ("label = \"mpc\"", format!("label = \"{b}\"")),
            (
                "ball = \"sliding\"",
                format!("ball = \"sliding\"\noutput = \"{b}\""),
            ),
        ] {
            out.push((to.clone(), text.replacen(from, &to, 1)));
        }
    }
    out.push(("100,000 drones".into(), {
        let masses = vec!["10.0"; 100_000].join(", ");
        text.replacen("m_drones = [", &format!("m_drones = [{masses}, "), 1)
    }));
    out.push((
        "horizon 1e9".into(),
        text.replacen("horizon = 12", "horizon = 1000000000", 1),
    ));
    out.push(("10,000 events".into(), {
        let event = "[[events]]\nt = 0.0\nset = \"x\"\nvalue = 0.1\n\n";
        text.replacen(
            "[[events]]",
            &format!("{}[[events]]", event.repeat(10_000)),
            1,
        )
    }));
    out
}

/// Runs the binary on `text` in a fresh folder with a deadline; returns its exit code and
/// asserts that it wrote nothing but its output folder (`output`, or `out`).
fn simulate_confined(text: &str, what: &str) -> Option<i32> {
    let root = tempfile::tempdir().unwrap();
    let work = root.path().join("work");
    std::fs::create_dir(&work).unwrap();
    std::fs::write(work.join("m.toml"), text).unwrap();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_colift"))
        .args(["simulate", "m.toml"])
        .current_dir(&work)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            panic!("{what}: still running after 60 s");
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    };
    let entries = |p: &std::path::Path| -> Vec<String> {
        std::fs::read_dir(p)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect()
    };
    assert_eq!(
        entries(root.path()),
        ["work"],
        "{what}: wrote beside its folder"
    );
    let mut inside = entries(&work);
    inside.sort();
    assert!(
        inside == ["m.toml"] || inside == ["m.toml", "out"],
        "{what}: wrote {inside:?}"
    );
    status.code()
}

/// Every mutant: `check` gives a scenario or a located error, fast; those that pass run
/// in the binary, which exits 0 or 2 within its deadline and writes only its folder.
fn fuzz(params: bool) {
    let start = std::time::Instant::now();
    let (mut passed, mut ran) = (0, 0);
    for (what, text) in mutants(params) {
        let t = std::time::Instant::now();
        match parse("fuzz.toml", &text) {
            Ok(sc) => {
                passed += 1;
                let work = sc.work_estimate();
                assert!(work.recorded_steps <= MAX_RECORDED_STEPS, "{what}");
                // A sample of the mutants that pass, spread over them (each run ~0.1 s);
                // parameter mutants mostly fail their ranges, so more of the few left run.
                let every = if params { 2 } else { 16 };
                if work.recorded_steps <= 1_000 && passed % every == 1 {
                    ran += 1;
                    let code = simulate_confined(&text, &what);
                    assert!(matches!(code, Some(0 | 2)), "{what}: exit {code:?}");
                }
            }
            Err(e) => {
                let LoadError::Invalid { line, column, .. } = &e else {
                    panic!("{what}: not located: {e}")
                };
                assert!(*line >= 1 && *column >= 1, "{what}: {e}");
                assert!(*line <= text.lines().count() + 1, "{what}: {e}");
            }
        }
        assert!(
            t.elapsed().as_secs() < 10,
            "{what}: check took {:?}",
            t.elapsed()
        );
    }
    assert!(passed > 10 && ran > 3, "{passed} passed, {ran} ran");
    eprintln!(
        "fuzz: {passed} mutants passed, {ran} simulated, {:?}",
        start.elapsed()
    );
}

#[test]
fn extreme_numbers_names_and_counts_are_caught_or_run_confined() {
    fuzz(false);
}

/// The same over `[params]` (before the parameter ranges and the bounded eigenvalue
/// routines, `m_ball = 1e300` panicked in the study's model and `gravity = 1e-300` hung in
/// the stabilizability check).
#[test]
fn extreme_parameters_are_caught_or_run_confined() {
    fuzz(true);
}

#[test]
fn a_model_that_overflows_is_not_blamed_on_a_default_ts_at_1_1() {
    // `exp(A Ts)` overflows with gravity 1e300 at the default Ts: the error points into
    // [params] (after the parameter ranges land, at `gravity` itself), not at 1:1.
    let text =
        fig5_text()
            .replacen("ts = 0.2\n", "", 1)
            .replacen("gravity = 9.81", "gravity = 1e300", 1);
    let err = parse("g.toml", &text).unwrap_err();
    let LoadError::Invalid { line, .. } = &err else {
        panic!("{err}")
    };
    let at = text.lines().nth(line - 1).unwrap();
    assert!(
        at == "[params]" || at.starts_with("gravity"),
        "{at:?}: {err}"
    );
}

#[test]
fn every_duplicated_line_is_named_with_its_first_definition() {
    // Each line of the shown file and of the examples, given twice in a row.
    let mut texts = vec![fig5_text()];
    texts.extend(["three-drones.toml", "hard-bound.toml", "fig5-exact.toml"].map(example));
    let mut named = 0;
    for text in texts {
        let lines: Vec<&str> = text.lines().collect();
        for (i, l) in lines.iter().enumerate() {
            let t = l.trim_start();
            if t.is_empty() || t.starts_with('#') || t.starts_with("[[") {
                continue;
            }
            let mut copy = lines.clone();
            copy.insert(i + 1, l);
            let bad = copy.join("\n");
            let Err(e) = parse("dup.toml", &bad) else {
                continue; // a list item twice is a longer list
            };
            let msg = e.to_string();
            if msg.contains("duplicate key") {
                let key = msg.split('`').nth(1).unwrap_or_default();
                assert!(
                    !key.is_empty() && t.contains(key.trim_matches('"')),
                    "{l:?}: {msg}"
                );
                assert!(
                    msg.contains(&format!("first defined at dup.toml:{}:", i + 1)),
                    "{l:?}: {msg}"
                );
                named += 1;
            }
        }
    }
    assert!(named > 50, "{named}");
}

/// The QP solver's cold start from a scenario file (`qp.cold_start`, `empty` or `bulk`): the
/// written fig5 file carries the default, `empty` loads, a bad value is a located error naming
/// the key, the value and the choices.
#[test]
fn the_qp_cold_start_is_read_from_files_and_a_bad_value_is_located() {
    let text = fig5_text();
    assert!(text.contains("cold_start = \"bulk\""), "{text}");
    let sc = parse(
        "good.toml",
        &text.replacen("cold_start = \"bulk\"", "cold_start = \"empty\"", 1),
    )
    .unwrap();
    let colift::scenario::ControllerSpec::Mpc(m) = &sc.runs[0].controller else {
        panic!("fig5's first run is the MPC");
    };
    assert_eq!(m.qp.cold_start, colift::qp::ColdStart::Empty);
    let (line, ..) = rejects(
        "cold_start = \"bulk\"",
        "cold_start = \"warm\"",
        "cold_start",
        &["warm", "empty", "bulk"],
    );
    assert_eq!(line, "cold_start = \"warm\"");
}
