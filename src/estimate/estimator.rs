//! The estimator hook of the closed loop: any filter that predicts with the input, updates
//! with the readings present at a sample, and gives its estimate and standard deviations
//! plugs into the simulator ([`crate::sim::Simulator::with_estimator`]).
//!
//! At sample `k` the simulator calls, in this order:
//!
//! ```text
//! update(k, arrived)     the readings arriving at k (per sensor channel; None: nothing),
//!                        each with the sample it was taken at (a late reading reads x_taken)
//! state(), sd(..)        x_hat_k|k and sqrt(diag P_k|k): the controller reads x_hat
//! predict(u_k)           the command held over [t_k, t_k+1): x_hat_k+1|k, P_k+1|k
//! ```
//!
//! [`KalmanEstimator`] implements it for `x[k+1] = A x[k] + B u[k] + w`, `y = C x + v`
//! (the design model and a [`SensorSet`]): steady-state (the gain of
//! [`super::SteadyStateKalman`], every sensor at every sample, no latency) or time-varying
//! (scalar sequential updates of the rows present, so multi-rate sensors and dropouts are
//! masked rows). A late reading (taken at `j < k`) is applied at its own sample: the filter
//! keeps its priors, inputs and readings of the last `max latency + 1` samples and filters
//! again from `j` to `k` (exact for the linear filter: the estimate uses every reading
//! arrived by `k`, each where it belongs). Nothing is allocated after construction.

use super::{
    mul_into, symmetrize, EstimateError, ExtendedKalman, Filter, SensorSet, SteadyStateKalman,
    UpdateInfo,
};
use crate::lti::DiscreteSs;
use crate::Real;
use nalgebra::{DMatrix, DVector};

/// A reading of one sensor as it arrives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// The sample it was taken at (the state it reads is that sample's).
    pub taken: usize,
    /// The sample it arrives at (`taken + latency`).
    pub arrives: usize,
    /// The value (NaN when lost).
    pub value: Real,
    /// Not lost (and finite).
    pub valid: bool,
}

/// A state estimator in the loop (module documentation for the call order).
pub trait Estimator {
    /// Number of states.
    fn n_states(&self) -> usize;
    /// Back to the initial estimate and covariance.
    fn reset(&mut self);
    /// Measurement update at sample `k` with the readings arriving now, one entry per
    /// sensor channel of the run's [`crate::sim::SensorSuite`], in its order.
    fn update(&mut self, k: usize, arrived: &[Option<Reading>]) -> UpdateInfo;
    /// Time update with the command `u` held over the coming hold.
    fn predict(&mut self, u: &[Real]);
    /// The estimate `x_hat` (state order).
    fn state(&self) -> &[Real];
    /// The standard deviations `sqrt(diag P)` into `out` (state order).
    fn sd(&self, out: &mut [Real]);
    /// The covariance `P` of the estimate.
    fn covariance(&self) -> &DMatrix<Real>;
    /// Estimated disturbances beside the state (an offset-free filter's `d_hat`, handed to
    /// the controller by [`crate::control::Controller::read_disturbance`]); empty for a
    /// filter of the state alone.
    fn disturbance(&self) -> &[Real] {
        &[]
    }
    /// Number of nodes with an estimate of their own (a distributed filter: one per drone;
    /// default 1).
    fn nodes(&self) -> usize {
        1
    }
    /// Every node's estimate, node by node (`nodes() * n_states()` numbers; default: the
    /// one estimate, [`Estimator::state`]).
    fn node_states(&self) -> &[Real] {
        self.state()
    }
    /// Messages and bytes the nodes exchanged since the reset (`None`: a centralized filter).
    fn traffic(&self) -> Option<super::Traffic> {
        None
    }
}

