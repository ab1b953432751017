//! The MPC of [`MpcSettings`] solved on its sparse, stage-wise form by the Riccati
//! interior-point method [`crate::qp::riccati::RiccatiIpm`] instead of the dense condensed
//! QP: the same problem (the module [`super`]'s cost with `Q`, `R`, the terminal weight,
//! hard input bounds, state bounds hard or soft with one slack per bound and predicted
//! step costing `w s + rho s^2`, a hard bound as an L1 row of weight [`HARD_PENALTY`]),
//! the same references (a state reference with the input reference, or an output
//! reference through its [`SteadyState`] target), hence the same optimal inputs; its cost
//! per step grows linearly with the horizon instead of the dense set-up's cube.
//!
//! Not supported (the dense [`super::Mpc`] has them): input-rate weights and bounds, and
//! output bounds; [`SparseMpc::new`] takes [`MpcSettings`], which have none.

use super::{
    check_len, resolve_reference, MpcError, MpcSettings, Softness, SteadyState, StepParams,
    Terminal, HARD_PENALTY,
};
use crate::control::{dare, Controller, InputBounds, StepInfo, StepStatus};
use crate::lti::DiscreteSs;
use crate::qp::riccati::{RiccatiInfo, RiccatiIpm, RiccatiSettings, StageBound, StageProblem};
use crate::qp::QpStatus;
use crate::Real;
use nalgebra::{DMatrix, DVector};

/// The sparse MPC controller (see the module docs).
#[derive(Debug, Clone)]
pub struct SparseMpc {
    label: String,
    nx: usize,
    nu: usize,
    ipm: RiccatiIpm,
    bounds: InputBounds,
    state_bounds: Vec<StageBound>,
    u_ref: Vec<Real>,
    target: Option<SteadyState>,
    xr: Vec<Real>,
    ur: Vec<Real>,
    warm: bool,
    last: Option<RiccatiInfo>,
}

impl SparseMpc {
    /// The MPC of `settings` on `sys` with hard input `bounds`, solved by the Riccati IPM
    /// with `ipm` settings.
    ///
    /// # Errors
    /// Those of [`MpcSettings::validate`]; [`MpcError::Terminal`] if the Riccati terminal
    /// weight cannot be computed; [`MpcError::Invalid`] naming `input_bounds` or `ipm` for
    /// data the solver refuses.
    pub fn new(
        label: impl Into<String>,
        sys: &DiscreteSs,
        bounds: &InputBounds,
        settings: &MpcSettings,
        ipm: RiccatiSettings,
    ) -> Result<Self, MpcError> {
        let (nx, nu) = (sys.n_states(), sys.n_inputs());
        settings.validate(nx, nu)?;
        let diag = |v: &[Real]| DMatrix::from_diagonal(&DVector::from_column_slice(v));
        let (q, r) = (diag(&settings.q), diag(&settings.r));
        let qn = match settings.terminal {
            Terminal::None => q.clone(),
            Terminal::Riccati => dare(sys, &q, &r)?.p,
        };
        let state_bounds: Vec<StageBound> = settings
            .state_bounds
            .iter()
            .map(|b| {
                let (l1, quadratic, hard) = match b.softness {
                    Softness::Hard => (HARD_PENALTY, 0.0, true),
                    Softness::Soft { l1, quadratic } => (l1, quadratic, false),
                };
                StageBound {
                    index: b.index,
                    lower: b.lower,
                    upper: b.upper,
                    l1,
                    quadratic,
                    hard,
                }
            })
            .collect();
        let problem = StageProblem {
            a: sys.a.clone(),
            b: sys.b.clone(),
            q,
            qn: (&qn + qn.transpose()) * 0.5,
            r,
            horizon: settings.horizon,
            u_lower: bounds.lower.clone(),
            u_upper: bounds.upper.clone(),
            bounds: state_bounds.clone(),
        };
        let ipm = RiccatiIpm::new(&problem, ipm).map_err(|e| MpcError::Invalid {
            key: if e.key.starts_with('u') {
                "input_bounds".into()
            } else {
                e.key.clone()
            },
            value: e.value,
            allowed: e.allowed,
        })?;
        Ok(SparseMpc {
            label: label.into(),
            nx,
            nu,
            ipm,
            bounds: bounds.clone(),
            state_bounds,
            u_ref: vec![0.0; nu],
            target: None,
            xr: vec![0.0; nx],
            ur: vec![0.0; nu],
            warm: false,
            last: None,
        })
    }

    /// Outputs `Y = C X + D U` for output references (the steady-state target of
    /// [`SteadyState`], as the dense MPC's [`super::MpcBuilder::outputs`]).
    ///
    /// # Errors
    /// Those of [`SteadyState::new`].
    pub fn with_outputs(
        mut self,
        sys: &DiscreteSs,
        c: &DMatrix<Real>,
        d: &DMatrix<Real>,
    ) -> Result<Self, MpcError> {
        self.target = Some(SteadyState::new(sys, c, d)?);
        Ok(self)
    }

