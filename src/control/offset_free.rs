//! Offset-free MPC: the MPC fed by the disturbance-augmented Kalman filter
//! ([`crate::estimate::OffsetFreeEstimator`]), its steady-state target recomputed from the
//! estimated disturbance every step.
//!
//! Each step, from the measurements `y = C x` of the state the simulator gives:
//!
//! 1. the filter's update with `y`, giving `x_hat`, `d_hat`;
//! 2. the target `(x_s, u_s)` for the controlled outputs `r = H x_ref` by colift's
//!    [`SteadyState`] on the system with the disturbance as an extra input,
//!    ```text
//!    [ A - I  B  B_d ] [ x_s ]   [ 0     ]
//!    [ H      0  0   ] [ u_s ] = [ r     ]
//!    [ 0      0  I   ] [ d_s ]   [ d_hat ]
//!    ```
//!    (so `d_s = d_hat` and `x_s = A x_s + B u_s + B_d d_hat`, `H x_s = r`);
//! 3. the MPC's step on the deviations `dx = x_hat - x_s`, `du = u - u_s` toward zero
//!    ([`Reference::State`]), `u = u_s + du`: since `x_s = A x_s + B u_s + B_d d_hat`, the
//!    deviations obey the MPC's own model `dx+ = A dx + B du` exactly, so its predictions
//!    carry the estimated disturbance. The MPC's input bounds then bound `du`, not `u`: its
//!    input-bound rows are constants of the condensed QP (the input reference `U_ref` enters
//!    only the cost) and [`Mpc`] has no step-time bound update, so they cannot be shifted
//!    by `-u_s` without allocation; `u = u_s + du` is therefore clipped to the lift bounds
//!    given to [`OffsetFreeMpc::new`] (a safeguard: the plan is then not the constrained
//!    optimum). Its ball bound bounds `x - x_s`, which is `x` when the ball's reference is
//!    0;
//! 4. the filter's prediction with the input returned (after the clip: what is applied).
//!
//! The MPC with `(x_s, u_s)` as its reference on the nominal model `x+ = A x + B u` is not
//! used: the load and ball forces are not in the range of `B`, so `x_s` is not a steady
//! state of that model and the MPC's fixed point would not be `x_s` (no offset-freeness);
//! the deviation form is the augmented model's prediction (Maeder, Borrelli and Morari
//! 2009) without a second copy of the MPC.
//!
//! `H` has at most as many rows as there are inputs (two drones: the ball's position and the
//! mean altitude, and the target is unique; with fewer rows than inputs, more drones,
//! [`SteadyState`]'s least-norm solution picks the lifts). Allocates nothing per step.
//!
//! Two sources of `(x_hat, d_hat)`: its own steady-state filter on `y = C x`
//! ([`OffsetFreeMpc::new`]: steps 1 and 4 here), or the loop's estimator
//! ([`OffsetFreeMpc::reading_the_loop`]: the simulator's [`crate::estimate::OffsetFreeKalman`]
//! on the sensors' real readings, multi-rate, lost and late, gives `d_hat` through
//! [`Controller::read_disturbance`] and `x_hat` as the `x` of [`Controller::step`], and
//! predicts with the input returned).

use super::{
    Controller, InputBounds, Mpc, Reference, SteadyState, StepInfo, StepParams, StepStatus,
};
use crate::estimate::{DisturbanceModel, OffsetFreeEstimator};
use crate::lti::DiscreteSs;
use crate::Real;
use nalgebra::DMatrix;

/// Where the controller's `x_hat`, `d_hat` come from.
#[derive(Debug, Clone)]
enum Source {
    /// Its own steady-state filter on `y = C x`.
    Own {
        estimator: OffsetFreeEstimator,
        c: DMatrix<Real>,
        y: Vec<Real>,
    },
    /// The loop's estimator; `fresh` when `d_hat` was given for the coming step.
    Loop { fresh: bool },
}

/// The offset-free MPC (module documentation).
#[derive(Debug, Clone)]
pub struct OffsetFreeMpc {
    label: String,
    mpc: Mpc,
    source: Source,
    target: SteadyState,
    bounds: InputBounds,
    h: DMatrix<Real>,
    n: usize,
    d_hat: Vec<Real>,
    r: Vec<Real>,
    xs: Vec<Real>,
    us: Vec<Real>,
    u_prev: Vec<Real>,
    x_hat: Vec<Real>,
    zero_x: Vec<Real>,
    zero_u: Vec<Real>,
    du_prev: Vec<Real>,
}

