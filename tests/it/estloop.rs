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

/// `force_sd` (the air's drag as process noise): the filter's one-step prior covariance
/// grows by exactly `B_f diag(force_sd^2) B_f'`, `B_f` the load and ball force columns of
/// the filter's model (the design variant's mechanism), and a bad value is located.
#[test]
fn force_sd_is_process_noise_through_the_force_columns() {
    use colift::estimate::DisturbanceModel;
    use colift::model::{Multibody, Variant};
    let sd = [2.0, 0.05];
    let with = SENSORS.replace(
        "initial_sd = 0.1 ",
        &format!("force_sd = [{}, {}]\ninitial_sd = 0.1 ", sd[0], sd[1]),
    );
    assert_ne!(with, SENSORS);
    let prior = |text: &str| {
        let sc = parse("f.toml", text).unwrap();
        let mut e = sc.run_estimation(0, 0).unwrap().unwrap();
        e.observe(0, 0.0, &sc.x0);
        e.command(&[0.0, 0.0]);
        (sc.clone(), e.step(0).covariance.clone())
    };
    let (sc, p_without) = prior(SENSORS);
    let (_, p_with) = prior(&with);
    let model = Multibody::new(&sc.params, Variant::Paper, sc.ball).unwrap();
    let b_f = DisturbanceModel::load_and_bias_on(&model, sc.ts, &[])
        .unwrap()
        .b_d()
        .clone();
    assert_eq!(b_f.ncols(), 2);
    let s2 = nalgebra::DVector::from_vec(vec![sd[0] * sd[0], sd[1] * sd[1]]);
    let expected = &b_f * nalgebra::DMatrix::from_diagonal(&s2) * b_f.transpose();
    let gap = (&p_with - &p_without - &expected).amax();
    println!(
        "|P_with - P_without - B_f S B_f'| = {gap:.2e}, |B_f S B_f'| = {:.2e}",
        expected.amax()
    );
    assert!(expected.amax() > 1e-4, "{}", expected.amax());
    assert!(gap < 1e-12 * expected.amax().max(1.0), "{gap}");
    // The ball's force moves the ball's rate; the load's swings the cables.
    assert!(b_f[(0, 1)].abs() > 0.1, "{b_f}");
    assert!(
        b_f[(3, 0)].abs() > 1e-3 && b_f[(4, 0)].abs() > 1e-3,
        "{b_f}"
    );

    for bad in ["[2.0]", "[2.0, -0.1]"] {
        let text = SENSORS.replace(
            "initial_sd = 0.1 ",
            &format!("force_sd = {bad}\ninitial_sd = 0.1 "),
        );
        let (line, _, msg) = located(&text);
        assert_eq!(line, line_of(&text, "force_sd ="), "{msg}");
        assert!(msg.contains("ball_force_x"), "{msg}");
    }
}

