//! The study's results as text: REPORT.md, compare.md, Table II, the slack sweep and the
//! terminal summaries. Every number comes from the typed results; nothing here runs.

use super::{Claim, SettingResult, SlackSweep, SlipEffect, Study, Table2};
use crate::report::{metric_cells, run_columns, Table};
use crate::scenario::CONTINUOUS_SUBSTEPS;

/// Markers around the machine-dependent part of REPORT.md.
pub const TIMING_BEGIN: &str = "<!-- timing: machine-dependent -->";
/// End of the machine-dependent part of REPORT.md.
pub const TIMING_END: &str = "<!-- /timing -->";

/// `yes` or `no`.
fn yes(b: bool) -> &'static str {
    if b {
        "yes"
    } else {
        "no"
    }
}

/// Every run of every setting (setting, scenario, run, figures).
pub fn runs_table(settings: &[SettingResult]) -> Table {
    // The study's experiments: two drones.
    let mut table = Table::new(
        ["plant/design", "scenario", "run"]
            .map(String::from)
            .into_iter()
            .chain(run_columns(2)),
    );
    for set in settings {
        for r in &set.runs {
            table.row(
                [set.setting().name(), r.scenario.clone(), r.run.clone()]
                    .into_iter()
                    .chain(metric_cells(&r.metrics)),
            );
        }
    }
    table
}

/// The claims, one row each, with colift's figure and verdict in every setting (the
/// first setting's claims give the rows).
pub fn claims_by_setting(settings: &[SettingResult]) -> Table {
    let mut header = vec!["claim".to_string(), "study".to_string()];
    header.extend(settings.iter().map(|s| s.setting().name()));
    let mut table = Table::new(header);
    if let Some(first) = settings.first() {
        for c in &first.claims {
            let mut row = vec![c.statement.to_string(), c.study.clone()];
            for set in settings {
                row.push(
                    set.claims
                        .iter()
                        .find(|d| d.id == c.id)
                        .map_or("-".into(), |d| format!("{}: {}", yes(d.reproduced), d.ours)),
                );
            }
            table.row(row);
        }
    }
    table
}

/// One setting's claims with the study's figure, colift's, the verdict and why.
pub fn claims_table(claims: &[Claim]) -> Table {
    let mut t = Table::new(["claim", "study", "colift", "reproduced", "why"]);
    for c in claims {
        t.row([
            c.statement.to_string(),
            c.study.clone(),
            c.ours.clone(),
            yes(c.reproduced).to_string(),
            c.why.clone(),
        ]);
    }
    t
}

/// The claims as a terse terminal table.
pub fn claims_short(claims: &[Claim]) -> Table {
    let mut t = Table::new(["claim", "study", "colift", "ok"]);
    for c in claims {
        t.row([
            c.id.as_str().to_string(),
            c.study.clone(),
            c.ours.clone(),
            yes(c.reproduced).to_string(),
        ]);
    }
    t
}

/// The slips, one row per combination.
pub fn slips_table(slips: &[SlipEffect]) -> Table {
    let mut t = Table::new([
        "beam mass in T",
        "beam length",
        "unstable pole 1/s",
        "swing rad/s",
        "fig3 LQR 1st fall s",
        "peak |x| m",
        "F1 min N",
    ]);
    for s in slips {
        t.row([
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
    t
}

/// What went into the first setting's consistent starts, once per setting and experiment
/// (every run of an experiment starts alike), as Markdown list items.
fn consistency_notes(settings: &[SettingResult]) -> String {
    let mut notes = String::new();
    for set in settings {
        for s in &set.scenarios {
            if let Some(run) = set.runs_of(s.experiment).next() {
                for n in &run.notes {
                    notes.push_str(&format!(
                        "- {} {}: {n}\n",
                        set.setting().name(),
                        run.scenario
                    ));
                }
            }
        }
    }
    notes
}

impl Table2 {
    /// The table: colift's step times beside the study's, us.
    pub fn table(&self) -> Table {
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
            "median ratio",
            "preempted",
        ]);
        for (name, study, s) in [
            ("LQR", self.study_ms.lqr, &self.lqr),
            ("MPC", self.study_ms.mpc, &self.mpc),
        ] {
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
                // The median: preemptions move the mean by a factor of five between runs.
                format!("{:.0}x", us[0] / s.median_us),
                super::timing::preempted(s).map_or("no".into(), |f| format!("max {f:.0}x p99")),
            ]);
        }
        table
    }

    /// What the table's numbers are, in one paragraph.
    pub fn legend(&self) -> String {
        format!(
            "{} repetitions of fig3 and fig5 on the discrete plant, on {}; the study: MATLAB on an Intel i7. Worst step: the slowest step's median over the repetitions (max includes the operating system's preemptions). Ratio: the study's average over colift's median. Preempted: the maximum is above {} times p99, a step the operating system interrupted.",
            self.repeat, self.machine, super::timing::PREEMPTION_FACTOR
        )
    }

    /// `table2.md`.
    pub fn markdown(&self) -> String {
        format!(
            "# Per-step controller time (the study's Table II)\n\n{}\n\n{}",
            self.legend(),
            self.table().markdown()
        )
    }
}

