//! The `[position_loop]` section of a scenario file: drones held horizontally by their own
//! position loops instead of a rigid rail (the exact and the study's nonlinear plants; see
//! [`crate::model::Multibody::with_position_loop`]):
//!
//! ```toml
//! [position_loop]
//! stiffness = 200.0        # N/m, one number for every drone or a list, one per drone (> 0)
//! damping = 40.0           # N s/m, likewise (>= 0; default 0)
//! ```
//!
//! Without the section every drone stays on its rail and every run is as before. With it
//! the plant carries each drone's offset `y_i` and its rate after the study's state (the
//! controllers do not see them), the drones start at their abscissas (`y = 0`, at rest),
//! and the run CSV gets the offsets `y1..yn`, m ([`OffsetColumns`]). Both keys are numbers
//! a campaign may draw ([`POSITION_LOOP_KEYS`]).

use super::actuator::PerDrone;
use super::{PlantKind, Scenario, ScenarioError};
use crate::model::{Multibody, PositionLoop};
use crate::report::CsvColumns;
use crate::sim::{End, Step};
use crate::Real;
use serde::{Deserialize, Serialize};

/// The numeric keys of `[position_loop]`.
pub const POSITION_LOOP_KEYS: &[&str] = &["position_loop.stiffness", "position_loop.damping"];

fn no_damping() -> PerDrone {
    PerDrone::All(0.0)
}

/// The `[position_loop]` section (see the module documentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PositionLoopSpec {
    /// Stiffness of each drone's loop, N/m.
    pub stiffness: PerDrone,
    /// Damping of each drone's loop, N s/m.
    #[serde(default = "no_damping")]
    pub damping: PerDrone,
}

fn expand(v: &PerDrone, key: &str, n: usize) -> Result<Vec<Real>, ScenarioError> {
    match v {
        PerDrone::All(x) => Ok(vec![*x; n]),
        PerDrone::Each(list) if list.len() == n => Ok(list.clone()),
        PerDrone::Each(list) => Err(ScenarioError::Invalid {
            key: format!("position_loop.{key}"),
            value: format!("{} numbers", list.len()),
            allowed: format!("one number for every drone, or a list of {n}, one per drone"),
        }),
    }
}

impl PositionLoopSpec {
    /// The loops of `n` drones, checked ([`PositionLoop::validate`]); an error names the
    /// key (`position_loop.stiffness`, or `position_loop.stiffness[1]` in a list).
    pub fn loops(&self, n: usize) -> Result<PositionLoop, ScenarioError> {
        let pl = PositionLoop {
            stiffness: expand(&self.stiffness, "stiffness", n)?,
            damping: expand(&self.damping, "damping", n)?,
        };
        pl.validate(n).map_err(|e| {
            // `position_loop.stiffness[i]` where the file has a list, else the key itself.
            let one = |v: &PerDrone| matches!(v, PerDrone::All(_));
            let key = match e.field.split_once('[') {
                Some((k, _)) if k.ends_with("stiffness") && one(&self.stiffness) => k.into(),
                Some((k, _)) if k.ends_with("damping") && one(&self.damping) => k.into(),
                _ => e.field.clone(),
            };
            ScenarioError::Invalid {
                key,
                value: format!("{:?}", e.value),
                allowed: e.allowed,
            }
        })?;
        Ok(pl)
    }
}

impl Scenario {
    /// Checks `[position_loop]`: every value in range, and only on a multibody plant.
    pub fn validate_position_loop(&self) -> Result<(), ScenarioError> {
        let Some(spec) = &self.position_loop else {
            return Ok(());
        };
        spec.loops(self.params.n_drones())?;
        if matches!(self.plant, PlantKind::Discrete | PlantKind::PaperLinear) {
            return Err(ScenarioError::Conflict {
                key: "position_loop".into(),
                value: "a [position_loop] section".into(),
                other: "plant".into(),
                other_value: format!("{:?}", self.plant.name()),
                allowed: "the drones' position loops act on the multibody plants only (`paper-nonlinear`, `exact`); the linear plants keep the drones on rails".into(),
            });
        }
        Ok(())
    }

    /// `model` with the scenario's position loops, if any.
    pub fn with_position_loop(&self, model: Multibody) -> Result<Multibody, ScenarioError> {
        match &self.position_loop {
            None => Ok(model),
            Some(spec) => {
                let pl = spec.loops(self.params.n_drones())?;
                model.with_position_loop(pl).map_err(ScenarioError::from)
            }
        }
    }

    /// The offset columns of the scenario's run CSV (`None` without `[position_loop]`).
    pub fn offset_columns(&self) -> Option<OffsetColumns> {
        self.position_loop.as_ref().map(|_| OffsetColumns {
            n: self.params.n_drones(),
            start: self.layout().n_states() + self.params.n_drones(),
        })
    }
}

/// The drones' horizontal offsets `y1..yn`, m, as CSV columns: read from the plant's
/// extended state ([`Multibody::to_extended`]), which the observers see whole.
#[derive(Debug, Clone, Copy)]
pub struct OffsetColumns {
    n: usize,
    /// Index of `y1` in the extended state.
    start: usize,
}

impl OffsetColumns {
    fn fill(&self, x: &[Real], out: &mut [Real]) -> bool {
        match x.get(self.start..self.start + self.n) {
            Some(y) => {
                out.copy_from_slice(y);
                true
            }
            None => false,
        }
    }
}

impl CsvColumns for OffsetColumns {
    fn names(&self) -> Vec<String> {
        (1..=self.n).map(|i| format!("y{i}")).collect()
    }

    fn step(&mut self, step: &Step<'_>, out: &mut [Real]) -> bool {
        self.fill(step.x, out)
    }

    fn end(&mut self, end: &End<'_>, out: &mut [Real]) -> bool {
        self.fill(end.x, out)
    }
}
