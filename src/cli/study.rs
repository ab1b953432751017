//! The study-level commands: `compare` (the experiments on the physical plant), `bench`
//! (the study's Table II) and `reproduce` (the report).

use super::{internal, metric_cells, run_columns, write_json, Failure};
use colift::model::{Ball, Multibody, Quantity, Slips, Variant};
use colift::report::{
    run_csv, write_atomic, write_figure, Claim, Experiments, Figure, Metrics, Table, TimingStats,
};
use colift::scenario::{builtin, PlantKind, Scenario, BUILTINS};
use colift::sim::{MultibodyPlant, Simulator, MULTIBODY_TOLERANCES};
use colift::Real;
use std::path::Path;

/// The plant and design-model pairs `compare` and `reproduce` run the study on.
const SETTINGS: [(PlantKind, Variant); 3] = [
    (PlantKind::PaperLinear, Variant::Paper),
    (PlantKind::Exact, Variant::Paper),
    (PlantKind::Exact, Variant::Exact),
];

/// Short name of a plant and design pair: `exact/paper` (plant / design).
fn setting_name(plant: PlantKind, design: Variant) -> String {
    format!("{}/{}", plant.name(), design_name(design))
}

fn design_name(design: Variant) -> &'static str {
    match design {
        Variant::Paper => "paper",
        Variant::Exact => "exact",
    }
}

/// One setting's experiments, run.
struct SettingRuns {
    plant: PlantKind,
    design: Variant,
    experiments: Vec<(Scenario, Vec<(String, colift::sim::Run)>)>,
}

impl SettingRuns {
    fn claims(&self) -> Vec<Claim> {
        Experiments {
            runs: self
                .experiments
                .iter()
                .flat_map(|(s, runs)| runs.iter().map(move |(l, r)| (s, l.as_str(), r)))
                .collect(),
        }
        .claims()
    }
}

/// Runs the study's experiments in every setting, advancing `bar` once per experiment.
fn run_settings(
    settings: &[(PlantKind, Variant)],
    bar: &indicatif::ProgressBar,
) -> Result<Vec<SettingRuns>, Failure> {
    let mut out = vec![];
    for &(plant, design) in settings {
        let mut experiments = vec![];
        for name in BUILTINS {
            bar.set_message(format!("{name} {}", setting_name(plant, design)));
            let mut sc = builtin(name)?;
            sc.plant = plant;
            sc.design = design;
            let runs = sc.execute()?;
            experiments.push((sc, runs));
            bar.inc(1);
        }
        out.push(SettingRuns {
            plant,
            design,
            experiments,
        });
    }
    Ok(out)
}

/// Every run of every setting as one table (setting, scenario, run, figures); writes the
/// CSVs under `dir/<plant>-<design>/<scenario>/`.
fn runs_table(results: &[SettingRuns], dir: &Path) -> Result<Table, Failure> {
    // The study's experiments: two drones.
    let mut table = Table::new(
        ["plant/design", "scenario", "run"]
            .map(String::from)
            .into_iter()
            .chain(run_columns(2)),
    );
    for set in results {
        let sub = dir.join(format!("{}-{}", set.plant.name(), design_name(set.design)));
        for (sc, runs) in &set.experiments {
            for (label, run) in runs {
                write_atomic(
                    &sub.join(&sc.name).join(format!("{label}.csv")),
                    run_csv(sc.layout(), run).as_bytes(),
                )
                .map_err(internal)?;
                let m = Metrics::of(run, sc.layout(), &sc.input_bounds);
                table.row(
                    [
                        setting_name(set.plant, set.design),
                        sc.name.clone(),
                        label.clone(),
                    ]
                    .into_iter()
                    .chain(metric_cells(&m)),
                );
            }
        }
    }
    Ok(table)
}