/// `campaign::builtin::wind_force_sd` is the RMS drag of the beam and the ball at rest: a
/// seeded Monte Carlo of `1/2 rho Cd A |w| w_x` over the Dryden intensities of the campaign
/// (200 000 draws, stream `estloop-wind-check`) agrees within 3 % (the estimate's relative
/// sd is about 0.4 %).
#[test]
fn wind_force_sd_is_the_rms_drag() {
    let c = colift::campaign::builtin::builtin("hover-uncertain-sensors", 1).unwrap();
    let sc = &c.scenario;
    let derived = colift::campaign::builtin::wind_force_sd(sc)
        .unwrap()
        .unwrap();
    let air = sc.air.as_ref().unwrap();
    let d = air
        .turbulence
        .as_ref()
        .unwrap()
        .model([air.wind_x, air.wind_z])
        .unwrap();
    let mut s = colift::random::Stream::new(1, 0, "estloop-wind-check");
    let n = 200_000;
    let mut sum = 0.0;
    for _ in 0..n {
        let wx = air.wind_x + d.sigma_u * s.normal();
        let wz = d.sigma_w * s.normal();
        let f = (wx * wx + wz * wz).sqrt() * wx;
        sum += f * f;
    }
    let rms = (sum / n as f64).sqrt();
    let drag = sc.drag.as_ref().unwrap();
    for (i, body) in [&drag.beam, &drag.ball].into_iter().enumerate() {
        let mc = 0.5 * air.rho * body.drag_area() * rms;
        println!(
            "force {i}: derived {:.4} N, Monte Carlo {mc:.4} N",
            derived[i]
        );
        assert!(
            (derived[i] / mc - 1.0).abs() < 0.03,
            "{} vs {mc}",
            derived[i]
        );
    }
    assert!((derived[0] - 2.84).abs() < 0.01 && (derived[1] - 0.0417).abs() < 1e-3);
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

/// The consensus filter in the loop (`[estimator] kind = "consensus"`): a filter on every
/// drone fed by the sensors it carries, each drone applying its own input from its own
/// node's estimate.
mod consensus {
    use super::{line_of, located};
    use colift::campaign::{Campaign, RunOptions};
    use colift::scenario::{parse, parse_uncertain, EstimatorKind, Scenario, WorkLimits};
    use colift::sim::{EstimateStep, Observer, Recorder, Step, TrafficWatch};

    /// Two drones on the discrete plant (20 s, Ts = 0.2 s): each drone's altitude, climb
    /// rate and cable angle, a ball camera on drone 2 one sample late losing 5 %; runs `lqr`
    /// and `mpc` reading `kind` (`extra` goes into `[estimator]`).
    fn two(kind: &str, extra: &str) -> String {
        let mut t = format!(
            "name = \"cons\"\nduration = 20.0\nts = 0.2\nplant = \"discrete\"\nseed = 7\n\n\
             [initial]\nx = 0.2\nz1 = 2.5\nz2 = 1.5\n\n[reference]\nz1 = 2.0\nz2 = 2.0\n\n\
             [estimator]\nkind = \"{kind}\"\n{extra}\n"
        );
        for d in 1..=2 {
            for (k, s) in [
                ("altitude", 0.02),
                ("climb_rate", 0.05),
                ("cable_angle", 0.005),
            ] {
                t += &format!("[[sensor]]\nkind = \"{k}\"\ndrone = {d}\nsigma = {s}\n\n");
            }
        }
        t += "[[sensor]]\nkind = \"ball_camera\"\ndrone = 2\nsigma = 0.01\nlatency = 1\ndropout = 0.05\n\n";
        t += "[[runs]]\nlabel = \"lqr\"\ncontroller = { type = \"lqr\" }\n\n";
        t += "[[runs]]\nlabel = \"mpc\"\ncontroller = { type = \"mpc\" }\n";
        t
    }

    /// Every step's state and input, and the traffic.
    #[derive(Default)]
    struct Trace {
        rec: Recorder,
        traffic: TrafficWatch,
        x_hat: Vec<Vec<f64>>,
    }

    impl Observer for Trace {
        fn estimate(&mut self, e: &EstimateStep<'_>) {
            self.traffic.estimate(e);
            self.x_hat.push(e.x_hat.to_vec());
        }
        fn sample(&mut self, s: &Step<'_>) {
            self.rec.sample(s);
        }
    }

    fn run_all(sc: &Scenario) -> Vec<Trace> {
        let mut controllers = sc.controllers().unwrap();
        controllers
            .iter_mut()
            .map(|c| {
                let mut t = Trace::default();
                let run = sc.run_observed(c.as_mut(), &mut [&mut t]).unwrap();
                assert!(run.stopped.is_none(), "{:?}", run.stopped);
                t
            })
            .collect()
    }

    /// Largest `|a - b|` over the steps' states and inputs.
    fn gap(a: &Trace, b: &Trace) -> (f64, f64) {
        assert_eq!(a.rec.samples.len(), b.rec.samples.len());
        let (mut gx, mut gu) = (0.0f64, 0.0f64);
        for (p, q) in a.rec.samples.iter().zip(&b.rec.samples) {
            for (u, v) in p.x.iter().zip(&q.x) {
                gx = gx.max((u - v).abs());
            }
            for (u, v) in p.u.iter().zip(&q.u) {
                gu = gu.max((u - v).abs());
            }
        }
        (gx, gu)
    }

    /// Two drones: the Metropolis weight of the one link is 1/2, so one round averages
    /// exactly and the consensus loop (each drone its own LQR / MPC on its own node) is the
    /// centralized `kalman-tv` loop to round-off; messages: 2 per round per sample, each
    /// `2 n + n (n + 1)` = 130 numbers; the latency's replays send again.
    #[test]
    fn two_drones_one_round_is_the_centralized_loop() {
        let central = run_all(&parse("tv.toml", &two("kalman-tv", "")).unwrap());
        let sc = parse("c.toml", &two("consensus", "rounds = 1")).unwrap();
        assert_eq!(sc.run_estimator(0).unwrap(), EstimatorKind::Consensus);
        let cons = run_all(&sc);
        for (i, label) in ["lqr", "mpc"].iter().enumerate() {
            let (gx, gu) = gap(&central[i], &cons[i]);
            println!(
                "{label}: consensus (1 round) vs kalman-tv: max |dx| {gx:.2e}, max |du| {gu:.2e} N"
            );
            assert!(gx < 1e-8 && gu < 1e-6, "{label}: {gx:e} {gu:e}");
            let t = cons[i].traffic;
            let total = t.total.unwrap();
            let steps = cons[i].rec.samples.len() as u64;
            println!(
                "{label}: {} messages, {} bytes over {steps} steps ({:?} per step)",
                total.messages,
                total.bytes,
                t.per_sample()
            );
            // At least one exchange (2 messages) per sample, at most two (a late camera
            // reading replays the sample it was taken at).
            assert!(total.messages >= 2 * steps && total.messages <= 4 * steps);
            assert_eq!(total.bytes, total.messages * 8 * 130);
            assert!(central[i].traffic.total.is_none());
        }
    }

    /// No messages (`rounds = 0`): node `d` is exactly the time-varying Kalman filter of
    /// drone `d`'s own sensors (the camera is drone 2's), fed the same readings and inputs.
    #[test]
    fn no_messages_is_each_drones_local_filter() {
        let sc = parse("c0.toml", &two("consensus", "rounds = 0")).unwrap();
        let traces = run_all(&sc);
        let lqr = &traces[0];
        assert_eq!(lqr.traffic.total.unwrap().messages, 0);
        let n = sc.layout().n_states();
        let mut cons = sc.run_estimation(0, 0).unwrap().unwrap();
        let local = |d: usize| {
            let mut s = parse("tv.toml", &two("kalman-tv", "")).unwrap();
            s.sensors.retain(|f| f.drone == Some(d as u64));
            s.run_estimation(0, 0).unwrap().unwrap()
        };
        let mut own = [local(1), local(2)];
        let ts = sc.ts;
        let mut worst = 0.0f64;
        let mut apart = 0.0f64;
        for (k, s) in lqr.rec.samples.iter().enumerate() {
            let t = k as f64 * ts;
            let stacked = cons.observe(k, t, &s.x).to_vec();
            assert_eq!(stacked.len(), 2 * n);
            for (d, f) in own.iter_mut().enumerate() {
                let x_d = f.observe(k, t, &s.x);
                for i in 0..n {
                    worst = worst.max((stacked[d * n + i] - x_d[i]).abs());
                }
            }
            for i in 0..n {
                apart = apart.max((stacked[i] - stacked[n + i]).abs());
            }
            cons.command(&s.u);
            for f in &mut own {
                f.command(&s.u);
            }
        }
        println!("rounds = 0: nodes vs local filters {worst:.2e}; nodes apart {apart:.2e}");
        assert!(worst < 1e-9, "{worst:e}");
        assert!(
            apart > 1e-4,
            "the two drones' own filters differ: {apart:e}"
        );
    }

    /// Three drones in a line (the exact plant, design on its linearization): drone 1 its
    /// altitude and cable angle, drone 2 its climb rate and the camera it carries, drone 3
    /// its altitude and cable angle; the LQR loop on the consensus filter approaches the
    /// loop on the centralized `kalman-tv` as the rounds grow (inputs within 1e-6 N at 50
    /// rounds); 4 messages per round per sample.
    #[test]
    fn three_drones_approach_the_centralized_loop_as_rounds_grow() {
        let base = include_str!("../../examples/three-drones.toml")
            .replace("duration = 20.0", "duration = 10.0\nts = 0.2\nseed = 3");
        let i = base.find("[[runs]]").unwrap();
        let runs =
            "[[runs]]\nlabel = \"lqr\"\ncontroller = { type = \"lqr\", q = 1.0, r = 0.004 }\n";
        let sensors = "[[sensor]]\nkind = \"altitude\"\ndrone = 1\nsigma = 0.01\n\n\
            [[sensor]]\nkind = \"cable_angle\"\ndrone = 1\nsigma = 0.005\n\n\
            [[sensor]]\nkind = \"climb_rate\"\ndrone = 2\nsigma = 0.02\n\n\
            [[sensor]]\nkind = \"ball_camera\"\ndrone = 2\nsigma = 0.01\n\n\
            [[sensor]]\nkind = \"altitude\"\ndrone = 3\nsigma = 0.01\n\n\
            [[sensor]]\nkind = \"cable_angle\"\ndrone = 3\nsigma = 0.005\n\n";
        let text = |est: &str| format!("{}[estimator]\n{est}\n\n{sensors}{runs}", &base[..i]);
        let central = &run_all(&parse("tv.toml", &text("kind = \"kalman-tv\"")).unwrap())[0];
        let steps = central.rec.samples.len() as u64;
        let mut gaps = vec![];
        for rounds in [1u64, 5, 20, 50] {
            let sc = parse(
                "c.toml",
                &text(&format!("kind = \"consensus\"\nrounds = {rounds}")),
            )
            .unwrap();
            let t = &run_all(&sc)[0];
            let (gx, gu) = gap(central, t);
            let total = t.traffic.total.unwrap();
            println!(
                "3 drones, {rounds:>2} rounds: max |dx| {gx:.2e}, max |du| {gu:.2e} N; {} messages, {} bytes ({} per sample)",
                total.messages,
                total.bytes,
                total.bytes / steps
            );
            assert_eq!(total.messages, 4 * rounds * steps);
            gaps.push(gu);
        }
        for w in gaps.windows(2) {
            assert!(w[1] <= w[0] * 1.05, "{gaps:?}");
        }
        assert!(gaps[3] < 1e-6 && gaps[3] < 1e-3 * gaps[0], "{gaps:?}");
    }

    /// With no messages a drone whose own sensors are not detectable is refused, located at
    /// `rounds`, naming the drone and the directions; with messages the same sensors run.
    #[test]
    fn an_undetectable_drone_without_messages_is_refused() {
        let text = two("consensus", "rounds = 0")
            .replace(
                "[[sensor]]\nkind = \"altitude\"\ndrone = 1\nsigma = 0.02\n\n",
                "",
            )
            .replace(
                "[[sensor]]\nkind = \"cable_angle\"\ndrone = 1\nsigma = 0.005\n\n",
                "",
            );
        let (line, _, message) = located(&text);
        println!("{message}");
        assert_eq!(line, line_of(&text, "rounds = 0"), "{message}");
        assert!(message.contains("drone 1"), "{message}");
        assert!(message.contains("z1"), "the directions named: {message}");
        parse("ok.toml", &text.replace("rounds = 0", "rounds = 1")).unwrap();
    }

    /// Bad consensus keys are errors at their `file:line:column`.
    #[test]
    fn bad_consensus_keys_are_located() {
        for (extra, needle, what) in [
            ("edges = [[1, 3]]", "edges", "distinct drones"),
            ("edges = []\nrounds = 2", "edges", "connected"),
            ("rounds = 20000", "rounds = 20000", "0 to 10000"),
            ("camera_drone = 1", "camera_drone", "carried by drone 2"),
        ] {
            let text = two("consensus", extra);
            let (line, _, message) = located(&text);
            println!("{extra}: {message}");
            assert_eq!(line, line_of(&text, needle), "{extra}: {message}");
            assert!(message.contains(what), "{extra}: {message}");
        }
        // A consensus key without a run reading the consensus filter.
        let text = two("kalman-tv", "rounds = 3");
        let (line, _, message) = located(&text);
        assert_eq!(line, line_of(&text, "rounds = 3"), "{message}");
        assert!(message.contains("consensus"), "{message}");
        // A fixed camera goes to the stated drone's node.
        let fixed = two("consensus", "camera_drone = 2").replace(
            "kind = \"ball_camera\"\ndrone = 2\n",
            "kind = \"ball_camera\"\n",
        );
        parse("fixed.toml", &fixed).unwrap();
        let bad = fixed.replace("camera_drone = 2", "camera_drone = 3");
        let (line, _, message) = located(&bad);
        assert_eq!(line, line_of(&bad, "camera_drone = 3"), "{message}");
    }

    /// A file campaign drawing a mass builds its filters on the nominal parameters: the
    /// estimates of a sample's filter are those of the nominal scenario's to the bit, and
    /// differ from a filter on the drawn plant; the campaign's streams list the sensors'.
    #[test]
    fn file_campaign_filters_are_nominal_and_sensor_streams_listed() {
        let text = two("kalman-tv", "").replace(
            "[initial]\n",
            "[params]\nm_ball = 0.1\nm_beam = { dist = \"uniform\", low = 3.0, high = 5.0 }\n\
             half_length = 1.0\nm_drones = [10.0, 10.0]\ncable = 1.0\ndamping = 0.5\n\
             gravity = 9.81\n\n[initial]\n",
        );
        let (sc, uncertainty) = parse_uncertain("mc.toml", &text, &WorkLimits::default()).unwrap();
        let c = Campaign {
            scenario: sc.clone(),
            uncertainty,
            seed: 5,
        };
        let (plant, draws, ok) = c.plant_of(3);
        ok.unwrap();
        assert_ne!(plant.params, sc.params, "drawn {draws:?}");
        assert_eq!(
            plant.estimator.as_ref().unwrap().model.as_ref(),
            Some(&sc.params)
        );
        let mut drawn_filter = plant.clone();
        drawn_filter.estimator.as_mut().unwrap().model = None;
        let x = |k: usize| -> Vec<f64> { (0..10).map(|i| 0.01 * (i + k) as f64).collect() };
        let trace = |s: &Scenario| {
            let mut e = s.run_estimation(0, 3).unwrap().unwrap();
            let mut out = vec![];
            for k in 0..20 {
                out.push(e.observe(k, 0.2 * k as f64, &x(k)).to_vec());
                e.command(&[0.5, -0.5]);
            }
            out
        };
        // The nominal scenario with the campaign's seed (the sensor streams' seed).
        let mut nominal = sc.clone();
        nominal.seed = plant.seed;
        assert_eq!(trace(&plant), trace(&nominal));
        assert_ne!(trace(&drawn_filter), trace(&nominal));
        // One sample runs.
        let r = c.collect(0..1, &RunOptions::default()).unwrap();
        assert_eq!(r[0].rows.len(), 2);
        let streams = c.streams();
        println!("{streams:?}");
        for s in [
            "params",
            "sensor-noise-altitude1",
            "sensor-noise-ball_camera",
            "sensor-dropout-ball_camera",
        ] {
            assert!(streams.iter().any(|t| t == s), "{s} in {streams:?}");
        }
        assert!(!streams.iter().any(|t| t == "sensor-dropout-altitude1"));
    }

    /// End to end as a user runs it: `colift simulate` of a consensus scenario prints each
    /// run's messages and bytes per sample (two drones, 3 rounds: 6 messages per sample and
    /// the late camera's replays), and `colift montecarlo` runs it as a file campaign.
    #[test]
    fn simulate_and_montecarlo_run_the_consensus_filter() {
        let dir = tempfile::tempdir().unwrap();
        let text = two("consensus", "rounds = 3").replace("duration = 20.0", "duration = 4.0");
        let text = text.replace(
            "[initial]\nx = 0.2\n",
            "[initial]\nx = { dist = \"uniform\", low = 0.1, high = 0.3 }\n",
        );
        let path = dir.path().join("cons.toml");
        std::fs::write(&path, &text).unwrap();
        let out = dir.path().join("out");
        let o = super::colift(&[
            "simulate",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        println!("{stdout}");
        for run in ["lqr", "mpc"] {
            let line = stdout
                .lines()
                .find(|l| l.starts_with(&format!("consensus ({run}):")))
                .unwrap_or_else(|| panic!("no consensus line for {run}: {stdout}"));
            let m: f64 = line.split_whitespace().nth(2).unwrap().parse().unwrap();
            assert!((6.0..=12.0).contains(&m), "{line}");
        }
        let mc = dir.path().join("mc");
        let o = super::colift(&[
            "montecarlo",
            path.to_str().unwrap(),
            "--samples",
            "3",
            "--jobs",
            "2",
            "--out",
            mc.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let report = std::fs::read_to_string(mc.join("REPORT.md")).unwrap();
        assert!(
            report.contains("| lqr |") && report.contains("| mpc |"),
            "{report}"
        );
    }

    /// `hover-uncertain-sensors`: eight runs (MPC and saturated LQR x true state,
    /// kalman-tv, EKF, consensus), no fig5 events, a feasible start; filters nominal.
    #[test]
    fn hover_campaign_is_built_in() {
        let c = colift::campaign::builtin::builtin("hover-uncertain-sensors", 1).unwrap();
        let sc = &c.scenario;
        let labels: Vec<&str> = sc.runs.iter().map(|r| r.label.as_str()).collect();
        assert_eq!(
            labels,
            [
                "mpc-true-state",
                "mpc-kalman-tv",
                "mpc-ekf",
                "mpc-consensus",
                "lqr-sat-true-state",
                "lqr-sat-kalman-tv",
                "lqr-sat-ekf",
                "lqr-sat-consensus"
            ]
        );
        assert_eq!(sc.run_estimator(3).unwrap(), EstimatorKind::Consensus);
        assert_eq!(sc.x0[5], 0.25);
        assert_eq!(sc.events.len(), 3);
        assert!(colift::campaign::builtin::names().contains(&sc.name));
        assert_eq!(
            sc.estimator.as_ref().unwrap().model.as_ref(),
            Some(&sc.params)
        );
        let streams = c.streams();
        assert!(
            streams.iter().any(|s| s == "sensor-noise-tension1"),
            "{streams:?}"
        );
        sc.controllers().unwrap();
    }
}

/// Why the filters lose the ball in `hover-uncertain-sensors` (issue 13): one or two of the
/// campaign's samples with everything, then one factor removed at a time, printing per run
/// the first crossing, the worst estimation error of each state over the first 3 s and
/// the mean NEES over those samples (`cargo test --test it estloop::ablation --
/// --ignored --nocapture`; a probe, it prints and asserts nothing).
mod ablation {
    use colift::campaign::Campaign;
    use colift::estimate::nees_on_range;
    use colift::scenario::Scenario;
    use colift::sim::{EstimateStep, Observer, Step};

    /// True states, estimates and covariances of the first samples.
    #[derive(Default)]
    pub(super) struct Trace {
        pub x: Vec<Vec<f64>>,
        pub x_hat: Vec<Vec<f64>>,
        pub p: Vec<nalgebra::DMatrix<f64>>,
    }

    impl Observer for Trace {
        fn estimate(&mut self, e: &EstimateStep<'_>) {
            self.x_hat.push(e.x_hat.to_vec());
            self.p.push(e.covariance.clone());
        }
        fn sample(&mut self, s: &Step<'_>) {
            self.x.push(s.x[..10].to_vec());
        }
    }

    /// The plant of sample `i` (`nominal`: the campaign's nominal parameters instead of the
    /// draw), as [`Campaign::plant_of`] makes it.
    pub(super) fn plant(c: &Campaign, i: u64, nominal: bool) -> Scenario {
        if nominal {
            let mut p = c.scenario.clone();
            p.seed = c.seed;
            if let Some(air) = &mut p.air {
                air.seed = c.seed;
                air.sample = i;
            }
            p
        } else {
            let (p, _, ok) = c.plant_of(i);
            ok.unwrap();
            p
        }
    }

    type Change = fn(&mut Scenario);

    fn variants() -> Vec<(&'static str, bool, Change)> {
        vec![
            ("everything", false, |_| {}),
            ("nominal plant", true, |_| {}),
            ("no wind (turbulence kept)", false, |s| {
                s.air.as_mut().unwrap().wind_x = 0.0
            }),
            ("no turbulence", false, |s| {
                s.air.as_mut().unwrap().turbulence = None
            }),
            ("no air at all", false, |s| s.air = None),
            ("no lift lag", false, |s| s.actuator.clear()),
            ("sensor noise / 1000", false, |s| {
                for m in &mut s.sensors {
                    m.sigma *= 1e-3;
                }
            }),
            ("camera on time, none lost", false, |s| {
                for m in &mut s.sensors {
                    m.latency = 0;
                    m.dropout = 0.0;
                }
            }),
            ("nominal, no air", true, |s| s.air = None),
            ("nominal, no air, no lag, ideal camera", true, |s| {
                s.air = None;
                s.actuator.clear();
                for m in &mut s.sensors {
                    m.latency = 0;
                    m.dropout = 0.0;
                }
            }),
        ]
    }

    /// Runs every run of `plant` (controllers designed on `design`) for `duration` s and
    /// prints one line per run.
    pub(super) fn report(design: &Scenario, plant: &Scenario, sample: u64, skip_consensus: bool) {
        let names = plant.layout().state_names();
        let mut controllers = design.controllers().unwrap();
        for (run, c) in controllers.iter_mut().enumerate() {
            let label = design.runs[run].label.clone();
            if skip_consensus && label.contains("consensus") {
                continue;
            }
            let mut trace = Trace::default();
            let r = plant.run_sample(c.as_mut(), &mut [&mut trace], sample);
            let r = match r {
                Ok(r) => r,
                Err(e) => {
                    println!("  {label:<24} not run: {e}");
                    continue;
                }
            };
            let first = r
                .crossings
                .first()
                .map_or("none".to_string(), |c| format!("{:.2}", c.t));
            let mut line = format!("  {label:<24} first crossing {first:>5}");
            if !trace.x_hat.is_empty() {
                let upto = trace.x_hat.len().min(16);
                let mut worst = vec![0.0f64; 10];
                let (mut nees, mut dof) = (0.0, 0);
                for k in 0..upto {
                    for (i, w) in worst.iter_mut().enumerate() {
                        *w = w.max((trace.x[k][i] - trace.x_hat[k][i]).abs());
                    }
                    if k > 0 {
                        let (v, d) =
                            nees_on_range(&trace.x[k], &trace.x_hat[k], &trace.p[k], 1e-12)
                                .unwrap();
                        nees += v;
                        dof = d;
                    }
                }
                line += &format!(
                    "  NEES/dof {:>8.1} ({dof} dof)  worst error to 3 s:",
                    nees / (upto - 1) as f64 / dof as f64
                );
                for (i, w) in worst.iter().enumerate() {
                    line += &format!(" {}={w:.3}", names[i]);
                }
            }
            if let Some(s) = &r.stopped {
                line += &format!("  stopped: {s}");
            }
            println!("{line}");
        }
    }

    #[test]
    #[ignore = "a probe: prints the ablation of hover-uncertain-sensors (about a minute)"]
    fn hover_filters() {
        let c = colift::campaign::builtin::builtin("hover-uncertain-sensors", 1).unwrap();
        let duration = std::env::var("ABLATION_DURATION")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(4.0);
        // ABLATION_CONSENSUS=r: the consensus runs too, with r rounds.
        let rounds: Option<u64> = std::env::var("ABLATION_CONSENSUS")
            .ok()
            .and_then(|v| v.parse().ok());
        let mut c = c;
        if let Some(r) = rounds {
            c.scenario.estimator.as_mut().unwrap().rounds = Some(r);
        }
        let samples: Vec<u64> = std::env::var("ABLATION_SAMPLES")
            .ok()
            .map(|v| v.split(',').filter_map(|s| s.parse().ok()).collect())
            .unwrap_or(vec![0, 1]);
        for i in samples {
            for (name, nominal, change) in variants() {
                let mut plant = plant(&c, i, nominal);
                change(&mut plant);
                plant.duration = duration;
                println!("sample {i}, {name}:");
                report(&c.scenario, &plant, i, rounds.is_none());
            }
        }
    }

    /// Falls per run of `c` over samples `0..n` (two jobs), printed under `title`.
    pub(super) fn falls(c: &Campaign, n: u64, title: &str) -> Vec<(String, usize)> {
        let options = colift::campaign::RunOptions {
            jobs: 2,
            series_below: 0,
            ..Default::default()
        };
        let results = c.collect(0..n, &options).unwrap();
        let mut out: Vec<(String, usize)> = c
            .scenario
            .runs
            .iter()
            .map(|r| (r.label.clone(), 0))
            .collect();
        let mut line = format!("{title:<44}");
        for (j, (label, count)) in out.iter_mut().enumerate() {
            *count = results
                .iter()
                .filter(|r| r.rows[j].get("fell") == Some(1.0))
                .count();
            let stopped = results.iter().filter(|r| r.rows[j].stop.is_some()).count();
            line += &format!(" {label} {count}/{n}");
            if stopped > 0 {
                line += &format!(" ({stopped} stopped)");
            }
        }
        println!("{line}");
        out
    }

    /// The campaign without its consensus runs (or with only them and the true state).
    pub(super) fn without_consensus(mut c: Campaign) -> Campaign {
        c.scenario.runs.retain(|r| !r.label.contains("consensus"));
        if let Some(e) = &mut c.scenario.estimator {
            e.per_run.retain(|(label, _)| !label.contains("consensus"));
            e.rounds = None;
        }
        c
    }

    /// The process-noise sweep of the filters in `hover-uncertain-sensors`: P(fall) of
    /// every run over `SWEEP_SAMPLES` samples (default 10) for `state_sd` and the air's
    /// drag as force noise (`force_sd`, derived by `campaign::builtin::wind_force_sd`)
    /// (`cargo test --test it estloop::ablation::hover_sweep -- --ignored --nocapture`).
    #[test]
    #[ignore = "a probe: prints P(fall) per tuning (minutes)"]
    fn hover_sweep() {
        let n = std::env::var("SWEEP_SAMPLES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(10);
        let base = without_consensus(
            colift::campaign::builtin::builtin("hover-uncertain-sensors", 1).unwrap(),
        );
        let derived = colift::campaign::builtin::wind_force_sd(&base.scenario)
            .unwrap()
            .unwrap();
        println!("derived force_sd {derived:?}");
        let settings: Vec<(f64, Option<f64>, f64)> = vec![
            (1e-4, None, 1.0),
            (1e-3, None, 1.0),
            (1e-2, None, 1.0),
            (3e-2, None, 1.0),
            (1e-4, Some(0.5), 1.0),
            (1e-4, Some(1.0), 1.0),
            (1e-4, Some(2.0), 1.0),
            (1e-3, Some(1.0), 1.0),
            (1e-4, Some(1.0), 3.0),
        ];
        for (state_sd, scale, lift_sd) in settings {
            let mut c = base.clone();
            let e = c.scenario.estimator.as_mut().unwrap();
            e.state_sd = Some(state_sd);
            e.lift_sd = Some(lift_sd);
            e.force_sd = scale.map(|k| vec![k * derived[0], k * derived[1]]);
            falls(
                &c,
                n,
                &format!("state_sd {state_sd:e}, force x {scale:?}, lift {lift_sd}:"),
            );
        }
    }

    /// The remedy, as a test that can fail: on sample 1 of `hover-uncertain-sensors` (the
    /// LQR reading kalman-tv, the first 3 s) the filter without force noise is far too
    /// confident (mean NEES per degree of freedom above 100: the wind it does not model),
    /// and with the campaign's derived `force_sd` it is consistent (below 3; the chi-square
    /// mean of 10 dof over 15 samples is 1).
    #[test]
    fn the_air_as_force_noise_makes_the_filter_consistent() {
        let c = colift::campaign::builtin::builtin("hover-uncertain-sensors", 1).unwrap();
        assert!(c.scenario.estimator.as_ref().unwrap().force_sd.is_some());
        let nees_per_dof = |force: bool| {
            let mut plant = plant(&c, 1, false);
            plant.duration = 3.0;
            let mut design = c.scenario.clone();
            if !force {
                plant.estimator.as_mut().unwrap().force_sd = None;
                design.estimator.as_mut().unwrap().force_sd = None;
            }
            let run = design
                .runs
                .iter()
                .position(|r| r.label == "lqr-sat-kalman-tv")
                .unwrap();
            let mut controllers = design.controllers().unwrap();
            let mut trace = Trace::default();
            plant
                .run_sample(controllers[run].as_mut(), &mut [&mut trace], 1)
                .unwrap();
            let mut sum = 0.0;
            for k in 1..trace.x_hat.len() {
                sum += nees_on_range(&trace.x[k], &trace.x_hat[k], &trace.p[k], 1e-12)
                    .unwrap()
                    .0
                    / 10.0;
            }
            sum / (trace.x_hat.len() - 1) as f64
        };
        let (without, with) = (nees_per_dof(false), nees_per_dof(true));
        println!("NEES/dof over 3 s: {without:.1} without force noise, {with:.2} with");
        assert!(without > 100.0, "{without}");
        assert!(with < 3.0, "{with}");
    }
}
