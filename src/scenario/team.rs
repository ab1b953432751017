//! The `team-N` built-ins (N = 2 to [`MAX_DRONES`]): N drones carry a load scaled with
//! them, on the exact plant, with the study's three disturbances.
//!
//! Scaling. The study's load is a 2 m, 4 kg beam for two drones: 1 m and 2 kg per drone.
//! A team of N keeps the load per drone, so the hover lift of each drone stays the study's
//! (`m_d g + (m_b + m_B) g / N` with `m_B` proportional to N) and the input bounds
//! `[-35, 30] N` keep their meaning:
//!
//! ```text
//! 2 L = N l,   m_B = N m,   l = beam_length_per_drone (1 m),  m = beam_mass_per_drone (2 kg)
//! ```
//!
//! The cables hang from attachment points spread evenly along the beam, `a_i = -L + 2 L
//! (i - 1) / (N - 1)` (the multibody model's anchors; drone i flies above its point), so
//! neighbours are `N l / (N - 1)` apart. The ball (0.1 kg) and the cables (1 m, damping
//! 0.5 1/s) are the study's; `team-2` is the study's system.
//!
//! The run (default 30 s, `Ts = 0.2 s`): the drones start at their 2 m reference with the
//! load at rest in its hanging configuration and the ball at the centre; then the study's
//! disturbances, in fig5's order: at 2 s the ball is set to `x = L / 2` (fig5: 0.5 m on its
//! 1 m half beam); at 8 s drone 1 is set [`TeamSpec::drone_drop`] below its reference
//! (0.5 m, to 1.5 m); at 14 s every altitude reference steps to 3.5 m and at 22 s back to 2 m.
//!
//! Why a 0.5 m drop and not fig5's 0.8 m (to 1.2 m): on the exact plant (true beam inertia,
//! closed chain) fig5's 0.8 m drop of one of two drones tilts the 2 m beam by about 23 degrees
//! at once, and the study's MPC loses the ball at 8.95 s on `team-2` (measured: peak
//! `|x| = 1.12 m`); a 0.6 m drop leaves 0.97 m (no margin), 0.5 m 0.79 m. Larger teams tilt
//! less (the beam is `N l` long): with the 0.8 m drop `team-4`, `team-8` and `team-16` kept
//! the ball, peak `|x|` the `L / 2` of the ball displacement. A baseline that fails is no
//! baseline, so the built-in uses 0.5 m for every N.
//! Runs: the study's MPC (`N = 12`, `Q = I`, `R = 0.004 I`, soft ball bound `|x| <= L`, L1
//! weight 100) and the saturated LQR, both designed on the exact model.

use super::{ControllerSpec, PlantKind, RunSpec, Scenario, ScenarioError};
use crate::control::{InputBounds, MpcSettings};
use crate::model::{Ball, Params, Quantity, StateLayout, Variant, MAX_DRONES, MIN_DRONES};
use crate::sim::{Event, EventAction};
use crate::Real;
use serde::{Deserialize, Serialize};

/// The prefix of the family's names (`team-8`).
pub const TEAM_PREFIX: &str = "team-";

/// The settings of a team scenario (the built-in `team-N` is [`TeamSpec::new`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeamSpec {
    /// Number of drones `N` (2 to [`MAX_DRONES`]).
    pub drones: usize,
    /// Beam length per drone `l`, m (the beam is `N l` long).
    pub beam_length_per_drone: Real,
    /// Beam mass per drone `m`, kg (the beam weighs `N m`).
    pub beam_mass_per_drone: Real,
    /// Mass of each drone, kg.
    pub drone_mass: Real,
    /// Duration, s.
    pub duration: Real,
    /// MPC horizon.
    pub horizon: usize,
    /// How far below its 2 m reference drone 1 is set at 8 s, m (see the module docs).
    #[serde(default = "default_drop")]
    pub drone_drop: Real,
}

fn default_drop() -> Real {
    0.5
}

impl TeamSpec {
    /// The built-in `team-N`: 1 m and 2 kg of beam per drone, 10 kg drones, 30 s, `N = 12`,
    /// drone 1 dropped 0.5 m.
    pub fn new(drones: usize) -> Self {
        TeamSpec {
            drones,
            beam_length_per_drone: 1.0,
            beam_mass_per_drone: 2.0,
            drone_mass: 10.0,
            duration: 30.0,
            horizon: 12,
            drone_drop: default_drop(),
        }
    }

