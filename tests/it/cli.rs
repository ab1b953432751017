//! The command line as a user runs it.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub fn colift(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_colift"))
        .args(args)
        .output()
        .expect("run colift")
}

#[test]
fn model_prints_matrices_and_eigenvalues() {
    let o = colift(&["model"]);
    assert!(o.status.success());
    let s = String::from_utf8_lossy(&o.stdout);
    for needle in [
        "A_sys (10x10)",
        "B_sys (10x2)",
        "A_d (10x10)",
        "B_d (10x2)",
        "Eigenvalues of A_sys",
        "Controllability rank: 8 of 10",
    ] {
        assert!(s.contains(needle), "missing {needle}:\n{s}");
    }
}

/// The matrix under `"key"` of a JSON text, its numbers read by `str::parse::<f64>` (correctly
/// rounded, unlike a best-effort JSON float parser), as rows.
fn json_matrix(text: &str, key: &str) -> Vec<Vec<f64>> {
    let start = text.find(&format!("\"{key}\":")).expect("key") + key.len() + 3;
    let rest = &text[start..];
    let (mut depth, mut end) = (0, 0);
    for (i, c) in rest.char_indices() {
        match c {
            '[' => depth += 1,
            ']' => {
                depth -= 1;
                if depth == 0 {
                    end = i;
                    break;
                }
            }
            _ => {}
        }
    }
    rest[..end]
        .split(']')
        .map(|row| {
            row.split(|c: char| c == ',' || c == '[' || c.is_whitespace())
                .filter(|t| !t.is_empty())
                .map(|t| t.parse::<f64>().expect("a number"))
                .collect::<Vec<_>>()
        })
        .filter(|r| !r.is_empty())
        .collect()
}

fn assert_bits(name: &str, got: &[Vec<f64>], want: &nalgebra::DMatrix<f64>) {
    assert_eq!(
        (got.len(), got[0].len()),
        (want.nrows(), want.ncols()),
        "{name}"
    );
    for (i, row) in got.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            assert_eq!(
                v.to_bits(),
                want[(i, j)].to_bits(),
                "{name}[{i}][{j}]: {v} vs {}",
                want[(i, j)]
            );
        }
    }
}