impl OffsetFreeMpc {
    /// The controller of `mpc` (built on `model`'s plant; its input bounds bound `du`),
    /// `estimator` (on `model` with measurement matrix `c`), controlled outputs `h`
    /// (`p x n_x`, `1 <= p <= n_u`) and the lift `bounds` the input `u = u_s + du` is clipped to.
    ///
    /// # Errors
    /// [`super::MpcError::Invalid`] for sizes that do not fit or a target map that cannot be
    /// formed.
    pub fn new(
        label: impl Into<String>,
        mpc: Mpc,
        bounds: InputBounds,
        model: &DisturbanceModel,
        estimator: OffsetFreeEstimator,
        c: DMatrix<Real>,
        h: DMatrix<Real>,
    ) -> Result<Self, super::MpcError> {
        let n = model.plant().n_states();
        if c.ncols() != n {
            return Err(super::MpcError::Invalid {
                key: "outputs".into(),
                value: format!("C {:?}", c.shape()),
                allowed: format!("C p x {n}"),
            });
        }
        let y = vec![0.0; c.nrows()];
        Self::build(
            label.into(),
            mpc,
            bounds,
            model,
            h,
            Source::Own { estimator, c, y },
        )
    }

    /// The controller of [`OffsetFreeMpc::new`] reading the loop's estimate instead of
    /// filtering itself: `x` of [`Controller::step`] is `x_hat` and `d_hat` (one entry per
    /// disturbance of `model`) is given before every step by [`Controller::read_disturbance`]
    /// (the simulator does so for an estimator with disturbances,
    /// [`crate::estimate::OffsetFreeKalman`]); a step without it returns hover with
    /// [`StepStatus::BadInput`]. The loop's estimator predicts with the input returned.
    ///
    /// # Errors
    /// As [`OffsetFreeMpc::new`].
    pub fn reading_the_loop(
        label: impl Into<String>,
        mpc: Mpc,
        bounds: InputBounds,
        model: &DisturbanceModel,
        h: DMatrix<Real>,
    ) -> Result<Self, super::MpcError> {
        Self::build(
            label.into(),
            mpc,
            bounds,
            model,
            h,
            Source::Loop { fresh: false },
        )
    }

    fn build(
        label: String,
        mpc: Mpc,
        bounds: InputBounds,
        model: &DisturbanceModel,
        h: DMatrix<Real>,
        source: Source,
    ) -> Result<Self, super::MpcError> {
        let plant = model.plant();
        let (n, m, nd) = (plant.n_states(), plant.n_inputs(), model.n_disturbances());
        if bounds.lower.len() != m || bounds.upper.len() != m {
            return Err(super::MpcError::Invalid {
                key: "bounds".into(),
                value: format!("{} lower, {} upper", bounds.lower.len(), bounds.upper.len()),
                allowed: format!("{m} each (one per input)"),
            });
        }
        if h.ncols() != n || h.nrows() == 0 || h.nrows() > m {
            return Err(super::MpcError::Invalid {
                key: "outputs".into(),
                value: format!("H {:?}", h.shape()),
                allowed: format!("H p x {n} with 1 <= p <= {m} (at most one output per input)"),
            });
        }
        let mut b = DMatrix::zeros(n, m + nd);
        b.view_mut((0, 0), (n, m)).copy_from(&plant.b);
        b.view_mut((0, m), (n, nd)).copy_from(model.b_d());
        let sys = DiscreteSs::new(plant.a.clone(), b, plant.ts).map_err(|e| {
            super::MpcError::Invalid {
                key: "model".into(),
                value: e.to_string(),
                allowed: "a valid discrete model".into(),
            }
        })?;
        let p = h.nrows();
        let mut ct = DMatrix::zeros(p + nd, n);
        ct.view_mut((0, 0), (p, n)).copy_from(&h);
        let mut dt = DMatrix::zeros(p + nd, m + nd);
        dt.view_mut((p, m), (nd, nd)).fill_with_identity();
        let target = SteadyState::new(&sys, &ct, &dt)?;
        Ok(OffsetFreeMpc {
            label,
            mpc,
            source,
            target,
            bounds,
            h,
            n,
            d_hat: vec![0.0; nd],
            r: vec![0.0; p + nd],
            xs: vec![0.0; n],
            us: vec![0.0; m + nd],
            u_prev: vec![0.0; m],
            x_hat: vec![0.0; n],
            zero_x: vec![0.0; n],
            zero_u: vec![0.0; m],
            du_prev: vec![0.0; m],
        })
    }

    /// Its own filter (its `x_hat`, `d_hat`); `None` when it reads the loop's estimate
    /// ([`OffsetFreeMpc::reading_the_loop`]).
    pub fn estimator(&self) -> Option<&OffsetFreeEstimator> {
        match &self.source {
            Source::Own { estimator, .. } => Some(estimator),
            Source::Loop { .. } => None,
        }
    }

    /// The disturbance estimate `d_hat` the last step's target was computed from.
    pub fn disturbance(&self) -> &[Real] {
        &self.d_hat
    }

    /// The last target state `x_s`.
    pub fn target_state(&self) -> &[Real] {
        &self.xs
    }

    /// The last target input `u_s`.
    pub fn target_input(&self) -> &[Real] {
        &self.us[..self.u_prev.len()]
    }

