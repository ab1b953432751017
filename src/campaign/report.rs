//! The campaign report: answers from the table (`REPORT.md`, `report.json`).
//!
//! Computed from the campaign's description and table alone, streamed sample by sample in
//! memory independent of the number of samples ([`ReportBuilder`]: counts, sums and
//! quantile sketches, then passes over the rows already written;
//! [`CampaignReport::compute`] over a slice), so `colift montecarlo merge` recomputes it
//! from merged shards and gets the unsharded report. Methods ([`super::stats`]): Wilson 95 % intervals for the probability that the
//! ball leaves the beam; type-7 quantiles (5 / 50 / 95 %), exact up to [`SKETCH_K`] samples
//! and above from a deterministic quantile sketch ([`super::sketch`]) whose rank-error bound
//! the report gives; paired comparisons of every pair
//! of runs on the same samples (Newcombe's method 10 for the difference of the fall
//! probabilities; the mean paired difference with a normal interval and the share of
//! samples where the first is smaller, Wilson, for continuous metrics); sensitivity as
//! Spearman's rank correlation of each drawn parameter with the fall indicator and with the
//! peak `|x|` (the ranks of the parameter and the peak from their sketches: exact up to
//! [`SKETCH_K`] samples, else within the bound), flagged when beyond `1.96 / sqrt(n - 1)` (the 95 % level of a zero
//! correlation); percentile envelopes over time from the kept series (the first
//! [`super::SERIES_SAMPLES`] samples by index: exact quantiles over those, the same set for
//! every sharding).

use super::sketch::{QuantileSketch, SortedSketch, SKETCH_K};
use super::stats::{
    newcombe_paired, quantile, wilson, Interval, Logistic, Paired, PairedDifference,
    LOGISTIC_ITERATIONS, Z95,
};
use super::table::{metric_index, CampaignMeta, Row, METRICS};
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

/// Most points of a curve of the ECDF figure ([`ReportBuilder::ecdf`]).
pub const ECDF_POINTS: usize = SKETCH_K;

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
    /// The quantile sketch's rank-error bound `E` ([`QuantileSketch::rank_error_bound`]):
    /// each quantile's value has its exact rank within `E` of the rank asked for (0: exact).
    pub rank_error: u64,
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
    /// Logistic fit of the fall on the standardized parameter
    /// ([`logistic_fit`](super::stats::logistic_fit)): the change of the log-odds of a fall
    /// per standard deviation; `None` when there is no finite fit (no fall, all falls, or
    /// the parameter separates them).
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
    /// `k` of the quantile sketches ([`SKETCH_K`]): quantiles and ranks are exact up to `k`
    /// samples.
    pub sketch_k: usize,
    /// The largest rank-error bound of any sketch (quantiles, ECDFs, the ranks of the rank
    /// correlations), of `samples` values; 0 when every one is exact.
    pub rank_error: u64,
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
    /// The quantile sketch's rank-error bound (0: exact quantiles).
    pub rank_error: u64,
    /// Samples where a cable would have had to push (`cable_pushed` = 1): the rigid-cable
    /// model is not valid in those runs.
    pub pushed: u64,
    /// Share of samples where a cable pushed, Wilson 95 %.
    pub p_pushed: Interval,
}

