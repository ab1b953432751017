//! Monte Carlo campaigns: collapsed distributions repeat the deterministic run bit for bit;
//! results do not depend on jobs or sharding; Parquet holds the CSV's rows; bad
//! distributions are located errors.

use super::cli::colift;
use colift::campaign::{Campaign, RunOptions};
use colift::scenario::parse_uncertain;
use colift::scenario::WorkLimits;
use std::path::Path;

/// A short scenario on `plant` with distributions `dists` in `[params]` and an initial `x`.
fn scenario(plant: &str, duration: f64, params: &str, x0: &str) -> String {
    // `[params]` takes every field; the ones not given are the study's.
    let mut params = params.to_string();
    for (key, value) in [
        ("m_ball", "0.1"),
        ("m_beam", "4.0"),
        ("half_length", "1.0"),
        ("m_drones", "[10.0, 10.0]"),
        ("cable", "1.0"),
        ("damping", "0.5"),
        ("gravity", "9.81"),
    ] {
        if !params.lines().any(|l| l.starts_with(&format!("{key} "))) {
            params.push_str(&format!("\n{key} = {value}"));
        }
    }
    format!(
        r#"name = "mc-test"
duration = {duration}
plant = "{plant}"

[params]
{params}

[initial]
x = {x0}
z1 = 3.0
z2 = 2.5

[reference]
z1 = 2.0
z2 = 2.0

[[events]]
t = 1.0
set = "x"
value = 0.5

[[runs]]
label = "mpc"
controller = {{ type = "mpc" }}

[[runs]]
label = "lqr"
controller = {{ type = "lqr", saturate = true }}
"#
    )
}

const UNCERTAIN: &str = r#"m_ball = { dist = "truncated-normal", mean = 0.1, sd = 0.02, low = 0.05, high = 0.15 }
m_beam = { dist = "uniform", low = 3.6, high = 4.4 }
cable = { dist = "log-uniform", low = 0.8, high = 1.25 }
m_drones = [10.0, { dist = "normal", mean = 10.0, sd = 0.5 }]"#;

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

#[test]
fn collapsed_distributions_repeat_the_deterministic_run_bit_for_bit() {
    // Every distribution degenerate (sd = 0) at the value the deterministic file has.
    let collapsed = r#"m_ball = { dist = "normal", mean = 0.1, sd = 0.0 }
m_beam = { dist = "truncated-normal", mean = 4.0, sd = 0.0, low = 3.0, high = 5.0 }
m_drones = [{ dist = "normal", mean = 10.0, sd = 0 }, 10.0]"#;
    let fixed = "m_ball = 0.1\nm_beam = 4.0\nm_drones = [10.0, 10.0]";
    for plant in ["paper-linear", "exact"] {
        let text = scenario(
            plant,
            4.0,
            collapsed,
            "{ dist = \"normal\", mean = 0.2, sd = 0.0 }",
        );
        let (sc, u) = parse_uncertain("c.toml", &text, &WorkLimits::default()).unwrap();
        assert_eq!(u.params.len(), 4);
        let det = colift::scenario::parse("d.toml", &scenario(plant, 4.0, fixed, "0.2")).unwrap();
        assert_eq!(sc, det, "the nominal scenario is the deterministic one");
        let runs = det.execute().unwrap();
        let campaign = Campaign {
            scenario: sc,
            uncertainty: u,
            seed: 99,
        };
        let results = campaign.collect(0..3, &RunOptions::default()).unwrap();
        for r in &results {
            for (row, (label, run)) in r.rows.iter().zip(&runs) {
                assert_eq!(&row.run, label);
                assert_eq!(
                    row.get("peak_abs_x_m"),
                    Some(run.peak_ball.value),
                    "{plant}"
                );
                assert_eq!(row.get("crossings"), Some(run.crossings.len() as f64));
                assert_eq!(
                    row.get("first_crossing_s"),
                    run.crossings.first().map(|c| c.t)
                );
                assert_eq!(row.get("final_time_s"), Some(run.final_time));
            }
            // The kept series are the deterministic trajectories, sample by sample.
            for (i, (_, run)) in runs.iter().enumerate() {
                let series: Vec<_> = r.series.iter().filter(|s| s.run == i).collect();
                assert_eq!(series.len(), run.samples.len());
                for (s, sample) in series.iter().zip(&run.samples) {
                    assert_eq!(s.values, [sample.x[5], sample.x[6], sample.x[7]]);
                }
            }
        }
    }
}

