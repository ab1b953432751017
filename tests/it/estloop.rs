//! Output feedback from scenario files (issue 13 item 5): `[estimator] kind = "ekf"` (the
//! extended Kalman filter on the exact model, load cells used), `kind = "offset-free"` (the
//! disturbance-augmented MPC), a run's own `estimator` overriding `[estimator]`, and the
//! partial-measurement campaigns.
//!
//! Randomness: the sensor streams `sensor-noise-<name>`, `sensor-dropout-<name>` of the
//! scenarios (seeded in their files).

use super::cli::colift;
use colift::scenario::{parse, EstimatorKind, LoadError, ScenarioFile};
use colift::sim::{EstimateStep, Observer, Step};

const SENSORS: &str = include_str!("../../examples/sensors.toml");
const OFFSET_FREE: &str = include_str!("../../examples/offset-free.toml");

/// Keeps the true state and the estimate of every sample.
#[derive(Default)]
struct Pairs {
    x: Vec<Vec<f64>>,
    x_hat: Vec<Vec<f64>>,
}

impl Observer for Pairs {
    fn estimate(&mut self, e: &EstimateStep<'_>) {
        self.x_hat.push(e.x_hat.to_vec());
    }
    fn sample(&mut self, s: &Step<'_>) {
        self.x.push(s.x.to_vec());
    }
}

/// The sensors example with the EKF, `duration` s, and the ball knocked to `x = 0.3 m` at
/// 2 s (an event the filter does not see: its estimate is then 0.3 m wrong).
fn ekf_text(duration: f64) -> String {
    let text = SENSORS
        .replace("kind = \"kalman-tv\"", "kind = \"ekf\"")
        .replace("duration = 20.0", &format!("duration = {duration}"));
    let i = text.find("[[runs]]").unwrap();
    format!(
        "{}[[events]]\nt = 2.0\nset = \"x\"\nvalue = 0.3\n\n{}",
        &text[..i],
        &text[i..]
    )
}

/// The EKF from a file (exact plant, the example's multi-rate, late, lossy camera and its
/// load cell) recovers from the error an unseen jump of the ball makes: from 3 s after the
/// jump on, the ball's and every altitude's estimate are within 5 cm of the truth (the
/// camera's sigma is 1 cm, the altitudes' 2 cm), for both controllers.
#[test]
fn ekf_from_a_file_recovers_from_an_unseen_jump() {
    let sc = parse("ekf.toml", &ekf_text(10.0)).unwrap();
    assert_eq!(sc.run_estimator(0).unwrap(), EstimatorKind::Ekf);
    let mut controllers = sc.controllers().unwrap();
    for (c, spec) in controllers.iter_mut().zip(&sc.runs) {
        let mut pairs = Pairs::default();
        let run = sc.run_observed(c.as_mut(), &mut [&mut pairs]).unwrap();
        assert!(run.stopped.is_none(), "{}: {:?}", spec.label, run.stopped);
        assert_eq!(pairs.x.len(), pairs.x_hat.len());
        assert!(pairs.x.len() >= 199);
        // At the jump (t = 2 s, k = 40) the estimate has not seen it.
        let e = |k: usize, i: usize| (pairs.x[k][i] - pairs.x_hat[k][i]).abs();
        println!("{}: ball error at the jump {:.3} m", spec.label, e(40, 5));
        assert!(e(40, 5) > 0.05, "{}: {}", spec.label, e(40, 5));
        let (mut worst_x, mut worst_z) = (0.0f64, 0.0f64);
        for k in 100..pairs.x.len() {
            worst_x = worst_x.max(e(k, 5));
            worst_z = worst_z.max(e(k, 6)).max(e(k, 7));
        }
        println!(
            "{}: after 5 s, worst ball error {worst_x:.3e} m, worst altitude error {worst_z:.3e} m",
            spec.label
        );
        assert!(worst_x < 0.05, "{}: ball {worst_x}", spec.label);
        assert!(worst_z < 0.05, "{}: altitude {worst_z}", spec.label);
    }
}

/// The last data row of a run CSV by column name.
fn last_row(csv: &str) -> (Vec<String>, Vec<f64>) {
    let mut lines = csv.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let last = lines.last().unwrap();
    let row = last
        .split(',')
        .map(|c| c.parse().unwrap_or(f64::NAN))
        .collect();
    (header, row)
}

