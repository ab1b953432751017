//! Distributed MPC: a controller on every drone, neighbours exchanging messages on the beam.
//!
//! The team problem is the centralized MPC's (DESIGN.md section 3) with the ball bound soft
//! by a smooth penalty:
//!
//! ```text
//! min_U  J(U) = E' Qbar E + sum_i U_i' R_i U_i + sum_k (w s_k + rho_b s_k^2)
//!        E = Phi X_0 - 1 (x) X_ref + sum_i Gamma_i U_i         (prediction.rs)
//!        s_k = max(0, |x_k| - L),   U_min <= U_i <= U_max    (hard, per drone)
//! ```
//!
//! Drone `i` decides `U_i` (its `N` lift deviations). It reads its own states
//! (`z_i'`, `phi_i'`, `z_i`, `phi_i`) and the load's (`x'`, `x`) and nothing else; what the
//! team shares is `E`, the predicted error trajectory, as a sum of the drones' contributions
//! `e_i = Phi_S_i X_S_i + Phi_L X_L / M - (X_ref,S_i + X_ref,L / M) + Gamma_i U_i`, summed by
//! two sweeps along the line of neighbours (`network`: a reduce to the last drone and a
//! broadcast back, so every drone holds the same `E` bit for bit and takes the same step).
//! Schemes:
//!
//! * [`Scheme::Jacobi`] (cooperative): each drone minimizes `J` over `U_i` with the others'
//!   plans fixed (its local QP: `U_i` with hard bounds and the team's soft ball rows), then
//!   `U_i <- U_i + a (U_i* - U_i)` with one `a` in `[0, 1]` for the team. By default `a` is
//!   the exact line search on `J` along the combined direction `d = U* - U`: the exchange
//!   carries every drone's candidate contribution `e_i(U_i*)` and two scalars
//!   (`r_i U_i' d_i`, `r_i d_i' d_i`), so each drone knows `E`, `E* - E` and the input
//!   terms and minimizes the convex piecewise quadratic `phi(a) = J(U + a d)` itself (Newton
//!   on `phi'`, bisection-safeguarded); with `jacobi_weight` a fixed `a` (`1/M`: the convex
//!   combination `sum_i a (U_i*, U_-i)` of points no worse than `U`). Either way every
//!   iterate is a convex combination of feasible plans, so it satisfies the input bounds,
//!   and `J` does not increase (the line search decreases it at least as much as `1/M`);
//!   with `J` strictly convex and continuously differentiable (`w -> 0`) and bounds per
//!   drone, the iterates converge to the centralized optimum (Stewart, Venkat, Rawlings,
//!   Wright, Pannocchia 2010). The stopping test is `max_i |U_i* - U_i|` (zero exactly at
//!   the optimum), not the step taken. Why it is slow: Jacobi is exactly steepest descent
//!   in the metric of the drones' block Hessians `D` (colift's iterates equal an independent
//!   dense iteration to 1e-9), whose cost gap shrinks by about `4 / kappa` per round,
//!   `kappa` the condition number of `D^-1/2 H D^-1/2` (136 to 3600 on the test states).
//!   With `jacobi_momentum` the team takes conjugate directions instead (nonlinear conjugate
//!   gradients preconditioned by the block map, Polak-Ribiere+; Nocedal and Wright 2006,
//!   5.2): `d = V - U` (`V` the block optima at `U`), `p = d + beta p^-`, `beta = max(0,
//!   g'(d - d^-) / (g'd)^-)` (`g` the team cost's gradient, each sum of the drones' own
//!   numbers, accurate near the optimum), `U <- U + a p` with the exact line search over
//!   `a` in `[0, a_max]`. `a_max` keeps every plan within its bounds: every drone reports
//!   (minimum in the exchange) how far it can extrapolate along `d` beyond `V` (`c`) and
//!   along `p^-` from `U`, `V` and `U + (1 + c) d`; the step stays in the hull of those
//!   plans, each within the bounds for every drone. `Gamma p` is linear in what every drone
//!   holds, so the message carries ten numbers beyond `E` and no second exchange. Steps
//!   beyond 1 are allowed (the plain line search stops at 1, where the convex combination
//!   ends). A step on the hull's edge, a non-descending `p` and a sample's first round
//!   restart the directions. On a quadratic piece with no bound changing it is the
//!   block-preconditioned conjugate-gradient method (at most as many rounds as free inputs
//!   in exact arithmetic).
//!   With `jacobi_acceleration` the iteration is Nesterov's accelerated one in the same
//!   metric (FISTA's `t_k`, with the function-value restart of O'Donoghue and Candes 2015):
//!   each drone extrapolates its own plan `Y_i = U_i + beta_k (U_i - U_i^(k-1))` (and its
//!   copy `E(Y) = E + beta_k (E - E^(k-1))`, linear, no message), solves its local QP at `Y`
//!   for `V_i`, and the exchange brings `E(V)`, `grad_i(Y)'d_i`, `grad_i(Y)'s_i`,
//!   `r_i d_i'd_i`, `r_i |Y_i|^2`, `r_i Y_i'd_i` (summed) and `-a_lo,i` (by the minimum;
//!   `a_lo,i` the least `a` with `Y_i + a (V_i - Y_i)` within the bounds). The step minimizes
//!   `J(Y + a (V - Y))` exactly over `a` in `[a_lo, 1]` (its slope at 0 the summed
//!   `grad'd`: the usual `sum q E dE` loses every digit near the optimum, where `dE` is 1e-8
//!   of `E`, and stalled both line searches near 1e-6 N), capped by the shortest exact step
//!   of the sample (an estimate of `1/L`), so every iterate is within the bounds. The
//!   momentum restarts (`beta = 0` next round) when the step went uphill at `Y` (the gradient
//!   scheme), and when `J` there is above `J(U^k) (1 + 1e-12)` (every drone knows both, from
//!   the same numbers) the team refuses the step and keeps `U^k`, so `J` does not rise beyond
//!   round-off. On a quadratic piece with no bound active this is accelerated gradient
//!   descent preconditioned by `D`: the cost gap shrinks by about `1/sqrt(kappa)` per round
//!   instead of `4/kappa`.
//! * [`Scheme::Admm`]: the sharing form `min sum_i f_i(U_i) + g(sum_i e_i)`,
//!   `f_i = U_i' R_i U_i` on the box, `g(E) = E' Qbar E + ball penalty`; each drone keeps a
//!   copy of the consensus trajectory `W` (`= M zbar`) and of the scaled dual `D`:
//!   `U_i <- argmin f_i + rho/2 |Gamma_i (U_i - U_i^k) + (E - W + D)/M|^2` (a box QP),
//!   exchange, then per stage component the prox `W <- argmin g(W) + rho/(2M) |W - D - E|^2`
//!   (closed form, piecewise quadratic on the ball rows), `D <- D + E - W` (Boyd et al.,
//!   Distributed optimization and statistical learning via ADMM, 2011, section 7.3); with
//!   over-relaxation `alpha` (`relaxation`) `E` in the last two is `alpha E + (1 - alpha) W`
//!   (their section 3.4.3). With `rho_balance = mu > 0`, residual balancing (their section
//!   3.4.1): after each exchange every drone computes the primal residual `|E - W| /
//!   sqrt(M)` and the dual residual `rho |z^k - z^(k-1)|` of the drones' copies (from `E`,
//!   `W`, and one summed scalar of the message: each drone's `|e_i^k - e_i^(k-1)|^2`), and
//!   doubles `rho` when the first exceeds `mu` times the second, halves it the other way,
//!   dividing the scaled dual by the same factor, within `rho 2^-6 ..= rho 2^6`: one local
//!   QP factored per level at set-up, so a change allocates nothing. On the channel
//!   prediction (below) the same sharing ADMM runs on the channel trajectory: the drones'
//!   contributions `c_i` (`q N`), their sum `S = W`, the consensus `Z` and the scaled dual
//!   `Y` (`q N` each), `U_i <- argmin f_i + rho/2 |Gamma_r,i (U_i - U_i^k) + (S - Z + Y)/M|_P^2`
//!   (a box QP with Hessian `2 R_i + rho Gamma_r,i' (I (x) P) Gamma_r,i`, one per level of
//!   `rho`), then per stage `Z_k <- argmin g_k(Z) + rho/(2M) |Z - Y_k - S^_k|_P^2` with
//!   `g_k(W) = W'Q_r W + 2 h_k'W + ball penalty on l_k + v_x'W`: an `q x q` system with the
//!   piecewise-quadratic ball term in the one direction `v_x`, in closed form by its
//!   breakpoints ([`ChannelProx`], factors per level at set-up), `Y_k <- Y_k + S^_k - Z_k`.
//!   `P = V'RV = I + (rho_ball - 1) v_x v_x'` is the dense ADMM's weighted penalty `R` seen
//!   in the channel. The accelerated ADMM (`admm_acceleration`) is on the dense prediction
//!   only.
//! * [`Scheme::NonCooperative`]: each drone minimizes its own cost (`Qbar` restricted to
//!   its own and the load's states, its input, the ball penalty) against the others' plans,
//!   full step: a Nash iteration, the baseline that shows what cooperation buys.
//!
//! **What a message carries** ([`Prediction`]). On the dense prediction ([`TeamPrediction`])
//! a message is `E` (`n N` numbers, `n = 4M + 2`) and every drone's products with it cost
//! `O(n N^2)`: the per-drone work grows with the team. The team model is exactly
//! `A = Lambda + V D V'`, `B = V B_r` with `q = 8` channel directions at every team size
//! ([`ChannelPrediction`]), so `E_k = L_k + V W_k` with `L_k` local block by block and the
//! channel trajectory `W = sum_i c_i` (`q N`), and
//! `E'QE = sum_k W_k' Q_r W_k + 2 h_k' W_k + c0`, `h = sum_i h_i` (`q N`, one term per
//! drone and the ball's shares). With `prediction = "auto"` (the default) or `"channel"`
//! the Jacobi schemes (the line search, plain, with conjugate directions or accelerated,
//! and a fixed `jacobi_weight`) exchange, stage by stage, `c_i,k` and `h_i,k`, then
//! `c0_i` and the scheme's scalars: `2 q N + 1` numbers plus those, whatever
//! `M` (`h` and `c0` do not change within a sample; they ride in every message so that a
//! stale one is whole). A drone's gradient is `Gamma_r,i' ((I (x) Q_r) W + h)`, the line
//! search's sums `h'dW + W'Q_r dW` and `dW'Q_r dW`, the ball's rows `l_k + v_x' W_k`: the same
//! arithmetic problem, rounded differently (equal to the dense iterates to 1e-8). ADMM
//! (not the accelerated one) exchanges the same `c_i,k`, `h_i,k`, `c0_i` and, with residual
//! balancing, one summed scalar (`|c_i^k - c_i^(k-1)|^2`): `2 q N + 2` numbers; its
//! iterates are not the dense ADMM's (the consensus lives in the channel, not in the `n N`
//! error space), the optimum is the same. The accelerated ADMM and the Nash scheme are on
//! the dense prediction (`auto` falls back to it and [`Dmpc::dense_because`] says why;
//! `"channel"` is then an error).
//!
//! Every sample: begin (read the states, shift the plans as a warm start), one exchange,
//! then up to `iterations` rounds of (local update, exchange); the team stops when every
//! drone's plan moved less than `tolerance` (and, for ADMM, `max |E - W|` is below it);
//! that bit per drone rides on the sample clock, outside the counted messages. So does the
//! team's "complete" bit of each exchange (every delivery the message just sent, not a
//! stale or late one): on an incomplete exchange the Jacobi line searches take the safe
//! step `1/M` (or, accelerated, keep the plans) and their copies of the sums go out of sync,
//! and out of sync they run fixed-step rounds, whose messages are the contributions at the
//! plans, until an exchange is complete ([`Agent::after_exchange`]; why: a stale sum put
//! into the line search and into the copy `E <- E + a (E* - E)` stays in it for the rest of
//! the sample, and drones beyond a lost broadcast message take other steps). A drone that
//! received no message at all in a sample falls back to its local law (its row of the team
//! LQR gain on the states it reads, clipped), and the counts say so ([`DmpcStats`]).
//!
//! Random streams: `dmpc-link-a-b` (message drops on the link from drone `a` to `b`).

