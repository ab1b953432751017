//! Constrained linear MPC on the condensed problem, solved by [`crate::qp::DualBoxQp`].
//!
//! ```text
//! min  sum_{k=1..N} e_k' Q_k e_k + sum_{k=0..N-1} (U_k - U_ref)' R (U_k - U_ref)
//!        + (U_k - U_{k-1})' S (U_k - U_{k-1}) + sum_{rows, k} (w s + rho s^2)
//! s.t. X_{k+1} = A X_k + B U_k,  X_0 = X,  e_k = X_k - X_ref,  Q_k = Q (Q_N terminal)
//!      U_min <= U_k <= U_max                                     (hard)
//!      lo - s <= row_k <= hi + s,  s >= 0  on states, outputs C X + D U, input rates
//! ```
//!
//! [`MpcBuilder`] sets up any such problem on any [`DiscreteSs`] with full weight matrices;
//! [`Mpc::new`] is the study's form of it ([`MpcSettings`]: diagonal weights, state bounds).
//! The condensing is in named parts (module `condense`): the pre-stabilized *prediction*
//! `U_k = -K (X_k - X_ref) + v_k` with `K` the LQR gain of `(Q, R)` (powers of the stable
//! `A - BK`; plain condensing in powers of the study's unstable `A` loses the Hessian's
//! positive definiteness by N = 100), the *constraint rows* `G z <= h`, the *cost*
//! `1/2 z'Hz + f'z`, the *dualization* (`D = G H^-1 G'`), and the warm-start *shift map*.
//! `H`, `G` are fixed and `f`, `h` affine in the step's parameters `p = [X; X_ref]` and
//! `q = [U_ref; U_prev]`. With only an L1 weight (`rho = 0`) a slack is not a variable: a
//! soft row is a box `0 <= lambda <= w` on its dual multiplier; with `rho > 0` the slacks
//! are variables with Hessian `2 rho`. A failed LQR pre-stabilization is an error
//! ([`MpcError::Prestabilization`]); plain condensing is chosen only explicitly
//! ([`MpcBuilder::prestabilize`]). Everything that does not depend on the parameters is
//! formed when the MPC is built; a step allocates nothing.

mod builder;
mod condense;
mod sparse;
mod target;
mod view;

pub use builder::{DualStorage, MpcBuilder, TerminalWeight};
pub use sparse::SparseMpc;
pub use target::{SteadyState, TARGET_TOLERANCE};
pub use view::{CondensedQp, Kkt};

use super::{Controller, InputBounds, LqrError, StepInfo, StepStatus};
use crate::lti::DiscreteSs;
use crate::model::{Quantity, StateLayout};
use crate::qp::{QpSettings, QpStatus, Scan};
use crate::Real;
use builder::Design;
use condense::{Condensed, Prediction};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Invalid MPC settings, or a step that cannot be posed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MpcError {
    /// Horizon outside `1..=MAX_HORIZON`.
    #[error("horizon N = {0}: must be 1 to 500")]
    Horizon(usize),
    /// Weight of the wrong size or with a bad entry.
    #[error("`{key}` = {value}: {allowed}")]
    Weight {
        /// Which weight (its key in a scenario file's controller table).
        key: String,
        /// What was given.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// A bound interval that is empty, or infinite on both sides.
    #[error(
        "`{key}`: lower {lower} must be below upper {upper} (one side may be infinite, not both)"
    )]
    Bound {
        /// Which bound.
        key: String,
        /// Lower value.
        lower: Real,
        /// Upper value.
        upper: Real,
    },
    /// A state bound on a component that does not exist.
    #[error("state bound index {0} is out of range (the system has {1} states)")]
    Index(usize, usize),
    /// Another setting or step argument out of its domain (a size, an index, a value).
    #[error("`{key}` = {value}: {allowed}")]
    Invalid {
        /// Which setting or argument.
        key: String,
        /// What was given.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// The terminal weight could not be computed.
    #[error("terminal weight: {0}")]
    Terminal(#[from] LqrError),
    /// The LQR gain that pre-stabilizes the prediction could not be computed (build with
    /// `prestabilize(false)` for plain condensing).
    #[error("pre-stabilizing LQR gain of (Q, R): {0}")]
    Prestabilization(LqrError),
    /// The condensed Hessian is not positive definite (should not happen with R > 0).
    #[error("the condensed Hessian is not positive definite")]
    Hessian,
    /// No steady state puts the outputs at the reference.
    #[error(
        "no steady state reaches the output reference: residual {residual:e} above {tolerance:e}"
    )]
    NoTarget {
        /// Largest residual of the least-squares target.
        residual: Real,
        /// The tolerance it was held to.
        tolerance: Real,
    },
}