/// Files the readings that arrived at sample `k` under the sample they were taken
/// (`file(slot, row, value)`, `slot = taken % depth`), for a filter that keeps `depth`
/// samples of history; `rows[c]` is channel `c`'s row (`None`: not read). Returns the
/// earliest sample a reading was taken (`k` when none was late) and the number rejected:
/// taken after `k`, older than the history, or not finite.
pub(crate) fn file_readings(
    k: usize,
    depth: usize,
    arrived: &[Option<Reading>],
    rows: &[Option<usize>],
    mut file: impl FnMut(usize, usize, Real),
) -> (usize, usize) {
    let (mut earliest, mut rejected) = (k, 0);
    for (c, r) in arrived.iter().enumerate() {
        let (Some(r), Some(Some(row))) = (r, rows.get(c)) else {
            continue;
        };
        if !r.valid {
            continue;
        }
        if r.taken > k || k - r.taken >= depth || !r.value.is_finite() {
            rejected += 1;
            continue;
        }
        file(r.taken % depth, *row, r.value);
        earliest = earliest.min(r.taken);
    }
    (earliest, rejected)
}

/// Which Kalman filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KalmanKind {
    /// The steady-state gain (every sensor at every sample, no latency, no dropout).
    SteadyState,
    /// The time-varying filter with masked rows and late readings.
    TimeVarying,
}

/// The Kalman filters of the loop ([`Estimator`]; module documentation).
#[derive(Debug, Clone)]
pub struct KalmanEstimator {
    kind: KalmanKind,
    a: DMatrix<Real>,
    a_t: DMatrix<Real>,
    b: DMatrix<Real>,
    ct: DMatrix<Real>,
    r: Vec<Real>,
    q_w: DMatrix<Real>,
    gain: DMatrix<Real>,
    posterior: DMatrix<Real>,
    s_inv: DMatrix<Real>,
    tmp_p: DVector<Real>,
    /// Channel of the suite -> row of `C` (None: not a row, e.g. a load cell).
    rows: Vec<Option<usize>>,
    x0: DVector<Real>,
    p0: DMatrix<Real>,
    x: DVector<Real>,
    p: DMatrix<Real>,
    /// Ring of the last `depth` samples: prior state and covariance, input, readings by
    /// row (NaN: none), and whether a reading is new (its NIS not yet counted).
    hist_x: Vec<DVector<Real>>,
    hist_p: Vec<DMatrix<Real>>,
    hist_u: Vec<Vec<Real>>,
    hist_y: Vec<Vec<Real>>,
    hist_new: Vec<Vec<bool>>,
    k: usize,
    tmp: DVector<Real>,
    tmp_nn: DMatrix<Real>,
    pc: DVector<Real>,
    innovation: DVector<Real>,
}