mod admm;
mod agent;
mod channel;
pub mod network;
mod prediction;

pub use admm::ChannelProx;
pub use agent::Agent;
pub use channel::{
    ChannelError, ChannelFit, ChannelPrediction, CHANNEL_TOLERANCE, RANK_TOLERANCE, REFINEMENTS,
};

pub use network::{Delivery, Link, NetworkSettings, Traffic, MAX_LATENCY};
pub use prediction::TeamPrediction;

use super::{dlqr, Controller, InputBounds, StepInfo, StepStatus};
use crate::lti::DiscreteSs;
use crate::model::{Quantity, StateLayout};
use crate::Real;
use nalgebra::DMatrix;
use network::HEADER_BYTES;
use serde::{Deserialize, Serialize};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Instant;

/// Which distributed scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    /// Cooperative Jacobi iterations on the team objective.
    Jacobi,
    /// ADMM consensus on the shared predicted trajectory.
    Admm,
    /// Each drone its own cost (Nash iteration).
    #[serde(rename = "noncooperative")]
    NonCooperative,
}

impl Scheme {
    /// The name in files and tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Scheme::Jacobi => "jacobi",
            Scheme::Admm => "admm",
            Scheme::NonCooperative => "noncooperative",
        }
    }
}

/// How the agents run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// One thread, the drones in a fixed order (no allocation per step).
    #[default]
    Synchronous,
    /// One thread per drone, messages through channels (allocates its messages).
    Threads,
}

