//! Kalman filters for `x[k+1] = A x[k] + B u[k] + w[k]`, `y[k] = C x[k] + v[k]`,
//! `w ~ N(0, Q_w)`, `v ~ N(0, R)` with `C`, `R` from a [`SensorSet`].
//!
//! * [`SteadyStateKalman`]: the prior covariance `P` is the stabilizing solution of the
//!   filter Riccati equation `P = A P A' - A P C' (C P C' + R)^-1 C P A' + Q_w`, solved as
//!   colift's DARE on the dual problem `(A', C', Q_w, R)`; gain `L = P C' (C P C' + R)^-1`.
//! * [`TimeVaryingKalman`]: `predict` (`x = A x + B u`, `P = A P A' + Q_w`) and `update` with
//!   a mask of valid rows (multi-rate sensors and dropouts), processed one scalar row at a
//!   time (`R` is diagonal, so this equals the batch update): for each valid row `i`,
//!   `s = c_i P c_i' + r_i`, `k = P c_i' / s`, `x += k (y_i - c_i x)`, `P -= k k' s`.
//!   The normalized innovation squared `NIS = nu' S^-1 nu` is the sum of the scalar
//!   `nu_i^2 / s_i` (the sequential innovations whiten the batch one).
//!
//! Construction refuses a sensor set that is not detectable
//! ([`EstimateError::Undetectable`], naming the directions); a detectable but unobservable
//! set is accepted and its unobservable directions are kept in [`SteadyStateKalman::unobservable`].
//! After construction `predict` and `update` allocate nothing.

use super::observability::{list, unobservable, Unobservable};
use super::{mul_into, symmetrize, EstimateError, SensorSet};
use crate::control::dare;
use crate::linalg;
use crate::lti::DiscreteSs;
use crate::model::StateLayout;
use crate::Real;
use nalgebra::{DMatrix, DVector, DVectorView};

/// The result of one measurement update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateInfo {
    /// Normalized innovation squared `nu' S^-1 nu` over the rows used.
    pub nis: Real,
    /// Rows used (the degrees of freedom of the NIS).
    pub rows_used: usize,
    /// Rows marked valid but not finite, skipped.
    pub rows_rejected: usize,
}

fn validate(
    sys: &DiscreteSs,
    sensors: &SensorSet,
    q_w: &DMatrix<Real>,
) -> Result<Unobservable, EstimateError> {
    let n = sys.n_states();
    if n != sensors.n_states() {
        return Err(EstimateError::Dimension(format!(
            "the model has {n} states, the sensor set is for {} drones ({} states)",
            sensors.n_drones(),
            sensors.n_states()
        )));
    }
    let names = StateLayout::new(sensors.n_drones()).state_names();
    validate_general(sys, &sensors.c(), &sensors.names(), &names, q_w)
}

/// The checks of [`validate`] for any `C` (rows named `rows`, states named `names`).
pub(crate) fn validate_general(
    sys: &DiscreteSs,
    c: &DMatrix<Real>,
    rows: &[String],
    names: &[String],
    q_w: &DMatrix<Real>,
) -> Result<Unobservable, EstimateError> {
    let n = sys.n_states();
    if c.ncols() != n || names.len() != n || rows.len() != c.nrows() {
        return Err(EstimateError::Dimension(format!(
            "C is {}x{} with {} row names and {} state names, the model has {n} states",
            c.nrows(),
            c.ncols(),
            rows.len(),
            names.len()
        )));
    }
    if q_w.shape() != (n, n) {
        return Err(EstimateError::Dimension(format!(
            "Q_w is {}x{}, must be {n}x{n}",
            q_w.nrows(),
            q_w.ncols()
        )));
    }
    if q_w.iter().any(|x| !x.is_finite()) {
        return Err(EstimateError::ProcessNoise("has a non-finite entry".into()));
    }
    if (q_w - q_w.transpose()).amax() > 1e-12 * q_w.amax().max(1.0) {
        return Err(EstimateError::ProcessNoise("is not symmetric".into()));
    }
    let lmin = linalg::symmetric_eigenvalues(q_w)?.min();
    if lmin < -1e-12 * q_w.amax().max(1.0) {
        return Err(EstimateError::ProcessNoise(format!(
            "is not positive semidefinite (eigenvalue {lmin:e})"
        )));
    }
    let u = unobservable(&sys.a, c, names)?;
    if !u.detectable {
        return Err(EstimateError::Undetectable {
            sensors: rows.join(", "),
            directions: list(&u.directions),
            modes: u
                .modes
                .iter()
                .map(|z| format!("{z:.4}"))
                .collect::<Vec<_>>()
                .join(", "),
        });
    }
    Ok(u)
}