/// The claims, one row each, with colift's figure and verdict in every setting.
fn claims_table(results: &[SettingRuns]) -> (Table, Vec<Vec<Claim>>) {
    let claims: Vec<Vec<Claim>> = results.iter().map(SettingRuns::claims).collect();
    let mut header = vec!["claim".to_string(), "study".to_string()];
    header.extend(results.iter().map(|s| setting_name(s.plant, s.design)));
    let mut table = Table::new(header);
    for (i, c) in claims[0].iter().enumerate() {
        let mut row = vec![c.statement.to_string(), c.study.clone()];
        for set in &claims {
            row.push(set.get(i).map_or("-".into(), |c| {
                format!("{} {}", if c.reproduced { "yes:" } else { "no:" }, c.ours)
            }));
        }
        table.row(row);
    }
    (table, claims)
}

pub(super) fn compare(out: &Path) -> Result<(), Failure> {
    let bar = progress(SETTINGS.len() * BUILTINS.len())?;
    let results = run_settings(&SETTINGS, &bar)?;
    bar.finish_and_clear();
    let dir = out.join("compare");
    let runs = runs_table(&results, &dir)?;
    let (claims, verdicts) = claims_table(&results);
    let notes = consistency_notes(&results);
    let md = format!(
        "# The study's experiments on the physical plant\n\nSettings are plant/design model: `paper-linear/paper` is the study's own set-up; `exact/paper` runs the study's controllers (designed on its model) on the exact nonlinear plant; `exact/exact` designs them on the exact model's linearization.\n\n## Claims\n\n{}\n## Runs\n\n{}\n## Consistent starts\n\n{}\n",
        claims.markdown(),
        runs.markdown(),
        notes.concat()
    );
    write_atomic(&dir.join("compare.md"), md.as_bytes()).map_err(internal)?;
    write_json(
        &dir.join("compare.json"),
        &settings_json(&results, &verdicts),
    )?;
    println!("The study's claims in each setting (plant/design model)\n");
    print!("{claims}");
    println!("\nEvery run\n");
    print!("{runs}");
    println!("\nwrote {}", dir.display());
    Ok(())
}

/// The study's Table II (MATLAB on an i7), ms: average, maximum, minimum.
const STUDY_TABLE2: [(&str, [Real; 3]); 2] = [
    ("LQR", [0.01225, 0.0338, 0.00798]),
    ("MPC", [5.8, 6.8, 4.9]),
];

/// Per-step controller times over the fig3 and fig5 loops on the discrete plant.
struct Table2 {
    repeat: usize,
    machine: String,
    /// LQR, MPC.
    stats: Vec<TimingStats>,
}

impl Table2 {
    /// Runs fig3 and fig5 `repeat` times each, advancing `bar` once per repetition.
    fn measure(repeat: usize, bar: &indicatif::ProgressBar) -> Result<Self, Failure> {
        // times[controller][run][repetition]: the step times of each repetition of each run.
        let mut times: [Vec<Vec<Vec<u64>>>; 2] = [vec![], vec![]];
        for name in ["fig3", "fig5"] {
            bar.set_message(format!("table2 {name}"));
            let mut sc = builtin(name)?;
            sc.plant = PlantKind::Discrete;
            let mut controllers = sc.controllers()?;
            let mut reps = vec![vec![]; controllers.len()];
            for _ in 0..repeat {
                for (c, r) in controllers.iter_mut().zip(&mut reps) {
                    let mut ns = vec![];
                    sc.run_one(c.as_mut(), &mut |s| ns.push(s.step_ns))?;
                    r.push(ns);
                }
                bar.inc(1);
            }
            for (spec, r) in sc.runs.iter().zip(reps) {
                let is_mpc = matches!(spec.controller, colift::scenario::ControllerSpec::Mpc(_));
                times[usize::from(is_mpc)].push(r);
            }
        }
        let stats = times
            .iter()
            .map(|runs| TimingStats::from_runs(runs))
            .collect();
        Ok(Table2 {
            repeat,
            machine: machine_name(),
            stats,
        })
    }

