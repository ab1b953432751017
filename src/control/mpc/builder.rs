//! The validated builder of a general MPC.

use super::condense::{Condensed, Prediction};
use super::target::SteadyState;
use super::{Mpc, MpcError, Softness, StateBound, MAX_HORIZON};
use crate::control::{dare, InputBounds};
use crate::lti::DiscreteSs;
use crate::qp::QpSettings;
use crate::Real;
use nalgebra::DMatrix;

/// Terminal weight `Q_N` on `e_N = X_N - X_ref`.
#[derive(Debug, Clone, PartialEq)]
pub enum TerminalWeight {
    /// `Q_N = Q` (no extra terminal cost; [`super::Terminal::None`]).
    Stage,
    /// `Q_N = P`, the stabilizing solution of the DARE of `(A, B, Q, R)`: without active
    /// constraints and rate weights the MPC is then the LQR at any horizon.
    Riccati,
    /// A given symmetric positive semidefinite `Q_N` (`nx x nx`).
    Given(DMatrix<Real>),
}

impl From<super::Terminal> for TerminalWeight {
    fn from(t: super::Terminal) -> Self {
        match t {
            super::Terminal::None => TerminalWeight::Stage,
            super::Terminal::Riccati => TerminalWeight::Riccati,
        }
    }
}

/// How the QP solver keeps the dual Hessian `D = G H^-1 G'` ([`MpcBuilder::dual_hessian`]).
///
/// A trade of memory for the time of an active-set change, measured on fig5
/// (`cargo bench --bench mpc -- dual-storage`): the implicit storage keeps `D` in linear
/// memory (164 kB at N = 200 against the block's 2.88 MB) and leaves the steps without an
/// active row as fast (they never read `D`), but every column a row brings in costs
/// `O(N^2)` flops instead of a read, so a cold step at N = 200 took milliseconds where the
/// stored block's takes 0.15 ms. Hence stored by default at every horizon.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DualStorage {
    /// Stored whole: dense, or its distinct block of sign pairs (`(m/2)^2` doubles, `m` the
    /// number of rows: `(3N)^2` for fig5).
    #[default]
    Stored,
    /// Not stored: a column of the distinct block is formed when the solver needs it (by
    /// the factor of the Hessian the plan keeps: `O(nz^2 + m nz)` flops) and at most
    /// `slots` columns are cached, `(slots + 3) m/2` doubles plus `O(m + nz)`. Needs the
    /// structured set-up (horizon at least 40) and every bound two-sided with no quadratic
    /// slack weight; its columns round differently from the stored block's (to about
    /// 1e-14 relative on fig5).
    Implicit {
        /// Cached columns (1 to [`DualStorage::MAX_SLOTS`]).
        slots: usize,
    },
}

impl DualStorage {
    /// A cache of 32 columns: more than the rows active at once in fig5's runs.
    pub const DEFAULT_SLOTS: usize = 32;
    /// Most cached columns allowed.
    pub const MAX_SLOTS: usize = 4096;
    /// [`DualStorage::Implicit`] with [`DualStorage::DEFAULT_SLOTS`].
    pub const IMPLICIT: DualStorage = DualStorage::Implicit {
        slots: DualStorage::DEFAULT_SLOTS,
    };
}

