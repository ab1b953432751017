//! Observers of a run (argmin's habit): hooks at the start, at every control step, at every
//! accepted plant sub-step, at the end of every hold and at the end of the run. Recorders,
//! CSV streams, metrics, timers and progress bars are observers; so are the simulator's own
//! ball watch (crossings of `|x| = L`, the peak `max |x|`) and divergence guard.
//!
//! Hook order over a run of `K` samples:
//!
//! ```text
//! init(start)                                   once, after the start is made consistent
//! for k in 0..K:  sample(step k)                after events and the controller, t_k = k Ts
//!                 substep(t_k, tau, x)          every state the plant accepted in the hold
//!                 held(k + 1, x(t_k + Ts))      may stop the run with a StopReason
//! finish(end)                                   once, with the last accepted state
//! ```

use super::{BallBound, Crossing, Peak, Sample, StopReason};
use crate::control::StepInfo;
use crate::Real;
use std::ops::ControlFlow;

/// One control step as observers see it (borrowed: observing allocates nothing).
#[derive(Debug, Clone, Copy)]
pub struct Step<'a> {
    /// Sample index `k`.
    pub k: usize,
    /// Time `k * Ts` in floating point, s (the CSV prints the grid value instead).
    pub t: Real,
    /// The true state (after events); the controller read it through the measurement
    /// noise, if any ([`crate::sim::sensing`]).
    pub x: &'a [Real],
    /// The controller's command (the lift the drones deliver differs when they are
    /// imperfect, [`crate::sim::actuator`]).
    pub u: &'a [Real],
    /// Reference in force.
    pub x_ref: &'a [Real],
    /// What the controller reported.
    pub info: StepInfo,
    /// Wall time of the controller step, ns.
    pub step_ns: u64,
}

impl Step<'_> {
    /// An owned copy (allocates).
    pub fn to_sample(&self) -> Sample {
        Sample {
            t: self.t,
            x: self.x.to_vec(),
            u: self.u.to_vec(),
            x_ref: self.x_ref.to_vec(),
            info: self.info,
            step_ns: self.step_ns,
        }
    }
}

impl Sample {
    /// The borrowed view of sample `k`.
    pub fn view(&self, k: usize) -> Step<'_> {
        Step {
            k,
            t: self.t,
            x: &self.x,
            u: &self.u,
            x_ref: &self.x_ref,
            info: self.info,
            step_ns: self.step_ns,
        }
    }
}

/// A state the plant accepted inside the hold that starts at sample `k`.
#[derive(Debug, Clone, Copy)]
pub struct Substep<'a> {
    /// Index of the sample the hold starts at.
    pub k: usize,
    /// `k * Ts` in floating point, s.
    pub t_k: Real,
    /// Time since the start of the hold, s (`Ts` at its end).
    pub tau: Real,
    /// State.
    pub x: &'a [Real],
}

impl Substep<'_> {
    /// Absolute time `t_k + tau`, s.
    pub fn t(&self) -> Real {
        self.t_k + self.tau
    }
}

/// The start of a run: the state after the plant made it consistent.
#[derive(Debug, Clone, Copy)]
pub struct Start<'a> {
    /// State at `t = 0`.
    pub x: &'a [Real],
    /// Reference at `t = 0` (before events).
    pub x_ref: &'a [Real],
}

/// The state at the end of a hold, at sample `k`.
#[derive(Debug, Clone, Copy)]
pub struct Held<'a> {
    /// Index of the sample the hold ends at.
    pub k: usize,
    /// Its grid time, s.
    pub t: Real,
    /// State.
    pub x: &'a [Real],
}

/// The end of a run: the last state the plant accepted, at its true time.
#[derive(Debug, Clone, Copy)]
pub struct End<'a> {
    /// Control steps handed to [`Observer::sample`].
    pub steps: usize,
    /// Time of `x`, s: a grid time, or inside a hold where the plant failed.
    pub t: Real,
    /// Sample index of `x` when it is at a sample time (`None`: inside a hold).
    pub sample: Option<usize>,
    /// The last state the plant accepted (the start as given if it accepted none).
    pub x: &'a [Real],
    /// Why the run stopped early, if it did.
    pub stopped: Option<&'a StopReason>,
}

