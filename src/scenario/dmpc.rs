//! The distributed MPC from a scenario file: `controller = { type = "dmpc", .. }` builds a
//! [`Dmpc`] (one controller object per drone, messages between neighbours on the beam) with
//! its [`DmpcSettings`], and `colift simulate` reports what the team did in the run's
//! outcome (rounds, messages, bytes, losses, stale deliveries, local-law fallbacks).
//!
//! Keys (all but `type` optional; the defaults are [`DmpcSettings::study`]'s):
//!
//! ```toml
//! controller = { type = "dmpc", scheme = "jacobi", horizon = 12, q = 1.0, r = 0.004,
//!                iterations = 10, tolerance = 1e-6, warm_start = true, ball_l1 = 0.0,
//!                ball_quadratic = 1000.0, rho = 1.0, relaxation = 1.0, rho_balance = 10.0,
//!                rho_ball = 1.0, admm_acceleration = false, jacobi_weight = 0.25,
//!                jacobi_acceleration = true, jacobi_momentum = false, mode = "synchronous",
//!                prediction = "auto", network = { latency = 0, drop = 0.2, seed = 7 } }
//! ```
//!
//! * `scheme`: `jacobi` (cooperative, exact line search unless `jacobi_weight` is given;
//!   `jacobi_acceleration` extrapolates it with a restart, `jacobi_momentum` takes
//!   conjugate directions), `admm` (consensus on the shared load trajectory;
//!   `admm_acceleration` extrapolates it with a restart, `rho_ball` weighs its ball rows) or
//!   `noncooperative` (the Nash baseline).
//! * `network.drop` is the probability that a message is lost, per message and link; the
//!   drop streams are `Stream::new(seed, 0, "dmpc-link-a-b")` with `seed` the network's
//!   `seed`, by default the scenario's `seed`.
//! * `prediction`: `auto` (the default: the channel prediction, messages of `2 q N + 1`
//!   numbers with `q = 8` at every team size, for the `jacobi` scheme (every setting) on a
//!   model with an exact channel; the dense one otherwise), `dense` (messages carry the
//!   team's error trajectory, `n N` numbers) or `channel` (an error where it does not apply:
//!   `admm` or `noncooperative`, or a model without an exact channel).
//! * `mode`: `synchronous` (one thread, the drones in a fixed order) or `threads` (one thread
//!   per drone, messages through channels; the same inputs bit for bit).
//!
//! Every value is checked before the run ([`check`], from [`super::Scenario::validate`]), so a
//! bad one is a located error (`file:line:column`, the key, the value, what is allowed).

use super::file::ControllerFile;
use super::ScenarioError;
use crate::control::distributed::{Dmpc, DmpcError, DmpcSettings, Scheme};
use crate::control::{Controller, InputBounds, StepInfo};
use crate::lti::DiscreteSs;
use crate::model::StateLayout;
use crate::Real;
use serde::{Deserialize, Serialize};

/// The keys of `type = "dmpc"` beyond `horizon`, `q` and `r` (for the messages that list
/// what a type takes).
pub const DMPC_KEYS: &str = "horizon, q, r, scheme, iterations, tolerance, warm_start, \
                             ball_l1, ball_quadratic, rho, relaxation, rho_balance, rho_ball, \
                             admm_acceleration, jacobi_weight, jacobi_acceleration, \
                             jacobi_momentum, prediction, mode, network";

/// The network of a `dmpc` controller as written in a file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct NetworkFile {
    /// Delay of every link, samples (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency: Option<usize>,
    /// Probability that a message is lost, per message and link (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drop: Option<Real>,
    /// Seed of the drop streams (default: the scenario's `seed`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
}

