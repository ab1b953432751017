//! Constrained linear MPC on the condensed problem, solved by [`crate::qp::DualBoxQp`].
//!
//! ```text
//! min  sum_{k=1..N} e_k' Q_k e_k + sum_{k=0..N-1} U_k' R U_k + sum_{b,k} (w s_bk + rho s_bk^2)
//! s.t. X_{k+1} = A X_k + B U_k,  X_0 = X,  e_k = X_k - X_ref,  Q_k = Q (Q_N = P optionally)
//!      U_min <= U_k <= U_max                       (hard)
//!      lo_b - s_bk <= X_k[c_b] <= hi_b + s_bk,  s_bk >= 0   (soft; s_bk = 0 when hard)
//! ```
//!
//! The inputs are pre-stabilized, `U_k = -K (X_k - X_ref) + v_k` with `K` the LQR gain of
//! `(Q, R)`, and condensed in `v`: `X_k = Sx_k p + Sv_k v` with powers of the stable
//! `A - BK` (plain condensing in powers of the study's unstable `A` loses the Hessian's
//! positive definiteness by N = 100). That leaves `min 1/2 z'Hz + f'z s.t. Gz <= h` with
//! `H`, `G` fixed and `f`, `h` affine in `p = [X; X_ref]`. With only an L1 weight
//! (`rho = 0`) the slacks are not variables: a soft row is a box `0 <= lambda <= w` on
//! its dual multiplier. With `rho > 0` the slacks are variables with Hessian `2 rho`.
//! Everything that does not depend on `p` is formed in [`Mpc::new`].

use super::{dare, dlqr, Controller, InputBounds, LqrError, StepInfo, StepStatus};
use crate::lti::DiscreteSs;
use crate::model::{StateLayout, Quantity};
use crate::qp::{DualBoxQp, QpSettings, QpStatus};
use crate::Real;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::ops::AddAssign;

