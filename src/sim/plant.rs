//! Plants: what advances the state over one hold of the input.

use crate::lti::{c2d, ContinuousSs, LtiError};
use crate::Real;
use nalgebra::DMatrix;

/// A system driven by a held input.
pub trait Plant {
    /// Short label for tables and files.
    fn label(&self) -> &str;
    /// Number of inputs.
    fn n_inputs(&self) -> usize;
    /// Advances `x` over one hold with input `u`, calling `observe(tau, x)` after every
    /// internal sub-step (`tau` the time since the start of the hold; the last call is at
    /// the end of the hold).
    fn advance(&mut self, x: &mut [Real], u: &[Real], observe: &mut dyn FnMut(Real, &[Real]));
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

    fn advance(&mut self, x: &mut [Real], u: &[Real], observe: &mut dyn FnMut(Real, &[Real])) {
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
    }
}
