//! Imperfect drones and noisy measurements: closed forms of the lag and the rate limit on
//! every plant, the delay as an exact shift, the bias's steady-state offset under LQR,
//! noise statistics with stated confidence, bit-identity when everything is off, and
//! located errors for the scenario sections.

use super::cli::colift;
use colift::control::{dlqr, Controller, StepInfo};
use colift::model::Params;
use colift::scenario::{builtin, parse, LoadError, PlantKind, Scenario, ScenarioFile};
use colift::sim::{
    Actuator, DroneActuator, Held, Observer, Plant, PlantError, Recorder, Sensing, Simulator, Step,
};
use nalgebra::{DMatrix, DVector};
use std::ops::ControlFlow;

/// Commands `u[k] = value(k)` for both drones, whatever the state.
struct OpenLoop<F: FnMut(usize) -> f64> {
    k: usize,
    value: F,
}

impl<F: FnMut(usize) -> f64> Controller for OpenLoop<F> {
    fn label(&self) -> &str {
        "open-loop"
    }
    fn step(&mut self, _x: &[f64], _r: &[f64], u: &mut [f64]) -> StepInfo {
        let v = (self.value)(self.k);
        u.fill(v);
        self.k += 1;
        StepInfo::static_law(false)
    }
    fn reset(&mut self) {
        self.k = 0;
    }
}

fn open_loop<F: FnMut(usize) -> f64>(value: F) -> OpenLoop<F> {
    OpenLoop { k: 0, value }
}

/// The state at the end of every hold (grid times).
#[derive(Default)]
struct Ends(Vec<Vec<f64>>);

impl Observer for Ends {
    fn held(&mut self, held: &Held<'_>) -> ControlFlow<colift::sim::StopReason> {
        self.0.push(held.x.to_vec());
        ControlFlow::Continue(())
    }
}

/// Two drones hanging at rest at 2 m (a configuration of every plant), `duration` s.
fn hover(plant: PlantKind, duration: f64, actuator: DroneActuator) -> Scenario {
    let mut sc = builtin("fig3").unwrap();
    sc.plant = plant;
    sc.duration = duration;
    sc.events.clear();
    sc.x0 = sc.x_ref.clone();
    sc.actuator = vec![actuator; 2];
    sc
}

/// Vertical acceleration of the hanging team per newton on each drone: all bodies rise
/// together, `2 / M` with `M` the kinetic mass (the study's model counts the beam twice).
fn rise_gain(plant: PlantKind) -> f64 {
    let p = Params::study();
    let m = p.m_drones.iter().sum::<f64>() + p.m_beam + p.m_ball;
    match plant {
        PlantKind::Exact => 2.0 / m,
        _ => 2.0 / (m + p.m_beam),
    }
}

const PLANTS: [PlantKind; 4] = [
    PlantKind::Discrete,
    PlantKind::PaperLinear,
    PlantKind::PaperNonlinear,
    PlantKind::Exact,
];

/// Altitude and climb rate of drone 1 at the end of every hold of a run of `sc` under a
/// constant command `f0` on both drones.
fn rise(sc: &Scenario, f0: f64) -> Vec<(f64, f64, f64)> {
    let mut ends = Ends::default();
    let run = sc
        .run_sample(&mut open_loop(|_| f0), &mut [&mut ends], 0)
        .unwrap();
    assert!(run.stopped.is_none(), "{:?}", run.stopped);
    ends.0
        .iter()
        .enumerate()
        .map(|(k, x)| ((k + 1) as f64 * sc.ts, x[6], x[1]))
        .collect()
}

fn tolerance(plant: PlantKind) -> f64 {
    match plant {
        PlantKind::Discrete | PlantKind::PaperLinear => 1e-11,
        _ => 1e-7,
    }
}

#[test]
fn lag_step_response_is_the_closed_form_on_every_plant() {
    // f(t) = F0 (1 - e^{-t/tau}) on both drones: the team rises with
    // z(t) = z0 + a F0 (t^2/2 - tau t + tau^2 (1 - e^{-t/tau})).
    let (tau, f0) = (0.15, 4.0);
    for plant in PLANTS {
        let lag = DroneActuator {
            tau,
            ..DroneActuator::default()
        };
        let sc = hover(plant, 2.0, lag);
        let a = rise_gain(plant);
        for (t, z, zd) in rise(&sc, f0) {
            let e = (-t / tau).exp();
            let z_exact = 2.0 + a * f0 * (t * t / 2.0 - tau * t + tau * tau * (1.0 - e));
            let zd_exact = a * f0 * (t - tau * (1.0 - e));
            let tol = tolerance(plant);
            assert!(
                (z - z_exact).abs() < tol && (zd - zd_exact).abs() < tol,
                "{plant:?} t = {t}: z {z} vs {z_exact}, z' {zd} vs {zd_exact}"
            );
        }
    }
}

