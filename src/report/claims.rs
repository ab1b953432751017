//! The study's claims (DESIGN.md section 4), each checked against colift's runs of the
//! same experiment on a given plant with controllers on a given design model.
//!
//! Tolerances: a crossing time reproduces within 0.25 s (a little more than one sample);
//! "slower" and "faster" compare 90 % rise and settling times; "similar rise times"
//! means within 25 % of each other.

use super::Metrics;
use crate::model::{Layout, Quantity};
use crate::scenario::Scenario;
use crate::sim::Run;
use crate::Real;
use serde::Serialize;

/// Runs of the three experiments on one plant and design model: `(scenario, label, run)`.
pub struct Experiments<'a> {
    /// Every run, with its scenario.
    pub runs: Vec<(&'a Scenario, &'a str, &'a Run)>,
}

/// One claim, checked.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Claim {
    /// Short identifier (`fig3-lqr-falls`, ...).
    pub id: &'static str,
    /// The experiment.
    pub experiment: &'static str,
    /// What the study says.
    pub statement: &'static str,
    /// The study's figure.
    pub study: String,
    /// colift's figure.
    pub ours: String,
    /// Whether colift's runs agree with the claim.
    pub reproduced: bool,
    /// Why, where they differ.
    pub why: String,
}

/// Time tolerance for crossing times, s.
const CROSSING_TOLERANCE: Real = 0.25;

impl<'a> Experiments<'a> {
    fn get(&self, scenario: &str, label: &str) -> Option<(&'a Scenario, &'a Run)> {
        self.runs
            .iter()
            .find(|(s, l, _)| s.name == scenario && *l == label)
            .map(|(s, _, r)| (*s, *r))
    }

    fn metrics(&self, scenario: &str, label: &str) -> Option<Metrics> {
        self.get(scenario, label)
            .map(|(s, r)| Metrics::of(r, s.layout(), &s.input_bounds))
    }