impl KalmanEstimator {
    /// The filter `kind` of `sensors` on `sys` with process noise `q_w`, starting at `x0`
    /// with covariance `p0`; `rows[i]` is the row of `sensors` that channel `i` of the run's
    /// suite feeds (`None`: a channel the filter does not use), `latency` the largest
    /// latency of a used channel, samples. Refuses an undetectable set
    /// ([`EstimateError::Undetectable`], naming the directions), and for the steady-state
    /// kind a channel that is late (`latency > 0`) or not present at every sample
    /// (`every_sample = false`).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        kind: KalmanKind,
        sys: &DiscreteSs,
        sensors: &SensorSet,
        q_w: &DMatrix<Real>,
        x0: &[Real],
        p0: &DMatrix<Real>,
        rows: Vec<Option<usize>>,
        latency: usize,
        every_sample: bool,
    ) -> Result<Self, EstimateError> {
        let n = sys.n_states();
        // The steady-state filter validates the model, Q_w and detectability, and gives L.
        let ss = SteadyStateKalman::new(sys, sensors, q_w, &vec![0.0; n])?;
        let r: Vec<Real> = sensors
            .sensors()
            .iter()
            .map(|s| s.sigma * s.sigma)
            .collect();
        Self::assemble(kind, sys, &ss, r, q_w, x0, p0, rows, latency, every_sample)
    }

    /// [`KalmanEstimator::new`] for any output matrix `c` with independent noises of
    /// variances `r` (one per row; rows named `row_names`) on states named `state_names`
    /// (an augmented model, for instance: [`super::OffsetFreeKalman`]).
    #[allow(clippy::too_many_arguments)]
    pub fn with_outputs(
        kind: KalmanKind,
        sys: &DiscreteSs,
        c: &DMatrix<Real>,
        r: &[Real],
        row_names: &[String],
        state_names: &[String],
        q_w: &DMatrix<Real>,
        x0: &[Real],
        p0: &DMatrix<Real>,
        rows: Vec<Option<usize>>,
        latency: usize,
        every_sample: bool,
    ) -> Result<Self, EstimateError> {
        let n = sys.n_states();
        if r.len() != c.nrows() || r.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(EstimateError::Dimension(format!(
                "R needs {} finite variances > 0, one per row",
                c.nrows()
            )));
        }
        let r_m = DMatrix::from_diagonal(&DVector::from_column_slice(r));
        let ss = SteadyStateKalman::with_outputs(
            sys,
            c,
            &r_m,
            row_names,
            state_names,
            q_w,
            &vec![0.0; n],
        )?;
        Self::assemble(
            kind,
            sys,
            &ss,
            r.to_vec(),
            q_w,
            x0,
            p0,
            rows,
            latency,
            every_sample,
        )
    }

    /// The filter around the steady-state filter `ss` of `sys` (its `C`, the noise variances
    /// `r`), with the checks of [`KalmanEstimator::new`].
    #[allow(clippy::too_many_arguments)]
    fn assemble(
        kind: KalmanKind,
        sys: &DiscreteSs,
        ss: &SteadyStateKalman,
        r: Vec<Real>,
        q_w: &DMatrix<Real>,
        x0: &[Real],
        p0: &DMatrix<Real>,
        rows: Vec<Option<usize>>,
        latency: usize,
        every_sample: bool,
    ) -> Result<Self, EstimateError> {
        let n = sys.n_states();
        if x0.len() != n || x0.iter().any(|v| !v.is_finite()) {
            return Err(EstimateError::Dimension(format!(
                "x0 has {} entries or a non-finite one, must be {n} finite",
                x0.len()
            )));
        }
        if p0.shape() != (n, n) || p0.iter().any(|v| !v.is_finite()) {
            return Err(EstimateError::InitialCovariance(format!(
                "must be a finite {n}x{n} matrix"
            )));
        }
        if rows.iter().flatten().any(|&i| i >= r.len()) {
            return Err(EstimateError::Dimension(format!(
                "a channel feeds a row beyond the {} sensors",
                r.len()
            )));
        }
        if kind == KalmanKind::SteadyState && (latency > 0 || !every_sample) {
            return Err(EstimateError::Dimension(
                "the steady-state filter needs every sensor at every sample without latency or \
                 dropouts: use the time-varying filter (kalman-tv)"
                    .into(),
            ));
        }
        let depth = latency + 1;
        let p = r.len();
        let m = sys.b.ncols();
        Ok(KalmanEstimator {
            kind,
            a: sys.a.clone(),
            a_t: sys.a.transpose(),
            b: sys.b.clone(),
            ct: ss.output_matrix().transpose(),
            r,
            q_w: q_w.clone(),
            gain: ss.gain().clone(),
            posterior: ss.posterior_covariance().clone(),
            s_inv: ss.innovation_covariance_inverse().clone(),
            tmp_p: DVector::zeros(p),
            rows,
            x0: DVector::from_column_slice(x0),
            p0: if kind == KalmanKind::SteadyState {
                ss.posterior_covariance().clone()
            } else {
                p0.clone()
            },
            x: DVector::from_column_slice(x0),
            p: p0.clone(),
            hist_x: vec![DVector::zeros(n); depth],
            hist_p: vec![DMatrix::zeros(n, n); depth],
            hist_u: vec![vec![0.0; m]; depth],
            hist_y: vec![vec![Real::NAN; p]; depth],
            hist_new: vec![vec![false; p]; depth],
            k: 0,
            tmp: DVector::zeros(n),
            tmp_nn: DMatrix::zeros(n, n),
            pc: DVector::zeros(n),
            innovation: DVector::zeros(p),
        }
        .reset_done())
    }

    fn reset_done(mut self) -> Self {
        Estimator::reset(&mut self);
        self
    }

    /// The kind.
    pub fn kind(&self) -> KalmanKind {
        self.kind
    }

    /// Sequential update of `self.x`, `self.p` with the readings of ring slot `slot`;
    /// returns the NIS and rows of the readings marked new (then no longer new).
    fn apply(&mut self, slot: usize) -> (Real, usize) {
        let (mut nis, mut used) = (0.0, 0);
        if self.kind == KalmanKind::SteadyState {
            let y = &self.hist_y[slot];
            if y.iter().any(|v| !v.is_finite()) {
                return (0.0, 0);
            }
            self.innovation.copy_from_slice(y);
            self.innovation.gemv_tr(-1.0, &self.ct, &self.x, 1.0);
            self.x.gemv(1.0, &self.gain, &self.innovation, 1.0);
            // NIS = nu' S^-1 nu with the steady S = C P- C' + R.
            self.tmp_p.gemv(1.0, &self.s_inv, &self.innovation, 0.0);
            nis = self.innovation.dot(&self.tmp_p);
            used = y.len();
            self.hist_new[slot].fill(false);
            return (nis, used);
        }
        for i in 0..self.r.len() {
            let yi = self.hist_y[slot][i];
            if !yi.is_finite() {
                continue;
            }
            let ci = self.ct.column(i);
            self.pc.gemv(1.0, &self.p, &ci, 0.0);
            let s = ci.dot(&self.pc) + self.r[i];
            let nu = yi - ci.dot(&self.x);
            self.x.axpy(nu / s, &self.pc, 1.0);
            self.p.ger(-1.0 / s, &self.pc, &self.pc, 1.0);
            if self.hist_new[slot][i] {
                nis += nu * nu / s;
                used += 1;
                self.hist_new[slot][i] = false;
            }
        }
        symmetrize(&mut self.p);
        (nis, used)
    }

    fn time_update(&mut self, slot: usize) {
        self.tmp.gemv(1.0, &self.a, &self.x, 0.0);
        for (j, &u) in self.hist_u[slot].iter().enumerate() {
            self.tmp.axpy(u, &self.b.column(j), 1.0);
        }
        std::mem::swap(&mut self.x, &mut self.tmp);
        if self.kind == KalmanKind::TimeVarying {
            mul_into(&mut self.tmp_nn, &self.a, &self.p);
            mul_into(&mut self.p, &self.tmp_nn, &self.a_t);
            self.p += &self.q_w;
            symmetrize(&mut self.p);
        }
    }
}

