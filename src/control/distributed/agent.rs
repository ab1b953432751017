//! One drone's controller: its plan, its local QP, its copy of the team's prediction.

use super::prediction::TeamPrediction;
use super::{DmpcError, DmpcSettings, Scheme};
use crate::model::{Quantity, StateLayout};
use crate::qp::{QpProblem, QpSettings, QpStatus, RowSoftness};
use crate::Real;
use nalgebra::{DMatrix, DVector};
use std::sync::Arc;

/// The smallest L1 weight handed to the QP for the soft ball bound (it needs one > 0): it
/// moves the optimum by at most `1e-12 / rho`.
const MIN_L1: Real = 1e-12;

/// The controller object of drone `i` (0-based).
///
/// It reads from the team's state only its own components (`z_i'`, `phi_i'`, `z_i`,
/// `phi_i`) and the load's (`x'`, `x`): [`Agent::reads`]. It owns its input plan
/// `U_i = (u_i,0 .. u_i,N-1)`, its columns of the team's prediction (`Gamma_i`, and the columns
/// of `Phi` of the states it reads), its local QP, and its copy of the team's predicted
/// error trajectory `E` as the last exchange left it.
#[derive(Debug, Clone)]
pub struct Agent {
    index: usize,
    scheme: Scheme,
    pred: Arc<TeamPrediction>,
    own: [usize; 4],
    load: [usize; 2],
    ball: usize,
    half_length: Real,
    /// Cost weight per state of this drone's objective (`Q`, or `Q` on its own and the
    /// load's states for the non-cooperative scheme).
    w: Vec<Real>,
    /// `Q` of the team (ADMM's shared cost).
    q: Vec<Real>,
    lower: Real,
    upper: Real,
    l1: Real,
    quadratic: Real,
    rho: Real,
    relax: Real,
    /// Its input weight `r_i`.
    r: Real,
    step_weight: Real,
    /// Jacobi with the exact line search: the message carries two scalars more.
    line_search: bool,
    /// Line search: the plan, the contribution and `E` before the candidate step, and the
    /// candidate's largest change.
    u_old: Vec<Real>,
    prev: Vec<Real>,
    dmax: Real,
    last_step: Real,
    /// `Gamma_i' W Gamma_i` (`W`: `w`, or the identity for ADMM).
    gram: DMatrix<Real>,
    gb: DMatrix<Real>,
    qp: QpProblem,
    /// Local law: gains on the states it reads.
    k_own: [Real; 6],
    u: Vec<Real>,
    base: Vec<Real>,
    e: Vec<Real>,
    total: Vec<Real>,
    tmp: Vec<Real>,
    g: Vec<Real>,
    f: Vec<Real>,
    lo: Vec<Real>,
    hi: Vec<Real>,
    zbar: Vec<Real>,
    dual: Vec<Real>,
    ref_ball: Real,
    cold: bool,
    last_status: QpStatus,
}