    fn table(&self) -> Table {
        let mut table = Table::new([
            "controller",
            "steps",
            "avg us",
            "max us",
            "min us",
            "median us",
            "p99 us",
            "worst step us",
            "study avg us",
            "study max us",
            "study min us",
            "avg ratio",
        ]);
        for ((name, study), s) in STUDY_TABLE2.iter().zip(&self.stats) {
            let us = study.map(|v| v * 1000.0);
            table.row([
                name.to_string(),
                s.steps.to_string(),
                format!("{:.3}", s.mean_us),
                format!("{:.3}", s.max_us),
                format!("{:.3}", s.min_us),
                format!("{:.3}", s.median_us),
                format!("{:.3}", s.p99_us),
                s.worst_step_us.map_or("-".into(), |w| format!("{w:.3}")),
                format!("{:.2}", us[0]),
                format!("{:.2}", us[1]),
                format!("{:.2}", us[2]),
                format!("{:.0}x", us[0] / s.mean_us),
            ]);
        }
        table
    }

    /// What the table's numbers are, in one paragraph.
    fn legend(&self) -> String {
        format!(
            "{} repetitions of fig3 and fig5 on the discrete plant, on {}; the study: MATLAB on an Intel i7. Worst step: the slowest step's median over the repetitions (max includes the operating system's preemptions).",
            self.repeat, self.machine
        )
    }

    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "machine": self.machine,
            "repeat": self.repeat,
            "lqr": self.stats[0],
            "mpc": self.stats[1],
            "study_ms": { "lqr": STUDY_TABLE2[0].1, "mpc": STUDY_TABLE2[1].1 },
        })
    }
}

fn progress(len: usize) -> Result<indicatif::ProgressBar, Failure> {
    let bar = indicatif::ProgressBar::new(len as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg:>24} [{bar:40}] {pos}/{len}")
            .map_err(internal)?,
    );
    Ok(bar)
}

pub(super) fn bench(repeat: usize, out: &Path) -> Result<(), Failure> {
    let bar = progress(2 * repeat)?;
    let t2 = Table2::measure(repeat, &bar)?;
    bar.finish_and_clear();
    let table = t2.table();
    let md = format!(
        "# Per-step controller time (the study's Table II)\n\n{}\n\n{}",
        t2.legend(),
        table.markdown()
    );
    let dir = out.join("bench");
    write_atomic(&dir.join("table2.md"), md.as_bytes()).map_err(internal)?;
    write_json(&dir.join("table2.json"), &t2.json())?;
    println!("{}\n", t2.legend());
    print!("{table}");
    println!("\nwrote {}", dir.display());
    Ok(())
}

/// CPU model from /proc/cpuinfo, or the architecture.
pub(super) fn machine_name() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string())
}

/// The effect of each of the study's slips alone: the linearization's unstable pole and
/// swing mode, and fig3's LQR (designed on the study's model, as in the study) on the
/// nonlinear plant with just those slips.
#[derive(serde::Serialize)]
struct SlipEffect {
    slips: Slips,
    /// Largest real part of the linearization's poles, 1/s (the ball's divergence).
    unstable_pole: Real,
    /// Largest imaginary part, rad/s (the load's swing).
    swing_frequency: Real,
    /// fig3 LQR on that plant.
    lqr_first_fall: Option<Real>,
    lqr_peak_ball: Real,
    lqr_f1_min: Real,
}

fn slip_effects(bar: &indicatif::ProgressBar) -> Result<Vec<SlipEffect>, Failure> {
    let mut sc = builtin("fig3")?;
    sc.runs.retain(|r| r.label == "lqr");
    let design = sc.design(sc.ts)?;
    let mut out = vec![];
    for (double_beam_mass, open_chain) in
        [(true, true), (false, true), (true, false), (false, false)]
    {
        let slips = Slips {
            double_beam_mass,
            open_chain,
        };
        bar.set_message("the study's slips");
        let model = Multibody::with_slips(&sc.params, slips, Ball::Sliding).map_err(internal)?;
        let poles = colift::lti::sorted_eigenvalues(&model.linearize().map_err(internal)?.minimal.a);
        let mut plant = MultibodyPlant::new("slips", model, sc.ts, MULTIBODY_TOLERANCES);
        let mut controller = sc.controller(0, &design)?;
        let run = Simulator {
            plant: &mut plant,
            controller: controller.as_mut(),
            ts: sc.ts,
            ball: (
                sc.layout().position(Quantity::BallPosition),
                sc.params.half_length,
            ),
        }
        .run(&sc.x0, &sc.x_ref, sc.duration, &sc.events);
        let m = Metrics::of(&run, sc.layout(), &sc.input_bounds);
        out.push(SlipEffect {
            slips,
            unstable_pole: poles
                .iter()
                .map(|p| p.re)
                .fold(Real::NEG_INFINITY, Real::max),
            swing_frequency: poles.iter().map(|p| p.im).fold(0.0, Real::max),
            lqr_first_fall: m.first_crossing,
            lqr_peak_ball: m.peak_ball.value,
            lqr_f1_min: m.input_range[0][0],
        });
        bar.inc(1);
    }
    Ok(out)
}

