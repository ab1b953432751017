//! Dormand-Prince 5(4): an adaptive explicit Runge-Kutta integrator with error control
//! and dense output (Hairer, Norsett & Wanner, *Solving ODEs I*, II.4-II.6).
//!
//! colift's own because the nonlinear plant needs three things at once that the
//! integrator crates do not offer together: a hook after every accepted step (to project
//! the state back onto the mechanism's constraints), the continuous extension of the step
//! just taken (to locate the ball leaving the beam between steps), and a workspace
//! allocated once. The method is the 7-stage FSAL pair with the standard step-size
//! controller `h_new = h * clamp(0.9 err^(-1/5), 0.2, 5)` and the 4th-order dense output.

use crate::Real;

const C: [Real; 7] = [0.0, 0.2, 0.3, 0.8, 8.0 / 9.0, 1.0, 1.0];
const A: [[Real; 6]; 7] = [
    [0.0; 6],
    [0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
/// Error weights `b5 - b4`.
const E: [Real; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];
/// Dense-output weights.
const D: [Real; 7] = [
    -12715105075.0 / 11282082432.0,
    0.0,
    87487479700.0 / 32700410799.0,
    -10690763975.0 / 1880347072.0,
    701980252875.0 / 199316789632.0,
    -1453857185.0 / 822651844.0,
    69997945.0 / 29380423.0,
];

/// Error-control settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance.
    pub rtol: Real,
    /// Absolute tolerance.
    pub atol: Real,
    /// Largest step.
    pub max_step: Real,
}

/// Why an integration stopped early.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum OdeError {
    /// The step size fell below round-off of the time (a singularity, or a stiff system).
    #[error("step size underflow at t = {0}")]
    StepUnderflow(Real),
    /// The right-hand side returned a non-finite value.
    #[error("non-finite derivative at t = {0}")]
    NonFinite(Real),
    /// The right-hand side could not be evaluated (it reports why to its caller).
    #[error("the right-hand side failed at t = {0}")]
    Rhs(Real),
}

/// The integrator's workspace and the last accepted step (for dense output).
#[derive(Debug, Clone)]
pub struct Dopri5 {
    tol: Tolerances,
    k: [Vec<Real>; 7],
    stage: Vec<Real>,
    y_new: Vec<Real>,
    /// Coefficients of the continuous extension of the last step.
    cont: [Vec<Real>; 5],
    /// Start and length of the last accepted step.
    last: (Real, Real),
    /// Step size to try next.
    h: Real,
    /// Whether `k[0]` holds `f(t, y)` at the current point (first same as last).
    fsal: bool,
}

impl Dopri5 {
    /// A workspace for `n` equations.
    pub fn new(n: usize, tol: Tolerances) -> Self {
        let v = || vec![0.0; n];
        Dopri5 {
            tol,
            k: [v(), v(), v(), v(), v(), v(), v()],
            stage: v(),
            y_new: v(),
            cont: [v(), v(), v(), v(), v()],
            last: (0.0, 0.0),
            h: 0.0,
            fsal: false,
        }
    }

    /// Forgets the derivative at the current point (after the state or the right-hand side
    /// changed discontinuously, e.g. a new held input).
    pub fn restart(&mut self) {
        self.fsal = false;
    }