/// Builder of an [`Mpc`] on any [`DiscreteSs`]:
///
/// ```text
/// min  sum_{k=1..N} e_k' Q_k e_k + sum_{k=0..N-1} (U_k - U_ref)' R (U_k - U_ref)
///        + (U_k - U_{k-1})' S (U_k - U_{k-1}) + sum (w s + rho s^2)
/// s.t. X_{k+1} = A X_k + B U_k,  X_0 = X,  U_{-1} = U_prev,  e_k = X_k - X_ref
///      U_min <= U_k <= U_max                         (hard; a side may be infinite)
///      bounds on X_k[i] (k = 1..N), Y_k[i] = (C X_k + D U_k)[i] (k = 0..N-1; k = 0 is
///      left out when row i of D is zero) and (U_k - U_{k-1})[j] (k = 0..N-1),
///      each hard or soft, one-sided where a side is infinite
/// ```
///
/// Defaults: `Q = I`, `R = I`, no terminal cost, no rate weight, no bounds, `U_ref = 0`,
/// LQR pre-stabilization on, default [`QpSettings`]. [`MpcBuilder::validate`] checks
/// everything (the error names the setting, its value and what is allowed);
/// [`MpcBuilder::build`] validates and condenses.
///
/// ```
/// use colift::control::{InputBounds, Mpc, Softness, StateBound};
/// use colift::lti::DiscreteSs;
/// use nalgebra::DMatrix;
///
/// let sys = DiscreteSs::new(DMatrix::from_row_slice(2, 2, &[1.0, 0.1, 0.0, 1.0]), DMatrix::from_row_slice(2, 1, &[0.005, 0.1]), 0.1).unwrap();
/// let mpc = Mpc::builder(&sys, 20)
///     .weights(DMatrix::identity(2, 2), DMatrix::from_row_slice(1, 1, &[0.1]))
///     .input_bounds(InputBounds { lower: vec![-1.0], upper: vec![1.0] })
///     .state_bound(StateBound { index: 1, lower: -0.5, upper: 0.5,
///         softness: Softness::Soft { l1: 100.0, quadratic: 0.0 } })
///     .rate_bound(StateBound { index: 0, lower: -0.2, upper: 0.2, softness: Softness::Hard })
///     .build("mpc")
///     .unwrap();
/// ```
#[derive(Debug, Clone)]
pub struct MpcBuilder {
    sys: DiscreteSs,
    horizon: usize,
    q: DMatrix<Real>,
    r: DMatrix<Real>,
    terminal: TerminalWeight,
    outputs: Option<(DMatrix<Real>, DMatrix<Real>)>,
    input_bounds: Option<InputBounds>,
    state_bounds: Vec<StateBound>,
    output_bounds: Vec<StateBound>,
    rate_bounds: Vec<StateBound>,
    rate_weight: Option<DMatrix<Real>>,
    input_reference: Option<Vec<Real>>,
    qp: QpSettings,
    check_hard_feasibility: bool,
    prestabilize: bool,
    dual: DualStorage,
}

/// A validated design in matrices (what the condensing reads).
#[derive(Debug, Clone)]
pub(super) struct Design {
    pub sys: DiscreteSs,
    pub horizon: usize,
    pub q: DMatrix<Real>,
    pub r: DMatrix<Real>,
    pub qn: DMatrix<Real>,
    pub c: DMatrix<Real>,
    pub d: DMatrix<Real>,
    pub rate_weight: Option<DMatrix<Real>>,
    pub input_bounds: InputBounds,
    pub state_bounds: Vec<StateBound>,
    pub output_bounds: Vec<StateBound>,
    pub rate_bounds: Vec<StateBound>,
    pub u_ref: Vec<Real>,
    pub qp: QpSettings,
    pub prestabilize: bool,
    pub dual: DualStorage,
}

fn invalid(key: &str, value: impl std::fmt::Debug, allowed: impl Into<String>) -> MpcError {
    MpcError::Invalid {
        key: key.to_string(),
        value: format!("{value:?}"),
        allowed: allowed.into(),
    }
}

/// Checks that `m` is a finite symmetric `n x n` matrix, positive definite (`strict`) or
/// semidefinite; the error is a [`MpcError::Weight`] naming `key`.
pub(super) fn check_weight_matrix(
    key: &str,
    m: &DMatrix<Real>,
    n: usize,
    strict: bool,
) -> Result<(), MpcError> {
    let err = |why: &str| MpcError::Weight {
        key: key.to_string(),
        value: if m.len() <= 16 {
            format!("{:?}", m.transpose().as_slice())
        } else {
            format!("a {} x {} matrix", m.nrows(), m.ncols())
        },
        allowed: format!(
            "a finite symmetric {n} x {n} matrix, positive {}definite ({why})",
            if strict { "" } else { "semi" }
        ),
    };
    if m.shape() != (n, n) {
        return Err(err("wrong size"));
    }
    if m.iter().any(|v| !v.is_finite()) {
        return Err(err("not finite"));
    }
    let scale = m.amax().max(Real::MIN_POSITIVE);
    if (m - m.transpose()).amax() > 1e-12 * scale {
        return Err(err("not symmetric"));
    }
    let min_eig = crate::linalg::symmetric_eigenvalues(m)
        .map_err(|_| err("without convergent eigenvalues"))?
        .min();
    let ok = if strict {
        min_eig > 0.0 && m.clone().cholesky().is_some()
    } else {
        min_eig >= -1e-12 * scale
    };
    if ok {
        Ok(())
    } else {
        Err(err(if strict {
            "an eigenvalue is <= 0"
        } else {
            "an eigenvalue is < 0"
        }))
    }
}

