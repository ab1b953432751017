//! Air: the Dryden generator against its spectrum and variance, drag against its formula
//! and statics, cable tensions against the lever rule and a pushing case, and the `[air]`
//! and `[drag]` sections of a scenario file (located errors, written back, run end to end).

use super::cli::colift;
use colift::air::{
    drag, dryden::FOOT, BodyDrag, Dryden, DrydenGenerator, Gust, Intensity, TeamDrag, WindField,
    WindSpec,
};
use colift::control::{Controller, StepInfo};
use colift::model::{Ball, Multibody, Params, Variant};
use colift::random::Stream;
use colift::scenario::{parse, ScenarioFile};
use colift::sim::{
    BallBound, MultibodyPlant, Setup, Simulator, TensionWatch, MULTIBODY_TOLERANCES,
};
use std::f64::consts::PI;

// ---------------------------------------------------------------- turbulence

/// In-place radix-2 FFT of `(re, im)`, length a power of two.
fn fft(re: &mut [f64], im: &mut [f64]) {
    let n = re.len();
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let ang = -2.0 * PI / len as f64;
        for start in (0..n).step_by(len) {
            for k in 0..len / 2 {
                let (wr, wi) = ((ang * k as f64).cos(), (ang * k as f64).sin());
                let (a, b) = (start + k, start + k + len / 2);
                let (xr, xi) = (re[b] * wr - im[b] * wi, re[b] * wi + im[b] * wr);
                re[b] = re[a] - xr;
                im[b] = im[a] - xi;
                re[a] += xr;
                im[a] += xi;
            }
        }
        len <<= 1;
    }
}

/// Welch's one-sided PSD per rad/s: Hann segments of `m` samples, 50 % overlap;
/// `Phi(omega_k) = dt |X_k|^2 / (pi sum w^2)` at `omega_k = 2 pi k / (m dt)`.
fn welch(x: &[f64], dt: f64, m: usize) -> Vec<f64> {
    let w: Vec<f64> = (0..m)
        .map(|n| 0.5 - 0.5 * (2.0 * PI * n as f64 / m as f64).cos())
        .collect();
    let w2: f64 = w.iter().map(|v| v * v).sum();
    let mut acc = vec![0.0; m / 2 + 1];
    let (mut re, mut im) = (vec![0.0; m], vec![0.0; m]);
    let mut segments = 0;
    let mut start = 0;
    while start + m <= x.len() {
        for n in 0..m {
            re[n] = x[start + n] * w[n];
            im[n] = 0.0;
        }
        fft(&mut re, &mut im);
        for k in 0..=m / 2 {
            acc[k] += re[k] * re[k] + im[k] * im[k];
        }
        segments += 1;
        start += m / 2;
    }
    acc.iter()
        .map(|a| a / segments as f64 * dt / (PI * w2))
        .collect()
}

/// A long record of both components (23 h of turbulence at 50 Hz).
fn record(model: &Dryden, dt: f64, n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut g =
        DrydenGenerator::new(model, dt, Stream::new(20261213, 0, "air.turbulence")).unwrap();
    let (mut u, mut w) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for _ in 0..n {
        let s = g.next_sample();
        u.push(s[0]);
        w.push(s[1]);
    }
    (u, w)
}

