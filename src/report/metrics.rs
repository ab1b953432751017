//! Figures of merit of a run, as the study discusses them.

use crate::control::InputBounds;
use crate::model::{Quantity, StateLayout};
use crate::sim::{Crossing, Observer, Peak, Run, Step};
use crate::Real;
use serde::Serialize;

/// How far an applied input may lie outside its bounds before the run counts as leaving
/// them, N: a QP solution on a bound carries round-off of order `1e-8` N, which is not a
/// violation.
pub const INPUT_BOUND_TOLERANCE: Real = 1e-6;

/// What a run did, in the study's terms.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    /// Time of the first outward crossing of `|x| = L` (the ball falls), s.
    pub first_crossing: Option<Real>,
    /// Every outward crossing.
    pub crossings: Vec<Crossing>,
    /// Largest `|x|`, m, and when.
    pub peak_ball: Peak,
    /// Per input: smallest and largest value applied, N.
    pub input_range: Vec<[Real; 2]>,
    /// Whether any applied input left its bounds (by more than [`INPUT_BOUND_TOLERANCE`]).
    pub input_bounds_exceeded: bool,
    /// Lowest altitude of any drone at the samples, m.
    pub lowest_altitude: Real,
    /// `max_i |z_i - z_i,ref|` at the end of the run, m.
    pub final_tracking_error: Real,
    /// Largest predicted soft-bound violation reported by the controller.
    pub max_predicted_violation: Real,
    /// Steps whose status was not `solved`.
    pub unsolved_steps: usize,
}

/// Controller step wall times, microseconds (machine dependent: excluded from golden files).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimingStats {
    /// Number of steps.
    pub steps: usize,
    /// Mean.
    pub mean_us: Real,
    /// Median.
    pub median_us: Real,
    /// 99th percentile.
    pub p99_us: Real,
    /// Maximum.
    pub max_us: Real,
    /// Minimum.
    pub min_us: Real,
    /// Worst step: the largest over the steps of a run of each step's median over repeated
    /// identical runs (the slowest QP, without the operating system's preemptions); `None`
    /// from a single run.
    pub worst_step_us: Option<Real>,
}

impl TimingStats {
    /// Statistics of step times in nanoseconds.
    pub fn from_ns(ns: &[u64]) -> Self {
        let mut v: Vec<u64> = ns.to_vec();
        v.sort_unstable();
        let us = |x: u64| x as Real / 1000.0;
        let pick = |q: Real| {
            v.get(((v.len() as Real - 1.0) * q).round() as usize)
                .map_or(0.0, |&x| us(x))
        };
        TimingStats {
            steps: v.len(),
            mean_us: if v.is_empty() {
                0.0
            } else {
                v.iter().map(|&x| us(x)).sum::<Real>() / v.len() as Real
            },
            median_us: pick(0.5),
            p99_us: pick(0.99),
            max_us: v.last().map_or(0.0, |&x| us(x)),
            min_us: v.first().map_or(0.0, |&x| us(x)),
            worst_step_us: None,
        }
    }

    /// Statistics over repetitions of deterministic runs: `runs[i][r][k]` is the time of
    /// step `k` of run `i` in repetition `r` (every repetition of a run has the same steps).
    /// The percentiles are over every step; the worst step is the largest, over the runs and
    /// their steps, of a step's median over the repetitions.
    pub fn from_runs(runs: &[Vec<Vec<u64>>]) -> Self {
        let all: Vec<u64> = runs.iter().flatten().flatten().copied().collect();
        let mut stats = Self::from_ns(&all);
        let mut column = vec![];
        let mut worst: Option<u64> = None;
        for reps in runs {
            let steps = reps.iter().map(Vec::len).min().unwrap_or(0);
            for k in 0..steps {
                column.clear();
                column.extend(reps.iter().map(|r| r[k]));
                column.sort_unstable();
                worst = worst.max(Some(column[column.len() / 2]));
            }
        }
        stats.worst_step_us = worst.map(|ns| ns as Real / 1000.0);
        stats
    }
}

/// Step times of a run in bounded memory (an [`Observer`]): exact count, mean, minimum and
/// maximum, and a log-linear histogram for the percentiles. A time `v` ns below
/// `2^SUB_BITS` has its own bucket (exact); above, buckets split each octave
/// `[2^e, 2^(e+1))` into `2^SUB_BITS` equal parts and a percentile is reported at its
/// bucket's midpoint, within a relative `2^-(SUB_BITS+1)` (0.8 %) of the exact order
/// statistic. Memory is fixed (about 30 KiB) whatever the number of steps.
#[derive(Debug, Clone)]
pub struct StepTimes {
    counts: Vec<u64>,
    steps: u64,
    sum: u128,
    min: u64,
    max: u64,
}

