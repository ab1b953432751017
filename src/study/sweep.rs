//! Sensitivity of the MPC to the softening of the ball bound: fig3's and fig5's MPC with
//! the L1 weight `w = 10^(1 + e/2)`, `e = 0..8` (no quadratic weight), and with the bound
//! hard at 1.2, 1.5 and 2 m.

use super::{Experiment, Progress, StudyError};
use crate::control::{Softness, StepStatus};
use crate::model::{Ball, Quantity, Variant};
use crate::report::Metrics;
use crate::scenario::{ControllerSpec, PlantKind, Scenario};
use crate::sim::Run;
use crate::Real;
use serde::Serialize;

/// Overrides of the scenarios' plant, design model, sampling period and ball (`None`:
/// the scenario's).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SweepOptions {
    /// The plant.
    pub plant: Option<PlantKind>,
    /// The design model.
    pub design: Option<Variant>,
    /// The sampling period, s.
    pub ts: Option<Real>,
    /// The ball of the nonlinear plants.
    pub ball: Option<Ball>,
}

impl SweepOptions {
    /// Sets what is given on `scenario`.
    pub fn apply(&self, scenario: &mut Scenario) {
        scenario.plant = self.plant.unwrap_or(scenario.plant);
        scenario.design = self.design.unwrap_or(scenario.design);
        scenario.ts = self.ts.unwrap_or(scenario.ts);
        scenario.ball = self.ball.unwrap_or(scenario.ball);
    }
}

/// One softening of the MPC's state bounds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum SweepSoftening {
    /// Soft with L1 weight `weight` and no quadratic weight.
    L1 {
        /// The weight.
        weight: Real,
    },
    /// Hard at `|x| <= bound`.
    Hard {
        /// The bound, m.
        bound: Real,
    },
}

impl SweepSoftening {
    /// The sweep's cases: nine L1 weights from 10 to 1e5, then three hard bounds.
    pub fn cases() -> Vec<SweepSoftening> {
        let mut v: Vec<SweepSoftening> = (0..=8)
            .map(|e| SweepSoftening::L1 {
                weight: 10f64.powf(1.0 + 0.5 * e as Real),
            })
            .collect();
        v.extend([1.2, 1.5, 2.0].map(|bound| SweepSoftening::Hard { bound }));
        v
    }

    /// `L1 w = 1.000e1`, `hard |x| <= 1.2`.
    pub fn label(self) -> String {
        match self {
            SweepSoftening::L1 { weight } => format!("L1 w = {weight:.3e}"),
            SweepSoftening::Hard { bound } => format!("hard |x| <= {bound}"),
        }
    }

    /// Applies the softening to every MPC run's state bounds.
    pub fn apply(self, scenario: &mut Scenario) {
        for run in &mut scenario.runs {
            let ControllerSpec::Mpc(s) = &mut run.controller else {
                continue;
            };
            for b in &mut s.state_bounds {
                match self {
                    SweepSoftening::L1 { weight } => {
                        if let Softness::Soft { l1, quadratic } = &mut b.softness {
                            (*l1, *quadratic) = (weight, 0.0);
                        }
                    }
                    SweepSoftening::Hard { bound } => {
                        (b.lower, b.upper, b.softness) = (-bound, bound, Softness::Hard);
                    }
                }
            }
        }
    }
}

/// What one experiment's MPC did under one softening.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepFigures {
    /// `max_i |z_i - z_i,ref|` at the end, m.
    pub final_tracking_error: Real,
    /// Number of falls.
    pub crossings: usize,
    /// Time with `|x| > L`, s (samples times `Ts`).
    pub time_off_beam: Real,
    /// Peak `|x|`, m.
    pub peak_ball: Real,
    /// Lowest altitude, m.
    pub lowest_altitude: Real,
    /// Why the run stopped early (`diverged`, a plant failure), `None` if it ran to the end;
    /// the figures then cover the steps before.
    pub stopped: Option<crate::sim::StopReason>,
}

impl SweepFigures {
    /// `diverged` or `stopped` when the run ended early, else `None`.
    pub fn mark(&self) -> Option<&'static str> {
        self.stopped.as_ref().map(|s| match s {
            crate::sim::StopReason::Diverged { .. } => "diverged",
            _ => "stopped",
        })
    }
}

/// One softening: fig3 and fig5.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepRow {
    /// The softening as text.
    pub softening: String,
    /// The softening as data.
    pub case: SweepSoftening,
    /// fig3's MPC.
    pub fig3: SweepFigures,
    /// fig5's MPC.
    pub fig5: SweepFigures,
    /// Steps of both runs whose QP was infeasible.
    pub infeasible_steps: usize,
}

/// The whole sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(transparent)]
pub struct SlackSweep {
    /// One row per softening.
    pub rows: Vec<SweepRow>,
}

/// Time outside the beam, s: samples with `|x| > L` times `Ts`.
fn time_off_beam(run: &Run, ball: usize, half: Real, ts: Real) -> Real {
    run.samples
        .iter()
        .filter(|s| s.x[ball].abs() > half)
        .count() as Real
        * ts
}

/// Runs fig3's and fig5's MPC under every softening of [`SweepSoftening::cases`],
/// reporting each case to `progress`.
pub fn sweep_slack(
    options: &SweepOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<SlackSweep, StudyError> {
    let mut rows = vec![];
    for case in SweepSoftening::cases() {
        progress(Progress {
            message: case.label(),
        });
        let mut figures = vec![];
        let mut infeasible = 0;
        for experiment in [Experiment::Fig3, Experiment::Fig5] {
            let mut sc = experiment.scenario()?;
            sc.runs
                .retain(|r| matches!(r.controller, ControllerSpec::Mpc(_)));
            options.apply(&mut sc);
            case.apply(&mut sc);
            let Some((_, run)) = sc.execute()?.into_iter().next() else {
                continue;
            };
            let layout = sc.layout();
            let m = Metrics::of(&run, layout, &sc.input_bounds);
            let ball = layout.position(Quantity::BallPosition);
            infeasible += run
                .samples
                .iter()
                .filter(|s| s.info.status == StepStatus::Infeasible)
                .count();
            figures.push(SweepFigures {
                final_tracking_error: m.final_tracking_error,
                crossings: m.crossings.len(),
                time_off_beam: time_off_beam(&run, ball, sc.params.half_length, sc.ts),
                peak_ball: m.peak_ball.value,
                lowest_altitude: m.lowest_altitude,
                stopped: run.stopped.clone(),
            });
        }
        let mut figures = figures.into_iter();
        if let (Some(fig3), Some(fig5)) = (figures.next(), figures.next()) {
            rows.push(SweepRow {
                softening: case.label(),
                case,
                fig3,
                fig5,
                infeasible_steps: infeasible,
            });
        }
    }
    Ok(SlackSweep { rows })
}
