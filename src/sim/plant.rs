//! Plants: what advances the state over one hold of the input.

use super::actuator::{AugmentedHold, InputProfile};
use crate::lti::{c2d, ContinuousSs, LtiError};
use crate::model::{Multibody, MultibodyError, Quantity, Workspace};
use crate::ode::{Dopri5, Tolerances};
use crate::Real;
use nalgebra::DMatrix;

/// Why a plant could not advance.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    /// The integrator failed (step-size underflow, non-finite derivative).
    #[error("integration failed: {0}")]
    Integration(String),
    /// The model has no consistent state near the one asked for.
    #[error("{0}")]
    Inconsistent(String),
    /// The model's equations could not be solved (a singular mass or constraint matrix).
    #[error(transparent)]
    Model(MultibodyError),
}

/// A system driven by a held input.
pub trait Plant {
    /// Short label for tables and files.
    fn label(&self) -> &str;
    /// Number of inputs.
    fn n_inputs(&self) -> usize;
    /// Number of states, if the plant knows it (the simulator then checks the start's
    /// length against it).
    fn n_states(&self) -> Option<usize> {
        None
    }
    /// Number of states the plant carries after the controller's (the study's) state, which
    /// the controller, the sensors and the estimator do not see (the drones' horizontal
    /// offsets on a position loop, [`crate::model::Multibody::with_position_loop`]); the
    /// start, the reference and the events address the whole state. Default: none.
    fn n_extra_states(&self) -> usize {
        0
    }
    /// Makes a state given from outside (the start, or an event's overwrite) consistent with
    /// the plant's mechanism; returns what it changed, in words, if anything.
    fn prepare(&mut self, _x: &mut [Real], _at_start: bool) -> Result<Option<String>, PlantError> {
        Ok(None)
    }
    /// Advances `x` over one hold with input `u`, calling `observe(tau, x)` after every
    /// internal sub-step (`tau` the time since the start of the hold; the last call is at
    /// the end of the hold). Only states the plant accepts are observed: after a failure
    /// the plant returns its error without observing again (the simulator keeps the last
    /// observed state as the run's final one).
    fn advance(
        &mut self,
        x: &mut [Real],
        u: &[Real],
        observe: &mut dyn FnMut(Real, &[Real]),
    ) -> Result<(), PlantError>;
    /// Prepares the plant for inputs that vary inside the hold ([`InputProfile`]s whose
    /// inputs decay at `rates`, `1/tau` or 0); `false` if it takes held inputs only.
    fn prepare_profiles(&mut self, _rates: &[Real]) -> bool {
        false
    }
    /// Advances `x` over one hold with the input `input(s)` ([`InputProfile`]), observing
    /// as [`Plant::advance`] does. Called only after [`Plant::prepare_profiles`] returned
    /// `true`; the default (a plant of held inputs) holds the input of the hold's start.
    fn advance_profile(
        &mut self,
        x: &mut [Real],
        input: &InputProfile,
        observe: &mut dyn FnMut(Real, &[Real]),
    ) -> Result<(), PlantError> {
        let mut u = vec![0.0; input.n_inputs()];
        input.at(0.0, &mut u);
        self.advance(x, &u, observe)
    }
}

/// A linear plant stepped exactly (ZOH exponential) in `substeps` equal sub-steps per hold:
/// one sub-step is the discrete model, many resolve the continuous motion inside the hold.
#[derive(Debug, Clone)]
pub struct LinearPlant {
    label: String,
    a: DMatrix<Real>,
    b: DMatrix<Real>,
    substeps: usize,
    dt: Real,
    scratch: Vec<Real>,
    /// The continuous model, for inputs that vary inside the hold.
    continuous: (DMatrix<Real>, DMatrix<Real>),
    profiles: Option<AugmentedHold>,
}

impl LinearPlant {
    /// Builds the plant from the continuous model, the hold `ts` and the number of sub-steps.
    pub fn new(
        label: impl Into<String>,
        sys: &ContinuousSs,
        ts: Real,
        substeps: usize,
    ) -> Result<Self, LtiError> {
        let substeps = substeps.max(1);
        let dt = ts / substeps as Real;
        let d = c2d(sys, dt)?;
        let n = d.a.nrows();
        Ok(LinearPlant {
            label: label.into(),
            a: d.a,
            b: d.b,
            substeps,
            dt,
            scratch: vec![0.0; n],
            continuous: (sys.a.clone(), sys.b.clone()),
            profiles: None,
        })
    }
}