/// Sub-bucket bits of [`StepTimes`]: 64 buckets per octave.
const SUB_BITS: u32 = 6;
const SUB: u64 = 1 << SUB_BITS;

impl Default for StepTimes {
    fn default() -> Self {
        Self::new()
    }
}

impl StepTimes {
    /// No steps yet; allocates the histogram.
    pub fn new() -> Self {
        StepTimes {
            counts: vec![0; (SUB + (64 - SUB_BITS as u64) * SUB) as usize],
            steps: 0,
            sum: 0,
            min: u64::MAX,
            max: 0,
        }
    }

    fn bucket(v: u64) -> usize {
        if v < SUB {
            return v as usize;
        }
        let e = 63 - v.leading_zeros();
        let sub = (v >> (e - SUB_BITS)) - SUB;
        (SUB + (e - SUB_BITS) as u64 * SUB + sub) as usize
    }

    /// The value a bucket stands for: itself below `2^SUB_BITS`, else its midpoint.
    fn value(bucket: usize) -> Real {
        let b = bucket as u64;
        if b < SUB {
            return b as Real;
        }
        let (octave, sub) = ((b - SUB) / SUB, (b - SUB) % SUB);
        let width = (1u64 << octave) as Real;
        (SUB + sub) as Real * width + 0.5 * (width - 1.0)
    }

    /// Takes one step time into account.
    pub fn add(&mut self, ns: u64) {
        self.counts[Self::bucket(ns)] += 1;
        self.steps += 1;
        self.sum += ns as u128;
        self.min = self.min.min(ns);
        self.max = self.max.max(ns);
    }

    /// The statistics, with the percentiles as [`TimingStats::from_ns`] picks them (the
    /// order statistic at rank `round((n - 1) q)`), from the histogram.
    pub fn stats(&self) -> TimingStats {
        let us = |x: Real| x / 1000.0;
        let pick = |q: Real| {
            if self.steps == 0 {
                return 0.0;
            }
            let rank = ((self.steps as Real - 1.0) * q).round() as u64;
            let mut seen = 0;
            for (b, &c) in self.counts.iter().enumerate() {
                seen += c;
                if seen > rank {
                    return us(Self::value(b).clamp(self.min as Real, self.max as Real));
                }
            }
            us(self.max as Real)
        };
        let empty = self.steps == 0;
        TimingStats {
            steps: self.steps as usize,
            mean_us: if empty {
                0.0
            } else {
                us(self.sum as Real / self.steps as Real)
            },
            median_us: pick(0.5),
            p99_us: pick(0.99),
            max_us: if empty { 0.0 } else { us(self.max as Real) },
            min_us: if empty { 0.0 } else { us(self.min as Real) },
            worst_step_us: None,
        }
    }
}

impl Observer for StepTimes {
    fn sample(&mut self, step: &Step<'_>) {
        self.add(step.step_ns);
    }
}

/// Builds [`Metrics`] step by step (an [`Observer`]), so a streamed run needs no record of
/// its samples.
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    layout: StateLayout,
    bounds: InputBounds,
    input_range: Vec<[Real; 2]>,
    exceeded: bool,
    lowest: Real,
    max_violation: Real,
    unsolved: usize,
    reference: Vec<Real>,
}

impl MetricsAccumulator {
    /// An empty accumulator.
    pub fn new(layout: StateLayout, bounds: &InputBounds) -> Self {
        MetricsAccumulator {
            layout,
            bounds: bounds.clone(),
            input_range: vec![[Real::INFINITY, Real::NEG_INFINITY]; layout.n_inputs()],
            exceeded: false,
            lowest: Real::INFINITY,
            max_violation: 0.0,
            unsolved: 0,
            reference: vec![],
        }
    }

    /// Takes one control step into account.
    pub fn add(&mut self, s: &Step<'_>) {
        for (j, &u) in s.u.iter().enumerate() {
            let r = &mut self.input_range[j];
            (r[0], r[1]) = (r[0].min(u), r[1].max(u));
            self.exceeded |= u < self.bounds.lower[j] - INPUT_BOUND_TOLERANCE
                || u > self.bounds.upper[j] + INPUT_BOUND_TOLERANCE;
        }
        for i in 0..self.layout.n_drones {
            self.lowest = self
                .lowest
                .min(s.x[self.layout.position(Quantity::Altitude(i))]);
        }
        self.max_violation = self.max_violation.max(s.info.predicted_violation);
        self.unsolved += usize::from(s.info.status != crate::control::StepStatus::Solved);
        self.reference.clear();
        self.reference.extend_from_slice(s.x_ref);
    }