/// `z(t) - z0` under `f(t) = r t` until `t1`, then `F0 - r tau e^{-(t - t1)/tau}` (`tau = 0`:
/// `F0`), per unit of the rise gain.
fn ramp_then_lag(t: f64, r: f64, tau: f64, f0: f64) -> (f64, f64) {
    let t1 = (f0 - r * tau) / r;
    if t <= t1 {
        return (r * t.powi(3) / 6.0, r * t * t / 2.0);
    }
    let s = t - t1;
    let e = if tau > 0.0 { (-s / tau).exp() } else { 0.0 };
    let v = r * t1 * t1 / 2.0 + f0 * s - r * tau * tau * (1.0 - e);
    let z = r * t1.powi(3) / 6.0 + r * t1 * t1 / 2.0 * s + f0 * s * s / 2.0
        - r * tau * tau * (s - tau * (1.0 - e));
    (z, v)
}

#[test]
fn a_rate_limited_lift_ramps_at_the_limit_on_every_plant() {
    // F0 = 5 N at r = 10 N/s: a ramp of slope r until 0.5 s (inside the third hold), then
    // held; with a lag of 0.05 s, the ramp until 0.45 s and the exponential after.
    let (r, f0) = (10.0, 5.0);
    for tau in [0.0, 0.05] {
        for plant in PLANTS {
            let limited = DroneActuator {
                tau,
                rate_limit: r,
                ..DroneActuator::default()
            };
            let sc = hover(plant, 1.6, limited);
            let a = rise_gain(plant);
            for (t, z, zd) in rise(&sc, f0) {
                let (dz, v) = ramp_then_lag(t, r, tau, f0);
                let tol = tolerance(plant);
                assert!(
                    (z - 2.0 - a * dz).abs() < tol && (zd - a * v).abs() < tol,
                    "{plant:?} tau = {tau}, t = {t}: z {z} vs {}, z' {zd} vs {}",
                    2.0 + a * dz,
                    a * v
                );
            }
        }
    }
}

#[test]
fn a_one_sample_delay_shifts_the_applied_input_by_one_sample() {
    // A varying open-loop command through a delay of one sample gives, bit for bit, the run
    // of the same command shifted by one sample (0 first) without delay.
    let g = |k: usize| {
        if k == 0 {
            0.0
        } else {
            3.0 * (0.7 * k as f64).sin()
        }
    };
    for plant in [PlantKind::Discrete, PlantKind::Exact] {
        let delayed = hover(
            plant,
            3.0,
            DroneActuator {
                delay: 1,
                ..DroneActuator::default()
            },
        );
        let mut plain = delayed.clone();
        plain.actuator.clear();
        let mut a = Ends::default();
        let mut b = Ends::default();
        delayed
            .run_sample(&mut open_loop(|k| g(k + 1)), &mut [&mut a], 0)
            .unwrap();
        plain
            .run_sample(&mut open_loop(g), &mut [&mut b], 0)
            .unwrap();
        assert_eq!(a.0, b.0, "{plant:?}");
        // And it is not the undelayed run of the same command.
        let mut c = Ends::default();
        plain
            .run_sample(&mut open_loop(|k| g(k + 1)), &mut [&mut c], 0)
            .unwrap();
        assert_ne!(a.0, c.0);
    }
}

#[test]
fn a_lift_bias_shifts_the_lqr_equilibrium_by_the_closed_form() {
    // x+ = A x + B (-K (x - r) + b): x_ss - r = (I - A + B K)^{-1} B b.
    let bias = [1.5, -0.5];
    let mut sc = hover(PlantKind::Discrete, 300.0, DroneActuator::default());
    sc.actuator = bias
        .iter()
        .map(|&b| DroneActuator {
            bias: b,
            ..DroneActuator::default()
        })
        .collect();
    sc.runs.truncate(1);
    let design = sc.design(sc.ts).unwrap();
    let k = dlqr(
        &design.discrete,
        &DMatrix::identity(10, 10),
        &(DMatrix::identity(2, 2) * 0.004),
    )
    .unwrap()
    .k;
    let (a, b) = (&design.discrete.a, &design.discrete.b);
    let closed = DMatrix::identity(10, 10) - a + b * &k;
    let shift = closed
        .lu()
        .solve(&(b * DVector::from_row_slice(&bias)))
        .unwrap();
    let mut controllers = sc.controllers().unwrap();
    let run = sc.run_sample(controllers[0].as_mut(), &mut [], 0).unwrap();
    for i in 0..10 {
        let got = run.final_state[i] - sc.x_ref[i];
        assert!(
            (got - shift[i]).abs() < 1e-9,
            "state {i}: offset {got} vs closed form {}",
            shift[i]
        );
    }
    assert!(
        shift[6].abs() > 1e-3,
        "the bias moves the altitude: {shift}"
    );
}