impl Agent {
    /// The agent of drone `index` on the team prediction, with the team's LQR gain `k`
    /// (`M x n`) for its local law.
    pub(super) fn new(
        index: usize,
        pred: Arc<TeamPrediction>,
        settings: &DmpcSettings,
        lower: Real,
        upper: Real,
        half_length: Real,
        k: &DMatrix<Real>,
    ) -> Result<Self, DmpcError> {
        let (n, nh, m) = (pred.n, pred.horizon, pred.m);
        let layout = StateLayout::new(m);
        let own = Self::own_states(layout, index);
        let load = [
            layout.rate(Quantity::BallPosition),
            layout.position(Quantity::BallPosition),
        ];
        let ball = layout.position(Quantity::BallPosition);
        let q = settings.q.clone();
        let w = match settings.scheme {
            Scheme::NonCooperative => (0..n)
                .map(|c| {
                    if own.contains(&c) || load.contains(&c) {
                        q[c]
                    } else {
                        0.0
                    }
                })
                .collect(),
            _ => q.clone(),
        };
        let r = settings.r[index];
        let gram = match settings.scheme {
            Scheme::Admm => pred.gram(index, &vec![1.0; n]),
            _ => pred.gram(index, &w),
        };
        let gb = pred.rows_of(index, ball);
        let l1 = settings.ball_l1.max(MIN_L1);
        let quadratic = settings.ball_quadratic;
        let qs = QpSettings::default();
        let ident = DMatrix::<Real>::identity(nh, nh);
        let qp = match settings.scheme {
            Scheme::Admm => {
                let h = &ident * (2.0 * r) + &gram * settings.rho;
                QpProblem::new(
                    h,
                    DVector::zeros(nh),
                    ident.clone(),
                    vec![lower; nh],
                    vec![upper; nh],
                    vec![RowSoftness::Hard; nh],
                    qs,
                )
            }
            _ => {
                let h = (&gram + &ident * r) * 2.0;
                let mut g = DMatrix::zeros(2 * nh, nh);
                g.view_mut((0, 0), (nh, nh)).copy_from(&ident);
                g.view_mut((nh, 0), (nh, nh)).copy_from(&gb);
                let mut lo = vec![lower; nh];
                lo.extend(vec![-half_length; nh]);
                let mut hi = vec![upper; nh];
                hi.extend(vec![half_length; nh]);
                let mut soft = vec![RowSoftness::Hard; nh];
                soft.extend(vec![RowSoftness::Soft { l1, quadratic }; nh]);
                QpProblem::new(h, DVector::zeros(nh), g, lo, hi, soft, qs)
            }
        }
        .map_err(|e| DmpcError::Local {
            drone: index + 1,
            message: e.to_string(),
        })?;
        let mut k_own = [0.0; 6];
        for (s, &c) in own.iter().chain(load.iter()).enumerate() {
            k_own[s] = k[(index, c)];
        }
        let line_search = Self::extra_entries(settings) > 0;
        let len = n * nh + Self::extra_entries(settings);
        Ok(Agent {
            index,
            scheme: settings.scheme,
            pred,
            own,
            load,
            ball,
            half_length,
            w,
            q,
            lower,
            upper,
            l1,
            quadratic,
            rho: settings.rho,
            relax: settings.relaxation,
            r,
            line_search,
            u_old: vec![0.0; nh],
            prev: vec![0.0; len],
            dmax: 0.0,
            last_step: 0.0,
            step_weight: settings.jacobi_weight.unwrap_or(1.0 / m as Real),
            gram,
            gb,
            qp,
            k_own,
            u: vec![0.0; nh],
            base: vec![0.0; n * nh],
            e: vec![0.0; len],
            total: vec![0.0; len],
            tmp: vec![0.0; n * nh],
            g: vec![0.0; nh],
            f: vec![0.0; nh],
            lo: vec![0.0; 2 * nh],
            hi: vec![0.0; 2 * nh],
            zbar: vec![0.0; n * nh],
            dual: vec![0.0; n * nh],
            ref_ball: 0.0,
            cold: true,
            last_status: QpStatus::Solved,
        })
    }

    /// Numbers a message carries beyond the `n N` of the predicted trajectory: 2 for Jacobi
    /// with the line search (`r_i U_i' d_i`, `r_i d_i' d_i`, summed by the sweeps), else 0.
    pub fn extra_entries(settings: &DmpcSettings) -> usize {
        if settings.scheme == Scheme::Jacobi && settings.jacobi_weight.is_none() {
            2
        } else {
            0
        }
    }

    /// Number of states `n` of the team.
    pub fn n_states(&self) -> usize {
        self.pred.n
    }

    /// The step of its last Jacobi line search (`a` in `[0, 1]`).
    pub fn last_step(&self) -> Real {
        self.last_step
    }

    /// State indices of drone `i`'s own components: `z_i'`, `phi_i'`, `z_i`, `phi_i`.
    pub fn own_states(layout: StateLayout, i: usize) -> [usize; 4] {
        [
            layout.rate(Quantity::Altitude(i)),
            layout.rate(Quantity::CableAngle(i)),
            layout.position(Quantity::Altitude(i)),
            layout.position(Quantity::CableAngle(i)),
        ]
    }

    /// The state indices this drone reads: its own four, then the load's `x'`, `x`.
    pub fn reads(&self) -> [usize; 6] {
        let [a, b, c, d] = self.own;
        [a, b, c, d, self.load[0], self.load[1]]
    }

    /// Forgets the plan and the dual copies (a new run).
    pub fn reset(&mut self) {
        self.u.fill(0.0);
        self.zbar.fill(0.0);
        self.dual.fill(0.0);
        self.cold = true;
        self.qp.reset();
    }