/// The report's state over a stream of samples, in sample order ([`ReportBuilder::add`]),
/// in memory independent of the number of samples: counts (falls, stops, pushes, paired
/// falls), sums (of each drawn parameter, of each paired difference), the least cable
/// tension, and a [`QuantileSketch`] per run for each of the [`KEY_METRICS`] and the least
/// tension and per drawn parameter (at most `k + 1` values a level, `log2(N / k) + 2`
/// levels; exact up to `k` = [`SKETCH_K`] samples). What needs a second look at the rows
/// (the variances of the paired differences and of the parameters, the rank correlations,
/// the logistic fits) is computed in [`ReportBuilder::finish`] by passes over the rows
/// already written ([`Replay`]: the CLI reads `samples.csv` back, line by line), memory
/// `O(runs x parameters)`. The percentile envelopes keep the series of the first
/// [`RunOptions::series_below`](super::RunOptions) samples only (bounded).
///
/// With the sketches exact (at most `k` samples), every number equals the in-memory
/// functions of [`super::stats`] over the columns ([`quantile`],
/// [`paired_difference`](super::stats::paired_difference),
/// [`spearman`](super::stats::spearman), [`logistic_fit`](super::stats::logistic_fit)) to
/// the bit: the same sums in the same order.
#[derive(Debug, Clone)]
pub struct ReportBuilder {
    meta: CampaignMeta,
    k: usize,
    n: u64,
    falls: Vec<u64>,
    stopped: Vec<u64>,
    pushed: Vec<u64>,
    /// `[run][metric]`: the [`KEY_METRICS`] then `min_cable_tension_n`, finite values.
    sketches: Vec<Vec<QuantileSketch>>,
    /// `[run]`: samples whose peak `|x|` is missing or not finite (ranked at the top).
    peak_missing: Vec<u64>,
    /// `[run]`: the least finite cable tension.
    least_tension: Vec<Real>,
    /// `[parameter]`: the drawn values (finite).
    param_sketches: Vec<QuantileSketch>,
    /// `[parameter]`: sum of the drawn values (in sample order), and non-finite ones.
    param_sum: Vec<Real>,
    param_missing: Vec<u64>,
    /// Per pair of runs `(a, b)`, `a < b`, in order: paired fall counts and, per key
    /// metric, `(n, sum of first - second, first < second)`.
    pairs: Vec<(Paired, Vec<(u64, Real, u64)>)>,
    /// `[run][quantity][k]`: the kept series' finite values at step `k`.
    series: Vec<Vec<Vec<Vec<Real>>>>,
    kept: u64,
}

/// Replays a campaign's rows in sample order, one sample's rows (in run order) per call of
/// the visitor; as many times as [`ReportBuilder::finish`] asks (at most
/// [`LOGISTIC_ITERATIONS`] ` + 3`).
pub type Replay<'a> = dyn FnMut(&mut dyn FnMut(&[Row])) -> Result<(), String> + 'a;

/// The ECDFs of the [`KEY_METRICS`] ([`ReportBuilder::ecdf`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Ecdf {
    /// Samples of the campaign.
    pub samples: u64,
    /// `[metric][run]`: sorted values, each a step of `1 / len` (every finite value when
    /// they are at most the points asked for and the sketch is exact, else that many at
    /// evenly spaced ranks).
    pub values: Vec<Vec<Vec<Real>>>,
    /// Every curve holds every finite value (no thinning, no sketch error).
    pub exact: bool,
    /// Most points of a curve.
    pub points: usize,
}

fn sorted_finite(v: &[Real]) -> Vec<Real> {
    let mut s: Vec<Real> = v.iter().copied().filter(|x| x.is_finite()).collect();
    s.sort_by(|a, b| a.total_cmp(b));
    s
}

/// Two-pass Pearson accumulator of one pair of rank sequences.
#[derive(Debug, Clone, Copy, Default)]
struct PearsonSums {
    sxy: Real,
    sxx: Real,
    syy: Real,
}

impl PearsonSums {
    /// Pearson's `r` from the co-moments (`NaN` when a side is constant or `n < 2`).
    fn r(&self, n: u64) -> Real {
        if n < 2 || self.sxx == 0.0 || self.syy == 0.0 {
            Real::NAN
        } else {
            self.sxy / (self.sxx * self.syy).sqrt()
        }
    }
}

/// One logistic fit run over the replays: Newton's method of
/// [`super::stats::logistic_fit`], one pass a step.
#[derive(Debug, Clone, Copy)]
struct LogisticState {
    mean: Real,
    sd: Real,
    a: Real,
    b: Real,
    iterations: usize,
    /// The step converged; the next pass computes the information at the optimum.
    converged: bool,
    /// `Some` when done.
    result: Option<Option<Logistic>>,
    /// This pass's sums: `g0, g1, h00, h01, h11`.
    sums: [Real; 5],
}

impl LogisticState {
    fn accumulate(&mut self, x: Real, y: bool) {
        let zi = (x - self.mean) / self.sd;
        let p = 1.0 / (1.0 + (-(self.a + self.b * zi)).exp());
        let r = Real::from(u8::from(y)) - p;
        let w = p * (1.0 - p);
        let s = &mut self.sums;
        s[0] += r;
        s[1] += r * zi;
        s[2] += w;
        s[3] += w * zi;
        s[4] += w * zi * zi;
    }