/// A plant that holds its state and keeps every input it is given.
struct Sink {
    inputs: Vec<[f64; 2]>,
}

impl Plant for Sink {
    fn label(&self) -> &str {
        "sink"
    }
    fn n_inputs(&self) -> usize {
        2
    }
    fn advance(
        &mut self,
        x: &mut [f64],
        u: &[f64],
        observe: &mut dyn FnMut(f64, &[f64]),
    ) -> Result<(), PlantError> {
        self.inputs.push([u[0], u[1]]);
        observe(0.2, x);
        Ok(())
    }
}

/// Mean and variance of `v`.
fn moments(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    (mean, v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n)
}

/// Within 5 standard errors (a false alarm below 1e-6 per moment): mean `mu`, variance
/// `var` of `n` normal draws.
fn assert_normal(v: &[f64], mu: f64, sd: f64, what: &str) {
    let n = v.len() as f64;
    let (mean, var) = moments(v);
    assert!(
        (mean - mu).abs() < 5.0 * sd / n.sqrt(),
        "{what}: mean {mean} vs {mu}"
    );
    assert!(
        (var - sd * sd).abs() < 5.0 * sd * sd * (2.0 / n).sqrt(),
        "{what}: variance {var} vs {}",
        sd * sd
    );
}

#[test]
fn lift_noise_has_its_mean_and_variance_and_is_seeded() {
    let sc = hover(PlantKind::Discrete, 4000.0, DroneActuator::default());
    let drones = [
        DroneActuator {
            bias: 0.3,
            noise_sd: 0.8,
            ..DroneActuator::default()
        },
        DroneActuator {
            noise_sd: 2.0,
            ..DroneActuator::default()
        },
    ];
    let draw = |seed, sample| {
        let mut plant = Sink { inputs: vec![] };
        let mut c = open_loop(|k| (k % 7) as f64);
        let sim = Simulator::new(&mut plant, &mut c, sc.sim_setup()).unwrap();
        let mut sim = sim
            .with_actuator(Actuator::new(&drones, 0.2, seed, sample).unwrap())
            .unwrap();
        sim.run_with(&mut []);
        plant.inputs
    };
    let inputs = draw(11, 0);
    assert_eq!(inputs.len(), 20_000);
    let err = |j: usize| -> Vec<f64> {
        inputs
            .iter()
            .enumerate()
            .map(|(k, u)| u[j] - (k % 7) as f64)
            .collect()
    };
    assert_normal(&err(0), 0.3, 0.8, "drone 1");
    assert_normal(&err(1), 0.0, 2.0, "drone 2");
    // The drones' noises are independent: correlation within 5 / sqrt(n).
    let (e0, e1) = (err(0), err(1));
    let n = e0.len() as f64;
    let corr = e0.iter().zip(&e1).map(|(a, b)| (a - 0.3) * b).sum::<f64>() / n / (0.8 * 2.0);
    assert!(corr.abs() < 5.0 / n.sqrt(), "correlation {corr}");
    assert_eq!(draw(11, 0), inputs, "the same address, the same draws");
    assert_ne!(draw(11, 1), inputs, "another sample, other draws");
    assert_ne!(draw(12, 0), inputs, "another seed, other draws");
}

/// What the controller read, beside the true state the observers saw.
struct Reads {
    seen: Vec<Vec<f64>>,
}

impl Controller for Reads {
    fn label(&self) -> &str {
        "reads"
    }
    fn step(&mut self, x: &[f64], _r: &[f64], u: &mut [f64]) -> StepInfo {
        self.seen.push(x.to_vec());
        u.fill(0.0);
        StepInfo::static_law(false)
    }
}

