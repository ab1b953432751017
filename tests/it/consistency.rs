//! Filter consistency in the closed loop: NEES and NIS over seeded Monte Carlo campaigns
//! (`colift::estimate::Consistency`).

use colift::estimate::{Consistency, SampleConsistency};
use colift::scenario::parse;

/// A scenario on `plant` whose process noise is exactly the filter's: white lift noise of
/// `noise` N per drone held over each sample (`[actuator] noise_sd`), which on the
/// discrete plant is `w = B n`; the filter's `Q_w = B diag(lift_sd^2) B' + state_sd^2 I`.
/// Multi-rate and lossy sensors; `latency` samples on the camera.
fn scenario(plant: &str, latency: u64, estimator: &str) -> String {
    format!(
        r#"name = "nees"
duration = 44.0
plant = "{plant}"
seed = 5
[initial]
z1 = 2.0
z2 = 2.0
[reference]
z1 = 2.0
z2 = 2.0
[actuator]
noise_sd = 1.0
[estimator]
{estimator}
[[sensor]]
kind = "altitude"
drone = 1
sigma = 0.02
dropout = 0.1
[[sensor]]
kind = "altitude"
drone = 2
sigma = 0.02
[[sensor]]
kind = "climb_rate"
drone = 1
sigma = 0.05
rate = 2.5
[[sensor]]
kind = "cable_angle"
drone = 1
sigma = 0.005
[[sensor]]
kind = "cable_angle"
drone = 2
sigma = 0.005
[[sensor]]
kind = "ball_camera"
sigma = 0.01
rate = 2.5
latency = {latency}
dropout = 0.2
[[runs]]
label = "lqr"
controller = {{ type = "lqr" }}
"#
    )
}

/// The estimator of the earlier campaign (sessions 4, 5): `Q_w = B B' + (1e-6)^2 I`.
const EARLIER: &str = "kind = \"kalman-tv\"\nlift_sd = 1.0\nstate_sd = 1e-6\ninitial_sd = 0.01";

/// The campaign of `runs` samples of `text` seen by `Consistency` at the samples `at`;
/// with `drawn`, each run's true initial state is the filter's `x0` plus an error drawn
/// from `P0 = initial_sd^2 I` (events at t = 0 overwrite every state; stream
/// `consistency-initial` at `(seed, sample)`), so the filter's prior is the truth's law.
fn campaign_with(text: &str, at: &[usize], runs: u64, drawn: bool) -> Vec<SampleConsistency> {
    use colift::sim::{Event, EventAction};
    let sc = parse("nees.toml", text).unwrap();
    let sd = sc.estimator.as_ref().and_then(|e| e.initial_sd).unwrap();
    let mut ctl = sc.controllers().unwrap().remove(0);
    let mut c = Consistency::at(at, 10);
    for i in 0..runs {
        let mut run_sc = sc.clone();
        if drawn {
            let mut s = colift::random::Stream::new(sc.seed, i, "consistency-initial");
            run_sc.events = (0..10)
                .map(|index| Event {
                    t: 0.0,
                    action: EventAction::SetState {
                        index,
                        value: sc.x0[index] + sd * s.normal(),
                    },
                })
                .chain(sc.events.iter().cloned())
                .collect();
        }
        let run = run_sc.run_sample(ctl.as_mut(), &mut [&mut c], i).unwrap();
        assert!(run.stopped.is_none());
    }
    assert_eq!(c.failed(), 0);
    c.report()
}

fn campaign(text: &str, at: &[usize], runs: u64) -> Vec<SampleConsistency> {
    campaign_with(text, at, runs, false)
}

/// The filter of the truth's law: `Q_w = B B'` exactly (`state_sd = 0`), and with
/// `campaign_with(.., drawn = true)` the initial error drawn from `P0`.
const EXACT_MODEL: &str = "kind = \"kalman-tv\"\nlift_sd = 1.0\nstate_sd = 0.0\ninitial_sd = 0.01";

/// The samples tested: 10 s, 20 s and 40 s into the run (`Ts = 0.2 s`).
const AT: [usize; 3] = [50, 100, 200];
/// Runs per campaign.
const RUNS: u64 = 400;
/// The linear test's checks: NEES and NIS at 3 samples, 2 latencies.
const CHECKS: usize = 12;
/// Each check's confidence: all 12 hold together with probability at least 0.95
/// (Bonferroni); a single check at 95 % would fail one of 12 with probability 0.46.
const EACH: f64 = 1.0 - 0.05 / CHECKS as f64;

fn show(what: &str, report: &[SampleConsistency]) {
    for r in report {
        println!("{what}: {r}");
        if let (Some(a), Some(b)) = (r.nees.filter(|m| m.count == RUNS as usize), r.nis) {
            let (x, y) = a.bounds_at(EACH);
            let (u, v) = b.bounds_at(EACH);
            println!(
                "    at {:.2} %: NEES bounds [{x:.3}, {y:.3}], NIS bounds [{u:.3}, {v:.3}]",
                100.0 * EACH
            );
        }
    }
}