/// How a state bound is enforced.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Softness {
    /// Never violated in the prediction (the QP may then be infeasible).
    Hard,
    /// One slack per predicted step costing `l1 s + quadratic s^2`.
    Soft {
        /// L1 weight `w` (> 0).
        l1: Real,
        /// Quadratic weight `rho` (>= 0).
        quadratic: Real,
    },
}

/// `lower <= X_k[index] <= upper` on the predicted states `X_1..X_N`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateBound {
    /// State index (state order).
    pub index: usize,
    /// Lower bound.
    pub lower: Real,
    /// Upper bound.
    pub upper: Real,
    /// Hard or soft.
    pub softness: Softness,
}

/// Terminal weight on `e_N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Terminal {
    /// `Q_N = Q` (the study's choice).
    None,
    /// `Q_N = P`, the infinite-horizon LQR cost-to-go (then unconstrained MPC = LQR).
    Riccati,
}

/// MPC settings (the study's values by [`MpcSettings::study`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcSettings {
    /// Horizon `N`.
    pub horizon: usize,
    /// Diagonal of `Q`.
    pub q: Vec<Real>,
    /// Diagonal of `R`.
    pub r: Vec<Real>,
    /// Terminal weight.
    pub terminal: Terminal,
    /// Bounds on state components.
    pub state_bounds: Vec<StateBound>,
    /// QP solver settings.
    pub qp: QpSettings,
    /// Whether a step with a predicted violation also solves the hard problem to report
    /// whether it was feasible (a second solve on those steps; off by default, and off in
    /// the timings). Without it a violating step reports `hard_feasible: None`.
    pub check_hard_feasibility: bool,
}

/// Longest horizon (the condensed problem is dense: its set-up grows as the cube of N).
pub const MAX_HORIZON: usize = 500;

/// Default L1 weight of the soft ball bound (chosen by `colift sweep-slack`; see README).
pub const DEFAULT_BALL_L1: Real = 100.0;

impl MpcSettings {
    /// The study's MPC for `layout`'s drones: `N = 12`, `Q = I`, `R = 0.004 I`, no terminal
    /// cost, the ball bound `|x| <= half_length` soft with L1 weight [`DEFAULT_BALL_L1`].
    pub fn study(layout: StateLayout, half_length: Real) -> Self {
        MpcSettings {
            horizon: 12,
            q: vec![1.0; layout.n_states()],
            r: vec![0.004; layout.n_inputs()],
            terminal: Terminal::None,
            state_bounds: vec![StateBound {
                index: layout.position(Quantity::BallPosition),
                lower: -half_length,
                upper: half_length,
                softness: Softness::Soft {
                    l1: DEFAULT_BALL_L1,
                    quadratic: 0.0,
                },
            }],
            qp: QpSettings::default(),
            check_hard_feasibility: false,
        }
    }
}

impl MpcSettings {
    /// Checks the settings for a system with `n_states` states and `n_inputs` inputs.
    ///
    /// # Errors
    /// [`MpcError::Horizon`]; [`MpcError::Weight`] naming `q`, `r` (the diagonals: finite,
    /// `q >= 0`, `r > 0`), `state_bounds[i].l1`, `state_bounds[i].quadratic` or
    /// `qp.tolerance`; [`MpcError::Index`]; [`MpcError::Bound`] naming `state_bounds[i]`.
    pub fn validate(&self, n_states: usize, n_inputs: usize) -> Result<(), MpcError> {
        if !(1..=MAX_HORIZON).contains(&self.horizon) {
            return Err(MpcError::Horizon(self.horizon));
        }
        check_diagonal("q", &self.q, n_states, false)?;
        check_diagonal("r", &self.r, n_inputs, true)?;
        for (i, b) in self.state_bounds.iter().enumerate() {
            if b.index >= n_states {
                return Err(MpcError::Index(b.index, n_states));
            }
            builder::check_bound(format!("state_bounds[{i}]"), b.lower, b.upper)?;
            builder::check_softness(&format!("state_bounds[{i}]"), b.softness)?;
        }
        builder::check_qp(&self.qp)?;
        Ok(())
    }