impl Estimator for KalmanEstimator {
    fn n_states(&self) -> usize {
        self.x.len()
    }

    fn reset(&mut self) {
        self.x.copy_from(&self.x0);
        self.p.copy_from(&self.p0);
        for y in &mut self.hist_y {
            y.fill(Real::NAN);
        }
        for f in &mut self.hist_new {
            f.fill(false);
        }
        self.k = 0;
    }

    fn update(&mut self, k: usize, arrived: &[Option<Reading>]) -> UpdateInfo {
        let depth = self.hist_x.len();
        self.k = k;
        let slot = k % depth;
        // (x, P) is the prior at k: keep it; no reading of k yet.
        self.hist_x[slot].copy_from(&self.x);
        self.hist_p[slot].copy_from(&self.p);
        self.hist_y[slot].fill(Real::NAN);
        self.hist_new[slot].fill(false);
        let (hist_y, hist_new) = (&mut self.hist_y, &mut self.hist_new);
        let (earliest, rejected) = file_readings(k, depth, arrived, &self.rows, |s, row, v| {
            hist_y[s][row] = v;
            hist_new[s][row] = true;
        });
        let (mut nis, mut used) = (0.0, 0);
        if earliest < k {
            let s0 = earliest % depth;
            self.x.copy_from(&self.hist_x[s0]);
            self.p.copy_from(&self.hist_p[s0]);
            for j in earliest..k {
                let (dn, du) = self.apply(j % depth);
                nis += dn;
                used += du;
                self.time_update(j % depth);
                let next = (j + 1) % depth;
                self.hist_x[next].copy_from(&self.x);
                self.hist_p[next].copy_from(&self.p);
            }
        }
        let (dn, du) = self.apply(slot);
        UpdateInfo {
            nis: nis + dn,
            rows_used: used + du,
            rows_rejected: rejected,
        }
    }