    /// Integrates `y' = f(t, y)` from `t0` to `t1`, calling `accepted(t, y, self)` after
    /// every accepted step; the callback may modify `y` (a projection) and may read the
    /// dense output of the step through [`Dopri5::dense`]. `f` returns `false` where it
    /// cannot be evaluated: at a trial stage the step is retried shorter, at an accepted
    /// state (or once the step has shrunk to nothing) the integration stops with
    /// [`OdeError::Rhs`]. Returns the
    /// number of steps.
    pub fn integrate(
        &mut self,
        f: &mut dyn FnMut(Real, &[Real], &mut [Real]) -> bool,
        t0: Real,
        t1: Real,
        y: &mut [Real],
        accepted: &mut dyn FnMut(Real, &mut [Real], &Dopri5),
    ) -> Result<usize, OdeError> {
        let n = y.len();
        let mut t = t0;
        if !self.fsal {
            if !f(t, y, &mut self.k[0]) {
                return Err(OdeError::Rhs(t));
            }
            self.fsal = true;
        }
        if self.h <= 0.0 {
            self.h = self.initial_step(y).min(self.tol.max_step);
        }
        let mut steps = 0;
        while t < t1 {
            let last_step = t + self.h >= t1 - 1e-12 * (t1 - t0).abs().max(1.0);
            let h = if last_step { t1 - t } else { self.h };
            if h <= 1e-14 * t.abs().max(1.0) {
                return Err(OdeError::StepUnderflow(t));
            }
            // A stage the right-hand side cannot evaluate is a trial point, not a state:
            // the step is rejected and retried shorter, as for a non-finite error estimate.
            let mut evaluable = true;
            for s in 1..7 {
                for i in 0..n {
                    let mut acc = 0.0;
                    for (j, a) in A[s][..s].iter().enumerate() {
                        acc += a * self.k[j][i];
                    }
                    self.stage[i] = y[i] + h * acc;
                }
                let (_, rest) = self.k.split_at_mut(s);
                if !f(t + C[s] * h, &self.stage, &mut rest[0]) {
                    evaluable = false;
                    break;
                }
            }
            if !evaluable {
                if h <= 1e-12 * t.abs().max(1.0) {
                    return Err(OdeError::Rhs(t));
                }
                self.h = 0.25 * h;
                continue;
            }
            // Stage 7 was evaluated at the 5th-order solution (FSAL): y_new = stage.
            self.y_new.copy_from_slice(&self.stage);
            let mut err = 0.0;
            for i in 0..n {
                let e: Real = (0..7).map(|s| E[s] * self.k[s][i]).sum::<Real>() * h;
                let scale = self.tol.atol + self.tol.rtol * y[i].abs().max(self.y_new[i].abs());
                err += (e / scale).powi(2);
            }
            let err = (err / n as Real).sqrt();
            if !err.is_finite() || self.k[6].iter().any(|v| !v.is_finite()) {
                if h <= 1e-12 * t.abs().max(1.0) {
                    return Err(OdeError::NonFinite(t));
                }
                self.h = 0.25 * h;
                continue;
            }
            let factor = if err == 0.0 {
                5.0
            } else {
                (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
            };
            if err <= 1.0 {
                for i in 0..n {
                    let dy = self.y_new[i] - y[i];
                    let bspl = h * self.k[0][i] - dy;
                    self.cont[0][i] = y[i];
                    self.cont[1][i] = dy;
                    self.cont[2][i] = bspl;
                    self.cont[3][i] = dy - h * self.k[6][i] - bspl;
                    self.cont[4][i] = h * (0..7).map(|s| D[s] * self.k[s][i]).sum::<Real>();
                }
                self.last = (t, h);
                t = if last_step { t1 } else { t + h };
                y.copy_from_slice(&self.y_new);
                accepted(t, y, self);
                // A projection in the callback moves y: the stored derivative is then stale.
                if self.y_new.iter().zip(y.iter()).any(|(a, b)| a != b) {
                    if !f(t, y, &mut self.k[0]) {
                        self.fsal = false;
                        return Err(OdeError::Rhs(t));
                    }
                } else {
                    self.k.swap(0, 6);
                }
                steps += 1;
                if !last_step {
                    self.h = (h * factor).min(self.tol.max_step);
                }
            } else {
                self.h = h * factor.min(1.0);
            }
        }
        Ok(steps)
    }

    /// The state at `t` inside the last accepted step, from its continuous extension.
    pub fn dense(&self, t: Real, out: &mut [Real]) {
        let (t0, h) = self.last;
        let s = ((t - t0) / h).clamp(0.0, 1.0);
        let s1 = 1.0 - s;
        for (i, o) in out.iter_mut().enumerate() {
            let c = |j: usize| self.cont[j][i];
            *o = c(0) + s * (c(1) + s1 * (c(2) + s * (c(3) + s1 * c(4))));
        }
    }

    /// Start and end time of the last accepted step.
    pub fn last_step(&self) -> (Real, Real) {
        (self.last.0, self.last.0 + self.last.1)
    }

    /// A first step from the scale of the state and the tolerances.
    fn initial_step(&self, y: &[Real]) -> Real {
        let n = y.len() as Real;
        // Root-mean-square of v scaled by the tolerances at y.
        let rms = |v: &[Real]| {
            let sum: Real = v
                .iter()
                .zip(y)
                .map(|(v, y)| (v / (self.tol.atol + self.tol.rtol * y.abs())).powi(2))
                .sum();
            (sum / n).sqrt()
        };
        let (d0, d1) = (rms(y), rms(&self.k[0]));
        if d0 < 1e-5 || d1 < 1e-5 {
            1e-6
        } else {
            0.01 * d0 / d1
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y' = -50 (y - 1) from y = 0 with a first step far too long: trial stages overshoot
    /// past y = 2, where the right-hand side refuses to evaluate. Those are rejected steps,
    /// retried shorter, and the integration reaches y = 1 - exp(-50 t); at an accepted state
    /// the same refusal ends it with `Rhs`.
    #[test]
    fn an_unevaluable_trial_stage_is_a_rejected_step() {
        let tol = Tolerances {
            rtol: 1e-8,
            atol: 1e-8,
            max_step: 10.0,
        };
        let mut ode = Dopri5::new(1, tol);
        ode.h = 1.0;
        let mut refused = 0;
        let mut f = |_t: Real, y: &[Real], dy: &mut [Real]| {
            if y[0] > 2.0 {
                refused += 1;
                return false;
            }
            dy[0] = -50.0 * (y[0] - 1.0);
            true
        };
        let mut y = [0.0];
        ode.integrate(&mut f, 0.0, 0.2, &mut y, &mut |_, _, _| {})
            .unwrap();
        assert!(
            refused > 0,
            "no trial stage was refused: the test shows nothing"
        );
        assert!((y[0] - (1.0 - (-10.0f64).exp())).abs() < 1e-6, "{}", y[0]);
        let mut ode = Dopri5::new(1, tol);
        let mut g = |_t: Real, y: &[Real], dy: &mut [Real]| {
            dy[0] = 1.0;
            y[0] < 0.5
        };
        let mut y = [0.0];
        let e = ode.integrate(&mut g, 0.0, 1.0, &mut y, &mut |_, _, _| {});
        assert!(matches!(e, Err(OdeError::Rhs(_))), "{e:?}");
    }

    /// y'' = -y from (1, 0): y = cos t. Steps, the end point and the dense output between
    /// steps against the closed form; the error falls with the tolerance.
    #[test]
    fn harmonic_oscillator_and_dense_output() {
        for (rtol, bound) in [(1e-6, 2e-5), (1e-10, 2e-9)] {
            let tol = Tolerances {
                rtol,
                atol: rtol,
                max_step: 1.0,
            };
            let mut ode = Dopri5::new(2, tol);
            let mut y = [1.0, 0.0];
            let mut dense_err = 0.0f64;
            let mut mid = [0.0; 2];
            let mut f = |_t: Real, y: &[Real], dy: &mut [Real]| {
                dy[0] = y[1];
                dy[1] = -y[0];
                true
            };
            let t1 = 20.0;
            let steps = ode
                .integrate(&mut f, 0.0, t1, &mut y, &mut |_, _, ode| {
                    let (a, b) = ode.last_step();
                    for s in [0.25, 0.5, 0.75] {
                        let t = a + s * (b - a);
                        ode.dense(t, &mut mid);
                        dense_err = dense_err.max((mid[0] - t.cos()).abs());
                    }
                })
                .unwrap();
            let end_err = (y[0] - t1.cos()).abs().max((y[1] + t1.sin()).abs());
            assert!(
                end_err < bound,
                "rtol {rtol}: end error {end_err:e} after {steps} steps"
            );
            assert!(
                dense_err < 5.0 * bound,
                "rtol {rtol}: dense error {dense_err:e}"
            );
        }
    }
}