#[test]
fn measurement_noise_has_its_sigma_and_the_record_keeps_the_true_state() {
    let mut sc = hover(PlantKind::Discrete, 2000.0, DroneActuator::default());
    sc.actuator.clear();
    let mut sigma = vec![0.0; 10];
    (sigma[5], sigma[6], sigma[1]) = (0.01, 0.05, 0.2);
    sc.measurement = sigma.clone();
    sc.seed = 5;
    let mut reads = Reads { seen: vec![] };
    let mut recorder = Recorder::default();
    sc.run_sample(&mut reads, &mut [&mut recorder], 0).unwrap();
    assert_eq!(reads.seen.len(), 10_000);
    for i in 0..10 {
        let d: Vec<f64> = reads
            .seen
            .iter()
            .zip(&recorder.samples)
            .map(|(y, s)| y[i] - s.x[i])
            .collect();
        if sigma[i] == 0.0 {
            assert!(d.iter().all(|&v| v == 0.0), "state {i} is read exactly");
        } else {
            assert_normal(&d, 0.0, sigma[i], &format!("state {i}"));
        }
    }
    // The recorded state is the plant's, untouched by the noise: the run without it.
    let mut exact = sc.clone();
    exact.measurement.clear();
    let mut plain = Recorder::default();
    exact
        .run_sample(&mut Reads { seen: vec![] }, &mut [&mut plain], 0)
        .unwrap();
    let states = |r: &Recorder| r.samples.iter().map(|s| s.x.clone()).collect::<Vec<_>>();
    assert_eq!(states(&recorder), states(&plain));
    // The streams are the documented ones.
    let s = Sensing::new(&sigma, 5, 0).unwrap();
    assert_eq!(s.stream_name(6), "measurement-noise-z1");
    let mut z1 = colift::random::Stream::new(5, 0, "measurement-noise-z1");
    assert_eq!(reads.seen[0][6], 2.0 + 0.05 * z1.normal());
    assert_eq!(reads.seen[1][6], 2.0 + 0.05 * z1.normal());
}

/// The end-of-hold states of a run of `sc`'s first controller.
fn trajectory(sc: &Scenario, actuator: Option<Actuator>) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let mut controllers = sc.controllers().unwrap();
    let mut plant = sc.build_plant(sc.ts).unwrap();
    let mut ends = Ends::default();
    let mut rec = Recorder::default();
    let mut sim = Simulator::new(plant.as_mut(), controllers[0].as_mut(), sc.sim_setup()).unwrap();
    if let Some(a) = actuator {
        sim = sim.with_actuator(a).unwrap();
    }
    sim.run_with(&mut [&mut ends, &mut rec]);
    (ends.0, rec.samples.iter().map(|s| s.u.clone()).collect())
}

#[test]
fn everything_off_is_bit_identical() {
    for plant in [
        PlantKind::Discrete,
        PlantKind::PaperLinear,
        PlantKind::Exact,
    ] {
        let mut sc = builtin("fig5").unwrap();
        sc.plant = plant;
        sc.duration = 24.0;
        sc.events.retain(|e| e.t < 24.0);
        let plain = trajectory(&sc, None);
        // A perfect actuator put in the loop explicitly: the same bits.
        let ideal = Actuator::new(&[DroneActuator::default(); 2], sc.ts, 9, 3).unwrap();
        assert_eq!(trajectory(&sc, Some(ideal)), plain, "{plant:?}");
        // Sections present with every stage off are no actuator at all.
        let text = ScenarioFile::from_scenario(&sc).to_toml()
            + "\n[actuator]\ntau = 0.0\nbias = 0.0\ndelay = 0\n\n[measurement]\nsigma = { x = 0.0 }\n";
        let parsed = parse("off.toml", &text).unwrap();
        assert!(parsed.actuator.is_empty() && parsed.measurement.is_empty());
        assert_eq!(parsed, sc);
    }
}

#[test]
fn the_sections_round_trip_through_a_file() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/imperfect-drones.toml"),
    )
    .unwrap();
    let sc = parse("imperfect-drones.toml", &text).unwrap();
    assert_eq!(sc.seed, 20261213);
    assert_eq!(sc.actuator.len(), 2);
    assert_eq!(
        sc.actuator[0],
        DroneActuator {
            tau: 0.05,
            rate_limit: 400.0,
            bias: 1.0,
            noise_sd: 0.5,
            delay: 0
        }
    );
    assert_eq!(sc.actuator[1].bias, -1.0);
    assert_eq!(sc.measurement[6], 0.02);
    let shown = ScenarioFile::from_scenario(&sc).to_toml();
    assert!(
        shown.contains("[actuator]") && shown.contains("[measurement"),
        "{shown}"
    );
    assert_eq!(parse("shown.toml", &shown).unwrap(), sc);
}

