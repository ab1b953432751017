//! Closed-loop simulation: a sampled controller with its input held over each period `Ts`,
//! a plant that advances the state over the hold, timed events, and observers that see
//! every step (records, CSV, metrics, timing, the ball's crossings of `|x| = L`, divergence).
//!
//! Step `k` at `t_k = k Ts`: events due at `t_k` overwrite the state or the reference, the
//! controller reads the state, the plant advances over `[t_k, t_k + Ts]` with the input held.
//! Optionally ([`Simulator::with_sensing`], [`Simulator::with_actuator`]) the controller
//! reads the state through measurement noise ([`sensing`]) and imperfect drones turn its
//! command into the lift the plant receives, which may vary inside the hold ([`actuator`]);
//! without them the loop is the plain one, bit for bit.
//! The [`Simulator`] is the executor: it owns the loop and its buffers (allocated once in
//! [`Simulator::new`], which validates the set-up), calls the [`Observer`] hooks, and ends
//! with a [`Run`] whose stop reason and consistency notes are data ([`StopReason`],
//! [`Note`]). The last state of a run is always one the plant accepted, at its true time.
//!
//! ```
//! use colift::control::{Controller, StepInfo};
//! use colift::model::{paper_linear, Params};
//! use colift::sim::{BallBound, LinearPlant, OnSample, Setup, Simulator};
//!
//! struct Hover;
//! impl Controller for Hover {
//!     fn label(&self) -> &str { "hover" }
//!     fn step(&mut self, _x: &[f64], _r: &[f64], u: &mut [f64]) -> StepInfo {
//!         u.fill(0.0);
//!         StepInfo::static_law(false)
//!     }
//! }
//!
//! let sys = paper_linear(&Params::study()).unwrap();
//! let mut plant = LinearPlant::new("linear", &sys, 0.2, 40).unwrap();
//! let x0 = [0.0; 10];
//! let ball = BallBound { index: 5, half_length: 1.0 };
//! let setup = Setup { ts: 0.2, duration: 2.0, x0: &x0, x_ref: &x0, events: &[], ball };
//! let mut controller = Hover;
//! let mut sim = Simulator::new(&mut plant, &mut controller, setup).unwrap();
//! let mut steps = 0;
//! let run = sim.run_with(&mut [&mut OnSample::new(|_step| steps += 1)]);
//! assert_eq!((steps, run.final_time, run.stopped), (10, 2.0, None));
//! ```

pub mod actuator;
mod observer;
mod outcome;
mod plant;
pub mod sensing;
mod tension;

pub use actuator::{Actuator, ActuatorError, DroneActuator, InputProfile};
pub use observer::{
    BallWatch, DivergenceGuard, End, Held, Observer, OnSample, Recorder, Start, Step, Substep,
};
pub use observer::{EstimateStep, TrafficWatch};
pub use outcome::{Note, SampleClock, StopReason};
pub use plant::{LinearPlant, MultibodyPlant, Plant, PlantError, MULTIBODY_TOLERANCES};
pub use sensing::{
    Channel, Estimation, MeasurementLog, Reading, Sensing, SensingError, SensorSuite, SuiteError,
    TensionProbe,
};
pub use tension::{Push, TensionPeak, TensionSummary, TensionWatch};

use crate::control::{Controller, StepInfo};
use crate::Real;
use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;
use std::time::Instant;

