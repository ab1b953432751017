//! The condensed QP as data, and its KKT residuals (for tests, oracles and benchmarks).

use crate::Real;
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// A condensed QP in the form the solver sees (for tests, oracles and benchmarks).
#[derive(Debug, Clone)]
pub struct CondensedQp {
    /// Hessian of `1/2 z'Hz`.
    pub h: DMatrix<Real>,
    /// Linear term.
    pub f: DVector<Real>,
    /// Constraint rows `G z <= hvec`.
    pub g: DMatrix<Real>,
    /// Right-hand sides.
    pub hvec: DVector<Real>,
    /// L1 weight of each row (`INFINITY`: hard).
    pub row_weight: Vec<Real>,
    /// Constant making the objective equal the MPC cost (`e_k' Q e_k` terms of `p`).
    pub constant: Real,
    /// Number of inputs per step (`z` starts with `v_0..v_{N-1}`, `nu` each).
    pub nu: usize,
}

impl CondensedQp {
    /// The same problem through the QP's primal front door (rows `G z <= h`, soft rows with
    /// their L1 weight, hard rows hard), e.g. to save a step's QP with
    /// [`crate::qp::QpFile::from_problem`] and replay it as a regression test.
    pub fn to_problem(
        &self,
        settings: crate::qp::QpSettings,
    ) -> Result<crate::qp::QpProblem, crate::qp::QpError> {
        let softness = self
            .row_weight
            .iter()
            .map(|&w| {
                if w.is_finite() {
                    crate::qp::RowSoftness::Soft {
                        l1: w,
                        quadratic: 0.0,
                    }
                } else {
                    crate::qp::RowSoftness::Hard
                }
            })
            .collect();
        crate::qp::QpProblem::new(
            self.h.clone(),
            self.f.clone(),
            self.g.clone(),
            vec![Real::NEG_INFINITY; self.g.nrows()],
            self.hvec.as_slice().to_vec(),
            softness,
            settings,
        )
    }

    /// The MPC cost at `z`: `1/2 z'Hz + f'z + sum_i w_i max(0, G_i z - h_i) + constant`.
    pub fn objective(&self, z: &DVector<Real>) -> Real {
        let viol = &self.g * z - &self.hvec;
        let penalty: Real = viol
            .iter()
            .zip(&self.row_weight)
            .filter(|(_, w)| w.is_finite())
            .map(|(v, w)| w * v.max(0.0))
            .sum();
        0.5 * z.dot(&(&self.h * z)) + self.f.dot(z) + penalty + self.constant
    }
}

/// Residuals of the KKT conditions of a condensed QP at `(z, lambda)`, each relative to
/// the scale of the terms it balances.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Kkt {
    /// `||H z + f + G' lambda||_inf / (1 + ||H z||_inf + ||f||_inf + ||G' lambda||_inf)`.
    pub stationarity: Real,
    /// Largest violation of a hard row, over `1 + ||h||_inf`.
    pub primal: Real,
    /// Largest distance of a multiplier outside `[0, w_i]`, over `1 + max w`.
    pub dual: Real,
    /// Largest `lambda_i max(0, slack_i)` or `(w_i - lambda_i) max(0, -slack_i)`, over
    /// `(1 + ||lambda||_inf)(1 + ||h||_inf)`.
    pub complementarity: Real,
}

impl Kkt {
    /// The largest of the four residuals.
    pub fn max(&self) -> Real {
        self.stationarity
            .max(self.primal)
            .max(self.dual)
            .max(self.complementarity)
    }
}

impl CondensedQp {
    /// KKT residuals at `(z, lambda)`: the certificate of an optimal solve.
    pub fn kkt(&self, z: &DVector<Real>, lambda: &DVector<Real>) -> Kkt {
        let hz = &self.h * z;
        let gl = self.g.transpose() * lambda;
        let stat = (&hz + &self.f + &gl).amax() / (1.0 + hz.amax() + self.f.amax() + gl.amax());
        let slack = &self.hvec - &self.g * z;
        let hscale = 1.0 + self.hvec.amax();
        let wmax = self
            .row_weight
            .iter()
            .copied()
            .filter(|w| w.is_finite())
            .fold(0.0, Real::max);
        let (mut primal, mut dual, mut comp): (Real, Real, Real) = (0.0, 0.0, 0.0);
        for i in 0..lambda.len() {
            let (l, w, s) = (lambda[i], self.row_weight[i], slack[i]);
            if !w.is_finite() {
                primal = primal.max(-s);
            }
            dual = dual.max(-l).max(l - w);
            comp = comp.max(l * s.max(0.0));
            if w.is_finite() {
                comp = comp.max((w - l) * (-s).max(0.0));
            }
        }
        Kkt {
            stationarity: stat,
            primal: primal.max(0.0) / hscale,
            dual: dual.max(0.0) / (1.0 + wmax),
            complementarity: comp / ((1.0 + lambda.amax()) * hscale),
        }
    }
}