/// Which condensed prediction the agents work on (what a message carries).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Prediction {
    /// The channel where it applies (a scheme on the channel, [`Prediction::supports`], and
    /// a model that [`ChannelPrediction::new`] accepts), the dense one otherwise
    /// ([`Dmpc::prediction`] says which was used).
    #[default]
    Auto,
    /// [`TeamPrediction`]: a message carries the team's error trajectory `E` (`n N`
    /// numbers, `n = 4M + 2`), the per-drone work per round grows with `M`.
    Dense,
    /// [`ChannelPrediction`]: a message carries the channel trajectory `W` and the cost's
    /// offset `h` (`q N` each, `q = 8` at every team size) and its constant `c0`; the
    /// per-drone work per round does not depend on `M`. An error where it does not apply.
    Channel,
}

impl Prediction {
    /// The name in files and tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Prediction::Auto => "auto",
            Prediction::Dense => "dense",
            Prediction::Channel => "channel",
        }
    }

    /// Whether the agents of `settings` can run on the channel: cooperative Jacobi (the
    /// exact line search, plain, with the conjugate directions of `jacobi_momentum` or
    /// accelerated by `jacobi_acceleration`, or a fixed `jacobi_weight`) and ADMM (with
    /// `rho` fixed or residual balancing, any `relaxation`, `rho_ball`); not the accelerated
    /// ADMM (`admm_acceleration`) or the non-cooperative scheme (on the dense prediction only).
    pub fn supports(settings: &DmpcSettings) -> bool {
        match settings.scheme {
            Scheme::Jacobi => true,
            Scheme::Admm => !settings.admm_acceleration,
            Scheme::NonCooperative => false,
        }
    }
}

/// Settings of the distributed MPC.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DmpcSettings {
    /// The scheme.
    pub scheme: Scheme,
    /// Horizon `N` (1 to 500).
    pub horizon: usize,
    /// Diagonal of `Q`, one per state.
    pub q: Vec<Real>,
    /// Diagonal of `R`, one per drone.
    pub r: Vec<Real>,
    /// Iteration limit per sample (>= 1).
    pub iterations: u32,
    /// Stop when every plan moved less than this, N (> 0).
    pub tolerance: Real,
    /// Start each sample from the previous plans shifted by a stage.
    pub warm_start: bool,
    /// L1 weight `w` of the soft ball bound (>= 0; 0 makes the penalty smooth).
    pub ball_l1: Real,
    /// Quadratic weight `rho_b` of the soft ball bound (> 0).
    pub ball_quadratic: Real,
    /// ADMM penalty `rho` (> 0).
    pub rho: Real,
    /// Jacobi step weight `a` (in (0, 1], above `1/M` the cost may rise; `None`, the
    /// default: the exact line search on the team cost along the combined direction,
    /// `a` in `[0, 1]`).
    pub jacobi_weight: Option<Real>,
    /// ADMM over-relaxation `alpha` in `[1, 2)` (1: plain ADMM).
    #[serde(default = "default_relaxation")]
    pub relaxation: Real,
    /// Jacobi with the line search (`jacobi_weight = None`): conjugate directions
    /// (nonlinear conjugate gradients preconditioned by the drones' block optima,
    /// Polak-Ribiere+, restarted on the bounds' hull edge), the exact line search along
    /// them within the input bounds. Every iterate is within the bounds and the cost never
    /// rises; the message carries ten numbers beyond `E` instead of two. Default off: it has
    /// the lowest closed-loop cost of the Jacobi settings at 3 and 10 rounds on `team-2`,
    /// `team-4`, `team-8` without losses, but with a fifth of the messages lost it lost the
    /// ball on `team-2` and `team-4`, where the line search keeps it (README);
    /// `jacobi_acceleration` replaces it when set. (Sessions 7
    /// and 8: a plane search of the direction and the previous step, replaced in session 9.)
    #[serde(default = "default_momentum")]
    pub jacobi_momentum: bool,
    /// Jacobi with the line search (`jacobi_weight = None`): accelerate it (Nesterov's
    /// extrapolation with a function-value restart, O'Donoghue and Candes 2015). Each drone
    /// extrapolates its own plan, `Y_i = U_i + beta (U_i - U_i^(k-1))`, solves its local QP
    /// there, and the team steps from `Y` towards the block optima by the exact line search
    /// restricted to the steps that keep every plan within its bounds (and no longer than the
    /// sample's shortest exact step); the momentum restarts when a step went uphill at `Y`,
    /// and a step that would raise the team cost is refused (the momentum restarts), so every
    /// iterate is within the bounds and the cost does not rise beyond round-off. The message
    /// carries six numbers beyond `E` instead of two. Default off (session 9: no lower
    /// closed-loop cost than the line search at 1, 3 or 10 rounds; README). When set it
    /// replaces `jacobi_momentum`.
    #[serde(default = "default_acceleration")]
    pub jacobi_acceleration: bool,
    /// ADMM residual balancing (Boyd et al. 2011, 3.4.1): the factor `mu` (> 1) by which the
    /// primal and dual residuals may differ before `rho` is doubled or halved (the scaled
    /// dual rescaled), within `rho 2^-RHO_LEVELS ..= rho 2^RHO_LEVELS` (a local QP factored
    /// per level at set-up); 0: `rho` fixed. Default 10 (session 9: the closed-loop cost at 10
    /// rounds on `team-8` 1.0067 of the centralized against 1.0148 with `rho` fixed, the same
    /// at 2 and 4 drones; README). Not used with `admm_acceleration`.
    #[serde(default = "default_rho_balance")]
    pub rho_balance: Real,
    /// ADMM's penalty on the ball's rows of the consensus, as a factor of `rho` (> 0; 1: one
    /// `rho` for every row). The team cost's curvature on those rows is up to `1 +
    /// ball_quadratic / q` times the others' where the ball bound is active.
    #[serde(default = "default_rho_ball")]
    pub rho_ball: Real,
    /// ADMM accelerated (Goldstein, O'Donoghue, Setzer, Baraniuk 2014, fast ADMM with
    /// restart): the consensus copy, the dual and each drone's share of the copy extrapolated
    /// by Nesterov's weights, restarted when the combined residual does not fall by
    /// `0.999`; one summed number more per message. When set it replaces `rho_balance`.
    /// Default off (session 9: 1.15 to 1.60 times the centralized closed-loop cost at 1 round,
    /// 1.02 to 1.09 at 3; README); the setting that converges at 8 drones.
    #[serde(default = "default_admm_acceleration")]
    pub admm_acceleration: bool,
    /// The prediction the agents work on (default [`Prediction::Auto`]: the channel for
    /// the schemes it supports on a model with an exact channel).
    #[serde(default)]
    pub prediction: Prediction,
    /// The network.
    pub network: NetworkSettings,
    /// How the agents run.
    pub mode: Mode,
}

