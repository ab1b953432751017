//! The study's results as text: REPORT.md, compare.md, Table II, the slack sweep and the
//! terminal summaries. Every number comes from the typed results; nothing here runs.

use super::{
    Cause, Claim, ClaimId, Experiment, Outcome, Setting, SettingResult, SlackSweep, SlipEffect,
    Study, Table2, Tally, EARLY_FALL,
};
use crate::model::Variant;
use crate::report::{metric_cells, run_columns, Table};
use crate::scenario::{PlantKind, CONTINUOUS_SUBSTEPS};
use std::collections::BTreeMap;

/// Markers around the machine-dependent part of REPORT.md.
pub const TIMING_BEGIN: &str = "<!-- timing: machine-dependent -->";
/// End of the machine-dependent part of REPORT.md.
pub const TIMING_END: &str = "<!-- /timing -->";

/// What a setting is, in words.
pub fn describe(setting: Setting) -> String {
    match (setting.plant, setting.design) {
        (PlantKind::PaperLinear, Variant::Paper) => "the study's model and controllers".into(),
        (PlantKind::Exact, Variant::Paper) => "the exact plant, the study's controllers".into(),
        (PlantKind::Exact, Variant::Exact) => {
            "the exact plant, controllers designed on its linearization".into()
        }
        (plant, design) => format!(
            "the {} plant, controllers designed on the {} model",
            plant.name(),
            super::design_name(design)
        ),
    }
}

/// An experiment's heading.
fn title(e: Experiment) -> &'static str {
    match e {
        Experiment::Fig3 => "Fig. 3: LQR and MPC from the study's start",
        Experiment::Fig4 => "Fig. 4: the LQR with three input weights, saturated or not",
        Experiment::Fig5 => {
            "Fig. 5: MPC and saturated LQR through disturbances and a reference step"
        }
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
    claims_by_setting_of(settings, None)
}

