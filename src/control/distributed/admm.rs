//! ADMM's consensus step on the channel: the prox of one stage's team cost in the channel
//! coordinates, in closed form.
//!
//! On [`super::ChannelPrediction`] the team cost of stage `k` is a function of the channel
//! trajectory's stage `W_k` (`q` numbers) alone:
//!
//! ```text
//! g_k(W) = W' Q_r W + 2 h_k' W + phi(v' W),   phi(t) = l1 s + rho_b s^2,   s = max(0, |l_k + t| - L)
//! ```
//!
//! (`v` the row of `V` at the ball's position, `l_k` the ball's predicted position at `W = 0`).
//! The sharing ADMM's consensus step is its prox in the metric `P = V' R V = I + (rho_ball - 1)
//! v v'` (`R` the dense ADMM's penalty weights: `rho_ball` on the ball's rows, 1 elsewhere),
//! `sigma = rho / M`:
//!
//! ```text
//! W = argmin g_k(W) + sigma/2 (W - a)' P (W - a)
//!   <=>  H W = b - phi'(t) v,   H = 2 Q_r + sigma P,   b = sigma P a - 2 h_k,   t = v' W
//! ```
//!
//! With `u = H^-1 b` and `w = H^-1 v` (`gamma = v' w > 0`), `W = u - phi'(t) w`, and the scalar
//! `t` solves `t + gamma phi'(t) = t0`, `t0 = v' u`: monotone and piecewise linear with
//! breakpoints at `l_k + t = +-L`, so
//!
//! ```text
//! t = (t0 - gamma l1 - 2 gamma rho_b (l_k - L)) / (1 + 2 gamma rho_b)   if then l_k + t > L
//! t = (t0 + gamma l1 - 2 gamma rho_b (l_k + L)) / (1 + 2 gamma rho_b)   if then l_k + t < -L
//! t = clamp(t0, -L - l_k, L - l_k)                                         otherwise
//! ```
//!
//! and `phi'(t)` is then `(t0 - t) / gamma` (a subgradient on a breakpoint). `sigma H^-1 P`,
//! `H^-1`, `w` and `gamma` are computed at set-up for every level of `rho` (residual
//! balancing), so a step costs `2 q^2 + 4 q` flops and allocates nothing.

use crate::Real;
use nalgebra::{DMatrix, DVector};

/// The factors of one level of `rho`.
#[derive(Debug, Clone)]
struct Level {
    /// `sigma H^-1 P` (`q x q`, column-major).
    hp: Vec<Real>,
    /// `-2 H^-1` (`q x q`, column-major).
    hh: Vec<Real>,
    /// `w = H^-1 v`.
    w: Vec<Real>,
    /// `gamma = v' H^-1 v`.
    gamma: Real,
}

/// The stage prox of the channel ADMM (module docs), factored for every level of `rho`.
#[derive(Debug, Clone)]
pub struct ChannelProx {
    q: usize,
    v: Vec<Real>,
    /// The metric `P = I + (rho_ball - 1) v v'` (`q x q`, column-major).
    p: Vec<Real>,
    levels: Vec<Level>,
    half_length: Real,
    l1: Real,
    quadratic: Real,
}