/// Welch over 2^22 samples at 50 Hz (23 h; 1023 Hann segments of 8192, 50 % overlap)
/// against the analytic Dryden PSDs, averaged over 16 logarithmic bands from 0.5 to
/// 15 rad/s (the band of this system: the pendulum mode near 3.1 rad/s, the controllers'
/// Nyquist frequency 15.7 rad/s); every band within 10 %. A band of width `B` holds about
/// `B T / 2 pi` independent periodogram values, so its relative standard error is about
/// `sqrt(2 pi / (B T))`: 2.5 % in the lowest band, below 1 % above 2 rad/s, and 10 % is
/// at least 4 of them (seen: worst 7.0 %, u's 0.62-0.77 rad/s band, 2.8 of them; the rest
/// within 3 %). The variances against sigma^2 within 4 standard errors of the sample
/// variance of a correlated Gaussian record, `Var(s^2) = 2 pi int Phi^2 d omega / T`, i.e.
/// `2 a_u sigma_u^4 / T` and `5/4 a_w sigma_w^4 / T` (a false alarm below 1e-4 each).
#[test]
fn dryden_record_has_the_analytic_spectrum_and_variance() {
    let model = Dryden::low_altitude(Intensity::Moderate.w20(), 3.0, 5.0);
    let dt = 0.02;
    let n = 1 << 22;
    let (u, w) = record(&model, dt, n);
    let t = n as f64 * dt;
    let m = 8192;
    let domega = 2.0 * PI / (m as f64 * dt);
    let edges: Vec<f64> = (0..=16)
        .map(|i| 0.5 * (15.0f64 / 0.5).powf(i as f64 / 16.0))
        .collect();
    let mut worst = 0.0f64;
    for (x, psd, name) in [
        (&u, &|o: f64| model.psd_u(o), "u"),
        (&w, &|o: f64| model.psd_w(o), "w"),
    ] as [(&Vec<f64>, &dyn Fn(f64) -> f64, &str); 2]
    {
        let est = welch(x, dt, m);
        for b in 0..16 {
            let (lo, hi) = (edges[b], edges[b + 1]);
            let bins: Vec<usize> = (1..est.len())
                .filter(|&k| (k as f64 * domega) >= lo && (k as f64 * domega) < hi)
                .collect();
            assert!(bins.len() >= 2, "band {b} has {} bins", bins.len());
            let e: f64 = bins.iter().map(|&k| est[k]).sum::<f64>() / bins.len() as f64;
            let a: f64 =
                bins.iter().map(|&k| psd(k as f64 * domega)).sum::<f64>() / bins.len() as f64;
            let rel = (e - a).abs() / a;
            eprintln!(
                "dryden {name}: band {lo:.3}-{hi:.3} rad/s ({} bins): {:+.2} %",
                bins.len(),
                100.0 * (e - a) / a
            );
            worst = worst.max(rel);
            assert!(
                rel < 0.10,
                "{name}: band {lo:.2}-{hi:.2} rad/s: Welch {e:.4e}, Dryden {a:.4e} ({:.1} %)",
                100.0 * rel
            );
        }
        let var = x.iter().map(|v| v * v).sum::<f64>() / n as f64;
        let (sigma, se) = if name == "u" {
            let a = model.length_u / model.speed;
            (model.sigma_u, (2.0 * a / t).sqrt() * model.sigma_u.powi(2))
        } else {
            let a = model.length_w / model.speed;
            (model.sigma_w, (1.25 * a / t).sqrt() * model.sigma_w.powi(2))
        };
        let z = (var - sigma * sigma) / se;
        eprintln!(
            "dryden {name}: variance {var:.5} (m/s)^2, sigma^2 {:.5}, {z:+.2} standard errors",
            sigma * sigma
        );
        assert!(
            z.abs() < 4.0,
            "{name}: variance {var}, sigma^2 {}, z = {z}",
            sigma * sigma
        );
    }
    eprintln!(
        "dryden: worst band of the Welch estimate {:.2} % off the analytic PSD",
        100.0 * worst
    );
}

// ---------------------------------------------------------------- drag

fn study() -> Params {
    Params::study()
}

/// A constant input.
struct Constant(Vec<f64>);

impl Controller for Constant {
    fn label(&self) -> &str {
        "constant"
    }
    fn step(&mut self, _x: &[f64], _r: &[f64], u: &mut [f64]) -> StepInfo {
        u.copy_from_slice(&self.0);
        StepInfo::static_law(false)
    }
}

const BALL: BallBound = BallBound {
    index: 5,
    half_length: 1.0,
};