/// What an event does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum EventAction {
    /// Overwrite state component `index` (state order) with `value`.
    SetState {
        /// State component (state order).
        index: usize,
        /// New value, in that component's unit.
        value: Real,
    },
    /// Overwrite reference component `index` (state order) with `value`.
    SetReference {
        /// Reference component (state order).
        index: usize,
        /// New value, in that component's unit.
        value: Real,
    },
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
    /// The true state (after events; the controller read it through the measurement noise,
    /// if any).
    pub x: Vec<Real>,
    /// The controller's command (what the drones deliver differs when they are imperfect).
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
    /// The last state the plant accepted: at the end of the run, or before the failure that
    /// stopped it (the start as given if the plant accepted none).
    pub final_state: Vec<Real>,
    /// Time of `final_state`, s: a grid time (see [`SampleClock`]), or inside the hold
    /// where the plant failed.
    pub final_time: Real,
    /// Sample index of `final_state` when it is at a sample time (`None`: inside a hold).
    pub final_sample: Option<usize>,
    /// Sampling period, s.
    pub ts: Real,
    /// Every outward crossing of `|x| = L`.
    pub crossings: Vec<Crossing>,
    /// Largest `|x|` seen at any sample or plant sub-step, and when.
    pub peak_ball: Peak,
    /// What the plant changed to make given states consistent (start, events), with times.
    pub notes: Vec<Note>,
    /// Why the run stopped before its end, if it did (what was recorded is kept).
    pub stopped: Option<StopReason>,
}

impl Run {
    /// The end of the run as observers see it (with `steps` the recorded samples).
    pub fn end(&self) -> End<'_> {
        End {
            steps: self.samples.len(),
            t: self.final_time,
            sample: self.final_sample,
            x: &self.final_state,
            stopped: self.stopped.as_ref(),
        }
    }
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

/// Where the ball is and how far it may go: state index of its position and the half beam
/// length `L` (crossings are of `|x| = L`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallBound {
    /// State index of the ball position (a position: in the second half of the state).
    pub index: usize,
    /// Half beam length `L`, m.
    pub half_length: Real,
}

/// What a run is: sampling, duration, start, reference, events, the ball.
#[derive(Debug, Clone, Copy)]
pub struct Setup<'s> {
    /// Sampling period `Ts`, s.
    pub ts: Real,
    /// Duration, s: the run has `ceil(duration / Ts)` control steps.
    pub duration: Real,
    /// Initial state, state order.
    pub x0: &'s [Real],
    /// Initial reference, state order.
    pub x_ref: &'s [Real],
    /// Timed events, in time order.
    pub events: &'s [Event],
    /// The ball and its bound.
    pub ball: BallBound,
}

/// Control steps of a run of `duration` at `ts`: `K = ceil(duration / Ts - 1e-9)`, samples
/// at `k Ts` for `k = 0 .. K - 1` (a duration within round-off of a multiple of `Ts` does
/// not add a step); as a float, so a caller can saturate it.
pub fn step_count(duration: Real, ts: Real) -> Real {
    (duration / ts - 1e-9).ceil().max(0.0)
}

/// Why a simulator could not be built; each names the field, the value and what is allowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A scalar of the set-up is out of range.
    #[error("`{field}` = {value:?}: must be {allowed}")]
    Value {
        /// Field name (`ts`, `duration`, `ball.half_length`).
        field: &'static str,
        /// Value given.
        value: Real,
        /// What is allowed.
        allowed: &'static str,
    },
    /// A vector has the wrong length.
    #[error("`{field}` has {len} components: must have {want}")]
    Length {
        /// Field name (`x0`, `x_ref`).
        field: &'static str,
        /// Length given.
        len: usize,
        /// Length allowed.
        want: String,
    },
    /// A component of the start or the reference is not finite.
    #[error("`{field}[{index}]` = {value}: must be finite")]
    NotFinite {
        /// Field name (`x0`, `x_ref`).
        field: &'static str,
        /// Component.
        index: usize,
        /// Value given.
        value: Real,
    },
    /// An event's time is not finite, negative, or before the previous event's.
    #[error("`events[{index}].t` = {t}: must be finite, >= 0 and not before the previous event ({previous} s)")]
    EventTime {
        /// Event index.
        index: usize,
        /// Its time.
        t: Real,
        /// The previous event's time (0 for the first).
        previous: Real,
    },
    /// An event addresses a component beyond the state.
    #[error("`events[{index}]`: state index {state}: must be below {n}")]
    EventIndex {
        /// Event index.
        index: usize,
        /// State index given.
        state: usize,
        /// Number of states.
        n: usize,
    },
    /// An event's value is not finite.
    #[error("`events[{index}].value` = {value:?}: must be finite")]
    EventValue {
        /// Event index.
        index: usize,
        /// Value given.
        value: Real,
    },
    /// The plant cannot take inputs that vary inside the hold.
    #[error("`{field}`: the {plant} plant takes held inputs only (no lift lag or rate limit)")]
    Unsupported {
        /// Field name (`actuator`).
        field: &'static str,
        /// The plant's label.
        plant: String,
    },
    /// The ball index is not a position of the state.
    #[error("`ball.index` = {index}: must be a position index, {lo} to {hi}")]
    BallIndex {
        /// Index given.
        index: usize,
        /// Smallest allowed.
        lo: usize,
        /// Largest allowed.
        hi: usize,
    },
}

