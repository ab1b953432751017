//! The study's claims (DESIGN.md section 4) as a table of small checkers, each reading the
//! runs it needs by [`RunKey`] and returning a verdict with colift's figures.
//!
//! Tolerances: a crossing time reproduces within [`CROSSING_TOLERANCE`] (a little more
//! than one sample); "slower" and "faster" compare 90 % rise times
//! (`|z1(t) - z_ref| <= 0.1 |z1(t0) - z_ref|`) and settling times (`|x| < 0.1 m` and
//! `|z_i - z_i,ref| < 0.1 m` until the next event); "similar rise times" means
//! `|t_LQR - t_MPC| <= 0.25 max(t_LQR, t_MPC)`.
//!
//! A verdict is an [`Outcome`]: `Reproduced`, `Partly` (part of the claim holds and part
//! does not, e.g. the ball falls as claimed but not at the claimed time) or
//! `NotReproduced`, with the reason for anything short of `Reproduced`, and a [`Cause`]
//! where the evidence points to one shared by several claims.

use super::{Experiment, LqrWeight, RunKey};
use crate::control::InputBounds;
use crate::model::StateLayout;
use crate::report::{rise_time, settling_time, Metrics};
use crate::sim::Run;
use crate::Real;
use serde::Serialize;
use std::collections::BTreeMap;

/// Time tolerance for crossing times, s.
pub const CROSSING_TOLERANCE: Real = 0.25;

/// One run as the checkers see it: the trajectory, its layout and its metrics.
#[derive(Debug, Clone)]
pub struct RunView<'a> {
    /// The trajectory.
    pub run: &'a Run,
    /// Its state layout.
    pub layout: StateLayout,
    /// Its figures of merit against the scenario's input bounds.
    pub metrics: Metrics,
}

/// The runs the claims are checked on, by key.
#[derive(Debug, Clone, Default)]
pub struct Evidence<'a> {
    runs: BTreeMap<RunKey, RunView<'a>>,
}

impl<'a> Evidence<'a> {
    /// Adds (or replaces) a run, measured against `bounds`.
    pub fn insert(&mut self, key: RunKey, run: &'a Run, layout: StateLayout, bounds: &InputBounds) {
        self.insert_measured(key, run, layout, Metrics::of(run, layout, bounds));
    }

    /// Adds (or replaces) a run whose metrics are already computed.
    pub fn insert_measured(
        &mut self,
        key: RunKey,
        run: &'a Run,
        layout: StateLayout,
        metrics: Metrics,
    ) {
        self.runs.insert(
            key,
            RunView {
                run,
                layout,
                metrics,
            },
        );
    }

    /// A run by key.
    pub fn get(&self, key: RunKey) -> Option<&RunView<'a>> {
        self.runs.get(&key)
    }

    fn metrics(&self, key: RunKey) -> Option<&Metrics> {
        self.get(key).map(|r| &r.metrics)
    }
}

/// Identifier of a claim.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub enum ClaimId {
    /// fig3: the LQR's ball falls at 1.75 s.
    #[serde(rename = "fig3-lqr-falls")]
    Fig3LqrFalls,
    /// fig3: the LQR's F1 leaves the force bounds.
    #[serde(rename = "fig3-lqr-force")]
    Fig3LqrForce,
    /// fig3: the MPC keeps every bound.
    #[serde(rename = "fig3-mpc-bounds")]
    Fig3MpcBounds,
    /// fig3: the MPC's altitudes are slightly slower.
    #[serde(rename = "fig3-mpc-slower")]
    Fig3MpcSlower,
    /// fig4: only R = 0.004 without saturation keeps the ball.
    #[serde(rename = "fig4-only-r0.004")]
    Fig4OnlyR0004,
    /// fig4: R = 0.004 without saturation drives F1 out of bounds.
    #[serde(rename = "fig4-r0.004-force")]
    Fig4R0004Force,
    /// fig5: the saturated LQR's ball falls at 1.75, 21 and 29 s.
    #[serde(rename = "fig5-lqr-falls")]
    Fig5LqrFalls,
    /// fig5: the MPC keeps the bounds.
    #[serde(rename = "fig5-mpc-bounds")]
    Fig5MpcBounds,
    /// fig5: the MPC recovers faster after each disturbance.
    #[serde(rename = "fig5-mpc-recovers-faster")]
    Fig5MpcRecoversFaster,
    /// fig5: similar rise times after the reference step.
    #[serde(rename = "fig5-similar-rise")]
    Fig5SimilarRise,
}

impl ClaimId {
    /// The identifier as text (`fig3-lqr-falls`, ..).
    pub fn as_str(self) -> &'static str {
        match self {
            ClaimId::Fig3LqrFalls => "fig3-lqr-falls",
            ClaimId::Fig3LqrForce => "fig3-lqr-force",
            ClaimId::Fig3MpcBounds => "fig3-mpc-bounds",
            ClaimId::Fig3MpcSlower => "fig3-mpc-slower",
            ClaimId::Fig4OnlyR0004 => "fig4-only-r0.004",
            ClaimId::Fig4R0004Force => "fig4-r0.004-force",
            ClaimId::Fig5LqrFalls => "fig5-lqr-falls",
            ClaimId::Fig5MpcBounds => "fig5-mpc-bounds",
            ClaimId::Fig5MpcRecoversFaster => "fig5-mpc-recovers-faster",
            ClaimId::Fig5SimilarRise => "fig5-similar-rise",
        }
    }

    /// The experiment the claim is about.
    pub fn experiment(self) -> Experiment {
        use ClaimId::*;
        match self {
            Fig3LqrFalls | Fig3LqrForce | Fig3MpcBounds | Fig3MpcSlower => Experiment::Fig3,
            Fig4OnlyR0004 | Fig4R0004Force => Experiment::Fig4,
            _ => Experiment::Fig5,
        }
    }
}