    fn predict(&mut self, u: &[Real]) {
        let slot = self.k % self.hist_x.len();
        let m = self.hist_u[slot].len();
        self.hist_u[slot].copy_from_slice(&u[..m]);
        self.time_update(slot);
    }

    fn state(&self) -> &[Real] {
        self.x.as_slice()
    }

    fn sd(&self, out: &mut [Real]) {
        let p = if self.kind == KalmanKind::SteadyState {
            &self.posterior
        } else {
            &self.p
        };
        for (i, o) in out.iter_mut().enumerate() {
            *o = p[(i, i)].max(0.0).sqrt();
        }
    }

    fn covariance(&self) -> &DMatrix<Real> {
        if self.kind == KalmanKind::SteadyState {
            &self.posterior
        } else {
            &self.p
        }
    }
}

/// The extended Kalman filter in the loop ([`Estimator`]): [`ExtendedKalman`] on the exact
/// multibody model, its rows the linear sensors of a [`SensorSet`] and then the load cells,
/// with the same handling of missing, multi-rate and late readings as [`KalmanEstimator`]'s
/// time-varying kind: a reading taken at `j < k` is applied at `j` by filtering again from
/// the prior kept at `j` (the whole filter is kept for each of the last `max latency + 1`
/// samples).
///
/// Allocation: unlike the linear filters this allocates every sample (the mechanism's
/// linearization and projection return owned matrices, and a kept prior is a clone of the
/// filter). A time update that fails (the model cannot be integrated from the estimate)
/// leaves the estimate where it was and is counted ([`EkfEstimator::failures`]). With late
/// readings, the NIS of a sample filtered again counts its rows again (a diagnostic).
#[derive(Debug, Clone)]
pub struct EkfEstimator {
    filter: ExtendedKalman,
    initial: ExtendedKalman,
    /// Channel of the suite -> row of the filter's measurement vector (sensors, then cells).
    rows: Vec<Option<usize>>,
    hist_f: Vec<ExtendedKalman>,
    hist_u: Vec<Vec<Real>>,
    hist_y: Vec<Vec<Real>>,
    y: Vec<Real>,
    valid: Vec<bool>,
    k: usize,
    failures: usize,
}

impl EkfEstimator {
    /// The loop's estimator around `filter` (already at its initial estimate); `rows[i]` is
    /// the row of the filter's measurement vector that channel `i` of the run's suite feeds
    /// (`None`: not used), `latency` the largest latency of a used channel, samples.
    pub fn new(
        filter: ExtendedKalman,
        rows: Vec<Option<usize>>,
        latency: usize,
    ) -> Result<Self, EstimateError> {
        let p = Filter::n_measurements(&filter);
        if rows.iter().flatten().any(|&r| r >= p) {
            return Err(EstimateError::Dimension(format!(
                "a channel feeds a row beyond the filter's {p} rows"
            )));
        }
        let depth = latency + 1;
        let m = filter.model().layout().n_inputs();
        Ok(EkfEstimator {
            hist_f: if depth > 1 {
                vec![filter.clone(); depth]
            } else {
                vec![]
            },
            initial: filter.clone(),
            filter,
            rows,
            hist_u: vec![vec![0.0; m]; depth],
            hist_y: vec![vec![Real::NAN; p]; depth],
            y: vec![Real::NAN; p],
            valid: vec![false; p],
            k: 0,
            failures: 0,
        })
    }