#[test]
fn a_drawn_plant_differs_per_sample_and_the_controllers_see_the_same_draws() {
    let text = scenario(
        "paper-linear",
        3.0,
        UNCERTAIN,
        "{ dist = \"uniform\", low = -0.2, high = 0.2 }",
    );
    let (sc, u) = parse_uncertain("u.toml", &text, &WorkLimits::default()).unwrap();
    let keys: Vec<_> = u.params.iter().map(|p| p.key.as_str()).collect();
    assert_eq!(
        keys,
        [
            "params.m_ball",
            "params.m_beam",
            "params.cable",
            "params.m_drones[1]",
            "initial.x"
        ]
    );
    // The controllers are designed on the nominal: mean, midpoint, geometric mean.
    assert_eq!((sc.params.m_ball, sc.params.m_beam), (0.1, 4.0));
    assert_eq!(sc.params.cable, (0.8f64 * 1.25).sqrt());
    let c = Campaign {
        scenario: sc,
        uncertainty: u,
        seed: 7,
    };
    let r = c.collect(0..4, &RunOptions::default()).unwrap();
    assert_ne!(r[0].rows[0].params, r[1].rows[0].params);
    for s in &r {
        assert_eq!(
            s.rows[0].params, s.rows[1].params,
            "paired: same draws for every run"
        );
        for (p, v) in s.rows[0].params.iter().zip(&c.uncertainty.params) {
            let _ = v;
            assert!(p.is_finite());
        }
    }
    // A sample's rows depend on (seed, index) only: sample 2 alone equals sample 2 of 0..4.
    let alone = c
        .collect(
            2..3,
            &RunOptions {
                jobs: 2,
                ..RunOptions::default()
            },
        )
        .unwrap();
    assert_eq!(alone[0], r[2]);
}