/// A number behind a claim's text: colift's value and, where the study gives one, the
/// study's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClaimValue {
    /// What it is (`first fall`, `F1 min`, `MPC settling after 15 s`, ..).
    pub name: String,
    /// Unit.
    pub unit: &'static str,
    /// colift's value (`None`: did not happen, e.g. no fall or not settled).
    pub colift: Option<Real>,
    /// The study's value, where it states one.
    pub study: Option<Real>,
}

fn value(name: impl Into<String>, unit: &'static str, colift: Option<Real>) -> ClaimValue {
    ClaimValue {
        name: name.into(),
        unit,
        colift,
        study: None,
    }
}

/// How far the runs agree with a claim.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    /// Every part of the claim holds.
    Reproduced,
    /// Part of the claim holds, part does not (the reason says which).
    Partly,
    /// The claim does not hold.
    NotReproduced,
}

impl Outcome {
    /// Every outcome, best first.
    pub const ALL: [Outcome; 3] = [Outcome::Reproduced, Outcome::Partly, Outcome::NotReproduced];

    /// The word in tables: `yes`, `partly`, `no`.
    pub fn word(self) -> &'static str {
        match self {
            Outcome::Reproduced => "yes",
            Outcome::Partly => "partly",
            Outcome::NotReproduced => "no",
        }
    }

    /// As prose: `reproduced`, `partly reproduced`, `not reproduced`.
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Reproduced => "reproduced",
            Outcome::Partly => "partly reproduced",
            Outcome::NotReproduced => "not reproduced",
        }
    }

    /// `Reproduced` when `ok`, else `NotReproduced`.
    pub fn of(ok: bool) -> Outcome {
        if ok {
            Outcome::Reproduced
        } else {
            Outcome::NotReproduced
        }
    }
}

/// A cause shared by several claims that are not (fully) reproduced, decided by the checkers
/// from their runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cause {
    /// The ball leaves the beam before [`EARLY_FALL`]: from the study's start no input within
    /// the force bounds keeps `|x| <= L`.
    InfeasibleStart,
}

impl Cause {
    /// The cause in one sentence.
    pub fn sentence(self) -> &'static str {
        match self {
            Cause::InfeasibleStart => "from the study's start (a 1 m altitude offset that tilts the beam at once, four integrations from F to x) no input within the force bounds keeps |x| <= L: the hard MPC problem is infeasible at the first steps, and the ball leaves the beam within the first second",
        }
    }
}

/// A first fall before this time (s) comes from the start: earlier than the study's first
/// fall (1.75 s) by more than [`CROSSING_TOLERANCE`].
pub const EARLY_FALL: Real = FIG3_FALL - CROSSING_TOLERANCE;

/// What a checker found.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    /// colift's figure, as text.
    pub ours: String,
    /// The numbers behind it.
    pub values: Vec<ClaimValue>,
    /// How far the runs agree with the claim.
    pub outcome: Outcome,
    /// Why not (or which part not), where the outcome is not `Reproduced` (dropped when it is).
    pub why: String,
    /// The shared cause the runs point to, if any (dropped when reproduced).
    pub cause: Option<Cause>,
}

/// One claim, checked.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Claim {
    /// Identifier.
    pub id: ClaimId,
    /// The experiment.
    pub experiment: Experiment,
    /// What the study says.
    pub statement: &'static str,
    /// The study's figure.
    pub study: String,
    /// colift's figure.
    pub ours: String,
    /// The numbers behind `ours` (and the study's, where it gives them).
    pub values: Vec<ClaimValue>,
    /// How far colift's runs agree with the claim.
    pub verdict: Outcome,
    /// `verdict == Reproduced` (the key summary.json had before `verdict`; `Partly` is `false`).
    pub reproduced: bool,
    /// Why, where the verdict is not `Reproduced` (empty where it is).
    pub why: String,
    /// The shared cause, where the verdict is not `Reproduced` and the runs point to one.
    pub cause: Option<Cause>,
}

/// How many claims came out each way.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Tally {
    /// Claims checked.
    pub claims: usize,
    /// Verdict `Reproduced`.
    pub reproduced: usize,
    /// Verdict `Partly`.
    pub partly: usize,
    /// Verdict `NotReproduced`.
    pub not_reproduced: usize,
}

impl Tally {
    /// The verdicts of `claims`, counted.
    pub fn of(claims: &[Claim]) -> Tally {
        let mut t = Tally {
            claims: claims.len(),
            ..Tally::default()
        };
        for c in claims {
            match c.verdict {
                Outcome::Reproduced => t.reproduced += 1,
                Outcome::Partly => t.partly += 1,
                Outcome::NotReproduced => t.not_reproduced += 1,
            }
        }
        t
    }

    /// The count of one outcome.
    pub fn count(&self, outcome: Outcome) -> usize {
        match outcome {
            Outcome::Reproduced => self.reproduced,
            Outcome::Partly => self.partly,
            Outcome::NotReproduced => self.not_reproduced,
        }
    }
}

/// A claim's checker: the runs it needs and the check itself.
pub struct Checker {
    /// Identifier.
    pub id: ClaimId,
    /// What the study says.
    pub statement: &'static str,
    /// The study's figure.
    pub study: &'static str,
    /// The runs it reads (a claim whose runs are missing is left out).
    pub runs: &'static [RunKey],
    /// The check (`None`: the runs cannot decide, e.g. a rise time that never comes).
    pub check: fn(&Evidence) -> Option<Verdict>,
}

