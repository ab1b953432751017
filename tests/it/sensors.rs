//! Sensors in scenario files (`[[sensor]]`), the readings they generate from the plant's
//! true state, the measurement CSV, and `colift observability`.

use super::cli::colift;
use colift::estimate::Sensor;
use colift::scenario::{parse, LoadError, ScenarioFile};
use colift::sim::{Channel, MeasurementLog, SensorSuite};

const EXAMPLE: &str = include_str!("../../examples/sensors.toml");

/// The example without its `[estimator]` (the controllers read the true state).
fn without_estimator(text: &str) -> String {
    let a = text.find("# The controllers read").unwrap();
    let b = text.find("# Drone 1").unwrap();
    format!("{}{}", &text[..a], &text[b..])
}

fn example_path() -> String {
    format!("{}/examples/sensors.toml", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_example_parses_into_channels_and_round_trips() {
    let sc = parse("sensors.toml", EXAMPLE).unwrap();
    let ch = sc.sensor_channels().unwrap();
    assert_eq!(ch.len(), 8);
    let cam = ch.iter().find(|c| c.sensor == Sensor::BallCamera).unwrap();
    // 10 Hz at a 20 Hz control rate: every second sample, 2 samples late, 5 % lost.
    assert_eq!((cam.every, cam.latency, cam.owner), (2, 2, Some(2)));
    assert_eq!(cam.dropout, 0.05);
    let cell = ch
        .iter()
        .find(|c| c.sensor == Sensor::Tension { drone: 1 })
        .unwrap();
    assert_eq!(cell.every, 2);
    // `scenario show` writes the sensors back; the file runs identically.
    let shown = ScenarioFile::from_scenario(&sc).to_toml_for_people();
    assert!(shown.contains("[[sensor]]"), "{shown}");
    assert_eq!(parse("shown.toml", &shown).unwrap(), sc);
    // The linear analysis leaves the load cell out, by name.
    let (set, left_out) = sc.sensor_set().unwrap();
    assert_eq!(set.len(), 7);
    assert_eq!(left_out, vec!["tension1".to_string()]);
    assert_eq!(set.camera_carrier(), Some(2));
}

/// The error of the example with `from` replaced by `to`: its line, column and message.
fn located(from: &str, to: &str) -> (usize, usize, String) {
    assert!(EXAMPLE.contains(from), "{from}");
    let text = EXAMPLE.replacen(from, to, 1);
    match parse("bad.toml", &text).expect_err(to) {
        LoadError::Invalid {
            line,
            column,
            message,
            ..
        } => (line, column, message),
        e => panic!("{e}"),
    }
}

fn line_of(needle: &str, text: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[test]
fn bad_sensors_are_located_errors() {
    // A rate that does not divide the control rate (20 Hz).
    let (line, col, msg) = located(
        "rate = 10.0              # Hz: every",
        "rate = 3.0              # Hz: every",
    );
    assert_eq!(
        line,
        line_of("rate = 10.0              # Hz: every", EXAMPLE)
    );
    assert_eq!(col, 8, "{msg}");
    assert!(
        msg.contains("sensor[7].rate") && msg.contains("3 Hz") && msg.contains("20 Hz"),
        "{msg}"
    );
    // An unknown kind, a drone outside the team, a dropout of 1, a negative sigma.
    let (_, _, msg) = located(
        "kind = \"climb_rate\"      # vertical",
        "kind = \"climb\"      # vertical",
    );
    assert!(
        msg.contains("sensor[1].kind") && msg.contains("ball_camera"),
        "{msg}"
    );
    let (line, _, msg) = located(
        "drone = 2                # the carrier",
        "drone = 3                # the carrier",
    );
    assert_eq!(
        line,
        line_of("drone = 2                # the carrier", EXAMPLE)
    );
    assert!(
        msg.contains("sensor[7].drone") && msg.contains("1 to 2"),
        "{msg}"
    );
    let (_, _, msg) = located("dropout = 0.05", "dropout = 1.0");
    assert!(
        msg.contains("sensor[7].dropout") && msg.contains("below 1"),
        "{msg}"
    );
    let (_, _, msg) = located("sigma = 0.005", "sigma = -0.005");
    assert!(msg.contains("sensor[2].sigma"), "{msg}");
    // A per-drone sensor without its drone.
    let (_, _, msg) = located(
        "kind = \"altitude\"        # barometer / GNSS, m\ndrone = 1\n",
        "kind = \"altitude\"\n",
    );
    assert!(
        msg.contains("sensor[0].kind") && msg.contains("give `drone`"),
        "{msg}"
    );
    // The same sensor twice.
    let (_, _, msg) = located(
        "kind = \"cable_angle\"\ndrone = 2",
        "kind = \"cable_angle\"\ndrone = 1",
    );
    assert!(
        msg.contains("sensor[6].kind") && msg.contains("`sensor[2]`"),
        "{msg}"
    );
    // A load cell on a linear plant.
    let (_, _, msg) = located("plant = \"exact\"", "plant = \"paper-linear\"");
    assert!(
        msg.contains("sensor[3].kind") && msg.contains("paper-linear"),
        "{msg}"
    );
    // An unknown field.
    let (_, _, msg) = located("latency = 2 ", "delay = 2 ");
    assert!(msg.contains("delay"), "{msg}");
}

/// Readings of a constant state: noise mean and standard deviation, dropout rate, the
/// rate and the latency, against their definitions (5 standard errors, seeded).
#[test]
fn readings_have_their_noise_rate_latency_and_dropouts() {
    let n = 40_000usize;
    let x: Vec<f64> = (0..10).map(|i| 0.1 * i as f64).collect(); // x[6] = z1 = 0.6
    let channels = vec![
        Channel {
            sensor: Sensor::Altitude { drone: 1 },
            owner: Some(1),
            sigma: 0.02,
            every: 1,
            latency: 0,
            dropout: 0.0,
        },
        Channel {
            sensor: Sensor::BallCamera,
            owner: None,
            sigma: 0.01,
            every: 2,
            latency: 3,
            dropout: 0.2,
        },
    ];
    let mut suite = SensorSuite::new(channels, 2, None, 99, 4).unwrap();
    let (mut alt, mut cam_taken, mut cam_lost) = (vec![], 0usize, 0usize);
    let mut cam_values = vec![];
    for k in 0..n {
        suite.measure(k, k as f64 * 0.05, &x, &[0.0, 0.0]);
        let a = suite.arrived()[0].unwrap();
        assert!(a.valid && a.taken == k && a.arrives == k);
        alt.push(a.value);
        match suite.arrived()[1] {
            None => assert!(k < 3 || (k - 3) % 2 == 1, "k = {k}"),
            Some(r) => {
                assert_eq!((r.taken % 2, r.arrives), (0, r.taken + 3));
                assert_eq!(r.arrives, k);
                cam_taken += 1;
                if r.valid {
                    cam_values.push(r.value);
                } else {
                    assert!(r.value.is_nan());
                    cam_lost += 1;
                }
            }
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let sd = |v: &[f64], m: f64| {
        (v.iter().map(|a| (a - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
    };
    let m = mean(&alt);
    assert!((m - 0.6).abs() < 5.0 * 0.02 / (n as f64).sqrt(), "mean {m}");
    let s = sd(&alt, m);
    assert!(
        (s - 0.02).abs() < 5.0 * 0.02 / (2.0 * n as f64).sqrt(),
        "sd {s}"
    );
    // The camera reads x = x[5] = 0.5.
    let mc = mean(&cam_values);
    assert!(
        (mc - 0.5).abs() < 5.0 * 0.01 / (cam_values.len() as f64).sqrt(),
        "camera mean {mc}"
    );
    assert_eq!(cam_taken, (n - 3).div_ceil(2));
    let p = cam_lost as f64 / cam_taken as f64;
    let se = (0.2 * 0.8 / cam_taken as f64).sqrt();
    assert!((p - 0.2).abs() < 5.0 * se, "dropout rate {p}");
    // Same (seed, sample): the same readings after a reset; another sample: others.
    suite.reset();
    suite.measure(0, 0.0, &x, &[0.0, 0.0]);
    assert_eq!(suite.arrived()[0].unwrap().value, alt[0]);
    let mut other = SensorSuite::new(suite.channels().to_vec(), 2, None, 99, 5).unwrap();
    other.measure(0, 0.0, &x, &[0.0, 0.0]);
    assert_ne!(other.arrived()[0].unwrap().value, alt[0]);
}

/// On the exact plant at rest (the start made consistent, the LQR's command 0), the load
/// cell reads the lever rule: each cable carries half the load, `(m_b + m_B) g / 2`.
#[test]
fn a_load_cell_at_rest_reads_half_the_load() {
    let text = without_estimator(EXAMPLE)
        .replace("z1 = 4.5\nz2 = 3.5", "z1 = 2.0\nz2 = 2.0")
        .replace("duration = 20.0", "duration = 30.0");
    let sc = parse("rest.toml", &text).unwrap();
    let suite = sc.sensor_suite(0).unwrap().unwrap();
    let mut log = MeasurementLog::new(suite, Vec::new(), sc.ts, 2).unwrap();
    let mut lqr = sc.controllers().unwrap().remove(0);
    sc.run_observed(lqr.as_mut(), &mut [&mut log]).unwrap();
    let csv = String::from_utf8(log.into_inner().unwrap()).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("sensor,drone,t,value,valid,t_arrived"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let tension: Vec<f64> = rows
        .iter()
        .filter(|r| r[0] == "tension")
        .map(|r| r[3].parse().unwrap())
        .collect();
    assert_eq!(tension.len(), 300); // 30 s at 10 Hz
    let p = colift::model::Params::study();
    let want = (p.m_ball + p.m_beam) * p.gravity / 2.0;
    let mean = tension.iter().sum::<f64>() / tension.len() as f64;
    assert!(
        (mean - want).abs() < 5.0 * 0.5 / (tension.len() as f64).sqrt(),
        "{mean} vs {want}"
    );
    // The camera's rows: taken on even samples, arriving 0.1 s later, some lost (empty value).
    let cam: Vec<&Vec<&str>> = rows.iter().filter(|r| r[0] == "ball_camera").collect();
    assert!(cam.iter().all(|r| r[1] == "2"));
    for r in &cam {
        let (t, arrived): (f64, f64) = (r[2].parse().unwrap(), r[5].parse().unwrap());
        assert!((arrived - t - 0.1).abs() < 1e-9, "{r:?}");
        assert_eq!(r[4] == "1", !r[3].is_empty());
    }
    assert!(
        cam.iter().any(|r| r[4] == "0"),
        "no dropout in {} readings",
        cam.len()
    );
}

#[test]
fn observability_of_the_example_and_of_a_camera_alone() {
    let o = colift(&["observability", &example_path()]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for needle in [
        "team: rank 10 of 10: observable",
        "left out of the linear analysis: tension1",
        "Gramian over 25 samples",
        "per drone, its own sensors alone",
        "minimal observable sets among these sensors",
        "{altitude1, cable_angle1}",
    ] {
        assert!(out.contains(needle), "missing {needle}:\n{out}");
    }
    // Only the camera: not detectable, the directions named.
    let dir = tempfile::tempdir().unwrap();
    let text = {
        let plain = without_estimator(EXAMPLE);
        let head = &plain[..plain.find("# Drone 1").unwrap()];
        let cam = &plain[plain.find("# The ball's position").unwrap()..];
        format!("{head}{cam}")
    };
    let path = dir.path().join("camera.toml");
    std::fs::write(&path, text).unwrap();
    let o = colift(&["observability", path.to_str().unwrap(), "--json"]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["team"]["rank"], 6);
    assert_eq!(v["team"]["detectable"], false);
    let dirs = v["team"]["directions"].to_string();
    assert!(
        dirs.contains("z1") && dirs.contains("z2") && dirs.contains("phi1"),
        "{dirs}"
    );
    assert_eq!(v["minimal_observable_sets"], serde_json::json!([]));
    // No sensors at all: bad input.
    let o = colift(&["observability", "fig5"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no sensors"));
}

#[test]
fn simulate_writes_the_measurement_csv_of_each_run() {
    let dir = tempfile::tempdir().unwrap();
    let text = EXAMPLE.replace("duration = 20.0", "duration = 2.0");
    let path = dir.path().join("s.toml");
    std::fs::write(&path, text).unwrap();
    let out = dir.path().join("out");
    let o = colift(&[
        "simulate",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for run in ["lqr", "mpc"] {
        let csv =
            std::fs::read_to_string(out.join(format!("sensors/measurements/{run}.csv"))).unwrap();
        let rows: Vec<&str> = csv.lines().collect();
        // 40 samples: 6 sensors every sample, the load cell on 20, the camera 19 arrive.
        assert_eq!(rows.len(), 1 + 6 * 40 + 20 + 19, "{run}");
        assert!(rows[1].starts_with("altitude,1,0,"), "{}", rows[1]);
    }
}

// The NEES/NIS consistency tests are in `consistency.rs`.

/// An undetectable sensor set with an estimator is refused before anything runs (exit 2,
/// located, the unobservable directions named); the steady-state filter refuses late or
/// lossy sensors.
#[test]
fn simulate_refuses_an_estimator_on_an_undetectable_set() {
    let head = &EXAMPLE[..EXAMPLE.find("# Drone 1").unwrap()];
    let cam = &EXAMPLE[EXAMPLE.find("# The ball's position").unwrap()..];
    let text = format!("{head}{cam}");
    let err = parse("cam.toml", &text).unwrap_err().to_string();
    assert!(
        err.contains("not detectable") && err.contains("z1") && err.contains("z2"),
        "{err}"
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cam.toml");
    std::fs::write(&path, &text).unwrap();
    let o = colift(&[
        "simulate",
        path.to_str().unwrap(),
        "--out",
        dir.path().join("o").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("cam.toml:") && stderr.contains("z1"),
        "{stderr}"
    );
    assert!(!dir.path().join("o/sensors").exists());
    // The steady-state filter with the example's 10 Hz camera, late and lossy.
    let text = EXAMPLE.replace("kind = \"kalman-tv\"", "kind = \"kalman\"");
    let err = parse("ss.toml", &text).unwrap_err().to_string();
    assert!(err.contains("kalman-tv"), "{err}");
}

/// Output feedback end to end: the example's LQR and MPC on the exact plant read the
/// time-varying filter's estimate; the run CSV carries `<state>_hat` and `<state>_sd`; the
/// estimate tracks the truth within a few of its standard deviations once it settles.
#[test]
fn output_feedback_runs_on_the_exact_plant_with_estimate_columns() {
    let dir = tempfile::tempdir().unwrap();
    let text = EXAMPLE.replace("duration = 20.0", "duration = 10.0");
    let path = dir.path().join("fb.toml");
    std::fs::write(&path, text).unwrap();
    let out = dir.path().join("out");
    let o = colift(&[
        "simulate",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for run in ["lqr", "mpc"] {
        let csv = std::fs::read_to_string(out.join(format!("sensors/{run}.csv"))).unwrap();
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = |n: &str| {
            header
                .iter()
                .position(|h| *h == n)
                .unwrap_or_else(|| panic!("{n}"))
        };
        let (z1, z1h, z1s) = (col("z1"), col("z1_hat"), col("z1_sd"));
        let (x, xh, xs) = (col("x"), col("x_hat"), col("x_sd"));
        let rows: Vec<Vec<f64>> = lines
            .filter(|l| !l.ends_with(','))
            .map(|l| {
                l.split(',')
                    .map(|c| c.parse().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect();
        assert!(rows.len() >= 199, "{run}: {} rows", rows.len());
        // After 5 s: the altitude within 5 sd, the ball within 5 sd or 2 cm.
        for r in &rows[100..] {
            assert!(
                (r[z1] - r[z1h]).abs() < 5.0 * r[z1s] + 1e-3,
                "{run}: z1 {r:?}"
            );
            assert!(
                (r[x] - r[xh]).abs() < (5.0 * r[xs]).max(0.02),
                "{run}: x {} vs {}",
                r[x],
                r[xh]
            );
        }
    }
}
