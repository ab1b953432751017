//! One drone's controller: its plan, its local QP, its copy of the team's prediction.

use super::admm::{consensus_update, ChannelProx};
use super::channel::ChannelPrediction;
use super::prediction::{markov_transpose, TeamPrediction};
use super::{DmpcError, DmpcSettings, Scheme};
use crate::model::{Quantity, StateLayout};
use crate::qp::{QpProblem, QpSettings, QpStatus, RowSoftness};
use crate::Real;
use nalgebra::{DMatrix, DVector};
use std::sync::Arc;

/// The smallest L1 weight handed to the QP for the soft ball bound (it needs one > 0): it
/// moves the optimum by at most `1e-12 / rho`.
const MIN_L1: Real = 1e-12;

/// Accelerated ADMM: a round whose combined residual is not below `ETA` times the last
/// restarts the extrapolation (Goldstein, O'Donoghue, Setzer, Baraniuk 2014, algorithm 8).
const ETA: Real = 0.999;

/// Conjugate directions (`jacobi_momentum`): the summed scalars of a message (`g'd`,
/// `g'd_prev`, `g'p_prev`, `r d'd`, `r d'p_prev`, `r p_prev'p_prev`, `g` the half gradient)
/// and the minimized ones (the extrapolation limits `c`, `b_U`, `b_V`, `b_W`).
const CONJ_SUMS: usize = 6;
const CONJ_MINS: usize = 4;
/// The largest extrapolation (along `d` beyond the block optima, along the previous
/// direction from the hull's corners) the conjugate search considers; the input bounds
/// limit it first wherever an input moves.
const CONJ_MAX: Real = 1e3;
/// Accelerated Jacobi: `grad' d / 2`, `r d'd`, `r |Y|^2`, `r Y'd`, `grad' s / 2` summed,
/// `-a_lo` by the minimum.
const ACCEL_ENTRIES: usize = 6;

/// The largest `beta` in `[0, max]` with `lower - SLACK <= v + beta s <= upper + SLACK` for
/// every pair `(v, s)` (`v` within the bounds). The slack keeps an input that sits on its
/// bound with a round-off move `s` (1e-16 N) from blocking everyone's extrapolation; the
/// step's plan is clipped to the bounds (so its copy of `E` is off by at most `SLACK` per
/// input times the prediction's gain).
fn extrapolation_limit(
    pairs: impl Iterator<Item = (Real, Real)>,
    lower: Real,
    upper: Real,
    max: Real,
) -> Real {
    let mut beta = max;
    for (vj, sj) in pairs {
        if sj > 0.0 {
            beta = beta.min((upper + SLACK - vj) / sj);
        } else if sj < 0.0 {
            beta = beta.min((lower - SLACK - vj) / sj);
        }
    }
    beta.max(0.0)
}

/// Conjugate directions: every `CONJ_REFRESH`-th round of a sample the drones send their
/// contributions at the current plans instead of a candidate, so every copy of `E(U)` is
/// summed afresh (steps beyond 1 amplify a copy's round-off, `E(U^(k+1)) = (1 - a) E(U^k) +
/// a E(V^k) + ..`), and the directions restart.
const CONJ_REFRESH: u32 = 25;

/// A local QP's input within `SNAP` N of its bound is put on it (the QP stops within 1e-10 of
/// an active bound, either side): an input resting on its bound then has `d = 0` exactly, not a
/// round-off move whose product with that input's large gradient (its bound's multiplier,
/// 1e2 N) swamps the slope `g'd` near the optimum (1e-13) and stalled the accelerated and
/// conjugate searches at 1e-5 to 1e-4 N.
const SNAP: Real = 1e-9;

/// `v` clipped to `[lower, upper]`, on the bound when within [`SNAP`] of it.
fn snap(v: Real, lower: Real, upper: Real) -> Real {
    let v = v.clamp(lower, upper);
    if upper - v <= SNAP {
        upper
    } else if v - lower <= SNAP {
        lower
    } else {
        v
    }
}

/// How far, N, the conjugate search's extrapolation limits let an input pass its bound
/// before the plan is clipped back ([`extrapolation_limit`]).
const SLACK: Real = 1e-10;

/// The next breakpoint after `t` (at most 1) of a stage-wise ball penalty along a line:
/// the least `tb` in `(t, 1)` with `|y_k + tb dy_k| = l`, `ball(k) = (y_k, dy_k)`, else 1.
fn next_breakpoint(t: Real, nh: usize, l: Real, ball: &impl Fn(usize) -> (Real, Real)) -> Real {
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
    next
}

/// The largest `a` with `(a, a beta)` in the hull of `(0, 0)`, `(1 + c, 0)`, `(0, b_u)`,
/// `(1, b_v)`, `(1 + c, b_w)` (under the chain through the last three; `beta > 0`).
fn hull_limit(beta: Real, c: Real, b_u: Real, b_v: Real, b_w: Real) -> Real {
    let den = beta - (b_v - b_u);
    let a1 = if den > 0.0 { b_u / den } else { Real::INFINITY };
    if a1 <= 1.0 {
        return a1.max(0.0);
    }
    if c <= 0.0 {
        return 1.0;
    }
    let den = beta - (b_w - b_v) / c;
    let a2 = if den > 0.0 {
        1.0 + (b_v - beta) / den
    } else {
        Real::INFINITY
    };
    a2.clamp(1.0, 1.0 + c)
}

/// `argmin_{t in [from, 1]}` (`0 <= from <= 1`) of a convex piecewise quadratic `phi(t) / 2 = a1 t + a2 t^2 / 2 +
/// sum_k (l1 s_k + rb s_k^2) / 2`, `s_k = max(0, |y_k + t dy_k| - L)`, `ball(k) = (y_k,
/// dy_k)`, exactly: `phi'` is piecewise linear with breakpoints where `|y_k + t dy_k| = L`;
/// from `t = from` piece by piece to the right, the root of the piece's `phi'` if it lies
/// within the piece, else on to the next breakpoint (at most `2 N + 1` pieces; a jump of
/// `phi'` across zero at a breakpoint returns the breakpoint).
#[allow(clippy::too_many_arguments)]
fn min_on_segment(
    from: Real,
    a1: Real,
    a2: Real,
    nh: usize,
    l: Real,
    l1: Real,
    rb: Real,
    ball: impl Fn(usize) -> (Real, Real),
) -> Real {
    if !(a2 > 0.0 && a2.is_finite() && a1.is_finite()) {
        return from;
    }
    let mut t: Real = from;
    for _ in 0..2 * nh + 2 {
        let next = next_breakpoint(t, nh, l, &ball);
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
            return root.clamp(from, 1.0);
        }
        if next >= 1.0 {
            return 1.0;
        }
        t = next;
    }
    t
}

/// [`min_on_segment`] with the slope at `t = 0` given: `g0 = phi'(0+) / 2` (accurate, from the
/// drones' gradients), the pieces' slopes as `g0` plus the change since `0+`, stage by stage
/// (`rb t dy^2` on a stage active with the same sign at both, else the two slopes), so the
/// large terms `q E dE` that cancel near the optimum are never summed.
#[allow(clippy::too_many_arguments)]
fn min_on_segment_sloped(
    from: Real,
    g0: Real,
    a2: Real,
    nh: usize,
    l: Real,
    l1: Real,
    rb: Real,
    ball: impl Fn(usize) -> (Real, Real),
) -> Real {
    if !(a2 > 0.0 && a2.is_finite() && g0.is_finite()) {
        return from;
    }
    // The slope of stage k's penalty / 2 on a piece where it is active with sign sg, at t.
    let slope =
        |y: Real, dy: Real, sg: Real, t: Real| (0.5 * l1 + rb * (sg * (y + t * dy) - l)) * sg * dy;
    let active0 = |y: Real, dy: Real| {
        if y.abs() > l || (y.abs() == l && y * dy > 0.0) {
            y.signum()
        } else {
            0.0
        }
    };
    let mut t: Real = from;
    for _ in 0..2 * nh + 2 {
        let next = next_breakpoint(t, nh, l, &ball);
        let mid = 0.5 * (t + next);
        let (mut g, mut h) = (g0 + a2 * t, a2);
        for k in 0..nh {
            let (y, dy) = ball(k);
            let ym = y + mid * dy;
            let sg = if ym.abs() > l { ym.signum() } else { 0.0 };
            let sg0 = active0(y, dy);
            if sg != 0.0 {
                h += rb * dy * dy;
            }
            if sg != 0.0 && sg == sg0 {
                g += rb * t * dy * dy;
            } else {
                if sg != 0.0 {
                    g += slope(y, dy, sg, t);
                }
                if sg0 != 0.0 {
                    g -= slope(y, dy, sg0, 0.0);
                }
            }
        }
        if !(g.is_finite() && h.is_finite()) || g >= 0.0 {
            return t;
        }
        let root = t - g / h;
        if root <= next {
            return root.clamp(from, 1.0);
        }
        if next >= 1.0 {
            return 1.0;
        }
        t = next;
    }
    t
}

/// A drone's part of the channel prediction (Jacobi on [`ChannelPrediction`]): its
/// message is, stage by stage, its contribution `c_i,k` to the channel trajectory `W_k`
/// and its term of the cost offset `h_k` (`q` numbers each), then its constant `c0_i`, then
/// the scheme's scalars; the team sums give `W`, `h`, `c0`, from which `E_k = L_k + V W_k`
/// is never formed: the gradient is `Gamma_r,i' ((I (x) Q_r) W + h)`, the line search's
/// sums `h'dW + W'Q_r dW` and `dW'Q_r dW`, the ball's rows `l_k + v_x' W_k`.
#[derive(Debug, Clone)]
struct ChannelPart {
    pred: Arc<ChannelPrediction>,
    /// Channel dimension `q`.
    q: usize,
    /// `c_i` at `U_i = 0` this sample (`q N`): `G_k (V_i' x_i + V_L' x_L / M)`.
    base: Vec<Real>,
    /// `h_i + h_L / M` (`q N`) and `c0_i + c0_L / M` of this sample.
    h: Vec<Real>,
    c0: Real,
    /// The ball's predicted position at `W = 0` (`N`): `(Lambda_L^k x_L)_x - x_ref,L + x_ref`
    /// (the reference added back), and `V`'s row at the ball's position (`q`).
    ball0: Vec<Real>,
    vball: Vec<Real>,
    /// `y = (I (x) Q_r) W + h` at the round's `W` (`q N`).
    y: Vec<Real>,
    /// Scratch: `2 N` (the ball's block error), `N` twice (the line search's ball rows).
    scratch: Vec<Real>,
    yb: Vec<Real>,
    dyb: Vec<Real>,
    /// ADMM: the prox's argument and result of a stage (`q` each), and the stage prox.
    a: Vec<Real>,
    znew: Vec<Real>,
    prox: Option<ChannelProx>,
}

