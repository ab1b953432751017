//! The campaign report: answers from the table (`REPORT.md`, `report.json`).
//!
//! Computed from the campaign's description and table alone, streamed sample by sample
//! ([`ReportBuilder`], which keeps a few numbers per sample instead of the rows;
//! [`CampaignReport::compute`] over a slice), so `colift montecarlo merge` recomputes it
//! from merged shards and gets the unsharded report. Methods ([`super::stats`]): Wilson 95 % intervals for the probability that the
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
    logistic_fit, newcombe_paired, paired_difference, quantile, spearman, wilson, Interval,
    Logistic, Paired, PairedDifference, Z95,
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

/// Most rows the ECDF figure is drawn from ([`ReportBuilder::ecdf_rows`]).
pub const ECDF_ROWS: usize = 2000;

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
    /// The least cable tension per sample and the samples where a cable pushed (multibody
    /// plants; `None` on the linear ones).
    pub tension: Option<TensionQuantiles>,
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
    /// Logistic fit of the fall on the standardized parameter ([`logistic_fit`]): the
    /// change of the log-odds of a fall per standard deviation; `None` when there is no
    /// finite fit (no fall, all falls, or the parameter separates them).
    pub logistic: Option<Logistic>,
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

/// The cable tensions of one run over the campaign (multibody plants only).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TensionQuantiles {
    /// Samples with a tension (the run ran on a multibody plant).
    pub n: usize,
    /// The least `min_cable_tension_n` over every sample, N.
    pub least: Real,
    /// 5 / 50 / 95 % of the per-sample least tension, N.
    pub p5: Real,
    /// 50 %.
    pub p50: Real,
    /// 95 %.
    pub p95: Real,
    /// Samples where a cable would have had to push (`cable_pushed` = 1): the rigid-cable
    /// model is not valid in those runs.
    pub pushed: u64,
    /// Share of samples where a cable pushed, Wilson 95 %.
    pub p_pushed: Interval,
}

/// The report's state over a stream of samples, in sample order ([`ReportBuilder::add`]),
/// so a campaign never holds its rows: counts (falls, stops, pushes) and, per run, one
/// `f64` per sample for each of the [`KEY_METRICS`] and the least cable tension, one byte
/// for the fall, and one `f64` per sample for each drawn parameter, which exact quantiles,
/// paired differences and rank correlations need: `8 (8 R + P) + R` bytes per sample for
/// `R` runs and `P` parameters (two runs and ten parameters: 210 bytes, 2.1 MB at 10,000
/// samples). The percentile envelopes keep the series of the first
/// [`RunOptions::series_below`](super::RunOptions) samples only (bounded).
#[derive(Debug, Clone)]
pub struct ReportBuilder {
    meta: CampaignMeta,
    n: u64,
    falls: Vec<u64>,
    stopped: Vec<u64>,
    pushed: Vec<u64>,
    /// `[run][metric][sample]`: the [`KEY_METRICS`] then `min_cable_tension_n`, NaN when
    /// missing.
    columns: Vec<Vec<Vec<Real>>>,
    /// `[run][sample]`.
    fell: Vec<Vec<bool>>,
    /// `[parameter][sample]`.
    params: Vec<Vec<Real>>,
    /// `[run][quantity][k]`: the kept series' finite values at step `k`.
    series: Vec<Vec<Vec<Vec<Real>>>>,
    kept: u64,
}

fn sorted_finite(v: &[Real]) -> Vec<Real> {
    let mut s: Vec<Real> = v.iter().copied().filter(|x| x.is_finite()).collect();
    s.sort_by(|a, b| a.total_cmp(b));
    s
}

fn options(v: &[Real]) -> Vec<Option<Real>> {
    v.iter().map(|&x| (!x.is_nan()).then_some(x)).collect()
}

impl ReportBuilder {
    /// An empty report of the campaign `meta` describes.
    pub fn new(meta: &CampaignMeta) -> Self {
        let runs = meta.runs().len();
        let q = meta.series_names().len();
        ReportBuilder {
            meta: meta.clone(),
            n: 0,
            falls: vec![0; runs],
            stopped: vec![0; runs],
            pushed: vec![0; runs],
            columns: vec![vec![vec![]; KEY_METRICS.len() + 1]; runs],
            fell: vec![vec![]; runs],
            params: vec![vec![]; meta.parameters.len()],
            series: vec![vec![vec![]; q]; runs],
            kept: 0,
        }
    }