impl SlackSweep {
    /// One row per softening: fig3's and fig5's final error, falls, time off the beam,
    /// peak `|x|` and lowest altitude, and the infeasible steps.
    pub fn table(&self) -> Table {
        let mut table = Table::new([
            "softening",
            "fig3 err m",
            "fig3 falls",
            "fig3 off s",
            "fig3 peak",
            "fig3 min z",
            "fig5 err m",
            "fig5 falls",
            "fig5 off s",
            "fig5 peak",
            "fig5 min z",
            "infeasible",
        ]);
        for r in &self.rows {
            let mut cells = vec![r.softening.clone()];
            for f in [&r.fig3, &r.fig5] {
                // A run that stopped early: its final error is no result, say why instead.
                let err = match f.mark() {
                    Some(mark) => mark.to_string(),
                    None => format!("{:.2e}", f.final_tracking_error),
                };
                cells.extend([
                    err,
                    f.crossings.to_string(),
                    format!("{:.1}", f.time_off_beam),
                    format!("{:.3}", f.peak_ball),
                    format!("{:.2}", f.lowest_altitude),
                ]);
            }
            cells.push(r.infeasible_steps.to_string());
            table.row(cells);
        }
        table
    }
}

/// `compare.md`: the claims in every setting, every run, the consistent starts.
pub fn compare_markdown(settings: &[SettingResult]) -> String {
    format!(
        "# The study's experiments on the physical plant\n\nSettings are plant/design model: `paper-linear/paper` is the study's own set-up; `exact/paper` runs the study's controllers (designed on its model) on the exact nonlinear plant; `exact/exact` designs them on the exact model's linearization.\n\n## Claims\n\n{}\n## Runs\n\n{}\n## Consistent starts\n\n{}\n",
        claims_by_setting(settings).markdown(),
        runs_table(settings).markdown(),
        consistency_notes(settings)
    )
}

impl Study {
    /// REPORT.md.
    pub fn markdown(&self) -> String {
        let mut setup = Table::new(["quantity", "value"]);
        for (k, v) in self.setup.rows() {
            setup.row([k.to_string(), v]);
        }
        let study_claims: &[Claim] = self.settings.first().map_or(&[], |s| &s.claims);
        let figure_list: String = self
            .settings
            .iter()
            .flat_map(|set| {
                set.scenarios.iter().map(move |s| {
                    let stem = set.setting().figure_stem(s.experiment);
                    format!(
                        "- {} on {}: [PNG](figures/{stem}.png), [SVG](figures/{stem}.svg)\n",
                        s.scenario.name,
                        set.setting().name()
                    )
                })
            })
            .collect();
        let csv_list: String = self
            .settings
            .iter()
            .flat_map(|set| {
                set.runs.iter().map(move |r| {
                    let (name, folder) = (set.setting().name(), set.setting().folder());
                    let (sc, l) = (&r.scenario, &r.run);
                    format!("[{name}/{sc}/{l}](runs/{folder}/{sc}/{l}.csv)")
                })
            })
            .collect::<Vec<_>>()
            .join(", ");
        let timing = match &self.timing {
            Some(t) => format!("{}\n\n{}", t.legend(), t.table().markdown()),
            None => "Not measured.\n".into(),
        };
        format!(
            "# colift: reproduction of \"Optimal control strategies for load carrying drones\"\n\n\
             Generated by `colift reproduce` (colift {version}). Every figure below is colift's own, \
             measured; the study's figures are quoted beside them. Differences are findings: the \
             model is never tuned to hit the study's numbers.\n\n\
             ## Set-up\n\n{setup}\n\
             Plants: `paper-linear` is the study's linear model (integrated exactly, {CONTINUOUS_SUBSTEPS} sub-steps per \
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
             ## Table II: per-step execution time\n\n{TIMING_BEGIN}\n{timing}{TIMING_END}\n\n\
             ## Figures\n\n{figure_list}\n\
             ## Every run\n\n{runs}\n\
             CSV files: {csv_list}.\n\n\
             ## Consistent starts\n\n{notes}",
            version = self.colift_version,
            setup = setup.markdown(),
            claims = claims_table(study_claims).markdown(),
            claims_all = claims_by_setting(&self.settings).markdown(),
            slip_table = slips_table(&self.slips).markdown(),
            linear_fall = study_claims.first().map_or("-".to_string(), |c| c.ours.clone()),
            runs = runs_table(&self.settings).markdown(),
            notes = consistency_notes(&self.settings),
        )
    }
}