/// Checks a bound `lower <= v <= upper` with at most one infinite side.
pub(super) fn check_bound(key: String, lower: Real, upper: Real) -> Result<(), MpcError> {
    let ok = !lower.is_nan()
        && !upper.is_nan()
        && lower < upper
        && lower < Real::INFINITY
        && upper > Real::NEG_INFINITY
        && (lower.is_finite() || upper.is_finite());
    if ok {
        Ok(())
    } else {
        Err(MpcError::Bound { key, lower, upper })
    }
}

/// Checks the softness weights of bound `key`.
pub(super) fn check_softness(key: &str, s: Softness) -> Result<(), MpcError> {
    if let Softness::Soft { l1, quadratic } = s {
        if !(l1.is_finite() && l1 > 0.0) {
            return Err(MpcError::Weight {
                key: format!("{key}.l1"),
                value: l1.to_string(),
                allowed: "finite and > 0".into(),
            });
        }
        if !(quadratic.is_finite() && quadratic >= 0.0) {
            return Err(MpcError::Weight {
                key: format!("{key}.quadratic"),
                value: quadratic.to_string(),
                allowed: "finite and >= 0".into(),
            });
        }
    }
    Ok(())
}

impl MpcBuilder {
    /// A builder for `sys` with horizon `N` and the defaults above.
    pub fn new(sys: &DiscreteSs, horizon: usize) -> Self {
        let (nx, nu) = (sys.n_states(), sys.n_inputs());
        MpcBuilder {
            sys: sys.clone(),
            horizon,
            q: DMatrix::identity(nx, nx),
            r: DMatrix::identity(nu, nu),
            terminal: TerminalWeight::Stage,
            outputs: None,
            input_bounds: None,
            state_bounds: vec![],
            output_bounds: vec![],
            rate_bounds: vec![],
            rate_weight: None,
            input_reference: None,
            qp: QpSettings::default(),
            check_hard_feasibility: false,
            prestabilize: true,
            dual: DualStorage::Stored,
        }
    }

    /// Stage weights `Q` (`nx x nx`, symmetric PSD) and `R` (`nu x nu`, symmetric PD).
    pub fn weights(mut self, q: DMatrix<Real>, r: DMatrix<Real>) -> Self {
        self.q = q;
        self.r = r;
        self
    }

    /// Terminal weight `Q_N`.
    pub fn terminal(mut self, t: TerminalWeight) -> Self {
        self.terminal = t;
        self
    }

    /// Outputs `Y = C X + D U` (`C`: `ny x nx`, `D`: `ny x nu`), for output bounds and
    /// output references.
    pub fn outputs(mut self, c: DMatrix<Real>, d: DMatrix<Real>) -> Self {
        self.outputs = Some((c, d));
        self
    }

    /// Hard input bounds (a side may be infinite).
    pub fn input_bounds(mut self, b: InputBounds) -> Self {
        self.input_bounds = Some(b);
        self
    }

    /// A bound on state `index` over `X_1..X_N`.
    pub fn state_bound(mut self, b: StateBound) -> Self {
        self.state_bounds.push(b);
        self
    }

    /// A bound on output `index` over `Y_0..Y_{N-1}` (needs [`MpcBuilder::outputs`]).
    pub fn output_bound(mut self, b: StateBound) -> Self {
        self.output_bounds.push(b);
        self
    }

    /// A bound on the rate of input `index`, `U_k - U_{k-1}`, over `k = 0..N-1`.
    pub fn rate_bound(mut self, b: StateBound) -> Self {
        self.rate_bounds.push(b);
        self
    }

    /// Rate weight `S` (`nu x nu`, symmetric PSD) of `(U_k - U_{k-1})' S (U_k - U_{k-1})`.
    pub fn rate_weight(mut self, s: DMatrix<Real>) -> Self {
        self.rate_weight = Some(s);
        self
    }

    /// The input reference `U_ref` used when a step gives none (default `0`).
    pub fn input_reference(mut self, u_ref: Vec<Real>) -> Self {
        self.input_reference = Some(u_ref);
        self
    }

    /// QP solver settings.
    pub fn qp(mut self, s: QpSettings) -> Self {
        self.qp = s;
        self
    }