    /// Ends a pass: a Newton step, or the Wald interval after the converged step.
    fn end_pass(&mut self) {
        let [g0, g1, h00, h01, h11] = std::mem::take(&mut self.sums);
        if self.converged {
            let se = (h00 / (h00 * h11 - h01 * h01)).sqrt();
            let b = self.b;
            self.result = Some(Some(Logistic {
                intercept: self.a,
                slope: Interval {
                    estimate: b,
                    low: b - Z95 * se,
                    high: b + Z95 * se,
                },
                iterations: self.iterations,
            }));
            return;
        }
        self.iterations += 1;
        let det = h00 * h11 - h01 * h01;
        if !det.is_finite() || det <= 0.0 {
            self.result = Some(None);
            return;
        }
        let (da, db) = ((h11 * g0 - h01 * g1) / det, (h00 * g1 - h01 * g0) / det);
        self.a += da;
        self.b += db;
        if self.b.is_nan() || self.b.abs() > 30.0 {
            self.result = Some(None);
        } else if da.abs().max(db.abs()) < 1e-10 {
            self.converged = true;
        } else if self.iterations == LOGISTIC_ITERATIONS {
            self.result = Some(None);
        }
    }
}

impl ReportBuilder {
    /// An empty report of the campaign `meta` describes, with sketches of [`SKETCH_K`].
    pub fn new(meta: &CampaignMeta) -> Self {
        Self::with_sketch(meta, SKETCH_K)
    }

    /// An empty report whose sketches compact above `k` values (tests of the sketched
    /// report on small campaigns).
    pub fn with_sketch(meta: &CampaignMeta, k: usize) -> Self {
        let runs = meta.runs().len();
        let q = meta.series_names().len();
        let np = meta.parameters.len();
        let sketch = QuantileSketch::new(k);
        ReportBuilder {
            meta: meta.clone(),
            k,
            n: 0,
            falls: vec![0; runs],
            stopped: vec![0; runs],
            pushed: vec![0; runs],
            sketches: vec![vec![sketch.clone(); KEY_METRICS.len() + 1]; runs],
            peak_missing: vec![0; runs],
            least_tension: vec![Real::NAN; runs],
            param_sketches: vec![sketch; np],
            param_sum: vec![0.0; np],
            param_missing: vec![0; np],
            pairs: (0..runs * runs.saturating_sub(1) / 2)
                .map(|_| (Paired::default(), vec![(0, 0.0, 0); KEY_METRICS.len()]))
                .collect(),
            series: vec![vec![vec![]; q]; runs],
            kept: 0,
        }
    }