#[test]
fn model_json_has_the_librarys_matrices_to_the_bit() {
    use colift::model::{paper_linear, Params};
    let o = colift(&["model", "--json", "--ts", "0.1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).expect("model --json parses");
    let sys = paper_linear(&Params::study()).unwrap();
    let d = colift::lti::c2d(&sys, 0.1).unwrap();
    assert_bits("a_sys", &json_matrix(&text, "a_sys"), &sys.a);
    assert_bits("b_sys", &json_matrix(&text, "b_sys"), &sys.b);
    assert_bits("a_d", &json_matrix(&text, "a_d"), &d.a);
    assert_bits("b_d", &json_matrix(&text, "b_d"), &d.b);
    assert_eq!(v["ts"], 0.1);
    assert_eq!(v["states"].as_array().unwrap().len(), 10);
    assert_eq!(v["controllability_rank"], 8);
    // The two uncontrollable modes: a stable complex pair, the cables' common swing.
    let modes = v["uncontrollable_modes_sys"].as_array().unwrap();
    assert_eq!(modes.len(), 2, "{modes:?}");
    for m in modes {
        assert_eq!(m["stable"], true);
        assert!(m["eigenvalue"]["re"].as_f64().unwrap() < 0.0);
        let dom: Vec<&str> = m["dominant_states"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_str().unwrap())
            .collect();
        assert!(dom.contains(&"phi1") && dom.contains(&"phi2"), "{dom:?}");
    }
    assert_eq!(v["uncontrollable_modes_d"].as_array().unwrap().len(), 2);
    assert_eq!(v["stabilizable"], true);
    // The text form says so too.
    let o = colift(&["model"]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("Uncontrollable modes (PBH test"), "{s}");
    assert!(
        s.contains("l = -0.2500 + 3.8756i (and its conjugate): stable (Re l < 0)"),
        "{s}"
    );
    assert!(s.contains("the model is stabilizable"), "{s}");
}

#[test]
fn lqr_json_gain_is_the_librarys() {
    use colift::model::{paper_linear, Params};
    let o = colift(&["lqr", "--json", "--r", "0.001"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).expect("lqr --json parses");
    let d = colift::lti::c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap();
    let lqr = colift::control::dlqr(
        &d,
        &nalgebra::DMatrix::identity(10, 10),
        &(nalgebra::DMatrix::identity(2, 2) * 0.001),
    )
    .unwrap();
    assert_bits("k", &json_matrix(&text, "k"), &lqr.k);
    assert_bits("p", &json_matrix(&text, "p"), &lqr.p);
    assert_eq!(v["r"], 0.001);
    assert_eq!(v["closed_loop_poles"].as_array().unwrap().len(), 10);
    assert!(v["riccati_residual"].as_f64().unwrap() < 1e-10);
}

#[test]
fn lqr_prints_gain_poles_and_residual() {
    let o = colift(&["lqr", "--r", "0.004"]);
    assert!(o.status.success());
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        s.contains("K (2x10)") && s.contains("Closed-loop poles") && s.contains("Riccati residual")
    );
}

#[test]
fn simulate_writes_readable_csv_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let o = colift(&["simulate", "fig4", "--out", dir.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("lqr-r0.001-sat") && table.contains("1st fall s"));
    let csv = std::fs::read_to_string(dir.path().join("fig4/lqr-r0.004.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        header[..14],
        [
            "t", "x", "z1", "z2", "phi1", "phi2", "x_dot", "z1_dot", "z2_dot", "phi1_dot",
            "phi2_dot", "F1", "F2", "z1_ref"
        ]
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 151, "150 steps of 0.2 s and the final state");
    assert!(rows.iter().all(|r| r.len() == header.len()));
    assert_eq!(rows[0][2].parse::<f64>().unwrap(), 4.5);
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("fig4/summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(json["runs"].as_array().unwrap().len(), 6);
    assert!(
        json["runs"][0]["metrics"]["peak_ball"]["value"]
            .as_f64()
            .unwrap()
            > 1.0
    );
}

#[test]
fn bad_input_exits_with_code_2_and_says_why() {
    let o = colift(&["simulate", "fig9"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown scenario `fig9`"));
    let o = colift(&["model", "--ts=-1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("`--ts` = -1.0: allowed from 1e-5 to 2.0 s")
    );
    let o = colift(&["lqr", "--r", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("`--r` = 0.0: allowed from 1e-6"));
}

#[test]
fn simulate_on_the_exact_plant_says_what_it_changed() {
    let dir = tempfile::tempdir().unwrap();
    let o = colift(&[
        "simulate",
        "fig3",
        "--plant",
        "exact",
        "--design",
        "exact",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("plant: exact, design model: Exact"), "{s}");
    assert!(
        s.contains("hanging configuration") && s.contains("phi1 0.0000 -> 0.1235"),
        "{s}"
    );
}

#[test]
fn compare_checks_every_claim_in_every_setting() {
    let dir = tempfile::tempdir().unwrap();
    let o = colift(&["compare", "--out", dir.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(dir.path().join("compare/compare.md")).unwrap();
    for needle in [
        "paper-linear/paper",
        "exact/paper",
        "exact/exact",
        "falls at 1.75 s",
        "## Summary",
        "## Consistent starts",
    ] {
        assert!(md.contains(needle), "missing {needle}");
    }
    // The terminal shows claim ids and verdicts in a bounded table; the statements are in
    // compare.md.
    let out = String::from_utf8_lossy(&o.stdout);
    let claims = out.split("\n\n").nth(1).expect("the claims table");
    assert!(claims.contains("fig5-mpc-recovers-faster"), "{claims}");
    assert!(
        !out.contains("the MPC keeps the bounds throughout"),
        "{out}"
    );
    assert!(md.contains("the MPC keeps the bounds throughout"));
    for line in claims.lines() {
        assert!(
            line.chars().count() <= 100,
            "{} wide: {line}",
            line.chars().count()
        );
    }
    assert_eq!(claims.lines().count(), 2 + 10, "{claims}");
    assert!(out.lines().all(|l| l.chars().count() <= 140), "{out}");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("compare/compare.json")).unwrap())
            .unwrap();
    let settings = json.as_array().unwrap();
    assert_eq!(settings.len(), 3);
    for s in settings {
        assert_eq!(s["claims"].as_array().unwrap().len(), 10);
        assert_eq!(s["runs"].as_array().unwrap().len(), 10);
    }
    assert!(dir.path().join("compare/exact-exact/fig5/mpc.csv").exists());
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit 2, and stderr holds every needle.
fn refused(args: &[&str], needles: &[&str]) -> String {
    let o = colift(args);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
    for n in needles {
        assert!(e.contains(n), "{args:?}: missing {n:?} in {e}");
    }
    e
}

/// A scenario file of one LQR run on the exact plant that runs for minutes at `--ts 1e-3`.
fn long_scenario(dir: &Path) -> PathBuf {
    let path = dir.join("long.toml");
    std::fs::write(
        &path,
        "name = \"long\"\ndescription = \"A run to interrupt.\"\nduration = 500.0\nplant = \"exact\"\n\n[initial]\nz1 = 2.5\nz2 = 2.5\n\n[reference]\nz1 = 2.0\nz2 = 2.0\n\n[[runs]]\nlabel = \"lqr\"\n\n[runs.controller]\ntype = \"lqr\"\nr = 0.004\n",
    )
    .unwrap();
    path
}

/// Starts the long run into `out` and waits until its staging folder exists.
fn start_long(file: &Path, out: &Path) -> Child {
    let mut child = Command::new(env!("CARGO_BIN_EXE_colift"))
        .args([
            "simulate",
            file.to_str().unwrap(),
            "--ts",
            "1e-3",
            "--allow-large",
            "--out",
        ])
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let staging = out.join(format!(".long.staging-{}", child.id()));
    let start = Instant::now();
    while !staging.is_dir() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the long run ended early: {status}");
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no staging folder"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // Let it write rows into its temporary CSV.
    std::thread::sleep(Duration::from_millis(300));
    child
}

/// Everything under `dir`, relative.
fn entries(dir: &Path) -> Vec<String> {
    let mut out = vec![];
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            out.push(p.strip_prefix(dir).unwrap().display().to_string());
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
    out
}

fn signal(child: &Child, name: &str) {
    let ok = Command::new("kill")
        .args([name, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
}

#[test]
fn a_signal_mid_run_leaves_no_temp_file_and_no_half_folder() {
    let dir = tempfile::tempdir().unwrap();
    let file = long_scenario(dir.path());
    let out = dir.path().join("out");
    for (sig, code) in [("-TERM", 143), ("-INT", 130)] {
        let mut child = start_long(&file, &out);
        assert!(entries(&out).iter().any(|e| e.contains(".lqr.csv.tmp-")));
        signal(&child, sig);
        let status = child.wait().unwrap();
        assert_eq!(status.code(), Some(code), "{sig}");
        assert_eq!(
            entries(&out),
            Vec::<String>::new(),
            "{sig} left files behind"
        );
    }
}

#[test]
fn a_second_writer_on_the_same_folder_is_refused_with_the_lock() {
    let dir = tempfile::tempdir().unwrap();
    let file = long_scenario(dir.path());
    let out = dir.path().join("out");
    let mut first = start_long(&file, &out);
    let o = colift(&[
        "simulate",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let e = stderr(&o);
    signal(&first, "-TERM");
    first.wait().unwrap();
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains(&format!("is being written by process {}", first.id()))
            && e.contains(".long.lock"),
        "{e}"
    );
    assert_eq!(entries(&out), Vec::<String>::new());
}

#[test]
fn a_dead_writers_leftovers_are_removed_and_a_folder_is_replaced_whole() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    // A PID that ran and is gone.
    let mut gone = Command::new("true").spawn().unwrap();
    gone.wait().unwrap();
    let dead = gone.id();
    std::fs::create_dir_all(out.join("fig4")).unwrap();
    std::fs::create_dir_all(out.join(format!(".fig4.staging-{dead}"))).unwrap();
    std::fs::write(out.join(format!(".fig4.lock")), format!("{dead}\n")).unwrap();
    std::fs::write(out.join(format!("fig4/.lqr.csv.tmp-{dead}")), "t\n").unwrap();
    // A file of an older run that this run does not write.
    std::fs::write(out.join("fig4/old.csv"), "t\n").unwrap();
    let o = colift(&["simulate", "fig4", "--out", out.to_str().unwrap()]);
    let e = stderr(&o);
    assert!(o.status.success(), "{e}");
    assert!(
        e.contains(&format!("broke the stale lock")) && e.contains(&format!("staging-{dead}")),
        "{e}"
    );
    let mut left = entries(&out);
    left.sort();
    let mut want: Vec<String> = [
        "fig4".to_string(),
        "fig4/summary.json".into(),
        "fig4/figures".into(),
        "fig4/figures/fig4.png".into(),
        "fig4/figures/fig4.svg".into(),
    ]
    .into_iter()
    .chain(["0.008", "0.004", "0.001"].iter().flat_map(|r| {
        [
            format!("fig4/lqr-r{r}.csv"),
            format!("fig4/lqr-r{r}-sat.csv"),
        ]
    }))
    .collect();
    want.sort();
    assert_eq!(left, want);
}

#[test]
fn bad_output_locations_are_bad_input_naming_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    let under = file.join("x");
    for (out, why) in [
        ("/proc/colift-x", "is under /proc"),
        ("/sys/colift-x", "is under /sys"),
        ("/dev/null/x", "`/dev/null` is a file, not a folder"),
        ("/dev/null", "is a file, not a folder"),
        (file.to_str().unwrap(), "is a file, not a folder"),
        (under.to_str().unwrap(), "is a file, not a folder"),
    ] {
        refused(
            &["simulate", "fig4", "--out", out],
            &[&format!("output `{out}`"), why],
        );
    }
    refused(
        &["reproduce", "--repeat", "1", "--out", "/proc/colift-x"],
        &["output `/proc/colift-x`"],
    );
    refused(
        &["bench", "--repeat", "1", "--out", "/dev/null"],
        &["output `/dev/null`"],
    );
}

#[test]
fn conflicting_and_inapplicable_options_are_refused() {
    refused(
        &[
            "simulate",
            "fig3",
            "--hard-bound",
            "1.5",
            "--slack-l1",
            "10",
        ],
        &["'--hard-bound <HARD_BOUND>' cannot be used with '--slack-l1"],
    );
    for args in [
        &["simulate", "fig4", "--horizon", "0"][..],
        &["simulate", "fig4", "--slack-l1=-1"],
        &["simulate", "fig4", "--check-feasibility"],
    ] {
        refused(
            args,
            &["does not apply to scenario `fig4`: it has no MPC run"],
        );
    }
    // hard-bound.toml without its soft run: no weight to set.
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string("examples/hard-bound.toml").unwrap();
    let second = text.match_indices("[[runs]]").nth(1).unwrap().0;
    let hard = dir.path().join("hard.toml");
    std::fs::write(&hard, &text[..second]).unwrap();
    refused(
        &["simulate", hard.to_str().unwrap(), "--slack-l1", "5"],
        &["`--slack-l1` does not apply to scenario `hard-bound`: its MPC runs have no soft state bound"],
    );
    // Errors after the flags were applied name the flag, not the file key.
    refused(
        &["simulate", "fig3", "--ball", "rolling"],
        &["`--ball` = \"rolling\""],
    );
    refused(
        &["sweep-slack", "--ball", "rolling"],
        &["`--ball` = \"rolling\""],
    );
    refused(
        &["simulate", "fig3", "--horizon", "0"],
        &["`--horizon` = 0", "must be 1 to 500"],
    );
    refused(
        &["simulate", "fig3", "--slack-l1", "-1"],
        &["`--slack-l1` = -1"],
    );
    refused(
        &["simulate", "fig3", "--hard-bound", "-1"],
        &["`--hard-bound` = -1.0"],
    );
    // Too much work, named with the flag that asked for it and the option that allows it.
    refused(
        &["simulate", "fig3", "--ts", "1e-5"],
        &["`duration` = 30 s at `--ts` = 0.00001 s", "--allow-large"],
    );
}

#[test]
fn every_cause_is_printed_once() {
    let e = refused(&["simulate", "fig3", "--horizon", "0"], &[]);
    assert_eq!(e.matches("must be 1 to 500").count(), 1, "{e}");
    let e = refused(&["simulate", "/no/such.toml"], &["/no/such.toml"]);
    assert_eq!(e.matches("No such file or directory").count(), 1, "{e}");
    let e = refused(&["scenario", "check", "/no/such.toml"], &[]);
    assert_eq!(e.matches("No such file or directory").count(), 1, "{e}");
    let dir = tempfile::tempdir().unwrap();
    refused(
        &["simulate", dir.path().to_str().unwrap()],
        &["is a directory, not a scenario file"],
    );
}

#[test]
fn lqr_options_are_checked_against_their_ranges_and_take_negative_values() {
    for (args, needle) in [
        (
            &["lqr", "--q", "1e300"][..],
            "`--q` = 1e300: allowed from 1e-6 to 1000000.0",
        ),
        (&["lqr", "--q", "0"], "`--q` = 0.0: allowed from 1e-6"),
        (&["lqr", "--q", "-1"], "`--q` = -1.0: allowed from 1e-6"),
        (&["lqr", "--r", "nan"], "`--r` = NaN"),
        (
            &["lqr", "--ts", "30"],
            "`--ts` = 30.0: allowed from 1e-5 to 2.0 s",
        ),
        (
            &["simulate", "fig3", "--ts", "-0.2"],
            "`--ts` = -0.2: allowed above 0 up to 2.0 s",
        ),
        (
            &["simulate", "fig3", "--ts", "30"],
            "`--ts` = 30.0: allowed above 0 up to 2.0 s",
        ),
    ] {
        refused(args, &[needle]);
    }
}

#[test]
fn hard_feasibility_is_shown_in_the_csv_the_summary_and_the_table() {
    let dir = tempfile::tempdir().unwrap();
    let o = colift(&[
        "simulate",
        "examples/hard-bound.toml",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    // The scenario's bound, not the default.
    assert!(
        table.contains("beam |x| <= 1 m, MPC bound |x| <= 0.8 m hard"),
        "{table}"
    );
    assert!(table.contains("hard infeasible"), "{table}");
    let csv = std::fs::read_to_string(dir.path().join("hard-bound/mpc-hard.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "hard_feasible")
        .expect("a hard_feasible column");
    let cells: Vec<&str> = lines
        .map(|l| l.split(',').nth(col).unwrap_or("?"))
        .collect();
    assert!(
        cells.iter().all(|c| ["", "0", "1"].contains(c)),
        "{cells:?}"
    );
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("hard-bound/summary.json")).unwrap())
            .unwrap();
    let counted = json["runs"][0]["hard_infeasible_steps"].as_u64();
    let zeros = cells.iter().filter(|c| **c == "0").count() as u64;
    if cells.iter().any(|c| !c.is_empty()) {
        assert_eq!(
            counted,
            Some(zeros),
            "the metric counts the CSV's infeasible steps"
        );
    } else {
        assert_eq!(counted, None);
    }
    assert!(json["work"]["recorded_steps"].as_u64().unwrap() > 0);
}

#[test]
fn a_diverged_sweep_run_is_marked_and_its_json_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let o = colift(&["sweep-slack", "--out", dir.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("sweep-slack/sweep.json")).unwrap())
            .unwrap();
    let rows = json.as_array().unwrap();
    let mut diverged = 0;
    for row in rows {
        let label = row["softening"].as_str().unwrap();
        let line = table.lines().find(|l| l.starts_with(label)).unwrap();
        for fig in ["fig3", "fig5"] {
            let stopped = &row[fig]["stopped"];
            assert!(row[fig].get("stopped").is_some(), "a stop field");
            let is_diverged = stopped.to_string().contains("iverged");
            diverged += usize::from(is_diverged);
            // The row's error cell says so exactly when the JSON does.
            assert_eq!(
                line.contains("diverged"),
                is_diverged || {
                    let other = if fig == "fig3" { "fig5" } else { "fig3" };
                    row[other]["stopped"].to_string().contains("iverged")
                },
                "{line}"
            );
        }
    }
    assert!(diverged > 0, "the sweep has a diverged run: {table}");
}

#[test]
fn table_ii_ratio_is_on_the_median_and_preemption_is_flagged() {
    let dir = tempfile::tempdir().unwrap();
    let o = colift(&[
        "bench",
        "--repeat",
        "1",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("median ratio") && s.contains("preempted"), "{s}");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("bench/table2.json")).unwrap())
            .unwrap();
    for (name, c) in [("LQR", "lqr"), ("MPC", "mpc")] {
        let median = json[c]["median_us"].as_f64().unwrap();
        let study_avg = json["study_ms"][c][0].as_f64().unwrap() * 1000.0;
        let line = s.lines().find(|l| l.starts_with(name)).unwrap();
        assert!(
            line.contains(&format!("{:.0}x", study_avg / median)),
            "{line}"
        );
        let (max, p99) = (
            json[c]["max_us"].as_f64().unwrap(),
            json[c]["p99_us"].as_f64().unwrap(),
        );
        assert_eq!(line.contains("p99"), max > 10.0 * p99, "{line}");
    }
}

#[test]
fn scenario_check_takes_allow_large_as_simulate_does() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("big.toml");
    std::fs::write(
        &file,
        "name = \"big\"\ndescription = \"Long.\"\nduration = 100000.0\nts = 0.001\nplant = \"discrete\"\n\n[[runs]]\nlabel = \"lqr\"\n\n[runs.controller]\ntype = \"lqr\"\nr = 0.004\n",
    )
    .unwrap();
    let f = file.to_str().unwrap();
    refused(
        &["scenario", "check", f],
        &["big.toml:", "recorded steps", "--allow-large"],
    );
    let o = colift(&["scenario", "check", f, "--allow-large"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("100,000,001 rows"));
}

#[test]
fn qp_replay_solves_a_saved_step_and_refuses_a_bad_file() {
    // A QP saved from one MPC step (the masses benchmark, hard bounds, N = 4) with Clarabel's
    // solution: replayed, it is solved to the KKT tolerance and lands on the stored solution.
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/qp/masses_hard_n4.json");
    let o = colift(&["qp", "replay", file, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["status"], "solved", "{r}");
    let kkt = &r["kkt"];
    for k in ["stationarity", "primal", "dual", "complementarity"] {
        assert!(kkt[k].as_f64().unwrap() <= 1e-9, "{k}: {kkt}");
    }
    assert!(r["distance"].as_f64().unwrap() <= 1e-8, "{r}");
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{\"h\": [[1.0]]}").unwrap();
    refused(
        &["qp", "replay", bad.to_str().unwrap()],
        &["bad.json", "missing field `f`"],
    );
}
