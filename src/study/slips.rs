//! The effect of each of the study's slips alone: the linearization's unstable pole
//! (`max Re(s)`, the ball's divergence) and swing frequency (`max Im(s)`), and fig3's LQR,
//! designed on the study's model as in the study, run on the nonlinear plant with just
//! those slips.

use super::{Experiment, Progress, RunKey, StudyError};
use crate::model::{Ball, Multibody, PaperSwitches};
use crate::report::Metrics;
use crate::sim::{MultibodyPlant, Simulator, MULTIBODY_TOLERANCES};
use crate::Real;
use serde::Serialize;

/// The four cases, the study's model first.
pub const SLIP_CASES: [PaperSwitches; 4] = [
    PaperSwitches {
        double_beam_mass: true,
        open_chain: true,
    },
    PaperSwitches {
        double_beam_mass: false,
        open_chain: true,
    },
    PaperSwitches {
        double_beam_mass: true,
        open_chain: false,
    },
    PaperSwitches {
        double_beam_mass: false,
        open_chain: false,
    },
];

/// One combination of slips and what it does.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SlipEffect {
    /// Which slips are on.
    pub slips: PaperSwitches,
    /// Largest real part of the linearization's poles, 1/s (the ball's divergence).
    pub unstable_pole: Real,
    /// Largest imaginary part, rad/s (the load's swing).
    pub swing_frequency: Real,
    /// fig3 LQR on that plant: first fall, s.
    pub lqr_first_fall: Option<Real>,
    /// Its peak `|x|`, m.
    pub lqr_peak_ball: Real,
    /// Its smallest F1, N.
    pub lqr_f1_min: Real,
}

/// Measures every case of [`SLIP_CASES`], reporting each to `progress`.
pub fn slip_effects(progress: &mut dyn FnMut(Progress)) -> Result<Vec<SlipEffect>, StudyError> {
    let mut sc = Experiment::Fig3.scenario()?;
    let lqr = RunKey::Fig3Lqr.label();
    sc.runs.retain(|r| r.label == lqr);
    let design = sc.design(sc.ts)?;
    let layout = sc.layout();
    let mut out = vec![];
    for slips in SLIP_CASES {
        progress(Progress {
            message: "the study's slips".into(),
        });
        let model = Multibody::with_switches(&sc.params, slips, Ball::Sliding)?;
        let poles = crate::lti::sorted_eigenvalues(&model.linearize()?.minimal.a);
        let mut plant = MultibodyPlant::new("slips", model, sc.ts, MULTIBODY_TOLERANCES);
        let mut controller = sc.controller(0, &design)?;
        let run = Simulator::new(&mut plant, controller.as_mut(), sc.sim_setup())
            .map_err(crate::scenario::ScenarioError::from)?
            .run();
        let m = Metrics::of(&run, layout, &sc.input_bounds);
        out.push(SlipEffect {
            slips,
            unstable_pole: poles
                .iter()
                .map(|p| p.re)
                .fold(Real::NEG_INFINITY, Real::max),
            swing_frequency: poles.iter().map(|p| p.im).fold(0.0, Real::max),
            lqr_first_fall: m.first_crossing,
            lqr_peak_ball: m.peak_ball.value,
            lqr_f1_min: m.input_range.first().map_or(Real::NAN, |r| r[0]),
        });
    }
    Ok(out)
}