fn check_state(what: &'static str, v: &[Real], n: usize) -> Result<(), EstimateError> {
    if v.len() != n {
        return Err(EstimateError::Dimension(format!(
            "{what} has {} entries, must be {n}",
            v.len()
        )));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(EstimateError::Dimension(format!(
            "{what} has a non-finite entry"
        )));
    }
    Ok(())
}

/// The steady-state Kalman filter (module documentation).
#[derive(Debug, Clone)]
pub struct SteadyStateKalman {
    a: DMatrix<Real>,
    b: DMatrix<Real>,
    c: DMatrix<Real>,
    gain: DMatrix<Real>,
    prior: DMatrix<Real>,
    posterior: DMatrix<Real>,
    s_inv: DMatrix<Real>,
    residual: Real,
    unobservable: Unobservable,
    x: DVector<Real>,
    tmp: DVector<Real>,
    innovation: DVector<Real>,
    tmp_p: DVector<Real>,
    /// Whether the last operation was an update (the covariance is then the posterior).
    updated: bool,
    s_full: DMatrix<Real>,
}

impl SteadyStateKalman {
    /// The filter of `sensors` on `sys` (its `A`, `B`) with process noise covariance `q_w`,
    /// starting from the estimate `x0`.
    pub fn new(
        sys: &DiscreteSs,
        sensors: &SensorSet,
        q_w: &DMatrix<Real>,
        x0: &[Real],
    ) -> Result<Self, EstimateError> {
        let unobservable = validate(sys, sensors, q_w)?;
        Self::build(sys, sensors.c(), sensors.r(), q_w, x0, unobservable)
    }

    /// The filter for any output matrix `c` (rows named `rows`) with noise covariance `r`
    /// (symmetric positive definite) on states named `names` (an augmented model, for
    /// instance); the same checks as [`SteadyStateKalman::new`].
    pub fn with_outputs(
        sys: &DiscreteSs,
        c: &DMatrix<Real>,
        r: &DMatrix<Real>,
        rows: &[String],
        names: &[String],
        q_w: &DMatrix<Real>,
        x0: &[Real],
    ) -> Result<Self, EstimateError> {
        let unobservable = validate_general(sys, c, rows, names, q_w)?;
        if r.shape() != (c.nrows(), c.nrows()) || r.clone().cholesky().is_none() {
            return Err(EstimateError::Dimension(format!(
                "R must be {0}x{0} symmetric positive definite",
                c.nrows()
            )));
        }
        Self::build(sys, c.clone(), r.clone(), q_w, x0, unobservable)
    }

    fn build(
        sys: &DiscreteSs,
        c: DMatrix<Real>,
        r: DMatrix<Real>,
        q_w: &DMatrix<Real>,
        x0: &[Real],
        unobservable: Unobservable,
    ) -> Result<Self, EstimateError> {
        let n = sys.n_states();
        check_state("x0", x0, n)?;
        let dual = DiscreteSs::new(sys.a.transpose(), c.transpose(), sys.ts)
            .map_err(|e| EstimateError::Dimension(e.to_string()))?;
        let sol = dare(&dual, q_w, &r)?;
        let p = (&sol.p + sol.p.transpose()) * 0.5;
        let s = &c * &p * c.transpose() + &r;
        let chol = s
            .clone()
            .cholesky()
            .ok_or(EstimateError::InnovationCovariance)?;
        let s_inv = chol.inverse();
        let gain = &p * c.transpose() * &s_inv;
        let posterior = &p - &gain * &c * &p;
        let posterior = (&posterior + posterior.transpose()) * 0.5;
        let m = c.nrows();
        Ok(SteadyStateKalman {
            a: sys.a.clone(),
            b: sys.b.clone(),
            c,
            gain,
            prior: p,
            posterior,
            s_inv,
            residual: sol.residual,
            unobservable,
            x: DVector::from_column_slice(x0),
            tmp: DVector::zeros(n),
            innovation: DVector::zeros(m),
            tmp_p: DVector::zeros(m),
            updated: false,
            s_full: s,
        })
    }