/// The drag the model applies at a known relative velocity is the formula: on the study's
/// open-chain model (no constraints, so `M dq'' = dQ`), the change of `M q''` that the wind
/// makes equals `sum_k J_k' F_k` with each `F_k = -1/2 rho Cd A |v - w| (v - w)` computed
/// here from the points' velocities, the beam's by a 20,000-segment midpoint rule along
/// its length (the model uses 8 Gauss-Legendre nodes).
#[test]
fn drag_at_a_known_relative_velocity_is_the_formula() {
    let p = study();
    let team = TeamDrag {
        rho: 1.225,
        drone: BodyDrag { cd: 1.0, area: 0.2 },
        beam: BodyDrag { cd: 1.2, area: 0.3 },
        ball: BodyDrag {
            cd: 0.5,
            area: 0.01,
        },
    };
    let calm = Multibody::new(&p, Variant::Paper, Ball::Sliding).unwrap();
    let model = calm.clone().with_drag(team);
    let q = [0.3, 2.1, 1.8, 0.2, -0.1];
    let v = [0.4, -0.5, 0.7, 0.3, -0.6];
    let mut x = v.to_vec();
    x.extend_from_slice(&q);
    let wind = [3.0, -1.5];
    let u = [1.0, -2.0, wind[0], wind[1]];
    let (acc, _) = model.accelerations(&x, &u).unwrap();
    let (acc0, _) = calm.accelerations(&x, &u[..2]).unwrap();
    // M from the point Jacobians (drones, beam centre, direction, ball) and weights.
    let (j, _) = model.jacobians(&q);
    let weights = [
        p.m_drones[0],
        p.m_drones[1],
        2.0 * p.m_beam,
        2.0 * p.m_beam * p.half_length.powi(2) / 3.0,
        p.m_ball,
    ];
    let mut mass = nalgebra::DMatrix::zeros(5, 5);
    for (k, w) in weights.iter().enumerate() {
        let jk = j.rows(2 * k, 2);
        mass += jk.transpose() * jk * *w;
    }
    let dq = &mass * (acc - acc0);
    let vel = &j * nalgebra::DVector::from_column_slice(&v);
    let mut want = nalgebra::DVector::zeros(5);
    let mut apply = |k_rows: nalgebra::DMatrix<f64>, f: [f64; 2]| {
        want += k_rows.transpose() * nalgebra::DVector::from_column_slice(&f);
    };
    for (k, body) in [(0, team.drone), (1, team.drone), (4, team.ball)] {
        let f = drag::force(1.225, &body, [vel[2 * k], vel[2 * k + 1]], wind);
        apply(j.rows(2 * k, 2).into_owned(), f);
    }
    let (l, segs) = (p.half_length, 20_000);
    let jo = j.rows(4, 2).into_owned();
    let jc = j.rows(6, 2).into_owned();
    let per_length = BodyDrag {
        cd: team.beam.cd,
        area: team.beam.area / (2.0 * l),
    };
    for s_i in 0..segs {
        let s = -l + (s_i as f64 + 0.5) * 2.0 * l / segs as f64;
        let js = &jo + &jc * s;
        let vs = &js * nalgebra::DVector::from_column_slice(&v);
        let f = drag::force(1.225, &per_length, [vs[0], vs[1]], wind);
        let ds = 2.0 * l / segs as f64;
        apply(js, [f[0] * ds, f[1] * ds]);
    }
    let err = (&dq - &want).amax();
    assert!(err < 1e-7 * want.amax(), "M dq'' = {dq}, sum J'F = {want}");
}