impl DmpcSettings {
    /// The study's weights (`Q = I`, `R = 0.004 I`) for `n_drones`, horizon 12.
    pub fn study(scheme: Scheme, n_drones: usize) -> Self {
        let layout = StateLayout::new(n_drones);
        DmpcSettings {
            scheme,
            horizon: 12,
            q: vec![1.0; layout.n_states()],
            r: vec![0.004; n_drones],
            iterations: 10,
            tolerance: 1e-6,
            warm_start: true,
            ball_l1: 0.0,
            ball_quadratic: 1000.0,
            rho: 1.0,
            jacobi_weight: None,
            relaxation: default_relaxation(),
            jacobi_momentum: default_momentum(),
            jacobi_acceleration: default_acceleration(),
            rho_balance: default_rho_balance(),
            rho_ball: default_rho_ball(),
            admm_acceleration: default_admm_acceleration(),
            prediction: Prediction::Auto,
            network: NetworkSettings::default(),
            mode: Mode::Synchronous,
        }
    }

    /// Checks every field for a team of `n` states and `m` drones.
    pub fn validate(&self, n: usize, m: usize) -> Result<(), DmpcError> {
        let bad = |key: &str, value: String, allowed: &str| {
            Err(DmpcError::Invalid {
                key: key.into(),
                value,
                allowed: allowed.into(),
            })
        };
        if !(1..=super::MAX_HORIZON).contains(&self.horizon) {
            return bad("horizon", self.horizon.to_string(), "1 to 500");
        }
        if self.q.len() != n || self.q.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return bad(
                "q",
                format!("{:?}", self.q),
                &format!("{n} finite entries >= 0"),
            );
        }
        if self.r.len() != m || self.r.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return bad(
                "r",
                format!("{:?}", self.r),
                &format!("{m} finite entries > 0"),
            );
        }
        if self.iterations == 0 || self.iterations > 100_000 {
            return bad("iterations", self.iterations.to_string(), "1 to 100000");
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return bad("tolerance", self.tolerance.to_string(), "finite and > 0");
        }
        if !(self.ball_l1.is_finite() && self.ball_l1 >= 0.0) {
            return bad("ball_l1", self.ball_l1.to_string(), "finite and >= 0");
        }
        if !(self.ball_quadratic.is_finite() && self.ball_quadratic > 0.0) {
            return bad(
                "ball_quadratic",
                self.ball_quadratic.to_string(),
                "finite and > 0",
            );
        }
        if !(self.rho.is_finite() && self.rho > 0.0) {
            return bad("rho", self.rho.to_string(), "finite and > 0");
        }
        if let Some(a) = self.jacobi_weight {
            if !(a.is_finite() && a > 0.0 && a <= 1.0) {
                return bad("jacobi_weight", a.to_string(), "in (0, 1]");
            }
        }
        if !(self.rho_balance.is_finite() && (self.rho_balance == 0.0 || self.rho_balance > 1.0)) {
            return bad(
                "rho_balance",
                self.rho_balance.to_string(),
                "0 (rho fixed) or a finite factor > 1",
            );
        }
        if !(self.rho_ball.is_finite() && self.rho_ball > 0.0 && self.rho_ball <= 1e6) {
            return bad(
                "rho_ball",
                self.rho_ball.to_string(),
                "finite, > 0 and <= 1e6",
            );
        }
        if !(self.relaxation.is_finite() && (1.0..2.0).contains(&self.relaxation)) {
            return bad("relaxation", self.relaxation.to_string(), "in [1, 2)");
        }
        if self.prediction == Prediction::Channel && !Prediction::supports(self) {
            return bad(
                "prediction",
                format!("\"channel\" with scheme \"{}\"", self.scheme.as_str()),
                "\"channel\" for the jacobi and admm schemes (admm with admm_acceleration and noncooperative are on the dense prediction only); \"auto\" or \"dense\" otherwise",
            );
        }
        if self.network.latency > MAX_LATENCY {
            return bad(
                "network.latency",
                self.network.latency.to_string(),
                "0 to 50 samples",
            );
        }
        if !(self.network.drop.is_finite() && (0.0..=1.0).contains(&self.network.drop)) {
            return bad(
                "network.drop",
                self.network.drop.to_string(),
                "a probability from 0 to 1",
            );
        }
        Ok(())
    }
}

fn default_relaxation() -> Real {
    1.0
}

fn default_momentum() -> bool {
    false
}

fn default_acceleration() -> bool {
    false
}

fn default_rho_balance() -> Real {
    10.0
}

fn default_rho_ball() -> Real {
    1.0
}

fn default_admm_acceleration() -> bool {
    false
}

/// ADMM residual balancing: `rho` ranges over `rho 2^-RHO_LEVELS ..= rho 2^RHO_LEVELS`.
pub const RHO_LEVELS: usize = 6;

/// A distributed MPC that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DmpcError {
    /// A setting out of its domain.
    #[error("`{key}` = {value}: {allowed}")]
    Invalid {
        /// The setting.
        key: String,
        /// What was given.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// A drone's local QP could not be set up.
    #[error("drone {drone}: local QP: {message}")]
    Local {
        /// The drone (from 1).
        drone: usize,
        /// The QP's error.
        message: String,
    },
    /// The local laws' LQR gain could not be computed.
    #[error("the local laws' LQR gain: {0}")]
    Lqr(String),
}