impl Plant for LinearPlant {
    fn label(&self) -> &str {
        &self.label
    }

    fn n_inputs(&self) -> usize {
        self.b.ncols()
    }

    fn n_states(&self) -> Option<usize> {
        Some(self.a.nrows())
    }

    fn advance(
        &mut self,
        x: &mut [Real],
        u: &[Real],
        observe: &mut dyn FnMut(Real, &[Real]),
    ) -> Result<(), PlantError> {
        let n = x.len();
        for s in 1..=self.substeps {
            for i in 0..n {
                let ax: Real = (0..n).map(|j| self.a[(i, j)] * x[j]).sum();
                let bu: Real = (0..u.len()).map(|j| self.b[(i, j)] * u[j]).sum();
                self.scratch[i] = ax + bu;
            }
            x.copy_from_slice(&self.scratch);
            observe(s as Real * self.dt, x);
        }
        Ok(())
    }

    fn prepare_profiles(&mut self, rates: &[Real]) -> bool {
        let (a, b) = &self.continuous;
        self.profiles = Some(AugmentedHold::new(a, b, rates, self.dt, self.substeps));
        true
    }

    /// Exact: the lag and the ramps as extra states of the exponential ([`AugmentedHold`]).
    fn advance_profile(
        &mut self,
        x: &mut [Real],
        input: &InputProfile,
        observe: &mut dyn FnMut(Real, &[Real]),
    ) -> Result<(), PlantError> {
        match &mut self.profiles {
            Some(hold) => {
                hold.advance(x, input, observe);
                Ok(())
            }
            None => Err(PlantError::Integration(
                "an input profile before prepare_profiles".into(),
            )),
        }
    }
}

/// Integrator tolerances of the nonlinear plant: the state to about 1e-10 of its scale,
/// steps of at most 20 ms (so crossings are bracketed finely).
pub const MULTIBODY_TOLERANCES: Tolerances = Tolerances {
    rtol: 1e-10,
    atol: 1e-10,
    max_step: 0.02,
};

/// The nonlinear multibody model integrated by Dormand-Prince 5(4), projected back onto
/// its constraints after every step, with the ball leaving the beam located on the dense
/// output of the step (the state at that instant is observed, so the record and the
/// crossing times see it). The right-hand side runs in a workspace allocated once; a
/// singular mass or constraint matrix stops the hold with [`PlantError::Model`]. With a
/// position loop on the model the plant's state is the extended one
/// ([`Multibody::to_extended`]: the study's state, then `y'`, `y`), reordered into the
/// model's `[q', q]` at every evaluation.
#[derive(Debug, Clone)]
pub struct MultibodyPlant {
    label: String,
    model: Multibody,
    work: Workspace<Real>,
    ode: Dopri5,
    ts: Real,
    ball: usize,
    half_length: Real,
    dense: Vec<Real>,
    /// The input at a stage time, when it varies inside the hold.
    u: Vec<Real>,
    /// The wind the model's drag sees, the input with the wind after it, and the holds
    /// since the start (the plant's clock) ([`MultibodyPlant::with_wind`]).
    wind: Option<(crate::air::WindField, Vec<Real>)>,
    holds: usize,
    /// With a position loop: the model's state and its derivative (right-hand side), and a
    /// state for the projection.
    reorder: Option<(Vec<Real>, Vec<Real>, Vec<Real>)>,
}

impl MultibodyPlant {
    /// The plant of `model` held over `ts`.
    pub fn new(label: impl Into<String>, model: Multibody, ts: Real, tol: Tolerances) -> Self {
        let layout = model.layout();
        let n = 2 * model.n_coordinates();
        let reorder = model
            .position_loop()
            .map(|_| (vec![0.0; n], vec![0.0; n], vec![0.0; n]));
        MultibodyPlant {
            reorder,
            label: label.into(),
            ball: layout.position(Quantity::BallPosition),
            half_length: model.params().half_length,
            work: model.workspace(),
            model,
            ode: Dopri5::new(n, tol),
            ts,
            dense: vec![0.0; n],
            u: vec![0.0; layout.n_inputs()],
            wind: None,
            holds: 0,
        }
    }

