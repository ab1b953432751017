//! Figures of merit of a run, as the study discusses them.

use crate::control::InputBounds;
use crate::model::{Layout, Quantity};
use crate::sim::{Crossing, Peak, Run};
use crate::Real;
use serde::Serialize;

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
    /// Whether any applied input left its bounds (by more than 1e-9 N).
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

/// Builds [`Metrics`] step by step, so a streamed run needs no record of its samples.
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    layout: Layout,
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
    pub fn new(layout: Layout, bounds: &InputBounds) -> Self {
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
    pub fn add(&mut self, s: &crate::sim::Sample) {
        for (j, &u) in s.u.iter().enumerate() {
            let r = &mut self.input_range[j];
            (r[0], r[1]) = (r[0].min(u), r[1].max(u));
            self.exceeded |= u < self.bounds.lower[j] - 1e-9 || u > self.bounds.upper[j] + 1e-9;
        }
        for i in 0..self.layout.n_drones {
            self.lowest = self
                .lowest
                .min(s.x[self.layout.position(Quantity::Altitude(i))]);
        }
        self.max_violation = self.max_violation.max(s.info.predicted_violation);
        self.unsolved += usize::from(s.info.status != crate::control::StepStatus::Solved);
        self.reference.clone_from(&s.x_ref);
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
    pub fn of(run: &Run, layout: Layout, bounds: &InputBounds) -> Self {
        let mut acc = MetricsAccumulator::new(layout, bounds);
        run.samples.iter().for_each(|s| acc.add(s));
        acc.finish(run)
    }
}

#[cfg(test)]
mod tests {
    use super::TimingStats;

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