    /// The step from the measurements `y` themselves (the rows of `C`, as a loop with real
    /// sensors has them) instead of the state; [`Controller::step`] is this step with
    /// `y = C x`. A controller reading the loop's estimate takes `y` as `x_hat`.
    ///
    /// # Panics
    /// If `y` does not have one entry per row of `C` (per state when reading the loop).
    pub fn step_measured(&mut self, y: &[Real], x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        match &mut self.source {
            Source::Own { y: own, .. } => {
                own.copy_from_slice(y);
                self.step_own(x_ref, u)
            }
            Source::Loop { .. } => self.step_loop(y, x_ref, u),
        }
    }

    /// Steps 1 to 4 of the module documentation from the measurements of its own filter.
    fn step_own(&mut self, x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        let Source::Own { estimator, y, .. } = &mut self.source else {
            unreachable!("called for its own filter");
        };
        estimator.filter_mut().update(y);
        self.x_hat.copy_from_slice(estimator.state());
        self.d_hat.copy_from_slice(estimator.disturbance());
        let info = self.step_from_estimate(x_ref, u);
        if let Source::Own { estimator, .. } = &mut self.source {
            estimator.filter_mut().predict(u);
        }
        info
    }

    /// Steps 2 and 3 from the loop's `x_hat` and the `d_hat` it gave.
    fn step_loop(&mut self, x_hat: &[Real], x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        let Source::Loop { fresh } = &mut self.source else {
            unreachable!("called for the loop's estimate");
        };
        if !std::mem::replace(fresh, false) || x_hat.len() != self.n {
            return bad(u);
        }
        self.x_hat.copy_from_slice(x_hat);
        self.step_from_estimate(x_ref, u)
    }

    /// Steps 2 and 3 from `self.x_hat`, `self.d_hat`: the target, the MPC on the deviations,
    /// `u = u_s + du` clipped.
    fn step_from_estimate(&mut self, x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        let (n, p, m) = (self.n, self.h.nrows(), self.u_prev.len());
        for i in 0..p {
            self.r[i] = (0..n).map(|j| self.h[(i, j)] * x_ref[j]).sum();
        }
        self.r[p..].copy_from_slice(&self.d_hat);
        if self
            .target
            .target(&self.r, &mut self.xs, &mut self.us)
            .is_err()
        {
            return bad(u);
        }
        for i in 0..n {
            self.x_hat[i] -= self.xs[i];
        }
        for i in 0..m {
            self.du_prev[i] = self.u_prev[i] - self.us[i];
        }
        let params = StepParams {
            x: &self.x_hat,
            reference: Reference::State {
                x: &self.zero_x,
                u: Some(&self.zero_u),
            },
            u_prev: &self.du_prev,
        };
        let info = match self.mpc.step_with(&params, u) {
            Ok(info) => info,
            Err(_) => return bad(u),
        };
        for i in 0..m {
            u[i] += self.us[i];
        }
        self.bounds.clip(u);
        self.u_prev.copy_from_slice(u);
        info
    }
}

/// Hover (`U = 0`) with [`StepStatus::BadInput`].
fn bad(u: &mut [Real]) -> StepInfo {
    u.fill(0.0);
    StepInfo {
        status: StepStatus::BadInput,
        ..StepInfo::static_law(false)
    }
}

impl Controller for OffsetFreeMpc {
    fn label(&self) -> &str {
        &self.label
    }

    fn reset(&mut self) {
        self.mpc.reset();
        match &mut self.source {
            Source::Own { estimator, .. } => {
                // The estimate back to zero (a reset is not a control step: it may allocate).
                let zeros = vec![0.0; estimator.filter().state().len()];
                estimator.filter_mut().set_state(&zeros);
            }
            Source::Loop { fresh } => *fresh = false,
        }
        self.d_hat.fill(0.0);
        self.x_hat.fill(0.0);
        self.u_prev.fill(0.0);
    }

    /// The step of the module documentation. With its own filter `x` is read only through
    /// `C`; reading the loop, `x` is the loop's `x_hat`. A target that does not exist, an
    /// MPC error or (reading the loop) no `d_hat` given since the last step returns hover
    /// (`U = 0`) with [`StepStatus::BadInput`].
    fn step(&mut self, x: &[Real], x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        match &mut self.source {
            Source::Own { c, y, .. } => {
                let (p, n) = (c.nrows(), c.ncols());
                for i in 0..p {
                    y[i] = (0..n).map(|j| c[(i, j)] * x[j]).sum();
                }
                self.step_own(x_ref, u)
            }
            Source::Loop { .. } => self.step_loop(x, x_ref, u),
        }
    }

    /// Reading the loop: keeps `d_hat` for the coming step (ignored with its own filter, or
    /// when it does not have one entry per disturbance: the step is then refused).
    fn read_disturbance(&mut self, d_hat: &[Real]) {
        if let Source::Loop { fresh } = &mut self.source {
            *fresh = d_hat.len() == self.d_hat.len();
            if *fresh {
                self.d_hat.copy_from_slice(d_hat);
            }
        }
    }
}