    /// Every claim of DESIGN.md section 4 that these runs can check (a claim whose runs
    /// are missing is left out).
    pub fn claims(&self) -> Vec<Claim> {
        let mut out = vec![];
        let times = |m: &Metrics| {
            if m.crossings.is_empty() {
                "none".to_string()
            } else {
                m.crossings
                    .iter()
                    .map(|c| format!("{:.2}", c.t))
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        };
        let kept = |m: &Metrics| m.crossings.is_empty() && !m.input_bounds_exceeded;
        let f1 = |m: &Metrics| {
            format!(
                "F1 in [{:.1}, {:.1}] N",
                m.input_range[0][0], m.input_range[0][1]
            )
        };
        if let (Some(lqr), Some(mpc)) = (self.metrics("fig3", "lqr"), self.metrics("fig3", "mpc")) {
            let t = lqr.first_crossing;
            let ok = t.is_some_and(|t| (t - 1.75).abs() <= CROSSING_TOLERANCE);
            out.push(Claim::checked(
                "fig3-lqr-falls",
                "the LQR violates the ball bound and the ball falls at 1.75 s",
                "1.75 s",
                t.map_or("no fall".into(), |t| format!("{t:.2} s")),
                ok,
                match t {
                    Some(t) => format!(
                        "the ball falls {:.2} s {}: the 1 m altitude offset tilts the beam from t = 0, and with F four integrations from x no input within the bounds can level it in time",
                        (1.75 - t).abs(),
                        if t < 1.75 { "earlier" } else { "later" }
                    ),
                    None => "the ball stays on the beam".into(),
                },
            ));
            out.push(Claim::checked(
                "fig3-lqr-force",
                "the LQR's F1 violates the force bounds at the start",
                "F1 out of [-35, 30] N",
                f1(&lqr),
                lqr.input_bounds_exceeded,
                "F1 stays within the bounds",
            ));
            out.push(Claim::checked(
                "fig3-mpc-bounds",
                "the MPC keeps every bound",
                "no fall, forces in bounds",
                format!("falls at {}; peak |x| {:.2} m", times(&mpc), mpc.peak_ball.value),
                kept(&mpc),
                "from the study's start no input within the force bounds keeps |x| <= L: with the bound hard the MPC's problem is infeasible at the first steps, so the bound is soft and the ball leaves the beam",
            ));
            let rise = |label| {
                self.get("fig3", label)
                    .and_then(|(s, r)| rise_time(r, s.layout(), 0, 0.0))
            };
            if let (Some(tl), Some(tm)) = (rise("lqr"), rise("mpc")) {
                out.push(Claim::checked(
                    "fig3-mpc-slower",
                    "the MPC's altitudes are slightly slower than the LQR's",
                    "slightly slower",
                    format!("z1 90 % rise: MPC {tm:.2} s, LQR {tl:.2} s"),
                    tm >= tl,
                    "the MPC's altitudes settle first",
                ));
            }
        }
        let fig4: Vec<(&str, Metrics)> = [
            "lqr-r0.008",
            "lqr-r0.008-sat",
            "lqr-r0.004",
            "lqr-r0.004-sat",
            "lqr-r0.001",
            "lqr-r0.001-sat",
        ]
        .into_iter()
        .filter_map(|l| self.metrics("fig4", l).map(|m| (l, m)))
        .collect();
        if fig4.len() == 6 {
            let on: Vec<&str> = fig4
                .iter()
                .filter(|(_, m)| m.crossings.is_empty())
                .map(|(l, _)| *l)
                .collect();
            let falls: Vec<String> = fig4
                .iter()
                .map(|(_, m)| m.first_crossing.map_or("-".into(), |t| format!("{t:.2}")))
                .collect();
            out.push(Claim::checked(
                "fig4-only-r0.004",
                "only R = 0.004 without saturation keeps the ball on the beam",
                "lqr-r0.004 only",
                if on.is_empty() {
                    "none keeps it".into()
                } else {
                    on.join(", ")
                },
                on == ["lqr-r0.004"],
                format!("first falls at {} s", falls.join(" / ")),
            ));
            let unsat = &fig4[2].1;
            out.push(Claim::checked(
                "fig4-r0.004-force",
                "R = 0.004 without saturation drives F1 out of the bounds (the price the study names for keeping the ball)",
                "F1 out of bounds",
                f1(unsat),
                unsat.input_bounds_exceeded,
                "F1 stays within the bounds",
            ));
        }
        if let (Some(lqr), Some(mpc)) =
            (self.metrics("fig5", "lqr-sat"), self.metrics("fig5", "mpc"))
        {
            let study = [1.75, 21.0, 29.0];
            let ok = lqr.crossings.len() == 3
                && lqr
                    .crossings
                    .iter()
                    .zip(study)
                    .all(|(c, t)| (c.t - t).abs() <= CROSSING_TOLERANCE);
            out.push(Claim::checked(
                "fig5-lqr-falls",
                "the saturated LQR's ball falls at 1.75, 21 and 29 s",
                "1.75, 21, 29 s",
                format!("{} s", times(&lqr)),
                ok,
                "the first fall comes from the start, where no input within the bounds keeps the ball on; the later ones follow the disturbances",
            ));
            out.push(Claim::checked(
                "fig5-mpc-bounds",
                "the MPC keeps the bounds throughout",
                "no fall",
                format!("falls at {} s", times(&mpc)),
                kept(&mpc),
                "the first fall comes from the start, infeasible for any controller within the force bounds; the later ones follow the drone displacements at 20 s and 28 s",
            ));
            if let (Some((s, rl)), Some((_, rm))) =
                (self.get("fig5", "lqr-sat"), self.get("fig5", "mpc"))
            {
                let layout = s.layout();
                let windows = [(15.0, 20.0), (20.0, 28.0), (28.0, 30.0)];
                let settle = |r: &Run| -> Vec<Option<Real>> {
                    windows
                        .iter()
                        .map(|&(a, b)| settling_time(r, layout, a, b))
                        .collect()
                };
                let (sl, sm) = (settle(rl), settle(rm));
                let faster = sl.iter().zip(&sm).all(|(l, m)| match (l, m) {
                    (_, None) => false,
                    (None, Some(_)) => true,
                    (Some(l), Some(m)) => m <= l,
                });
                let show = |v: &[Option<Real>]| {
                    v.iter()
                        .map(|t| t.map_or("-".into(), |t| format!("{t:.1}")))
                        .collect::<Vec<_>>()
                        .join(" / ")
                };
                out.push(Claim::checked(
                    "fig5-mpc-recovers-faster",
                    "the MPC recovers faster after each disturbance",
                    "faster",
                    format!("settling after 15 / 20 / 28 s: MPC {} s, LQR {} s", show(&sm), show(&sl)),
                    faster,
                    "settling: |x| < 0.1 m and |z - z_ref| < 0.1 m until the next event; '-' = not settled",
                ));
                let (ml, mm) = (
                    rise_time(rl, layout, 0, 30.0),
                    rise_time(rm, layout, 0, 30.0),
                );
                if let (Some(tl), Some(tm)) = (ml, mm) {
                    out.push(Claim::checked(
                        "fig5-similar-rise",
                        "both track the reference steps with similar rise times",
                        "similar",
                        format!("z1 90 % rise after the 30 s step: MPC {tm:.2} s, LQR {tl:.2} s"),
                        (tl - tm).abs() <= 0.25 * tl.max(tm),
                        "rise times differ by more than 25 %",
                    ));
                }
            }
        }
        out
    }
}

impl Claim {
    /// A claim with its verdict; `why_not` is kept only when it does not reproduce. The
    /// experiment is the id's prefix (`fig3-..`).
    fn checked(
        id: &'static str,
        statement: &'static str,
        study: &str,
        ours: String,
        reproduced: bool,
        why_not: impl Into<String>,
    ) -> Self {
        Claim {
            id,
            experiment: id.split('-').next().unwrap_or(id),
            statement,
            study: study.into(),
            ours,
            reproduced,
            why: if reproduced {
                String::new()
            } else {
                why_not.into()
            },
        }
    }
}

/// Time from `from` until drone `drone`'s altitude first comes within 10 % of its step to
/// the reference in force at `from` (from the altitude at `from`).
pub fn rise_time(run: &Run, layout: Layout, drone: usize, from: Real) -> Option<Real> {
    let k = layout.position(Quantity::Altitude(drone));
    let start = run.samples.iter().find(|s| s.t >= from - 1e-9)?;
    let target = start.x_ref[k];
    let step = (start.x[k] - target).abs();
    if step == 0.0 {
        return Some(0.0);
    }
    run.samples
        .iter()
        .filter(|s| s.t >= from - 1e-9)
        .find(|s| (s.x[k] - target).abs() <= 0.1 * step)
        .map(|s| s.t - from)
}

/// Time from `from` after which, until `until`, the ball stays within 0.1 m of the centre
/// and every altitude within 0.1 m of its reference; `None` if it does not settle.
pub fn settling_time(run: &Run, layout: Layout, from: Real, until: Real) -> Option<Real> {
    let ball = layout.position(Quantity::BallPosition);
    let unsettled = |s: &crate::sim::Sample| {
        s.x[ball].abs() >= 0.1
            || (0..layout.n_drones).any(|i| {
                let k = layout.position(Quantity::Altitude(i));
                (s.x[k] - s.x_ref[k]).abs() >= 0.1
            })
    };
    let window: Vec<_> = run
        .samples
        .iter()
        .filter(|s| s.t >= from - 1e-9 && s.t < until - 1e-9)
        .collect();
    if window.last().is_none_or(|s| unsettled(s)) {
        return None;
    }
    let last_bad = window.iter().rposition(|s| unsettled(s));
    Some(last_bad.map_or(0.0, |i| window[i + 1].t - from))
}