    /// Starts a sample from the components it reads of `x` and `x_ref`: its contribution
    /// to `E` without inputs, `Phi_S (x_S) + Phi_L x_L / M - (x_ref,S + x_ref,L / M)` at every
    /// stage, and its plan (the previous one shifted by a stage when `warm`, else zero
    /// clipped to the bounds).
    pub fn begin(&mut self, x: &[Real], x_ref: &[Real], warm: bool) {
        let (n, nh) = (self.pred.n, self.pred.horizon);
        let share = 1.0 / self.pred.m as Real;
        self.base.fill(0.0);
        let phi = &self.pred.phi;
        for (s, &c) in self.reads().iter().enumerate() {
            let scale = if s < 4 { 1.0 } else { share };
            let xc = x[c] * scale;
            let rc = x_ref[c] * scale;
            let col = phi.column(c);
            for (b, &p) in self.base.iter_mut().zip(col.iter()) {
                *b += p * xc;
            }
            for k in 0..nh {
                self.base[k * n + c] -= rc;
            }
        }
        self.ref_ball = x_ref[self.ball];
        if warm && !self.cold {
            self.u.rotate_left(1);
            let last = self.u[nh.saturating_sub(2).min(nh - 1)];
            self.u[nh - 1] = last;
            super::network::shift_stages(&self.zbar, 1, n, &mut self.tmp);
            std::mem::swap(&mut self.zbar, &mut self.tmp);
            super::network::shift_stages(&self.dual, 1, n, &mut self.tmp);
            std::mem::swap(&mut self.dual, &mut self.tmp);
        } else {
            self.u.fill(0.0);
            self.zbar.fill(0.0);
            self.dual.fill(0.0);
            self.qp.reset();
        }
        for v in &mut self.u {
            *v = v.clamp(self.lower, self.upper);
        }
        self.refresh();
    }

    /// `e_i = base + Gamma_i U_i`.
    fn refresh(&mut self) {
        let len = self.base.len();
        self.pred.apply(self.index, &self.u, &mut self.e[..len]);
        self.e[len..].fill(0.0);
        for (e, b) in self.e.iter_mut().zip(&self.base) {
            *e += b;
        }
    }

    /// Its contribution `e_i` to the team's predicted error trajectory.
    pub fn contribution(&self) -> &[Real] {
        &self.e
    }

    /// Where the exchange writes the team sum `E`.
    pub fn total_mut(&mut self) -> &mut [Real] {
        &mut self.total
    }

    /// Its copy of the team's predicted error trajectory `E`.
    pub fn total(&self) -> &[Real] {
        &self.total
    }

    /// Its plan `U_i`.
    pub fn plan(&self) -> &[Real] {
        &self.u
    }

    /// The input it applies now, `u_i,0`.
    pub fn first_input(&self) -> Real {
        self.u[0]
    }

    /// The ball's reference position (read at the last sample).
    pub fn ball_reference(&self) -> Real {
        self.ref_ball
    }

    /// Status of its last local QP.
    pub fn last_status(&self) -> QpStatus {
        self.last_status
    }

    /// After the first exchange of a sample: a cold ADMM starts its consensus copy at `E`.
    pub fn after_first_exchange(&mut self) {
        if self.scheme == Scheme::Admm && self.cold {
            self.zbar.copy_from_slice(&self.total);
            self.dual.fill(0.0);
        }
        self.cold = false;
    }

