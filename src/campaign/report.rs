//! The campaign report: answers from the table (`REPORT.md`, `report.json`).
//!
//! Computed from the campaign's description and table alone ([`CampaignReport::compute`]),
//! so `colift montecarlo merge` recomputes it from merged shards and gets the unsharded
//! report. Methods ([`super::stats`]): Wilson 95 % intervals for the probability that the
//! ball leaves the beam; type-7 quantiles (5 / 50 / 95 %); paired comparisons of every pair
//! of runs on the same samples (Newcombe's method 10 for the difference of the fall
//! probabilities; the mean paired difference with a normal interval and the share of
//! samples where the first is smaller, Wilson, for continuous metrics); sensitivity as
//! Spearman's rank correlation of each drawn parameter with the fall indicator and with the
//! peak `|x|`, flagged when beyond `1.96 / sqrt(n - 1)` (the 95 % level of a zero
//! correlation); percentile envelopes over time from the kept series (the first
//! [`super::SERIES_SAMPLES`] samples by index: exact quantiles over those, the same set for
//! every sharding).

use super::stats::{
    newcombe_paired, paired_difference, quantile, spearman, wilson, Interval, Paired,
    PairedDifference, Z95,
};
use super::table::{CampaignMeta, METRICS};
use super::SampleResult;
use crate::scenario::ControllerKind;
use crate::Real;
use serde::Serialize;
use std::fmt::Write;

/// Metrics summarized by quantiles, compared in pairs and drawn as ECDFs.
pub const KEY_METRICS: [&str; 7] = [
    "peak_abs_x_m",
    "time_off_beam_s",
    "rms_tracking_error_m",
    "final_tracking_error_m",
    "recovery_s",
    "peak_force_n",
    "control_effort_n2s",
];

/// Quantiles of one metric of one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Quantiles {
    /// Metric name.
    pub metric: String,
    /// Runs with a value.
    pub n: usize,
    /// 5 %.
    pub p5: Real,
    /// 50 %.
    pub p50: Real,
    /// 95 %.
    pub p95: Real,
}

/// One run over the campaign.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// Run label.
    pub run: String,
    /// Samples.
    pub n: u64,
    /// Samples where the ball left the beam.
    pub falls: u64,
    /// Probability that the ball leaves the beam, Wilson 95 %.
    pub p_fall: Interval,
    /// Samples whose run stopped early or did not run.
    pub stopped: u64,
    /// Quantiles of [`KEY_METRICS`].
    pub quantiles: Vec<Quantiles>,
}

/// A paired comparison of two runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairSummary {
    /// First run.
    pub first: String,
    /// Second run.
    pub second: String,
    /// Paired counts of the fall.
    pub falls: Paired,
    /// `P(fall first) - P(fall second)`, Newcombe's paired 95 % interval.
    pub p_fall_difference: Interval,
    /// Per metric of [`KEY_METRICS`]: `first - second`.
    pub metrics: Vec<(String, PairedDifference)>,
}

/// Rank correlation of one drawn parameter with a run's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sensitivity {
    /// Run.
    pub run: String,
    /// Parameter key.
    pub parameter: String,
    /// Spearman with the fall indicator.
    pub with_fall: Real,
    /// Spearman with the peak `|x|`.
    pub with_peak: Real,
}

/// One percentile envelope: per sample time, 5 / 50 / 95 % of a quantity over the kept series.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Envelope {
    /// Run.
    pub run: String,
    /// Quantity (`x`, `z1`, ..).
    pub quantity: String,
    /// Sample times, s.
    pub t: Vec<Real>,
    /// 5 %.
    pub p5: Vec<Real>,
    /// 50 %.
    pub p50: Vec<Real>,
    /// 95 %.
    pub p95: Vec<Real>,
}

/// A claim of the study judged on the campaign.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClaimJudgement {
    /// The claim.
    pub claim: String,
    /// `supported`, `contradicted` or `not shown` (the interval holds 0).
    pub verdict: String,
    /// The evidence, in words.
    pub evidence: String,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CampaignReport {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Sample range.
    pub samples: [u64; 2],
    /// Uncertain parameters: key, distribution name, nominal.
    pub parameters: Vec<(String, String, Real)>,
    /// Per run.
    pub runs: Vec<RunSummary>,
    /// Every pair of runs.
    pub pairs: Vec<PairSummary>,
    /// Sensitivity table.
    pub sensitivity: Vec<Sensitivity>,
    /// `1.96 / sqrt(n - 1)`: correlations beyond are flagged.
    pub sensitivity_threshold: Real,
    /// Claims judged.
    pub claims: Vec<ClaimJudgement>,
    /// Envelopes per run and quantity.
    pub envelopes: Vec<Envelope>,
    /// Samples the envelopes are over.
    pub envelope_samples: u64,
}