    /// The output matrix `C` (p x n).
    pub fn output_matrix(&self) -> &DMatrix<Real> {
        &self.c
    }

    /// Filter gain `L = P C' (C P C' + R)^-1` (n x p).
    pub fn gain(&self) -> &DMatrix<Real> {
        &self.gain
    }

    /// Steady-state prior covariance `P` (before an update).
    pub fn prior_covariance(&self) -> &DMatrix<Real> {
        &self.prior
    }

    /// Steady-state posterior covariance `(I - L C) P` (after an update).
    pub fn posterior_covariance(&self) -> &DMatrix<Real> {
        &self.posterior
    }

    /// `(C P C' + R)^-1`.
    pub fn innovation_covariance_inverse(&self) -> &DMatrix<Real> {
        &self.s_inv
    }

    /// Relative residual of the dual DARE as colift's solver reports it.
    pub fn riccati_residual(&self) -> Real {
        self.residual
    }

    /// The unobservable (stable) part of the sensor set; empty when observable.
    pub fn unobservable(&self) -> &Unobservable {
        &self.unobservable
    }

    /// Current estimate.
    pub fn state(&self) -> &[Real] {
        self.x.as_slice()
    }

    /// Overwrites the estimate (its length checked by the caller's programming contract).
    ///
    /// # Panics
    /// If `x` does not have one entry per state.
    pub fn set_state(&mut self, x: &[Real]) {
        self.x.copy_from_slice(x);
    }

    /// Time update `x = A x + B u`.
    ///
    /// # Panics
    /// If `u` does not have one entry per input.
    pub fn predict(&mut self, u: &[Real]) {
        assert_eq!(u.len(), self.b.ncols(), "u has the wrong length");
        self.tmp.gemv(1.0, &self.a, &self.x, 0.0);
        self.tmp
            .gemv(1.0, &self.b, &DVectorView::from_slice(u, u.len()), 1.0);
        std::mem::swap(&mut self.x, &mut self.tmp);
        self.updated = false;
    }

    /// Measurement update with the rows where `valid[i]`: `x += sum_i L_i nu_i` over the
    /// valid rows (the steady gain's columns; an invalid row counts as a zero innovation).
    /// The NIS is exact when every row is valid, and the sum of `nu_i^2 / S_ii` otherwise.
    ///
    /// # Panics
    /// If `y` or `valid` does not have one entry per sensor.
    pub fn update_rows(&mut self, y: &[Real], valid: &[bool]) -> UpdateInfo {
        let m = self.c.nrows();
        assert_eq!(valid.len(), m, "valid has the wrong length");
        if valid.iter().all(|&v| v) {
            return self.update(y);
        }
        assert_eq!(y.len(), m, "y has the wrong length");
        let mut info = UpdateInfo {
            nis: 0.0,
            rows_used: 0,
            rows_rejected: 0,
        };
        for i in 0..m {
            let ok = valid[i] && y[i].is_finite();
            if valid[i] && !ok {
                info.rows_rejected += 1;
            }
            self.innovation[i] = if ok {
                y[i] - self.c.row(i).transpose().dot(&self.x)
            } else {
                0.0
            };
            if ok {
                info.rows_used += 1;
                info.nis += self.innovation[i] * self.innovation[i] / self.s_full[(i, i)];
            }
        }
        self.x.gemv(1.0, &self.gain, &self.innovation, 1.0);
        self.updated = true;
        info
    }