/// Hooks called by [`super::Simulator`]; every one has an empty default.
pub trait Observer {
    /// Once, with the consistent start (not called when the start is rejected).
    fn init(&mut self, _start: &Start<'_>) {}
    /// Every control step, before the plant moves.
    fn sample(&mut self, _step: &Step<'_>) {}
    /// Every control step of a run with an estimator in the loop
    /// ([`super::Simulator::with_estimator`]), just before [`Observer::sample`]: the
    /// estimate the controller read.
    fn estimate(&mut self, _estimate: &EstimateStep<'_>) {}
    /// Every state the plant accepted inside a hold (the last call of a hold is at its end).
    fn substep(&mut self, _sub: &Substep<'_>) {}
    /// At the end of every hold the plant completed; `Break` stops the run with that reason.
    fn held(&mut self, _held: &Held<'_>) -> ControlFlow<StopReason> {
        ControlFlow::Continue(())
    }
    /// Once, at the end.
    fn finish(&mut self, _end: &End<'_>) {}
}

/// The estimate of one control step (borrowed).
#[derive(Debug, Clone, Copy)]
pub struct EstimateStep<'a> {
    /// Sample index `k`.
    pub k: usize,
    /// The estimate `x_hat_k|k` the controller read (state order).
    pub x_hat: &'a [Real],
    /// Its standard deviations `sqrt(diag P_k|k)`.
    pub sd: &'a [Real],
    /// The measurement update of this sample (NIS over the readings that arrived).
    pub update: crate::estimate::UpdateInfo,
    /// The covariance `P_k|k`.
    pub covariance: &'a nalgebra::DMatrix<Real>,
    /// A distributed filter's messages and bytes since the start of the run, this sample's
    /// exchanges included (`None`: a centralized filter).
    pub traffic: Option<crate::estimate::Traffic>,
}

/// The messages a distributed filter exchanged over a run ([`EstimateStep::traffic`]): the
/// totals and their mean per control step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TrafficWatch {
    /// Control steps with an estimate.
    pub steps: u64,
    /// The totals at the last step (`None`: no distributed filter).
    pub total: Option<crate::estimate::Traffic>,
}

impl TrafficWatch {
    /// Messages and bytes per control step (`None`: no distributed filter, or no step).
    pub fn per_sample(&self) -> Option<(Real, Real)> {
        let t = self.total?;
        (self.steps > 0).then(|| {
            let s = self.steps as Real;
            (t.messages as Real / s, t.bytes as Real / s)
        })
    }
}

impl Observer for TrafficWatch {
    fn estimate(&mut self, e: &EstimateStep<'_>) {
        self.steps += 1;
        if e.traffic.is_some() {
            self.total = e.traffic;
        }
    }
}

/// A closure called at every control step, as an observer:
/// `OnSample::new(|s| ns.push(s.step_ns))`.
pub struct OnSample<F>(pub F);

impl<F: FnMut(&Step<'_>)> OnSample<F> {
    /// Wraps `f` (the bound lets the closure's argument type be inferred).
    pub fn new(f: F) -> Self {
        OnSample(f)
    }
}

impl<F: FnMut(&Step<'_>)> Observer for OnSample<F> {
    fn sample(&mut self, step: &Step<'_>) {
        (self.0)(step)
    }
}

/// Keeps every control step (memory grows with the run: use it for short runs).
#[derive(Debug, Clone, Default)]
pub struct Recorder {
    /// The steps, in time order.
    pub samples: Vec<Sample>,
}

impl Observer for Recorder {
    fn sample(&mut self, step: &Step<'_>) {
        self.samples.push(step.to_sample());
    }
}

/// Outward crossings of `|x| = L` (on the cubic Hermite interpolant between consecutive
/// observed states) and the peak `max |x|` over samples and sub-steps. Keeps two numbers of
/// the previous state, so it allocates only when the ball falls.
#[derive(Debug, Clone)]
pub struct BallWatch {
    ball: BallBound,
    /// State index of the ball's rate.
    rate: usize,
    /// Previous observed `(tau, x, x_dot)` of the ball, `tau` since the start of the hold.
    prev: (Real, Real, Real),
    /// Every outward crossing.
    pub crossings: Vec<Crossing>,
    /// Largest `|x|` and when.
    pub peak: Peak,
}

impl BallWatch {
    /// A watch of the ball at `ball.index` whose rate is at `rate`, with the peak starting
    /// at `|x0|`.
    pub fn new(ball: BallBound, rate: usize, x0: Real) -> Self {
        BallWatch {
            ball,
            rate,
            prev: (0.0, x0, 0.0),
            crossings: Vec::new(),
            peak: Peak {
                t: 0.0,
                value: x0.abs(),
            },
        }
    }

    fn raise_peak(&mut self, t: Real, x: &[Real]) {
        let v = x[self.ball.index].abs();
        if v > self.peak.value {
            self.peak = Peak { t, value: v };
        }
    }
}

impl Observer for BallWatch {
    fn init(&mut self, start: &Start<'_>) {
        self.peak = Peak {
            t: 0.0,
            value: start.x[self.ball.index].abs(),
        };
    }

    fn sample(&mut self, step: &Step<'_>) {
        self.raise_peak(step.t, step.x);
        self.prev = (0.0, step.x[self.ball.index], step.x[self.rate]);
    }

    fn substep(&mut self, sub: &Substep<'_>) {
        let (tau0, p0, v0) = self.prev;
        let (p1, v1) = (sub.x[self.ball.index], sub.x[self.rate]);
        let half = self.ball.half_length;
        if let Some((dt, side)) = crossing(p0, v0, p1, v1, sub.tau - tau0, half) {
            self.crossings.push(Crossing {
                t: sub.t_k + tau0 + dt,
                side,
            });
        }
        self.raise_peak(sub.t(), sub.x);
        self.prev = (sub.tau, p1, v1);
    }
}

/// Stops a run when a state component at the end of a hold is beyond `bound` or not finite.
#[derive(Debug, Clone)]
pub struct DivergenceGuard {
    /// The bound, in SI units of each component.
    pub bound: Real,
}

impl Observer for DivergenceGuard {
    fn held(&mut self, held: &Held<'_>) -> ControlFlow<StopReason> {
        match held
            .x
            .iter()
            .position(|v| v.is_nan() || v.abs() > self.bound)
        {
            None => ControlFlow::Continue(()),
            Some(i) => {
                let n = held.x.len();
                let name = crate::model::StateLayout::new((n / 2).saturating_sub(1) / 2)
                    .state_names()
                    .get(i)
                    .cloned()
                    .unwrap_or_else(|| format!("state {i}"));
                ControlFlow::Break(StopReason::Diverged {
                    state: i,
                    name,
                    value: held.x[i],
                    bound: self.bound,
                    t: held.t,
                })
            }
        }
    }
}

/// Outward crossing of `|p| = half` between `(p0, v0)` and `(p1, v1)` a time `dt` apart,
/// located on the cubic Hermite interpolant; returns the time offset and the side.
pub(crate) fn crossing(
    p0: Real,
    v0: Real,
    p1: Real,
    v1: Real,
    dt: Real,
    half: Real,
) -> Option<(Real, i8)> {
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