fn column(results: &[SampleResult], run: usize, metric: &str) -> Vec<Option<Real>> {
    let j = super::table::metric_index(metric);
    results.iter().map(|r| r.rows[run].values[j]).collect()
}

fn sorted(v: &[Option<Real>]) -> Vec<Real> {
    let mut s: Vec<Real> = v
        .iter()
        .flatten()
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    s.sort_by(|a, b| a.total_cmp(b));
    s
}

impl CampaignReport {
    /// The report of a campaign's rows (all samples of `meta`'s range, in order).
    pub fn compute(meta: &CampaignMeta, results: &[SampleResult]) -> Self {
        let labels = meta.runs();
        let n = results.len() as u64;
        let fell = |run: usize| -> Vec<bool> {
            column(results, run, "fell")
                .iter()
                .map(|v| v == &Some(1.0))
                .collect()
        };
        let runs = labels
            .iter()
            .enumerate()
            .map(|(i, label)| {
                let f = fell(i);
                let falls = f.iter().filter(|&&b| b).count() as u64;
                RunSummary {
                    run: label.clone(),
                    n,
                    falls,
                    p_fall: wilson(falls, n, Z95),
                    stopped: results.iter().filter(|r| r.rows[i].stop.is_some()).count() as u64,
                    quantiles: KEY_METRICS
                        .iter()
                        .map(|m| {
                            let s = sorted(&column(results, i, m));
                            Quantiles {
                                metric: m.to_string(),
                                n: s.len(),
                                p5: quantile(&s, 0.05),
                                p50: quantile(&s, 0.5),
                                p95: quantile(&s, 0.95),
                            }
                        })
                        .collect(),
                }
            })
            .collect();
        let mut pairs = vec![];
        for a in 0..labels.len() {
            for b in a + 1..labels.len() {
                let (fa, fb) = (fell(a), fell(b));
                let mut c = Paired::default();
                for (x, y) in fa.iter().zip(&fb) {
                    match (x, y) {
                        (true, true) => c.both += 1,
                        (true, false) => c.first_only += 1,
                        (false, true) => c.second_only += 1,
                        (false, false) => c.neither += 1,
                    }
                }
                pairs.push(PairSummary {
                    first: labels[a].clone(),
                    second: labels[b].clone(),
                    falls: c,
                    p_fall_difference: newcombe_paired(c, Z95),
                    metrics: KEY_METRICS
                        .iter()
                        .map(|m| {
                            let d =
                                paired_difference(&column(results, a, m), &column(results, b, m));
                            (m.to_string(), d)
                        })
                        .collect(),
                });
            }
        }
        let mut sensitivity = vec![];
        for (i, label) in labels.iter().enumerate() {
            let f: Vec<Real> = fell(i).iter().map(|&b| Real::from(u8::from(b))).collect();
            let peak: Vec<Real> = column(results, i, "peak_abs_x_m")
                .iter()
                .map(|v| v.unwrap_or(Real::INFINITY))
                .collect();
            for (p, param) in meta.parameters.iter().enumerate() {
                let x: Vec<Real> = results.iter().map(|r| r.rows[i].params[p]).collect();
                sensitivity.push(Sensitivity {
                    run: label.clone(),
                    parameter: param.key.clone(),
                    with_fall: spearman(&x, &f),
                    with_peak: spearman(&x, &peak),
                });
            }
        }
        let (envelopes, envelope_samples) = envelopes(meta, results);
        let mut report = CampaignReport {
            scenario: meta.scenario.name.clone(),
            seed: meta.seed,
            samples: [meta.start, meta.end],
            parameters: meta
                .parameters
                .iter()
                .map(|p| (p.key.clone(), p.dist.name().to_string(), p.dist.nominal()))
                .collect(),
            runs,
            pairs,
            sensitivity,
            sensitivity_threshold: Z95 / ((n as Real) - 1.0).max(1.0).sqrt(),
            claims: vec![],
            envelopes,
            envelope_samples,
        };
        report.claims = report.judge(meta);
        report
    }