/// A load hanging in a steady crosswind settles at the angle statics predicts. Drones so
/// heavy they stay put (as in the pendulum test of `multibody`), the wind rising to `w`
/// over 20 s (a 1-cosine ramp: a frictionless ball stays where it is in space while the
/// beam moves under it, so a slow rise keeps it on the beam), drag on the beam (`Cd A`) and
/// on the drones (taken by their rails), none on the ball, no cable damping. The cables stay parallel (equal
/// altitudes: a parallelogram) and `tan phi = D / ((m_B + m_b) g)`, `D = 1/2 rho Cd A w^2`;
/// each cable carries its lever-rule share of the load divided by `cos phi`.
#[test]
fn a_load_in_a_steady_crosswind_settles_at_the_static_angle() {
    let mut p = study();
    p.m_drones = vec![1e9, 1e9];
    // No cable damping: the model's `-mu M P q'` also pushes the frictionless ball while
    // the cables swing, which drives it off the beam; the drag alone damps the swing
    // (linearized about the wind, 2 k w = 5.9 N s/m on the 4.1 kg load).
    p.damping = 0.0;
    let team = TeamDrag {
        rho: 1.225,
        drone: BodyDrag { cd: 1.0, area: 0.3 },
        beam: BodyDrag { cd: 1.2, area: 0.5 },
        ball: BodyDrag::default(),
    };
    let wind = 8.0;
    let field = || {
        WindField::new(&WindSpec {
            steady: [0.0, 0.0],
            turbulence: None,
            dt: 0.01,
            gusts: vec![Gust {
                t: 0.0,
                duration: 20.0,
                amplitude: wind,
                direction: 0.0,
                hold: None,
            }],
            seed: 0,
            sample: 0,
        })
        .unwrap()
    };
    let model = Multibody::new(&p, Variant::Exact, Ball::Sliding)
        .unwrap()
        .with_drag(team);
    let mut plant =
        MultibodyPlant::new("exact", model.clone(), 0.2, MULTIBODY_TOLERANCES).with_wind(field());
    let mut x0 = vec![0.0; 10];
    x0[6] = 2.0;
    x0[7] = 2.0;
    let mut still = Constant(vec![0.0, 0.0]);
    let setup = Setup {
        ts: 0.2,
        duration: 90.0,
        x0: &x0,
        x_ref: &x0,
        events: &[],
        ball: BALL,
    };
    let mut watch = TensionWatch::new(model.clone(), Some(field()));
    let mut sim = Simulator::new(&mut plant, &mut still, setup).unwrap();
    let run = sim.run_with(&mut [&mut watch]);
    assert!(run.stopped.is_none(), "{:?}", run.stopped);
    assert!(
        run.crossings.is_empty(),
        "the ball stays on the beam: {:?} {:?}",
        run.crossings,
        run.final_state
    );
    let xf = &run.final_state;
    let (l, g) = (p.half_length, p.gravity);
    let weight = (p.m_beam + p.m_ball) * g;
    let d = 0.5 * 1.225 * 1.2 * 0.5 * wind * wind;
    let phi = (d / weight).atan();
    eprintln!(
        "crosswind {wind} m/s: phi1 = {:.9} rad, -phi2 = {:.9}, statics {phi:.9} rad",
        xf[8], -xf[9]
    );
    // Downwind: end 1 moved toward +x (phi1 > 0 tilts cable 1 inward).
    assert!(phi > 0.1);
    assert!(
        (xf[8] - phi).abs() < 1e-6,
        "phi1 = {}, statics {phi}",
        xf[8]
    );
    assert!(
        (xf[9] + phi).abs() < 1e-6,
        "phi2 = {}, statics {}",
        xf[9],
        -phi
    );
    assert!(
        (xf[6] - 2.0).abs() < 1e-6 && (xf[7] - 2.0).abs() < 1e-6,
        "{xf:?}"
    );
    // The tensions at the end, from the drones' equations, are the static ones.
    let x = xf[5];
    let share = |s: f64| (0.5 * p.m_beam * g + p.m_ball * g * s) / phi.cos();
    let want = [share((l - x) / (2.0 * l)), share((l + x) / (2.0 * l))];
    let mut work = model.workspace();
    let mut t = [0.0; 2];
    model
        .cable_tensions_in(xf, &[0.0, 0.0, wind, 0.0], &mut work, &mut t)
        .unwrap();
    for i in 0..2 {
        assert!(
            (t[i] - want[i]).abs() < 1e-5 * want[i],
            "cable {}: tension {}, statics {}",
            i + 1,
            t[i],
            want[i]
        );
    }
    assert!(watch.summary().valid());
}

// ---------------------------------------------------------------- tension

/// At rest (the lifts that hold the ball at `x` on a level beam) each cable carries its
/// lever-rule share of the load: `T_1 = m_B g / 2 + m_b g (L - x) / 2L`,
/// `T_2 = m_B g / 2 + m_b g (L + x) / 2L`, at every sample and sub-step of a run.
#[test]
fn tension_at_rest_is_the_lever_rule_share() {
    let p = study();
    let (l, g) = (p.half_length, p.gravity);
    let model = Multibody::new(&p, Variant::Exact, Ball::Sliding).unwrap();
    let ball = 0.4;
    let share = |s: f64| 0.5 * p.m_beam * g + p.m_ball * g * s;
    let t = [share((l - ball) / (2.0 * l)), share((l + ball) / (2.0 * l))];
    let u: Vec<f64> = (0..2)
        .map(|i| p.m_drones[i] * g + t[i] - model.hover_lifts()[i])
        .collect();
    let mut x0 = vec![0.0; 10];
    x0[5] = ball;
    x0[6] = 2.0;
    x0[7] = 2.0;
    let mut plant = MultibodyPlant::new("exact", model.clone(), 0.2, MULTIBODY_TOLERANCES);
    let mut c = Constant(u);
    let setup = Setup {
        ts: 0.2,
        duration: 2.0,
        x0: &x0,
        x_ref: &x0,
        events: &[],
        ball: BALL,
    };
    let mut watch = TensionWatch::new(model, None);
    let mut sim = Simulator::new(&mut plant, &mut c, setup).unwrap();
    let run = sim.run_with(&mut [&mut watch]);
    assert!(run.stopped.is_none());
    let s = watch.summary();
    for i in 0..2 {
        assert!(
            (s.min[i].value - t[i]).abs() < 1e-9 * t[i],
            "cable {}: {} N, lever rule {} N",
            i + 1,
            s.min[i].value,
            t[i]
        );
    }
    assert!(s.valid() && s.failed == 0);
}