/// What the team did, summed over the samples since the last reset.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct DmpcStats {
    /// Samples run.
    pub samples: u64,
    /// Rounds (local updates) summed over samples.
    pub iterations: u64,
    /// Samples that stopped at the iteration limit.
    pub at_limit: u64,
    /// Messages, bytes, drops, stale deliveries.
    pub traffic: Traffic,
    /// Per drone: samples in which it received no message and applied its local law.
    pub fallback: Vec<u64>,
    /// Per drone: samples in which it used at least one stale or missing message.
    pub stale: Vec<u64>,
    /// Exchanges (a sample's first and one per round) in which some delivery, anywhere in
    /// the team, was not the message just sent (lost, or late by the latency).
    pub incomplete: u64,
    /// Jacobi line searches: incomplete rounds in which the team, its copies in sync, took
    /// the safe step `1/M` instead of the line search (accelerated: kept its plans).
    pub safe_steps: u64,
    /// Jacobi line searches: fixed-step rounds (the copies out of sync after an incomplete
    /// exchange: the step `1/M`, the plans' contributions summed afresh).
    pub fixed_rounds: u64,
}

impl DmpcStats {
    /// One sentence for a run's outcome: the fallbacks and stale messages, or `None`.
    pub fn outcome(&self) -> Option<String> {
        let mut parts = vec![];
        let fell: Vec<String> = self
            .fallback
            .iter()
            .enumerate()
            .filter(|(_, &n)| n > 0)
            .map(|(i, n)| format!("drone {} in {n}", i + 1))
            .collect();
        if !fell.is_empty() {
            parts.push(format!(
                "no message arrived, local law applied: {} of {} samples",
                fell.join(", "),
                self.samples
            ));
        }
        let stale: u64 = self.stale.iter().sum();
        if stale > 0 {
            parts.push(format!(
                "{} of {} messages lost, {} deliveries used the last plan received",
                self.traffic.dropped, self.traffic.messages, self.traffic.stale
            ));
        }
        if self.incomplete > 0 {
            let exchanges = self.samples + self.iterations;
            let mut text = format!(
                "{} of {exchanges} exchanges incomplete (a message lost or late)",
                self.incomplete
            );
            if self.safe_steps + self.fixed_rounds > 0 {
                text += &format!(
                    ", {} safe steps instead of the line search and {} fixed-step rounds to resynchronize",
                    self.safe_steps, self.fixed_rounds
                );
            }
            parts.push(text);
        }
        (!parts.is_empty()).then(|| parts.join("; "))
    }
}

/// The receiving ends of one drone and its exchange buffers.
#[derive(Debug, Clone)]
struct Endpoint {
    from_left: Option<Link>,
    from_right: Option<Link>,
    recv_l: Vec<Real>,
    recv_r: Vec<Real>,
    lsum: Vec<Real>,
    rsum: Vec<Real>,
    fresh: bool,
    stale: bool,
    /// Some delivery of this exchange was not the message just sent.
    incomplete: bool,
    /// The kind of this exchange's messages ([`Agent::message_kind`]).
    kind: usize,
    /// With latency: the right sweep carries the right partial sums `R_i = e_i + R_(i+1)`
    /// and a drone's sum is `L_(i-1) + e_i + R_(i+1)`, its own contribution the one just
    /// computed (a broadcast team sum, late, would hold its own of several samples ago).
    two_sided: bool,
    traffic: Traffic,
    ns: u64,
    /// Entries from here on are reduced by the minimum, the others summed.
    min_from: usize,
    /// Nothing ever arrived from the right neighbour.
    right_missing: bool,
}

impl Endpoint {
    fn receive(
        link: &mut Link,
        t: u64,
        msg: &[Real],
        kind: usize,
        out: &mut [Real],
        tr: &mut Traffic,
    ) -> Delivery {
        tr.messages += 1;
        tr.bytes += 8 * msg.len() as u64 + HEADER_BYTES;
        let lost = link.draw_drop();
        tr.dropped += lost as u64;
        let d = link.deliver(t, (!lost).then_some(msg), kind, out);
        if d != Delivery::Fresh {
            tr.stale += 1;
        }
        d
    }

    fn receive_left(&mut self, t: u64, msg: &[Real]) {
        if let Some(link) = self.from_left.as_mut() {
            let d = Self::receive(link, t, msg, self.kind, &mut self.recv_l, &mut self.traffic);
            self.fresh |= d == Delivery::Fresh;
            self.stale |= d != Delivery::Fresh;
            self.incomplete |= d != Delivery::Fresh || link.latency() > 0;
        }
    }

    fn receive_right(&mut self, t: u64, msg: &[Real]) {
        if let Some(link) = self.from_right.as_mut() {
            let d = Self::receive(link, t, msg, self.kind, &mut self.recv_r, &mut self.traffic);
            self.fresh |= d == Delivery::Fresh;
            self.stale |= d != Delivery::Fresh;
            self.incomplete |= d != Delivery::Fresh || link.latency() > 0;
            self.right_missing = d == Delivery::Missing;
        }
    }

    /// `out = a (+) b` entry by entry: the sum, or the minimum from `min_from` on; `a`
    /// absent (no neighbour on that side): `b`.
    fn combine(out: &mut [Real], a: Option<&[Real]>, b: &[Real], min_from: usize) {
        match a {
            None => out.copy_from_slice(b),
            Some(a) => {
                for (c, ((o, &x), &y)) in out.iter_mut().zip(a).zip(b).enumerate() {
                    *o = if c < min_from { x + y } else { x.min(y) };
                }
            }
        }
    }

    fn left_sum(&mut self, e: &[Real]) {
        let left = self.from_left.is_some().then_some(&self.recv_l[..]);
        Self::combine(&mut self.lsum, left, e, self.min_from);
    }

    /// The right sweep broadcasts the team sum: the last drone's left sum, passed on
    /// unchanged, so every drone holds the same numbers bit for bit (its own left sum when
    /// nothing ever arrived from the right). With latency (`two_sided`) it passes on the
    /// right partial sum `e_i + R_(i+1)` instead.
    fn broadcast(&mut self, e: &[Real]) {
        let right = (self.from_right.is_some() && !self.right_missing).then_some(&self.recv_r[..]);
        if self.two_sided {
            Self::combine(&mut self.rsum, right, e, self.min_from);
        } else if let Some(r) = right {
            self.rsum.copy_from_slice(r);
        } else {
            self.rsum.copy_from_slice(&self.lsum);
        }
    }

