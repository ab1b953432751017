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

/// Plane search: the summed scalars of a message (`r U'd`, `r d'd`, `r U's`, `r s's`,
/// `r d's`) and the minimized ones (`beta_U`, `beta_V`).
const PLANE_SUMS: usize = 5;
const PLANE_MINS: usize = 2;
/// The largest extrapolation along the previous step the plane search considers.
const BETA_MAX: Real = 10.0;
/// Newton steps of the plane search (each with an exact line search).
const PLANE_STEPS: usize = 30;

/// The largest `beta` in `[0, BETA_MAX]` with `lower <= v + beta s <= upper`.
fn extrapolation_limit(v: &[Real], s: &[Real], lower: Real, upper: Real) -> Real {
    let mut beta = BETA_MAX;
    for (&vj, &sj) in v.iter().zip(s) {
        if sj > 0.0 {
            beta = beta.min((upper - vj) / sj);
        } else if sj < 0.0 {
            beta = beta.min((lower - vj) / sj);
        }
    }
    beta.max(0.0)
}

/// `argmin_{t in [0, 1]}` of a convex piecewise quadratic `phi(t) / 2 = a1 t + a2 t^2 / 2 +
/// sum_k (l1 s_k + rb s_k^2) / 2`, `s_k = max(0, |y_k + t dy_k| - L)`, `ball(k) = (y_k,
/// dy_k)`, exactly: `phi'` is piecewise linear with breakpoints where `|y_k + t dy_k| = L`;
/// from `t = 0` piece by piece to the right, the root of the piece's `phi'` if it lies
/// within the piece, else on to the next breakpoint (at most `2 N + 1` pieces; a jump of
/// `phi'` across zero at a breakpoint returns the breakpoint).
fn min_on_segment(
    a1: Real,
    a2: Real,
    nh: usize,
    l: Real,
    l1: Real,
    rb: Real,
    ball: impl Fn(usize) -> (Real, Real),
) -> Real {
    if !(a2 > 0.0 && a2.is_finite() && a1.is_finite()) {
        return 0.0;
    }
    let mut t: Real = 0.0;
    for _ in 0..2 * nh + 2 {
        // The next breakpoint after t.
        let mut next: Real = 1.0;
        for k in 0..nh {
            let (y, dy) = ball(k);
            if dy != 0.0 {
                for edge in [l, -l] {
                    let tb = (edge - y) / dy;
                    if tb > t && tb < next {
                        next = tb;
                    }
                }
            }
        }
        // phi' / 2 on the piece (t, next), extended linearly, at t; its slope.
        let mid = 0.5 * (t + next);
        let (mut g, mut h) = (a1 + a2 * t, a2);
        for k in 0..nh {
            let (y, dy) = ball(k);
            let ym = y + mid * dy;
            if ym.abs() > l {
                let sg = ym.signum();
                let s = sg * (y + t * dy) - l;
                g += (0.5 * l1 + rb * s) * sg * dy;
                h += rb * dy * dy;
            }
        }
        if !(g.is_finite() && h.is_finite()) {
            return t;
        }
        if g >= 0.0 {
            return t;
        }
        let root = t - g / h;
        if root <= next {
            return root.clamp(0.0, 1.0);
        }
        if next >= 1.0 {
            return 1.0;
        }
        t = next;
    }
    t
}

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
    /// Jacobi with the plane search (momentum): five sums and two minima more.
    momentum: bool,
    /// Plane search: its previous step `U_i^k - U_i^(k-1)` and its copy's `E^k - E^(k-1)`.
    s_u: Vec<Real>,
    s_e: Vec<Real>,
    last_b: Real,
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
        let momentum = Self::extra_entries(settings) == PLANE_SUMS + PLANE_MINS;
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
            momentum,
            s_u: vec![0.0; nh],
            s_e: vec![0.0; n * nh],
            last_b: 0.0,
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
    /// with the line search (`r_i U_i' d_i`, `r_i d_i' d_i`, summed by the sweeps), 7 with
    /// the plane search (those, `r_i U_i' s_i`, `r_i s_i' s_i`, `r_i d_i' s_i` summed, then
    /// the two extrapolation limits `beta_U`, `beta_V`, reduced by the minimum), else 0.
    pub fn extra_entries(settings: &DmpcSettings) -> usize {
        if settings.scheme == Scheme::Jacobi && settings.jacobi_weight.is_none() {
            if settings.jacobi_momentum {
                PLANE_SUMS + PLANE_MINS
            } else {
                2
            }
        } else {
            0
        }
    }

    /// Of the [`Agent::extra_entries`], how many at the end are reduced by the minimum (the
    /// others are summed).
    pub fn min_entries(settings: &DmpcSettings) -> usize {
        if Self::extra_entries(settings) == PLANE_SUMS + PLANE_MINS {
            PLANE_MINS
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

    /// The momentum weight `b` of its last plane search (0 without it).
    pub fn last_momentum(&self) -> Real {
        self.last_b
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
        self.s_u.fill(0.0);
        self.s_e.fill(0.0);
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
            self.plane_extras();
            return 0.0;
        }
        let sol = self.qp.solve();
        self.last_status = sol.status();
        if matches!(
            sol.status(),
            QpStatus::NumericalError | QpStatus::Infeasible
        ) {
            self.plane_extras();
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
            self.plane_extras();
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
        if self.momentum {
            let (a, b) = self.plane_search_step();
            self.last_step = a;
            self.last_b = b;
            let len = self.base.len();
            for ((t, &p), se) in self.total[..len]
                .iter_mut()
                .zip(&self.prev)
                .zip(self.s_e.iter_mut())
            {
                let step = a * (*t - p) + b * *se;
                *se = step;
                *t = p + step;
            }
            self.total[len..].fill(0.0);
            for ((u, &uo), su) in self.u.iter_mut().zip(&self.u_old).zip(self.s_u.iter_mut()) {
                let new = (uo + a * (*u - uo) + b * *su).clamp(self.lower, self.upper);
                *su = new - uo;
                *u = new;
            }
            self.refresh();
            return self.dmax;
        }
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
    /// piecewise quadratic (`sum q (E + a dE)^2 + sum r |U + a d|^2 + ball penalty`),
    /// minimized exactly piece by piece (`min_on_segment`).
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
        min_on_segment(a1, a2, nh, self.half_length, self.l1, self.quadratic, |k| {
            let i = k * n + self.ball;
            (self.prev[i] + self.ref_ball, self.total[i] - self.prev[i])
        })
    }

    /// The plane search's message entries after the line search's two: `r_i U_i' s_i`,
    /// `r_i s_i' s_i`, `r_i d_i' s_i` (`d_i = U_i* - U_i`, `s_i` its previous step) and the
    /// extrapolation limits along `s_i` from `U_i` and from `U_i*`. Reads `u_old` (`U_i`) and
    /// `u` (the candidate `U_i*`, or `U_i` when the local QP failed).
    fn plane_extras(&mut self) {
        if !self.momentum {
            return;
        }
        let (mut s3, mut s4, mut s5): (Real, Real, Real) = (0.0, 0.0, 0.0);
        for ((&uo, &uc), &su) in self.u_old.iter().zip(&self.u).zip(&self.s_u) {
            s3 += self.r * uo * su;
            s4 += self.r * su * su;
            s5 += self.r * (uc - uo) * su;
        }
        let len = self.base.len();
        self.e[len + 2] = s3;
        self.e[len + 3] = s4;
        self.e[len + 4] = s5;
        self.e[len + 5] = extrapolation_limit(&self.u_old, &self.s_u, self.lower, self.upper);
        self.e[len + 6] = extrapolation_limit(&self.u, &self.s_u, self.lower, self.upper);
    }

    /// The plane search: `argmin phi(a, b) = J(U + a d + b s)` over the quadrilateral with
    /// corners `(0, -1)` (`U^(k-1)`), `(1, 0)` (`U*`), `(1, beta_V)`, `(0, beta_U)`, whose
    /// points are convex combinations of plans within the bounds. From the line search's
    /// `(a, 0)`: Newton steps on the quadratic piece of `phi` at the point, minimized over
    /// the quadrilateral, each followed by an exact line search of `phi` towards that
    /// minimizer, so `phi` never rises. On the unconstrained quadratic this is the
    /// conjugate-gradient step preconditioned by the drones' blocks.
    fn plane_search_step(&self) -> (Real, Real) {
        let (n, nh) = (self.pred.n, self.pred.horizon);
        let len = n * nh;
        let t = &self.total[len..len + PLANE_SUMS + PLANE_MINS];
        let (beta_u, beta_v) = (t[5].clamp(0.0, BETA_MAX), t[6].clamp(0.0, BETA_MAX));
        // The quadratic part of phi / 2: g' x + x' H x / 2.
        let (mut ga, mut gb, mut haa, mut hab, mut hbb) = (t[0], t[2], t[1], t[4], t[3]);
        for c in 0..len {
            let q = self.w[c % n];
            let (e, de, se) = (self.prev[c], self.total[c] - self.prev[c], self.s_e[c]);
            ga += q * e * de;
            gb += q * e * se;
            haa += q * de * de;
            hab += q * de * se;
            hbb += q * se * se;
        }
        let (l, rb, l1) = (self.half_length, self.quadratic, self.l1);
        let stage = |k: usize| {
            let i = k * n + self.ball;
            (
                self.prev[i] + self.ref_ball,
                self.total[i] - self.prev[i],
                self.s_e[i],
            )
        };
        let corners = [(0.0, -1.0), (1.0, 0.0), (1.0, beta_v), (0.0, beta_u)];
        let inside = |a: Real, b: Real| {
            (0.0..=1.0).contains(&a) && b >= a - 1.0 && b <= beta_u + a * (beta_v - beta_u)
        };
        let (mut a, mut b) = (self.line_search_step(), 0.0);
        for _ in 0..PLANE_STEPS {
            // Gradient and Hessian of phi / 2 at (a, b).
            let (mut g0, mut g1) = (ga + haa * a + hab * b, gb + hab * a + hbb * b);
            let (mut h00, mut h01, mut h11) = (haa, hab, hbb);
            for k in 0..nh {
                let (y0, dy, sy) = stage(k);
                let y = y0 + a * dy + b * sy;
                let s = y.abs() - l;
                if s > 0.0 {
                    let w = (0.5 * l1 + rb * s) * y.signum();
                    g0 += w * dy;
                    g1 += w * sy;
                    h00 += rb * dy * dy;
                    h01 += rb * dy * sy;
                    h11 += rb * sy * sy;
                }
            }
            let model = |pa: Real, pb: Real| {
                g0 * pa + g1 * pb + 0.5 * (h00 * pa * pa + 2.0 * h01 * pa * pb + h11 * pb * pb)
            };
            // The piece's minimizer over the quadrilateral.
            let det = h00 * h11 - h01 * h01;
            let mut target = None;
            if h00 > 0.0 && det > 1e-12 * h00 * h11 {
                let ta = a - (h11 * g0 - h01 * g1) / det;
                let tb = b - (h00 * g1 - h01 * g0) / det;
                if inside(ta, tb) {
                    target = Some((ta, tb));
                }
            }
            let (ta, tb) = target.unwrap_or_else(|| {
                let mut best = (a, b, 0.0);
                for j in 0..4 {
                    let (v0, v1) = (corners[j], corners[(j + 1) % 4]);
                    let (ea, eb) = (v1.0 - v0.0, v1.1 - v0.1);
                    let (pa, pb) = (v0.0 - a, v0.1 - b);
                    let slope =
                        g0 * ea + g1 * eb + (h00 * pa + h01 * pb) * ea + (h01 * pa + h11 * pb) * eb;
                    let curv = h00 * ea * ea + 2.0 * h01 * ea * eb + h11 * eb * eb;
                    let s = if curv > 0.0 {
                        (-slope / curv).clamp(0.0, 1.0)
                    } else if slope < 0.0 {
                        1.0
                    } else {
                        0.0
                    };
                    let (za, zb) = (v0.0 + s * ea, v0.1 + s * eb);
                    let val = model(za - a, zb - b);
                    if val < best.2 {
                        best = (za, zb, val);
                    }
                }
                (best.0, best.1)
            });
            let (pa, pb) = (ta - a, tb - b);
            if pa.abs().max(pb.abs()) <= 1e-15 {
                break;
            }
            // Exact line search of phi from (a, b) towards the target.
            let a1 = (ga + haa * a + hab * b) * pa + (gb + hab * a + hbb * b) * pb;
            let a2 = haa * pa * pa + 2.0 * hab * pa * pb + hbb * pb * pb;
            let step = min_on_segment(a1, a2, nh, l, l1, rb, |k| {
                let (y0, dy, sy) = stage(k);
                (y0 + a * dy + b * sy, pa * dy + pb * sy)
            });
            if step * pa.abs().max(pb.abs()) <= 1e-15 {
                break;
            }
            a += step * pa;
            b += step * pb;
        }
        (a.clamp(0.0, 1.0), b)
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