/// Lifts pulling the drones down harder than gravity pulls the load (a constructed case):
/// the rigid cables would have to push, and the watch says so from the first sample.
#[test]
fn a_cable_that_would_push_is_reported() {
    let p = study();
    let model = Multibody::new(&p, Variant::Exact, Ball::Sliding).unwrap();
    let mut x0 = vec![0.0; 10];
    x0[6] = 20.0;
    x0[7] = 20.0;
    // f_i = hover - 400 N < 0: the drones accelerate down faster than g.
    let mut c = Constant(vec![-400.0, -400.0]);
    let mut plant = MultibodyPlant::new("exact", model.clone(), 0.2, MULTIBODY_TOLERANCES);
    let setup = Setup {
        ts: 0.2,
        duration: 0.6,
        x0: &x0,
        x_ref: &x0,
        events: &[],
        ball: BALL,
    };
    let mut watch = TensionWatch::new(model.clone(), None);
    let mut sim = Simulator::new(&mut plant, &mut c, setup).unwrap();
    sim.run_with(&mut [&mut watch]);
    let s = watch.into_summary();
    assert!(!s.valid());
    assert_eq!(s.pushes.len(), 2, "{:?}", s.pushes);
    for (i, push) in s.pushes.iter().enumerate() {
        assert_eq!((push.cable, push.from), (i + 1, 0.0));
        assert!(push.least < 0.0 && push.to > 0.5, "{push}");
        assert!(push.to_string().contains("rigid-cable model is not valid"));
    }
    // The sign of the closed form: with the load rigidly attached and no rail force in z,
    // the team falls together at a = (sum f - M g) / M_total; cable i must supply
    // m_load,i (a + g) < 0 of force.
    let least = s.least().unwrap();
    assert!(least.value < -10.0, "{least:?}");
}

// ---------------------------------------------------------------- scenario files

const CROSSWIND: &str = include_str!("../../examples/crosswind.toml");

#[test]
fn air_sections_are_written_back_and_run_the_same() {
    let sc = parse("crosswind.toml", CROSSWIND).unwrap();
    let air = sc.air.as_ref().unwrap();
    assert_eq!((air.wind_x, air.seed), (5.0, 12));
    assert_eq!(sc.drag.unwrap().beam.area, 0.08);
    let text = ScenarioFile::from_scenario(&sc).to_toml();
    assert!(
        text.contains("[air.turbulence]") && text.contains("[drag.beam]"),
        "{text}"
    );
    let back = parse("shown.toml", &text).unwrap();
    assert_eq!(back, sc);
    // The wind field is seeded: the same file gives the same wind, another seed another.
    let mut a = sc.wind_field().unwrap().unwrap();
    let mut b = back.wind_field().unwrap().unwrap();
    let mut other = sc.clone();
    other.air.as_mut().unwrap().seed = 13;
    let mut c = other.wind_field().unwrap().unwrap();
    let (wa, wb, wc) = (a.at(3.3), b.at(3.3), c.at(3.3));
    assert_eq!(wa, wb);
    assert_ne!(wa, wc);
}