    /// The drone's sum: the broadcast team sum, or with latency `L_(i-1) + e_i + R_(i+1)`.
    fn total(&self, out: &mut [Real]) {
        if self.two_sided {
            let right =
                (self.from_right.is_some() && !self.right_missing).then_some(&self.recv_r[..]);
            Self::combine(out, right, &self.lsum, self.min_from);
        } else {
            out.copy_from_slice(&self.rsum);
        }
    }
}

/// The distributed MPC of a team: one [`Agent`] per drone and the network between them.
#[derive(Debug, Clone)]
pub struct Dmpc {
    label: String,
    settings: DmpcSettings,
    agents: Vec<Agent>,
    ends: Vec<Endpoint>,
    sample: u64,
    warm: bool,
    stats: DmpcStats,
    last_ns: Vec<u64>,
    last_rounds: u32,
    half_length: Real,
    ball: usize,
    used: Prediction,
    refusal: Option<String>,
}

impl Dmpc {
    /// Builds the team's controllers on the design model `sys` (the study's state layout,
    /// one input per drone) with input bounds and the beam's half length `L`.
    pub fn new(
        label: impl Into<String>,
        sys: &DiscreteSs,
        bounds: &InputBounds,
        half_length: Real,
        settings: DmpcSettings,
    ) -> Result<Self, DmpcError> {
        let (n, m) = (sys.a.nrows(), sys.b.ncols());
        if StateLayout::new(m).n_states() != n {
            return Err(DmpcError::Invalid {
                key: "model".into(),
                value: format!("{n} states, {m} inputs"),
                allowed: "the study's layout: 2 (1 + 2M) states for M drones".into(),
            });
        }
        settings.validate(n, m)?;
        if bounds.lower.len() != m || bounds.upper.len() != m {
            return Err(DmpcError::Invalid {
                key: "input_bounds".into(),
                value: format!("{} / {} entries", bounds.lower.len(), bounds.upper.len()),
                allowed: format!("{m} entries each"),
            });
        }
        let pred = Arc::new(TeamPrediction::new(sys, settings.horizon));
        let (channel, refusal) = match settings.prediction {
            Prediction::Dense => (None, None),
            Prediction::Auto if !Prediction::supports(&settings) => (
                None,
                Some(format!(
                    "scheme {} with these settings is not on the channel",
                    settings.scheme.as_str()
                )),
            ),
            p => match ChannelPrediction::new(sys, settings.horizon, &settings.q) {
                Ok(c) => (Some(Arc::new(c)), None),
                Err(e) if p == Prediction::Channel => {
                    return Err(DmpcError::Invalid {
                        key: "prediction".into(),
                        value: "\"channel\"".into(),
                        allowed: format!(
                            "a model with an exact channel ({e}); \"auto\" or \"dense\" otherwise"
                        ),
                    })
                }
                Err(e) => (None, Some(e.to_string())),
            },
        };
        let lqr = dlqr(
            sys,
            &DMatrix::from_diagonal(&settings.q.clone().into()),
            &DMatrix::from_diagonal(&settings.r.clone().into()),
        )
        .map_err(|e| DmpcError::Lqr(e.to_string()))?;
        let agents = (0..m)
            .map(|i| {
                Agent::new(
                    i,
                    pred.clone(),
                    &settings,
                    bounds.lower[i],
                    bounds.upper[i],
                    half_length,
                    &lqr.k,
                    channel.clone(),
                )
            })
            .collect::<Result<Vec<_>, _>>()?;
        let len = agents[0].message_len();
        let stage = agents[0].message_stage();
        let net = settings.network;
        let ends = (0..m)
            .map(|i| Endpoint {
                from_left: (i > 0).then(|| Link::new(&net, i - 1, i, len, stage)),
                from_right: (i + 1 < m).then(|| Link::new(&net, i + 1, i, len, stage)),
                recv_l: vec![0.0; len],
                recv_r: vec![0.0; len],
                lsum: vec![0.0; len],
                rsum: vec![0.0; len],
                fresh: false,
                stale: false,
                incomplete: false,
                kind: 0,
                two_sided: net.latency > 0,
                traffic: Traffic::default(),
                ns: 0,
                min_from: len - Agent::min_entries(&settings),
                right_missing: false,
            })
            .collect();
        Ok(Dmpc {
            label: label.into(),
            settings,
            agents,
            ends,
            sample: 0,
            warm: false,
            stats: DmpcStats {
                fallback: vec![0; m],
                stale: vec![0; m],
                ..Default::default()
            },
            last_ns: vec![0; m],
            last_rounds: 0,
            half_length,
            ball: StateLayout::new(m).position(Quantity::BallPosition),
            used: if channel.is_some() {
                Prediction::Channel
            } else {
                Prediction::Dense
            },
            refusal,
        })
    }

    /// The prediction the agents run on: [`Prediction::Channel`] or [`Prediction::Dense`]
    /// (what [`Prediction::Auto`] chose).
    pub fn prediction(&self) -> Prediction {
        self.used
    }

    /// Why [`Prediction::Auto`] fell back to the dense prediction (`None` on the channel or
    /// when `dense` was asked for).
    pub fn dense_because(&self) -> Option<&str> {
        self.refusal.as_deref()
    }

    /// The agents (drone `i` at index `i - 1`).
    pub fn agents(&self) -> &[Agent] {
        &self.agents
    }

    /// The settings.
    pub fn settings(&self) -> &DmpcSettings {
        &self.settings
    }

    /// What the team did since the last reset.
    pub fn stats(&self) -> &DmpcStats {
        &self.stats
    }

    /// Per drone: its compute time in the last sample, ns (waiting for messages excluded).
    pub fn last_compute_ns(&self) -> &[u64] {
        &self.last_ns
    }

    /// Rounds (local updates) of the last sample.
    pub fn last_rounds(&self) -> u32 {
        self.last_rounds
    }

    /// Messages sent per sample (`2 (M - 1)` per exchange, one exchange per round plus one).
    pub fn messages_last_sample(&self) -> u64 {
        2 * (self.agents.len() as u64 - 1) * (self.last_rounds as u64 + 1)
    }

    /// The team cost `J(U)` of the current plans (with the ball penalty), from drone 1's copy
    /// of `E`.
    pub fn team_cost(&self) -> Real {
        let nh = self.settings.horizon;
        let a0 = &self.agents[0];
        let mut j = a0.predicted_cost();
        for (a, &r) in self.agents.iter().zip(&self.settings.r) {
            j += r * a.plan().iter().map(|u| u * u).sum::<Real>();
        }
        for k in 0..nh {
            let s = (a0.predicted_ball(k).abs() - self.half_length).max(0.0);
            j += self.settings.ball_l1 * s + self.settings.ball_quadratic * s * s;
        }
        j
    }