    /// Whether a step with a predicted violation also solves the problem with every soft
    /// bound hard, to report `hard_feasible` (a second solve on those steps).
    pub fn check_hard_feasibility(mut self, on: bool) -> Self {
        self.check_hard_feasibility = on;
        self
    }

    /// Whether the inputs are pre-stabilized by the LQR gain of `(Q, R)` (default on). On,
    /// a failed LQR design is the error [`MpcError::Prestabilization`], never a silent
    /// switch to plain condensing; off, the condensing is in powers of `A` (well
    /// conditioned only for a stable `A` or a short horizon).
    pub fn prestabilize(mut self, on: bool) -> Self {
        self.prestabilize = on;
        self
    }

    /// How the solver keeps the dual Hessian ([`DualStorage`]; default
    /// [`DualStorage::Stored`]).
    pub fn dual_hessian(mut self, storage: DualStorage) -> Self {
        self.dual = storage;
        self
    }

    /// Checks every setting.
    ///
    /// # Errors
    /// [`MpcError::Horizon`]; [`MpcError::Weight`] for `q`, `r`, `terminal`, `rate_weight`,
    /// `input_bounds`, a bound's `l1`/`quadratic` or `qp.tolerance`; [`MpcError::Bound`] for
    /// an empty interval (`input_bounds[j]`, `state_bounds[i]`, `output_bounds[i]`,
    /// `rate_bounds[i]`); [`MpcError::Index`] for a state bound's index;
    /// [`MpcError::Invalid`] for `outputs`, an output or rate bound's index,
    /// `input_reference` or `dual_hessian`.
    pub fn validate(&self) -> Result<(), MpcError> {
        let (nx, nu) = (self.sys.n_states(), self.sys.n_inputs());
        if !(1..=MAX_HORIZON).contains(&self.horizon) {
            return Err(MpcError::Horizon(self.horizon));
        }
        if let DualStorage::Implicit { slots } = self.dual {
            if !(1..=DualStorage::MAX_SLOTS).contains(&slots) {
                return Err(invalid(
                    "dual_hessian.slots",
                    slots,
                    format!("1 to {} cached columns", DualStorage::MAX_SLOTS),
                ));
            }
            let least = super::condense::STRUCTURED_MIN_HORIZON;
            if self.horizon < least {
                return Err(invalid(
                    "dual_hessian",
                    self.dual,
                    format!("the implicit dual Hessian needs horizon >= {least} (the structured set-up); N = {}", self.horizon),
                ));
            }
        }
        check_weight_matrix("q", &self.q, nx, false)?;
        check_weight_matrix("r", &self.r, nu, true)?;
        if let TerminalWeight::Given(p) = &self.terminal {
            check_weight_matrix("terminal", p, nx, false)?;
        }
        if let Some(s) = &self.rate_weight {
            check_weight_matrix("rate_weight", s, nu, false)?;
        }
        let ny = match &self.outputs {
            None => 0,
            Some((c, d)) => {
                let ny = c.nrows();
                if c.ncols() != nx || c.iter().any(|v| !v.is_finite()) {
                    return Err(invalid(
                        "outputs.c",
                        c.shape(),
                        format!("a finite ny x {nx} matrix"),
                    ));
                }
                if d.shape() != (ny, nu) || d.iter().any(|v| !v.is_finite()) {
                    return Err(invalid(
                        "outputs.d",
                        d.shape(),
                        format!("a finite {ny} x {nu} matrix"),
                    ));
                }
                ny
            }
        };
        if let Some(b) = &self.input_bounds {
            if b.lower.len() != nu || b.upper.len() != nu {
                return Err(MpcError::Weight {
                    key: "input_bounds".into(),
                    value: format!("{b:?}"),
                    allowed: format!("{nu} lower and {nu} upper bounds"),
                });
            }
            for j in 0..nu {
                let (lower, upper) = (b.lower[j], b.upper[j]);
                if lower.is_nan() || upper.is_nan() || lower >= upper {
                    return Err(MpcError::Bound {
                        key: format!("input_bounds[{j}]"),
                        lower,
                        upper,
                    });
                }
            }
        }
        for (i, b) in self.state_bounds.iter().enumerate() {
            if b.index >= nx {
                return Err(MpcError::Index(b.index, nx));
            }
            check_bound(format!("state_bounds[{i}]"), b.lower, b.upper)?;
            check_softness(&format!("state_bounds[{i}]"), b.softness)?;
        }
        for (name, list, n) in [
            ("output_bounds", &self.output_bounds, ny),
            ("rate_bounds", &self.rate_bounds, nu),
        ] {
            for (i, b) in list.iter().enumerate() {
                if b.index >= n {
                    return Err(invalid(
                        &format!("{name}[{i}].index"),
                        b.index,
                        if name == "output_bounds" && self.outputs.is_none() {
                            "an output index: set outputs (C, D) first".to_string()
                        } else {
                            format!("below {n}")
                        },
                    ));
                }
                check_bound(format!("{name}[{i}]"), b.lower, b.upper)?;
                check_softness(&format!("{name}[{i}]"), b.softness)?;
            }
        }
        if let Some(u) = &self.input_reference {
            if u.len() != nu || u.iter().any(|v| !v.is_finite()) {
                return Err(invalid(
                    "input_reference",
                    u,
                    format!("{nu} finite numbers"),
                ));
            }
        }
        check_qp(&self.qp)?;
        Ok(())
    }