/// The `dmpc` keys a controller table gives (those that no other type takes).
pub(super) fn keys_given(c: &ControllerFile) -> Vec<&'static str> {
    [
        ("scheme", c.scheme.is_some()),
        ("iterations", c.iterations.is_some()),
        ("tolerance", c.tolerance.is_some()),
        ("warm_start", c.warm_start.is_some()),
        ("ball_l1", c.ball_l1.is_some()),
        ("ball_quadratic", c.ball_quadratic.is_some()),
        ("rho", c.rho.is_some()),
        ("relaxation", c.relaxation.is_some()),
        ("jacobi_weight", c.jacobi_weight.is_some()),
        ("jacobi_acceleration", c.jacobi_acceleration.is_some()),
        ("rho_balance", c.rho_balance.is_some()),
        ("rho_ball", c.rho_ball.is_some()),
        ("admm_acceleration", c.admm_acceleration.is_some()),
        ("jacobi_momentum", c.jacobi_momentum.is_some()),
        ("prediction", c.prediction.is_some()),
        ("mode", c.mode.is_some()),
        ("network", c.network.is_some()),
    ]
    .into_iter()
    .filter(|k| k.1)
    .map(|k| k.0)
    .collect()
}

/// The settings a `dmpc` table describes: the study's ([`DmpcSettings::study`]) with the
/// keys given; `q` and `r` already expanded to the layout; `seed` the scenario's.
pub(super) fn settings_from_file(
    c: &ControllerFile,
    layout: StateLayout,
    q: Vec<Real>,
    r: Vec<Real>,
    seed: u64,
) -> DmpcSettings {
    let scheme = c.scheme.unwrap_or(Scheme::Jacobi);
    let mut s = DmpcSettings::study(scheme, layout.n_drones);
    s.horizon = c.horizon.unwrap_or(s.horizon);
    (s.q, s.r) = (q, r);
    s.iterations = c.iterations.unwrap_or(s.iterations);
    s.tolerance = c.tolerance.unwrap_or(s.tolerance);
    s.warm_start = c.warm_start.unwrap_or(s.warm_start);
    s.ball_l1 = c.ball_l1.unwrap_or(s.ball_l1);
    s.ball_quadratic = c.ball_quadratic.unwrap_or(s.ball_quadratic);
    s.rho = c.rho.unwrap_or(s.rho);
    s.relaxation = c.relaxation.unwrap_or(s.relaxation);
    s.jacobi_weight = c.jacobi_weight.or(s.jacobi_weight);
    s.jacobi_acceleration = c.jacobi_acceleration.unwrap_or(s.jacobi_acceleration);
    s.rho_balance = c.rho_balance.unwrap_or(s.rho_balance);
    s.rho_ball = c.rho_ball.unwrap_or(s.rho_ball);
    s.admm_acceleration = c.admm_acceleration.unwrap_or(s.admm_acceleration);
    s.jacobi_momentum = c.jacobi_momentum.unwrap_or(s.jacobi_momentum);
    s.prediction = c.prediction.unwrap_or(s.prediction);
    s.mode = c.mode.unwrap_or(s.mode);
    let net = c.network.unwrap_or_default();
    s.network.latency = net.latency.unwrap_or(s.network.latency);
    s.network.drop = net.drop.unwrap_or(s.network.drop);
    s.network.seed = net.seed.unwrap_or(seed);
    s
}

/// The file's keys of `s` (the inverse of [`settings_from_file`]; the network's seed
/// written when it is not the scenario's).
pub(super) fn to_file(c: &mut ControllerFile, s: &DmpcSettings, seed: u64) {
    c.horizon = Some(s.horizon);
    c.scheme = Some(s.scheme);
    c.iterations = Some(s.iterations);
    c.tolerance = Some(s.tolerance);
    c.warm_start = Some(s.warm_start);
    c.ball_l1 = Some(s.ball_l1);
    c.ball_quadratic = Some(s.ball_quadratic);
    c.rho = Some(s.rho);
    c.relaxation = Some(s.relaxation);
    c.jacobi_weight = s.jacobi_weight;
    c.jacobi_acceleration = Some(s.jacobi_acceleration);
    c.rho_balance = Some(s.rho_balance);
    c.rho_ball = Some(s.rho_ball);
    c.admm_acceleration = Some(s.admm_acceleration);
    c.jacobi_momentum = Some(s.jacobi_momentum);
    c.prediction = Some(s.prediction);
    c.mode = Some(s.mode);
    c.network = Some(NetworkFile {
        latency: Some(s.network.latency),
        drop: Some(s.network.drop),
        seed: (s.network.seed != seed).then_some(s.network.seed),
    });
}