impl ChannelProx {
    /// The prox for `Q_r` (`q x q`), the ball's row `v` of `V` (`q`), the ball rows' factor
    /// `rho_ball`, one `sigma = rho / M` per level, the half length `L` and the ball
    /// penalty's weights `l1`, `rho_b`. `None` when `H` is not positive definite (or `v`
    /// not of length `q`).
    pub fn new(
        qr: &DMatrix<Real>,
        v: &[Real],
        rho_ball: Real,
        sigmas: &[Real],
        half_length: Real,
        l1: Real,
        quadratic: Real,
    ) -> Option<Self> {
        let q = qr.nrows();
        if v.len() != q || qr.ncols() != q {
            return None;
        }
        let vv = DVector::from_column_slice(v);
        let p = DMatrix::<Real>::identity(q, q) + &vv * vv.transpose() * (rho_ball - 1.0);
        let levels = sigmas
            .iter()
            .map(|&sigma| {
                let h = qr * 2.0 + &p * sigma;
                let hinv = h.cholesky()?.inverse();
                let w = &hinv * &vv;
                Some(Level {
                    hp: (&hinv * &p * sigma).as_slice().to_vec(),
                    hh: (&hinv * -2.0).as_slice().to_vec(),
                    gamma: vv.dot(&w),
                    w: w.as_slice().to_vec(),
                })
            })
            .collect::<Option<Vec<_>>>()?;
        Some(ChannelProx {
            q,
            v: v.to_vec(),
            p: p.as_slice().to_vec(),
            levels,
            half_length,
            l1,
            quadratic,
        })
    }

    /// The metric `P` (`q x q`, column-major, symmetric).
    pub fn metric(&self) -> &[Real] {
        &self.p
    }

    /// `out = argmin_W g(W) + sigma/2 (W - a)' P (W - a)` at `level` (module docs), `g(W) = W'
    /// Q_r W + 2 h'W + phi(l + v'W)`; `a`, `h`, `out`: `q` each.
    ///
    /// # Panics
    /// When `level` is not below the number of `sigmas` given to [`ChannelProx::new`].
    pub fn solve(&self, level: usize, a: &[Real], h: &[Real], l: Real, out: &mut [Real]) {
        let q = self.q;
        let lv = &self.levels[level];
        out.fill(0.0);
        for (c, (&ac, &hc)) in a.iter().zip(h).enumerate() {
            let (cp, ch) = (&lv.hp[c * q..(c + 1) * q], &lv.hh[c * q..(c + 1) * q]);
            for ((o, &x), &y) in out.iter_mut().zip(cp).zip(ch) {
                *o += x * ac + y * hc;
            }
        }
        let t0: Real = self.v.iter().zip(out.iter()).map(|(a, b)| a * b).sum();
        let (g, big_l) = (lv.gamma, self.half_length);
        let (l1, rb) = (self.l1, self.quadratic);
        let den = 1.0 + 2.0 * g * rb;
        let up = (t0 - g * l1 - 2.0 * g * rb * (l - big_l)) / den;
        let down = (t0 + g * l1 - 2.0 * g * rb * (l + big_l)) / den;
        let t = if l + up > big_l {
            up
        } else if l + down < -big_l {
            down
        } else {
            t0.clamp(-big_l - l, big_l - l)
        };
        let slope = (t0 - t) / g;
        if slope != 0.0 {
            for (o, &w) in out.iter_mut().zip(&lv.w) {
                *o -= slope * w;
            }
        }
    }
}

/// One component of the sharing ADMM's consensus and scaled dual updates (Boyd et al. 2011,
/// 7.3, over-relaxed as their 3.4.3), after the prox gave the new consensus `w`: `z <- w`,
/// `d <- d + e_hat - w` (`e_hat = alpha e + (1 - alpha) z^k`, `e` the drones' sum), with
/// residual balancing's sums (`|e - w|^2`, and `dx'v`, `v'v` of the dual residual, `dx = (e -
/// e_last) / M`, `v = dx - (w - z^k) / M`) when `balance`; returns `|e - w|`.
#[allow(clippy::too_many_arguments)]
#[inline]
pub(super) fn consensus_update(
    e: Real,
    e_last: Real,
    e_hat: Real,
    w: Real,
    z: &mut Real,
    d: &mut Real,
    m: Real,
    balance: Option<&mut [Real; 3]>,
) -> Real {
    if let Some(acc) = balance {
        let dx = (e - e_last) / m;
        let v = dx - (w - *z) / m;
        acc[1] += dx * v;
        acc[2] += v * v;
        acc[0] += (e - w) * (e - w);
    }
    *z = w;
    *d += e_hat - w;
    (e - w).abs()
}