/// [`claims_by_setting`], the claims of one experiment only (all with `None`).
fn claims_by_setting_of(settings: &[SettingResult], only: Option<Experiment>) -> Table {
    let mut header = vec!["claim".to_string(), "study".to_string()];
    header.extend(settings.iter().map(|s| s.setting().name()));
    let mut table = Table::new(header);
    if let Some(first) = settings.first() {
        for c in first
            .claims
            .iter()
            .filter(|c| only.is_none_or(|e| c.experiment == e))
        {
            let mut row = vec![c.statement.to_string(), c.study.clone()];
            for set in settings {
                row.push(
                    set.claims
                        .iter()
                        .find(|d| d.id == c.id)
                        .map_or("-".into(), |d| format!("{}: {}", d.verdict.word(), d.ours)),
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
            c.verdict.word().to_string(),
            c.why.clone(),
        ]);
    }
    t
}

/// The claims as a terse terminal table: id, the study's figure, colift's, the verdict.
pub fn claims_short(claims: &[Claim]) -> Table {
    let mut t = Table::new(["claim", "study", "colift", "reproduced"]);
    for c in claims {
        t.row([
            c.id.as_str().to_string(),
            c.study.clone(),
            c.ours.clone(),
            c.verdict.word().to_string(),
        ]);
    }
    t
}

/// The verdicts by claim id and setting, for the terminal: one short column per setting
/// (the statements and colift's figures are in compare.md).
pub fn verdicts_by_setting(settings: &[SettingResult]) -> Table {
    let mut header = vec!["claim".to_string(), "study".to_string()];
    header.extend(settings.iter().map(|s| s.setting().name()));
    let mut table = Table::new(header);
    if let Some(first) = settings.first() {
        for c in &first.claims {
            let mut row = vec![c.id.as_str().to_string(), c.study.clone()];
            for set in settings {
                row.push(
                    set.claims
                        .iter()
                        .find(|d| d.id == c.id)
                        .map_or("-", |d| d.verdict.word())
                        .to_string(),
                );
            }
            table.row(row);
        }
    }
    table
}

/// Each setting's verdicts counted: setting, what it is, reproduced, partly, not reproduced.
pub fn tally_table(settings: &[SettingResult]) -> Table {
    let mut t = Table::new([
        "setting",
        "what it is",
        "reproduced",
        "partly",
        "not reproduced",
    ]);
    for set in settings {
        let n = Tally::of(&set.claims);
        t.row([
            format!("`{}`", set.setting().name()),
            describe(set.setting()),
            format!("{} of {}", n.reproduced, n.claims),
            n.partly.to_string(),
            n.not_reproduced.to_string(),
        ]);
    }
    t
}

/// `a`, `b`, `c` as code.
fn ids(claims: &[&Claim]) -> String {
    claims
        .iter()
        .map(|c| format!("`{}`", c.id.as_str()))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The summary at the top of REPORT.md, from the typed claims: the counts per setting, the
/// first setting's claims by verdict, the cause most of its failures share, and where the
/// other settings' verdicts differ.
pub fn summary_markdown(settings: &[SettingResult]) -> String {
    let Some(first) = settings.first() else {
        return "No setting was run.\n".into();
    };
    let mut s = tally_table(settings).markdown();
    s.push_str(&format!(
        "\nOn {} (`{}`), of {} claims:\n\n",
        describe(first.setting()),
        first.setting().name(),
        first.claims.len()
    ));
    for outcome in Outcome::ALL {
        let of: Vec<&Claim> = first
            .claims
            .iter()
            .filter(|c| c.verdict == outcome)
            .collect();
        if !of.is_empty() {
            s.push_str(&format!(
                "- {} ({}): {}\n",
                outcome.as_str(),
                of.len(),
                ids(&of)
            ));
        }
    }
    let failed: Vec<&Claim> = first
        .claims
        .iter()
        .filter(|c| c.verdict != Outcome::Reproduced)
        .collect();
    // The cause most failures share.
    let mut by_cause: BTreeMap<Cause, Vec<&Claim>> = BTreeMap::new();
    for c in &failed {
        if let Some(cause) = c.cause {
            by_cause.entry(cause).or_default().push(c);
        }
    }
    if let Some((cause, with)) = by_cause.iter().max_by_key(|(_, v)| v.len()) {
        let falls: Vec<crate::Real> = first
            .runs
            .iter()
            .filter_map(|r| r.metrics.first_crossing)
            .filter(|&t| t < EARLY_FALL)
            .collect();
        let range = if falls.is_empty() {
            String::new()
        } else {
            let (lo, hi) = falls.iter().fold(
                (crate::Real::INFINITY, crate::Real::NEG_INFINITY),
                |(a, b), &t| (a.min(t), b.max(t)),
            );
            let n = first.runs.len();
            let who = if falls.len() == n {
                format!("all {n} runs of `{}`", first.setting().name())
            } else {
                format!(
                    "{} of the {n} runs of `{}`",
                    falls.len(),
                    first.setting().name()
                )
            };
            format!(" ({who} fall first at {lo:.2}-{hi:.2} s)")
        };
        s.push_str(&format!(
            "\n**Why, for {} of the {} claims not fully reproduced** ({}): {}{range}.\n\n",
            with.len(),
            failed.len(),
            ids(with),
            cause.sentence()
        ));
        let others: Vec<&&Claim> = failed.iter().filter(|c| c.cause != Some(*cause)).collect();
        for c in others {
            s.push_str(&format!(
                "Also `{}` ({}): {}.\n",
                c.id.as_str(),
                c.verdict.as_str(),
                c.why
            ));
        }
    }
    // Where the other settings' verdicts differ from the first's.
    let mut differ = vec![];
    for c in &first.claims {
        let other: Vec<String> = settings[1..]
            .iter()
            .filter_map(|set| {
                let d = set.claims.iter().find(|d| d.id == c.id)?;
                (d.verdict != c.verdict)
                    .then(|| format!("{} on `{}`", d.verdict.word(), set.setting().name()))
            })
            .collect();
        if !other.is_empty() {
            differ.push(format!(
                "`{}` ({} on `{}`, {})",
                c.id.as_str(),
                c.verdict.word(),
                first.setting().name(),
                other.join(", ")
            ));
        }
    }
    // Same verdict, but colift's finding differs in more than its numbers.
    let words = |t: &str| -> String {
        t.chars()
            .filter(|c| !(c.is_ascii_digit() || *c == '.' || *c == '-'))
            .collect()
    };
    let mut changed = vec![];
    for c in &first.claims {
        let other: Vec<String> = settings[1..]
            .iter()
            .filter_map(|set| {
                let d = set.claims.iter().find(|d| d.id == c.id)?;
                (d.verdict == c.verdict && words(&d.ours) != words(&c.ours))
                    .then(|| format!("{} on `{}`", d.ours, set.setting().name()))
            })
            .collect();
        if !other.is_empty() {
            changed.push(format!(
                "`{}`: {} on `{}`, {}",
                c.id.as_str(),
                c.ours,
                first.setting().name(),
                other.join(", ")
            ));
        }
    }
    if settings.len() > 1 {
        s.push('\n');
        if differ.is_empty() {
            s.push_str("In the other settings every verdict is the same");
        } else {
            s.push_str(&format!(
                "The verdicts that differ between settings: {}",
                differ.join("; ")
            ));
        }
        if changed.is_empty() {
            s.push_str(" (the figures differ: see below).\n");
        } else {
            s.push_str(&format!(
                "; a finding that changes within the same verdict: {}.\n",
                changed.join("; ")
            ));
        }
    }
    s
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

/// The kind of a consistency change: its text before the first `;` (the figures after it),
/// without parentheses (the residual): `not a configuration of the exact mechanism: the
/// load placed at rest in its hanging configuration`.
fn change_kind(change: &str) -> String {
    let head = change.split(';').next().unwrap_or(change);
    let mut out = String::new();
    let mut depth = 0usize;
    for c in head.chars() {
        match c {
            '(' => depth += 1,
            ')' => depth = depth.saturating_sub(1),
            _ if depth == 0 => out.push(c),
            _ => {}
        }
    }
    out.split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .replace(" :", ":")
}

/// What the plants changed to make starts and events consistent, one line per distinct
/// change (its time and kind, [`change_kind`]) with the number of runs, where, and the
/// first run's figures, as Markdown list items.
fn consistency_notes(settings: &[SettingResult]) -> String {
    struct Group {
        runs: usize,
        /// Setting name and its scenarios, in first-seen order.
        wher: Vec<(String, Vec<String>)>,
        /// The first run's note and where it is.
        first: (String, String),
        /// Distinct full texts.
        variants: Vec<String>,
    }
    let mut groups: Vec<(String, Group)> = vec![];
    for set in settings {
        let name = set.setting().name();
        for r in &set.runs {
            for n in &r.trajectory.notes {
                let key = format!("{} {}", n.t, change_kind(&n.change));
                let text = n.to_string();
                let at = groups.iter().position(|(k, _)| *k == key);
                let g = match at {
                    Some(i) => &mut groups[i].1,
                    None => {
                        groups.push((
                            key,
                            Group {
                                runs: 0,
                                wher: vec![],
                                first: (text.clone(), format!("{name} {} {}", r.scenario, r.run)),
                                variants: vec![],
                            },
                        ));
                        &mut groups.last_mut().expect("just pushed").1
                    }
                };
                g.runs += 1;
                if !g.variants.contains(&text) {
                    g.variants.push(text);
                }
                match g.wher.iter_mut().find(|(s, _)| *s == name) {
                    Some((_, scenarios)) => {
                        if !scenarios.contains(&r.scenario) {
                            scenarios.push(r.scenario.clone());
                        }
                    }
                    None => g.wher.push((name.clone(), vec![r.scenario.clone()])),
                }
            }
        }
    }
    if groups.is_empty() {
        return "None: every start and event was a configuration of its plant.\n".into();
    }
    groups
        .iter()
        .map(|(_, g)| {
            let wher: Vec<String> = g
                .wher
                .iter()
                .map(|(set, sc)| format!("{set} {}", sc.join(", ")))
                .collect();
            let alike = match g.variants.len() {
                1 if g.runs > 1 => " (the same in every one)".to_string(),
                1 => String::new(),
                n => format!(
                    " (as in {}; the figures differ in {} of the others)",
                    g.first.1,
                    n - 1
                ),
            };
            format!(
                "- {} run{} ({}): {}{alike}\n",
                g.runs,
                if g.runs == 1 { "" } else { "s" },
                wher.join("; "),
                g.first.0,
            )
        })
        .collect()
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
        "# The study's experiments on the physical plant\n\nSettings are plant/design model: `paper-linear/paper` is the study's own set-up; `exact/paper` runs the study's controllers (designed on its model) on the exact nonlinear plant; `exact/exact` designs them on the exact model's linearization.\n\n## Summary\n\n{}\n## Claims\n\n{}\n## Runs\n\n{}\n## Consistent starts\n\n{}\n",
        summary_markdown(settings),
        claims_by_setting(settings).markdown(),
        runs_table(settings).markdown(),
        consistency_notes(settings)
    )
}

/// A figure embedded, with its caption and a link to its SVG.
fn figure(setting: Setting, e: Experiment) -> String {
    let stem = setting.figure_stem(e);
    format!(
        "![{} on {}](figures/{stem}.png)\n\n*{} on `{}` ({}); [SVG](figures/{stem}.svg)*\n",
        e.name(),
        setting.name(),
        e.name(),
        setting.name(),
        describe(setting)
    )
}

impl Study {
    /// REPORT.md.
    pub fn markdown(&self) -> String {
        let mut setup = Table::new(["quantity", "value"]);
        for (k, v) in self.setup.rows() {
            setup.row([k.to_string(), v]);
        }
        let first = self.settings.first();
        let study_claims: &[Claim] = first.map_or(&[], |s| &s.claims);
        let has =
            |set: &SettingResult, e: Experiment| set.scenarios.iter().any(|s| s.experiment == e);
        // The study's model: per experiment its claims, then its figure.
        let mut on_study = String::new();
        for e in Experiment::ALL {
            let claims: Vec<Claim> = study_claims
                .iter()
                .filter(|c| c.experiment == e)
                .cloned()
                .collect();
            if claims.is_empty() && !first.is_some_and(|f| has(f, e)) {
                continue;
            }
            on_study.push_str(&format!("### {}\n\n", title(e)));
            if !claims.is_empty() {
                on_study.push_str(&claims_table(&claims).markdown());
                on_study.push('\n');
            }
            if let Some(f) = first.filter(|f| has(f, e)) {
                on_study.push_str(&figure(f.setting(), e));
                on_study.push('\n');
            }
        }
        // The other settings: per experiment the claims in every setting, then the figures.
        let mut on_plant = String::new();
        if self.settings.len() > 1 {
            for e in Experiment::ALL {
                on_plant.push_str(&format!("### {}\n\n", title(e)));
                on_plant.push_str(&claims_by_setting_of(&self.settings, Some(e)).markdown());
                on_plant.push('\n');
                for set in self.settings[1..].iter().filter(|s| has(s, e)) {
                    on_plant.push_str(&figure(set.setting(), e));
                    on_plant.push('\n');
                }
            }
        } else {
            on_plant.push_str("Not run.\n\n");
        }
        let timing = match &self.timing {
            Some(t) => format!("{}\n\n{}", t.legend(), t.table().markdown()),
            None => "Not measured.\n".into(),
        };
        let fig3_lqr = study_claims
            .iter()
            .find(|c| c.id == ClaimId::Fig3LqrFalls)
            .map_or("-".to_string(), |c| c.ours.clone());
        format!(
            "# colift: reproduction of \"Optimal control strategies for load carrying drones\"\n\n\
             {provenance}\n\
             Every figure below is colift's own, measured; the study's figures are quoted beside \
             them. Differences are findings: the model is never tuned to hit the study's numbers.\n\n\
             ## Summary\n\n{summary}\n\
             ## Set-up\n\n{setup}\n\
             Plants: `paper-linear` is the study's linear model (integrated exactly, {CONTINUOUS_SUBSTEPS} sub-steps per \
             hold); `exact` is the nonlinear multibody model with the true beam inertia and the \
             closed chain (Dormand-Prince 5(4), projected onto the constraints). Controllers are \
             designed on the study's linear model (`paper`) or on the exact model's linearization \
             (`exact`). A verdict is `yes` (reproduced), `partly` (part of the claim holds: the \
             reason says which) or `no`.\n\n\
             ## The study's claims on the study's model\n\n{on_study}\
             ## The same claims on the physical plant\n\n{on_plant}\
             ## The two slips of the study's model\n\n\
             The study's Lagrangian counts the beam's mass twice in its kinetic energy and does not \
             enforce the beam length between the two cable ends. Each slip alone, on the nonlinear \
             model (the linearization's poles, and fig3's LQR designed on the study's model run on \
             that plant). The first row is the study's model itself, integrated nonlinearly; on \
             its linearization (the study's set-up) the LQR's ball falls at {fig3_lqr}.\n\n{slip_table}\n\
             ## Table II: per-step execution time\n\n{TIMING_BEGIN}\n{timing}{TIMING_END}\n\n\
             ## Every run\n\n{runs}\n\
             Every run's trajectory is a CSV file in [runs/](runs/), as \
             `runs/<plant>-<design>/<scenario>/<run>.csv`; the figures, PNG and SVG, are in \
             [figures/](figures/).\n\n\
             ## Consistent starts\n\n\
             What the exact plant changed to make a start or an event a configuration of the \
             mechanism, once per distinct change:\n\n{notes}",
            provenance = self.provenance.markdown(),
            summary = summary_markdown(&self.settings),
            setup = setup.markdown(),
            slip_table = slips_table(&self.slips).markdown(),
            runs = runs_table(&self.settings).markdown(),
            notes = consistency_notes(&self.settings),
        )
    }
}

#[cfg(test)]
mod tests {
    //! The summary and the condensed notes, from hand-made typed results.

    use super::*;
    use crate::sim::Note;

    fn claim(id: ClaimId, verdict: Outcome, cause: Option<Cause>, why: &str) -> Claim {
        Claim {
            id,
            experiment: id.experiment(),
            statement: "a statement",
            study: "s".into(),
            ours: "o".into(),
            values: vec![],
            verdict,
            reproduced: verdict == Outcome::Reproduced,
            why: why.into(),
            cause,
        }
    }

    fn setting(setting: Setting, claims: Vec<Claim>) -> SettingResult {
        SettingResult {
            plant: setting.plant,
            design: setting.design,
            claims,
            runs: vec![],
            scenarios: vec![],
        }
    }

    #[test]
    fn the_summary_counts_the_typed_verdicts_and_names_the_shared_cause() {
        use ClaimId::*;
        use Outcome::*;
        let start = Some(Cause::InfeasibleStart);
        let study = setting(
            Setting::STUDY,
            vec![
                claim(Fig3LqrFalls, Partly, start, "early"),
                claim(Fig3LqrForce, Reproduced, None, ""),
                claim(Fig3MpcBounds, NotReproduced, start, "fell"),
                claim(Fig5MpcRecoversFaster, Partly, None, "slower after 15 s"),
            ],
        );
        let exact = setting(
            Setting::EXACT_PLANT,
            vec![
                claim(Fig3LqrFalls, Reproduced, None, ""),
                claim(Fig3LqrForce, Reproduced, None, ""),
                claim(Fig3MpcBounds, NotReproduced, start, "fell"),
                claim(Fig5MpcRecoversFaster, Partly, None, "slower after 15 s"),
            ],
        );
        let s = summary_markdown(&[study.clone(), exact.clone()]);
        assert!(
            s.contains("| `paper-linear/paper` | the study's model and controllers        | 1 of 4     | 2      | 1              |"),
            "{s}"
        );
        assert!(s.contains("| `exact/paper`        | the exact plant, the study's controllers | 2 of 4     | 1      | 1              |"), "{s}");
        assert!(s.contains("- reproduced (1): `fig3-lqr-force`\n"), "{s}");
        assert!(
            s.contains("- partly reproduced (2): `fig3-lqr-falls`, `fig5-mpc-recovers-faster`\n"),
            "{s}"
        );
        assert!(
            s.contains("- not reproduced (1): `fig3-mpc-bounds`\n"),
            "{s}"
        );
        assert!(
            s.contains("**Why, for 2 of the 3 claims not fully reproduced** (`fig3-lqr-falls`, `fig3-mpc-bounds`): from the study's start"),
            "{s}"
        );
        assert!(
            s.contains("Also `fig5-mpc-recovers-faster` (partly reproduced): slower after 15 s.\n"),
            "{s}"
        );
        assert!(
            s.contains("The verdicts that differ between settings: `fig3-lqr-falls` (partly on `paper-linear/paper`, yes on `exact/paper`) (the figures differ: see below)."),
            "{s}"
        );
        // The same verdicts everywhere are said so.
        let same = summary_markdown(&[study.clone(), study.clone()]);
        assert!(
            same.contains("In the other settings every verdict is the same (the figures"),
            "{same}"
        );
        // A finding that changes in words, not numbers, is named.
        let mut kept = study.clone();
        kept.plant = PlantKind::Exact;
        kept.claims[2].ours = "lqr-r0.001".into();
        let changed = summary_markdown(&[study.clone(), kept]);
        assert!(
            changed.contains("; a finding that changes within the same verdict: `fig3-mpc-bounds`: o on `paper-linear/paper`, lqr-r0.001 on `exact/paper`."),
            "{changed}"
        );
        // The counts are the typed tally's.
        let t = Tally::of(&study.claims);
        assert_eq!(
            (t.claims, t.reproduced, t.partly, t.not_reproduced),
            (4, 1, 2, 1)
        );
        assert_eq!(
            Outcome::ALL.map(|o| t.count(o)).iter().sum::<usize>(),
            t.claims
        );
        // A verdict that is the same everywhere and nothing failed: no "why".
        let all_yes = setting(
            Setting::STUDY,
            vec![claim(Fig3LqrForce, Reproduced, None, "")],
        );
        assert!(!summary_markdown(&[all_yes]).contains("**Why"));
    }

    #[test]
    fn consistency_notes_are_one_line_per_kind_with_a_count() {
        let kind = |residual: &str, tail: &str| {
            format!("not a configuration of the exact mechanism (beam-length residual {residual} m): the cable angles moved least; {tail}")
        };
        assert_eq!(
            change_kind(&kind("1.6e-1", "phi1 0 -> 1")),
            "not a configuration of the exact mechanism: the cable angles moved least"
        );
        let mut set = setting(Setting::EXACT_PLANT, vec![]);
        let mut runs = vec![];
        for (scenario, run, t, residual, tail) in [
            ("fig3", "lqr", 0.0, "2.5e-1", "phi1 0 -> 0.1"),
            ("fig3", "mpc", 0.0, "2.5e-1", "phi1 0 -> 0.1"),
            ("fig5", "mpc", 20.0, "1.598e-1", "phi1 0.0001 -> 0.0837"),
            ("fig5", "lqr-sat", 20.0, "1.599e-1", "phi1 0.0001 -> 0.0838"),
        ] {
            let trajectory = crate::sim::Run {
                samples: vec![],
                final_state: vec![0.0; 10],
                final_time: 0.0,
                final_sample: None,
                ts: 0.2,
                crossings: vec![],
                peak_ball: crate::sim::Peak { t: 0.0, value: 0.0 },
                notes: vec![Note {
                    t,
                    at_start: t == 0.0,
                    change: kind(residual, tail),
                }],
                stopped: None,
            };
            let layout = crate::model::StateLayout::new(2);
            let metrics = crate::report::Metrics::of(
                &trajectory,
                layout,
                &crate::control::InputBounds::study(2),
            );
            runs.push(super::super::RunResult {
                key: super::super::RunKey::Fig3Lqr,
                scenario: scenario.into(),
                run: run.into(),
                metrics,
                notes: vec![],
                stopped: None,
                trajectory,
            });
        }
        set.runs = runs;
        let notes = consistency_notes(&[set]);
        let lines: Vec<&str> = notes.lines().collect();
        assert_eq!(lines.len(), 2, "{notes}");
        assert!(
            lines[0].starts_with("- 2 runs (exact/paper fig3): t = 0 s: not a configuration"),
            "{}",
            lines[0]
        );
        assert!(
            lines[0].ends_with("phi1 0 -> 0.1 (the same in every one)"),
            "{}",
            lines[0]
        );
        assert!(
            lines[1].ends_with("phi1 0.0001 -> 0.0837 (as in exact/paper fig5 mpc; the figures differ in 1 of the others)"),
            "{}",
            lines[1]
        );
        assert_eq!(
            consistency_notes(&[]),
            "None: every start and event was a configuration of its plant.\n"
        );
    }
}