fn files_of(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = vec![];
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().display().to_string();
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

fn assert_same_files(a: &Path, b: &Path) {
    let (fa, fb) = (files_of(a), files_of(b));
    let names = |f: &[(String, Vec<u8>)]| f.iter().map(|x| x.0.clone()).collect::<Vec<_>>();
    assert_eq!(names(&fa), names(&fb));
    for ((n, x), (_, y)) in fa.iter().zip(&fb) {
        assert!(
            x == y,
            "{n} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

#[test]
fn jobs_and_shards_give_identical_files_and_merge_recomputes_the_report() {
    let dir = tmp();
    let file = dir.path().join("u.toml");
    let text = scenario(
        "paper-linear",
        3.0,
        UNCERTAIN,
        "{ dist = \"uniform\", low = -0.3, high = 0.3 }",
    );
    std::fs::write(&file, text).unwrap();
    let f = file.to_str().unwrap();
    let out = |n: &str| dir.path().join(n);
    let run = |extra: &[&str], o: &str| {
        let o = out(o);
        let mut args = vec![
            "montecarlo",
            f,
            "--samples",
            "23",
            "--seed",
            "5",
            "--out",
            o.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let r = colift(&args);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        o
    };
    let one = run(&["--jobs", "1"], "one");
    let two = run(&["--jobs", "2"], "two");
    assert_same_files(&one, &two);
    let s1 = run(&["--jobs", "2", "--shard", "1/2"], "s1");
    let s2 = run(&["--jobs", "1", "--shard", "2/2"], "s2");
    let merged = out("merged");
    let r = colift(&[
        "montecarlo",
        "merge",
        s2.to_str().unwrap(),
        s1.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_same_files(&one, &merged);
    let csv = std::fs::read_to_string(one.join("samples.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 23 * 2);
    assert!(csv.lines().next().unwrap().starts_with(
        "sample,run,params.m_ball,params.m_beam,params.cable,params.m_drones[1],initial.x,fell,"
    ));
    let report = std::fs::read_to_string(one.join("REPORT.md")).unwrap();
    assert!(
        report.contains("Wilson 95 %") && report.contains("Newcombe"),
        "{report}"
    );
    // A shard alone, or two overlapping shards, do not merge into a campaign with a gap.
    let r = colift(&[
        "montecarlo",
        "merge",
        s1.to_str().unwrap(),
        s1.to_str().unwrap(),
        "--out",
        out("bad").to_str().unwrap(),
    ]);
    assert_eq!(
        r.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    // The Parquet file holds the CSV's rows (read back with the parquet crate's reader).
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::RowAccessor;
    let reader =
        SerializedFileReader::new(std::fs::File::open(one.join("samples.parquet")).unwrap())
            .unwrap();
    assert_eq!(reader.metadata().file_metadata().num_rows(), 46);
    let first = reader.get_row_iter(None).unwrap().next().unwrap().unwrap();
    let line: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    let m_ball = first.get_double(2).unwrap();
    assert_eq!(m_ball, line[2].parse::<f64>().unwrap());
}

#[test]
fn bad_distributions_exit_2_at_file_line_column() {
    let dir = tmp();
    // (line of [params], the token the error points at, a phrase of the message)
    let cases = [
        (
            "m_ball = { dist = \"normal\", mean = 0.1, sd = -0.01 }",
            "-0.01",
            "`sd` = -0.01",
        ),
        (
            "m_ball = { dist = \"uniform\", low = 0.2, high = 0.1 }",
            "0.2",
            "below `high`",
        ),
        (
            "m_ball = { dist = \"log-uniform\", low = 0, high = 0.1 }",
            "0,",
            "> 0",
        ),
        (
            "m_ball = { dist = \"gamma\", mean = 0.1 }",
            "\"gamma\"",
            "a distribution name",
        ),
        (
            "m_ball = { dist = \"normal\", mean = 0.1 }",
            "{",
            "needs mean, sd",
        ),
        (
            "m_ball = { dist = \"normal\", mean = 0.1, sd = 1, low = 0 }",
            "0 }",
            "unknown field `low`",
        ),
    ];
    for (i, (line, token, needle)) in cases.iter().enumerate() {
        let file = dir.path().join(format!("bad{i}.toml"));
        std::fs::write(&file, scenario("paper-linear", 2.0, line, "0.0")).unwrap();
        let r = colift(&["montecarlo", file.to_str().unwrap(), "--samples", "2"]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{line}: {err}");
        let at = format!("bad{i}.toml:6:{}:", line.find(token).unwrap() + 1);
        assert!(
            err.contains(&at) && err.contains(needle),
            "{line}: want {at} {needle}: {err}"
        );
    }
    // A distribution on a key that is not a parameter.
    let file = dir.path().join("notparam.toml");
    let text = scenario("paper-linear", 2.0, "m_ball = 0.1", "0.0").replace(
        "duration = 2",
        "duration = { dist = \"normal\", mean = 2, sd = 0.1 }\nx_duration = 2",
    );
    std::fs::write(&file, text.replace("x_duration = 2\n", "")).unwrap();
    let r = colift(&["montecarlo", file.to_str().unwrap(), "--samples", "2"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(
        err.contains("notparam.toml:2:12:") && err.contains("not an uncertain parameter"),
        "{err}"
    );
    // Bad flags.
    let file = dir.path().join("ok.toml");
    std::fs::write(&file, scenario("paper-linear", 2.0, "m_ball = 0.1", "0.0")).unwrap();
    for args in [["--samples", "0"], ["--shard", "3/2"]] {
        let mut a = vec!["montecarlo", file.to_str().unwrap(), "--samples", "4"];
        a.extend_from_slice(&args);
        let r = colift(&a);
        assert_eq!(
            r.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
    }
}

/// `scenario` with one saturated-LQR run and `extra` sections appended.
fn one_run(plant: &str, duration: f64, extra: &str) -> String {
    let text = scenario(plant, duration, "m_ball = 0.1", "0.2");
    let cut = text.find("[[runs]]").unwrap();
    format!(
        "{}[[runs]]\nlabel = \"lqr\"\ncontroller = {{ type = \"lqr\", saturate = true }}\n\n{extra}",
        &text[..cut]
    )
}

/// Row values that must be equal between two runs of the same sample.
fn key_values(row: &colift::campaign::Row) -> Vec<Option<f64>> {
    [
        "peak_abs_x_m",
        "rms_tracking_error_m",
        "control_effort_n2s",
        "final_time_s",
    ]
    .iter()
    .map(|k| row.get(k))
    .collect()
}

#[test]
fn each_sample_flies_its_own_turbulence_a_pure_function_of_seed_and_sample() {
    let air = "[air]\nwind_x = 2.0\nseed = 123\n\n[air.turbulence]\nintensity = \"moderate\"\naltitude = 3.0\n\n[drag]\ndrones = { cd = 1.0, area = 0.1 }\nbeam = { cd = 1.2, area = 0.1 }\n";
    let text = one_run("exact", 1.6, air);
    let (sc, u) = parse_uncertain("t.toml", &text, &WorkLimits::default()).unwrap();
    assert!(u.is_empty(), "nothing drawn: only the turbulence differs");
    let c = Campaign {
        scenario: sc.clone(),
        uncertainty: u,
        seed: 11,
    };
    assert_eq!(c.streams(), ["params", "air.turbulence"]);
    let r = c.collect(0..3, &RunOptions::default()).unwrap();
    let v: Vec<_> = r.iter().map(|s| key_values(&s.rows[0])).collect();
    assert_ne!(v[0], v[1], "samples 0 and 1 fly different turbulence");
    assert_ne!(v[1], v[2]);
    // Sample 2 is the plain run of the scenario with the campaign's seed as sample 2.
    let mut plain = sc.clone();
    plain.seed = 11;
    let air = plain.air.as_mut().unwrap();
    air.seed = 11;
    air.sample = 2;
    let mut controllers = plain.controllers().unwrap();
    let run = plain
        .run_sample(controllers[0].as_mut(), &mut [], 2)
        .unwrap();
    assert_eq!(r[2].rows[0].get("peak_abs_x_m"), Some(run.peak_ball.value));
    assert_eq!(r[2].rows[0].get("final_time_s"), Some(run.final_time));
    // Again, alone and on two jobs: the same; another campaign seed: other turbulence.
    let again = c
        .collect(
            1..3,
            &RunOptions {
                jobs: 2,
                ..RunOptions::default()
            },
        )
        .unwrap();
    assert_eq!(again[..], r[1..]);
    let other = Campaign { seed: 12, ..c };
    let o = other.collect(2..3, &RunOptions::default()).unwrap();
    assert_ne!(key_values(&o[0].rows[0]), v[2]);
}

#[test]
fn each_sample_draws_its_own_lift_and_measurement_noise() {
    let noise = "[actuator]\nnoise_sd = 0.5\n\n[measurement]\nsigma = { x = 0.01, z1 = 0.02 }\n";
    let text = one_run("paper-linear", 3.0, noise);
    let (sc, u) = parse_uncertain("n.toml", &text, &WorkLimits::default()).unwrap();
    let c = Campaign {
        scenario: sc.clone(),
        uncertainty: u,
        seed: 3,
    };
    assert_eq!(
        c.streams(),
        [
            "params",
            "actuator-noise-1",
            "actuator-noise-2",
            "measurement-noise-x",
            "measurement-noise-z1"
        ]
    );
    let r = c.collect(0..3, &RunOptions::default()).unwrap();
    let v: Vec<_> = r.iter().map(|s| key_values(&s.rows[0])).collect();
    assert_ne!(v[0], v[1]);
    assert_ne!(v[0], v[2]);
    let mut plain = sc;
    plain.seed = 3;
    let mut controllers = plain.controllers().unwrap();
    let run = plain
        .run_sample(controllers[0].as_mut(), &mut [], 1)
        .unwrap();
    assert_eq!(r[1].rows[0].get("peak_abs_x_m"), Some(run.peak_ball.value));
    // Without noise every sample is the same run.
    let quiet = one_run("paper-linear", 3.0, "");
    let (sc, u) = parse_uncertain("q.toml", &quiet, &WorkLimits::default()).unwrap();
    let q = Campaign {
        scenario: sc,
        uncertainty: u,
        seed: 3,
    }
    .collect(0..2, &RunOptions::default())
    .unwrap();
    assert_eq!(key_values(&q[0].rows[0]), key_values(&q[1].rows[0]));
}

#[test]
fn min_cable_tension_is_the_tension_watch_of_a_plain_simulate_of_the_sample() {
    let air = "[air]\nwind_x = 3.0\nseed = 21\n\n[air.turbulence]\nintensity = \"moderate\"\naltitude = 3.0\n\n[drag]\ndrones = { cd = 1.0, area = 0.1 }\nbeam = { cd = 1.2, area = 0.1 }\n";
    let text = format!("seed = 21\n{}", one_run("exact", 1.6, air));
    let (sc, u) = parse_uncertain("t.toml", &text, &WorkLimits::default()).unwrap();
    // Sample 0 of a campaign seeded 21 is `colift simulate` of the file (seeds 21).
    let c = Campaign {
        scenario: sc,
        uncertainty: u,
        seed: 21,
    };
    let r = c.collect(0..2, &RunOptions::default()).unwrap();
    let dir = tmp();
    let file = dir.path().join("t.toml");
    std::fs::write(&file, &text).unwrap();
    let out = dir.path().join("out");
    let o = colift(&[
        "simulate",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("mc-test/summary.json")).unwrap())
            .unwrap();
    let t = &json["runs"][0]["tension"];
    let least = t["min"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["value"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min);
    let row = &r[0].rows[0];
    assert_eq!(row.get("min_cable_tension_n"), Some(least), "{t}");
    assert!(least > 0.0 && least < 60.0, "{least}");
    let pushed = !t["pushes"].as_array().unwrap().is_empty();
    assert_eq!(row.get("cable_pushed"), Some(f64::from(u8::from(pushed))));
    // Sample 1 flies other turbulence: another least tension.
    let other = r[1].rows[0].get("min_cable_tension_n").unwrap();
    assert!(other > 0.0 && other != least, "{other} {least}");
    // The linear plants have no cables to watch: both columns empty.
    let (sc, u) = parse_uncertain(
        "l.toml",
        &one_run("paper-linear", 1.4, ""),
        &WorkLimits::default(),
    )
    .unwrap();
    let lin = Campaign {
        scenario: sc,
        uncertainty: u,
        seed: 21,
    }
    .collect(0..1, &RunOptions::default())
    .unwrap();
    assert_eq!(lin[0].rows[0].get("min_cable_tension_n"), None);
    assert_eq!(lin[0].rows[0].get("cable_pushed"), None);
    assert!(lin[0].rows[0].get("peak_abs_x_m").is_some());
}

#[test]
fn a_pushing_cable_is_flagged() {
    // Lifts 400 N below what the controller commands (an actuator bias): the drones are
    // pulled down harder than gravity pulls the load, so the rigid cables would have to push.
    let text = one_run("exact", 1.4, "[actuator]\nbias = -400.0\n");
    let (sc, u) = parse_uncertain("p.toml", &text, &WorkLimits::default()).unwrap();
    let c = Campaign {
        scenario: sc.clone(),
        uncertainty: u,
        seed: 1,
    };
    let r = c.collect(0..1, &RunOptions::default()).unwrap();
    let row = &r[0].rows[0];
    assert_eq!(row.get("cable_pushed"), Some(1.0), "{:?}", row.stop);
    assert!(row.get("min_cable_tension_n").unwrap() < 0.0);
    // As the watch of the same run says.
    let mut watch = sc.tension_watch().unwrap().unwrap();
    let mut controllers = sc.controllers().unwrap();
    sc.run_sample(controllers[0].as_mut(), &mut [&mut watch], 0)
        .unwrap();
    let s = watch.into_summary();
    assert!(!s.valid());
    assert_eq!(row.get("min_cable_tension_n"), s.least().map(|p| p.value));
    // The report counts the pushing sample and says the model is not valid there.
    let report = colift::campaign::CampaignReport::compute(&campaign_meta(&c, 1), &r);
    let t = report.runs[0].tension.as_ref().unwrap();
    assert_eq!((t.n, t.pushed), (1, 1));
    assert_eq!(t.least, row.get("min_cable_tension_n").unwrap());
    let md = report.markdown();
    assert!(md.contains("## Cable tension"), "{md}");
    assert!(
        md.contains("1 of 1: the rigid-cable model is not valid there"),
        "{md}"
    );
}

#[test]
fn distributions_on_actuator_air_and_measurement_keys_draw_per_sample() {
    let sections = r#"[actuator]
tau = { dist = "uniform", low = 0.03, high = 0.07 }
bias = [0.0, { dist = "normal", mean = 0.0, sd = 0.5 }]

[measurement]
sigma = { x = { dist = "log-uniform", low = 0.001, high = 0.01 }, z1 = 0.02 }

[air]
wind_x = { dist = "normal", mean = 2.0, sd = 1.0 }

[air.turbulence]
sigma_u = { dist = "uniform", low = 0.5, high = 1.5 }
sigma_w = 0.5

[drag]
drones = { cd = 1.0, area = 0.1 }
beam = { cd = { dist = "uniform", low = 1.0, high = 1.4 }, area = 0.1 }
"#;
    let text = one_run("exact", 1.4, sections);
    let (sc, u) = parse_uncertain("d.toml", &text, &WorkLimits::default()).unwrap();
    let keys: Vec<_> = u.params.iter().map(|p| p.key.as_str()).collect();
    assert_eq!(
        keys,
        [
            "actuator.tau",
            "actuator.bias[1]",
            "measurement.sigma.x",
            "air.wind_x",
            "air.turbulence.sigma_u",
            "drag.beam.cd"
        ]
    );
    // The nominal: midpoints, the mean, the geometric mean.
    assert!((sc.actuator[0].tau - 0.05).abs() < 1e-15);
    assert_eq!(sc.air.as_ref().unwrap().wind_x, 2.0);
    let c = Campaign {
        scenario: sc,
        uncertainty: u,
        seed: 4,
    };
    let x = c
        .scenario
        .layout()
        .position(colift::model::Quantity::BallPosition);
    let mut seen = vec![];
    for i in 0..3 {
        let (plant, draws, applied) = c.plant_of(i);
        applied.unwrap();
        let air = plant.air.as_ref().unwrap();
        let written = [
            plant.actuator[0].tau,
            plant.actuator[1].bias,
            plant.measurement[x],
            air.wind_x,
            air.turbulence.as_ref().unwrap().sigma_u.unwrap(),
            plant.drag.unwrap().beam.cd,
        ];
        assert_eq!(
            draws, written,
            "sample {i}: each draw is written where it belongs"
        );
        assert_eq!(plant.actuator[1].tau, plant.actuator[0].tau);
        assert!((0.03..=0.07).contains(&written[0]) && (0.5..=1.5).contains(&written[4]));
        seen.push(draws);
    }
    assert!(seen[0] != seen[1] && seen[1] != seen[2]);
    // They run: every row filled, none refused.
    let r = c.collect(0..2, &RunOptions::default()).unwrap();
    for s in &r {
        assert_eq!(s.rows[0].stop, None);
        assert!(s.rows[0].get("min_cable_tension_n").is_some());
    }
    assert_ne!(key_values(&r[0].rows[0]), key_values(&r[1].rows[0]));
}

#[test]
fn bad_distributions_on_the_new_keys_exit_2_at_file_line_column() {
    let dir = tmp();
    // (section text, the token the error points at, a phrase of the message)
    let cases = [
        (
            "[actuator]\ntau = { dist = \"normal\", mean = 0.05, sd = -0.01 }\n",
            "-0.01",
            "`sd` = -0.01",
        ),
        (
            "[air]\nwind_x = { dist = \"uniform\", low = 3.0, high = 1.0 }\n",
            "3.0",
            "below `high`",
        ),
        (
            "[air]\nwind_x = 1.0\n\n[air.turbulence]\nsigma_u = { dist = \"gamma\", mean = 1.0 }\nsigma_w = 0.5\n",
            "\"gamma\"",
            "a distribution name",
        ),
        (
            "[air]\nseed = { dist = \"uniform\", low = 1, high = 9 }\n",
            "{",
            "not an uncertain parameter",
        ),
    ];
    for (i, (section, token, needle)) in cases.iter().enumerate() {
        let text = one_run("exact", 1.4, section);
        let file = dir.path().join(format!("bad{i}.toml"));
        std::fs::write(&file, &text).unwrap();
        let r = colift(&["montecarlo", file.to_str().unwrap(), "--samples", "2"]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{section}: {err}");
        let start = text.find(section).unwrap();
        let offset = start + section.find(token).unwrap();
        let line = text[..offset].lines().count() + usize::from(text[..offset].ends_with('\n'));
        let column = offset - text[..offset].rfind('\n').map_or(0, |n| n + 1) + 1;
        let at = format!("bad{i}.toml:{line}:{column}:");
        assert!(
            err.contains(&at) && err.contains(needle),
            "{section}: want {at} {needle}: {err}"
        );
    }
}

#[test]
fn the_built_in_campaigns_fly_fig5_in_turbulence_with_lagging_lifts() {
    use colift::campaign::builtin::{builtin, names};
    let mut sigmas = vec![];
    for name in names() {
        let c = builtin(&name, 1).unwrap();
        let sc = &c.scenario;
        assert_eq!(sc.name, name);
        sc.validate().unwrap();
        assert_eq!(sc.plant, colift::scenario::PlantKind::Exact);
        let air = sc.air.as_ref().unwrap();
        assert_eq!(air.wind_x, 5.0);
        assert!(
            sc.drag.unwrap().beam.cd > 0.0,
            "{name}: the wind needs drag to act"
        );
        assert_eq!(sc.actuator.len(), 2);
        assert!(sc.actuator.iter().all(|d| d.tau == 0.05));
        assert_eq!(c.uncertainty.params.len(), 5);
        assert!(c.streams().contains(&"air.turbulence".to_string()));
        let d = air.turbulence.as_ref().unwrap().model([5.0, 0.0]).unwrap();
        if name.starts_with("fig5-turbulence-") {
            sigmas.push(d.sigma_u);
        }
        if name == "fig5-uncertain" {
            let m = builtin("fig5-turbulence-moderate", 1).unwrap();
            assert_eq!(m.scenario.air, sc.air);
            assert_eq!(m.uncertainty, c.uncertainty);
        }
    }
    assert_eq!(sigmas.len(), 3);
    assert!(sigmas[0] < sigmas[1] && sigmas[1] < sigmas[2], "{sigmas:?}");
    let e = builtin("fig5-turbulence-extreme", 1).unwrap_err();
    assert!(e.to_string().contains("fig5-turbulence-severe"), "{e}");
}

/// Type-7 quantile of `v` (unsorted, the non-finite left out), written out again here so the
/// report's streamed quantiles are checked against a second computation from the rows.
fn type7(v: &[f64], q: f64) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    s.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let h = (s.len() - 1) as f64 * q;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(s.len() - 1);
    s[lo] + (h - lo as f64) * (s[hi] - s[lo])
}

/// A column of run `i`'s metric `m` over `results` (`None` where missing).
fn column(results: &[colift::campaign::SampleResult], i: usize, m: &str) -> Vec<Option<f64>> {
    results.iter().map(|r| r.rows[i].get(m)).collect()
}

/// The report of `results` from `b` (fed them), its replay the slice.
fn finish(
    b: &colift::campaign::ReportBuilder,
    results: &[colift::campaign::SampleResult],
) -> colift::campaign::CampaignReport {
    b.finish(&mut |visit| {
        for r in results {
            visit(&r.rows);
        }
        Ok(())
    })
    .unwrap()
}

/// The streamed report against the in-memory statistics of `colift::campaign::stats` over
/// the columns of the rows: the same numbers to the bit (quantiles type 7, paired
/// differences, Spearman, logistic fits), while the sketches are exact.
fn assert_report_equals_the_columns(
    report: &colift::campaign::CampaignReport,
    results: &[colift::campaign::SampleResult],
    meta: &colift::campaign::CampaignMeta,
) {
    use colift::campaign::report::KEY_METRICS;
    use colift::campaign::stats;
    let runs = meta.runs();
    for (i, run) in report.runs.iter().enumerate() {
        let falls = results
            .iter()
            .filter(|r| r.rows[i].get("fell") == Some(1.0));
        assert_eq!(run.falls, falls.count() as u64);
        for q in &run.quantiles {
            assert_eq!(q.rank_error, 0);
            let v: Vec<f64> = column(results, i, &q.metric)
                .into_iter()
                .flatten()
                .collect();
            assert_eq!(q.n, v.len());
            for (got, p) in [(q.p5, 0.05), (q.p50, 0.5), (q.p95, 0.95)] {
                assert_eq!(got, type7(&v, p), "{} {}", run.run, q.metric);
            }
        }
    }
    let mut k = 0;
    for a in 0..runs.len() {
        for b in a + 1..runs.len() {
            let pair = &report.pairs[k];
            for (j, m) in KEY_METRICS.iter().enumerate() {
                let d = stats::paired_difference(&column(results, a, m), &column(results, b, m));
                assert_eq!(pair.metrics[j].1, d, "{m}");
            }
            k += 1;
        }
    }
    for s in &report.sensitivity {
        let i = runs.iter().position(|r| *r == s.run).unwrap();
        let p = meta
            .parameters
            .iter()
            .position(|q| q.key == s.parameter)
            .unwrap();
        let x: Vec<f64> = results.iter().map(|r| r.rows[0].params[p]).collect();
        let fell: Vec<bool> = results
            .iter()
            .map(|r| r.rows[i].get("fell") == Some(1.0))
            .collect();
        let f: Vec<f64> = fell.iter().map(|&b| f64::from(u8::from(b))).collect();
        let peak: Vec<f64> = column(results, i, "peak_abs_x_m")
            .into_iter()
            .map(|v| v.unwrap_or(f64::INFINITY))
            .collect();
        let same = |a: f64, b: f64| a == b || (a.is_nan() && b.is_nan());
        assert!(same(s.with_fall, stats::spearman(&x, &f)), "{s:?}");
        assert!(same(s.with_peak, stats::spearman(&x, &peak)), "{s:?}");
        assert_eq!(s.logistic, stats::logistic_fit(&x, &fell), "{s:?}");
    }
}

#[test]
fn streamed_report_equals_the_rows_and_thinned_ecdf_is_within_half_a_step() {
    use colift::campaign::report::KEY_METRICS;
    use colift::campaign::ReportBuilder;
    let text = scenario(
        "paper-linear",
        2.0,
        UNCERTAIN,
        "{ dist = \"uniform\", low = -1.2, high = 1.2 }",
    );
    let (sc, u) = parse_uncertain("u.toml", &text, &WorkLimits::default()).unwrap();
    let c = Campaign {
        scenario: sc,
        uncertainty: u,
        seed: 9,
    };
    let n = 40;
    let results = c.collect(0..n, &RunOptions::default()).unwrap();
    let dir = tmp();
    colift::campaign::write_dir(dir.path(), &campaign_meta(&c, n), &results).unwrap();
    let (meta, back) = colift::campaign::read_dir(dir.path()).unwrap();
    assert_eq!(back, results, "the table reads back whole");
    let mut b = ReportBuilder::new(&meta);
    for r in &results {
        b.add(r);
    }
    // The replay streamed from the written table, as `colift montecarlo` does.
    let report = b
        .finish(&mut |visit| {
            colift::campaign::table::for_each_sample(dir.path(), &meta, false, &mut |r| {
                visit(&r.rows);
                Ok(())
            })
            .map_err(|e| e.to_string())
        })
        .unwrap();
    assert_eq!(
        report,
        colift::campaign::CampaignReport::compute(&meta, &back)
    );
    assert_eq!(report.rank_error, 0);
    assert!(report.markdown().contains("Exact quantiles (type 7)"));
    for r in &report.runs {
        assert!(r.tension.is_none(), "no cables on the linear plant");
    }
    assert_report_equals_the_columns(&report, &results, &meta);
    // Something to fit: some samples fall, not all, and a logistic fit exists.
    assert!(
        report.runs.iter().any(|r| r.falls > 0 && r.falls < n),
        "{:?}",
        report.runs
    );
    assert!(report.sensitivity.iter().any(|s| s.logistic.is_some()));
    // The peaks spread over the samples: the ECDFs are not trivial.
    for r in &report.runs {
        assert!(r.quantiles[0].p5 < r.quantiles[0].p95, "{r:?}");
    }
    // At most `max` points a curve: every value when they fit, else order statistics whose
    // ECDF is within 1 / (2 max) of the exact one at every value.
    let all = b.ecdf(100);
    assert!(all.exact);
    for (j, m) in KEY_METRICS.iter().enumerate() {
        for i in 0..2 {
            let mut v: Vec<f64> = column(&results, i, m).into_iter().flatten().collect();
            v.sort_by(f64::total_cmp);
            assert_eq!(all.values[j][i], v, "{m}");
        }
    }
    let max = 7;
    let thin = b.ecdf(max);
    assert!(!thin.exact);
    for i in 0..2 {
        for (j, m) in KEY_METRICS.iter().enumerate() {
            let exact: Vec<f64> = column(&results, i, m).into_iter().flatten().collect();
            let t = &thin.values[j][i];
            assert_eq!(t.len(), max);
            for &x in &exact {
                let f = exact.iter().filter(|&&v| v <= x).count() as f64 / exact.len() as f64;
                let ft = t.iter().filter(|&&v| v <= x).count() as f64 / max as f64;
                assert!(
                    (f - ft).abs() <= 0.5 / max as f64 + 1e-12,
                    "{m}: {f} vs {ft}"
                );
            }
        }
    }
    // A sketch of 8 values a level on the same samples: quantiles within its stated bound.
    let mut small = ReportBuilder::with_sketch(&meta, 8);
    for r in &results {
        small.add(r);
    }
    let sketched = finish(&small, &results);
    assert!(sketched.rank_error > 0);
    assert!(sketched
        .markdown()
        .contains("from a deterministic quantile sketch"));
    for (i, run) in sketched.runs.iter().enumerate() {
        for q in &run.quantiles {
            let mut v: Vec<f64> = column(&results, i, &q.metric)
                .into_iter()
                .flatten()
                .collect();
            v.sort_by(f64::total_cmp);
            let e = q.rank_error as usize;
            for (got, p) in [(q.p5, 0.05), (q.p50, 0.5), (q.p95, 0.95)] {
                let j = ((v.len() - 1) as f64 * p).floor() as usize;
                let (lo, hi) = (v[j.saturating_sub(e)], v[(j + 1 + e).min(v.len() - 1)]);
                assert!(
                    got >= lo && got <= hi,
                    "{}: {got} not in [{lo}, {hi}]",
                    q.metric
                );
            }
        }
    }
    // Counts, paired differences and logistic fits do not depend on the sketch.
    assert_eq!(sketched.pairs, report.pairs);
    for (a, b) in sketched.sensitivity.iter().zip(&report.sensitivity) {
        assert_eq!(a.logistic, b.logistic);
    }
}

/// Synthetic rows of `meta`'s campaign (two runs): sample `i` draws its parameters and
/// outcomes from `Stream::new(seed, i, "test-rows")`; run 1 falls more often and peaks higher.
fn synthetic(meta: &colift::campaign::CampaignMeta, i: u64) -> colift::campaign::SampleResult {
    use colift::campaign::table::{metric_index, METRICS};
    let mut st = colift::random::Stream::new(3, i, "test-rows");
    let params: Vec<f64> = meta.parameters.iter().map(|_| st.normal()).collect();
    let rows = meta
        .runs()
        .iter()
        .enumerate()
        .map(|(r, label)| {
            let mut values = vec![None; METRICS.len()];
            let peak = (0.8 + 0.3 * r as f64 + 0.3 * params[0] + 0.2 * st.normal()).abs();
            values[metric_index("fell")] = Some(if peak > 1.0 { 1.0 } else { 0.0 });
            values[metric_index("peak_abs_x_m")] = Some(peak);
            for m in colift::campaign::report::KEY_METRICS.iter().skip(1) {
                values[metric_index(m)] = Some(st.uniform() + r as f64);
            }
            colift::campaign::Row {
                sample: i,
                run: label.clone(),
                params: params.clone(),
                values,
                stop: None,
            }
        })
        .collect();
    colift::campaign::SampleResult {
        sample: i,
        rows,
        series: vec![],
    }
}

#[test]
fn the_report_holds_a_bounded_number_of_values_and_its_sketched_answers_keep_their_bounds() {
    use colift::campaign::sketch::SKETCH_K;
    use colift::campaign::ReportBuilder;
    let text = scenario("paper-linear", 2.0, UNCERTAIN, "0.0");
    let (sc, u) = parse_uncertain("u.toml", &text, &WorkLimits::default()).unwrap();
    let c = Campaign {
        scenario: sc,
        uncertainty: u,
        seed: 9,
    };
    let n = 40_000u64;
    let meta = campaign_meta(&c, n);
    let mut b = ReportBuilder::new(&meta);
    let mut held = vec![];
    let results: Vec<_> = (0..n).map(|i| synthetic(&meta, i)).collect();
    for r in &results {
        b.add(r);
        if [1_000, 10_000, 40_000].contains(&(r.sample + 1)) {
            held.push(b.retained());
        }
    }
    // 16 metric sketches (8 per run) and 4 parameter sketches: at most k + 1 values on each
    // of floor(log2(N / k)) + 2 levels, whatever the number of samples (the columns it
    // replaced held 8 (8 R + P) bytes a sample: 6.7 MB here).
    let sketches = 2 * 8 + meta.parameters.len();
    let levels = ((n as f64 / SKETCH_K as f64).log2().floor() + 2.0) as usize;
    assert!(held[2] <= sketches * (SKETCH_K + 1) * levels, "{held:?}");
    assert!(held[2] < 2 * held[1], "{held:?}: grows with log N at most");
    let report = finish(&b, &results);
    let e = report.rank_error;
    assert!(e > 0 && (e as f64) < n as f64 * levels as f64 / SKETCH_K as f64);
    // Quantiles within the bound of the exact ones, the rank correlations within
    // 4 sqrt(12) E / N (each rank moved by at most E; centred ranks have norm N sqrt(N/12)).
    for (i, run) in report.runs.iter().enumerate() {
        for q in &run.quantiles {
            let mut v: Vec<f64> = column(&results, i, &q.metric)
                .into_iter()
                .flatten()
                .collect();
            v.sort_by(f64::total_cmp);
            let e = q.rank_error as usize;
            assert!(e <= report.rank_error as usize);
            for (got, p) in [(q.p5, 0.05), (q.p50, 0.5), (q.p95, 0.95)] {
                let j = ((v.len() - 1) as f64 * p).floor() as usize;
                let (lo, hi) = (v[j.saturating_sub(e)], v[(j + 1 + e).min(v.len() - 1)]);
                assert!(
                    got >= lo && got <= hi,
                    "{}: {got} not in [{lo}, {hi}]",
                    q.metric
                );
            }
        }
    }
    let tol = 4.0 * 12f64.sqrt() * e as f64 / n as f64;
    for s in &report.sensitivity {
        let i = meta.runs().iter().position(|r| *r == s.run).unwrap();
        let p = meta
            .parameters
            .iter()
            .position(|q| q.key == s.parameter)
            .unwrap();
        let x: Vec<f64> = results.iter().map(|r| r.rows[0].params[p]).collect();
        let fell: Vec<bool> = results
            .iter()
            .map(|r| r.rows[i].get("fell") == Some(1.0))
            .collect();
        let f: Vec<f64> = fell.iter().map(|&b| f64::from(u8::from(b))).collect();
        let peak: Vec<f64> = column(&results, i, "peak_abs_x_m")
            .into_iter()
            .map(|v| v.unwrap())
            .collect();
        let (sf, sp) = (
            colift::campaign::stats::spearman(&x, &f),
            colift::campaign::stats::spearman(&x, &peak),
        );
        assert!((s.with_fall - sf).abs() <= tol, "{s:?} vs {sf}, tol {tol}");
        assert!((s.with_peak - sp).abs() <= tol, "{s:?} vs {sp}, tol {tol}");
        // The logistic fit needs no sketch: the same as the in-memory fit.
        assert_eq!(s.logistic, colift::campaign::stats::logistic_fit(&x, &fell));
    }
    // The first parameter drives the peak and the fall: found.
    let first = &report.sensitivity[0];
    assert!(
        first.with_peak > 0.5 && first.logistic.unwrap().slope.low > 0.0,
        "{first:?}"
    );
    let ecdf = b.ecdf(colift::campaign::report::ECDF_POINTS);
    assert!(!ecdf.exact && ecdf.values[0][0].len() == colift::campaign::report::ECDF_POINTS);
}

/// The description `colift montecarlo` writes for samples `0..n` of `c`.
fn campaign_meta(c: &Campaign, n: u64) -> colift::campaign::CampaignMeta {
    colift::campaign::CampaignMeta {
        format: colift::campaign::table::FORMAT.into(),
        scenario: colift::scenario::ScenarioFile::from_scenario(&c.scenario),
        seed: c.seed,
        start: 0,
        end: n,
        series_below: RunOptions::default().series_below,
        parameters: c
            .uncertainty
            .params
            .iter()
            .map(|p| colift::campaign::table::ParamMeta {
                key: p.key.clone(),
                dist: p.dist,
            })
            .collect(),
        streams: c.streams(),
    }
}