#[test]
fn simulate_in_a_crosswind_reports_tensions() {
    let dir = tempfile::tempdir().unwrap();
    let short = CROSSWIND.replace("duration = 30.0", "duration = 4.0");
    let file = dir.path().join("wind.toml");
    std::fs::write(&file, short).unwrap();
    let out = dir.path().join("out");
    let o = colift(&[
        "simulate",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("tension (mpc): least"), "{stdout}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("crosswind/summary.json")).unwrap())
            .unwrap();
    let t = &json["runs"][0]["tension"];
    let least = t["min"][0]["value"].as_f64().unwrap();
    assert!(least > 0.0 && least < 25.0, "{t}");
    assert_eq!(json["scenario"]["air"]["wind_x"], 5.0);
}

/// Bad `[air]` and `[drag]` input is exit 2 with `file:line:column`, the key and what is
/// allowed.
#[test]
fn bad_air_and_drag_keys_are_located_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[(&str, &str, &str, &[&str])] = &[
        (
            "intensity = \"moderate\"",
            "intensity = \"extreme\"",
            "air.turbulence.intensity",
            &["light", "moderate", "severe"],
        ),
        (
            "beam = { cd = 1.2, area = 0.08 }",
            "beam = { cd = -1.2, area = 0.08 }",
            "drag.beam.cd",
            &["finite and >= 0"],
        ),
        ("wind_z = 0.0", "wnd_z = 0.0", "wnd_z", &["unknown field"]),
        (
            "amplitude = 2.0",
            "amplitude = 2.0\nspeed = 3.0",
            "speed",
            &["unknown field"],
        ),
        (
            "duration = 1.0           # rise",
            "duration = 0.0           # rise",
            "air.gusts[0].duration",
            &["finite and > 0"],
        ),
        (
            "intensity = \"moderate\"",
            "intensity = \"moderate\"\nsigma_u = 1.0",
            "air.turbulence.sigma_u",
            &["exactly one of"],
        ),
        ("rho = 1.225", "rho = -1.0", "air.rho", &["> 0"]),
        (
            "plant = \"exact\"",
            "plant = \"paper-linear\"",
            "air",
            &["multibody plants only"],
        ),
        ("dt = 0.01 ", "dt = 0.0 ", "air.turbulence.dt", &["> 0"]),
    ];
    for (from, to, key, needles) in cases {
        assert!(CROSSWIND.contains(from), "{from}");
        let text = CROSSWIND.replacen(from, to, 1);
        let file = dir.path().join("bad.toml");
        std::fs::write(&file, &text).unwrap();
        let o = colift(&["scenario", "check", file.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{to}: {err}");
        // file:line:column at the line of the change.
        let line = text[..text.find(to.lines().last().unwrap()).unwrap()]
            .matches('\n')
            .count()
            + 1;
        let at = format!("bad.toml:{line}:");
        let plant_line = text[..text.find("plant =").unwrap()].matches('\n').count() + 1;
        assert!(
            err.contains(&at) || (*key == "air" && err.contains("bad.toml:")),
            "{to}: want {at} ({plant_line}): {err}"
        );
        assert!(err.contains(key), "{to}: want key {key}: {err}");
        for n in *needles {
            assert!(err.contains(n), "{to}: want {n}: {err}");
        }
    }
}

#[test]
fn the_altitude_default_is_ten_feet() {
    let sc = parse(
        "t.toml",
        &CROSSWIND.replace(
            "altitude = 3.0           # m (the model is clamped to 10..1000 ft)\n",
            "",
        ),
    )
    .unwrap();
    assert_eq!(sc.air.unwrap().turbulence.unwrap().altitude, 10.0 * FOOT);
}

/// Drag is quadratic: at rest in still air it and its derivatives vanish, so the
/// linearization (dual numbers through `|r| r`, guarded at `r = 0`) is finite and the same
/// with and without drag.
#[test]
fn drag_leaves_the_still_air_linearization_unchanged() {
    let p = study();
    let team = TeamDrag {
        rho: 1.225,
        drone: BodyDrag { cd: 1.0, area: 0.2 },
        beam: BodyDrag { cd: 1.2, area: 0.3 },
        ball: BodyDrag {
            cd: 0.5,
            area: 0.01,
        },
    };
    let calm = Multibody::new(&p, Variant::Exact, Ball::Sliding).unwrap();
    let with = calm.clone().with_drag(team);
    let x0 = with
        .hanging_start(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 2.0, 2.0, 0.0, 0.0])
        .unwrap();
    let a = calm.linearize_at(&x0, &[0.0, 0.0]).unwrap();
    let b = with.linearize_at(&x0, &[0.0, 0.0]).unwrap();
    assert!(b.a.iter().all(|v| v.is_finite()));
    assert_eq!(a.a, b.a);
    assert_eq!(a.b, b.b);
}