    /// The metrics, with the run's end state, crossings and peak.
    pub fn finish(self, run: &Run) -> Metrics {
        let layout = self.layout;
        let final_tracking_error = (0..layout.n_drones)
            .map(|i| layout.position(Quantity::Altitude(i)))
            .map(|k| (run.final_state[k] - self.reference.get(k).copied().unwrap_or(0.0)).abs())
            .fold(0.0, Real::max);
        Metrics {
            first_crossing: run.crossings.first().map(|c| c.t),
            crossings: run.crossings.clone(),
            peak_ball: run.peak_ball,
            input_range: self.input_range,
            input_bounds_exceeded: self.exceeded,
            lowest_altitude: self.lowest,
            final_tracking_error,
            max_predicted_violation: self.max_violation,
            unsolved_steps: self.unsolved,
        }
    }
}

impl Metrics {
    /// Computes the metrics of a run with its samples.
    pub fn of(run: &Run, layout: StateLayout, bounds: &InputBounds) -> Self {
        let mut acc = MetricsAccumulator::new(layout, bounds);
        for (k, s) in run.samples.iter().enumerate() {
            acc.add(&s.view(k));
        }
        acc.finish(run)
    }
}

impl Observer for MetricsAccumulator {
    fn sample(&mut self, step: &Step<'_>) {
        self.add(step);
    }
}

#[cfg(test)]
mod tests {
    use super::{StepTimes, TimingStats};

    #[test]
    fn inputs_on_a_bound_up_to_the_tolerance_are_within_it() {
        use super::{MetricsAccumulator, INPUT_BOUND_TOLERANCE};
        use crate::control::{InputBounds, StepInfo};
        use crate::model::StateLayout;
        use crate::sim::Step;
        let layout = StateLayout::new(2);
        let bounds = InputBounds::study(2);
        let exceeded = |u1: f64| {
            let mut acc = MetricsAccumulator::new(layout, &bounds);
            let x = vec![0.0; layout.n_states()];
            acc.add(&Step {
                k: 0,
                t: 0.0,
                x: &x,
                u: &[u1, -35.0],
                x_ref: &x,
                info: StepInfo::static_law(false),
                step_ns: 0,
            });
            acc.exceeded
        };
        // A QP solution on the bound with round-off (the 6e-8 N of issue 11) is within it.
        assert!(!exceeded(30.0 + 6e-8));
        assert!(!exceeded(30.0 + 0.5 * INPUT_BOUND_TOLERANCE));
        assert!(exceeded(30.0 + 2.0 * INPUT_BOUND_TOLERANCE));
        assert!(exceeded(-35.0 - 2.0 * INPUT_BOUND_TOLERANCE));
    }

    #[test]
    fn streamed_step_times_match_the_exact_statistics() {
        // SplitMix64 times over four decades, plus a block of small exact ones.
        let mut state = 7u64;
        let mut next = || {
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        };
        let mut ns: Vec<u64> = (0..20_000)
            .map(|_| {
                let u = (next() >> 11) as f64 / (1u64 << 53) as f64;
                (10f64.powf(1.0 + 4.0 * u)) as u64
            })
            .collect();
        ns.extend(0..64);
        let mut streamed = StepTimes::new();
        ns.iter().for_each(|&v| streamed.add(v));
        let (got, want) = (streamed.stats(), TimingStats::from_ns(&ns));
        assert_eq!(
            (got.steps, got.min_us, got.max_us),
            (want.steps, want.min_us, want.max_us)
        );
        assert!((got.mean_us - want.mean_us).abs() <= 1e-12 * want.mean_us);
        for (g, w) in [(got.median_us, want.median_us), (got.p99_us, want.p99_us)] {
            assert!((g - w).abs() <= w / 128.0 + 1e-12, "{g} vs {w}");
        }
        // Below 64 ns every bucket is exact.
        let mut small = StepTimes::new();
        [20u64, 30, 40, 41, 63].iter().for_each(|&v| small.add(v));
        assert_eq!(small.stats().median_us, 0.04);
        assert_eq!(StepTimes::new().stats().steps, 0);
        // Every bucket's value lies inside the bucket.
        for v in [64u64, 65, 127, 128, 1000, 123_456_789, u64::MAX / 3] {
            let mid = StepTimes::value(StepTimes::bucket(v));
            assert!((mid - v as f64).abs() <= v as f64 / 128.0, "{v}: {mid}");
        }
    }

    #[test]
    fn the_worst_step_ignores_single_preemptions() {
        // Step 1 of run 0 was preempted once (900 ns); step 2 of run 1 is the slow QP.
        let runs = vec![
            vec![
                vec![100, 900, 100],
                vec![100, 200, 100],
                vec![100, 200, 100],
            ],
            vec![
                vec![100, 100, 400],
                vec![100, 100, 500],
                vec![100, 100, 450],
            ],
        ];
        let s = TimingStats::from_runs(&runs);
        assert_eq!(s.worst_step_us, Some(0.45));
        assert_eq!((s.steps, s.max_us, s.min_us), (18, 0.9, 0.1));
    }
}