    /// The builder of these settings on `sys` with input `bounds`.
    pub fn builder(&self, sys: &DiscreteSs, bounds: &InputBounds) -> MpcBuilder {
        let diag = |v: &[Real]| DMatrix::from_diagonal(&DVector::from_vec(v.to_vec()));
        let mut b = MpcBuilder::new(sys, self.horizon)
            .weights(diag(&self.q), diag(&self.r))
            .terminal(self.terminal.into())
            .input_bounds(bounds.clone())
            .qp(self.qp)
            .check_hard_feasibility(self.check_hard_feasibility);
        for sb in &self.state_bounds {
            b = b.state_bound(*sb);
        }
        b
    }
}

/// `Ok` if a slice named `key` has length `want`, else [`MpcError::Invalid`] naming it.
fn check_len(key: &str, got: usize, want: usize) -> Result<(), MpcError> {
    if got == want {
        Ok(())
    } else {
        Err(MpcError::Invalid {
            key: key.into(),
            value: format!("length {got}"),
            allowed: format!("length {want}"),
        })
    }
}

/// The state and input references `(x_ref, u_ref)` of a step: a state reference as given
/// (its input reference, or `u_default`), an output reference through its steady-state
/// target; lengths checked, written into `x_ref` and `u_ref` without allocating.
fn resolve_reference(
    reference: &Reference<'_>,
    target: Option<&SteadyState>,
    u_default: &[Real],
    x_ref: &mut [Real],
    u_ref: &mut [Real],
) -> Result<(), MpcError> {
    match *reference {
        Reference::State { x, u } => {
            check_len("reference", x.len(), x_ref.len())?;
            x_ref.copy_from_slice(x);
            match u {
                Some(r) => {
                    check_len("reference.u", r.len(), u_ref.len())?;
                    u_ref.copy_from_slice(r);
                }
                None => u_ref.copy_from_slice(u_default),
            }
        }
        Reference::Output(r) => {
            let Some(t) = target else {
                return Err(MpcError::Invalid {
                    key: "reference".into(),
                    value: "an output reference".into(),
                    allowed: "a state reference (the MPC was built without outputs)".into(),
                });
            };
            check_len("reference", r.len(), t.n_outputs())?;
            t.target(r, x_ref, u_ref)?;
        }
    }
    Ok(())
}

fn check_diagonal(key: &str, v: &[Real], len: usize, strict: bool) -> Result<(), MpcError> {
    let ok = v.len() == len
        && v.iter()
            .all(|&x| x.is_finite() && if strict { x > 0.0 } else { x >= 0.0 });
    if ok {
        Ok(())
    } else {
        Err(MpcError::Weight {
            key: key.to_string(),
            value: format!("{v:?}"),
            allowed: format!(
                "{len} finite numbers {} 0 (the diagonal)",
                if strict { ">" } else { ">=" }
            ),
        })
    }
}

/// A hard state bound is an L1 bound with this weight, an exact penalty far above any
/// multiplier of the study's problems (at most about 2e3 seen): when the hard problem is
/// feasible the solution is the hard one; when it is not, the rows end violated at this
/// weight, the step reports `Infeasible`, and its input (the least-violating plan, clipped)
/// is the fallback. This keeps the dual bounded, so the solver needs no infeasibility test.
pub const HARD_PENALTY: Real = 1e6;

/// The reference of a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reference<'a> {
    /// Track the state reference `x` (`nx`) with the input reference `u` (`nu`; the
    /// builder's [`MpcBuilder::input_reference`] when `None`).
    State {
        /// `X_ref`.
        x: &'a [Real],
        /// `U_ref`.
        u: Option<&'a [Real]>,
    },
    /// Track the output reference `r` (`ny`) through its steady-state target:
    /// `X_ref = X_s`, `U_ref = U_s` of [`SteadyState`] (needs [`MpcBuilder::outputs`]).
    Output(&'a [Real]),
}

