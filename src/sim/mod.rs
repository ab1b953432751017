//! Closed-loop simulation: a sampled controller with its input held over each period `Ts`,
//! a plant that advances the state over the hold, timed events, and a record of every step
//! and of every ball crossing of `|x| = L`.
//!
//! Step `k` at `t_k = k Ts`: events due at `t_k` overwrite the state or the reference, the
//! controller reads the state, the plant advances over `[t_k, t_k + Ts]` with the input held.

mod plant;

pub use plant::{LinearPlant, MultibodyPlant, Plant, PlantError, MULTIBODY_TOLERANCES};

use crate::control::{Controller, StepInfo};
use crate::Real;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// What an event does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum EventAction {
    /// Overwrite state component `index` (state order) with `value`.
    SetState { index: usize, value: Real },
    /// Overwrite reference component `index` (state order) with `value`.
    SetReference { index: usize, value: Real },
}

/// An action at time `t` (applied at the first sample `t_k >= t`, before the controller reads).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Event {
    /// Time, s.
    pub t: Real,
    /// What happens.
    #[serde(flatten)]
    pub action: EventAction,
}

/// One control step as recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Time of the sample, s.
    pub t: Real,
    /// State read by the controller (after events).
    pub x: Vec<Real>,
    /// Input applied over the hold.
    pub u: Vec<Real>,
    /// Reference in force.
    pub x_ref: Vec<Real>,
    /// What the controller reported.
    pub info: StepInfo,
    /// Wall time of the controller step, ns.
    pub step_ns: u64,
}

/// The ball leaving the beam: `|x|` crossing `L` outward.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Crossing {
    /// Interpolated time of the crossing, s.
    pub t: Real,
    /// `+1` past drone 2's end, `-1` past drone 1's end.
    pub side: i8,
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct Run {
    /// Every control step, in time order.
    pub samples: Vec<Sample>,
    /// State at the end of the run.
    pub final_state: Vec<Real>,
    /// Time at the end of the run, s.
    pub final_time: Real,
    /// Every outward crossing of `|x| = L`.
    pub crossings: Vec<Crossing>,
    /// Largest `|x|` seen at any sample or plant sub-step, and when.
    pub peak_ball: Peak,
    /// What the plant changed to make given states consistent (start, events), with times.
    pub notes: Vec<String>,
    /// Why the run stopped before its end, if it did (what was recorded is kept).
    pub stopped: Option<String>,
}

/// A state beyond this (in any component, SI units) counts as diverged and stops the run.
pub const DIVERGENCE_BOUND: Real = 1e6;

/// A peak value and its time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Peak {
    /// Time, s.
    pub t: Real,
    /// Value.
    pub value: Real,
}

/// Ties a controller to a plant.
pub struct Simulator<'a> {
    /// The plant.
    pub plant: &'a mut dyn Plant,
    /// The controller.
    pub controller: &'a mut dyn Controller,
    /// Sampling period, s.
    pub ts: Real,
    /// State index of the ball position and the half beam length (for crossings).
    pub ball: (usize, Real),
}