impl SimError {
    /// The key of the scenario field at fault (`ts`, `x0`, `events[2].t`, ...).
    pub fn key(&self) -> String {
        match self {
            SimError::Value { field, .. } if *field == "ball.half_length" => {
                "params.half_length".into()
            }
            SimError::Value { field, .. }
            | SimError::Length { field, .. }
            | SimError::NotFinite { field, .. } => (*field).into(),
            SimError::Unsupported { field, .. } => (*field).into(),
            SimError::EventTime { index, .. } => format!("events[{index}].t"),
            SimError::EventIndex { index, .. } => format!("events[{index}]"),
            SimError::EventValue { index, .. } => format!("events[{index}].value"),
            SimError::BallIndex { .. } => "params".into(),
        }
    }
}

/// The executor: ties a controller to a plant over a validated [`Setup`] and runs it,
/// calling the observers' hooks; every work buffer is allocated here, once.
pub struct Simulator<'a> {
    plant: &'a mut dyn Plant,
    controller: &'a mut dyn Controller,
    clock: SampleClock,
    steps: usize,
    ball: BallBound,
    x0: Vec<Real>,
    x_ref0: Vec<Real>,
    events: Vec<Event>,
    x: Vec<Real>,
    x_ref: Vec<Real>,
    u: Vec<Real>,
    last: Vec<Real>,
    /// Imperfect drones (`None`: the lift is the command, the path of a perfect drone).
    actuator: Option<Actuator>,
    /// Measurement noise (`None`: the controller reads the state).
    sensing: Option<(Sensing, Vec<Real>)>,
    /// Sensors and an estimator (`None`: the controller reads the state or `sensing`).
    estimation: Option<sensing::Estimation>,
    u_held: Vec<Real>,
    /// Length of the state the controller reads: the plant's, less its extra states
    /// ([`Plant::n_extra_states`]).
    seen: usize,
}