/// Every setting's claims and runs (metrics, notes, why a run stopped) as JSON.
fn settings_json(results: &[SettingRuns], verdicts: &[Vec<Claim>]) -> serde_json::Value {
    let settings: Vec<_> = results
        .iter()
        .zip(verdicts)
        .map(|(set, claims)| {
            let runs: Vec<_> = set
                .experiments
                .iter()
                .flat_map(|(sc, runs)| {
                    runs.iter().map(move |(l, r)| {
                        serde_json::json!({
                            "scenario": sc.name,
                            "run": l,
                            "metrics": Metrics::of(r, sc.layout(), &sc.input_bounds),
                            "notes": r.notes,
                            "stopped": r.stopped,
                        })
                    })
                })
                .collect();
            serde_json::json!({
                "plant": set.plant,
                "design": set.design,
                "claims": claims,
                "runs": runs,
            })
        })
        .collect();
    serde_json::Value::Array(settings)
}

/// What the plants changed to make starts and events consistent, once per setting and
/// experiment (every run of an experiment starts alike), as Markdown list items.
fn consistency_notes(results: &[SettingRuns]) -> Vec<String> {
    let mut notes = vec![];
    for set in results {
        for (sc, runs) in &set.experiments {
            if let Some((_, run)) = runs.first() {
                for n in &run.notes {
                    notes.push(format!(
                        "- {} {}: {n}\n",
                        setting_name(set.plant, set.design),
                        sc.name
                    ));
                }
            }
        }
    }
    notes
}

/// Markers around the machine-dependent part of REPORT.md.
pub const TIMING_BEGIN: &str = "<!-- timing: machine-dependent -->";
/// End of the machine-dependent part of REPORT.md.
pub const TIMING_END: &str = "<!-- /timing -->";

/// Figure file stems per setting: the study's set-up, then the exact plant.
fn figure_stem(scenario: &str, set: &SettingRuns) -> String {
    match (set.plant, set.design) {
        (PlantKind::Exact, Variant::Paper) => format!("{scenario}-exact"),
        (PlantKind::Exact, Variant::Exact) => format!("{scenario}-exact-design"),
        _ => scenario.to_string(),
    }
}