/// `text` with `from` replaced by `to`, rejected at the line holding `at`, naming `needles`.
fn rejected(text: &str, from: &str, to: &str, at: &str, needles: &[&str]) {
    assert!(text.contains(from), "no {from:?}");
    let bad = text.replacen(from, to, 1);
    let err = parse("bad.toml", &bad).expect_err(to);
    let msg = err.to_string();
    let LoadError::Invalid { line, column, .. } = &err else {
        panic!("not located: {msg}")
    };
    assert!(
        msg.starts_with(&format!("bad.toml:{line}:{column}: ")),
        "{msg}"
    );
    let line_text = bad.lines().nth(line - 1).unwrap();
    assert!(
        line_text.contains(at),
        "{msg}: line {line} is {line_text:?}"
    );
    for n in needles {
        assert!(msg.contains(n), "{msg} does not say {n:?}");
    }
}

#[test]
fn bad_actuator_and_measurement_keys_are_located() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/imperfect-drones.toml"),
    )
    .unwrap();
    let cases: &[(&str, &str, &str, &[&str])] = &[
        (
            "tau = 0.05",
            "tau = -0.05",
            "tau = -0.05",
            &["actuator.tau", "0 (no lag) to 100"],
        ),
        ("tau = 0.05", "tua = 0.05", "tua", &["unknown field", "tau"]),
        (
            "rate_limit = 400.0",
            "rate_limit = 0.0",
            "rate_limit",
            &["actuator.rate_limit", "> 0"],
        ),
        (
            "bias = [1.0, -1.0]",
            "bias = [1.0, -1.0, 2.0]",
            "bias",
            &["actuator.bias", "a list of 2"],
        ),
        (
            "noise_sd = 0.5",
            "noise_sd = -0.5",
            "noise_sd",
            &["actuator.noise_sd", ">= 0"],
        ),
        (
            "noise_sd = 0.5",
            "noise_sd = \"loud\"",
            "noise_sd",
            &["a number (every drone)"],
        ),
        (
            "delay = 0",
            "delay = 500",
            "delay",
            &["actuator.delay", "0 to 100"],
        ),
        (
            "delay = 0",
            "delay = -1",
            "delay",
            &["whole number of samples"],
        ),
        (
            "x = 0.01,",
            "q = 0.01,",
            "sigma",
            &["measurement.sigma.q", "a state name"],
        ),
        (
            "z1 = 0.02, z2",
            "z1 = -0.02, z2",
            "sigma",
            &["measurement.sigma.z1", ">= 0"],
        ),
        ("seed = 20261213", "seed = -3", "seed", &["seed"]),
        (
            "[measurement]",
            "[measurement]\nseed = 4",
            "seed = 4",
            &["unknown field"],
        ),
    ];
    for (from, to, at, needles) in cases {
        rejected(&text, from, to, at, needles);
    }
    // The command line: exit 2 with file:line:column.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("bad.toml");
    std::fs::write(&file, text.replacen("tau = 0.05", "tau = -0.05", 1)).unwrap();
    let o = colift(&[
        "simulate",
        file.to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    let line = text.lines().position(|l| l.starts_with("tau = ")).unwrap() + 1;
    assert!(err.contains(&format!("bad.toml:{line}:")), "{err}");
    assert!(err.contains("actuator.tau"), "{err}");
}

#[test]
fn the_example_simulates_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/imperfect-drones.toml");
    let o = colift(&[
        "simulate",
        path.to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(dir.path().join("imperfect-drones/mpc.csv")).unwrap();
    assert!(csv.lines().count() > 2);
    let summary =
        std::fs::read_to_string(dir.path().join("imperfect-drones/summary.json")).unwrap();
    assert!(summary.contains("\"actuator\"") && summary.contains("\"seed\": 20261213"));
}

/// Observers see the true state; the measured one is what the controller read.
#[test]
fn steps_carry_the_true_state() {
    struct First(Option<Vec<f64>>);
    impl Observer for First {
        fn sample(&mut self, step: &Step<'_>) {
            self.0.get_or_insert_with(|| step.x.to_vec());
        }
    }
    let mut sc = hover(PlantKind::Discrete, 1.0, DroneActuator::default());
    sc.actuator.clear();
    sc.measurement = vec![0.1; 10];
    let mut first = First(None);
    let mut reads = Reads { seen: vec![] };
    sc.run_sample(&mut reads, &mut [&mut first], 0).unwrap();
    assert_eq!(first.0.unwrap(), sc.x0);
    assert_ne!(reads.seen[0], sc.x0);
}