impl<'a> Simulator<'a> {
    /// Validates the set-up against the plant and builds the simulator: `Ts` finite and
    /// positive, the duration finite and `>= 0`, the start and the reference of the plant's
    /// length (even: rates then positions) and finite, events in time order at finite times
    /// `>= 0` with indices inside the state and finite values, the ball index a position and
    /// `L` finite and positive.
    pub fn new(
        plant: &'a mut dyn Plant,
        controller: &'a mut dyn Controller,
        setup: Setup<'_>,
    ) -> Result<Self, SimError> {
        let value = |field, value, allowed| SimError::Value {
            field,
            value,
            allowed,
        };
        if !(setup.ts.is_finite() && setup.ts > 0.0) {
            return Err(value("ts", setup.ts, "finite and > 0"));
        }
        if !(setup.duration.is_finite() && setup.duration >= 0.0) {
            return Err(value("duration", setup.duration, "finite and >= 0"));
        }
        let n = setup.x0.len();
        let want = plant.n_states();
        if want.is_some_and(|w| w != n) || !n.is_multiple_of(2) || n == 0 {
            return Err(SimError::Length {
                field: "x0",
                len: n,
                want: want.map_or("an even number (rates, then positions)".into(), |w| {
                    w.to_string()
                }),
            });
        }
        if setup.x_ref.len() != n {
            return Err(SimError::Length {
                field: "x_ref",
                len: setup.x_ref.len(),
                want: n.to_string(),
            });
        }
        for (field, v) in [("x0", setup.x0), ("x_ref", setup.x_ref)] {
            if let Some(index) = v.iter().position(|c| !c.is_finite()) {
                return Err(SimError::NotFinite {
                    field,
                    index,
                    value: v[index],
                });
            }
        }
        let mut previous = 0.0;
        for (index, e) in setup.events.iter().enumerate() {
            if !(e.t.is_finite() && e.t >= previous) {
                return Err(SimError::EventTime {
                    index,
                    t: e.t,
                    previous,
                });
            }
            previous = e.t;
            let (EventAction::SetState {
                index: state,
                value,
            }
            | EventAction::SetReference {
                index: state,
                value,
            }) = e.action;
            if state >= n {
                return Err(SimError::EventIndex { index, state, n });
            }
            if !value.is_finite() {
                return Err(SimError::EventValue { index, value });
            }
        }
        let ball = setup.ball;
        let seen = n - plant.n_extra_states().min(n);
        if !(seen / 2..seen).contains(&ball.index) {
            return Err(SimError::BallIndex {
                index: ball.index,
                lo: seen / 2,
                hi: seen.max(1) - 1,
            });
        }
        let half = ball.half_length;
        if !(half.is_finite() && half > 0.0) {
            return Err(value("ball.half_length", half, "finite and > 0"));
        }
        let m = plant.n_inputs();
        Ok(Simulator {
            plant,
            controller,
            clock: SampleClock::new(setup.ts),
            steps: step_count(setup.duration, setup.ts) as usize,
            ball,
            x0: setup.x0.to_vec(),
            x_ref0: setup.x_ref.to_vec(),
            events: setup.events.to_vec(),
            x: vec![0.0; n],
            x_ref: vec![0.0; n],
            u: vec![0.0; m],
            last: vec![0.0; n],
            actuator: None,
            sensing: None,
            estimation: None,
            u_held: vec![0.0; m],
            seen,
        })
    }

    /// Puts `actuator` between the controller's command and the plant ([`actuator`]); an
    /// actuator whose lift varies inside the hold needs a plant that takes input profiles
    /// ([`Plant::prepare_profiles`]).
    pub fn with_actuator(mut self, actuator: Actuator) -> Result<Self, SimError> {
        if actuator.n_inputs() != self.u.len() {
            return Err(SimError::Length {
                field: "actuator",
                len: actuator.n_inputs(),
                want: self.u.len().to_string(),
            });
        }
        if actuator.has_dynamics() && !self.plant.prepare_profiles(&actuator.rates()) {
            return Err(SimError::Unsupported {
                field: "actuator",
                plant: self.plant.label().to_string(),
            });
        }
        self.actuator = Some(actuator);
        Ok(self)
    }

    /// Makes the controller read the state through `sensing` ([`sensing`]); observers keep
    /// seeing the true state.
    pub fn with_sensing(mut self, sensing: Sensing) -> Result<Self, SimError> {
        if sensing.n_states() != self.seen {
            return Err(SimError::Length {
                field: "measurement",
                len: sensing.n_states(),
                want: self.seen.to_string(),
            });
        }
        let n = self.seen;
        self.sensing = Some((sensing, vec![0.0; n]));
        Ok(self)
    }