/// Which of ADMM's `q N` histories [`Agent::copy_channel_w`] fills.
#[derive(Debug, Clone, Copy)]
enum Which {
    Own,
    Team,
    Consensus,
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
    /// Jacobi with conjugate directions (`jacobi_momentum`): six sums and four minima more.
    momentum: bool,
    /// Accelerated Jacobi: `r_i |Y_i|^2` and `-a_lo,i` (the minimum) more.
    accel: bool,
    /// Accelerated Jacobi: the plan `U^k` and `U^(k-1)`, the copies `E(U^k)`, `E(U^(k-1))`
    /// (`U` and `total` hold `Y`, `E(Y)` during a round), the extrapolation `beta` of the
    /// next round, Nesterov's `t`, the team cost at `U^k`, the refused steps.
    u_x: Vec<Real>,
    u_xprev: Vec<Real>,
    e_x: Vec<Real>,
    e_xprev: Vec<Real>,
    beta: Real,
    t_nesterov: Real,
    j_x: Real,
    a_cap: Real,
    restarts: u64,
    /// ADMM residual balancing: `mu` (0: off), the level of `rho` (`qps[level]`), the
    /// middle level (`rho` as set), the set `rho`, its contribution and `E` of the last
    /// exchange.
    balance: Real,
    /// ADMM's penalty weight per state component (1, `rho_ball` on the ball's rows).
    rw: Vec<Real>,
    /// Accelerated ADMM: on; the extrapolated `W^`, `D^` (team copies) and its own `z_i^`,
    /// its own consensus copy `z_i`, the round's new `W`, `D`, `z_i`, Nesterov's `alpha`,
    /// the last combined residual.
    fast: bool,
    w_hat: Vec<Real>,
    d_hat: Vec<Real>,
    z_own: Vec<Real>,
    z_hat: Vec<Real>,
    w_new: Vec<Real>,
    d_new: Vec<Real>,
    z_new: Vec<Real>,
    alpha_f: Real,
    c_prev: Real,
    level: usize,
    mid: usize,
    base_rho: Real,
    own_last: Vec<Real>,
    e_last: Vec<Real>,
    /// Conjugate directions: its previous direction `p_i`, the copy of the team's `Gamma p`,
    /// its previous block direction `d_i`, the team's previous `g'd` (0: no previous
    /// direction, the next round restarts), the last `beta`.
    s_u: Vec<Real>,
    s_e: Vec<Real>,
    d_prev: Vec<Real>,
    gd_prev: Real,
    last_b: Real,
    /// Conjugate directions: the rounds of this sample, and whether this one refreshes `E`.
    conj_round: u32,
    refreshing: bool,
    /// Line search: the plan, the contribution and `E` before the candidate step, and the
    /// candidate's largest change.
    u_old: Vec<Real>,
    prev: Vec<Real>,
    dmax: Real,
    last_step: Real,
    /// `Gamma_i' W Gamma_i` (`W`: `w`, or the identity for ADMM).
    gram: DMatrix<Real>,
    gb: DMatrix<Real>,
    /// The local QP (ADMM with residual balancing: one per level of `rho`).
    qps: Vec<QpProblem>,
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
    /// On the channel prediction: its part ([`ChannelPart`]); `None`: on [`TeamPrediction`].
    chan: Option<ChannelPart>,
    /// The Jacobi line searches under losses: whether its copy of the team's sums is the sum
    /// of the drones' contributions at their plans (every exchange since they were last
    /// summed at the plans complete, and every drone took the same step), and whether this
    /// round is a fixed-step round (`1/M` towards the block optimum, the message its
    /// contribution at the new plan) because it was not.
    synced: bool,
    fixed_round: bool,
    /// The kind of its next message ([`Agent::message_kind`]).
    kind: usize,
    /// The network has latency: after a sample's first round nothing new arrives, so a
    /// fixed-step round moves the plan in the first round of a sample only; and the rounds
    /// of this sample.
    late: bool,
    round: u32,
    /// Length of the message's trajectory part: `n N` dense, `2 q N + 1` on the channel.
    traj: usize,
}