    /// Adds the next sample (samples in increasing order, one row per run).
    pub fn add(&mut self, r: &SampleResult) {
        self.n += 1;
        let tension = metric_index("min_cable_tension_n");
        let pushed = metric_index("cable_pushed");
        let fell = metric_index("fell");
        let peak = metric_index("peak_abs_x_m");
        let runs = self.falls.len();
        for (i, row) in r.rows.iter().enumerate().take(runs) {
            let f = row.values[fell] == Some(1.0);
            self.falls[i] += u64::from(f);
            self.stopped[i] += u64::from(row.stop.is_some());
            self.pushed[i] += u64::from(row.values[pushed] == Some(1.0));
            for (j, m) in KEY_METRICS.iter().enumerate() {
                if let Some(v) = row.values[metric_index(m)].filter(|v| v.is_finite()) {
                    self.sketches[i][j].push(v);
                }
            }
            if !row.values[peak].is_some_and(Real::is_finite) {
                self.peak_missing[i] += 1;
            }
            if let Some(t) = row.values[tension].filter(|v| v.is_finite()) {
                self.sketches[i][KEY_METRICS.len()].push(t);
                let least = &mut self.least_tension[i];
                if least.is_nan() || t.total_cmp(least).is_lt() {
                    *least = t;
                }
            }
        }
        if let Some(row) = r.rows.first() {
            for p in 0..self.param_sum.len() {
                let x = row.params.get(p).copied().unwrap_or(Real::NAN);
                self.param_sum[p] += x;
                if x.is_finite() {
                    self.param_sketches[p].push(x);
                } else {
                    self.param_missing[p] += 1;
                }
            }
        }
        let mut pair = 0;
        for a in 0..runs {
            for b in a + 1..runs {
                let (Some(ra), Some(rb)) = (r.rows.get(a), r.rows.get(b)) else {
                    pair += 1;
                    continue;
                };
                let (c, metrics) = &mut self.pairs[pair];
                match (ra.values[fell] == Some(1.0), rb.values[fell] == Some(1.0)) {
                    (true, true) => c.both += 1,
                    (true, false) => c.first_only += 1,
                    (false, true) => c.second_only += 1,
                    (false, false) => c.neither += 1,
                }
                for (j, m) in KEY_METRICS.iter().enumerate() {
                    let at = metric_index(m);
                    if let (Some(x), Some(y)) = (ra.values[at], rb.values[at]) {
                        let s = &mut metrics[j];
                        s.0 += 1;
                        s.1 += x - y;
                        s.2 += u64::from(x < y);
                    }
                }
                pair += 1;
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

    /// The values the builder holds (sketches and envelope series), in `f64`s: what its
    /// memory grows with.
    pub fn retained(&self) -> usize {
        let sketches: usize = self
            .sketches
            .iter()
            .flatten()
            .chain(&self.param_sketches)
            .map(QuantileSketch::retained)
            .sum();
        let series: usize = self.series.iter().flatten().flatten().map(Vec::len).sum();
        sketches + series
    }

    /// The ECDFs of the [`KEY_METRICS`] per run, at most `points` values a curve (from the
    /// sketches: every value when exact and at most `points`, else `points` values at
    /// evenly spaced ranks, within `1 / (2 points) + E / n` of the exact ECDF, `E` the
    /// sketch's rank-error bound).
    pub fn ecdf(&self, points: usize) -> Ecdf {
        let mut exact = true;
        let values = (0..KEY_METRICS.len())
            .map(|j| {
                self.sketches
                    .iter()
                    .map(|run| {
                        let s = &run[j];
                        exact &= s.is_exact() && s.len() <= points as u64;
                        s.sorted().spread(points)
                    })
                    .collect()
            })
            .collect();
        Ecdf {
            samples: self.n,
            values,
            exact,
            points,
        }
    }

    /// The report: the counts, sums and sketches, and passes of `replay` over the rows
    /// (the same rows [`ReportBuilder::add`] was given, in the same order) for the
    /// variances, rank correlations and logistic fits. Fails only when the replay does.
    pub fn finish(&self, replay: &mut Replay<'_>) -> Result<CampaignReport, String> {
        let meta = &self.meta;
        let labels = meta.runs();
        let runs_n = labels.len();
        let n = self.n;
        let np = meta.parameters.len();
        let nf = n as Real;
        let sorted: Vec<Vec<SortedSketch>> = self
            .sketches
            .iter()
            .map(|run| run.iter().map(QuantileSketch::sorted).collect())
            .collect();
        let params: Vec<SortedSketch> = self
            .param_sketches
            .iter()
            .map(QuantileSketch::sorted)
            .collect();
        let peak_j = KEY_METRICS
            .iter()
            .position(|m| *m == "peak_abs_x_m")
            .expect("a key metric");
        let fell_at = metric_index("fell");
        let peak_at = metric_index("peak_abs_x_m");
        // Mid-ranks: a drawn parameter and the peak from their sketches (non-finite or
        // missing values tied at the top), the fall from its counts.
        let param_rank = |p: usize, x: Real| {
            if x.is_finite() {
                params[p].mid_rank(x)
            } else {
                params[p].len() as Real + (self.param_missing[p] as Real + 1.0) / 2.0
            }
        };
        let peak_rank = |i: usize, v: Option<Real>| match v.filter(|v| v.is_finite()) {
            Some(v) => sorted[i][peak_j].mid_rank(v),
            None => sorted[i][peak_j].len() as Real + (self.peak_missing[i] as Real + 1.0) / 2.0,
        };
        let fall_rank = |i: usize, f: bool| {
            let zeros = (n - self.falls[i]) as Real;
            if f {
                zeros + (self.falls[i] as Real + 1.0) / 2.0
            } else {
                (zeros + 1.0) / 2.0
            }
        };
        let param_mean: Vec<Real> = self.param_sum.iter().map(|s| s / nf).collect();
        // Pass 1: the squared deviations of the paired differences and the parameters, the
        // sums of the ranks.
        let mut pair_sq = vec![vec![0.0; KEY_METRICS.len()]; self.pairs.len()];
        let mut param_sq = vec![0.0; np];
        let mut rank_sum_param = vec![0.0; np];
        let mut rank_sum_fall = vec![0.0; runs_n];
        let mut rank_sum_peak = vec![0.0; runs_n];
        let pair_mean: Vec<Vec<Real>> = self
            .pairs
            .iter()
            .map(|(_, m)| m.iter().map(|&(k, s, _)| s / k as Real).collect())
            .collect();
        let key_at: Vec<usize> = KEY_METRICS.iter().map(|m| metric_index(m)).collect();
        replay(&mut |rows: &[Row]| {
            let mut pair = 0;
            for a in 0..runs_n {
                for b in a + 1..runs_n {
                    if let (Some(ra), Some(rb)) = (rows.get(a), rows.get(b)) {
                        for (j, &at) in key_at.iter().enumerate() {
                            if let (Some(x), Some(y)) = (ra.values[at], rb.values[at]) {
                                let d = x - y - pair_mean[pair][j];
                                pair_sq[pair][j] += d * d;
                            }
                        }
                    }
                    pair += 1;
                }
            }
            if let Some(row) = rows.first() {
                for p in 0..np {
                    let x = row.params.get(p).copied().unwrap_or(Real::NAN);
                    param_sq[p] += (x - param_mean[p]) * (x - param_mean[p]);
                    rank_sum_param[p] += param_rank(p, x);
                }
            }
            for (i, row) in rows.iter().enumerate().take(runs_n) {
                rank_sum_fall[i] += fall_rank(i, row.values[fell_at] == Some(1.0));
                rank_sum_peak[i] += peak_rank(i, row.values[peak_at]);
            }
        })?;
        // Pass 2 and on: the rank co-moments (pass 2), the logistic fits (a Newton step a
        // pass, then the information at the optimum).
        let mut with_fall = vec![vec![PearsonSums::default(); np]; runs_n];
        let mut with_peak = vec![vec![PearsonSums::default(); np]; runs_n];
        let mut fits: Vec<Vec<LogisticState>> = (0..runs_n)
            .map(|i| {
                (0..np)
                    .map(|p| {
                        let ones = self.falls[i];
                        let sd = (param_sq[p] / (nf - 1.0)).sqrt();
                        let none = n < 3
                            || self.param_missing[p] > 0
                            || ones == 0
                            || ones == n
                            || sd.is_nan()
                            || sd <= 0.0;
                        LogisticState {
                            mean: param_mean[p],
                            sd,
                            a: 0.0,
                            b: 0.0,
                            iterations: 0,
                            converged: false,
                            result: none.then_some(None),
                            sums: [0.0; 5],
                        }
                    })
                    .collect()
            })
            .collect();
        let mut first = true;
        loop {
            let active = fits.iter().flatten().any(|f| f.result.is_none());
            if !first && !active {
                break;
            }
            let ranks_now = first;
            replay(&mut |rows: &[Row]| {
                let Some(row0) = rows.first() else { return };
                for p in 0..np {
                    let x = row0.params.get(p).copied().unwrap_or(Real::NAN);
                    let rx = if ranks_now {
                        param_rank(p, x) - rank_sum_param[p] / nf
                    } else {
                        0.0
                    };
                    for (i, row) in rows.iter().enumerate().take(runs_n) {
                        let f = row.values[fell_at] == Some(1.0);
                        if ranks_now {
                            let rf = fall_rank(i, f) - rank_sum_fall[i] / nf;
                            let rp = peak_rank(i, row.values[peak_at]) - rank_sum_peak[i] / nf;
                            for (s, ry) in [(&mut with_fall[i][p], rf), (&mut with_peak[i][p], rp)]
                            {
                                s.sxy += rx * ry;
                                s.sxx += rx * rx;
                                s.syy += ry * ry;
                            }
                        }
                        let fit = &mut fits[i][p];
                        if fit.result.is_none() {
                            fit.accumulate(x, f);
                        }
                    }
                }
            })?;
            for fit in fits.iter_mut().flatten() {
                if fit.result.is_none() {
                    fit.end_pass();
                }
            }
            first = false;
        }
        let runs = labels
            .iter()
            .enumerate()
            .map(|(i, label)| {
                let falls = self.falls[i];
                let t = &sorted[i][KEY_METRICS.len()];
                let tension = (!t.is_empty()).then(|| TensionQuantiles {
                    n: t.len() as usize,
                    least: self.least_tension[i],
                    p5: t.quantile(0.05),
                    p50: t.quantile(0.5),
                    p95: t.quantile(0.95),
                    rank_error: t.rank_error_bound(),
                    pushed: self.pushed[i],
                    p_pushed: wilson(self.pushed[i], t.len(), Z95),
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
                            let s = &sorted[i][j];
                            Quantiles {
                                metric: m.to_string(),
                                n: s.len() as usize,
                                p5: s.quantile(0.05),
                                p50: s.quantile(0.5),
                                p95: s.quantile(0.95),
                                rank_error: s.rank_error_bound(),
                            }
                        })
                        .collect(),
                    tension,
                }
            })
            .collect();
        let mut pairs = vec![];
        let mut pair = 0;
        for a in 0..runs_n {
            for b in a + 1..runs_n {
                let (c, metrics) = &self.pairs[pair];
                pairs.push(PairSummary {
                    first: labels[a].clone(),
                    second: labels[b].clone(),
                    falls: *c,
                    p_fall_difference: newcombe_paired(*c, Z95),
                    metrics: KEY_METRICS
                        .iter()
                        .enumerate()
                        .map(|(j, m)| {
                            let (k, sum, smaller) = metrics[j];
                            let kf = k as Real;
                            let mean = sum / kf;
                            let var = if k > 1 {
                                pair_sq[pair][j] / (kf - 1.0)
                            } else {
                                Real::NAN
                            };
                            let half = Z95 * (var / kf).sqrt();
                            let d = PairedDifference {
                                n: k,
                                mean: Interval {
                                    estimate: mean,
                                    low: mean - half,
                                    high: mean + half,
                                },
                                first_smaller: wilson(smaller, k, Z95),
                            };
                            (m.to_string(), d)
                        })
                        .collect(),
                });
                pair += 1;
            }
        }
        let mut sensitivity = vec![];
        for (i, label) in labels.iter().enumerate() {
            for (p, param) in meta.parameters.iter().enumerate() {
                sensitivity.push(Sensitivity {
                    run: label.clone(),
                    parameter: param.key.clone(),
                    with_fall: with_fall[i][p].r(n),
                    with_peak: with_peak[i][p].r(n),
                    logistic: fits[i][p].result.flatten(),
                });
            }
        }
        let rank_error = sorted
            .iter()
            .flatten()
            .chain(&params)
            .map(SortedSketch::rank_error_bound)
            .max()
            .unwrap_or(0);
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
            sketch_k: self.k,
            rank_error,
            claims: vec![],
            envelopes,
            envelope_samples: self.kept,
        };
        report.claims = report.judge(meta);
        Ok(report)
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
        b.finish(&mut |visit| {
            for r in results {
                visit(&r.rows);
            }
            Ok(())
        })
        .expect("a replay of a slice does not fail")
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
        let n = self.samples[1] - self.samples[0];
        if self.rank_error == 0 {
            s.push_str("\nExact quantiles (type 7) of every sample's value.\n");
        } else {
            let _ = writeln!(
                s,
                "\nQuantiles (type 7) from a deterministic quantile sketch ({} values a level, exact up to {} samples): the value given for each quantile has its exact rank within {} of the {} samples ({} %) of the rank asked for; the ranks of the sensitivity table are within the same bound.",
                self.sketch_k,
                self.sketch_k,
                self.rank_error,
                n,
                g(100.0 * self.rank_error as Real / n.max(1) as Real)
            );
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