    /// One local update from its copy of `E`; returns the largest change of its plan.
    pub fn iterate(&mut self) -> Real {
        let nh = self.pred.horizon;
        let n = self.pred.n;
        if self.line_search {
            // The state before the candidate; if the local QP fails below, the candidate is
            // the current plan (`d_i = 0`, its contribution unchanged).
            self.u_old.copy_from_slice(&self.u);
            self.prev.copy_from_slice(&self.total);
            self.dmax = 0.0;
        }
        match self.scheme {
            Scheme::Jacobi | Scheme::NonCooperative => {
                for ((t, &e), &w) in self
                    .tmp
                    .iter_mut()
                    .zip(&self.total)
                    .zip(self.w.iter().cycle())
                {
                    *t = w * e;
                }
                self.pred
                    .apply_transpose(self.index, &self.tmp, &mut self.g);
                // f = 2 Gamma' W E - 2 (Gamma' W Gamma) U
                for j in 0..nh {
                    let gu: Real = (0..nh).map(|l| self.gram[(j, l)] * self.u[l]).sum();
                    self.f[j] = 2.0 * (self.g[j] - gu);
                }
                for k in 0..nh {
                    let gbu: Real = (0..=k).map(|j| self.gb[(k, j)] * self.u[j]).sum();
                    let c = self.total[k * n + self.ball] + self.ref_ball - gbu;
                    self.lo[k] = self.lower;
                    self.hi[k] = self.upper;
                    self.lo[nh + k] = -self.half_length - c;
                    self.hi[nh + k] = self.half_length - c;
                }
            }
            Scheme::Admm => {
                // c = (E - W + D) / M;  f = rho Gamma' c - rho (Gamma' Gamma) U
                let inv_m = 1.0 / self.pred.m as Real;
                for (((t, &e), &z), &d) in self
                    .tmp
                    .iter_mut()
                    .zip(&self.total)
                    .zip(&self.zbar)
                    .zip(&self.dual)
                {
                    *t = (e - z + d) * inv_m;
                }
                self.pred
                    .apply_transpose(self.index, &self.tmp, &mut self.g);
                for j in 0..nh {
                    let gu: Real = (0..nh).map(|l| self.gram[(j, l)] * self.u[l]).sum();
                    self.f[j] = self.rho * (self.g[j] - gu);
                }
                for k in 0..nh {
                    self.lo[k] = self.lower;
                    self.hi[k] = self.upper;
                }
            }
        }
        let rows = self.qp.n_rows();
        // The QP's data are valid by construction (finite f, ordered bounds) unless the
        // state was not finite; then keep the plan.
        if self.qp.set_f(&self.f).is_err()
            || self
                .qp
                .set_bounds(&self.lo[..rows], &self.hi[..rows])
                .is_err()
        {
            self.last_status = QpStatus::NumericalError;
            return 0.0;
        }
        let sol = self.qp.solve();
        self.last_status = sol.status();
        if matches!(
            sol.status(),
            QpStatus::NumericalError | QpStatus::Infeasible
        ) {
            return 0.0;
        }
        let z = sol.z();
        if self.line_search {
            // The candidate U_i*: its contribution goes out with r_i U_i' d_i and
            // r_i d_i' d_i; the step is taken after the exchange (after_exchange).
            let (mut s1, mut s2, mut dmax): (Real, Real, Real) = (0.0, 0.0, 0.0);
            for (u, &zj) in self.u.iter_mut().zip(z) {
                let new = zj.clamp(self.lower, self.upper);
                let d = new - *u;
                s1 += self.r * *u * d;
                s2 += self.r * d * d;
                dmax = dmax.max(d.abs());
                *u = new;
            }
            self.refresh();
            let len = self.base.len();
            self.e[len] = s1;
            self.e[len + 1] = s2;
            self.dmax = dmax;
            return 0.0;
        }
        let a = match self.scheme {
            Scheme::Jacobi => self.step_weight,
            _ => 1.0,
        };
        let mut change: Real = 0.0;
        for (u, &zj) in self.u.iter_mut().zip(z) {
            let new = (*u + a * (zj - *u)).clamp(self.lower, self.upper);
            change = change.max((new - *u).abs());
            *u = new;
        }
        self.refresh();
        change
    }

    /// After an exchange, ADMM's consensus and dual updates from the new `E`; returns the
    /// primal residual `max |E - W|` (0 for the other schemes).
    ///
    /// Jacobi with the line search: the exchange brought the candidates' sum `E*` and the
    /// two scalars; the step `a` minimizes the team cost on `E + a (E* - E)` over `[0, 1]`,
    /// then `U_i <- U_i + a (U_i* - U_i)`, `E <- E + a (E* - E)`; returns `max |U_i* - U_i|`
    /// (the distance to its block optimum, zero exactly at the team optimum).
    pub fn after_exchange(&mut self) -> Real {
        if self.line_search {
            let a = self.line_search_step();
            self.last_step = a;
            let len = self.base.len();
            for (t, &p) in self.total[..len].iter_mut().zip(&self.prev) {
                *t = p + a * (*t - p);
            }
            self.total[len..].fill(0.0);
            for (u, &uo) in self.u.iter_mut().zip(&self.u_old) {
                *u = (uo + a * (*u - uo)).clamp(self.lower, self.upper);
            }
            self.refresh();
            return self.dmax;
        }
        if self.scheme != Scheme::Admm {
            return 0.0;
        }
        let (n, m) = (self.pred.n, self.pred.m as Real);
        let sigma = self.rho / m;
        let relax = self.relax;
        let mut residual: Real = 0.0;
        for c in 0..self.total.len() {
            let comp = c % n;
            // Over-relaxed: E^ = alpha E + (1 - alpha) W (Boyd et al. 2011, 3.4.3).
            let e_hat = relax * self.total[c] + (1.0 - relax) * self.zbar[c];
            let a = self.dual[c] + e_hat;
            let q = self.q[comp];
            let w = if comp == self.ball {
                self.ball_prox(a, q, sigma)
            } else {
                sigma * a / (2.0 * q + sigma)
            };
            self.zbar[c] = w;
            self.dual[c] += e_hat - w;
            residual = residual.max((self.total[c] - w).abs());
        }
        residual
    }

