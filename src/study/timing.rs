//! The study's Table II: per-step controller time over the fig3 and fig5 loops on the
//! discrete plant, repeated; the worst step is the largest over the steps of each step's
//! median over the repetitions (see [`TimingStats::from_runs`]).

use super::{Experiment, Progress, StudyError};
use crate::report::TimingStats;
use crate::scenario::{ControllerSpec, PlantKind};
use crate::Real;
use serde::Serialize;

/// The study's Table II (MATLAB on an Intel i7), ms: average, maximum, minimum.
pub const STUDY_TABLE2_MS: StudyTimes = StudyTimes {
    lqr: [0.01225, 0.0338, 0.00798],
    mpc: [5.8, 6.8, 4.9],
};

/// A maximum step time above this multiple of the 99th percentile is taken as an operating
/// system preemption, not the controller's own cost, and flagged in the table.
pub const PREEMPTION_FACTOR: Real = 10.0;

/// `max / p99` when it is above [`PREEMPTION_FACTOR`] (the run was preempted), else `None`.
pub fn preempted(s: &TimingStats) -> Option<Real> {
    let ratio = s.max_us / s.p99_us;
    (s.p99_us > 0.0 && ratio > PREEMPTION_FACTOR).then_some(ratio)
}

/// The study's per-step times, ms: `[average, maximum, minimum]` per controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StudyTimes {
    /// The LQR.
    pub lqr: [Real; 3],
    /// The MPC.
    pub mpc: [Real; 3],
}

/// Per-step controller times (machine-dependent).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table2 {
    /// CPU model.
    pub machine: String,
    /// Repetitions of each run.
    pub repeat: usize,
    /// Every LQR step.
    pub lqr: TimingStats,
    /// Every MPC step.
    pub mpc: TimingStats,
    /// The study's figures.
    pub study_ms: StudyTimes,
}

impl Table2 {
    /// Runs fig3 and fig5 `repeat` times each on the discrete plant, reporting each
    /// repetition to `progress`.
    pub fn measure(repeat: usize, progress: &mut dyn FnMut(Progress)) -> Result<Self, StudyError> {
        // times[controller][run][repetition]: the step times of each repetition of each run.
        let mut times: [Vec<Vec<Vec<u64>>>; 2] = [vec![], vec![]];
        for experiment in [Experiment::Fig3, Experiment::Fig5] {
            let mut sc = experiment.scenario()?;
            sc.plant = PlantKind::Discrete;
            let mut controllers = sc.controllers()?;
            let mut reps = vec![vec![]; controllers.len()];
            for _ in 0..repeat {
                progress(Progress {
                    message: format!("table2 {}", experiment.name()),
                });
                for (c, r) in controllers.iter_mut().zip(&mut reps) {
                    let mut ns = vec![];
                    sc.run_one(c.as_mut(), &mut |s| ns.push(s.step_ns))?;
                    r.push(ns);
                }
            }
            for (spec, r) in sc.runs.iter().zip(reps) {
                let is_mpc = matches!(spec.controller, ControllerSpec::Mpc(_));
                times[usize::from(is_mpc)].push(r);
            }
        }
        Ok(Table2 {
            machine: machine_name(),
            repeat,
            lqr: TimingStats::from_runs(&times[0]),
            mpc: TimingStats::from_runs(&times[1]),
            study_ms: STUDY_TABLE2_MS,
        })
    }
}

/// CPU model from /proc/cpuinfo, or the architecture.
pub fn machine_name() -> String {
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