impl Agent {
    /// The agent of drone `index` on the team prediction, with the team's LQR gain `k`
    /// (`M x n`) for its local law; on the channel prediction when `channel` is given.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        index: usize,
        pred: Arc<TeamPrediction>,
        settings: &DmpcSettings,
        lower: Real,
        upper: Real,
        half_length: Real,
        k: &DMatrix<Real>,
        channel: Option<Arc<ChannelPrediction>>,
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
        // ADMM's penalty per state component: `rho`, on the ball's rows `rho_ball rho`.
        let rw: Vec<Real> = (0..n)
            .map(|c| if c == ball { settings.rho_ball } else { 1.0 })
            .collect();
        let l1 = settings.ball_l1.max(MIN_L1);
        let quadratic = settings.ball_quadratic;
        let fast = settings.scheme == Scheme::Admm && settings.admm_acceleration;
        let balance = match settings.scheme {
            Scheme::Admm if !fast => settings.rho_balance,
            _ => 0.0,
        };
        let mid = if balance > 0.0 { super::RHO_LEVELS } else { 0 };
        let rho_at = |level: usize| settings.rho * (2.0 as Real).powi(level as i32 - mid as i32);
        // ADMM on the channel: the stage prox, factored per level of rho.
        let prox = match (&channel, settings.scheme) {
            (Some(c), Scheme::Admm) => {
                let vball: Vec<Real> = c.v.row(ball).iter().copied().collect();
                let sigmas: Vec<Real> = (0..=2 * mid).map(|l| rho_at(l) / m as Real).collect();
                Some(
                    ChannelProx::new(
                        &c.qr,
                        &vball,
                        settings.rho_ball,
                        &sigmas,
                        half_length,
                        l1,
                        quadratic,
                    )
                    .ok_or_else(|| DmpcError::Local {
                        drone: index + 1,
                        message: "the channel prox's 2 Q_r + rho P/M is not positive definite"
                            .into(),
                    })?,
                )
            }
            _ => None,
        };
        let (gram, gb) = match (&channel, &prox) {
            (Some(c), Some(p)) => (
                c.gram_weighted(index, &DMatrix::from_column_slice(c.q, c.q, p.metric())),
                c.rows_of(index, ball),
            ),
            (Some(c), None) => (c.gram(index), c.rows_of(index, ball)),
            (None, _) if settings.scheme == Scheme::Admm => {
                (pred.gram(index, &rw), pred.rows_of(index, ball))
            }
            (None, _) => (pred.gram(index, &w), pred.rows_of(index, ball)),
        };
        let chan = channel.map(|c| {
            let q = c.q;
            ChannelPart {
                q,
                base: vec![0.0; q * nh],
                h: vec![0.0; q * nh],
                c0: 0.0,
                ball0: vec![0.0; nh],
                vball: c.v.row(ball).iter().copied().collect(),
                y: vec![0.0; q * nh],
                scratch: vec![0.0; 2 * nh],
                yb: vec![0.0; nh],
                dyb: vec![0.0; nh],
                a: vec![0.0; q],
                znew: vec![0.0; q],
                prox: prox.clone(),
                pred: c,
            }
        });
        let traj = match &chan {
            Some(c) => 2 * c.q * nh + 1,
            None => n * nh,
        };
        let qs = QpSettings::default();
        let ident = DMatrix::<Real>::identity(nh, nh);
        let admm_qp = |rho: Real| {
            let h = &ident * (2.0 * r) + &gram * rho;
            QpProblem::new(
                h,
                DVector::zeros(nh),
                ident.clone(),
                vec![lower; nh],
                vec![upper; nh],
                vec![RowSoftness::Hard; nh],
                qs.clone(),
            )
        };
        let qps = match settings.scheme {
            Scheme::Admm => (0..=2 * mid).map(|l| admm_qp(rho_at(l))).collect(),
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
                QpProblem::new(h, DVector::zeros(nh), g, lo, hi, soft, qs.clone()).map(|q| vec![q])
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
        let line_search = settings.scheme == Scheme::Jacobi && settings.jacobi_weight.is_none();
        let accel = line_search && settings.jacobi_acceleration;
        let momentum = line_search && settings.jacobi_momentum && !accel;
        let len = traj + Self::extra_entries(settings);
        // ADMM's consensus copy, dual and contribution history: `E`'s `n N` numbers dense,
        // `W`'s `q N` on the channel.
        let cons = chan.as_ref().map_or(n * nh, |c| c.q * nh);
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
            accel,
            u_x: vec![0.0; nh],
            u_xprev: vec![0.0; nh],
            e_x: vec![0.0; traj],
            e_xprev: vec![0.0; traj],
            beta: 0.0,
            t_nesterov: 1.0,
            j_x: Real::INFINITY,
            a_cap: 1.0,
            restarts: 0,
            balance,
            rw,
            fast,
            w_hat: vec![0.0; n * nh],
            d_hat: vec![0.0; n * nh],
            z_own: vec![0.0; n * nh],
            z_hat: vec![0.0; n * nh],
            w_new: vec![0.0; n * nh],
            d_new: vec![0.0; n * nh],
            z_new: vec![0.0; n * nh],
            alpha_f: 1.0,
            c_prev: Real::INFINITY,
            level: mid,
            mid,
            base_rho: settings.rho,
            own_last: vec![0.0; cons],
            e_last: vec![0.0; cons],
            s_u: vec![0.0; nh],
            s_e: vec![0.0; traj],
            d_prev: vec![0.0; nh],
            gd_prev: 0.0,
            last_b: 0.0,
            conj_round: 0,
            refreshing: false,
            u_old: vec![0.0; nh],
            prev: vec![0.0; len],
            dmax: 0.0,
            last_step: 0.0,
            step_weight: settings.jacobi_weight.unwrap_or(1.0 / m as Real),
            gram,
            gb,
            qps,
            k_own,
            u: vec![0.0; nh],
            base: vec![0.0; n * nh],
            e: vec![0.0; len],
            total: vec![0.0; len],
            tmp: vec![0.0; cons.max(n * nh)],
            g: vec![0.0; nh],
            f: vec![0.0; nh],
            lo: vec![0.0; 2 * nh],
            hi: vec![0.0; 2 * nh],
            zbar: vec![0.0; cons],
            dual: vec![0.0; cons],
            ref_ball: 0.0,
            cold: true,
            last_status: QpStatus::Solved,
            chan,
            traj,
            synced: true,
            fixed_round: false,
            kind: 0,
            late: settings.network.latency > 0,
            round: 0,
        })
    }

    /// Numbers per message: the trajectory part (`n N` on the dense prediction, `2 q N + 1`
    /// on the channel: `W`'s and `h`'s stages interleaved, then `c0`) and the
    /// [`Agent::extra_entries`].
    pub fn message_len(&self) -> usize {
        self.e.len()
    }

    /// Numbers per stage of the message's trajectory part (what a stale message is shifted
    /// by): `n` dense, `2 q` on the channel.
    pub fn message_stage(&self) -> usize {
        match &self.chan {
            Some(c) => 2 * c.q,
            None => self.pred.n,
        }
    }

    /// Whether it runs on the channel prediction.
    pub fn on_channel(&self) -> bool {
        self.chan.is_some()
    }

    /// `E' Q E` of its copy of the team's prediction (dense: from `E`; on the channel:
    /// `sum_k W_k' Q_r W_k + 2 h_k' W_k + c0`).
    pub fn predicted_cost(&self) -> Real {
        match &self.chan {
            None => {
                let (n, nh) = (self.pred.n, self.pred.horizon);
                let e = &self.total;
                let mut j = 0.0;
                for k in 0..nh {
                    for c in 0..n {
                        j += self.q[c] * e[k * n + c] * e[k * n + c];
                    }
                }
                j
            }
            Some(c) => {
                let (q, nh) = (c.q, self.pred.horizon);
                let qr = c.pred.qr.as_slice();
                let mut j = self.total[2 * q * nh];
                for k in 0..nh {
                    let st = &self.total[2 * q * k..2 * q * (k + 1)];
                    let (w, h) = st.split_at(q);
                    for (o, (&wo, &ho)) in w.iter().zip(h).enumerate() {
                        let qw: Real = (0..q).map(|cc| qr[cc * q + o] * w[cc]).sum();
                        j += wo * (qw + 2.0 * ho);
                    }
                }
                j
            }
        }
    }

    /// The ball's predicted position at stage `k + 1` of its copy of the prediction.
    pub fn predicted_ball(&self, k: usize) -> Real {
        match &self.chan {
            None => self.total[k * self.pred.n + self.ball] + self.ref_ball,
            Some(c) => {
                let w = &self.total[2 * c.q * k..2 * c.q * k + c.q];
                c.ball0[k] + c.vball.iter().zip(w).map(|(a, b)| a * b).sum::<Real>()
            }
        }
    }

    /// Numbers a message carries beyond the `n N` of the predicted trajectory: 2 for Jacobi
    /// with the line search (`r_i U_i' d_i`, `r_i d_i' d_i`, summed by the sweeps), 10 with
    /// the conjugate directions of `jacobi_momentum` (`g_i'd_i`, `g_i'd_i^-`, `g_i'p_i`,
    /// `r_i d_i'd_i`, `r_i d_i'p_i`, `r_i p_i'p_i` summed, then the four extrapolation limits
    /// `c`, `b_U`, `b_V`, `b_W`, reduced by the minimum), else 0.
    /// With `jacobi_acceleration` 6 (`grad_i'd_i / 2`, `r_i d_i'd_i`, `r_i |Y_i|^2`,
    /// `r_i Y_i'd_i`, `grad_i's_i / 2` summed, the step's lower limit `-a_lo,i` reduced by the
    /// minimum); ADMM with residual balancing 1 (its
    /// contribution's change `|e_i^k - e_i^(k-1)|^2`, summed: the dual residual).
    pub fn extra_entries(settings: &DmpcSettings) -> usize {
        if settings.scheme == Scheme::Jacobi && settings.jacobi_weight.is_none() {
            if settings.jacobi_acceleration {
                ACCEL_ENTRIES
            } else if settings.jacobi_momentum {
                CONJ_SUMS + CONJ_MINS
            } else {
                2
            }
        } else if settings.scheme == Scheme::Admm
            && (settings.rho_balance > 0.0 || settings.admm_acceleration)
        {
            1
        } else {
            0
        }
    }

    /// Of the [`Agent::extra_entries`], how many at the end are reduced by the minimum (the
    /// others are summed).
    pub fn min_entries(settings: &DmpcSettings) -> usize {
        let line = settings.scheme == Scheme::Jacobi && settings.jacobi_weight.is_none();
        if line && settings.jacobi_acceleration {
            1
        } else if line && settings.jacobi_momentum {
            CONJ_MINS
        } else {
            0
        }
    }

    /// Number of states `n` of the team.
    pub fn n_states(&self) -> usize {
        self.pred.n
    }

    /// The step of its last Jacobi line search (`a` in `[0, 1]`; with `jacobi_momentum` the
    /// step along the conjugate direction, `>= 0`, beyond 1 within the bounds).
    pub fn last_step(&self) -> Real {
        self.last_step
    }

    /// The `beta` of its last conjugate direction (`jacobi_momentum`; 0 without it or on a
    /// restart).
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
        for qp in &mut self.qps {
            qp.reset();
        }
        self.set_level(self.mid);
    }

    /// `rho` at `level` (`rho 2^(level - mid)`, exact).
    fn set_level(&mut self, level: usize) {
        self.level = level;
        self.rho = self.base_rho * (2.0 as Real).powi(level as i32 - self.mid as i32);
    }

    /// The ADMM penalty `rho` in use (moved by residual balancing).
    pub fn rho(&self) -> Real {
        self.rho
    }

    /// Accelerated Jacobi: the steps refused since the agent was built (the team cost would
    /// have risen; each restarts the momentum).
    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    /// Starts a sample from the components it reads of `x` and `x_ref`: its contribution
    /// to `E` without inputs, `Phi_S (x_S) + Phi_L x_L / M - (x_ref,S + x_ref,L / M)` at every
    /// stage, and its plan (the previous one shifted by a stage when `warm`, else zero
    /// clipped to the bounds).
    pub fn begin(&mut self, x: &[Real], x_ref: &[Real], warm: bool) {
        self.kind = 0;
        self.round = 0;
        if self.chan.is_some() {
            self.begin_channel(x, x_ref, warm);
            return;
        }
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
            for qp in &mut self.qps {
                qp.reset();
            }
            self.set_level(self.mid);
        }
        for v in &mut self.u {
            *v = v.clamp(self.lower, self.upper);
        }
        self.s_u.fill(0.0);
        self.s_e.fill(0.0);
        self.d_prev.fill(0.0);
        self.gd_prev = 0.0;
        self.conj_round = 0;
        self.refreshing = false;
        // Accelerated Jacobi: no momentum at the start of a sample.
        self.u_xprev.copy_from_slice(&self.u);
        self.e_xprev.fill(0.0);
        self.beta = 0.0;
        self.t_nesterov = 1.0;
        self.j_x = Real::INFINITY;
        self.a_cap = 1.0;
        self.refresh();
        let len = self.base.len();
        self.own_last.copy_from_slice(&self.e[..len]);
    }

    /// [`Agent::begin`] on the channel: its contribution without inputs `G_k (V_i' x_i +
    /// V_L' x_L / M)`, its term of the offset `h_i + h_L / M` and of the constant `c0_i +
    /// c0_L / M`, the ball's predicted position at `W = 0`, and its plan (shifted when
    /// `warm`). Nothing of length `n N`.
    fn begin_channel(&mut self, x: &[Real], x_ref: &[Real], warm: bool) {
        let nh = self.pred.horizon;
        let share = 1.0 / self.pred.m as Real;
        let (i, ball) = (self.index, self.ball);
        let own = self.own.map(|c| x[c]);
        let own_ref = self.own.map(|c| x_ref[c]);
        let load = self.load.map(|c| x[c]);
        let load_ref = self.load.map(|c| x_ref[c]);
        let load_share = load.map(|v| v * share);
        let c = self.chan.as_mut().expect("on the channel");
        let p = &*c.pred;
        p.contribution(i, &own, &load_share, &[], &mut c.base);
        let c0_own = p.own_offset(i, &own, &own_ref, &mut c.h);
        let c0_load = p.load_offset(&load, &load_ref, &mut c.y);
        for (h, &l) in c.h.iter_mut().zip(&c.y) {
            *h += l * share;
        }
        c.c0 = c0_own + c0_load * share;
        c.y.fill(0.0);
        p.load_error(&load, &load_ref, &c.y, &mut c.scratch);
        for (k, b) in c.ball0.iter_mut().enumerate() {
            *b = c.scratch[2 * k + 1] + x_ref[ball];
        }
        self.ref_ball = x_ref[ball];
        let q = c.q;
        if warm && !self.cold {
            self.u.rotate_left(1);
            let last = self.u[nh.saturating_sub(2).min(nh - 1)];
            self.u[nh - 1] = last;
            if self.scheme == Scheme::Admm {
                // ADMM: the consensus copy and the dual shifted by a stage (q numbers).
                let len = self.zbar.len();
                super::network::shift_stages(&self.zbar, 1, q, &mut self.tmp[..len]);
                self.zbar.copy_from_slice(&self.tmp[..len]);
                super::network::shift_stages(&self.dual, 1, q, &mut self.tmp[..len]);
                self.dual.copy_from_slice(&self.tmp[..len]);
            }
        } else {
            self.u.fill(0.0);
            self.zbar.fill(0.0);
            self.dual.fill(0.0);
            for qp in &mut self.qps {
                qp.reset();
            }
            self.set_level(self.mid);
        }
        for v in &mut self.u {
            *v = v.clamp(self.lower, self.upper);
        }
        // Accelerated Jacobi: no momentum at the start of a sample.
        self.u_xprev.copy_from_slice(&self.u);
        self.e_xprev.fill(0.0);
        self.beta = 0.0;
        self.t_nesterov = 1.0;
        self.j_x = Real::INFINITY;
        self.a_cap = 1.0;
        // Conjugate directions: none at the start of a sample.
        self.s_u.fill(0.0);
        self.s_e.fill(0.0);
        self.d_prev.fill(0.0);
        self.gd_prev = 0.0;
        self.conj_round = 0;
        self.refreshing = false;
        self.refresh();
        self.copy_channel_w(Which::Own);
    }

    /// On the channel, the `W` stages of the message layout (`c_i` of its contribution or
    /// `W` of the team's sum, interleaved with `h`) into ADMM's `q N` history: its last
    /// contribution `own_last` ([`Which::Own`]), the team's last `W` `e_last`
    /// ([`Which::Team`]) or the consensus copy `zbar` ([`Which::Consensus`], from the sum).
    fn copy_channel_w(&mut self, which: Which) {
        let Some(c) = self.chan.as_ref() else {
            return;
        };
        let q = c.q;
        let (src, dst) = match which {
            Which::Own => (&self.e, &mut self.own_last),
            Which::Team => (&self.total, &mut self.e_last),
            Which::Consensus => (&self.total, &mut self.zbar),
        };
        for (k, d) in dst.chunks_exact_mut(q).enumerate() {
            d.copy_from_slice(&src[2 * q * k..2 * q * k + q]);
        }
    }

    /// On the channel: `e_i` = stage by stage `(c_i,k, h_i,k)`, then `c0_i`, the scalars
    /// zeroed; `c_i,k = base_k + sum_{j<k} A_r^(k-1-j) b_r,i u_i,j`.
    fn refresh_channel(&mut self) {
        let nh = self.pred.horizon;
        let Agent {
            chan, e, u, index, ..
        } = self;
        let c = chan.as_ref().expect("on the channel");
        let q = c.q;
        let mk = c.pred.markov[*index].as_slice();
        for k in 1..=nh {
            let st = &mut e[2 * q * (k - 1)..2 * q * k];
            let (row, h) = st.split_at_mut(q);
            row.copy_from_slice(&c.base[q * (k - 1)..q * k]);
            for (j, &uj) in u.iter().enumerate().take(k) {
                if uj != 0.0 {
                    let col = &mk[(k - 1 - j) * q..(k - j) * q];
                    for (x, &m) in row.iter_mut().zip(col) {
                        *x += m * uj;
                    }
                }
            }
            h.copy_from_slice(&c.h[q * (k - 1)..q * k]);
        }
        e[2 * q * nh] = c.c0;
        e[2 * q * nh + 1..].fill(0.0);
    }

    /// On the channel, the local QP's data from its copy of `(W, h)`: `y = (I (x) Q_r) W +
    /// h`, `f = 2 Gamma_r,i' y - 2 (Gamma_i' Q Gamma_i) U_i`, the ball rows' bounds from
    /// `x_k = l_k + v_x' W_k`.
    fn channel_local_data(&mut self) {
        let nh = self.pred.horizon;
        let Agent {
            chan,
            total,
            g,
            f,
            gram,
            gb,
            u,
            lo,
            hi,
            index,
            ..
        } = self;
        let c = chan.as_mut().expect("on the channel");
        let q = c.q;
        let qr = c.pred.qr.as_slice();
        for k in 0..nh {
            let (w, h) = total[2 * q * k..2 * q * (k + 1)].split_at(q);
            let yk = &mut c.y[q * k..q * (k + 1)];
            yk.copy_from_slice(h);
            for (col, &wc) in qr.chunks_exact(q).zip(w) {
                for (x, &qv) in yk.iter_mut().zip(col) {
                    *x += qv * wc;
                }
            }
        }
        markov_transpose(c.pred.markov[*index].as_slice(), q, nh, &c.y, g);
        for j in 0..nh {
            let gu: Real = (0..nh).map(|l| gram[(j, l)] * u[l]).sum();
            f[j] = 2.0 * (g[j] - gu);
        }
        for k in 0..nh {
            let w = &total[2 * q * k..2 * q * k + q];
            let xk = c.ball0[k] + c.vball.iter().zip(w).map(|(a, b)| a * b).sum::<Real>();
            let gbu: Real = (0..=k).map(|j| gb[(k, j)] * u[j]).sum();
            let cc = xk - gbu;
            lo[k] = self.lower;
            hi[k] = self.upper;
            lo[nh + k] = -self.half_length - cc;
            hi[nh + k] = self.half_length - cc;
        }
    }

    /// ADMM's local QP data on the channel: `v_k = P (S_k - Z_k + Y_k) / M` per stage,
    /// `f = rho (Gamma_r,i' v - Gamma_r,i' (I (x) P) Gamma_r,i U_i)`, the input bounds (the
    /// local step `argmin r |U|^2 + rho/2 |Gamma_r,i (U - U^k) + (S - Z + Y)/M|_P^2`).
    fn admm_local_data_channel(&mut self) {
        let nh = self.pred.horizon;
        let inv_m = 1.0 / self.pred.m as Real;
        let Agent {
            chan,
            total,
            zbar,
            dual,
            tmp,
            g,
            f,
            gram,
            u,
            lo,
            hi,
            index,
            rho,
            ..
        } = self;
        let c = chan.as_mut().expect("on the channel");
        let q = c.q;
        let p = c.prox.as_ref().expect("ADMM on the channel").metric();
        for k in 0..nh {
            let s = &total[2 * q * k..2 * q * k + q];
            let (z, d) = (&zbar[q * k..q * (k + 1)], &dual[q * k..q * (k + 1)]);
            for o in 0..q {
                c.a[o] = (s[o] - z[o] + d[o]) * inv_m;
            }
            let t = &mut tmp[q * k..q * (k + 1)];
            t.fill(0.0);
            for (col, &ac) in p.chunks_exact(q).zip(&c.a) {
                for (x, &pv) in t.iter_mut().zip(col) {
                    *x += pv * ac;
                }
            }
        }
        markov_transpose(c.pred.markov[*index].as_slice(), q, nh, &tmp[..q * nh], g);
        for j in 0..nh {
            let gu: Real = (0..nh).map(|l| gram[(j, l)] * u[l]).sum();
            f[j] = *rho * (g[j] - gu);
        }
        lo[..nh].fill(self.lower);
        hi[..nh].fill(self.upper);
    }

    /// The exact line search on the channel: `phi(a) = J(U + a d)` from `W`, `W* - W`,
    /// `y` of the round and the two summed scalars (`a1 = s1 + y'dW`, `a2 = s2 + dW' (I (x)
    /// Q_r) dW`), the ball's rows `(x_k, v_x' dW_k)`.
    fn line_search_channel(&mut self) -> Real {
        let nh = self.pred.horizon;
        let Agent {
            chan, total, prev, ..
        } = self;
        let c = chan.as_mut().expect("on the channel");
        let q = c.q;
        let qr = c.pred.qr.as_slice();
        let l = 2 * q * nh + 1;
        let (mut a1, mut a2) = (total[l], total[l + 1]);
        for k in 0..nh {
            let st = 2 * q * k;
            let (w, wp) = (&total[st..st + q], &prev[st..st + q]);
            let yk = &c.y[q * k..q * (k + 1)];
            let (mut xb, mut dxb) = (c.ball0[k], 0.0);
            for o in 0..q {
                let d = w[o] - wp[o];
                a1 += yk[o] * d;
                xb += c.vball[o] * wp[o];
                dxb += c.vball[o] * d;
                let qd: Real = (0..q).map(|cc| qr[cc * q + o] * (w[cc] - wp[cc])).sum();
                a2 += d * qd;
            }
            c.yb[k] = xb;
            c.dyb[k] = dxb;
        }
        let (yb, dyb) = (&c.yb, &c.dyb);
        min_on_segment(
            0.0,
            a1,
            a2,
            nh,
            self.half_length,
            self.l1,
            self.quadratic,
            |k| (yb[k], dyb[k]),
        )
    }

    /// `e_i = base + Gamma_i U_i`.
    fn refresh(&mut self) {
        if self.chan.is_some() {
            self.refresh_channel();
            return;
        }
        let len = self.base.len();
        self.pred.apply(self.index, &self.u, &mut self.e[..len]);
        self.e[len..].fill(0.0);
        for (e, b) in self.e.iter_mut().zip(&self.base) {
            *e += b;
        }
    }

    /// Its message: its contribution `e_i` to the team's predicted error trajectory (dense,
    /// `n N`), or on the channel, stage by stage, its `c_i,k` and `h_i,k` (`q` each), then
    /// `c0_i`; then the scheme's scalars ([`Agent::message_len`]).
    pub fn contribution(&self) -> &[Real] {
        &self.e
    }

    /// Where the exchange writes the team sum `E`.
    pub fn total_mut(&mut self) -> &mut [Real] {
        &mut self.total
    }

    /// Its copy of the team's sums: `E` (dense) or, stage by stage, `W_k` and `h_k`, then
    /// `c0` (on the channel; [`Agent::predicted_cost`], [`Agent::predicted_ball`] read it in
    /// either layout).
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

    /// After the first exchange of a sample (`complete`: every delivery of it was the message
    /// just sent, as the sample clock reports for the whole team): a cold ADMM starts its
    /// consensus copy at `E`; the Jacobi line searches' copy of the sums is in sync when the
    /// exchange was complete.
    pub fn after_first_exchange(&mut self, complete: bool) {
        self.synced = complete;
        if self.chan.is_some() {
            if self.scheme == Scheme::Admm {
                if self.cold {
                    self.copy_channel_w(Which::Consensus);
                    self.dual.fill(0.0);
                }
                self.copy_channel_w(Which::Team);
            }
            self.cold = false;
            return;
        }
        let len = self.base.len();
        if self.scheme == Scheme::Admm && self.cold {
            self.zbar.copy_from_slice(&self.total[..len]);
            self.dual.fill(0.0);
        }
        self.e_last.copy_from_slice(&self.total[..len]);
        self.cold = false;
        if self.fast {
            // z_i = e_i - (E - W) / M (their sum W), no extrapolation yet: the first round
            // is plain ADMM's.
            let inv_m = 1.0 / self.pred.m as Real;
            for c in 0..len {
                self.z_own[c] = self.e[c] - (self.total[c] - self.zbar[c]) * inv_m;
            }
            self.z_hat.copy_from_slice(&self.z_own);
            self.w_hat.copy_from_slice(&self.zbar);
            self.d_hat.copy_from_slice(&self.dual);
            self.alpha_f = 1.0;
            self.c_prev = Real::INFINITY;
        }
    }

    /// One local update from its copy of `E`; returns the largest change of its plan.
    pub fn iterate(&mut self) -> Real {
        let nh = self.pred.horizon;
        let n = self.pred.n;
        // Out of sync (an exchange was incomplete): a fixed-step round, from the plan itself.
        self.fixed_round = self.line_search && !self.synced;
        self.kind = (self.line_search && !self.fixed_round) as usize;
        self.round += 1;
        if self.fixed_round {
            self.beta = 0.0;
            if self.late && self.round > 1 {
                // Latency: the neighbours' sums are the ones of the first round; keep the plan.
                self.refresh();
                return 0.0;
            }
        }
        if self.accel {
            // Y = U + beta (U - U^(k-1)) and its E, linear in the plans; U and E kept.
            let len = self.traj;
            let beta = self.beta;
            self.u_x.copy_from_slice(&self.u);
            self.e_x.copy_from_slice(&self.total[..len]);
            for ((y, &x), &xp) in self.u.iter_mut().zip(&self.u_x).zip(&self.u_xprev) {
                *y = x + beta * (x - xp);
            }
            for ((t, &x), &xp) in self.total[..len]
                .iter_mut()
                .zip(&self.e_x)
                .zip(&self.e_xprev)
            {
                *t = x + beta * (x - xp);
            }
        }
        if self.line_search {
            // The state before the candidate; if the local QP fails below, the candidate is
            // the current plan (`d_i = 0`, its contribution unchanged).
            self.u_old.copy_from_slice(&self.u);
            self.prev.copy_from_slice(&self.total);
            self.dmax = 0.0;
        }
        if self.momentum && !self.fixed_round {
            self.conj_round += 1;
            if self.conj_round.is_multiple_of(CONJ_REFRESH) {
                // A refresh: its contribution at the current plan goes out (no candidate).
                self.refreshing = true;
                self.kind = 0;
                self.refresh();
                return 0.0;
            }
        }
        match self.scheme {
            Scheme::Jacobi | Scheme::NonCooperative if self.chan.is_some() => {
                self.channel_local_data();
            }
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
            Scheme::Admm if self.chan.is_some() => self.admm_local_data_channel(),
            Scheme::Admm => {
                // c = (E - W + D) / M (accelerated: e_i - z_i^ + D^ / M, the same when not
                // extrapolated);  f = rho Gamma' R c - rho (Gamma' R Gamma) U, R the weights
                let inv_m = 1.0 / self.pred.m as Real;
                if self.fast {
                    for c in 0..self.tmp.len() {
                        let v = (self.e[c] - self.z_hat[c]) + self.d_hat[c] * inv_m;
                        self.tmp[c] = self.rw[c % n] * v;
                    }
                } else {
                    for (c, (((t, &e), &z), &d)) in self
                        .tmp
                        .iter_mut()
                        .zip(&self.total)
                        .zip(&self.zbar)
                        .zip(&self.dual)
                        .enumerate()
                    {
                        *t = self.rw[c % n] * ((e - z + d) * inv_m);
                    }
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
        let qp = &mut self.qps[self.level];
        let rows = qp.n_rows();
        // The QP's data are valid by construction (finite f, ordered bounds) unless the
        // state was not finite; then keep the plan (accelerated: the candidate is `Y`
        // clipped to the bounds).
        if qp.set_f(&self.f).is_err() || qp.set_bounds(&self.lo[..rows], &self.hi[..rows]).is_err()
        {
            self.last_status = QpStatus::NumericalError;
            if self.fixed_round {
                self.refresh();
                return 0.0;
            }
            if self.accel {
                self.f.copy_from_slice(&self.u);
                return self.accelerated_candidate();
            }
            if self.momentum {
                self.f.copy_from_slice(&self.u);
                return self.conjugate_candidate();
            }
            self.kept_plan_extras();
            return 0.0;
        }
        let sol = qp.solve();
        self.last_status = sol.status();
        if matches!(
            sol.status(),
            QpStatus::NumericalError | QpStatus::Infeasible
        ) {
            if self.fixed_round {
                self.refresh();
                return 0.0;
            }
            if self.accel {
                self.f.copy_from_slice(&self.u);
                return self.accelerated_candidate();
            }
            if self.momentum {
                self.f.copy_from_slice(&self.u);
                return self.conjugate_candidate();
            }
            self.kept_plan_extras();
            return 0.0;
        }
        let z = sol.z();
        if self.fixed_round {
            self.f.copy_from_slice(z);
            return self.step_towards_f(self.step_weight);
        }
        if self.accel {
            self.f.copy_from_slice(z);
            return self.accelerated_candidate();
        }
        if self.momentum {
            self.f.copy_from_slice(z);
            return self.conjugate_candidate();
        }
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
            let len = self.traj;
            self.e[len] = s1;
            self.e[len + 1] = s2;
            self.dmax = dmax;
            return 0.0;
        }
        let a = match self.scheme {
            Scheme::Jacobi => self.step_weight,
            _ => 1.0,
        };
        self.f.copy_from_slice(z);
        let change = self.step_towards_f(a);
        if self.balance > 0.0 {
            // The dual residual's share: |e_i^k - e_i^(k-1)|^2 (on the channel |c_i^k -
            // c_i^(k-1)|^2), summed by the sweeps.
            let stage = self.message_stage();
            let width = self.own_last.len() / self.pred.horizon;
            let mut s: Real = 0.0;
            for (k, o) in self.own_last.chunks_exact_mut(width).enumerate() {
                for (o, &e) in o.iter_mut().zip(&self.e[k * stage..k * stage + width]) {
                    s += (e - *o) * (e - *o);
                    *o = e;
                }
            }
            let len = self.traj;
            self.e[len] = s;
        }
        self.fast_extra();
        change
    }

    /// `U_i <- U_i + a (f - U_i)` clipped to the bounds (`f` the block optimum), its
    /// contribution at the new plan; returns the largest change.
    fn step_towards_f(&mut self, a: Real) -> Real {
        let mut change: Real = 0.0;
        for (u, &zj) in self.u.iter_mut().zip(&self.f) {
            let new = (*u + a * (zj - *u)).clamp(self.lower, self.upper);
            change = change.max((new - *u).abs());
            *u = new;
        }
        self.refresh();
        change
    }

    /// Accelerated ADMM: the message's summed scalar, `alpha^2 sum_c R_c (e_i - z_i^)_c^2`
    /// (`alpha` the over-relaxation; the drones' part of the combined residual).
    fn fast_extra(&mut self) {
        if !self.fast {
            return;
        }
        let (n, len) = (self.pred.n, self.base.len());
        let mut s: Real = 0.0;
        for c in 0..len {
            let v = self.e[c] - self.z_hat[c];
            s += self.rw[c % n] * v * v;
        }
        self.e[len] = self.relax * self.relax * s;
    }

    /// The message's extras when the local QP failed and the plan is kept: a zero change
    /// for residual balancing.
    fn kept_plan_extras(&mut self) {
        if self.balance > 0.0 {
            let len = self.traj;
            self.e[len] = 0.0;
        }
        self.fast_extra();
    }

    /// Accelerated Jacobi: the candidate `V_i` (the block optimum at `Y`, in `f`, clipped to
    /// the bounds) into the plan and the contribution, with the message's numbers: `grad_i'
    /// d_i / 2` and `grad_i' s_i / 2` (`grad_i` the team cost's gradient in `U_i` at `Y`, from
    /// `g = Gamma_i' W E(Y)` and the ball stages; accurate where `sum q E dE` is not: near the
    /// optimum `dE` is 1e-8 of `E`), `r_i d_i'd_i`, `r_i |Y_i|^2`, `r_i Y_i'd_i` (`d_i = V_i -
    /// Y_i`, `s_i = U_i - U_i^(k-1)`) and `-a_lo,i`, `a_lo,i` the least step from `Y_i`
    /// towards `V_i` within the bounds (0 when `Y_i` is). Returns 0 (the distance to the
    /// block optimum is taken after the exchange).
    fn accelerated_candidate(&mut self) -> Real {
        let nh = self.pred.horizon;
        self.half_gradient();
        let mut acc: [Real; 5] = [0.0; 5];
        let (mut dmax, mut alo): (Real, Real) = (0.0, 0.0);
        for j in 0..nh {
            let (y, v) = (self.u[j], snap(self.f[j], self.lower, self.upper));
            let d = v - y;
            let sj = self.u_x[j] - self.u_xprev[j];
            acc[0] += self.tmp[j] * d;
            acc[1] += self.r * d * d;
            acc[2] += self.r * y * y;
            acc[3] += self.r * y * d;
            acc[4] += self.tmp[j] * sj;
            dmax = dmax.max(d.abs());
            if y > self.upper {
                alo = alo.max((y - self.upper) / (y - v));
            } else if y < self.lower {
                alo = alo.max((self.lower - y) / (v - y));
            }
            self.u[j] = v;
        }
        self.refresh();
        let len = self.traj;
        self.e[len..len + 5].copy_from_slice(&acc);
        self.e[len + 5] = -alo.min(1.0);
        self.dmax = dmax;
        0.0
    }

    /// Half the team cost's gradient in `U_i` at the plan `U_i` and the copy `E` (`g = Gamma_i'
    /// W E` computed before): `g + r U_i + Gb' beta`, `beta_k` the ball stage's slope, into
    /// `tmp[..N]`.
    fn half_gradient(&mut self) {
        let nh = self.pred.horizon;
        for j in 0..nh {
            self.tmp[j] = self.g[j] + self.r * self.u[j];
        }
        for k in 0..nh {
            let y = self.predicted_ball(k);
            let sv = y.abs() - self.half_length;
            if sv > 0.0 {
                let beta = (0.5 * self.l1 + self.quadratic * sv) * y.signum();
                for j in 0..=k {
                    self.tmp[j] += self.gb[(k, j)] * beta;
                }
            }
        }
    }

    /// Conjugate directions: the candidate `V_i` (the block optimum at `U`, in `f`, clipped
    /// to the bounds) into the plan and the contribution, with the message's numbers, all
    /// from drone `i`'s own data (`g_i` its half gradient at `U`, accurate; `d_i = V_i -
    /// U_i`, `p_i` its previous direction, `d_i^-` its previous block direction): summed
    /// `g_i'd_i`, `g_i'd_i^-`, `g_i'p_i`, `r_i d_i'd_i`, `r_i d_i'p_i`, `r_i p_i'p_i`; reduced
    /// by the minimum the extrapolation limits `c_i` (along `d_i` beyond `V_i`), `b_U`,
    /// `b_V` (along `p_i` from `U_i`, `V_i`) and `b_W = min(b_V, ..)` from `U_i + (1 + c_i)
    /// d_i`. Returns 0.
    fn conjugate_candidate(&mut self) -> Real {
        let nh = self.pred.horizon;
        self.half_gradient();
        let mut acc: [Real; CONJ_SUMS] = [0.0; CONJ_SUMS];
        let mut dmax: Real = 0.0;
        for j in 0..nh {
            let v = snap(self.f[j], self.lower, self.upper);
            let d = v - self.u[j];
            let (dp, p) = (self.d_prev[j], self.s_u[j]);
            acc[0] += self.tmp[j] * d;
            acc[1] += self.tmp[j] * dp;
            acc[2] += self.tmp[j] * p;
            acc[3] += self.r * d * d;
            acc[4] += self.r * d * p;
            acc[5] += self.r * p * p;
            dmax = dmax.max(d.abs());
            self.f[j] = v;
        }
        let (lo, hi) = (self.lower, self.upper);
        let (u, v, p) = (&self.u, &self.f, &self.s_u);
        let d = |j: usize| v[j] - u[j];
        let c = extrapolation_limit((0..nh).map(|j| (v[j], d(j))), lo, hi, CONJ_MAX);
        let b_u = extrapolation_limit(u.iter().copied().zip(p.iter().copied()), lo, hi, CONJ_MAX);
        let b_v = extrapolation_limit(v.iter().copied().zip(p.iter().copied()), lo, hi, CONJ_MAX);
        let w = |j: usize| (u[j] + (1.0 + c) * d(j)).clamp(lo, hi);
        let b_w = extrapolation_limit((0..nh).map(|j| (w(j), p[j])), lo, hi, CONJ_MAX).min(b_v);
        self.u.copy_from_slice(&self.f[..nh]);
        self.refresh();
        let len = self.traj;
        self.e[len..len + CONJ_SUMS].copy_from_slice(&acc);
        self.e[len + CONJ_SUMS..len + CONJ_SUMS + CONJ_MINS].copy_from_slice(&[c, b_u, b_v, b_w]);
        self.dmax = dmax;
        0.0
    }

    /// Conjugate directions after the exchange (nonlinear conjugate gradients preconditioned
    /// by the block map, Polak-Ribiere+): `beta = max(0, (g'd^- - g'd) / -(g'd)^-)` from the
    /// summed numbers (0 in the first round of a sample, after a restart, and when `p = d +
    /// beta p^-` would not descend), then the exact line search of `J(U + a p)` over `a` in
    /// `[0, a_max]`, its slope at 0 `g'd + beta g'p^-` (accurate), `a_max` the largest step
    /// within the hull of `U`, `U + (1 + c) d` and the extrapolations along `p^-` from `U`,
    /// `V`, `U + (1 + c) d` (each a plan within the bounds for every drone, so every point of
    /// the hull is). `Gamma p = (E(V) - E(U)) + beta Gamma p^-` is linear in what every drone
    /// holds. A step that ends on the hull's edge restarts the directions next round.
    /// Returns `max |V_i - U_i|`.
    fn conjugate_step(&mut self) -> Real {
        let (n, nh) = (self.pred.n, self.pred.horizon);
        let len = self.traj;
        if self.refreshing {
            // E(U) summed afresh; no step; the directions restart. Not a stopping round.
            self.refreshing = false;
            self.total[len..].fill(0.0);
            self.gd_prev = 0.0;
            self.last_step = 0.0;
            self.last_b = 0.0;
            return Real::INFINITY;
        }
        let t = &self.total[len..len + CONJ_SUMS + CONJ_MINS];
        let (gd, gdp, gp, rdd, rdp, rpp) = (t[0], t[1], t[2], t[3], t[4], t[5]);
        let lim = |v: Real| {
            if v.is_finite() {
                v.clamp(0.0, CONJ_MAX)
            } else {
                0.0
            }
        };
        let (c, b_u, b_v, b_w) = (lim(t[6]), lim(t[7]), lim(t[8]), lim(t[9]));
        let mut beta = if self.gd_prev < 0.0 && gd < 0.0 {
            ((gdp - gd) / -self.gd_prev).max(0.0)
        } else {
            0.0
        };
        if !beta.is_finite() || gd + beta * gp >= 0.0 {
            beta = 0.0;
        }
        let slope = gd + beta * gp;
        let a_max = if beta > 0.0 {
            hull_limit(beta, c, b_u, b_v, b_w)
        } else {
            1.0 + c
        };
        let mut a2 = rdd + 2.0 * beta * rdp + beta * beta * rpp;
        if let Some(c) = self.chan.as_mut() {
            // On the channel: dp'(I (x) Q_r) dp on W's stages; the ball's rows.
            let q = c.q;
            let qr = c.pred.qr.as_slice();
            let (total, prev, s_e) = (&self.total, &self.prev, &self.s_e);
            for k in 0..nh {
                let st = 2 * q * k;
                let dp = |o: usize| total[st + o] - prev[st + o] + beta * s_e[st + o];
                let (mut xb, mut dxb) = (c.ball0[k], 0.0);
                for o in 0..q {
                    let d = dp(o);
                    xb += c.vball[o] * prev[st + o];
                    dxb += c.vball[o] * d;
                    let qd: Real = (0..q).map(|cc| qr[cc * q + o] * dp(cc)).sum();
                    a2 += d * qd;
                }
                c.yb[k] = xb;
                c.dyb[k] = a_max * dxb;
            }
        } else {
            for i in 0..len {
                let dp = self.total[i] - self.prev[i] + beta * self.s_e[i];
                a2 += self.w[i % n] * dp * dp;
            }
        }
        let descends = slope < 0.0 && a_max > 0.0;
        let step = if let (true, Some(c)) = (descends, self.chan.as_ref()) {
            let (yb, dyb) = (&c.yb, &c.dyb);
            a_max
                * min_on_segment_sloped(
                    0.0,
                    a_max * slope,
                    a_max * a_max * a2,
                    nh,
                    self.half_length,
                    self.l1,
                    self.quadratic,
                    |k| (yb[k], dyb[k]),
                )
        } else if descends {
            let (prev, total, s_e) = (&self.prev, &self.total, &self.s_e);
            let (ball, ref_ball) = (self.ball, self.ref_ball);
            a_max
                * min_on_segment_sloped(
                    0.0,
                    a_max * slope,
                    a_max * a_max * a2,
                    nh,
                    self.half_length,
                    self.l1,
                    self.quadratic,
                    |k| {
                        let i = k * n + ball;
                        let dp = total[i] - prev[i] + beta * s_e[i];
                        (prev[i] + ref_ball, a_max * dp)
                    },
                )
        } else {
            0.0
        };
        for i in 0..len {
            let dp = self.total[i] - self.prev[i] + beta * self.s_e[i];
            self.s_e[i] = dp;
            self.total[i] = self.prev[i] + step * dp;
        }
        self.total[len..].fill(0.0);
        for j in 0..nh {
            let d = self.u[j] - self.u_old[j];
            let p = d + beta * self.s_u[j];
            self.d_prev[j] = d;
            self.s_u[j] = p;
            self.u[j] = (self.u_old[j] + step * p).clamp(self.lower, self.upper);
        }
        self.gd_prev = gd;
        if beta > 0.0 && step >= a_max * (1.0 - 1e-12) {
            // On the hull's edge: the next round starts the directions again.
            self.gd_prev = 0.0;
        }
        self.last_step = step;
        self.last_b = beta;
        self.refresh();
        self.dmax
    }

    /// After an exchange, ADMM's consensus and dual updates from the new `E`; returns the
    /// primal residual `max |E - W|` (0 for the other schemes).
    ///
    /// Jacobi with the line search: the exchange brought the candidates' sum `E*` and the
    /// two scalars; the step `a` minimizes the team cost on `E + a (E* - E)` over `[0, 1]`,
    /// then `U_i <- U_i + a (U_i* - U_i)`, `E <- E + a (E* - E)`; returns `max |U_i* - U_i|`
    /// (the distance to its block optimum, zero exactly at the team optimum).
    ///
    /// `complete`: every delivery of this exchange, team-wide, was the message just sent
    /// (the sample clock's bit). When it was not, or this was a fixed-step round, the Jacobi
    /// line searches take the safe step or the fixed-step round instead (`lossy_round`).
    pub fn after_exchange(&mut self, complete: bool) -> Real {
        if self.line_search && (self.fixed_round || !complete) {
            return self.lossy_round(complete);
        }
        if self.accel {
            return self.accelerated_step();
        }
        if self.momentum {
            return self.conjugate_step();
        }
        if self.line_search {
            let a = if self.chan.is_some() {
                self.line_search_channel()
            } else {
                self.line_search_step()
            };
            self.last_step = a;
            let len = self.traj;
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
        if self.fast {
            return self.fast_admm_step();
        }
        if self.chan.is_some() {
            return self.admm_step_channel();
        }
        let (n, m) = (self.pred.n, self.pred.m as Real);
        let len = self.base.len();
        let relax = self.relax;
        let mut residual: Real = 0.0;
        // Residual balancing: |E - W|^2, and the dual residual's parts (below).
        let mut acc = [0.0; 3];
        let on = self.balance > 0.0;
        for c in 0..len {
            let comp = c % n;
            // Over-relaxed: E^ = alpha E + (1 - alpha) W (Boyd et al. 2011, 3.4.3).
            let e_hat = relax * self.total[c] + (1.0 - relax) * self.zbar[c];
            let a = self.dual[c] + e_hat;
            let q = self.q[comp];
            let sigma = self.rho * self.rw[comp] / m;
            let w = if comp == self.ball {
                self.ball_prox(a, q, sigma)
            } else {
                sigma * a / (2.0 * q + sigma)
            };
            let r = consensus_update(
                self.total[c],
                self.e_last[c],
                e_hat,
                w,
                &mut self.zbar[c],
                &mut self.dual[c],
                m,
                on.then_some(&mut acc),
            );
            residual = residual.max(r);
        }
        if on {
            self.e_last.copy_from_slice(&self.total[..len]);
            self.balance_rho(acc);
        }
        residual
    }

    /// ADMM after the exchange on the channel: per stage `k`, `a = Y_k + S^_k` (`S^ = alpha S
    /// + (1 - alpha) Z`, `S = W` the drones' summed contributions), the prox `Z_k = argmin
    /// g_k(Z) + rho/(2M) |Z - a|_P^2` in closed form ([`ChannelProx`]), `Y_k <- a - Z_k`;
    /// residual balancing on `|S - Z|`. Returns `max |S - Z|`.
    fn admm_step_channel(&mut self) -> Real {
        let nh = self.pred.horizon;
        let m = self.pred.m as Real;
        let relax = self.relax;
        let on = self.balance > 0.0;
        let mut acc = [0.0; 3];
        let mut residual: Real = 0.0;
        let level = self.level;
        let Agent {
            chan,
            total,
            zbar,
            dual,
            e_last,
            ..
        } = self;
        let c = chan.as_mut().expect("on the channel");
        let q = c.q;
        let prox = c.prox.as_ref().expect("ADMM on the channel");
        for k in 0..nh {
            let (s, h) = total[2 * q * k..2 * q * (k + 1)].split_at(q);
            let (z, d) = (&mut zbar[q * k..q * (k + 1)], &mut dual[q * k..q * (k + 1)]);
            for o in 0..q {
                c.a[o] = d[o] + relax * s[o] + (1.0 - relax) * z[o];
            }
            prox.solve(level, &c.a, h, c.ball0[k], &mut c.znew);
            for o in 0..q {
                let e_hat = relax * s[o] + (1.0 - relax) * z[o];
                let r = consensus_update(
                    s[o],
                    e_last[q * k + o],
                    e_hat,
                    c.znew[o],
                    &mut z[o],
                    &mut d[o],
                    m,
                    on.then_some(&mut acc),
                );
                residual = residual.max(r);
                if on {
                    e_last[q * k + o] = s[o];
                }
            }
        }
        if on {
            self.balance_rho(acc);
        }
        residual
    }

    /// Accelerated ADMM after the exchange (Goldstein, O'Donoghue, Setzer, Baraniuk 2014,
    /// "Fast alternating direction optimization methods", algorithm 8, in sharing form with
    /// the weighted penalty `rho R`): `E^ = alpha E + (1 - alpha) W^` (over-relaxed), the
    /// prox `W = argmin g(W) + rho/(2M) |W - D^ - E^|_R^2` per component, `D = D^ + E^ - W`,
    /// `z_i = alpha e_i + (1 - alpha) z_i^ - (E^ - W) / M`; the combined residual
    /// `c = rho (|D - D^|_R^2 / M + sum_i |z_i - z_i^|_R^2)`, its sum `S - |E^ - W^|_R^2 / M +
    /// |W - W^|_R^2 / M` (`S` the message's summed scalar, `sum z_i^ = W^`). When `c <
    /// ETA c_prev` the next `W^`, `D^`, `z_i^` extrapolate by `(a_k - 1) / a_(k+1)`,
    /// `a_(k+1) = (1 + sqrt(1 + 4 a_k^2)) / 2`; else they restart from the round's start
    /// (`a = 1`, `c_prev / ETA`). Every drone holds the same `E`, `W`, `D`, so all take the
    /// same decision. Returns `max |E - W|`.
    fn fast_admm_step(&mut self) -> Real {
        let (n, m) = (self.pred.n, self.pred.m as Real);
        let len = self.base.len();
        let relax = self.relax;
        let (mut dd, mut ev, mut ww): (Real, Real, Real) = (0.0, 0.0, 0.0);
        let mut residual: Real = 0.0;
        for c in 0..len {
            let comp = c % n;
            let rw = self.rw[comp];
            let e_hat = relax * self.total[c] + (1.0 - relax) * self.w_hat[c];
            let a = self.d_hat[c] + e_hat;
            let q = self.q[comp];
            let sigma = self.rho * rw / m;
            let w = if comp == self.ball {
                self.ball_prox(a, q, sigma)
            } else {
                sigma * a / (2.0 * q + sigma)
            };
            self.w_new[c] = w;
            self.d_new[c] = a - w;
            self.z_new[c] = relax * self.e[c] + (1.0 - relax) * self.z_hat[c] - (e_hat - w) / m;
            dd += rw * (e_hat - w) * (e_hat - w);
            ev += rw * (e_hat - self.w_hat[c]) * (e_hat - self.w_hat[c]);
            ww += rw * (w - self.w_hat[c]) * (w - self.w_hat[c]);
            residual = residual.max((self.total[c] - w).abs());
        }
        let ssum = self.total[len];
        let ck = self.rho * (dd / m + (ssum - ev / m).max(0.0) + ww / m);
        if ck < ETA * self.c_prev {
            let a_next = 0.5 * (1.0 + (1.0 + 4.0 * self.alpha_f * self.alpha_f).sqrt());
            let beta = (self.alpha_f - 1.0) / a_next;
            for c in 0..len {
                self.w_hat[c] = self.w_new[c] + beta * (self.w_new[c] - self.zbar[c]);
                self.d_hat[c] = self.d_new[c] + beta * (self.d_new[c] - self.dual[c]);
                self.z_hat[c] = self.z_new[c] + beta * (self.z_new[c] - self.z_own[c]);
            }
            self.alpha_f = a_next;
            self.c_prev = ck;
        } else {
            self.w_hat.copy_from_slice(&self.zbar);
            self.d_hat.copy_from_slice(&self.dual);
            self.z_hat.copy_from_slice(&self.z_own);
            self.alpha_f = 1.0;
            self.c_prev /= ETA;
            self.restarts += 1;
        }
        self.zbar.copy_from_slice(&self.w_new);
        self.dual.copy_from_slice(&self.d_new);
        self.z_own.copy_from_slice(&self.z_new);
        residual
    }

    /// Residual balancing (Boyd et al. 2011, 3.4.1) on ADMM in sharing form, with the
    /// drones' contributions `x_i = e_i` and their copies `z_i` (`sum z_i = W`): the primal
    /// residual `|r|^2 = sum_i |x_i - z_i|^2 = |E - W|^2 / M`, the dual residual
    /// `|s|^2 = rho^2 sum_i |z_i^k - z_i^(k-1)|^2 = rho^2 (S - 2 M xbar'v + M |v|^2)`,
    /// `z_i^k - z_i^(k-1) = dx_i - v`, `v = dxbar - dzbar`, `S = sum_i |dx_i|^2` (the summed
    /// scalar of the message), `dxbar = (E^k - E^(k-1)) / M`, `dzbar = (W^k - W^(k-1)) / M`.
    /// `rho` doubles when `|r| > mu |s|` and halves when `|s| > mu |r|` (within the levels), the
    /// scaled dual `D` divided by the same factor; every drone holds the same numbers, so
    /// every drone moves `rho` alike.
    fn balance_rho(&mut self, [r2, xv, vv]: [Real; 3]) {
        let m = self.pred.m as Real;
        let ssum = self.total[self.traj];
        let r2 = r2 / m;
        let s2 = self.rho * self.rho * (ssum - 2.0 * m * xv + m * vv).max(0.0);
        let mu2 = self.balance * self.balance;
        let factor = if r2 > mu2 * s2 && self.level < 2 * self.mid {
            self.set_level(self.level + 1);
            0.5
        } else if s2 > mu2 * r2 && self.level > 0 {
            self.set_level(self.level - 1);
            2.0
        } else {
            return;
        };
        for d in &mut self.dual {
            *d *= factor;
        }
    }

    /// Accelerated Jacobi after the exchange: the exact line search from `Y` towards `V`
    /// over `a` in `[a_lo, 1]` (`a_lo` the team's least step within the bounds; the slope at
    /// `a = 0` the summed `grad' d`, accurate), capped by the shortest exact step of the
    /// sample so far (an estimate of `1/L`), then `U^(k+1) = Y + a (V - Y)`. The momentum
    /// restarts (`beta = 0` next round; O'Donoghue and Candes 2015, the gradient scheme) when
    /// the step went uphill at `Y`, `grad(Y)' (U^(k+1) - U^k) = beta grad's + a grad'd > 0`;
    /// and a step whose team cost `J(Y + a (V - Y))` is above `J(U^k) (1 + 1e-12)` is refused
    /// (`U^(k+1) = U^k`, the momentum restarts), so `J` does not rise beyond round-off. Else
    /// `beta = (t_k - 1) / t_(k+1)`, `t_(k+1) = (1 + sqrt(1 + 4 t_k^2)) / 2` (FISTA's).
    /// Returns `max |V_i - Y_i|` (infinite on a refused step: the team does not stop on it).
    fn accelerated_step(&mut self) -> Real {
        let (n, nh) = (self.pred.n, self.pred.horizon);
        let len = self.traj;
        let t = &self.total[len..len + ACCEL_ENTRIES];
        let (gd, s2, s0, s1, gs) = (t[0], t[1], t[2], t[3], t[4]);
        let alo = (-t[5]).clamp(0.0, 1.0);
        if self.chan.is_some() {
            return self.accelerated_step_channel(gd, s2, s0, s1, gs, alo);
        }
        let mut a2 = s2;
        for c in 0..len {
            let de = self.total[c] - self.prev[c];
            a2 += self.w[c % n] * de * de;
        }
        let exact = min_on_segment_sloped(
            alo,
            gd,
            a2,
            nh,
            self.half_length,
            self.l1,
            self.quadratic,
            |k| {
                let i = k * n + self.ball;
                (self.prev[i] + self.ref_ball, self.total[i] - self.prev[i])
            },
        );
        // The step: the exact one, but no longer than the shortest exact step of the
        // sample so far (an estimate of 1/L, which Nesterov's scheme assumes).
        let a = exact.min(self.a_cap).max(alo);
        if exact > alo {
            self.a_cap = self.a_cap.min(exact);
        }
        let mut j = s0 + 2.0 * a * s1 + a * a * s2;
        for c in 0..len {
            let v = self.prev[c] + a * (self.total[c] - self.prev[c]);
            j += self.w[c % n] * v * v;
        }
        for k in 0..nh {
            let i = k * n + self.ball;
            let y = self.prev[i] + a * (self.total[i] - self.prev[i]) + self.ref_ball;
            let sv = (y.abs() - self.half_length).max(0.0);
            j += self.l1 * sv + self.quadratic * sv * sv;
        }
        self.accelerated_finish(a, j, gs, gd)
    }

    /// On the channel: `sum_k dW_k' Q_r dW_k` (`dW` the `W` of `total` less that of `prev`),
    /// and the ball's rows at `prev` and along `dW`, `(x_k, v_x' dW_k)`, into `yb`, `dyb`.
    fn channel_dw(&mut self) -> Real {
        let nh = self.pred.horizon;
        let Agent {
            chan, total, prev, ..
        } = self;
        let c = chan.as_mut().expect("on the channel");
        let q = c.q;
        let qr = c.pred.qr.as_slice();
        let mut a2 = 0.0;
        for k in 0..nh {
            let st = 2 * q * k;
            let (w, wp) = (&total[st..st + q], &prev[st..st + q]);
            let (mut xb, mut dxb) = (c.ball0[k], 0.0);
            for o in 0..q {
                let d = w[o] - wp[o];
                xb += c.vball[o] * wp[o];
                dxb += c.vball[o] * d;
                let qd: Real = (0..q).map(|cc| qr[cc * q + o] * (w[cc] - wp[cc])).sum();
                a2 += d * qd;
            }
            c.yb[k] = xb;
            c.dyb[k] = dxb;
        }
        a2
    }

    /// Accelerated Jacobi after the exchange, on the channel ([`Agent::accelerated_step`]'s
    /// arithmetic with `E'QE` from `W`, `h`, `c0`).
    fn accelerated_step_channel(
        &mut self,
        gd: Real,
        s2: Real,
        s0: Real,
        s1: Real,
        gs: Real,
        alo: Real,
    ) -> Real {
        let nh = self.pred.horizon;
        let a2 = s2 + self.channel_dw();
        let c = self.chan.as_ref().expect("on the channel");
        let (yb, dyb) = (&c.yb, &c.dyb);
        let exact = min_on_segment_sloped(
            alo,
            gd,
            a2,
            nh,
            self.half_length,
            self.l1,
            self.quadratic,
            |k| (yb[k], dyb[k]),
        );
        let a = exact.min(self.a_cap).max(alo);
        if exact > alo {
            self.a_cap = self.a_cap.min(exact);
        }
        let q = c.q;
        let qr = c.pred.qr.as_slice();
        let (total, prev) = (&self.total, &self.prev);
        let mut j = s0 + 2.0 * a * s1 + a * a * s2 + prev[2 * q * nh];
        for k in 0..nh {
            let st = 2 * q * k;
            let v = |o: usize| prev[st + o] + a * (total[st + o] - prev[st + o]);
            for o in 0..q {
                let qv: Real = (0..q).map(|cc| qr[cc * q + o] * v(cc)).sum();
                j += v(o) * (qv + 2.0 * prev[st + q + o]);
            }
            let y = yb[k] + a * dyb[k];
            let sv = (y.abs() - self.half_length).max(0.0);
            j += self.l1 * sv + self.quadratic * sv * sv;
        }
        self.accelerated_finish(a, j, gs, gd)
    }

    /// The accelerated step's end, either prediction: refuse a step that raised the team
    /// cost `j` (back to `U^k`), else take it; the momentum's restart and Nesterov's weights.
    fn accelerated_finish(&mut self, a: Real, j: Real, gs: Real, gd: Real) -> Real {
        let len = self.traj;
        let uphill = self.beta * gs + a * gd > 0.0;
        self.last_step = a;
        self.total[len..].fill(0.0);
        if self.beta > 0.0 && !(j <= self.j_x * (1.0 + 1e-12)) {
            self.refuse_accelerated();
            self.restarts += 1;
            return Real::INFINITY;
        }
        std::mem::swap(&mut self.u_xprev, &mut self.u_x);
        std::mem::swap(&mut self.e_xprev, &mut self.e_x);
        for (t, &p) in self.total[..len].iter_mut().zip(&self.prev) {
            *t = p + a * (*t - p);
        }
        for (u, &y) in self.u.iter_mut().zip(&self.u_old) {
            *u = (y + a * (*u - y)).clamp(self.lower, self.upper);
        }
        self.j_x = self.j_x.min(j);
        if uphill {
            self.t_nesterov = 1.0;
            self.beta = 0.0;
            self.restarts += 1;
        } else {
            let t = self.t_nesterov;
            let t_next = 0.5 * (1.0 + (1.0 + 4.0 * t * t).sqrt());
            self.beta = (t - 1.0) / t_next;
            self.t_nesterov = t_next;
        }
        self.dmax
    }

    /// Accelerated Jacobi, a step refused: back to `U^k`, `E(U^k)`; the momentum restarts.
    fn refuse_accelerated(&mut self) {
        let len = self.traj;
        self.total[..len].copy_from_slice(&self.e_x);
        self.e_xprev.copy_from_slice(&self.e_x);
        self.u.copy_from_slice(&self.u_x);
        self.u_xprev.copy_from_slice(&self.u_x);
        self.t_nesterov = 1.0;
        self.beta = 0.0;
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
        min_on_segment(
            0.0,
            a1,
            a2,
            nh,
            self.half_length,
            self.l1,
            self.quadratic,
            |k| {
                let i = k * n + self.ball;
                (self.prev[i] + self.ref_ball, self.total[i] - self.prev[i])
            },
        )
    }

    /// The Jacobi line searches after an incomplete exchange or a fixed-step round. A lost
    /// or late message is replaced by an older one, so the sums are not the team's: a line
    /// search on them (and the copy `E <- E + a (E* - E)` it updates) is wrong, and the copy
    /// stays wrong for the rest of the sample, since it is never summed afresh (measured:
    /// `probe_lossy`). So, every drone alike (the clock's bit):
    ///
    /// * a fixed-step round (the copy was out of sync; every message was the contribution
    ///   at the plan after the step `1/M`): the sums are the new copy, in sync when this
    ///   exchange was complete;
    /// * in sync and incomplete: the safe step `U <- U + (1/M) (U* - U)` towards the block
    ///   optima (computed from the copy in sync, so a convex combination of plans each no
    ///   worse than `U`, within the bounds), the copy estimated as `E + (1/M) (E* - E)`
    ///   and out of sync; accelerated: the step refused (`U^k`, `E(U^k)`, in sync).
    ///
    /// The directions and the momentum restart. Returns infinity (not a stopping round).
    fn lossy_round(&mut self, complete: bool) -> Real {
        let len = self.traj;
        self.total[len..].fill(0.0);
        self.gd_prev = 0.0;
        self.last_b = 0.0;
        if self.fixed_round || self.refreshing {
            self.refreshing = false;
            self.synced = complete;
            self.last_step = if self.fixed_round {
                self.step_weight
            } else {
                0.0
            };
            // Accelerated: no momentum, the cost at the plans unknown.
            self.u_x.copy_from_slice(&self.u);
            self.u_xprev.copy_from_slice(&self.u);
            self.e_x.copy_from_slice(&self.total[..len]);
            self.e_xprev.copy_from_slice(&self.total[..len]);
            self.t_nesterov = 1.0;
            self.beta = 0.0;
            self.j_x = Real::INFINITY;
            return Real::INFINITY;
        }
        if self.accel {
            self.refuse_accelerated();
            self.last_step = 0.0;
            return Real::INFINITY;
        }
        self.synced = false;
        let w = self.step_weight;
        for (t, &p) in self.total[..len].iter_mut().zip(&self.prev) {
            *t = p + w * (*t - p);
        }
        for (u, &uo) in self.u.iter_mut().zip(&self.u_old) {
            *u = (uo + w * (*u - uo)).clamp(self.lower, self.upper);
        }
        self.last_step = w;
        self.refresh();
        Real::INFINITY
    }

    /// The kind of its next message, what a lost one is replaced by on a link without
    /// latency: 0 its contribution at its plan (a sample's first exchange, a fixed-step
    /// round, a refresh of the conjugate directions, every round of the schemes without a
    /// line search), 1 at its candidate (the Jacobi line searches' rounds).
    pub fn message_kind(&self) -> usize {
        self.kind
    }

    /// Whether the last round was a fixed-step round (the copies out of sync: the step `1/M`,
    /// the message the contribution at the new plan).
    pub fn fixed_round(&self) -> bool {
        self.fixed_round
    }

    /// Whether its copy of the team's sums is in sync (the Jacobi line searches).
    pub fn synced(&self) -> bool {
        self.synced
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