const FIG4: [RunKey; 6] = {
    use LqrWeight::*;
    [
        RunKey::Fig4Lqr {
            weight: R0008,
            saturated: false,
        },
        RunKey::Fig4Lqr {
            weight: R0008,
            saturated: true,
        },
        RunKey::Fig4Lqr {
            weight: R0004,
            saturated: false,
        },
        RunKey::Fig4Lqr {
            weight: R0004,
            saturated: true,
        },
        RunKey::Fig4Lqr {
            weight: R0001,
            saturated: false,
        },
        RunKey::Fig4Lqr {
            weight: R0001,
            saturated: true,
        },
    ]
};

/// The claims of DESIGN.md section 4, in the study's order.
pub const CHECKERS: [Checker; 10] = [
    Checker {
        id: ClaimId::Fig3LqrFalls,
        statement: "the LQR violates the ball bound and the ball falls at 1.75 s",
        study: "1.75 s",
        runs: &[RunKey::Fig3Lqr],
        check: fig3_lqr_falls,
    },
    Checker {
        id: ClaimId::Fig3LqrForce,
        statement: "the LQR's F1 violates the force bounds at the start",
        study: "F1 out of [-35, 30] N",
        runs: &[RunKey::Fig3Lqr],
        check: fig3_lqr_force,
    },
    Checker {
        id: ClaimId::Fig3MpcBounds,
        statement: "the MPC keeps every bound",
        study: "no fall, forces in bounds",
        runs: &[RunKey::Fig3Mpc],
        check: fig3_mpc_bounds,
    },
    Checker {
        id: ClaimId::Fig3MpcSlower,
        statement: "the MPC's altitudes are slightly slower than the LQR's",
        study: "slightly slower",
        runs: &[RunKey::Fig3Lqr, RunKey::Fig3Mpc],
        check: fig3_mpc_slower,
    },
    Checker {
        id: ClaimId::Fig4OnlyR0004,
        statement: "only R = 0.004 without saturation keeps the ball on the beam",
        study: "lqr-r0.004 only",
        runs: &FIG4,
        check: fig4_only_r0004,
    },
    Checker {
        id: ClaimId::Fig4R0004Force,
        statement: "R = 0.004 without saturation drives F1 out of the bounds (the price the study names for keeping the ball)",
        study: "F1 out of bounds",
        runs: &FIG4,
        check: fig4_r0004_force,
    },
    Checker {
        id: ClaimId::Fig5LqrFalls,
        statement: "the saturated LQR's ball falls at 1.75, 21 and 29 s",
        study: "1.75, 21, 29 s",
        runs: &[RunKey::Fig5LqrSat, RunKey::Fig5Mpc],
        check: fig5_lqr_falls,
    },
    Checker {
        id: ClaimId::Fig5MpcBounds,
        statement: "the MPC keeps the bounds throughout",
        study: "no fall",
        runs: &[RunKey::Fig5LqrSat, RunKey::Fig5Mpc],
        check: fig5_mpc_bounds,
    },
    Checker {
        id: ClaimId::Fig5MpcRecoversFaster,
        statement: "the MPC recovers faster after each disturbance",
        study: "faster",
        runs: &[RunKey::Fig5LqrSat, RunKey::Fig5Mpc],
        check: fig5_mpc_recovers_faster,
    },
    Checker {
        id: ClaimId::Fig5SimilarRise,
        statement: "both track the reference steps with similar rise times",
        study: "similar",
        runs: &[RunKey::Fig5LqrSat, RunKey::Fig5Mpc],
        check: fig5_similar_rise,
    },
];

/// Every claim of [`CHECKERS`] that the evidence can check, in order.
pub fn check_claims(evidence: &Evidence) -> Vec<Claim> {
    CHECKERS
        .iter()
        .filter(|c| c.runs.iter().all(|&k| evidence.get(k).is_some()))
        .filter_map(|c| {
            let v = (c.check)(evidence)?;
            let reproduced = v.outcome == Outcome::Reproduced;
            Some(Claim {
                id: c.id,
                experiment: c.id.experiment(),
                statement: c.statement,
                study: c.study.into(),
                ours: v.ours,
                values: v.values,
                verdict: v.outcome,
                reproduced,
                why: if reproduced { String::new() } else { v.why },
                cause: if reproduced { None } else { v.cause },
            })
        })
        .collect()
}

/// `a`, `a and b`, `a, b and c`.
fn and_list(items: &[String]) -> String {
    match items {
        [] => String::new(),
        [one] => one.clone(),
        [rest @ .., last] => format!("{} and {last}", rest.join(", ")),
    }
}