    /// Measurement update with every row `x += L (y - C x)`; returns the NIS (`rows_used =
    /// p`). A non-finite `y` leaves the estimate unchanged and is reported as all rows
    /// rejected.
    ///
    /// # Panics
    /// If `y` does not have one entry per sensor.
    pub fn update(&mut self, y: &[Real]) -> UpdateInfo {
        let m = self.c.nrows();
        assert_eq!(y.len(), m, "y has the wrong length");
        if y.iter().any(|v| !v.is_finite()) {
            return UpdateInfo {
                nis: 0.0,
                rows_used: 0,
                rows_rejected: m,
            };
        }
        self.innovation.copy_from_slice(y);
        self.innovation.gemv(-1.0, &self.c, &self.x, 1.0);
        self.x.gemv(1.0, &self.gain, &self.innovation, 1.0);
        self.updated = true;
        self.tmp_p.gemv(1.0, &self.s_inv, &self.innovation, 0.0);
        UpdateInfo {
            nis: self.innovation.dot(&self.tmp_p),
            rows_used: m,
            rows_rejected: 0,
        }
    }
}

/// The time-varying Kalman filter (module documentation).
#[derive(Debug, Clone)]
pub struct TimeVaryingKalman {
    a: DMatrix<Real>,
    a_t: DMatrix<Real>,
    b: DMatrix<Real>,
    ct: DMatrix<Real>,
    r: Vec<Real>,
    q_w: DMatrix<Real>,
    unobservable: Unobservable,
    x: DVector<Real>,
    p: DMatrix<Real>,
    last_prior: DMatrix<Real>,
    tmp: DVector<Real>,
    tmp_nn: DMatrix<Real>,
    pc: DVector<Real>,
}

impl TimeVaryingKalman {
    /// The filter of `sensors` on `sys` with process noise `q_w`, from the estimate `x0` with
    /// covariance `p0` (symmetric positive semidefinite).
    pub fn new(
        sys: &DiscreteSs,
        sensors: &SensorSet,
        q_w: &DMatrix<Real>,
        x0: &[Real],
        p0: &DMatrix<Real>,
    ) -> Result<Self, EstimateError> {
        let unobservable = validate(sys, sensors, q_w)?;
        let n = sys.n_states();
        check_state("x0", x0, n)?;
        if p0.shape() != (n, n) || p0.iter().any(|x| !x.is_finite()) {
            return Err(EstimateError::InitialCovariance(format!(
                "must be a finite {n}x{n} matrix, is {}x{}",
                p0.nrows(),
                p0.ncols()
            )));
        }
        if (p0 - p0.transpose()).amax() > 1e-12 * p0.amax().max(1.0)
            || linalg::symmetric_eigenvalues(p0)?.min() < -1e-12 * p0.amax().max(1.0)
        {
            return Err(EstimateError::InitialCovariance(
                "is not symmetric positive semidefinite".into(),
            ));
        }
        Ok(TimeVaryingKalman {
            a: sys.a.clone(),
            a_t: sys.a.transpose(),
            b: sys.b.clone(),
            ct: sensors.c().transpose(),
            r: sensors
                .sensors()
                .iter()
                .map(|m| m.sigma * m.sigma)
                .collect(),
            q_w: q_w.clone(),
            unobservable,
            x: DVector::from_column_slice(x0),
            p: p0.clone(),
            last_prior: p0.clone(),
            tmp: DVector::zeros(n),
            tmp_nn: DMatrix::zeros(n, n),
            pc: DVector::zeros(n),
        })
    }

    /// Current estimate.
    pub fn state(&self) -> &[Real] {
        self.x.as_slice()
    }

    /// Current covariance (prior after `predict`, posterior after `update`).
    pub fn covariance(&self) -> &DMatrix<Real> {
        &self.p
    }

    /// The unobservable (stable) part of the sensor set; empty when observable.
    pub fn unobservable(&self) -> &Unobservable {
        &self.unobservable
    }