    /// Runs one sample: every drone's plans from `x`, `x_ref`; the first inputs into `u`.
    /// Returns the rounds taken and whether the team converged.
    fn run_sample(&mut self, x: &[Real], x_ref: &[Real], u: &mut [Real]) -> (u32, bool) {
        match self.settings.mode {
            Mode::Synchronous => self.run_synchronous(x, x_ref, u),
            Mode::Threads => self.run_threads(x, x_ref, u),
        }
    }

    /// Whether the agents run a Jacobi line search (plain, conjugate or accelerated).
    fn line_search(&self) -> bool {
        self.settings.scheme == Scheme::Jacobi && self.settings.jacobi_weight.is_none()
    }

    fn run_synchronous(&mut self, x: &[Real], x_ref: &[Real], u: &mut [Real]) -> (u32, bool) {
        let t = self.sample;
        let warm = self.warm && self.settings.warm_start;
        let m = self.agents.len();
        for (a, ep) in self.agents.iter_mut().zip(&mut self.ends) {
            let t0 = Instant::now();
            a.begin(x, x_ref, warm);
            ep.fresh = false;
            ep.stale = false;
            ep.ns = t0.elapsed().as_nanos() as u64;
        }
        let complete = self.exchange(t);
        self.stats.incomplete += !complete as u64;
        let line = self.line_search();
        for (a, ep) in self.agents.iter_mut().zip(&mut self.ends) {
            let t0 = Instant::now();
            a.after_first_exchange(complete);
            ep.ns += t0.elapsed().as_nanos() as u64;
        }
        let (mut rounds, mut converged) = (0, false);
        while rounds < self.settings.iterations {
            let mut worst: Real = 0.0;
            for (a, ep) in self.agents.iter_mut().zip(&mut self.ends) {
                let t0 = Instant::now();
                worst = worst.max(a.iterate());
                ep.ns += t0.elapsed().as_nanos() as u64;
            }
            let complete = self.exchange(t);
            let fixed = self.agents[0].fixed_round();
            Self::count_round(&mut self.stats, line, complete, fixed);
            for (a, ep) in self.agents.iter_mut().zip(&mut self.ends) {
                let t0 = Instant::now();
                worst = worst.max(a.after_exchange(complete));
                ep.ns += t0.elapsed().as_nanos() as u64;
            }
            rounds += 1;
            if worst < self.settings.tolerance {
                converged = true;
                break;
            }
        }
        for i in 0..m {
            u[i] = if self.ends[i].fresh {
                self.agents[i].first_input()
            } else {
                self.agents[i].local_law(x, x_ref)
            };
        }
        (rounds, converged)
    }

    /// A round's counts in `stats` (after its exchange): an incomplete exchange, and what
    /// the Jacobi line searches (`line`) do about it (`fixed`: a fixed-step round).
    fn count_round(stats: &mut DmpcStats, line: bool, complete: bool, fixed: bool) {
        stats.incomplete += !complete as u64;
        if line {
            stats.fixed_rounds += fixed as u64;
            stats.safe_steps += (!complete && !fixed) as u64;
        }
    }

    /// One exchange: the left sweep, then the right sweep, then every drone's sum. Returns
    /// whether it was complete (every delivery the message just sent): each drone knows
    /// that of its own deliveries, and the bit rides on the sample clock, as the converged
    /// bit does, so every drone has the team's.
    fn exchange(&mut self, t: u64) -> bool {
        let m = self.agents.len();
        let kind = self.agents[0].message_kind();
        for ep in &mut self.ends {
            ep.incomplete = false;
            ep.kind = kind;
        }
        for i in 0..m {
            let t0 = Instant::now();
            let (before, rest) = self.ends.split_at_mut(i);
            if i > 0 {
                rest[0].receive_left(t, &before[i - 1].lsum);
            }
            rest[0].left_sum(self.agents[i].contribution());
            rest[0].ns += t0.elapsed().as_nanos() as u64;
        }
        for i in (0..m).rev() {
            let t0 = Instant::now();
            let (head, after) = self.ends.split_at_mut(i + 1);
            if i + 1 < m {
                head[i].receive_right(t, &after[0].rsum);
            }
            head[i].broadcast(self.agents[i].contribution());
            head[i].total(self.agents[i].total_mut());
            head[i].ns += t0.elapsed().as_nanos() as u64;
        }
        self.ends.iter().all(|e| !e.incomplete)
    }

