//! The command line as a user runs it.

use std::process::Command;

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
    assert!(String::from_utf8_lossy(&o.stderr).contains("Ts = -1"));
    let o = colift(&["lqr", "--r", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("R is not symmetric positive definite"));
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
        "## Consistent starts",
    ] {
        assert!(md.contains(needle), "missing {needle}");
    }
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