    /// The study's claims (the MPC keeps the ball better; it recovers faster) judged on the
    /// first MPC run against the first LQR run, when the scenario has both.
    fn judge(&self, meta: &CampaignMeta) -> Vec<ClaimJudgement> {
        let kind = |mpc: bool| {
            meta.scenario
                .runs
                .iter()
                .find(|r| (r.controller.kind == ControllerKind::Mpc) == mpc)
                .map(|r| r.label.clone())
        };
        let (Some(mpc), Some(lqr)) = (kind(true), kind(false)) else {
            return vec![];
        };
        let Some((pair, sign)) = self.pairs.iter().find_map(|p| {
            if p.first == mpc && p.second == lqr {
                Some((p, 1.0))
            } else if p.first == lqr && p.second == mpc {
                Some((p, -1.0))
            } else {
                None
            }
        }) else {
            return vec![];
        };
        let oriented = |i: &Interval| {
            let (a, b) = (sign * i.low, sign * i.high);
            Interval {
                estimate: sign * i.estimate,
                low: a.min(b),
                high: a.max(b),
            }
        };
        let verdict = |i: &Interval| {
            if i.high < 0.0 {
                "supported"
            } else if i.low > 0.0 {
                "contradicted"
            } else {
                "not shown"
            }
            .to_string()
        };
        let mut out = vec![];
        let d = oriented(&pair.p_fall_difference);
        out.push(ClaimJudgement {
            claim: format!(
                "the MPC keeps the ball on the beam more often than the LQR (`{mpc}` vs `{lqr}`)"
            ),
            verdict: verdict(&d),
            evidence: format!(
                "P(fall, {mpc}) - P(fall, {lqr}) = {} [{}, {}] (Newcombe paired 95 %)",
                f3(d.estimate),
                f3(d.low),
                f3(d.high)
            ),
        });
        for (metric, claim) in [
            (
                "time_off_beam_s",
                "the MPC keeps the ball off the beam for less time",
            ),
            (
                "recovery_s",
                "the MPC recovers faster after the disturbances",
            ),
        ] {
            if let Some((_, m)) = pair.metrics.iter().find(|(n, _)| n == metric) {
                if m.n == 0 {
                    continue;
                }
                let d = oriented(&m.mean);
                out.push(ClaimJudgement {
                    claim: claim.into(),
                    verdict: verdict(&d),
                    evidence: format!(
                        "mean paired difference of `{metric}` ({mpc} - {lqr}) = {} [{}, {}] s over {} samples",
                        f3(d.estimate), f3(d.low), f3(d.high), m.n
                    ),
                });
            }
        }
        out
    }

    /// `REPORT.md`.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "# Monte Carlo campaign `{}`\n", self.scenario);
        let _ = writeln!(
            s,
            "Samples {} to {} ({} samples), seed {}. Every run sees the same drawn plant per sample (paired). Intervals are 95 %.\n",
            self.samples[0],
            self.samples[1].saturating_sub(1),
            self.samples[1] - self.samples[0],
            self.seed
        );
        if !self.parameters.is_empty() {
            s.push_str("## Uncertain parameters\n\n| parameter | distribution | nominal (design) |\n|---|---|---|\n");
            for (k, d, nom) in &self.parameters {
                let _ = writeln!(s, "| `{k}` | {d} | {} |", g(*nom));
            }
            s.push('\n');
        }
        s.push_str("## The ball leaves the beam\n\n| run | falls | P(fall) | Wilson 95 % | stopped early |\n|---|---|---|---|---|\n");
        for r in &self.runs {
            let _ = writeln!(
                s,
                "| {} | {} of {} | {} | [{}, {}] | {} |",
                r.run,
                r.falls,
                r.n,
                g(r.p_fall.estimate),
                g(r.p_fall.low),
                g(r.p_fall.high),
                r.stopped
            );
        }
        s.push_str("\n## Quantiles (5 / 50 / 95 %)\n\n| metric |");
        for r in &self.runs {
            let _ = write!(s, " {} |", r.run);
        }
        s.push_str("\n|---|");
        s.push_str(&"---|".repeat(self.runs.len()));
        s.push('\n');
        for (j, m) in KEY_METRICS.iter().enumerate() {
            let _ = write!(s, "| `{m}` |");
            for r in &self.runs {
                let q = &r.quantiles[j];
                let _ = write!(s, " {} / {} / {} |", g(q.p5), g(q.p50), g(q.p95));
            }
            s.push('\n');
        }
        if !self.pairs.is_empty() {
            s.push_str("\n## Paired differences (first - second)\n\nFalls: Newcombe's paired interval (method 10). Metrics: mean of the per-sample differences with a normal interval, and the share of samples where the first is smaller (Wilson).\n\n| first | second | quantity | difference [95 %] | first smaller [95 %] |\n|---|---|---|---|---|\n");
            for p in &self.pairs {
                let d = &p.p_fall_difference;
                let _ = writeln!(
                    s,
                    "| {} | {} | P(fall) | {} [{}, {}] | - |",
                    p.first,
                    p.second,
                    f3(d.estimate),
                    f3(d.low),
                    f3(d.high)
                );
                for (m, d) in &p.metrics {
                    let _ = writeln!(
                        s,
                        "| {} | {} | `{m}` | {} [{}, {}] | {} [{}, {}] |",
                        p.first,
                        p.second,
                        g(d.mean.estimate),
                        g(d.mean.low),
                        g(d.mean.high),
                        f3(d.first_smaller.estimate),
                        f3(d.first_smaller.low),
                        f3(d.first_smaller.high)
                    );
                }
            }
        }
        if !self.claims.is_empty() {
            s.push_str("\n## The study's claims, judged statistically\n\nSupported when the whole 95 % interval favours the MPC, contradicted when it favours the LQR, not shown when it holds 0.\n\n| claim | verdict | evidence |\n|---|---|---|\n");
            for c in &self.claims {
                let _ = writeln!(s, "| {} | **{}** | {} |", c.claim, c.verdict, c.evidence);
            }
        }
        if !self.sensitivity.is_empty() {
            let _ = writeln!(
                s,
                "\n## Sensitivity: which drawn parameter explains the failures\n\nSpearman rank correlation of each parameter with the fall (0/1) and with the peak |x|; `*` beyond {} (95 % level of no correlation).\n\n| run | parameter | with fall | with peak abs x |\n|---|---|---|---|",
                f3(self.sensitivity_threshold)
            );
            for x in &self.sensitivity {
                let mark = |v: Real| {
                    if v.is_nan() {
                        "-".to_string()
                    } else if v.abs() > self.sensitivity_threshold {
                        format!("{} *", f3(v))
                    } else {
                        f3(v)
                    }
                };
                let _ = writeln!(
                    s,
                    "| {} | `{}` | {} | {} |",
                    x.run,
                    x.parameter,
                    mark(x.with_fall),
                    mark(x.with_peak)
                );
            }
        }
        let _ = writeln!(
            s,
            "\n## Envelopes\n\nPercentile envelopes (5 / 50 / 95 %) of the ball position and the altitudes over time, over the first {} samples (exact quantiles at each sample time): `report.json` (`envelopes`) and `figures/` when built with figures. `samples.csv` / `samples.parquet` hold every row.",
            self.envelope_samples
        );
        s
    }
}

