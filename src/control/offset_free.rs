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
//! `H` has as many rows as there are inputs (two drones: the ball's position and the mean
//! altitude), so the target is unique. Allocates nothing per step.

use super::{
    Controller, InputBounds, Mpc, Reference, SteadyState, StepInfo, StepParams, StepStatus,
};
use crate::estimate::{DisturbanceModel, OffsetFreeEstimator};
use crate::lti::DiscreteSs;
use crate::Real;
use nalgebra::DMatrix;

/// The offset-free MPC (module documentation).
#[derive(Debug, Clone)]
pub struct OffsetFreeMpc {
    label: String,
    mpc: Mpc,
    estimator: OffsetFreeEstimator,
    target: SteadyState,
    bounds: InputBounds,
    c: DMatrix<Real>,
    h: DMatrix<Real>,
    y: Vec<Real>,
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
    /// (`n_u x n_x`) and the lift `bounds` the input `u = u_s + du` is clipped to.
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
        let plant = model.plant();
        let (n, m, nd) = (plant.n_states(), plant.n_inputs(), model.n_disturbances());
        if bounds.lower.len() != m || bounds.upper.len() != m {
            return Err(super::MpcError::Invalid {
                key: "bounds".into(),
                value: format!("{} lower, {} upper", bounds.lower.len(), bounds.upper.len()),
                allowed: format!("{m} each (one per input)"),
            });
        }
        if h.shape() != (m, n) || c.ncols() != n {
            return Err(super::MpcError::Invalid {
                key: "outputs".into(),
                value: format!("H {:?}, C {:?}", h.shape(), c.shape()),
                allowed: format!("H {m}x{n} (one controlled output per input), C p x {n}"),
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
        let mut ct = DMatrix::zeros(m + nd, n);
        ct.view_mut((0, 0), (m, n)).copy_from(&h);
        let mut dt = DMatrix::zeros(m + nd, m + nd);
        dt.view_mut((m, m), (nd, nd)).fill_with_identity();
        let target = SteadyState::new(&sys, &ct, &dt)?;
        Ok(OffsetFreeMpc {
            label: label.into(),
            mpc,
            estimator,
            target,
            bounds,
            y: vec![0.0; c.nrows()],
            c,
            h,
            r: vec![0.0; m + nd],
            xs: vec![0.0; n],
            us: vec![0.0; m + nd],
            u_prev: vec![0.0; m],
            x_hat: vec![0.0; n],
            zero_x: vec![0.0; n],
            zero_u: vec![0.0; m],
            du_prev: vec![0.0; m],
        })
    }

    /// The estimator (its `x_hat`, `d_hat`).
    pub fn estimator(&self) -> &OffsetFreeEstimator {
        &self.estimator
    }

    /// The last target state `x_s`.
    pub fn target_state(&self) -> &[Real] {
        &self.xs
    }

    /// The last target input `u_s`.
    pub fn target_input(&self) -> &[Real] {
        &self.us[..self.h.nrows()]
    }

    /// The step from the measurements `y` themselves (the rows of `C`, as a loop with real
    /// sensors has them) instead of the state; [`Controller::step`] is this step with
    /// `y = C x`.
    ///
    /// # Panics
    /// If `y` does not have one entry per row of `C`.
    pub fn step_measured(&mut self, y: &[Real], x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        self.y.copy_from_slice(y);
        self.step_from_y(x_ref, u)
    }

    /// Steps 1 to 4 of the module documentation from the measurements in `self.y`.
    fn step_from_y(&mut self, x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        let n = self.c.ncols();
        self.estimator.filter_mut().update(&self.y);
        let m = self.h.nrows();
        for i in 0..m {
            self.r[i] = (0..n).map(|j| self.h[(i, j)] * x_ref[j]).sum();
        }
        self.r[m..].copy_from_slice(self.estimator.disturbance());
        self.x_hat.copy_from_slice(self.estimator.state());
        let bad = |u: &mut [Real]| {
            u.fill(0.0);
            StepInfo {
                status: StepStatus::BadInput,
                ..StepInfo::static_law(false)
            }
        };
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
        self.estimator.filter_mut().predict(u);
        self.u_prev.copy_from_slice(u);
        info
    }
}

impl Controller for OffsetFreeMpc {
    fn label(&self) -> &str {
        &self.label
    }

    fn reset(&mut self) {
        self.mpc.reset();
        // The estimate back to zero (a reset is not a control step: it may allocate).
        let zeros = vec![0.0; self.estimator.filter().state().len()];
        self.estimator.filter_mut().set_state(&zeros);
        self.x_hat.fill(0.0);
        self.u_prev.fill(0.0);
    }

    /// The step of the module documentation; `x` is read only through `C`. A target that
    /// does not exist or an MPC error returns hover (`U = 0`) with
    /// [`StepStatus::BadInput`].
    fn step(&mut self, x: &[Real], x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        let (p, n) = (self.c.nrows(), self.c.ncols());
        for i in 0..p {
            self.y[i] = (0..n).map(|j| self.c[(i, j)] * x[j]).sum();
        }
        self.step_from_y(x_ref, u)
    }
}