/// Bar-Shalom's test at k = 50, 100 and 200 over R = 400 seeded runs of the discrete plant
/// whose law is the filter's: process noise `w = B n`, `n ~ N(0, I)` N (the lift noise),
/// `Q_w = B B'`; the initial error drawn from `P0 = 0.01^2 I`; multi-rate and lossy
/// sensors, the camera without and with 2 samples of latency; the LQR reads the estimate.
/// The summed NEES is `chi2(R n)`, `n = 10` (4000 degrees of freedom), the summed NIS
/// `chi2(rows)`; each mean inside its two-sided interval at `1 - 0.05 / 12` (the 12 checks
/// together at 95 %, Bonferroni; the 95 % bounds of each are printed beside).
///
/// The earlier campaign (`state_sd = 1e-6`, zero initial error) was not of the filter's law:
/// the symmetric cable swing `phi1 + phi2` (and its rate) is uncontrollable from the lifts
/// (`colift model`: PBH), so in the truth it stays exactly 0, while the filter gives it the
/// variance of `P0` decaying and `state_sd^2` per sample. Its two degrees of freedom then
/// contribute 1.47 to the expected NEES at k = 100 and 0.002 at k = 200 (the covariance
/// recursion of that decoupled pair), an expected mean NEES of 9.47 and 8.0: the 9.37 and
/// 7.45 measured. Kept as a test that the explanation holds (below the bound at k = 200).
#[test]
fn nees_and_nis_are_inside_their_chi_square_bounds_on_the_linear_plant() {
    for latency in [0, 2] {
        let report = campaign_with(&scenario("discrete", latency, EXACT_MODEL), &AT, RUNS, true);
        show(&format!("latency {latency}"), &report);
        for r in &report {
            assert_eq!(r.runs, RUNS as usize);
            let (nees, nis) = (r.nees.unwrap(), r.nis.unwrap());
            assert_eq!(nees.dof, 10 * RUNS as usize);
            assert!(
                nees.inside_at(EACH),
                "latency {latency}, k = {}: NEES {nees}",
                r.k
            );
            assert!(
                nis.inside_at(EACH),
                "latency {latency}, k = {}: NIS {nis}",
                r.k
            );
        }
    }
    let before = campaign(&scenario("discrete", 0, EARLIER), &AT, RUNS);
    show("state_sd = 1e-6, zero initial error", &before);
    let late = before[2].nees.unwrap();
    assert!(late.mean < late.bounds_at(EACH).0, "k = 200: {late}");
}

/// The test can fail: a filter whose process noise is 10 times the truth's
/// (`lift_sd = sqrt 10`) is conservative: its mean NEES below the lower bound of the test
/// above at every k.
#[test]
fn a_filter_with_ten_times_the_process_noise_fails_the_nees_test() {
    let tuned = EXACT_MODEL.replace("lift_sd = 1.0", "lift_sd = 3.1622776601683795");
    let report = campaign_with(&scenario("discrete", 0, &tuned), &AT, RUNS, true);
    show("Q x 10", &report);
    for r in &report {
        let nees = r.nees.unwrap();
        assert!(
            nees.mean < nees.bounds_at(EACH).0,
            "k = {}: NEES {nees}",
            r.k
        );
    }
}