/// Envelopes of every run and quantity over the kept series.
fn envelopes(meta: &CampaignMeta, results: &[SampleResult]) -> (Vec<Envelope>, u64) {
    let names = meta.series_names();
    let clock = crate::sim::SampleClock::new(meta.scenario.ts);
    let kept = results.iter().filter(|r| !r.series.is_empty()).count() as u64;
    let mut out = vec![];
    for (run, label) in meta.runs().iter().enumerate() {
        let steps = results
            .iter()
            .flat_map(|r| r.series.iter().filter(|s| s.run == run).map(|s| s.k + 1))
            .max()
            .unwrap_or(0) as usize;
        for (q, name) in names.iter().enumerate() {
            let mut per_k: Vec<Vec<Real>> = vec![vec![]; steps];
            for r in results {
                for s in r.series.iter().filter(|s| s.run == run) {
                    let v = s.values[q];
                    if v.is_finite() {
                        per_k[s.k as usize].push(v);
                    }
                }
            }
            let mut e = Envelope {
                run: label.clone(),
                quantity: name.clone(),
                t: vec![],
                p5: vec![],
                p50: vec![],
                p95: vec![],
            };
            for (k, mut v) in per_k.into_iter().enumerate() {
                v.sort_by(|a, b| a.total_cmp(b));
                e.t.push(clock.time(k));
                e.p5.push(quantile(&v, 0.05));
                e.p50.push(quantile(&v, 0.5));
                e.p95.push(quantile(&v, 0.95));
            }
            out.push(e);
        }
    }
    (out, kept)
}

/// Three decimals.
fn f3(v: Real) -> String {
    if v.is_nan() {
        "-".into()
    } else {
        format!("{v:.3}")
    }
}

/// Four significant figures, in the shortest form that reads back as the rounded value.
fn g(v: Real) -> String {
    if v.is_nan() {
        return "-".into();
    }
    let rounded: Real = format!("{v:.3e}").parse().unwrap_or(v);
    if rounded != 0.0 && (rounded.abs() < 1e-4 || rounded.abs() >= 1e6) {
        format!("{rounded:e}")
    } else {
        format!("{rounded}")
    }
}

/// The names of the metric columns, for documentation tables.
pub fn metric_names() -> Vec<&'static str> {
    METRICS.iter().map(|(n, _)| *n).collect()
}