    /// The plant flying in `wind` (for a model with drag, [`Multibody::with_drag`]): the
    /// right-hand side at time `t` gets `[u, w(t)]`, `t` counted from the start in holds of
    /// `Ts`.
    pub fn with_wind(mut self, wind: crate::air::WindField) -> Self {
        let m = self.model.layout().n_inputs();
        self.wind = Some((wind, vec![0.0; m + 2]));
        self
    }
}

impl Plant for MultibodyPlant {
    fn label(&self) -> &str {
        &self.label
    }

    fn n_inputs(&self) -> usize {
        self.model.layout().n_inputs()
    }

    fn n_states(&self) -> Option<usize> {
        self.reorder.as_ref().map(|r| r.0.len())
    }

    fn n_extra_states(&self) -> usize {
        self.model.n_extra_states()
    }

    fn prepare(&mut self, x: &mut [Real], at_start: bool) -> Result<Option<String>, PlantError> {
        if at_start {
            self.holds = 0;
        }
        let extended = self.reorder.is_some();
        let mut xm = x.to_vec();
        if extended {
            self.model.from_extended(x, &mut xm);
        }
        let (c, v) = self.model.constraint_residual(&xm);
        if c <= 1e-12 && v <= 1e-12 {
            return Ok(None);
        }
        let before = x.to_vec();
        let layout = self.model.layout();
        let what = if at_start {
            let s = self
                .model
                .hanging_start(&xm)
                .map_err(|e| PlantError::Inconsistent(e.to_string()))?;
            xm.copy_from_slice(&s);
            "the load placed at rest in its hanging configuration"
        } else {
            self.model
                .project(&mut xm)
                .map_err(|e| PlantError::Inconsistent(e.to_string()))?;
            "the cable angles moved least to close the chain, the rates made consistent"
        };
        if extended {
            self.model.to_extended(&xm, x);
        } else {
            x.copy_from_slice(&xm);
        }
        let mut names = layout.state_names();
        let n = layout.n_drones;
        if extended {
            names.extend((1..=n).map(|i| format!("y{i}_dot")));
            names.extend((1..=n).map(|i| format!("y{i}")));
        }
        let changes: Vec<String> = (0..x.len())
            .filter(|&i| (x[i] - before[i]).abs() >= 5e-5)
            .map(|i| format!("{} {:.4} -> {:.4}", names[i], before[i], x[i]))
            .collect();
        Ok(Some(format!(
            "not a configuration of the {} mechanism (beam-length residual {c:.3e} m): {what}; {}",
            self.label,
            changes.join(", ")
        )))
    }

    fn advance(
        &mut self,
        x: &mut [Real],
        u: &[Real],
        observe: &mut dyn FnMut(Real, &[Real]),
    ) -> Result<(), PlantError> {
        self.hold(x, Input::Held(u), observe)
    }

    fn prepare_profiles(&mut self, _rates: &[Real]) -> bool {
        true
    }

    /// The force evaluated at every stage time, integrated piece by piece between the
    /// profile's kinks (the right-hand side is smooth on each).
    fn advance_profile(
        &mut self,
        x: &mut [Real],
        input: &InputProfile,
        observe: &mut dyn FnMut(Real, &[Real]),
    ) -> Result<(), PlantError> {
        self.hold(x, Input::Profile(input), observe)
    }
}