    /// The filter.
    pub fn filter(&self) -> &ExtendedKalman {
        &self.filter
    }

    /// Time updates that failed since the last reset (the estimate was kept).
    pub fn failures(&self) -> usize {
        self.failures
    }

    fn depth(&self) -> usize {
        self.hist_y.len()
    }

    fn apply(&mut self, slot: usize) -> UpdateInfo {
        for (i, &v) in self.hist_y[slot].iter().enumerate() {
            self.y[i] = v;
            self.valid[i] = v.is_finite();
        }
        if !self.valid.iter().any(|&v| v) {
            return UpdateInfo {
                nis: 0.0,
                rows_used: 0,
                rows_rejected: 0,
            };
        }
        Filter::measurement_update(&mut self.filter, &self.y, &self.valid)
    }

    fn time_update(&mut self, slot: usize) {
        if Filter::time_update(&mut self.filter, &self.hist_u[slot]).is_err() {
            self.failures += 1;
        }
    }
}

impl Estimator for EkfEstimator {
    fn n_states(&self) -> usize {
        Filter::n_states(&self.filter)
    }

    fn reset(&mut self) {
        self.filter.clone_from(&self.initial);
        for y in &mut self.hist_y {
            y.fill(Real::NAN);
        }
        for u in &mut self.hist_u {
            u.fill(0.0);
        }
        self.filter.set_input(&self.hist_u[0]);
        self.k = 0;
        self.failures = 0;
    }

    fn update(&mut self, k: usize, arrived: &[Option<Reading>]) -> UpdateInfo {
        let depth = self.depth();
        self.k = k;
        let slot = k % depth;
        if depth > 1 {
            self.hist_f[slot].clone_from(&self.filter);
        }
        self.hist_y[slot].fill(Real::NAN);
        let hist_y = &mut self.hist_y;
        let (earliest, rejected) = file_readings(k, depth, arrived, &self.rows, |s, row, v| {
            hist_y[s][row] = v;
        });
        let mut info = UpdateInfo {
            nis: 0.0,
            rows_used: 0,
            rows_rejected: rejected,
        };
        if earliest < k {
            self.filter.clone_from(&self.hist_f[earliest % depth]);
            for j in earliest..k {
                let i = self.apply(j % depth);
                info.nis += i.nis;
                info.rows_used += i.rows_used;
                info.rows_rejected += i.rows_rejected;
                self.time_update(j % depth);
                let next = (j + 1) % depth;
                self.hist_f[next].clone_from(&self.filter);
            }
        }
        let i = self.apply(slot);
        info.nis += i.nis;
        info.rows_used += i.rows_used;
        info.rows_rejected += i.rows_rejected;
        info
    }

    fn predict(&mut self, u: &[Real]) {
        let slot = self.k % self.depth();
        let m = self.hist_u[slot].len();
        self.hist_u[slot].copy_from_slice(&u[..m]);
        self.time_update(slot);
    }

    fn state(&self) -> &[Real] {
        Filter::estimate(&self.filter)
    }

    fn sd(&self, out: &mut [Real]) {
        let p = Filter::covariance(&self.filter);
        for (i, o) in out.iter_mut().enumerate() {
            *o = p[(i, i)].max(0.0).sqrt();
        }
    }

    fn covariance(&self) -> &DMatrix<Real> {
        Filter::covariance(&self.filter)
    }
}