impl Simulator<'_> {
    /// Runs from `x0` with reference `x_ref0` for `duration` seconds with the given events
    /// (sorted by time).
    pub fn run(&mut self, x0: &[Real], x_ref0: &[Real], duration: Real, events: &[Event]) -> Run {
        let mut samples = Vec::new();
        let mut run = self.run_streaming(x0, x_ref0, duration, events, &mut |s| {
            samples.push(s.clone())
        });
        run.samples = samples;
        run
    }

    /// Like [`Simulator::run`], but hands every step to `sink` instead of keeping it: the
    /// returned run has no samples, and memory does not grow with the duration.
    pub fn run_streaming(
        &mut self,
        x0: &[Real],
        x_ref0: &[Real],
        duration: Real,
        events: &[Event],
        sink: &mut dyn FnMut(&Sample),
    ) -> Run {
        let n = x0.len();
        let m = self.plant.n_inputs();
        let steps = (duration / self.ts - 1e-9).ceil().max(0.0) as usize;
        let (mut x, mut x_ref, mut u) = (x0.to_vec(), x_ref0.to_vec(), vec![0.0; m]);
        let mut recorded = 0usize;
        let mut crossings = Vec::new();
        let mut next_event = 0;
        let (mut notes, mut stopped) = (Vec::new(), None);
        self.controller.reset();
        match self.plant.prepare(&mut x, true) {
            Ok(Some(note)) => notes.push(format!("t = 0 s: {note}")),
            Ok(None) => {}
            Err(e) => stopped = Some(format!("t = 0 s: {e}")),
        }
        let (ball, half) = self.ball;
        let mut peak_ball = Peak {
            t: 0.0,
            value: x[ball].abs(),
        };
        for k in 0..steps {
            if stopped.is_some() {
                break;
            }
            let t = k as Real * self.ts;
            // Sample times as people write them (k * Ts without its round-off).
            let when = (t * 1e9).round() / 1e9;
            let mut overwritten = false;
            while next_event < events.len() && events[next_event].t <= t + 1e-9 * self.ts {
                match events[next_event].action {
                    EventAction::SetState { index, value } => {
                        x[index] = value;
                        overwritten = true;
                    }
                    EventAction::SetReference { index, value } => x_ref[index] = value,
                }
                next_event += 1;
            }
            if overwritten {
                match self.plant.prepare(&mut x, false) {
                    Ok(Some(note)) => notes.push(format!("t = {when} s: {note}")),
                    Ok(None) => {}
                    Err(e) => {
                        stopped = Some(format!("t = {when} s: {e}"));
                        break;
                    }
                }
            }
            let start = Instant::now();
            let info = self.controller.step(&x, &x_ref, &mut u);
            let step_ns = start.elapsed().as_nanos() as u64;
            if x[ball].abs() > peak_ball.value {
                peak_ball = Peak {
                    t,
                    value: x[ball].abs(),
                };
            }
            sink(&Sample {
                t,
                x: x.clone(),
                u: u.clone(),
                x_ref: x_ref.clone(),
                info,
                step_ns,
            });
            recorded += 1;
            let mut prev = (0.0, x.clone());
            let rate = ball - n / 2;
            let advanced = self.plant.advance(&mut x, &u, &mut |tau, xs| {
                let (t0, ref xa) = prev;
                if let Some(c) = crossing(xa[ball], xa[rate], xs[ball], xs[rate], tau - t0, half) {
                    crossings.push(Crossing {
                        t: t + t0 + c.0,
                        side: c.1,
                    });
                }
                if xs[ball].abs() > peak_ball.value {
                    peak_ball = Peak {
                        t: t + tau,
                        value: xs[ball].abs(),
                    };
                }
                prev = (tau, xs.to_vec());
            });
            if let Err(e) = advanced {
                stopped = Some(format!("t = {when} s: the plant failed: {e}"));
            } else if let Some(i) = x.iter().position(|v| !(v.abs() <= DIVERGENCE_BOUND)) {
                let name = crate::model::Layout::new((n / 2).saturating_sub(1) / 2)
                    .state_names()
                    .get(i)
                    .cloned()
                    .unwrap_or_else(|| format!("state {i}"));
                stopped = Some(format!(
                    "t = {} s: diverged: {name} = {:e} (beyond {DIVERGENCE_BOUND:e})",
                    ((when + self.ts) * 1e9).round() / 1e9,
                    x[i]
                ));
            }
        }
        Run {
            samples: Vec::new(),
            final_state: x,
            final_time: recorded as Real * self.ts,
            crossings,
            peak_ball,
            notes,
            stopped,
        }
    }
}

/// Outward crossing of `|p| = half` between `(p0, v0)` and `(p1, v1)` a time `dt` apart,
/// located on the cubic Hermite interpolant; returns the time offset and the side.
fn crossing(p0: Real, v0: Real, p1: Real, v1: Real, dt: Real, half: Real) -> Option<(Real, i8)> {
    if p0.abs() > half || p1.abs() <= half {
        return None;
    }
    let side: i8 = if p1 > 0.0 { 1 } else { -1 };
    let target = side as Real * half;
    let h = |s: Real| {
        let (s2, s3) = (s * s, s * s * s);
        (2.0 * s3 - 3.0 * s2 + 1.0) * p0
            + (s3 - 2.0 * s2 + s) * dt * v0
            + (-2.0 * s3 + 3.0 * s2) * p1
            + (s3 - s2) * dt * v1
            - target
    };
    let (mut lo, mut hi) = (0.0, 1.0);
    let sign_lo = h(lo).signum();
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if h(mid).signum() == sign_lo {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some((0.5 * (lo + hi) * dt, side))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossing_of_a_cubic_is_exact() {
        // p(t) = t^3 on [0, 2]: crosses 1 at t = 1; the Hermite interpolant reproduces cubics.
        let c = crossing(0.0, 0.0, 8.0, 12.0, 2.0, 1.0).unwrap();
        assert!((c.0 - 1.0).abs() < 1e-12 && c.1 == 1);
        assert!(
            crossing(1.2, 0.0, 1.5, 0.0, 1.0, 1.0).is_none(),
            "already outside: no outward crossing"
        );
        assert_eq!(crossing(0.0, 0.0, -2.0, -2.0, 1.0, 1.0).unwrap().1, -1);
    }
}