/// The parameters of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepParams<'a> {
    /// Measured state `X_0` (`nx`).
    pub x: &'a [Real],
    /// What to track.
    pub reference: Reference<'a>,
    /// The input applied over the last hold, `U_{-1}` (`nu`), for rate bounds and weights.
    pub u_prev: &'a [Real],
}

/// The predicted plan of the last solved step, borrowed from the controller's workspace:
/// inputs `U_0..U_{N-1}` and states `X_1..X_N`, one step after another.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan<'a> {
    /// `U_0..U_{N-1}`, `nu` each.
    pub inputs: &'a [Real],
    /// `X_1..X_N`, `nx` each.
    pub states: &'a [Real],
    nu: usize,
    nx: usize,
}

impl Plan<'_> {
    /// `U_k`, `k < N`.
    ///
    /// # Panics
    /// If `k >= N`.
    pub fn input(&self, k: usize) -> &[Real] {
        &self.inputs[k * self.nu..(k + 1) * self.nu]
    }

    /// `X_k`, `1 <= k <= N`.
    ///
    /// # Panics
    /// If `k == 0` or `k > N` (`X_0` is the measured state, not part of the plan).
    pub fn state(&self, k: usize) -> &[Real] {
        &self.states[(k - 1) * self.nx..k * self.nx]
    }
}

/// Step-time copies of the model for the plan: `A`, `B`, `K` row-major.
#[derive(Debug, Clone)]
struct PlanWork {
    a: Vec<Real>,
    b: Vec<Real>,
    k: Vec<Real>,
    v: Vec<Real>,
    e: Vec<Real>,
    inputs: Vec<Real>,
    states: Vec<Real>,
}

/// The MPC controller (built by [`MpcBuilder`], or by [`Mpc::new`] for [`MpcSettings`]).
#[derive(Debug, Clone)]
pub struct Mpc {
    label: String,
    settings: Option<MpcSettings>,
    nx: usize,
    nu: usize,
    horizon: usize,
    bounds: InputBounds,
    state_bounds: Vec<StateBound>,
    u_ref: Vec<Real>,
    target: Option<SteadyState>,
    main: Condensed,
    hard: Option<Condensed>,
    /// `p = [X; X_ref]` and `q = [U_ref; U_prev]` of the last step.
    p: Vec<Real>,
    q: Vec<Real>,
    /// The input this controller applied last (`U_prev` of [`Controller::step`]).
    u_last: Vec<Real>,
    warm: bool,
    hard_warm: bool,
    planned: bool,
    work: PlanWork,
}

fn rowmajor(m: &DMatrix<Real>) -> Vec<Real> {
    m.transpose().as_slice().to_vec()
}

impl Mpc {
    /// Builds the MPC of `settings` for `sys` with hard input `bounds`: the builder
    /// [`MpcSettings::builder`] after [`MpcSettings::validate`].
    ///
    /// ```
    /// use colift::control::{Controller, InputBounds, Mpc, MpcError, MpcSettings, StepStatus};
    /// use colift::lti::c2d;
    /// use colift::model::{paper_linear, StateLayout, Params};
    ///
    /// let params = Params::study();
    /// let sys = c2d(&paper_linear(&params).unwrap(), 0.2).unwrap();
    /// let bounds = InputBounds { lower: vec![-20.0; 2], upper: vec![20.0; 2] };
    /// let settings = MpcSettings::study(StateLayout::new(2), params.half_length);
    /// let mut mpc = Mpc::new("mpc", &sys, &bounds, settings.clone()).unwrap();
    ///
    /// // From the study's start (z1 = 4.5 m, z2 = 3.5 m) towards z1 = z2 = 2 m.
    /// let (mut x, mut x_ref) = ([0.0; 10], [0.0; 10]);
    /// (x[6], x[7], x_ref[6], x_ref[7]) = (4.5, 3.5, 2.0, 2.0);
    /// let mut u = [0.0; 2];
    /// let info = mpc.step(&x, &x_ref, &mut u);
    /// assert_eq!(info.status, StepStatus::Solved);
    /// // Both lifts at their bound (to the QP's tolerance) on this first step.
    /// assert!(u.iter().all(|ui| (ui.abs() - 20.0).abs() < 1e-9), "{u:?}");
    ///
    /// // Construction validates: a negative state weight is refused, naming the field.
    /// let bad = MpcSettings { q: vec![-1.0; 10], ..settings };
    /// let err = Mpc::new("mpc", &sys, &bounds, bad).unwrap_err();
    /// assert!(matches!(err, MpcError::Weight { ref key, .. } if key == "q"));
    /// ```
    pub fn new(
        label: impl Into<String>,
        sys: &DiscreteSs,
        bounds: &InputBounds,
        settings: MpcSettings,
    ) -> Result<Self, MpcError> {
        settings.validate(sys.n_states(), sys.n_inputs())?;
        let mut mpc = settings.builder(sys, bounds).build(label)?;
        mpc.settings = Some(settings);
        Ok(mpc)
    }