    /// Validates and condenses.
    ///
    /// # Errors
    /// Those of [`MpcBuilder::validate`]; [`MpcError::Terminal`] if the Riccati terminal
    /// weight cannot be computed; [`MpcError::Prestabilization`]; [`MpcError::Hessian`].
    pub fn build(self, label: impl Into<String>) -> Result<Mpc, MpcError> {
        let check_hard_feasibility = self.check_hard_feasibility;
        let (design, target) = self.into_design()?;
        let pred = Prediction::new(&design)?;
        let main = Condensed::build(&design, &pred, false)?;
        let any_soft = design
            .state_bounds
            .iter()
            .chain(&design.output_bounds)
            .chain(&design.rate_bounds)
            .any(|b| b.softness != Softness::Hard);
        let hard = if check_hard_feasibility && any_soft {
            Some(Condensed::build(&design, &pred, true)?)
        } else {
            None
        };
        Ok(Mpc::from_parts(
            label.into(),
            design,
            &pred,
            main,
            hard,
            target,
        ))
    }

    /// Validates and returns the design in matrices and its steady-state target (with
    /// outputs).
    pub(super) fn into_design(self) -> Result<(Design, Option<SteadyState>), MpcError> {
        self.validate()?;
        let (nx, nu) = (self.sys.n_states(), self.sys.n_inputs());
        let qn = match &self.terminal {
            TerminalWeight::Stage => self.q.clone(),
            TerminalWeight::Riccati => dare(&self.sys, &self.q, &self.r)?.p,
            TerminalWeight::Given(p) => (p + p.transpose()) * 0.5,
        };
        let (c, d) = self
            .outputs
            .clone()
            .unwrap_or_else(|| (DMatrix::zeros(0, nx), DMatrix::zeros(0, nu)));
        let target = match &self.outputs {
            Some((c, d)) => Some(SteadyState::new(&self.sys, c, d)?),
            None => None,
        };
        let design = Design {
            horizon: self.horizon,
            q: self.q,
            r: self.r,
            qn,
            c,
            d,
            rate_weight: self.rate_weight,
            input_bounds: self.input_bounds.unwrap_or(InputBounds {
                lower: vec![Real::NEG_INFINITY; nu],
                upper: vec![Real::INFINITY; nu],
            }),
            state_bounds: self.state_bounds,
            output_bounds: self.output_bounds,
            rate_bounds: self.rate_bounds,
            u_ref: self.input_reference.unwrap_or_else(|| vec![0.0; nu]),
            qp: self.qp,
            prestabilize: self.prestabilize,
            dual: self.dual,
            sys: self.sys,
        };
        Ok((design, target))
    }
}

/// The QP settings' own validation ([`QpSettings::validate`]), its error keyed `qp.<field>`.
pub(super) fn check_qp(qp: &crate::qp::QpSettings) -> Result<(), MpcError> {
    qp.validate().map_err(|e| match e {
        crate::qp::QpError::Field {
            field,
            value,
            allowed,
        } => MpcError::Weight {
            key: format!("qp.{field}"),
            value,
            allowed,
        },
        other => MpcError::Weight {
            key: "qp".into(),
            value: String::new(),
            allowed: other.to_string(),
        },
    })
}