    /// Makes the controller read the estimate of `estimation`'s estimator, fed by its
    /// sensors' readings of the true state ([`crate::estimate::Estimator`] for the call
    /// order); observers see the estimate ([`Observer::estimate`]) and the true state.
    pub fn with_estimator(mut self, estimation: sensing::Estimation) -> Result<Self, SimError> {
        if estimation.n_states() != self.seen {
            return Err(SimError::Length {
                field: "estimator",
                len: estimation.n_states(),
                want: self.seen.to_string(),
            });
        }
        self.estimation = Some(estimation);
        Ok(self)
    }

    /// Number of control steps of a run that does not stop early.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The sample clock (grid times).
    pub fn clock(&self) -> SampleClock {
        self.clock
    }

    /// Runs and keeps every control step in [`Run::samples`].
    pub fn run(&mut self) -> Run {
        let mut recorder = Recorder::default();
        let mut run = self.run_with(&mut [&mut recorder]);
        run.samples = recorder.samples;
        run
    }

    /// Runs, handing every step to `sink`; the run keeps no samples.
    pub fn run_streaming(&mut self, sink: &mut dyn FnMut(&Step<'_>)) -> Run {
        self.run_with(&mut [&mut OnSample::new(sink)])
    }

    /// Runs with `observers` beside the simulator's own ([`BallWatch`], then
    /// [`DivergenceGuard`] at [`DIVERGENCE_BOUND`]); the run keeps no samples, and the loop
    /// allocates nothing per step (observers aside).
    pub fn run_with(&mut self, observers: &mut [&mut dyn Observer]) -> Run {
        let ts = self.clock.ts();
        let clock = self.clock;
        let ball = self.ball;
        let mut watch = BallWatch::new(ball, ball.index - self.seen / 2, self.x0[ball.index]);
        let mut guard = DivergenceGuard {
            bound: DIVERGENCE_BOUND,
        };
        let mut observers = Observers {
            watch: &mut watch,
            guard: &mut guard,
            rest: observers,
        };
        self.x.copy_from_slice(&self.x0);
        self.x_ref.copy_from_slice(&self.x_ref0);
        self.u.fill(0.0);
        self.controller.reset();
        if let Some(a) = &mut self.actuator {
            a.reset();
        }
        if let Some((s, _)) = &mut self.sensing {
            s.reset();
        }
        if let Some(e) = &mut self.estimation {
            e.reset();
        }
        let (mut notes, mut stopped) = (Vec::new(), None);
        match self.plant.prepare(&mut self.x, true) {
            Ok(note) => {
                notes.extend(note.map(|change| Note {
                    t: 0.0,
                    at_start: true,
                    change,
                }));
                observers.each(|o| {
                    o.init(&Start {
                        x: &self.x,
                        x_ref: &self.x_ref,
                    })
                });
            }
            Err(error) => {
                self.x.copy_from_slice(&self.x0);
                stopped = Some(StopReason::Inconsistent { t: 0.0, error });
            }
        }
        // The last accepted state, its time and its sample index.
        self.last.copy_from_slice(&self.x);
        let (mut last_t, mut last_k) = (0.0, Some(0));
        let mut recorded = 0usize;
        let mut next_event = 0;
        for k in 0..self.steps {
            if stopped.is_some() {
                break;
            }
            let t = k as Real * ts;
            let mut overwritten = false;
            while next_event < self.events.len() && self.events[next_event].t <= t + 1e-9 * ts {
                match self.events[next_event].action {
                    EventAction::SetState { index, value } => {
                        self.x[index] = value;
                        overwritten = true;
                    }
                    EventAction::SetReference { index, value } => self.x_ref[index] = value,
                }
                next_event += 1;
            }
            if overwritten {
                match self.plant.prepare(&mut self.x, false) {
                    Ok(note) => notes.extend(note.map(|change| Note {
                        t: clock.time(k),
                        at_start: false,
                        change,
                    })),
                    Err(error) => {
                        // The state before the event, at t_k, is the last one accepted.
                        self.x.copy_from_slice(&self.last);
                        stopped = Some(StopReason::Inconsistent {
                            t: clock.time(k),
                            error,
                        });
                        break;
                    }
                }
            }
            let ns = self.seen;
            let seen = match &mut self.sensing {
                _ if self.estimation.is_some() => {
                    let e = self.estimation.as_mut().expect("checked");
                    e.observe(k, t, &self.x[..ns]);
                    if !e.disturbance().is_empty() {
                        self.controller.read_disturbance(e.disturbance());
                    }
                    e.step(k).x_hat
                }
                None => &self.x[..ns],
                Some((sensing, y)) => {
                    sensing.measure(&self.x[..ns], y);
                    &y[..]
                }
            };
            let start = Instant::now();
            let info = self.controller.step(seen, &self.x_ref[..ns], &mut self.u);
            let step_ns = start.elapsed().as_nanos() as u64;
            let step = Step {
                k,
                t,
                x: &self.x,
                u: &self.u,
                x_ref: &self.x_ref,
                info,
                step_ns,
            };
            if let Some(e) = &mut self.estimation {
                let estimate = e.step(k);
                observers.each(|o| o.estimate(&estimate));
                e.command(&self.u);
            }
            observers.each(|o| o.sample(&step));
            recorded += 1;
            self.last.copy_from_slice(&self.x);
            (last_t, last_k) = (clock.time(k), Some(k));
            let t_grid = last_t;
            let last = &mut self.last;
            let mut observe = |tau, xs: &[Real]| {
                let sub = Substep {
                    k,
                    t_k: t,
                    tau,
                    x: xs,
                };
                observers.each(|o| o.substep(&sub));
                if xs.iter().all(|v| v.is_finite()) {
                    last.copy_from_slice(xs);
                    (last_t, last_k) = (t_grid + tau, None);
                }
            };
            let advanced = match &mut self.actuator {
                None => self.plant.advance(&mut self.x, &self.u, &mut observe),
                Some(actuator) => {
                    let profile = actuator.command(&self.u);
                    let advanced = if profile.constant(&mut self.u_held) {
                        self.plant.advance(&mut self.x, &self.u_held, &mut observe)
                    } else {
                        self.plant
                            .advance_profile(&mut self.x, profile, &mut observe)
                    };
                    actuator.end_hold();
                    advanced
                }
            };
            match advanced {
                Err(error) => {
                    self.x.copy_from_slice(&self.last);
                    stopped = Some(StopReason::PlantFailed { t: t_grid, error });
                }
                Ok(()) => {
                    if self.x.iter().all(|v| v.is_finite()) {
                        self.last.copy_from_slice(&self.x);
                        (last_t, last_k) = (clock.time(k + 1), Some(k + 1));
                    }
                    let held = Held {
                        k: k + 1,
                        t: clock.time(k + 1),
                        x: &self.x,
                    };
                    observers.each(|o| {
                        if let ControlFlow::Break(why) = o.held(&held) {
                            stopped.get_or_insert(why);
                        }
                    });
                }
            }
        }
        observers.each(|o| {
            o.finish(&End {
                steps: recorded,
                t: last_t,
                sample: last_k,
                x: &self.last,
                stopped: stopped.as_ref(),
            })
        });
        Run {
            samples: Vec::new(),
            final_state: self.last.clone(),
            final_time: last_t,
            final_sample: last_k,
            ts,
            crossings: watch.crossings,
            peak_ball: watch.peak,
            notes,
            stopped,
        }
    }
}

/// The simulator's own observers and the caller's, called in that order.
struct Observers<'o, 'r> {
    watch: &'o mut BallWatch,
    guard: &'o mut DivergenceGuard,
    rest: &'o mut [&'r mut dyn Observer],
}

impl Observers<'_, '_> {
    fn each(&mut self, mut f: impl FnMut(&mut dyn Observer)) {
        f(self.watch);
        f(self.guard);
        for o in self.rest.iter_mut() {
            f(&mut **o);
        }
    }
}