/// A [`DmpcError`] of run `index` as a scenario error naming the run's key.
fn scenario_error(index: usize, e: DmpcError) -> ScenarioError {
    match e {
        DmpcError::Invalid {
            key,
            value,
            allowed,
        } => ScenarioError::Invalid {
            key: format!("runs[{index}].controller.{key}"),
            value,
            allowed,
        },
        other => ScenarioError::Invalid {
            key: format!("runs[{index}].controller"),
            value: "type = \"dmpc\"".into(),
            allowed: format!("a distributed MPC that can be built ({other})"),
        },
    }
}

/// Checks the settings of run `index` for `layout` (every key in its domain).
///
/// # Errors
/// [`ScenarioError::Invalid`] naming `runs[index].controller.<key>`.
pub fn check(s: &DmpcSettings, index: usize, layout: StateLayout) -> Result<(), ScenarioError> {
    s.validate(layout.n_states(), layout.n_inputs())
        .map_err(|e| scenario_error(index, e))
}

/// A [`Dmpc`] of a scenario's run: the controller the simulation drives, and what the team
/// did for the run's outcome ([`Controller::outcome`]).
#[derive(Debug, Clone)]
pub struct RunDmpc {
    inner: Dmpc,
}

impl RunDmpc {
    /// Builds run `index`'s distributed MPC on the design model `sys` with the scenario's
    /// input bounds and half beam length `L`.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming the run's key (a setting, or the controller when a
    /// drone's local QP or the local laws' LQR cannot be set up).
    pub fn new(
        label: &str,
        index: usize,
        sys: &DiscreteSs,
        bounds: &InputBounds,
        half_length: Real,
        settings: &DmpcSettings,
    ) -> Result<Self, ScenarioError> {
        let inner = Dmpc::new(label, sys, bounds, half_length, settings.clone())
            .map_err(|e| scenario_error(index, e))?;
        Ok(RunDmpc { inner })
    }

    /// The team's distributed MPC.
    pub fn dmpc(&self) -> &Dmpc {
        &self.inner
    }

    /// One sentence on what the team did since the last reset: samples, rounds, messages
    /// and bytes, then the losses and fallbacks ([`crate::control::distributed::DmpcStats::outcome`])
    /// or that there were none.
    pub fn summary(&self) -> String {
        let st = self.inner.stats();
        let s = self.inner.settings();
        let samples = st.samples.max(1) as Real;
        let mut text = format!(
            "distributed MPC ({}, {} drones), {} samples: {:.1} rounds per sample ({} samples at the limit of {}), {:.0} messages and {:.1} kB per sample ({} prediction)",
            s.scheme.as_str(),
            self.inner.agents().len(),
            st.samples,
            st.iterations as Real / samples,
            st.at_limit,
            s.iterations,
            st.traffic.messages as Real / samples,
            st.traffic.bytes as Real / samples / 1e3,
            self.inner.prediction().as_str(),
        );
        match st.outcome() {
            Some(o) => {
                text += "; ";
                text += &o;
            }
            None => text += "; no message lost, no drone on its local law",
        }
        text
    }
}

impl Controller for RunDmpc {
    fn label(&self) -> &str {
        self.inner.label()
    }
    fn step(&mut self, x: &[Real], x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        self.inner.step(x, x_ref, u)
    }
    fn reset(&mut self) {
        self.inner.reset();
    }
    fn outcome(&self) -> Option<String> {
        Some(self.summary())
    }
}