    /// The exact line search: `argmin_{a in [0, 1]} phi(a)`, `phi(a) = J(U + a d)`, a convex
    /// piecewise quadratic (`sum q (E + a dE)^2 + sum r |U + a d|^2 + ball penalty`), by
    /// Newton steps on `phi'` safeguarded by bisection (at most 100 steps).
    fn line_search_step(&self) -> Real {
        let (n, nh) = (self.pred.n, self.pred.horizon);
        let len = n * nh;
        let (s1, s2) = (self.total[len], self.total[len + 1]);
        let (mut a2, mut a1) = (s2, s1);
        for c in 0..len {
            let de = self.total[c] - self.prev[c];
            let q = self.w[c % n];
            a2 += q * de * de;
            a1 += q * self.prev[c] * de;
        }
        let (l, rb, l1) = (self.half_length, self.quadratic, self.l1);
        // phi'(t) / 2 and phi''(t) / 2.
        let dphi = |t: Real| {
            let (mut g, mut h) = (a1 + a2 * t, a2);
            for k in 0..nh {
                let i = k * n + self.ball;
                let dx = self.total[i] - self.prev[i];
                let y = self.prev[i] + self.ref_ball + t * dx;
                let s = y.abs() - l;
                if s > 0.0 {
                    g += (0.5 * l1 + rb * s) * y.signum() * dx;
                    h += rb * dx * dx;
                }
            }
            (g, h)
        };
        if !(a2 > 0.0 && a2.is_finite()) || dphi(0.0).0 >= 0.0 {
            return 0.0;
        }
        if dphi(1.0).0 <= 0.0 {
            return 1.0;
        }
        let (mut lo, mut hi) = (0.0, 1.0);
        let mut t = (-a1 / a2).clamp(0.0, 1.0);
        for _ in 0..100 {
            let (g, h) = dphi(t);
            if g == 0.0 {
                return t;
            }
            if g < 0.0 {
                lo = t;
            } else {
                hi = t;
            }
            let next = t - g / h;
            let next = if next > lo && next < hi {
                next
            } else {
                0.5 * (lo + hi)
            };
            if (next - t).abs() <= 1e-15 || hi - lo <= 1e-15 {
                return next;
            }
            t = next;
        }
        t
    }

    /// `argmin_w q w^2 + l1 s + rho_b s^2 + sigma/2 (w - a)^2`, `s = max(0, |w + ref| - L)`.
    fn ball_prox(&self, a: Real, q: Real, sigma: Real) -> Real {
        let (l, r, l1, rb) = (self.half_length, self.ref_ball, self.l1, self.quadratic);
        let phi = |w: Real| {
            let s = ((w + r).abs() - l).max(0.0);
            q * w * w + l1 * s + rb * s * s + 0.5 * sigma * (w - a) * (w - a)
        };
        let den = 2.0 * q + 2.0 * rb + sigma;
        let up = ((sigma * a - l1 - 2.0 * rb * (r - l)) / den).max(l - r);
        let down = ((sigma * a + l1 - 2.0 * rb * (r + l)) / den).min(-l - r);
        let mid = (sigma * a / (2.0 * q + sigma)).clamp(-l - r, l - r);
        let mut best = mid;
        for c in [up, down] {
            if phi(c) < phi(best) {
                best = c;
            }
        }
        best
    }

    /// Its local law: the team LQR's row of this drone on the states it reads, clipped.
    pub fn local_law(&self, x: &[Real], x_ref: &[Real]) -> Real {
        let u: Real = self
            .reads()
            .iter()
            .zip(&self.k_own)
            .map(|(&c, &k)| -k * (x[c] - x_ref[c]))
            .sum();
        if u.is_finite() {
            u.clamp(self.lower, self.upper)
        } else {
            0.0
        }
    }
}