    /// The batch gain `L = P C' (C P C' + R)^-1` of the last update with every row, from the
    /// prior it started from (allocates: a diagnostic, not for the loop). `None` if that `S`
    /// is singular.
    pub fn last_gain(&self) -> Option<DMatrix<Real>> {
        let rdiag = DMatrix::from_diagonal(&DVector::from_column_slice(&self.r));
        let pct = &self.last_prior * &self.ct;
        let s = self.ct.transpose() * &pct + rdiag;
        let s_inv = s.cholesky()?.inverse();
        Some(pct * s_inv)
    }

    /// Time update `x = A x + B u`, `P = A P A' + Q_w`.
    ///
    /// # Panics
    /// If `u` does not have one entry per input.
    pub fn predict(&mut self, u: &[Real]) {
        assert_eq!(u.len(), self.b.ncols(), "u has the wrong length");
        self.tmp.gemv(1.0, &self.a, &self.x, 0.0);
        self.tmp
            .gemv(1.0, &self.b, &DVectorView::from_slice(u, u.len()), 1.0);
        std::mem::swap(&mut self.x, &mut self.tmp);
        // P = A P A' + Q_w by plain loops (a library gemm may allocate packing buffers).
        mul_into(&mut self.tmp_nn, &self.a, &self.p);
        mul_into(&mut self.p, &self.tmp_nn, &self.a_t);
        self.p += &self.q_w;
        symmetrize(&mut self.p);
    }

    /// Measurement update with the rows where `valid[i]` (a sensor that did not report this
    /// sample, a dropout, a slower rate); a valid row with a non-finite value is skipped and
    /// counted in `rows_rejected`.
    ///
    /// # Panics
    /// If `y` or `valid` does not have one entry per sensor.
    pub fn update(&mut self, y: &[Real], valid: &[bool]) -> UpdateInfo {
        let m = self.r.len();
        assert_eq!(y.len(), m, "y has the wrong length");
        assert_eq!(valid.len(), m, "valid has the wrong length");
        self.last_prior.copy_from(&self.p);
        let mut info = UpdateInfo {
            nis: 0.0,
            rows_used: 0,
            rows_rejected: 0,
        };
        for i in 0..m {
            if !valid[i] {
                continue;
            }
            if !y[i].is_finite() {
                info.rows_rejected += 1;
                continue;
            }
            let ci = self.ct.column(i);
            self.pc.gemv(1.0, &self.p, &ci, 0.0);
            let s = ci.dot(&self.pc) + self.r[i];
            let nu = y[i] - ci.dot(&self.x);
            self.x.axpy(nu / s, &self.pc, 1.0);
            self.p.ger(-1.0 / s, &self.pc, &self.pc, 1.0);
            info.nis += nu * nu / s;
            info.rows_used += 1;
        }
        symmetrize(&mut self.p);
        info
    }
}

impl super::Filter for SteadyStateKalman {
    fn n_states(&self) -> usize {
        self.a.nrows()
    }
    fn n_measurements(&self) -> usize {
        self.c.nrows()
    }
    fn time_update(&mut self, u: &[Real]) -> Result<(), EstimateError> {
        self.predict(u);
        Ok(())
    }
    fn measurement_update(&mut self, y: &[Real], valid: &[bool]) -> UpdateInfo {
        self.update_rows(y, valid)
    }
    fn estimate(&self) -> &[Real] {
        self.state()
    }
    fn covariance(&self) -> &DMatrix<Real> {
        if self.updated {
            &self.posterior
        } else {
            &self.prior
        }
    }
}

impl super::Filter for TimeVaryingKalman {
    fn n_states(&self) -> usize {
        self.a.nrows()
    }
    fn n_measurements(&self) -> usize {
        self.r.len()
    }
    fn time_update(&mut self, u: &[Real]) -> Result<(), EstimateError> {
        self.predict(u);
        Ok(())
    }
    fn measurement_update(&mut self, y: &[Real], valid: &[bool]) -> UpdateInfo {
        self.update(y, valid)
    }
    fn estimate(&self) -> &[Real] {
        self.state()
    }
    fn covariance(&self) -> &DMatrix<Real> {
        &self.p
    }
}