    /// A builder for `sys` with horizon `N` (see [`MpcBuilder`]).
    pub fn builder(sys: &DiscreteSs, horizon: usize) -> MpcBuilder {
        MpcBuilder::new(sys, horizon)
    }

    fn from_parts(
        label: String,
        design: Design,
        pred: &Prediction,
        main: Condensed,
        hard: Option<Condensed>,
        target: Option<SteadyState>,
    ) -> Self {
        let (nx, nu, n) = (design.sys.n_states(), design.sys.n_inputs(), design.horizon);
        let mut q = vec![0.0; 2 * nu];
        q[..nu].copy_from_slice(&design.u_ref);
        q[nu..].copy_from_slice(&design.u_ref);
        Mpc {
            label,
            settings: None,
            nx,
            nu,
            horizon: n,
            bounds: design.input_bounds,
            state_bounds: design.state_bounds,
            u_last: design.u_ref.clone(),
            u_ref: design.u_ref,
            target,
            main,
            hard,
            p: vec![0.0; 2 * nx],
            q,
            warm: false,
            hard_warm: false,
            planned: false,
            work: PlanWork {
                a: rowmajor(&design.sys.a),
                b: rowmajor(&design.sys.b),
                k: rowmajor(&pred.k),
                v: vec![0.0; nu * n],
                e: vec![0.0; nx],
                inputs: vec![0.0; nu * n],
                states: vec![0.0; nx * n],
            },
        }
    }

    /// Sets the QP solver's entering rule ([`crate::qp::Entering`]; default
    /// [`crate::qp::Entering::MostViolated`], the golden runs' path), on the hard problem's
    /// solver too. Allocates the row norms (call it after building, not in a step).
    pub fn set_entering(&mut self, rule: crate::qp::Entering) {
        self.main.solver.set_entering(rule);
        if let Some(h) = &mut self.hard {
            h.solver.set_entering(rule);
        }
    }

    /// Bytes of the QP solver's heap storage (the dual Hessian as stored, its factor's
    /// workspace, the work vectors; [`crate::qp::DualBoxQp::heap_bytes`]), the hard
    /// problem's solver included.
    pub fn solver_bytes(&self) -> usize {
        self.main.solver.heap_bytes() + self.hard.as_ref().map_or(0, |h| h.solver.heap_bytes())
    }

    /// Bytes of the dual Hessian as the solver stores it ([`crate::qp::DualBoxQp::hessian_bytes`],
    /// the hard problem's included): part of [`Mpc::solver_bytes`].
    pub fn dual_hessian_bytes(&self) -> usize {
        self.main.solver.hessian_bytes()
            + self.hard.as_ref().map_or(0, |h| h.solver.hessian_bytes())
    }

    /// Columns of the dual Hessian formed on demand so far (0 unless it is implicit:
    /// [`crate::control::DualStorage::Implicit`]).
    pub fn dual_columns_formed(&self) -> u64 {
        self.main.solver.columns_formed()
            + self.hard.as_ref().map_or(0, |h| h.solver.columns_formed())
    }

    /// The settings it was built from by [`Mpc::new`] (`None` when built by the builder).
    pub fn settings(&self) -> Option<&MpcSettings> {
        self.settings.as_ref()
    }

