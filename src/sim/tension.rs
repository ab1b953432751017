//! Cable tensions over a run on a multibody plant, as an observer: the tension of every
//! cable at every sample and every accepted plant sub-step
//! ([`Multibody::cable_tensions_in`]), each cable's minimum, and every interval in which a
//! cable would have to push (tension below zero), where the rigid-cable model is not valid.

use crate::air::WindField;
use crate::model::{Multibody, Workspace};
use crate::Real;
use serde::Serialize;
use std::fmt;

use super::observer::{Observer, Step, Substep};

/// The least tension of one cable and when.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TensionPeak {
    /// Cable (drone) number, 1-based.
    pub cable: usize,
    /// Time, s.
    pub t: Real,
    /// Tension, N.
    pub value: Real,
}

/// An interval in which a cable would have to push: the rigid-cable model does not hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Push {
    /// Cable (drone) number, 1-based.
    pub cable: usize,
    /// First time seen below zero, s.
    pub from: Real,
    /// Last time seen below zero, s.
    pub to: Real,
    /// Least tension in the interval, N (negative).
    pub least: Real,
}

impl fmt::Display for Push {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "cable {} would have to push from t = {:.3} s to {:.3} s (tension down to {:.4} N): the rigid-cable model is not valid there",
            self.cable, self.from, self.to, self.least
        )
    }
}

impl Serialize for Push {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// The tensions of a run: each cable's minimum, the intervals with a pushing cable, and the
/// evaluations that failed (a singular model; none in a run the plant completed).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct TensionSummary {
    /// Least tension of each cable, in cable order.
    pub min: Vec<TensionPeak>,
    /// Intervals in which a cable would have to push, in time order.
    pub pushes: Vec<Push>,
    /// Evaluations that failed.
    pub failed: usize,
}

impl TensionSummary {
    /// The least tension over all cables, N (`None` before any evaluation).
    pub fn least(&self) -> Option<TensionPeak> {
        self.min
            .iter()
            .copied()
            .filter(|p| p.value.is_finite())
            .min_by(|a, b| a.value.total_cmp(&b.value))
    }

    /// Whether the rigid-cable model held throughout (no cable ever pushed).
    pub fn valid(&self) -> bool {
        self.pushes.is_empty()
    }
}

/// Watches the cable tensions of a multibody plant (see the module documentation). Give it
/// the plant's model (with its drag) and a copy of the plant's wind field.
#[derive(Debug, Clone)]
pub struct TensionWatch {
    model: Multibody,
    ws: Workspace<Real>,
    wind: Option<WindField>,
    /// `[u, w]` (the wind only with a field).
    input: Vec<Real>,
    tension: Vec<Real>,
    /// Index in `summary.pushes` of each cable's open push interval.
    open: Vec<Option<usize>>,
    summary: TensionSummary,
}

impl TensionWatch {
    /// A watch of `model`'s cables flying in `wind` (`None`: still air).
    pub fn new(model: Multibody, wind: Option<WindField>) -> Self {
        let n = model.layout().n_drones;
        let m = n + if wind.is_some() { 2 } else { 0 };
        TensionWatch {
            ws: model.workspace(),
            model,
            wind,
            input: vec![0.0; m],
            tension: vec![0.0; n],
            open: vec![None; n],
            summary: TensionSummary {
                min: (0..n)
                    .map(|i| TensionPeak {
                        cable: i + 1,
                        t: 0.0,
                        value: Real::INFINITY,
                    })
                    .collect(),
                pushes: vec![],
                failed: 0,
            },
        }
    }

    /// The summary so far.
    pub fn summary(&self) -> &TensionSummary {
        &self.summary
    }

    /// The summary, consuming the watch.
    pub fn into_summary(self) -> TensionSummary {
        self.summary
    }

    /// Evaluates the tensions at time `t`, state `x`, with the held input (already in
    /// `input[..n]`).
    fn evaluate(&mut self, t: Real, x: &[Real]) {
        let n = self.tension.len();
        if let Some(field) = &mut self.wind {
            let w = field.at(t);
            self.input[n..n + 2].copy_from_slice(&w);
        }
        if self
            .model
            .cable_tensions_in(x, &self.input, &mut self.ws, &mut self.tension)
            .is_err()
        {
            self.summary.failed += 1;
            return;
        }
        for i in 0..n {
            let v = self.tension[i];
            let min = &mut self.summary.min[i];
            if v < min.value {
                min.value = v;
                min.t = t;
            }
            if v < 0.0 {
                match self.open[i] {
                    Some(j) => {
                        let p = &mut self.summary.pushes[j];
                        p.to = t;
                        p.least = p.least.min(v);
                    }
                    None => {
                        self.open[i] = Some(self.summary.pushes.len());
                        self.summary.pushes.push(Push {
                            cable: i + 1,
                            from: t,
                            to: t,
                            least: v,
                        });
                    }
                }
            } else {
                self.open[i] = None;
            }
        }
    }
}

impl Observer for TensionWatch {
    fn sample(&mut self, step: &Step<'_>) {
        let n = self.tension.len();
        self.input[..n].copy_from_slice(&step.u[..n]);
        self.evaluate(step.t, step.x);
    }

    fn substep(&mut self, sub: &Substep<'_>) {
        self.evaluate(sub.t(), sub.x);
    }
}