    /// Adds the next sample (samples in increasing order, one row per run).
    pub fn add(&mut self, r: &SampleResult) {
        self.n += 1;
        let tension = super::table::metric_index("min_cable_tension_n");
        let pushed = super::table::metric_index("cable_pushed");
        let fell = super::table::metric_index("fell");
        for (i, row) in r.rows.iter().enumerate().take(self.falls.len()) {
            let f = row.values[fell] == Some(1.0);
            self.falls[i] += u64::from(f);
            self.fell[i].push(f);
            self.stopped[i] += u64::from(row.stop.is_some());
            self.pushed[i] += u64::from(row.values[pushed] == Some(1.0));
            for (j, m) in KEY_METRICS.iter().enumerate() {
                let v = row.values[super::table::metric_index(m)];
                self.columns[i][j].push(v.unwrap_or(Real::NAN));
            }
            self.columns[i][KEY_METRICS.len()].push(row.values[tension].unwrap_or(Real::NAN));
        }
        if let Some(row) = r.rows.first() {
            for (p, col) in self.params.iter_mut().enumerate() {
                col.push(row.params.get(p).copied().unwrap_or(Real::NAN));
            }
        }
        if !r.series.is_empty() {
            self.kept += 1;
        }
        for s in &r.series {
            let Some(run) = self.series.get_mut(s.run) else {
                continue;
            };
            for (q, &v) in s.values.iter().enumerate().take(run.len()) {
                let at = &mut run[q];
                if at.len() <= s.k as usize {
                    at.resize(s.k as usize + 1, vec![]);
                }
                if v.is_finite() {
                    at[s.k as usize].push(v);
                }
            }
        }
    }

    /// Samples added.
    pub fn samples(&self) -> u64 {
        self.n
    }

    /// Rows for the ECDF figure: every sample's [`KEY_METRICS`] (the other metrics empty)
    /// when there are at most `max` samples, else `max` rows whose values are the order
    /// statistics at ranks `floor((k + 1/2) m / max)` of each run's `m` finite values, an
    /// ECDF within `1 / (2 max)` of the exact one everywhere (a value with `c` of `m` at or below it has `ceil(c max / m - 1/2)` of the `max` rows at or below it).
    pub fn ecdf_rows(&self, max: usize) -> Vec<SampleResult> {
        let labels = self.meta.runs();
        let n = self.n as usize;
        let exact = n <= max.max(1);
        let k_rows = if exact { n } else { max.max(1) };
        let sorted: Vec<Vec<Vec<Real>>> = if exact {
            vec![]
        } else {
            self.columns
                .iter()
                .map(|run| run.iter().map(|c| sorted_finite(c)).collect())
                .collect()
        };
        (0..k_rows)
            .map(|k| SampleResult {
                sample: if exact {
                    self.meta.start + k as u64
                } else {
                    k as u64
                },
                rows: labels
                    .iter()
                    .enumerate()
                    .map(|(i, label)| {
                        let mut values = vec![None; METRICS.len()];
                        for (j, m) in KEY_METRICS.iter().enumerate() {
                            values[super::table::metric_index(m)] = if exact {
                                let v = self.columns[i][j][k];
                                (!v.is_nan()).then_some(v)
                            } else {
                                let s = &sorted[i][j];
                                let at = ((2 * k + 1) * s.len()) / (2 * k_rows);
                                s.get(at).copied()
                            };
                        }
                        super::table::Row {
                            sample: k as u64,
                            run: label.clone(),
                            params: vec![],
                            values,
                            stop: None,
                        }
                    })
                    .collect(),
                series: vec![],
            })
            .collect()
    }