/// `colift simulate examples/offset-free.toml`: under the steady crosswind and the lift
/// biases the plain MPC (true state) ends off its reference by more than 1 mm, the
/// offset-free MPC (on the noisy readings: the camera at 2.5 Hz, late, lossy) with its mean
/// altitude error over the last 40 s within 4 standard deviations of the altitudes' mean
/// noise and its mean ball error below 0.05 m (the bounds of
/// `ekf::offset_free_mpc_on_noisy_multirate_readings_ends_at_noise_level`), and the run CSV
/// has the filter's `_hat` and `_sd` columns.
#[test]
fn offset_free_from_a_file_removes_the_offset() {
    let dir = tempfile::tempdir().unwrap();
    let path = format!("{}/examples/offset-free.toml", env!("CARGO_MANIFEST_DIR"));
    let out = dir.path().join("out");
    let o = colift(&["simulate", &path, "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let offsets = |run: &str| {
        let csv = std::fs::read_to_string(out.join(format!("offset-free/{run}.csv"))).unwrap();
        let (header, _) = last_row(&csv);
        let col = |n: &str| header.iter().position(|c| c == n).unwrap();
        let rows: Vec<Vec<f64>> = csv
            .lines()
            .skip(1)
            .map(|l| {
                l.split(',')
                    .map(|c| c.parse().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect();
        let last = &rows[rows.len() - 200..];
        let ball = last.iter().map(|r| r[col("x")]).sum::<f64>() / 200.0;
        let mean = last
            .iter()
            .map(|r| 0.5 * (r[col("z1")] + r[col("z2")]) - 0.5)
            .sum::<f64>()
            / 200.0;
        println!(
            "{run}: mean x over the last 40 s {ball:.3e} m, mean altitude - 0.5: {mean:.3e} m"
        );
        (ball.abs(), mean.abs(), header.iter().any(|c| c == "x_hat"))
    };
    let (pb, pz, plain_hat) = offsets("mpc");
    let (ob, oz, of_hat) = offsets("mpc-offset-free");
    assert!(pb > 1e-3 || pz > 1e-3, "plain MPC offsets {pb:e}, {pz:e}");
    assert!(ob < 0.05, "offset-free ball {ob:e}");
    assert!(
        oz < 4.0 * 0.01 / 400f64.sqrt(),
        "offset-free altitude {oz:e}"
    );
    assert!(of_hat && !plain_hat);
}

/// A run's `estimator` overrides `[estimator].kind`: the runs read what they name (the
/// true-state run gets no estimate, the others one per sample), and `scenario show` writes
/// the choices back under `[[runs]]`.
#[test]
fn a_runs_estimator_overrides_the_scenarios() {
    let text = SENSORS
        .replace("duration = 20.0", "duration = 1.0")
        .replace(
            "label = \"lqr\"\n",
            "label = \"lqr\"\nestimator = \"none\"\n",
        )
        .replace(
            "label = \"mpc\"\n",
            "label = \"mpc\"\nestimator = \"ekf\"\n",
        )
        + "\n[[runs]]\nlabel = \"lqr-filtered\"\ncontroller = { type = \"lqr\" }\n";
    let sc = parse("runs.toml", &text).unwrap();
    let kinds: Vec<EstimatorKind> = (0..3).map(|i| sc.run_estimator(i).unwrap()).collect();
    assert_eq!(
        kinds,
        [
            EstimatorKind::None,
            EstimatorKind::Ekf,
            EstimatorKind::KalmanTv
        ]
    );
    let shown = ScenarioFile::from_scenario(&sc).to_toml_for_people();
    assert!(shown.contains("estimator = \"ekf\""), "{shown}");
    assert_eq!(parse("shown.toml", &shown).unwrap(), sc);
    let mut controllers = sc.controllers().unwrap();
    let mut seen = vec![];
    for c in controllers.iter_mut() {
        let mut pairs = Pairs::default();
        sc.run_observed(c.as_mut(), &mut [&mut pairs]).unwrap();
        seen.push((pairs.x.len(), pairs.x_hat.len()));
    }
    assert_eq!(seen[0], (seen[0].0, 0), "true state: no estimate");
    assert!(seen[1].0 > 0 && seen[1].1 == seen[1].0, "{seen:?}");
    assert!(seen[2].0 > 0 && seen[2].1 == seen[2].0, "{seen:?}");
    // The EKF and the linear filter read the same readings but are different filters.
    let mut a = Pairs::default();
    let mut b = Pairs::default();
    sc.run_observed(controllers[1].as_mut(), &mut [&mut a])
        .unwrap();
    let mut mpc_kf = sc.clone();
    mpc_kf
        .estimator
        .as_mut()
        .unwrap()
        .per_run
        .retain(|(l, _)| l != "mpc");
    let mut c2 = mpc_kf.controllers().unwrap();
    mpc_kf.run_observed(c2[1].as_mut(), &mut [&mut b]).unwrap();
    assert_ne!(a.x_hat[3], b.x_hat[3]);
}

/// The error of `text` as (line, column, message).
fn located(text: &str) -> (usize, usize, String) {
    match parse("bad.toml", text).expect_err("must fail") {
        LoadError::Invalid {
            line,
            column,
            message,
            ..
        } => (line, column, message),
        e => panic!("{e}"),
    }
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap() + 1
}

/// Bad estimator keys are errors at their `file:line:column`: an unknown run estimator, an
/// offset-free LQR, a `disturbance_sd` of the wrong length, an unknown `[estimator]` key;
/// `colift simulate` exits 2 naming the place.
#[test]
fn bad_estimator_keys_are_located() {
    let bad = SENSORS.replace(
        "label = \"lqr\"\n",
        "label = \"lqr\"\nestimator = \"kalmn\"\n",
    );
    let (line, col, msg) = located(&bad);
    assert_eq!(line, line_of(&bad, "estimator = \"kalmn\""), "{msg}");
    assert!(col >= 1 && msg.contains("kalman-tv"), "{msg}");

    let bad = SENSORS.replace(
        "label = \"lqr\"\n",
        "label = \"lqr\"\nestimator = \"offset-free\"\n",
    );
    let (line, _, msg) = located(&bad);
    assert_eq!(line, line_of(&bad, "estimator = \"offset-free\""), "{msg}");
    assert!(msg.contains("mpc"), "{msg}");

    let bad = OFFSET_FREE.replace(
        "disturbance_sd = [10.0, 0.03, 1.0, 1.0]",
        "disturbance_sd = [10.0, 0.03, 1.0]",
    );
    let (line, _, msg) = located(&bad);
    assert_eq!(line, line_of(&bad, "disturbance_sd ="), "{msg}");
    assert!(msg.contains("bias2"), "{msg}");

    let bad = SENSORS.replace("initial_sd = 0.1", "initial_sd = 0.1\nq_d = 1.0");
    let (line, _, msg) = located(&bad);
    assert!(msg.contains("q_d"), "{msg}");
    assert!(line > 1, "{msg}");

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.toml");
    let bad = SENSORS.replace(
        "label = \"lqr\"\n",
        "label = \"lqr\"\nestimator = \"kalmn\"\n",
    );
    std::fs::write(&path, &bad).unwrap();
    let o = colift(&[
        "simulate",
        path.to_str().unwrap(),
        "--out",
        dir.path().join("o").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&o.stderr);
    let at = format!("bad.toml:{}:", line_of(&bad, "estimator = \"kalmn\""));
    assert!(stderr.contains(&at), "{stderr}");
}

/// The partial-measurement campaigns: six runs (two controllers x true state, kalman-tv,
/// ekf), the filters on the nominal parameters, one sample runs every run.
#[test]
fn partial_measurement_campaigns_are_built_in() {
    for (name, hover) in [
        ("fig5-uncertain-sensors", false),
        ("fig5-hover-sensors", true),
    ] {
        let c = colift::campaign::builtin::builtin(name, 1).unwrap();
        let sc = &c.scenario;
        assert_eq!(sc.name, name);
        let labels: Vec<&str> = sc.runs.iter().map(|r| r.label.as_str()).collect();
        assert_eq!(
            labels,
            [
                "mpc-true-state",
                "mpc-kalman-tv",
                "mpc-ekf",
                "lqr-sat-true-state",
                "lqr-sat-kalman-tv",
                "lqr-sat-ekf"
            ]
        );
        let kinds: Vec<EstimatorKind> = (0..6).map(|i| sc.run_estimator(i).unwrap()).collect();
        assert_eq!(kinds[0], EstimatorKind::None);
        assert_eq!(kinds[1], EstimatorKind::KalmanTv);
        assert_eq!(kinds[5], EstimatorKind::Ekf);
        assert_eq!(sc.x0[6] == 2.0, hover);
        assert_eq!(
            sc.estimator.as_ref().unwrap().model.as_ref(),
            Some(&sc.params)
        );
    }
}