/// Invalid MPC settings.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MpcError {
    /// Horizon outside `1..=MAX_HORIZON`.
    #[error("horizon N = {0}: must be 1 to 500")]
    Horizon(usize),
    /// Weight vector of the wrong size or with a bad entry.
    #[error("`{key}` = {value}: {allowed}")]
    Weight {
        /// Which weight (its key in a scenario file's controller table).
        key: String,
        /// What was given.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// A bound interval that is empty or not finite.
    #[error("`{key}`: lower {lower} must be finite and below upper {upper}")]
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
    /// The terminal weight could not be computed.
    #[error("terminal weight: {0}")]
    Terminal(#[from] LqrError),
    /// The condensed Hessian is not positive definite (should not happen with R > 0).
    #[error("the condensed Hessian is not positive definite")]
    Hessian,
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

/// A condensed QP in the form the solver sees (for tests, oracles and benchmarks).
#[derive(Debug, Clone)]
pub struct CondensedQp {
    /// Hessian of `1/2 z'Hz`.
    pub h: DMatrix<Real>,
    /// Linear term.
    pub f: DVector<Real>,
    /// Constraint rows `G z <= hvec`.
    pub g: DMatrix<Real>,
    /// Right-hand sides.
    pub hvec: DVector<Real>,
    /// L1 weight of each row (`INFINITY`: hard).
    pub row_weight: Vec<Real>,
    /// Constant making the objective equal the MPC cost (`e_k' Q e_k` terms of `p`).
    pub constant: Real,
    /// Number of inputs per step (`z` starts with `v_0..v_{N-1}`, `nu` each).
    pub nu: usize,
}

impl CondensedQp {
    /// The MPC cost at `z`: `1/2 z'Hz + f'z + sum_i w_i max(0, G_i z - h_i) + constant`.
    pub fn objective(&self, z: &DVector<Real>) -> Real {
        let viol = &self.g * z - &self.hvec;
        let penalty: Real = viol
            .iter()
            .zip(&self.row_weight)
            .filter(|(_, w)| w.is_finite())
            .map(|(v, w)| w * v.max(0.0))
            .sum();
        0.5 * z.dot(&(&self.h * z)) + self.f.dot(z) + penalty + self.constant
    }
}

/// Residuals of the KKT conditions of a condensed QP at `(z, lambda)`, each relative to
/// the scale of the terms it balances.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Kkt {
    /// `||H z + f + G' lambda||_inf / (1 + ||H z||_inf + ||f||_inf + ||G' lambda||_inf)`.
    pub stationarity: Real,
    /// Largest violation of a hard row, over `1 + ||h||_inf`.
    pub primal: Real,
    /// Largest distance of a multiplier outside `[0, w_i]`, over `1 + max w`.
    pub dual: Real,
    /// Largest `lambda_i max(0, slack_i)` or `(w_i - lambda_i) max(0, -slack_i)`, over
    /// `(1 + ||lambda||_inf)(1 + ||h||_inf)`.
    pub complementarity: Real,
}

impl Kkt {
    /// The largest of the four residuals.
    pub fn max(&self) -> Real {
        self.stationarity
            .max(self.primal)
            .max(self.dual)
            .max(self.complementarity)
    }
}

impl CondensedQp {
    /// KKT residuals at `(z, lambda)`: the certificate of an optimal solve.
    pub fn kkt(&self, z: &DVector<Real>, lambda: &DVector<Real>) -> Kkt {
        let hz = &self.h * z;
        let gl = self.g.transpose() * lambda;
        let stat = (&hz + &self.f + &gl).amax() / (1.0 + hz.amax() + self.f.amax() + gl.amax());
        let slack = &self.hvec - &self.g * z;
        let hscale = 1.0 + self.hvec.amax();
        let wmax = self
            .row_weight
            .iter()
            .copied()
            .filter(|w| w.is_finite())
            .fold(0.0, Real::max);
        let (mut primal, mut dual, mut comp): (Real, Real, Real) = (0.0, 0.0, 0.0);
        for i in 0..lambda.len() {
            let (l, w, s) = (lambda[i], self.row_weight[i], slack[i]);
            if !w.is_finite() {
                primal = primal.max(-s);
            }
            dual = dual.max(-l).max(l - w);
            comp = comp.max(l * s.max(0.0));
            if w.is_finite() {
                comp = comp.max((w - l) * (-s).max(0.0));
            }
        }
        Kkt {
            stationarity: stat,
            primal: primal.max(0.0) / hscale,
            dual: dual.max(0.0) / (1.0 + wmax),
            complementarity: comp / ((1.0 + lambda.amax()) * hscale),
        }
    }
}

/// A hard state bound is an L1 bound with this weight, an exact penalty far above any
/// multiplier of the study's problems (at most about 2e3 seen): when the hard problem is
/// feasible the solution is the hard one; when it is not, the rows end violated at this
/// weight, the step reports `Infeasible`, and its input (the least-violating plan, clipped)
/// is the fallback. This keeps the dual bounded, so the solver needs no infeasibility test.
pub const HARD_PENALTY: Real = 1e6;

/// The fixed, `p`-independent part of a condensed problem and its solver.
#[derive(Debug, Clone)]
struct Condensed {
    /// `d = d0 + E p`: `E` row-major `m x np`.
    e: Vec<Real>,
    d0: Vec<Real>,
    /// `U_0 = u0c + U0 p + Mu lambda`, row-major.
    u0: Vec<Real>,
    u0c: Vec<Real>,
    mu: Vec<Real>,
    solver: DualBoxQp,
    d: Vec<Real>,
    /// Warm-start map: row `i` takes the state of row `shift[i]` of the previous solve.
    shift: Vec<Option<usize>>,
    /// For each state-bound row: the slack variable's rows (upper, lower, s >= 0) if explicit,
    /// with its `(w, rho)`.
    soft_rows: Vec<SoftRow>,
    /// Rows of hard state bounds (violated at the optimum: the hard problem is infeasible).
    hard_rows: Vec<usize>,
    /// Data for tests and oracles.
    qp: CondensedQpParts,
}

#[derive(Debug, Clone, Copy)]
struct SoftRow {
    row: usize,
    explicit: Option<(usize, usize, Real, Real)>,
}

#[derive(Debug, Clone)]
struct CondensedQpParts {
    h: DMatrix<Real>,
    f: DMatrix<Real>,
    fc: DVector<Real>,
    g: DMatrix<Real>,
    h0: DVector<Real>,
    hx: DMatrix<Real>,
    c: DMatrix<Real>,
    row_weight: Vec<Real>,
    nu: usize,
}

fn rowmajor(m: &DMatrix<Real>) -> Vec<Real> {
    m.transpose().as_slice().to_vec()
}

/// `y += A x` for row-major `A`.
fn add_matvec(a: &[Real], x: &[Real], y: &mut [Real]) {
    for (yi, row) in y.iter_mut().zip(a.chunks_exact(x.len())) {
        *yi += crate::qp::dot(row, x);
    }
}

impl Condensed {
    fn build(
        sys: &DiscreteSs,
        bounds: &InputBounds,
        s: &MpcSettings,
        qn: &DMatrix<Real>,
        hard: bool,
    ) -> Result<Self, MpcError> {
        let (nx, nu, n) = (sys.n_states(), sys.n_inputs(), s.horizon);
        let np = 2 * nx;
        let q = DMatrix::from_diagonal(&DVector::from_vec(s.q.clone()));
        let r = DMatrix::from_diagonal(&DVector::from_vec(s.r.clone()));
        // Pre-stabilized prediction: U_k = -K (X_k - X_ref) + v_k with K the LQR gain, so that
        // the predicted states are powers of the stable A - BK and the condensed Hessian
        // stays well conditioned at long horizons (the study's A has an unstable pole).
        // X_k = Sx_k p + Sv_k v,  U_k = Ux_k p + Uv_k v,  p = [X_0; X_ref].
        let k_pre = dlqr(sys, &q, &r)
            .map(|l| l.k)
            .unwrap_or_else(|_| DMatrix::zeros(nu, nx));
        let nv = nu * n;
        let mut ref_sel = DMatrix::zeros(nx, np);
        ref_sel.view_mut((0, nx), (nx, nx)).fill_with_identity();
        let mut sx = vec![DMatrix::zeros(nx, np)];
        sx[0].view_mut((0, 0), (nx, nx)).fill_with_identity();
        let mut sv = vec![DMatrix::zeros(nx, nv)];
        let (mut ux, mut uv) = (vec![], vec![]);
        for k in 0..n {
            let uxk = -&k_pre * (&sx[k] - &ref_sel);
            let mut uvk = -&k_pre * &sv[k];
            uvk.view_mut((0, k * nu), (nu, nu))
                .add_assign(&DMatrix::identity(nu, nu));
            sx.push(&sys.a * &sx[k] + &sys.b * &uxk);
            sv.push(&sys.a * &sv[k] + &sys.b * &uvk);
            ux.push(uxk);
            uv.push(uvk);
        }
        // Slack variables for soft bounds with a quadratic weight.
        let soft = |b: &StateBound| if hard { Softness::Hard } else { b.softness };
        let explicit: Vec<bool> = s
            .state_bounds
            .iter()
            .map(|b| matches!(soft(b), Softness::Soft { quadratic, .. } if quadratic > 0.0))
            .collect();
        let ns = explicit.iter().filter(|&&e| e).count() * n;
        let nz = nv + ns;
        let mut h = DMatrix::zeros(nz, nz);
        let mut f = DMatrix::zeros(nz, np);
        let mut fc = DVector::zeros(nz);
        let mut c = DMatrix::zeros(np, np); // constant term p' C p
        for k in 0..=n {
            if k >= 1 {
                let qk = if k == n { qn } else { &q };
                let ek = &sx[k] - &ref_sel; // e_k = ek p + Sv_k v
                let sq = sv[k].transpose() * qk;
                h.view_mut((0, 0), (nv, nv))
                    .add_assign(&(&sq * &sv[k] * 2.0));
                f.view_mut((0, 0), (nv, np)).add_assign(&(&sq * &ek * 2.0));
                c += ek.transpose() * qk * &ek;
            }
            if k < n {
                let ur = uv[k].transpose() * &r;
                h.view_mut((0, 0), (nv, nv))
                    .add_assign(&(&ur * &uv[k] * 2.0));
                f.view_mut((0, 0), (nv, np))
                    .add_assign(&(&ur * &ux[k] * 2.0));
                c += ux[k].transpose() * &r * &ux[k];
            }
        }
        // Rows.
        let mut rows: Vec<(DVector<Real>, Real, DVector<Real>, Real)> = vec![]; // (g, h0, hx row (np), weight)
        let mut keys: Vec<(usize, usize, usize)> = vec![]; // (group, step, side) for the warm-start shift
        for k in 0..n {
            for j in 0..nu {
                for (side, sign, hv) in [(0, 1.0, bounds.upper[j]), (1, -1.0, -bounds.lower[j])] {
                    let mut g = DVector::zeros(nz);
                    g.rows_mut(0, nv)
                        .copy_from(&(uv[k].row(j).transpose() * sign));
                    rows.push((g, hv, ux[k].row(j).transpose() * -sign, Real::INFINITY));
                    keys.push((j, k, side));
                }
            }
        }
        let mut soft_rows = vec![];
        let mut hard_rows = vec![];
        let mut slack_at = nv;
        for (bi, b) in s.state_bounds.iter().enumerate() {
            let (w, rho) = match soft(b) {
                Softness::Hard => (HARD_PENALTY, 0.0),
                Softness::Soft { l1, quadratic } => (l1, quadratic),
            };
            for k in 1..=n {
                let gk = sv[k].row(b.index).transpose().into_owned();
                let pk = sx[k].row(b.index).transpose().into_owned();
                let first = rows.len();
                for (side, sign, hv) in [(0, 1.0, b.upper), (1, -1.0, -b.lower)] {
                    let mut g = DVector::zeros(nz);
                    g.rows_mut(0, nv).copy_from(&(&gk * sign));
                    if explicit[bi] {
                        g[slack_at] = -1.0;
                    }
                    if soft(b) == Softness::Hard {
                        hard_rows.push(rows.len());
                    }
                    rows.push((
                        g,
                        hv,
                        &pk * -sign,
                        if explicit[bi] { Real::INFINITY } else { w },
                    ));
                    keys.push((nu + 2 * bi, k, side));
                }
                if explicit[bi] {
                    let mut g = DVector::zeros(nz);
                    g[slack_at] = -1.0;
                    rows.push((g, 0.0, DVector::zeros(np), Real::INFINITY));
                    keys.push((nu + 2 * bi + 1, k, 0));
                    h[(slack_at, slack_at)] = 2.0 * rho;
                    fc[slack_at] = w;
                    soft_rows.push(SoftRow {
                        row: first,
                        explicit: Some((first + 1, first + 2, w, rho)),
                    });
                    soft_rows.push(SoftRow {
                        row: first + 1,
                        explicit: Some((first, first + 2, w, rho)),
                    });
                    slack_at += 1;
                } else {
                    soft_rows.push(SoftRow {
                        row: first,
                        explicit: None,
                    });
                    soft_rows.push(SoftRow {
                        row: first + 1,
                        explicit: None,
                    });
                }
            }
        }
        let m = rows.len();
        let mut g = DMatrix::zeros(m, nz);
        let mut h0 = DVector::zeros(m);
        let mut hx = DMatrix::zeros(m, np);
        let mut upper = vec![0.0; m];
        for (i, (gi, hi, hxi, w)) in rows.iter().enumerate() {
            g.row_mut(i).copy_from(&gi.transpose());
            h0[i] = *hi;
            hx.row_mut(i).copy_from(&hxi.transpose());
            upper[i] = *w;
        }
        let h = (&h + h.transpose()) * 0.5;
        let chol = h.clone().cholesky().ok_or(MpcError::Hessian)?;
        let hinv_gt = chol.solve(&g.transpose());
        let hinv_f = chol.solve(&f);
        let hinv_fc = chol.solve(&fc);
        let dmat = &g * &hinv_gt;
        let dmat = (&dmat + dmat.transpose()) * 0.5;
        let e = &hx + &g * &hinv_f;
        let d0 = &h0 + &g * &hinv_fc;
        let shift = keys
            .iter()
            .map(|&(grp, k, side)| {
                keys.iter().position(|&key| {
                    key == (grp, (k + 1).min(if grp < nu { n - 1 } else { n }), side)
                })
            })
            .collect();
        Ok(Condensed {
            e: rowmajor(&e),
            d0: d0.as_slice().to_vec(),
            u0: rowmajor(&(&ux[0] - hinv_f.rows(0, nu))),
            u0c: (-hinv_fc.rows(0, nu)).as_slice().to_vec(),
            mu: rowmajor(&(-hinv_gt.rows(0, nu))),
            solver: DualBoxQp::new(rowmajor(&dmat), upper.clone(), nz, s.qp),
            d: vec![0.0; m],
            shift,
            soft_rows: if hard { vec![] } else { soft_rows },
            hard_rows,
            qp: CondensedQpParts {
                h,
                f,
                fc,
                g,
                h0,
                hx,
                c,
                row_weight: upper,
                nu,
            },
        })
    }

    /// Solves for `p = [x; x_ref]`, warm-started by shifting the previous solution; a warm
    /// start that does not end `Solved` is retried cold.
    fn solve(&mut self, p: &[Real], warm: bool) -> crate::qp::QpInfo {
        let mut info = self.solve_relaxed(p, warm);
        if info.status == QpStatus::Solved
            && self
                .hard_rows
                .iter()
                .any(|&i| self.solver.slack()[i] < -1e-9)
        {
            info.status = QpStatus::Infeasible;
        }
        info
    }

    fn solve_relaxed(&mut self, p: &[Real], warm: bool) -> crate::qp::QpInfo {
        self.d.copy_from_slice(&self.d0);
        add_matvec(&self.e, p, &mut self.d);
        if warm {
            self.solver.shift(&self.shift);
            let first = self.solver.solve(&self.d);
            if first.status == QpStatus::Solved {
                return first;
            }
            self.solver.reset();
            let mut second = self.solver.solve(&self.d);
            second.iterations += first.iterations;
            return second;
        }
        self.solver.reset();
        self.solver.solve(&self.d)
    }

    /// `U_0` from the current multipliers.
    fn first_input(&self, p: &[Real], u: &mut [Real]) {
        u.copy_from_slice(&self.u0c);
        add_matvec(&self.u0, p, u);
        add_matvec(&self.mu, self.solver.lambda(), u);
    }

    /// Largest predicted violation of a state bound.
    fn predicted_violation(&self) -> Real {
        let (slack, lambda) = (self.solver.slack(), self.solver.lambda());
        self.soft_rows
            .iter()
            .map(|r| match r.explicit {
                None => -slack[r.row],
                Some((other, nonneg, w, rho)) => {
                    let s = ((lambda[r.row] + lambda[other] + lambda[nonneg] - w) / (2.0 * rho))
                        .max(0.0);
                    s - slack[r.row]
                }
            })
            .fold(0.0, Real::max)
    }
}

/// The MPC controller.
#[derive(Debug, Clone)]
pub struct Mpc {
    label: String,
    settings: MpcSettings,
    bounds: InputBounds,
    main: Condensed,
    hard: Option<Condensed>,
    p: Vec<Real>,
    warm: bool,
    hard_warm: bool,
}

fn check_weights(key: &str, v: &[Real], len: usize, strict: bool) -> Result<(), MpcError> {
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

impl Mpc {
    /// Builds the MPC for `sys` with hard input `bounds`.
    pub fn new(
        label: impl Into<String>,
        sys: &DiscreteSs,
        bounds: &InputBounds,
        settings: MpcSettings,
    ) -> Result<Self, MpcError> {
        let (nx, nu) = (sys.n_states(), sys.n_inputs());
        if !(1..=MAX_HORIZON).contains(&settings.horizon) {
            return Err(MpcError::Horizon(settings.horizon));
        }
        check_weights("q", &settings.q, nx, false)?;
        check_weights("r", &settings.r, nu, true)?;
        if bounds.lower.len() != nu || bounds.upper.len() != nu {
            return Err(MpcError::Weight {
                key: "input_bounds".into(),
                value: format!("{bounds:?}"),
                allowed: format!("{nu} lower and {nu} upper bounds"),
            });
        }
        for j in 0..nu {
            let (lower, upper) = (bounds.lower[j], bounds.upper[j]);
            if !(lower.is_finite() && upper.is_finite() && lower < upper) {
                return Err(MpcError::Bound {
                    key: format!("input_bounds[{j}]"),
                    lower,
                    upper,
                });
            }
        }
        for (i, b) in settings.state_bounds.iter().enumerate() {
            if b.index >= nx {
                return Err(MpcError::Index(b.index, nx));
            }
            if !(b.lower.is_finite() && b.upper.is_finite() && b.lower < b.upper) {
                return Err(MpcError::Bound {
                    key: format!("state_bounds[{i}]"),
                    lower: b.lower,
                    upper: b.upper,
                });
            }
            if let Softness::Soft { l1, quadratic } = b.softness {
                if !(l1.is_finite() && l1 > 0.0) {
                    return Err(MpcError::Weight {
                        key: format!("state_bounds[{i}].l1"),
                        value: l1.to_string(),
                        allowed: "finite and > 0".into(),
                    });
                }
                if !(quadratic.is_finite() && quadratic >= 0.0) {
                    return Err(MpcError::Weight {
                        key: format!("state_bounds[{i}].quadratic"),
                        value: quadratic.to_string(),
                        allowed: "finite and >= 0".into(),
                    });
                }
            }
        }
        if !(settings.qp.tolerance.is_finite() && settings.qp.tolerance > 0.0) {
            return Err(MpcError::Weight {
                key: "qp.tolerance".into(),
                value: settings.qp.tolerance.to_string(),
                allowed: "finite and > 0".into(),
            });
        }
        let q = DMatrix::from_diagonal(&DVector::from_vec(settings.q.clone()));
        let qn = match settings.terminal {
            Terminal::None => q.clone(),
            Terminal::Riccati => {
                dare(
                    sys,
                    &q,
                    &DMatrix::from_diagonal(&DVector::from_vec(settings.r.clone())),
                )?
                .p
            }
        };
        let main = Condensed::build(sys, bounds, &settings, &qn, false)?;
        let any_soft = settings
            .state_bounds
            .iter()
            .any(|b| b.softness != Softness::Hard);
        let hard = if settings.check_hard_feasibility && any_soft {
            Some(Condensed::build(sys, bounds, &settings, &qn, true)?)
        } else {
            None
        };
        Ok(Mpc {
            label: label.into(),
            settings,
            bounds: bounds.clone(),
            main,
            hard,
            p: vec![0.0; 2 * nx],
            warm: false,
            hard_warm: false,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }

    /// The condensed QP for state `x` and reference `x_ref` (allocates; for tests and oracles).
    pub fn qp(&self, x: &[Real], x_ref: &[Real]) -> CondensedQp {
        let parts = &self.main.qp;
        let p = DVector::from_iterator(x.len() * 2, x.iter().chain(x_ref).copied());
        CondensedQp {
            h: parts.h.clone(),
            f: &parts.f * &p + &parts.fc,
            g: parts.g.clone(),
            hvec: &parts.h0 + &parts.hx * &p,
            row_weight: parts.row_weight.clone(),
            constant: p.dot(&(&parts.c * &p)),
            nu: parts.nu,
        }
    }

    /// The whole plan `z` (pre-stabilized inputs `v`, then explicit slacks) and the multipliers of the last
    /// solve, which was for `x`, `x_ref` (allocates; for tests and oracles).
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

    fn reset(&mut self) {
        self.warm = false;
        self.hard_warm = false;
    }

    /// Documented fallback: when the solve does not end `Solved`, the input is the one the
    /// last iterate implies, clipped to the input bounds (hover, `U = 0`, if not finite),
    /// and the next step starts cold.
    fn step(&mut self, x: &[Real], x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        let nx = x.len();
        assert!(nx == x_ref.len() && 2 * nx == self.p.len() && u.len() == self.bounds.lower.len());
        let mut info = StepInfo {
            status: StepStatus::Solved,
            iterations: 0,
            saturated: false,
            predicted_violation: 0.0,
            current_violation: 0.0,
            hard_feasible: None,
        };
        for b in &self.settings.state_bounds {
            info.current_violation = info
                .current_violation
                .max(x[b.index] - b.upper)
                .max(b.lower - x[b.index]);
        }
        if x.iter().chain(x_ref).any(|v| !v.is_finite()) {
            u.fill(0.0);
            info.status = StepStatus::BadInput;
            info.current_violation = 0.0;
            self.warm = false;
            return info;
        }
        self.p[..nx].copy_from_slice(x);
        self.p[nx..].copy_from_slice(x_ref);
        let qp = self.main.solve(&self.p, self.warm);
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
        info.predicted_violation = self.main.predicted_violation();
        info.hard_feasible = match &mut self.hard {
            _ if info.predicted_violation <= 1e-9 => Some(true),
            None => None,
            Some(hard) => {
                let r = hard.solve(&self.p, self.hard_warm);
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
}