/// The input of a hold: held, or a function of time.
#[derive(Clone, Copy)]
enum Input<'a> {
    Held(&'a [Real]),
    Profile(&'a InputProfile),
}

impl MultibodyPlant {
    fn hold(
        &mut self,
        x: &mut [Real],
        input: Input<'_>,
        observe: &mut dyn FnMut(Real, &[Real]),
    ) -> Result<(), PlantError> {
        let model = &self.model;
        let ubuf = &mut self.u;
        let (ball, half) = (self.ball, self.half_length);
        let dense = &mut self.dense;
        let work = &mut self.work;
        let (mut rhs_bufs, mut proj_buf) = match &mut self.reorder {
            Some((a, b, c)) => (Some((a, b)), Some(c)),
            None => (None, None),
        };
        let mut failure = None;
        let mut singular = None;
        self.ode.restart();
        let (t0, wind) = (self.holds as Real * self.ts, &mut self.wind);
        let knot = wind.as_ref().and_then(|(w, _)| w.knot_step());
        self.holds += 1;
        let mut f = |t: Real, y: &[Real], dy: &mut [Real]| {
            let u = match input {
                Input::Held(u) => u,
                Input::Profile(p) => {
                    p.at(t, ubuf);
                    &ubuf[..]
                }
            };
            let u = match wind {
                Some((field, ext)) => {
                    crate::air::wind::with_wind(field, t0 + t, u, ext);
                    &ext[..]
                }
                None => u,
            };
            let done = match &mut rhs_bufs {
                Some((ym, dym)) => {
                    model.from_extended(y, ym);
                    let r = model.derivative_in(ym, u, dym, work);
                    model.to_extended(dym, dy);
                    r
                }
                None => model.derivative_in(y, u, dy, work),
            };
            match done {
                Ok(()) => true,
                Err(e) => {
                    singular = Some(e);
                    false
                }
            }
        };
        let mut accepted = |t: Real, y: &mut [Real], ode: &Dopri5| {
            // After a failed projection no state of this hold is one the plant accepts.
            if failure.is_some() {
                return;
            }
            let (t0, t1) = ode.last_step();
            ode.dense(t0, dense);
            let start = dense[ball].abs();
            if start <= half && y[ball].abs() > half {
                // Bisection on the continuous extension for |x(t)| = L.
                let (mut lo, mut hi) = (t0, t1);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    ode.dense(mid, dense);
                    if dense[ball].abs() > half {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                }
                ode.dense(hi, dense);
                observe(hi, dense);
            }
            let projected = match proj_buf.as_deref_mut() {
                Some(ym) => {
                    model.from_extended(y, ym);
                    let r = model.project(ym);
                    model.to_extended(ym, y);
                    r
                }
                None => model.project(y),
            };
            match projected {
                Ok(_) => observe(t, y),
                Err(e) => failure = Some(e.to_string()),
            }
        };
        let kinks = match input {
            Input::Held(_) => &[][..],
            Input::Profile(p) => p.kinks(),
        };
        let mut run = Ok(0);
        let mut from = 0.0;
        let ts = self.ts;
        // Steps end at the profile's kinks and at the turbulence's knots (hold time
        // `i dt - t0`), where the right-hand side is not smooth; merged without allocating.
        let mut next_knot = knot.map(|dt| (((t0 / dt).floor() + 1.0), dt));
        let mut kinks = kinks.iter().copied().peekable();
        loop {
            if run.is_err() {
                break;
            }
            let knot_at = next_knot.map_or(Real::INFINITY, |(i, dt)| i * dt - t0);
            let kink_at = kinks.peek().copied().unwrap_or(Real::INFINITY);
            let to = knot_at.min(kink_at);
            let to = if to < ts - 1e-12 { to } else { ts };
            if to == knot_at {
                next_knot = next_knot.map(|(i, dt)| (i + 1.0, dt));
            }
            if to == kink_at {
                kinks.next();
            }
            // A knot within 1e-9 s of the last end (rounding of `i dt - t0`) is that end.
            if to > from && (to >= ts || to > from + 1e-9) {
                run = self.ode.integrate(&mut f, from, to, x, &mut accepted);
                from = to;
            }
            if to >= ts {
                break;
            }
        }
        if let Some(e) = failure {
            // The cause: every later state of the hold came from an unprojected one.
            return Err(PlantError::Inconsistent(e));
        }
        match (run, singular) {
            // A trial stage the model could not evaluate was retried shorter by the
            // integrator: only a failure that ended the hold is the model's.
            (Err(crate::ode::OdeError::Rhs(_)), Some(e)) => Err(PlantError::Model(e)),
            (Err(e), _) => Err(PlantError::Integration(e.to_string())),
            (Ok(_), _) => Ok(()),
        }
    }
}