    /// Horizon `N`.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The steady-state target map (when built with outputs).
    pub fn steady_state(&self) -> Option<&SteadyState> {
        self.target.as_ref()
    }

    /// The condensed QP for state `x` and reference `x_ref`, with the input parameters
    /// `q = [U_ref; U_prev]` of the last step (allocates; for tests and oracles).
    ///
    /// # Panics
    /// If `x` or `x_ref` is not `nx` long.
    pub fn qp(&self, x: &[Real], x_ref: &[Real]) -> CondensedQp {
        let parts = &self.main.parts;
        let p = DVector::from_iterator(x.len() * 2, x.iter().chain(x_ref).copied());
        let q = DVector::from_column_slice(&self.q);
        let full = DVector::from_iterator(p.len() + q.len(), p.iter().chain(q.iter()).copied());
        CondensedQp {
            h: parts.cost.h.clone(),
            f: &parts.cost.f * &p + &parts.cost.fq * &q + &parts.cost.fc,
            g: (*parts.g).clone(),
            hvec: &parts.h0 + &parts.hx * &p + &parts.hq * &q,
            row_weight: parts.row_weight.clone(),
            constant: full.dot(&(&parts.cost.c * &full)),
            nu: parts.nu,
        }
    }

    /// The whole plan `z` (pre-stabilized inputs `v`, then explicit slacks) and the
    /// multipliers of the last solve, which was for `x`, `x_ref` (allocates; for tests and
    /// oracles).
    ///
    /// # Panics
    /// If `x` or `x_ref` is not `nx` long.
    pub fn last_solution(&self, x: &[Real], x_ref: &[Real]) -> (DVector<Real>, DVector<Real>) {
        let qp = self.qp(x, x_ref);
        let lambda = DVector::from_column_slice(self.main.solver.lambda());
        let rhs = -(&qp.f + qp.g.transpose() * &lambda);
        let z =
            qp.h.clone()
                .cholesky()
                .expect("H is positive definite by construction")
                .solve(&rhs);
        (z, lambda)
    }