pub(super) fn reproduce(out: &Path, repeat: usize) -> Result<(), Failure> {
    let started = std::time::Instant::now();
    let bar = progress(SETTINGS.len() * BUILTINS.len() * 2 + 4 + 2 * repeat)?;
    let results = run_settings(&SETTINGS, &bar)?;
    // Figures.
    let mut figures = vec![];
    for set in &results {
        for (sc, runs) in &set.experiments {
            bar.set_message(format!("figure {}", figure_stem(&sc.name, set)));
            let stem = figure_stem(&sc.name, set);
            let fig = Figure {
                title: format!(
                    "{}: plant {}, controllers designed on the {} model",
                    sc.name,
                    set.plant.name(),
                    design_name(set.design)
                ),
                layout: sc.layout(),
                half_length: sc.params.half_length,
                bounds: &sc.input_bounds,
                runs: runs.iter().map(|(l, r)| (l.as_str(), r)).collect(),
                events: event_times(sc),
            };
            write_figure(&out.join("figures").join(&stem), &fig).map_err(internal)?;
            figures.push((stem, sc.name.clone(), setting_name(set.plant, set.design)));
            bar.inc(1);
        }
    }
    let slips = slip_effects(&bar)?;
    let t2 = Table2::measure(repeat, &bar)?;
    bar.finish_and_clear();
    let runs = runs_table(&results, &out.join("runs"))?;
    let (claims_all, verdicts) = claims_table(&results);
    // The study's own set-up, claim by claim.
    let mut claims = Table::new(["claim", "study", "colift", "reproduced", "why"]);
    for c in &verdicts[0] {
        claims.row([
            c.statement.to_string(),
            c.study.clone(),
            c.ours.clone(),
            if c.reproduced { "yes" } else { "no" }.to_string(),
            c.why.clone(),
        ]);
    }
    let mut slip_table = Table::new([
        "beam mass in T",
        "beam length",
        "unstable pole 1/s",
        "swing rad/s",
        "fig3 LQR 1st fall s",
        "peak |x| m",
        "F1 min N",
    ]);
    for s in &slips {
        slip_table.row([
            if s.slips.double_beam_mass {
                "2 m_B (study)"
            } else {
                "m_B"
            }
            .to_string(),
            if s.slips.open_chain {
                "free (study)"
            } else {
                "closed"
            }
            .to_string(),
            format!("{:.4}", s.unstable_pole),
            format!("{:.4}", s.swing_frequency),
            s.lqr_first_fall.map_or("-".into(), |t| format!("{t:.2}")),
            format!("{:.3}", s.lqr_peak_ball),
            format!("{:.1}", s.lqr_f1_min),
        ]);
    }
    let p = &results[0].experiments[0].0;
    let mpc = p.runs.iter().find_map(|r| match &r.controller {
        colift::scenario::ControllerSpec::Mpc(m) => Some(m.clone()),
        _ => None,
    });
    let softening = match mpc.as_ref().and_then(|m| m.state_bounds.first()) {
        Some(b) => match b.softness {
            colift::control::Softness::Hard => "hard".to_string(),
            colift::control::Softness::Soft { l1, quadratic } => {
                format!("soft: L1 weight {l1}, quadratic weight {quadratic}")
            }
        },
        None => "none".into(),
    };
    let mut setup = Table::new(["quantity", "value"]);
    for (k, v) in [
        ("ball mass m_b", format!("{} kg", p.params.m_ball)),
        ("beam mass m_B", format!("{} kg", p.params.m_beam)),
        (
            "beam length 2L",
            format!("{} m", 2.0 * p.params.half_length),
        ),
        ("drone masses", format!("{:?} kg", p.params.m_drones)),
        ("cable length h", format!("{} m", p.params.cable)),
        ("cable damping mu", format!("{} 1/s", p.params.damping)),
        ("gravity g", format!("{} m/s^2", p.params.gravity)),
        ("sampling Ts (ZOH)", format!("{} s", p.ts)),
        (
            "LQR",
            "Q = I_10, R = 0.004 I_2 (fig4: 0.008, 0.004, 0.001)".into(),
        ),
        (
            "MPC",
            format!(
                "N = {}, Q = I_10, R = 0.004 I_2, no terminal cost",
                mpc.as_ref().map_or(0, |m| m.horizon)
            ),
        ),
        (
            "bounds",
            format!(
                "F_i in [{}, {}] N (hard), |x| <= {} m ({softening})",
                p.input_bounds.lower[0], p.input_bounds.upper[0], p.params.half_length
            ),
        ),
        (
            "start, references",
            "z1 = 4.5 m, z2 = 3.5 m, rest 0; z_ref = 2 m".into(),
        ),
    ] {
        setup.row([k.to_string(), v]);
    }
    let notes = consistency_notes(&results);
    let figure_list: String = figures
        .iter()
        .map(|(stem, sc, set)| {
            format!("- {sc} on {set}: [PNG](figures/{stem}.png), [SVG](figures/{stem}.svg)\n")
        })
        .collect();
    let csv_list: String = results
        .iter()
        .flat_map(|set| {
            set.experiments.iter().flat_map(move |(sc, runs)| {
                runs.iter().map(move |(l, _)| {
                    let path = format!(
                        "runs/{}-{}/{}/{l}.csv",
                        set.plant.name(),
                        design_name(set.design),
                        sc.name
                    );
                    format!(
                        "[{}/{}/{l}]({path})",
                        setting_name(set.plant, set.design),
                        sc.name
                    )
                })
            })
        })
        .collect::<Vec<_>>()
        .join(", ");
    let report = format!(
        "# colift: reproduction of \"Optimal control strategies for load carrying drones\"\n\n\
         Generated by `colift reproduce` (colift {version}). Every figure below is colift's own, \
         measured; the study's figures are quoted beside them. Differences are findings: the \
         model is never tuned to hit the study's numbers.\n\n\
         ## Set-up\n\n{setup}\n\
         Plants: `paper-linear` is the study's linear model (integrated exactly, 40 sub-steps per \
         hold); `exact` is the nonlinear multibody model with the true beam inertia and the \
         closed chain (Dormand-Prince 5(4), projected onto the constraints). Controllers are \
         designed on the study's linear model (`paper`) or on the exact model's linearization \
         (`exact`).\n\n\
         ## The study's claims on the study's model\n\n{claims}\n\
         ## The same claims on the physical plant\n\n{claims_all}\n\
         ## The two slips of the study's model\n\n\
         The study's Lagrangian counts the beam's mass twice in its kinetic energy and does not \
         enforce the beam length between the two cable ends. Each slip alone, on the nonlinear \
         model (the linearization's poles, and fig3's LQR designed on the study's model run on \
         that plant). The first row is the study's model itself, integrated nonlinearly; on \
         its linearization (the study's set-up) the LQR's ball falls at {linear_fall}.\n\n{slip_table}\n\
         ## Table II: per-step execution time\n\n{TIMING_BEGIN}\n{legend}\n\n{timing}{TIMING_END}\n\n\
         ## Figures\n\n{figure_list}\n\
         ## Every run\n\n{runs}\n\
         CSV files: {csv_list}.\n\n\
         ## Consistent starts\n\n{notes}",
        version = env!("CARGO_PKG_VERSION"),
        setup = setup.markdown(),
        claims = claims.markdown(),
        claims_all = claims_all.markdown(),
        slip_table = slip_table.markdown(),
        linear_fall = verdicts[0].first().map_or("-".to_string(), |c| c.ours.clone()),
        legend = t2.legend(),
        timing = t2.table().markdown(),
        runs = runs.markdown(),
        notes = notes.concat(),
    );
    write_atomic(&out.join("REPORT.md"), report.as_bytes()).map_err(internal)?;
    let summary = serde_json::json!({
        "colift_version": env!("CARGO_PKG_VERSION"),
        "settings": settings_json(&results, &verdicts),
        "slips": slips,
        "figures": figures.iter().map(|(stem, _, _)| format!("figures/{stem}.png")).collect::<Vec<_>>(),
        "timing": t2.json(),
    });
    write_json(&out.join("summary.json"), &summary)?;
    println!(
        "The study's claims on its own model (full report: {})\n",
        out.join("REPORT.md").display()
    );
    print!("{}", claims_short(&verdicts[0]));
    println!("\nTable II: {}\n", t2.legend());
    print!("{}", t2.table());
    println!(
        "\n{} figures, {} runs; {:.1} s",
        figures.len() * 2,
        results
            .iter()
            .map(|s| s.experiments.iter().map(|e| e.1.len()).sum::<usize>())
            .sum::<usize>(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The claims as a terse terminal table.
fn claims_short(claims: &[Claim]) -> Table {
    let mut t = Table::new(["claim", "study", "colift", "ok"]);
    for c in claims {
        t.row([
            c.id.to_string(),
            c.study.clone(),
            c.ours.clone(),
            if c.reproduced { "yes" } else { "no" }.to_string(),
        ]);
    }
    t
}

/// Distinct times of a scenario's events.
fn event_times(sc: &Scenario) -> Vec<Real> {
    let mut t: Vec<Real> = sc.events.iter().map(|e| e.t).collect();
    t.dedup();
    t
}