    /// The report.
    pub fn finish(&self) -> CampaignReport {
        let meta = &self.meta;
        let labels = meta.runs();
        let n = self.n;
        let runs = labels
            .iter()
            .enumerate()
            .map(|(i, label)| {
                let falls = self.falls[i];
                let t = sorted_finite(&self.columns[i][KEY_METRICS.len()]);
                let tension = (!t.is_empty()).then(|| TensionQuantiles {
                    n: t.len(),
                    least: t[0],
                    p5: quantile(&t, 0.05),
                    p50: quantile(&t, 0.5),
                    p95: quantile(&t, 0.95),
                    pushed: self.pushed[i],
                    p_pushed: wilson(self.pushed[i], t.len() as u64, Z95),
                });
                RunSummary {
                    run: label.clone(),
                    n,
                    falls,
                    p_fall: wilson(falls, n, Z95),
                    stopped: self.stopped[i],
                    quantiles: KEY_METRICS
                        .iter()
                        .enumerate()
                        .map(|(j, m)| {
                            let s = sorted_finite(&self.columns[i][j]);
                            Quantiles {
                                metric: m.to_string(),
                                n: s.len(),
                                p5: quantile(&s, 0.05),
                                p50: quantile(&s, 0.5),
                                p95: quantile(&s, 0.95),
                            }
                        })
                        .collect(),
                    tension,
                }
            })
            .collect();
        let mut pairs = vec![];
        for a in 0..labels.len() {
            for b in a + 1..labels.len() {
                let (fa, fb) = (&self.fell[a], &self.fell[b]);
                let mut c = Paired::default();
                for (x, y) in fa.iter().zip(fb) {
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
                        .enumerate()
                        .map(|(j, m)| {
                            let d = paired_difference(
                                &options(&self.columns[a][j]),
                                &options(&self.columns[b][j]),
                            );
                            (m.to_string(), d)
                        })
                        .collect(),
                });
            }
        }
        let peak_j = KEY_METRICS
            .iter()
            .position(|m| *m == "peak_abs_x_m")
            .expect("a key metric");
        let mut sensitivity = vec![];
        for (i, label) in labels.iter().enumerate() {
            let f: Vec<Real> = self.fell[i]
                .iter()
                .map(|&b| Real::from(u8::from(b)))
                .collect();
            let peak: Vec<Real> = self.columns[i][peak_j]
                .iter()
                .map(|&v| if v.is_nan() { Real::INFINITY } else { v })
                .collect();
            for (p, param) in meta.parameters.iter().enumerate() {
                let x = &self.params[p];
                sensitivity.push(Sensitivity {
                    run: label.clone(),
                    parameter: param.key.clone(),
                    with_fall: spearman(x, &f),
                    with_peak: spearman(x, &peak),
                    logistic: logistic_fit(x, &self.fell[i]),
                });
            }
        }
        let envelopes = self.envelopes();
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
            envelope_samples: self.kept,
        };
        report.claims = report.judge(meta);
        report
    }

    /// Envelopes of every run and quantity over the kept series.
    fn envelopes(&self) -> Vec<Envelope> {
        let names = self.meta.series_names();
        let clock = crate::sim::SampleClock::new(self.meta.scenario.ts);
        let mut out = vec![];
        for (run, label) in self.meta.runs().iter().enumerate() {
            let steps = self.series[run].iter().map(Vec::len).max().unwrap_or(0);
            for (q, name) in names.iter().enumerate() {
                let mut e = Envelope {
                    run: label.clone(),
                    quantity: name.clone(),
                    t: vec![],
                    p5: vec![],
                    p50: vec![],
                    p95: vec![],
                };
                for k in 0..steps {
                    let v = self.series[run][q]
                        .get(k)
                        .map_or_else(Vec::new, |v| sorted_finite(v));
                    e.t.push(clock.time(k));
                    e.p5.push(quantile(&v, 0.05));
                    e.p50.push(quantile(&v, 0.5));
                    e.p95.push(quantile(&v, 0.95));
                }
                out.push(e);
            }
        }
        out
    }
}

impl CampaignReport {
    /// The report of a campaign's rows (all samples of `meta`'s range, in order): the
    /// [`ReportBuilder`] fed every sample.
    pub fn compute(meta: &CampaignMeta, results: &[SampleResult]) -> Self {
        let mut b = ReportBuilder::new(meta);
        for r in results {
            b.add(r);
        }
        b.finish()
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
        if self.runs.iter().any(|r| r.tension.is_some()) {
            s.push_str("\n## Cable tension\n\nThe least tension of any cable over each sample's run (N): its least value over the campaign and its 5 / 50 / 95 % quantiles, and the samples where a cable would have had to push (tension below zero). The plant's cables are rigid links, a model that is not valid where a cable pushes: those samples' results are not physical.\n\n| run | samples | least | 5 / 50 / 95 % | cable pushed | share [Wilson 95 %] |\n|---|---|---|---|---|---|\n");
            for r in &self.runs {
                let Some(t) = &r.tension else {
                    let _ = writeln!(s, "| {} | 0 | - | - | - | - |", r.run);
                    continue;
                };
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} / {} / {} | {} of {}{} | {} [{}, {}] |",
                    r.run,
                    t.n,
                    g(t.least),
                    g(t.p5),
                    g(t.p50),
                    g(t.p95),
                    t.pushed,
                    t.n,
                    if t.pushed > 0 {
                        ": the rigid-cable model is not valid there"
                    } else {
                        ""
                    },
                    g(t.p_pushed.estimate),
                    g(t.p_pushed.low),
                    g(t.p_pushed.high)
                );
            }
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
                "\n## Sensitivity: which drawn parameter explains the failures\n\nSpearman rank correlation of each parameter with the fall (0/1) and with the peak |x|; `*` beyond {} (95 % level of no correlation). Logistic: the fall's log-odds per standard deviation of the parameter (maximum likelihood, Wald 95 %; `*` when the interval excludes 0; `-` when there is no finite fit: no fall, every sample falls, or the parameter separates them).\n\n| run | parameter | with fall | with peak abs x | logistic, per SD [95 %] |\n|---|---|---|---|---|",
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
                let logistic = x.logistic.map_or("-".to_string(), |l| {
                    let star = if l.slope.low > 0.0 || l.slope.high < 0.0 {
                        " *"
                    } else {
                        ""
                    };
                    format!(
                        "{} [{}, {}]{star}",
                        f3(l.slope.estimate),
                        f3(l.slope.low),
                        f3(l.slope.high)
                    )
                });
                let _ = writeln!(
                    s,
                    "| {} | `{}` | {} | {} | {logistic} |",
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