/// Crossing times as `0.74, 21.03` (`none` without one).
fn times(m: &Metrics) -> String {
    if m.crossings.is_empty() {
        "none".to_string()
    } else {
        m.crossings
            .iter()
            .map(|c| format!("{:.2}", c.t))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

fn crossing_values(m: &Metrics, study: &[Real]) -> Vec<ClaimValue> {
    m.crossings
        .iter()
        .enumerate()
        .map(|(i, c)| ClaimValue {
            name: format!("fall {}", i + 1),
            unit: "s",
            colift: Some(c.t),
            study: study.get(i).copied(),
        })
        .collect()
}

/// No fall and every input within its bounds.
fn kept(m: &Metrics) -> bool {
    m.crossings.is_empty() && !m.input_bounds_exceeded
}

/// The claim that F1 leaves its bounds: reproduced when an input exceeded them; shows F1's
/// range `[min, max]`.
fn f1_out_of_bounds(m: &Metrics) -> Verdict {
    let r = m.input_range.first().copied().unwrap_or([Real::NAN; 2]);
    verdict(
        format!("F1 in [{:.1}, {:.1}] N", r[0], r[1]),
        vec![
            value("F1 min", "N", Some(r[0])),
            value("F1 max", "N", Some(r[1])),
        ],
        Outcome::of(m.input_bounds_exceeded),
        "F1 stays within the bounds",
    )
}

fn verdict(
    ours: String,
    values: Vec<ClaimValue>,
    outcome: Outcome,
    why: impl Into<String>,
) -> Verdict {
    Verdict {
        ours,
        values,
        outcome,
        why: why.into(),
        cause: None,
    }
}

impl Verdict {
    /// The same verdict with `cause`.
    fn because(self, cause: Option<Cause>) -> Verdict {
        Verdict { cause, ..self }
    }
}

/// [`Cause::InfeasibleStart`] when the run's first fall comes before [`EARLY_FALL`].
fn start_cause(m: &Metrics) -> Option<Cause> {
    m.first_crossing
        .filter(|&t| t < EARLY_FALL)
        .map(|_| Cause::InfeasibleStart)
}

/// The study's time of fig3's fall, s.
const FIG3_FALL: Real = 1.75;
/// The study's times of fig5's falls, s.
const FIG5_FALLS: [Real; 3] = [1.75, 21.0, 29.0];

fn fig3_lqr_falls(e: &Evidence) -> Option<Verdict> {
    let m = e.metrics(RunKey::Fig3Lqr)?;
    let t = m.first_crossing;
    // The violation is the claim's first part, the time its second.
    let (outcome, why) = match t {
        Some(t) if (t - FIG3_FALL).abs() <= CROSSING_TOLERANCE => (Outcome::Reproduced, String::new()),
        Some(t) => (
            Outcome::Partly,
            format!(
                "the ball leaves the beam as claimed, but {:.2} s {}: the 1 m altitude offset tilts the beam from t = 0, and with F four integrations from x no input within the bounds can level it in time",
                (FIG3_FALL - t).abs(),
                if t < FIG3_FALL { "earlier" } else { "later" }
            ),
        ),
        None => (Outcome::NotReproduced, "the ball stays on the beam".into()),
    };
    let values = vec![ClaimValue {
        study: Some(FIG3_FALL),
        ..value("first fall", "s", t)
    }];
    Some(
        verdict(
            t.map_or("no fall".into(), |t| format!("{t:.2} s")),
            values,
            outcome,
            why,
        )
        .because(start_cause(m)),
    )
}

fn fig3_lqr_force(e: &Evidence) -> Option<Verdict> {
    e.metrics(RunKey::Fig3Lqr).map(f1_out_of_bounds)
}

fn fig3_mpc_bounds(e: &Evidence) -> Option<Verdict> {
    let m = e.metrics(RunKey::Fig3Mpc)?;
    let mut values = crossing_values(m, &[]);
    values.push(value("peak |x|", "m", Some(m.peak_ball.value)));
    Some(verdict(
        format!("falls at {}; peak |x| {:.2} m", times(m), m.peak_ball.value),
        values,
        Outcome::of(kept(m)),
        "from the study's start no input within the force bounds keeps |x| <= L: with the bound hard the MPC's problem is infeasible at the first steps, so the bound is soft and the ball leaves the beam",
    ).because(start_cause(m)))
}

/// z1's 90 % rise time from `from`.
fn rise(e: &Evidence, key: RunKey, from: Real) -> Option<Real> {
    e.get(key).and_then(|r| rise_time(r.run, r.layout, 0, from))
}

fn fig3_mpc_slower(e: &Evidence) -> Option<Verdict> {
    let (tl, tm) = (
        rise(e, RunKey::Fig3Lqr, 0.0)?,
        rise(e, RunKey::Fig3Mpc, 0.0)?,
    );
    Some(verdict(
        format!("z1 90 % rise: MPC {tm:.2} s, LQR {tl:.2} s"),
        vec![
            value("MPC z1 rise", "s", Some(tm)),
            value("LQR z1 rise", "s", Some(tl)),
        ],
        Outcome::of(tm >= tl),
        "the MPC's altitudes settle first",
    ))
}

fn fig4_only_r0004(e: &Evidence) -> Option<Verdict> {
    let runs: Vec<(String, &Metrics)> = FIG4
        .iter()
        .map(|&k| e.metrics(k).map(|m| (k.label(), m)))
        .collect::<Option<_>>()?;
    let on: Vec<&str> = runs
        .iter()
        .filter(|(_, m)| m.crossings.is_empty())
        .map(|(l, _)| l.as_str())
        .collect();
    let falls: Vec<String> = runs
        .iter()
        .map(|(_, m)| m.first_crossing.map_or("-".into(), |t| format!("{t:.2}")))
        .collect();
    let values = runs
        .iter()
        .map(|(l, m)| value(format!("{l} first fall"), "s", m.first_crossing))
        .collect();
    let key = RunKey::Fig4Lqr {
        weight: LqrWeight::R0004,
        saturated: false,
    };
    let only = key.label();
    let cause = e.metrics(key).and_then(start_cause);
    Some(
        verdict(
            if on.is_empty() {
                "none keeps it".into()
            } else {
                on.join(", ")
            },
            values,
            Outcome::of(on == [only.as_str()]),
            format!("first falls at {} s", falls.join(" / ")),
        )
        .because(cause),
    )
}

fn fig4_r0004_force(e: &Evidence) -> Option<Verdict> {
    e.metrics(RunKey::Fig4Lqr {
        weight: LqrWeight::R0004,
        saturated: false,
    })
    .map(f1_out_of_bounds)
}

fn fig5_lqr_falls(e: &Evidence) -> Option<Verdict> {
    let m = e.metrics(RunKey::Fig5LqrSat)?;
    let matched: Vec<bool> = FIG5_FALLS
        .iter()
        .map(|&t| {
            m.crossings
                .iter()
                .any(|c| (c.t - t).abs() <= CROSSING_TOLERANCE)
        })
        .collect();
    let at = |want: bool| -> Vec<String> {
        FIG5_FALLS
            .iter()
            .zip(&matched)
            .filter(|(_, &m)| m == want)
            .map(|(t, _)| format!("{t}"))
            .collect()
    };
    let (hit, miss) = (and_list(&at(true)), and_list(&at(false)));
    let all = m.crossings.len() == FIG5_FALLS.len() && matched.iter().all(|&m| m);
    // Falls as claimed, some at the study's times: the violation reproduces, not every time.
    let outcome = if all {
        Outcome::Reproduced
    } else if !m.crossings.is_empty() && matched.iter().any(|&m| m) {
        Outcome::Partly
    } else {
        Outcome::NotReproduced
    };
    let why = format!(
        "{} falls{}{}; the first fall comes from the start, where no input within the bounds keeps the ball on; the later ones follow the disturbances",
        m.crossings.len(),
        if hit.is_empty() {
            String::new()
        } else {
            format!(", within {CROSSING_TOLERANCE} s of the study's {hit} s")
        },
        if miss.is_empty() {
            String::new()
        } else {
            format!(", none near its {miss} s")
        },
    );
    Some(
        verdict(
            format!("{} s", times(m)),
            crossing_values(m, &FIG5_FALLS),
            outcome,
            why,
        )
        .because(start_cause(m)),
    )
}

fn fig5_mpc_bounds(e: &Evidence) -> Option<Verdict> {
    let m = e.metrics(RunKey::Fig5Mpc)?;
    Some(verdict(
        format!("falls at {} s", times(m)),
        crossing_values(m, &[]),
        Outcome::of(kept(m)),
        "the first fall comes from the start, infeasible for any controller within the force bounds; the later ones follow the drone displacements at 20 s and 28 s",
    ).because(start_cause(m)))
}

/// The windows between fig5's disturbances (15, 20, 28 s) and the next event, s.
const FIG5_WINDOWS: [(Real, Real); 3] = [(15.0, 20.0), (20.0, 28.0), (28.0, 30.0)];

fn fig5_mpc_recovers_faster(e: &Evidence) -> Option<Verdict> {
    let (lqr, mpc) = (e.get(RunKey::Fig5LqrSat)?, e.get(RunKey::Fig5Mpc)?);
    let settle = |r: &RunView| -> Vec<Option<Real>> {
        FIG5_WINDOWS
            .iter()
            .map(|&(a, b)| settling_time(r.run, r.layout, a, b))
            .collect()
    };
    let (sl, sm) = (settle(lqr), settle(mpc));
    // Per window: is the MPC at least as fast, and strictly faster?
    let faster: Vec<(bool, bool)> = sl
        .iter()
        .zip(&sm)
        .map(|(l, m)| match (l, m) {
            (_, None) => (false, false),
            (None, Some(_)) => (true, true),
            (Some(l), Some(m)) => (m <= l, m < l),
        })
        .collect();
    let outcome = if faster.iter().all(|f| f.0) {
        Outcome::Reproduced
    } else if faster.iter().any(|f| f.1) {
        Outcome::Partly
    } else {
        Outcome::NotReproduced
    };
    let windows = |want: bool| -> String {
        let w: Vec<String> = FIG5_WINDOWS
            .iter()
            .zip(&faster)
            .filter(|(_, f)| f.0 == want)
            .map(|((a, _), _)| format!("{a}"))
            .collect();
        and_list(&w)
    };
    let show = |v: &[Option<Real>]| {
        v.iter()
            .map(|t| t.map_or("-".into(), |t| format!("{t:.1}")))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    let mut values = vec![];
    for (who, v) in [("MPC", &sm), ("LQR", &sl)] {
        for (&(from, _), t) in FIG5_WINDOWS.iter().zip(v.iter()) {
            values.push(value(format!("{who} settling after {from} s"), "s", *t));
        }
    }
    let definition =
        "settling: |x| < 0.1 m and |z - z_ref| < 0.1 m until the next event; '-' = not settled";
    let why = match outcome {
        Outcome::Partly => format!(
            "the MPC settles first after {} s, not after {} s ({definition})",
            windows(true),
            windows(false)
        ),
        _ => definition.to_string(),
    };
    Some(verdict(
        format!(
            "settling after 15 / 20 / 28 s: MPC {} s, LQR {} s",
            show(&sm),
            show(&sl)
        ),
        values,
        outcome,
        why,
    ))
}

/// Time of fig5's reference step, s.
const FIG5_STEP: Real = 30.0;

fn fig5_similar_rise(e: &Evidence) -> Option<Verdict> {
    let tl = rise(e, RunKey::Fig5LqrSat, FIG5_STEP)?;
    let tm = rise(e, RunKey::Fig5Mpc, FIG5_STEP)?;
    Some(verdict(
        format!("z1 90 % rise after the 30 s step: MPC {tm:.2} s, LQR {tl:.2} s"),
        vec![
            value("MPC z1 rise after 30 s", "s", Some(tm)),
            value("LQR z1 rise after 30 s", "s", Some(tl)),
        ],
        Outcome::of((tl - tm).abs() <= 0.25 * tl.max(tm)),
        "rise times differ by more than 25 %",
    ))
}

#[cfg(test)]
mod tests {
    //! Each checker on hand-made runs: one that agrees with the claim and one that does not.

    use super::*;
    use crate::control::StepInfo;
    use crate::model::Quantity;
    use crate::sim::{Crossing, Peak, Sample};

    const TS: Real = 0.2;

    fn layout() -> StateLayout {
        StateLayout::new(2)
    }

    fn bounds() -> InputBounds {
        InputBounds::study(2)
    }

    /// A run of `n` samples at `TS` whose z1 follows `z1(t)` toward the reference
    /// `z1_ref(t)`, with every other altitude at its reference, the ball at `ball(t)`,
    /// F1 = `f1` and the given crossings.
    fn run(
        n: usize,
        z1: impl Fn(Real) -> Real,
        z1_ref: impl Fn(Real) -> Real,
        ball: impl Fn(Real) -> Real,
        f1: Real,
        crossings: &[Real],
    ) -> Run {
        let l = layout();
        let (kz1, kz2, kx) = (
            l.position(Quantity::Altitude(0)),
            l.position(Quantity::Altitude(1)),
            l.position(Quantity::BallPosition),
        );
        let samples: Vec<Sample> = (0..n)
            .map(|k| {
                let t = k as Real * TS;
                let mut x = vec![0.0; l.n_states()];
                let mut x_ref = vec![0.0; l.n_states()];
                (x[kz1], x_ref[kz1]) = (z1(t), z1_ref(t));
                (x[kz2], x_ref[kz2]) = (2.0, 2.0);
                x[kx] = ball(t);
                Sample {
                    t,
                    x,
                    u: vec![f1, 0.0],
                    x_ref,
                    info: StepInfo::static_law(false),
                    step_ns: 0,
                }
            })
            .collect();
        let final_state = samples.last().map(|s| s.x.clone()).unwrap_or_default();
        Run {
            samples,
            final_state,
            final_time: n as Real * TS,
            final_sample: Some(n),
            ts: TS,
            crossings: crossings.iter().map(|&t| Crossing { t, side: 1 }).collect(),
            peak_ball: Peak {
                t: 0.0,
                value: if crossings.is_empty() { 0.5 } else { 1.5 },
            },
            notes: vec![],
            stopped: None,
        }
    }

    /// z1 from 4.5 m toward 2 m with time constant `tau`.
    fn approach(tau: Real) -> impl Fn(Real) -> Real {
        move |t| 2.0 + 2.5 * (-t / tau).exp()
    }

    fn still(_: Real) -> Real {
        0.0
    }

    fn evidence<'a>(runs: &[(RunKey, &'a Run)]) -> Evidence<'a> {
        let mut e = Evidence::default();
        for &(k, r) in runs {
            e.insert(k, r, layout(), &bounds());
        }
        e
    }

    fn checker(id: ClaimId) -> &'static Checker {
        CHECKERS.iter().find(|c| c.id == id).unwrap()
    }

    fn check(id: ClaimId, runs: &[(RunKey, &Run)]) -> Verdict {
        (checker(id).check)(&evidence(runs)).expect("decidable")
    }

    #[test]
    fn fig3_lqr_falls_within_the_tolerance_of_1_75_s() {
        let at = |t: Real| run(10, approach(1.0), |_| 2.0, still, 0.0, &[t]);
        let yes = check(ClaimId::Fig3LqrFalls, &[(RunKey::Fig3Lqr, &at(1.9))]);
        assert_eq!(yes.outcome, Outcome::Reproduced);
        assert_eq!(yes.ours, "1.90 s");
        assert_eq!(yes.values[0].colift, Some(1.9));
        assert_eq!(yes.cause, None);
        let none = run(10, approach(1.0), |_| 2.0, still, 0.0, &[]);
        let v = check(ClaimId::Fig3LqrFalls, &[(RunKey::Fig3Lqr, &none)]);
        assert!(v.outcome == Outcome::NotReproduced && v.ours == "no fall");
        assert_eq!(v.cause, None);
    }

    #[test]
    fn fig3_lqr_falls_at_another_time_is_partly_reproduced() {
        // The violation reproduces, the time does not.
        let early = run(10, approach(1.0), |_| 2.0, still, 0.0, &[0.79]);
        let v = check(ClaimId::Fig3LqrFalls, &[(RunKey::Fig3Lqr, &early)]);
        assert_eq!(v.outcome, Outcome::Partly);
        assert!(
            v.why
                .starts_with("the ball leaves the beam as claimed, but 0.96 s earlier"),
            "{}",
            v.why
        );
        // Before 1.5 s: the fall comes from the start.
        assert_eq!(v.cause, Some(Cause::InfeasibleStart));
        let late = run(10, approach(1.0), |_| 2.0, still, 0.0, &[2.5]);
        let v = check(ClaimId::Fig3LqrFalls, &[(RunKey::Fig3Lqr, &late)]);
        assert_eq!(v.outcome, Outcome::Partly);
        assert!(v.why.contains("0.75 s later"), "{}", v.why);
        assert_eq!(v.cause, None);
    }

    #[test]
    fn a_force_claim_needs_f1_out_of_its_bounds() {
        for (id, key) in [
            (ClaimId::Fig3LqrForce, RunKey::Fig3Lqr),
            (
                ClaimId::Fig4R0004Force,
                RunKey::Fig4Lqr {
                    weight: LqrWeight::R0004,
                    saturated: false,
                },
            ),
        ] {
            let out = run(5, approach(1.0), |_| 2.0, still, -40.0, &[]);
            let within = run(5, approach(1.0), |_| 2.0, still, -30.0, &[]);
            let fig4_rest: Vec<(RunKey, Run)> = FIG4
                .iter()
                .filter(|&&k| k != key)
                .map(|&k| (k, within.clone()))
                .collect();
            let with = |r: &Run| -> Verdict {
                let mut runs: Vec<(RunKey, &Run)> =
                    fig4_rest.iter().map(|(k, r)| (*k, r)).collect();
                runs.push((key, r));
                check(id, &runs)
            };
            let yes = with(&out);
            assert_eq!(yes.outcome, Outcome::Reproduced, "{id:?}");
            assert_eq!(yes.ours, "F1 in [-40.0, -40.0] N");
            assert_eq!(with(&within).outcome, Outcome::NotReproduced, "{id:?}");
        }
    }

    #[test]
    fn the_mpc_keeps_its_bounds_only_without_a_fall() {
        for (id, key) in [
            (ClaimId::Fig3MpcBounds, RunKey::Fig3Mpc),
            (ClaimId::Fig5MpcBounds, RunKey::Fig5Mpc),
        ] {
            let kept = run(5, approach(1.0), |_| 2.0, still, 0.0, &[]);
            let fell = run(5, approach(1.0), |_| 2.0, still, 0.0, &[0.74]);
            let other = run(5, approach(1.0), |_| 2.0, still, 0.0, &[]);
            let v = |r: &Run| check(id, &[(key, r), (RunKey::Fig5LqrSat, &other)]);
            assert_eq!(v(&kept).outcome, Outcome::Reproduced, "{id:?}");
            let no = v(&fell);
            assert_eq!(no.outcome, Outcome::NotReproduced, "{id:?}");
            assert_eq!(no.cause, Some(Cause::InfeasibleStart), "{id:?}");
            assert!(no.ours.starts_with("falls at 0.74"), "{}", no.ours);
            // A fall after 1.5 s is not the start's.
            let later = run(5, approach(1.0), |_| 2.0, still, 0.0, &[21.0]);
            assert_eq!(v(&later).cause, None, "{id:?}");
        }
    }

    #[test]
    fn slower_altitudes_compare_the_90_percent_rise_times() {
        let (fast, slow) = (
            run(60, approach(0.5), |_| 2.0, still, 0.0, &[]),
            run(60, approach(1.5), |_| 2.0, still, 0.0, &[]),
        );
        let v = |lqr: &Run, mpc: &Run| {
            check(
                ClaimId::Fig3MpcSlower,
                &[(RunKey::Fig3Lqr, lqr), (RunKey::Fig3Mpc, mpc)],
            )
        };
        let yes = v(&fast, &slow);
        // 90 % of the way: t = tau ln 10, rounded up to the sample grid.
        assert_eq!(yes.ours, "z1 90 % rise: MPC 3.60 s, LQR 1.20 s");
        assert_eq!(yes.outcome, Outcome::Reproduced);
        assert_eq!(v(&slow, &fast).outcome, Outcome::NotReproduced);
    }

    #[test]
    fn only_r0004_unsaturated_may_keep_the_ball() {
        let kept = run(5, approach(1.0), |_| 2.0, still, 0.0, &[]);
        let fell = run(5, approach(1.0), |_| 2.0, still, 0.0, &[0.8]);
        let only = RunKey::Fig4Lqr {
            weight: LqrWeight::R0004,
            saturated: false,
        };
        let yes: Vec<(RunKey, &Run)> = FIG4
            .iter()
            .map(|&k| (k, if k == only { &kept } else { &fell }))
            .collect();
        let v = check(ClaimId::Fig4OnlyR0004, &yes);
        assert!(
            v.outcome == Outcome::Reproduced && v.ours == "lqr-r0.004",
            "{}",
            v.ours
        );
        let none: Vec<(RunKey, &Run)> = FIG4.iter().map(|&k| (k, &fell)).collect();
        let v = check(ClaimId::Fig4OnlyR0004, &none);
        assert!(v.outcome == Outcome::NotReproduced && v.ours == "none keeps it");
        assert_eq!(v.cause, Some(Cause::InfeasibleStart));
        assert_eq!(
            v.why,
            "first falls at 0.80 / 0.80 / 0.80 / 0.80 / 0.80 / 0.80 s"
        );
        let two: Vec<(RunKey, &Run)> = FIG4
            .iter()
            .map(|&k| {
                (
                    k,
                    if k == only || k == FIG4[0] {
                        &kept
                    } else {
                        &fell
                    },
                )
            })
            .collect();
        let v = check(ClaimId::Fig4OnlyR0004, &two);
        assert_eq!(v.outcome, Outcome::NotReproduced);
        // lqr-r0.004 keeps the ball: no fall from the start to blame.
        assert_eq!(v.cause, None);
    }

    #[test]
    fn fig5_lqr_falls_three_times_near_the_studys_times() {
        let mpc = run(5, approach(1.0), |_| 2.0, still, 0.0, &[]);
        let v = |falls: &[Real]| {
            let lqr = run(5, approach(1.0), |_| 2.0, still, 0.0, falls);
            check(
                ClaimId::Fig5LqrFalls,
                &[(RunKey::Fig5LqrSat, &lqr), (RunKey::Fig5Mpc, &mpc)],
            )
        };
        let yes = v(&[1.9, 21.1, 28.8]);
        assert_eq!(yes.outcome, Outcome::Reproduced);
        assert_eq!(yes.ours, "1.90, 21.10, 28.80 s");
        assert_eq!(yes.values[1].study, Some(21.0));
        // No fall near any of the study's times.
        let no = v(&[5.0, 10.0]);
        assert_eq!(no.outcome, Outcome::NotReproduced);
        assert!(
            no.why
                .starts_with("2 falls, none near its 1.75, 21 and 29 s"),
            "{}",
            no.why
        );
        assert_eq!(v(&[]).outcome, Outcome::NotReproduced);
    }

    #[test]
    fn fig5_lqr_falls_at_some_of_the_studys_times_is_partly_reproduced() {
        let mpc = run(5, approach(1.0), |_| 2.0, still, 0.0, &[]);
        let v = |falls: &[Real]| {
            let lqr = run(5, approach(1.0), |_| 2.0, still, 0.0, falls);
            check(
                ClaimId::Fig5LqrFalls,
                &[(RunKey::Fig5LqrSat, &lqr), (RunKey::Fig5Mpc, &mpc)],
            )
        };
        // colift's figures on the study's model: the later falls match, the first does not.
        let p = v(&[0.72, 20.91, 29.10]);
        assert_eq!(p.outcome, Outcome::Partly);
        assert!(
            p.why.starts_with(
                "3 falls, within 0.25 s of the study's 21 and 29 s, none near its 1.75 s"
            ),
            "{}",
            p.why
        );
        assert_eq!(p.cause, Some(Cause::InfeasibleStart));
        // Two of the three falls, at their times.
        let two = v(&[1.75, 21.0]);
        assert_eq!(two.outcome, Outcome::Partly);
        assert_eq!(two.cause, None);
    }

    /// fig5-like runs: the ball at 0 and z1 at its reference except for a disturbance
    /// right after each of 15, 20 and 28 s that lasts `recover` s.
    fn disturbed(recover: Real) -> Run {
        let off = move |t: Real| {
            FIG5_WINDOWS
                .iter()
                .any(|&(a, _)| t >= a - 1e-9 && t < a + recover - 1e-9)
        };
        run(
            170,
            move |t| if off(t) { 2.5 } else { 2.0 },
            |_| 2.0,
            still,
            0.0,
            &[],
        )
    }

    #[test]
    fn faster_recovery_compares_settling_after_every_disturbance() {
        let (quick, slow) = (disturbed(0.6), disturbed(1.2));
        let v = |lqr: &Run, mpc: &Run| {
            check(
                ClaimId::Fig5MpcRecoversFaster,
                &[(RunKey::Fig5LqrSat, lqr), (RunKey::Fig5Mpc, mpc)],
            )
        };
        let yes = v(&slow, &quick);
        assert_eq!(yes.outcome, Outcome::Reproduced, "{}", yes.ours);
        assert_eq!(
            yes.ours,
            "settling after 15 / 20 / 28 s: MPC 0.6 / 0.6 / 0.6 s, LQR 1.2 / 1.2 / 1.2 s"
        );
        assert_eq!(v(&quick, &slow).outcome, Outcome::NotReproduced);
        // An MPC that never settles after 28 s, and is slower before, is not faster.
        let never = disturbed(3.0);
        assert_eq!(v(&slow, &never).outcome, Outcome::NotReproduced);
    }

    #[test]
    fn faster_after_some_disturbances_only_is_partly_reproduced() {
        // Neither settles within the 2 s after 28 s; the MPC is faster after 15 and 20 s.
        let (quick, slow) = (disturbed(2.5), disturbed(3.0));
        let v = check(
            ClaimId::Fig5MpcRecoversFaster,
            &[(RunKey::Fig5LqrSat, &slow), (RunKey::Fig5Mpc, &quick)],
        );
        assert_eq!(v.outcome, Outcome::Partly, "{}", v.ours);
        assert_eq!(
            v.ours,
            "settling after 15 / 20 / 28 s: MPC 2.6 / 2.6 / - s, LQR 3.0 / 3.0 / - s"
        );
        assert!(
            v.why
                .starts_with("the MPC settles first after 15 and 20 s, not after 28 s"),
            "{}",
            v.why
        );
    }

    #[test]
    fn similar_rise_times_are_within_a_quarter() {
        let step = |tau: Real| {
            run(
                200,
                move |t| {
                    if t < FIG5_STEP - 1e-9 {
                        2.0
                    } else {
                        3.5 - 1.5 * (-(t - FIG5_STEP) / tau).exp()
                    }
                },
                |t| if t < FIG5_STEP - 1e-9 { 2.0 } else { 3.5 },
                still,
                0.0,
                &[],
            )
        };
        let v = |lqr: &Run, mpc: &Run| {
            check(
                ClaimId::Fig5SimilarRise,
                &[(RunKey::Fig5LqrSat, lqr), (RunKey::Fig5Mpc, mpc)],
            )
        };
        let (a, b, c) = (step(1.0), step(1.1), step(2.0));
        assert_eq!(v(&a, &b).outcome, Outcome::Reproduced);
        let no = v(&a, &c);
        assert_eq!(no.outcome, Outcome::NotReproduced);
        assert_eq!(
            no.ours,
            "z1 90 % rise after the 30 s step: MPC 4.80 s, LQR 2.40 s"
        );
    }

    #[test]
    fn claims_without_their_runs_are_left_out() {
        let r = run(5, approach(1.0), |_| 2.0, still, 0.0, &[1.8]);
        let claims = check_claims(&evidence(&[(RunKey::Fig3Lqr, &r)]));
        let ids: Vec<ClaimId> = claims.iter().map(|c| c.id).collect();
        assert_eq!(ids, [ClaimId::Fig3LqrFalls, ClaimId::Fig3LqrForce]);
        // A reproduced claim carries no explanation; the other keeps its own.
        assert!(claims[0].reproduced && claims[0].why.is_empty());
        assert_eq!(claims[0].verdict, Outcome::Reproduced);
        assert_eq!(claims[1].why, "F1 stays within the bounds");
        assert!(!claims[1].reproduced && claims[1].verdict == Outcome::NotReproduced);
        // Partly is not `reproduced` (the old boolean key).
        let early = run(5, approach(1.0), |_| 2.0, still, 0.0, &[0.8]);
        let claims = check_claims(&evidence(&[(RunKey::Fig3Lqr, &early)]));
        assert_eq!(claims[0].verdict, Outcome::Partly);
        assert!(!claims[0].reproduced);
        assert_eq!(claims[0].cause, Some(Cause::InfeasibleStart));
        let json = serde_json::to_value(&claims[0]).unwrap();
        assert_eq!(json["verdict"], "partly");
        assert_eq!(json["reproduced"], false);
        assert_eq!(json["cause"], "infeasible-start");
        assert_eq!(claims[0].experiment, Experiment::Fig3);
    }

    #[test]
    fn claim_ids_serialize_as_their_text() {
        for c in &CHECKERS {
            let json = serde_json::to_value(c.id).unwrap();
            assert_eq!(json, c.id.as_str());
            assert!(c.id.as_str().starts_with(c.id.experiment().name()));
            assert!(c.runs.iter().all(|k| k.experiment() == c.id.experiment()));
        }
    }
}