    /// The physical parameters (see the module docs for the scaling).
    pub fn params(&self) -> Params {
        let n = self.drones as Real;
        Params {
            m_beam: n * self.beam_mass_per_drone,
            half_length: 0.5 * n * self.beam_length_per_drone,
            m_drones: vec![self.drone_mass; self.drones],
            ..Params::study()
        }
    }

    /// The scenario `team-N` of these settings.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming `drones` outside 2 to [`MAX_DRONES`] or
    /// `drone_drop` outside `[0, 2)` m;
    /// [`ScenarioError::Param`] for masses or lengths out of range.
    pub fn scenario(&self) -> Result<Scenario, ScenarioError> {
        let n = self.drones;
        if !(MIN_DRONES..=MAX_DRONES).contains(&n) {
            return Err(ScenarioError::Invalid {
                key: "drones".into(),
                value: n.to_string(),
                allowed: format!("{MIN_DRONES} to {MAX_DRONES} drones"),
            });
        }
        if !(self.drone_drop.is_finite() && (0.0..2.0).contains(&self.drone_drop)) {
            return Err(ScenarioError::Invalid {
                key: "drone_drop".into(),
                value: self.drone_drop.to_string(),
                allowed: "from 0 to below 2 m (drone 1 stays above the ground)".into(),
            });
        }
        let params = self.params();
        params.validate()?;
        let layout = StateLayout::new(n);
        let l = params.half_length;
        let z = |i| layout.position(Quantity::Altitude(i));
        let mut x0 = vec![0.0; layout.n_states()];
        let mut x_ref = vec![0.0; layout.n_states()];
        for i in 0..n {
            x0[z(i)] = 2.0;
            x_ref[z(i)] = 2.0;
        }
        let set = |t, index, value| Event {
            t,
            action: EventAction::SetState { index, value },
        };
        let reference = |t, index, value| Event {
            t,
            action: EventAction::SetReference { index, value },
        };
        let mut events = vec![
            set(2.0, layout.position(Quantity::BallPosition), 0.5 * l),
            set(8.0, z(0), 2.0 - self.drone_drop),
        ];
        events.extend((0..n).map(|i| reference(14.0, z(i), 3.5)));
        events.extend((0..n).map(|i| reference(22.0, z(i), 2.0)));
        events.retain(|e| e.t < self.duration);
        let mut mpc = MpcSettings::study(layout, l);
        mpc.horizon = self.horizon;
        Ok(Scenario {
            name: format!("{TEAM_PREFIX}{n}"),
            description: format!(
                "{n} drones carry a {:.3} m, {:.3} kg beam (per drone {} m, {} kg) on the exact plant: ball set to x = L/2 at 2 s, drone 1 to {} m at 8 s, references to 3.5 m at 14 s and back to 2 m at 22 s; the study's MPC and saturated LQR designed on the exact model.",
                2.0 * l,
                params.m_beam,
                self.beam_length_per_drone,
                self.beam_mass_per_drone,
                2.0 - self.drone_drop
            ),
            ts: 0.2,
            duration: self.duration,
            x0,
            x_ref,
            input_bounds: InputBounds::study(n),
            events,
            plant: PlantKind::Exact,
            design: Variant::Exact,
            ball: Ball::Sliding,
            output: None,
            runs: vec![
                RunSpec {
                    label: "mpc".into(),
                    controller: ControllerSpec::Mpc(mpc),
                },
                RunSpec {
                    label: "lqr-sat".into(),
                    controller: ControllerSpec::Lqr {
                        q: vec![1.0; layout.n_states()],
                        r: vec![0.004; n],
                        saturate: true,
                    },
                },
            ],
            air: None,
            drag: None,
            seed: 0,
            actuator: vec![],
            measurement: vec![],
            sensors: vec![],
            estimator: None,
            position_loop: None,
            params,
        })
    }
}

/// The team size of a built-in name `team-N` (any N; [`TeamSpec::scenario`] checks the
/// range), or `None` for another name.
pub fn team_size(name: &str) -> Option<usize> {
    let digits = name.strip_prefix(TEAM_PREFIX)?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) || digits.len() > 6 {
        return None;
    }
    digits.parse().ok()
}

/// One line per built-in family for `colift scenario list`: the team family.
pub fn list_line() -> String {
    format!(
        "{TEAM_PREFIX}N (N = {MIN_DRONES} to {MAX_DRONES}): N drones carry a beam of 1 m and 2 kg per drone on the exact plant; ball displaced, drone 1 displaced, reference steps; MPC and saturated LQR"
    )
}