/// The EKF on the exact plant through the library API (`ExtendedKalman`, `Filter`): white
/// lift noise of 1 N per drone per sample on the plant (stream `consistency-lift`), the
/// filter's `Q_w = B B' + 1e-12 I` with `B` of the model linearized at rest, every sensor at
/// every sample (stream `consistency-measurement`), an LQR on the estimate. Returns, per
/// sample of `at`: the summed NEES on the covariance's range, its degrees of freedom, the
/// summed NIS and its rows.
fn ekf_on_the_exact_plant(at: &[usize], runs: u64) -> Vec<(usize, f64, usize, f64, usize)> {
    use colift::control::dlqr;
    use colift::estimate::{nees_on_range, ExtendedKalman, Filter, Measured, Sensor, SensorSet};
    use colift::lti::c2d;
    use colift::model::{Ball, Multibody, Params, Variant};
    use colift::random::Stream;
    use colift::sim::{MultibodyPlant, Plant, MULTIBODY_TOLERANCES};
    use nalgebra::DMatrix;
    const TS: f64 = 0.2;
    let model = Multibody::new(&Params::study(), Variant::Exact, Ball::Sliding).unwrap();
    let d = c2d(&model.linearize().unwrap().full, TS).unwrap();
    let lqr = dlqr(
        &d,
        &DMatrix::identity(10, 10),
        &(DMatrix::identity(2, 2) * 0.004),
    )
    .unwrap();
    let m = |sensor, sigma| Measured { sensor, sigma };
    let set = SensorSet::new(
        2,
        vec![
            m(Sensor::Altitude { drone: 1 }, 0.02),
            m(Sensor::Altitude { drone: 2 }, 0.02),
            m(Sensor::ClimbRate { drone: 1 }, 0.05),
            m(Sensor::CableAngle { drone: 1 }, 0.005),
            m(Sensor::CableAngle { drone: 2 }, 0.005),
            m(Sensor::BallCamera, 0.01),
        ],
    )
    .unwrap();
    let c = set.c();
    let sigma: Vec<f64> = set.sensors().iter().map(|s| s.sigma).collect();
    let q_w = &d.b * d.b.transpose() + DMatrix::identity(10, 10) * 1e-12;
    let p0 = DMatrix::identity(10, 10) * 1e-4;
    let last = *at.iter().max().unwrap();
    let mut out: Vec<(usize, f64, usize, f64, usize)> =
        at.iter().map(|&k| (k, 0.0, 0, 0.0, 0)).collect();
    for run in 0..runs {
        let mut plant = MultibodyPlant::new("exact", model.clone(), TS, MULTIBODY_TOLERANCES);
        let mut x = vec![0.0; 10];
        plant.prepare(&mut x, true).unwrap();
        let mut ekf = ExtendedKalman::new(model.clone(), TS, &set, &[], &q_w, &x, &p0).unwrap();
        let mut lift = Stream::new(20261213, run, "consistency-lift");
        let mut noise = Stream::new(20261213, run, "consistency-measurement");
        let (mut u, mut held) = (vec![0.0; 2], vec![0.0; 2]);
        for k in 0..=last {
            let y: Vec<f64> = (0..set.len())
                .map(|i| (0..10).map(|j| c[(i, j)] * x[j]).sum::<f64>() + sigma[i] * noise.normal())
                .collect();
            let info = ekf.measurement_update(&y, &vec![true; set.len()]);
            if let Some(o) = out.iter_mut().find(|o| o.0 == k) {
                let (v, dof) = nees_on_range(&x, ekf.estimate(), ekf.covariance(), 1e-9).unwrap();
                o.1 += v;
                o.2 += dof;
                o.3 += info.nis;
                o.4 += info.rows_used;
            }
            let xh = ekf.estimate().to_vec();
            for i in 0..2 {
                u[i] = -(0..10).map(|j| lqr.k[(i, j)] * xh[j]).sum::<f64>();
                held[i] = u[i] + lift.normal();
            }
            plant.advance(&mut x, &held, &mut |_, _| {}).unwrap();
            ekf.time_update(&u).unwrap();
        }
    }
    out
}

/// Reported, not bounded (the exact plant is nonlinear): the time-varying filter of the
/// study's linear model in the loop of the exact plant (the campaign of the linear test, 20
/// runs), and the EKF on the exact model (20 runs).
#[test]
fn nees_and_nis_are_reported_on_the_exact_plant() {
    let at = AT;
    for (what, est) in [
        ("state_sd = 0", EXACT_MODEL.to_string()),
        (
            "state_sd = 1e-4",
            EXACT_MODEL.replace("state_sd = 0.0", "state_sd = 1e-4"),
        ),
    ] {
        let report = campaign(&scenario("exact", 0, &est), &at, 20);
        show(&format!("exact plant, kalman-tv, {what}"), &report);
        for r in &report {
            assert!(r.nees.is_some_and(|m| m.mean.is_finite()));
        }
    }
    for (k, nees, dof, nis, rows) in ekf_on_the_exact_plant(&at, 20) {
        let nees_m = colift::estimate::ChiSquareMean::of(nees, dof, 20).unwrap();
        let nis_m = colift::estimate::ChiSquareMean::of(nis, rows, rows).unwrap();
        println!(
            "exact plant, ekf: k = {k}, 20 runs: mean NEES {nees_m} ({} dof per run); mean NIS per row {nis_m} ({rows} rows)",
            dof / 20
        );
        assert!(nees.is_finite() && nis.is_finite());
    }
}

/// `simulate` draws, for every run with an estimator, its true and estimated states with
/// the 95 % band (`figures/<run>-estimates.png` and `.svg`), and none without one.
#[test]
fn simulate_writes_the_estimate_figure_only_with_an_estimator() {
    let dir = tempfile::tempdir().unwrap();
    let with = scenario("discrete", 2, EXACT_MODEL).replace("duration = 44.0", "duration = 6.0");
    let a = with.find("[estimator]").unwrap();
    let b = with.find("[[sensor]]").unwrap();
    let without = format!("{}{}", &with[..a], &with[b..]);
    for (name, text, expected) in [("with", &with, true), ("without", &without, false)] {
        let path = dir.path().join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        let out = dir.path().join(name);
        let o = super::cli::colift(&[
            "simulate",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let figures = out.join("nees/figures");
        assert!(figures.join("nees.png").is_file());
        for ext in ["png", "svg"] {
            let f = figures.join(format!("lqr-estimates.{ext}"));
            assert_eq!(f.is_file(), expected, "{name}: {}", f.display());
        }
        if expected {
            let png = std::fs::read(figures.join("lqr-estimates.png")).unwrap();
            assert!(png.starts_with(b"\x89PNG") && png.len() > 10_000);
            let svg = std::fs::read_to_string(figures.join("lqr-estimates.svg")).unwrap();
            assert!(svg.contains("<svg"));
        }
    }
}