    /// The input reference used when a step gives none (default `0`).
    ///
    /// # Errors
    /// [`MpcError::Invalid`] naming `input_reference` for a wrong length or a non-finite entry.
    pub fn with_input_reference(mut self, u_ref: Vec<Real>) -> Result<Self, MpcError> {
        if u_ref.len() != self.nu || u_ref.iter().any(|v| !v.is_finite()) {
            return Err(MpcError::Invalid {
                key: "input_reference".into(),
                value: format!("{u_ref:?}"),
                allowed: format!("{} finite numbers", self.nu),
            });
        }
        self.u_ref = u_ref;
        Ok(self)
    }

    /// The solver (its plan `inputs()`, `states()`, `slacks()` of the last step).
    pub fn solver(&self) -> &RiccatiIpm {
        &self.ipm
    }

    /// The solver, mutable (for its settings such as [`RiccatiIpm::set_avx2`]).
    pub fn solver_mut(&mut self) -> &mut RiccatiIpm {
        &mut self.ipm
    }

    /// What the solver reported at the last step.
    pub fn last_info(&self) -> Option<RiccatiInfo> {
        self.last
    }

    /// Horizon `N`.
    pub fn horizon(&self) -> usize {
        self.ipm.horizon()
    }

    /// One step for general parameters (`u_prev` is not used: no rate terms). Allocates
    /// nothing.
    ///
    /// # Errors
    /// [`MpcError::Invalid`] naming `x`, `reference` or `u` for a wrong length, or
    /// `reference` for an output reference without outputs; [`MpcError::NoTarget`] if no
    /// steady state reaches the output reference (then `u` is left unchanged).
    pub fn step_with(
        &mut self,
        params: &StepParams<'_>,
        u: &mut [Real],
    ) -> Result<StepInfo, MpcError> {
        check_len("x", params.x.len(), self.nx)?;
        check_len("u", u.len(), self.nu)?;
        resolve_reference(
            &params.reference,
            self.target.as_ref(),
            &self.u_ref,
            &mut self.xr,
            &mut self.ur,
        )?;
        Ok(self.solve_step(params.x, u))
    }

    fn solve_step(&mut self, x: &[Real], u: &mut [Real]) -> StepInfo {
        let mut info = StepInfo {
            status: StepStatus::Solved,
            iterations: 0,
            saturated: false,
            predicted_violation: 0.0,
            current_violation: 0.0,
            hard_feasible: None,
        };
        for b in &self.state_bounds {
            info.current_violation = info
                .current_violation
                .max(x[b.index] - b.upper)
                .max(b.lower - x[b.index]);
        }
        if x.iter()
            .chain(&self.xr)
            .chain(&self.ur)
            .any(|v| !v.is_finite())
        {
            u.fill(0.0);
            self.bounds.clip(u);
            info.status = StepStatus::BadInput;
            info.current_violation = 0.0;
            self.warm = false;
            return info;
        }
        let r = self.ipm.solve(x, &self.xr, &self.ur, self.warm);
        self.last = Some(r);
        info.iterations = r.iterations;
        u.copy_from_slice(&self.ipm.inputs()[..self.nu]);
        info.status = match r.status {
            QpStatus::Solved => StepStatus::Solved,
            QpStatus::MaxIterations => StepStatus::MaxIterations,
            QpStatus::Infeasible => StepStatus::Infeasible,
            QpStatus::NumericalError => StepStatus::NumericalError,
        };
        if info.status != StepStatus::Solved {
            if u.iter().any(|v| !v.is_finite()) {
                u.fill(0.0);
            }
            self.bounds.clip(u);
            self.warm = false;
            return info;
        }
        // The interior point is inside the box to the tolerance: clip the round-off.
        self.bounds.clip(u);
        self.warm = true;
        info.predicted_violation = self.ipm.bound_violation(false).max(0.0);
        if info.predicted_violation <= 1e-9 {
            info.hard_feasible = Some(true);
        }
        info
    }
}

impl Controller for SparseMpc {
    fn label(&self) -> &str {
        &self.label
    }

    fn reset(&mut self) {
        self.warm = false;
    }

    /// The step for state reference `x_ref` and the input reference. Documented fallback
    /// as the dense MPC's: when the solve does not end `Solved`, the first input of the last
    /// iterate clipped to the bounds (hover, clipped, if not finite), and a cold next step.
    ///
    /// # Panics
    /// If `x` or `x_ref` is not `nx` long or `u` not `nu` long.
    fn step(&mut self, x: &[Real], x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        assert!(x.len() == self.nx && x_ref.len() == self.nx && u.len() == self.nu);
        self.xr.copy_from_slice(x_ref);
        self.ur.copy_from_slice(&self.u_ref);
        self.solve_step(x, u)
    }
}