    /// The predicted inputs `U_0..U_{N-1}` and states `X_1..X_N` of the last step, if it
    /// ended `Solved` (computed into the controller's workspace; allocates nothing):
    /// `v` from the multipliers, then `U_k = -K (X_k - X_ref) + v_k`,
    /// `X_{k+1} = A X_k + B U_k`.
    pub fn plan(&mut self) -> Option<Plan<'_>> {
        if !self.planned {
            return None;
        }
        let (nx, nu) = (self.nx, self.nu);
        let w = &mut self.work;
        self.main.plan(&self.p, &mut w.v);
        for k in 0..self.horizon {
            let xk = if k == 0 {
                &self.p[..nx]
            } else {
                &w.states[(k - 1) * nx..k * nx]
            };
            for (ei, (xi, ri)) in w.e.iter_mut().zip(xk.iter().zip(&self.p[nx..])) {
                *ei = xi - ri;
            }
            let uk = &mut w.inputs[k * nu..(k + 1) * nu];
            for (j, u) in uk.iter_mut().enumerate() {
                *u = w.v[k * nu + j] - crate::qp::dot(&w.k[j * nx..(j + 1) * nx], &w.e);
            }
            let (done, rest) = w.states.split_at_mut(k * nx);
            let xk = if k == 0 {
                &self.p[..nx]
            } else {
                &done[(k - 1) * nx..]
            };
            for (i, xn) in rest[..nx].iter_mut().enumerate() {
                *xn = crate::qp::dot(&w.a[i * nx..(i + 1) * nx], xk)
                    + crate::qp::dot(&w.b[i * nu..(i + 1) * nu], uk);
            }
        }
        Some(Plan {
            inputs: &self.work.inputs,
            states: &self.work.states,
            nu,
            nx,
        })
    }

    /// One step for general parameters: the input into `u` (`nu`). Allocates nothing.
    ///
    /// # Errors
    /// [`MpcError::Invalid`] naming `x`, `reference`, `u_prev` or `u` for a wrong length, or
    /// `reference` for an output reference without outputs; [`MpcError::NoTarget`] if no
    /// steady state reaches the output reference (then `u` is left unchanged).
    pub fn step_with(
        &mut self,
        params: &StepParams<'_>,
        u: &mut [Real],
    ) -> Result<StepInfo, MpcError> {
        let (nx, nu) = (self.nx, self.nu);
        self.planned = false;
        check_len("x", params.x.len(), nx)?;
        check_len("u_prev", params.u_prev.len(), nu)?;
        check_len("u", u.len(), nu)?;
        let (p, q) = (&mut self.p[nx..], &mut self.q[..nu]);
        resolve_reference(&params.reference, self.target.as_ref(), &self.u_ref, p, q)?;
        self.p[..nx].copy_from_slice(params.x);
        self.q[nu..].copy_from_slice(params.u_prev);
        Ok(self.solve_step(u))
    }

    /// The step for the parameters in `self.p`, `self.q`.
    fn solve_step(&mut self, u: &mut [Real]) -> StepInfo {
        let nx = self.nx;
        self.planned = false;
        let mut info = StepInfo {
            status: StepStatus::Solved,
            iterations: 0,
            saturated: false,
            predicted_violation: 0.0,
            current_violation: 0.0,
            hard_feasible: None,
        };
        let x = &self.p[..nx];
        for b in &self.state_bounds {
            info.current_violation = info
                .current_violation
                .max(x[b.index] - b.upper)
                .max(b.lower - x[b.index]);
        }
        if !(Scan::of(&self.p).is_finite() && Scan::of(&self.q).is_finite()) {
            u.fill(0.0);
            self.bounds.clip(u);
            info.status = StepStatus::BadInput;
            info.current_violation = 0.0;
            self.warm = false;
            return info;
        }
        let qp = self.main.solve(&self.p, &self.q, self.warm);
        self.main.first_input(&self.p, u);
        info.iterations = qp.iterations;
        info.status = match qp.status {
            QpStatus::Solved => StepStatus::Solved,
            QpStatus::MaxIterations => StepStatus::MaxIterations,
            QpStatus::Infeasible => StepStatus::Infeasible,
            QpStatus::NumericalError => StepStatus::NumericalError,
        };
        if info.status != StepStatus::Solved {
            self.fallback(u);
            return info;
        }
        self.warm = true;
        self.planned = true;
        info.predicted_violation = self.main.predicted_violation();
        info.hard_feasible = match &mut self.hard {
            _ if info.predicted_violation <= 1e-9 => Some(true),
            None => None,
            Some(hard) => {
                let r = hard.solve(&self.p, &self.q, self.hard_warm);
                self.hard_warm = r.status == QpStatus::Solved;
                match r.status {
                    QpStatus::Solved => Some(true),
                    QpStatus::Infeasible => Some(false),
                    _ => None,
                }
            }
        };
        info
    }

    fn fallback(&mut self, u: &mut [Real]) {
        if u.iter().any(|v| !v.is_finite()) {
            u.fill(0.0);
        }
        self.bounds.clip(u);
        self.warm = false;
    }
}

impl Controller for Mpc {
    fn label(&self) -> &str {
        &self.label
    }

    /// Forgets the warm start; the previous input `U_prev` becomes the input reference.
    fn reset(&mut self) {
        self.warm = false;
        self.hard_warm = false;
        self.planned = false;
        self.u_last.copy_from_slice(&self.u_ref);
    }

    /// The step for state reference `x_ref`, the builder's input reference, and as
    /// `U_prev` the input this controller returned last.
    ///
    /// Documented fallback: when the solve does not end `Solved`, the input is the one the
    /// last iterate implies, clipped to the input bounds (hover, `U = 0`, clipped, if not
    /// finite), and the next step starts cold.
    ///
    /// # Panics
    /// If `x` or `x_ref` is not `nx` long or `u` not `nu` long (a programming error).
    fn step(&mut self, x: &[Real], x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        let (nx, nu) = (self.nx, self.nu);
        assert!(x.len() == nx && x_ref.len() == nx && u.len() == nu);
        self.p[..nx].copy_from_slice(x);
        self.p[nx..].copy_from_slice(x_ref);
        self.q[..nu].copy_from_slice(&self.u_ref);
        self.q[nu..].copy_from_slice(&self.u_last);
        let info = self.solve_step(u);
        self.u_last.copy_from_slice(u);
        info
    }
}