    fn run_threads(&mut self, x: &[Real], x_ref: &[Real], u: &mut [Real]) -> (u32, bool) {
        let t = self.sample;
        let warm = self.warm && self.settings.warm_start;
        let m = self.agents.len();
        let (iterations, tolerance) = (self.settings.iterations, self.settings.tolerance);
        // Channels: to the right neighbour (left sweep), to the left neighbour (right sweep),
        // and the sample clock (each drone's converged bit up, continue/stop down).
        let mut to_right: Vec<Option<mpsc::Sender<Vec<Real>>>> = (0..m).map(|_| None).collect();
        let mut from_left: Vec<Option<mpsc::Receiver<Vec<Real>>>> = (0..m).map(|_| None).collect();
        let mut to_left: Vec<Option<mpsc::Sender<Vec<Real>>>> = (0..m).map(|_| None).collect();
        let mut from_right: Vec<Option<mpsc::Receiver<Vec<Real>>>> = (0..m).map(|_| None).collect();
        for i in 0..m.saturating_sub(1) {
            let (s, r) = mpsc::channel();
            to_right[i] = Some(s);
            from_left[i + 1] = Some(r);
            let (s, r) = mpsc::channel();
            to_left[i + 1] = Some(s);
            from_right[i] = Some(r);
        }
        let (up_tx, up_rx) = mpsc::channel::<(usize, Real)>();
        // After each exchange: each drone's incomplete bit and whether its round was a
        // fixed-step one up, the team's complete bit down.
        let (inc_tx, inc_rx) = mpsc::channel::<(usize, bool, bool)>();
        let mut downs = vec![];
        let mut oks = vec![];
        let mut result = (0, false);
        let line = self.line_search();
        let stats = &mut self.stats;
        std::thread::scope(|scope| {
            for (i, ((a, ep), ((tr, fl), (tl, fr)))) in self
                .agents
                .iter_mut()
                .zip(&mut self.ends)
                .zip(
                    to_right
                        .drain(..)
                        .zip(from_left.drain(..))
                        .zip(to_left.drain(..).zip(from_right.drain(..))),
                )
                .enumerate()
            {
                let (down_tx, down_rx) = mpsc::channel::<bool>();
                downs.push(down_tx);
                let (ok_tx, ok_rx) = mpsc::channel::<bool>();
                oks.push(ok_tx);
                let up = up_tx.clone();
                let inc = inc_tx.clone();
                // The team's complete bit for this exchange, through the sample clock.
                let agree = move |a: &Agent, ep: &Endpoint| {
                    let _ = inc.send((i, ep.incomplete, a.fixed_round()));
                    ok_rx.recv().unwrap_or(false)
                };
                scope.spawn(move || {
                    let exchange = |a: &mut Agent, ep: &mut Endpoint| {
                        ep.incomplete = false;
                        ep.kind = a.message_kind();
                        if let Some(rx) = &fl {
                            let msg = rx.recv().expect("left neighbour hung up");
                            let t0 = Instant::now();
                            ep.receive_left(t, &msg);
                            ep.ns += t0.elapsed().as_nanos() as u64;
                        }
                        let t0 = Instant::now();
                        ep.left_sum(a.contribution());
                        ep.ns += t0.elapsed().as_nanos() as u64;
                        if let Some(tx) = &tr {
                            let _ = tx.send(ep.lsum.clone());
                        }
                        if let Some(rx) = &fr {
                            let msg = rx.recv().expect("right neighbour hung up");
                            let t0 = Instant::now();
                            ep.receive_right(t, &msg);
                            ep.ns += t0.elapsed().as_nanos() as u64;
                        }
                        let t0 = Instant::now();
                        ep.broadcast(a.contribution());
                        ep.total(a.total_mut());
                        ep.ns += t0.elapsed().as_nanos() as u64;
                        if let Some(tx) = &tl {
                            let _ = tx.send(ep.rsum.clone());
                        }
                    };
                    let t0 = Instant::now();
                    a.begin(x, x_ref, warm);
                    ep.fresh = false;
                    ep.stale = false;
                    ep.ns = t0.elapsed().as_nanos() as u64;
                    exchange(a, ep);
                    let complete = agree(a, ep);
                    let t0 = Instant::now();
                    a.after_first_exchange(complete);
                    ep.ns += t0.elapsed().as_nanos() as u64;
                    loop {
                        if !down_rx.recv().unwrap_or(false) {
                            break;
                        }
                        let t0 = Instant::now();
                        let mut worst = a.iterate();
                        ep.ns += t0.elapsed().as_nanos() as u64;
                        exchange(a, ep);
                        let complete = agree(a, ep);
                        let t0 = Instant::now();
                        worst = worst.max(a.after_exchange(complete));
                        ep.ns += t0.elapsed().as_nanos() as u64;
                        let _ = up.send((i, worst));
                    }
                });
            }
            drop(up_tx);
            drop(inc_tx);
            // Every drone's bits after an exchange: the team's complete bit back to each;
            // whether drone 1's round was a fixed-step one (every drone's is the same).
            let agree = || {
                let (mut complete, mut fixed) = (true, false);
                for _ in 0..m {
                    if let Ok((i, incomplete, f)) = inc_rx.recv() {
                        complete &= !incomplete;
                        fixed |= i == 0 && f;
                    }
                }
                for o in &oks {
                    let _ = o.send(complete);
                }
                (complete, fixed)
            };
            stats.incomplete += !agree().0 as u64;
            let (mut rounds, mut converged) = (0, false);
            while rounds < iterations {
                for d in &downs {
                    let _ = d.send(true);
                }
                let (complete, fixed) = agree();
                Self::count_round(stats, line, complete, fixed);
                let mut worst: Real = 0.0;
                for _ in 0..m {
                    if let Ok((_, w)) = up_rx.recv() {
                        worst = worst.max(w);
                    }
                }
                rounds += 1;
                if worst < tolerance {
                    converged = true;
                    break;
                }
            }
            for d in &downs {
                let _ = d.send(false);
            }
            result = (rounds, converged);
        });
        for i in 0..m {
            u[i] = if self.ends[i].fresh {
                self.agents[i].first_input()
            } else {
                self.agents[i].local_law(x, x_ref)
            };
        }
        result
    }
}

impl Controller for Dmpc {
    fn label(&self) -> &str {
        &self.label
    }

    fn reset(&mut self) {
        for a in &mut self.agents {
            a.reset();
        }
        for ep in &mut self.ends {
            for l in [ep.from_left.as_mut(), ep.from_right.as_mut()]
                .into_iter()
                .flatten()
            {
                l.reset();
            }
        }
        let m = self.agents.len();
        self.stats = DmpcStats {
            fallback: vec![0; m],
            stale: vec![0; m],
            ..Default::default()
        };
        self.sample = 0;
        self.warm = false;
    }

    fn step(&mut self, x: &[Real], x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        let m = self.agents.len();
        assert_eq!(u.len(), m, "u has {} entries, the team {m} drones", u.len());
        if x.iter().chain(x_ref).any(|v| !v.is_finite()) {
            // Hover (zero lift deviation) until the state is finite again.
            u.fill(0.0);
            let mut info = StepInfo::static_law(false);
            info.status = StepStatus::BadInput;
            return info;
        }
        for ep in &mut self.ends {
            ep.traffic = Traffic::default();
        }
        let (rounds, converged) = self.run_sample(x, x_ref, u);
        self.last_rounds = rounds;
        self.stats.samples += 1;
        self.stats.iterations += rounds as u64;
        self.stats.at_limit += (!converged) as u64;
        for (i, ep) in self.ends.iter().enumerate() {
            self.last_ns[i] = ep.ns;
            self.stats.fallback[i] += (!ep.fresh) as u64;
            self.stats.stale[i] += ep.stale as u64;
            let t = &mut self.stats.traffic;
            t.messages += ep.traffic.messages;
            t.bytes += ep.traffic.bytes;
            t.dropped += ep.traffic.dropped;
            t.stale += ep.traffic.stale;
        }
        self.sample += 1;
        self.warm = true;
        let a0 = &self.agents[0];
        let violation = (0..self.settings.horizon)
            .map(|k| a0.predicted_ball(k).abs() - self.half_length)
            .fold(0.0, Real::max);
        StepInfo {
            status: if converged {
                StepStatus::Solved
            } else {
                StepStatus::MaxIterations
            },
            iterations: rounds,
            saturated: false,
            predicted_violation: violation,
            current_violation: (x[self.ball].abs() - self.half_length).max(0.0),
            hard_feasible: None,
        }
    }
}
