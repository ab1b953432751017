//! Condensing in named parts: [`Prediction`] (states and inputs as affine maps of the
//! decision variables and parameters), [`ConstraintRows`] (every row `G z <= h(p, q)`),
//! [`Cost`] (`H`, `F`, `fc`), [`Dual`] (the dualization the solver sees) and the warm-start
//! [`shift_map`]; [`Condensed`] holds their step-time part and the solver.
//!
//! Parameters of a step: `p = [X_0; X_ref]` (`2 nx`) and `q = [U_ref; U_prev]` (`2 nu`).
//! Decision variables: `z = [v; s]`, the pre-stabilized inputs `v_0..v_{N-1}` and the
//! explicit slacks of soft rows with a quadratic weight.

use super::builder::Design;
use super::{MpcError, Softness, StateBound, HARD_PENALTY};
use crate::control::dlqr;
use crate::qp::{DualBoxQp, QpInfo, QpStatus};
use crate::Real;
use nalgebra::{DMatrix, DVector};
use std::collections::HashMap;
use std::ops::AddAssign;
use std::sync::Arc;

mod kernels;
mod structured;

/// Horizon from which the set-up is formed by its structure ([`Condensing::Structured`]):
/// chosen by measurement (`cargo bench --bench mpc -- setup-times`), above every horizon of
/// the golden runs (fig3-fig5: N = 12), which keep the exact path's bits.
pub(super) const STRUCTURED_MIN_HORIZON: usize = 40;

/// How the prediction and the cost are formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Condensing {
    /// The dense sums in the order of the reference implementation (bit for bit what every
    /// earlier version gave).
    Exact,
    /// From the impulse response `A_cl^m B` (module `structured`): `O(N^2)` small blocks,
    /// rounding differently.
    Structured,
}

impl Condensing {
    /// [`Condensing::Structured`] from [`STRUCTURED_MIN_HORIZON`] on.
    pub fn of(design: &Design) -> Self {
        if design.horizon >= STRUCTURED_MIN_HORIZON {
            Condensing::Structured
        } else {
            Condensing::Exact
        }
    }
}

/// `X_k = sx_k p + sv_k v` (`k = 0..=N`) and `U_k = ux_k p + uv_k v` (`k = 0..N-1`) under the
/// pre-stabilized inputs `U_k = -K (X_k - X_ref) + v_k`.
///
/// `K` is the LQR gain of `(Q, R)` so that the predictions are powers of the stable `A - BK`
/// (plain condensing in powers of an unstable `A` loses the Hessian's positive definiteness
/// at long horizons); with pre-stabilization off, `K = 0`.
#[derive(Debug, Clone)]
pub(super) struct Prediction {
    /// Pre-stabilizing gain `K` (`nu x nx`).
    pub k: DMatrix<Real>,
    /// `X_ref = ref_sel p`.
    pub ref_sel: DMatrix<Real>,
    pub sx: Vec<DMatrix<Real>>,
    /// `sv_k` and `uv_k` on the exact path (empty on the structured one, where their rows
    /// come from `gamma`: [`Prediction::state_row`], [`Prediction::input_row`]).
    pub sv: Vec<DMatrix<Real>>,
    pub ux: Vec<DMatrix<Real>>,
    pub uv: Vec<DMatrix<Real>>,
    /// `A_cl^m B` (`m < N`) on the structured path.
    gamma: Option<Vec<DMatrix<Real>>>,
    /// `-K A_cl^m B` (`m < N`) on the structured path (empty on the exact one).
    kgamma: Vec<DMatrix<Real>>,
}

impl Prediction {
    /// The prediction of `design` on the path [`Condensing::of`] chooses; a failed LQR
    /// design is [`MpcError::Prestabilization`].
    pub fn new(design: &Design) -> Result<Self, MpcError> {
        Self::with(design, Condensing::of(design))
    }

    /// The prediction of `design` on path `path` (which the cost and dual then follow).
    pub fn with(design: &Design, path: Condensing) -> Result<Self, MpcError> {
        let sys = &design.sys;
        let (nx, nu, n) = (sys.n_states(), sys.n_inputs(), design.horizon);
        let np = 2 * nx;
        let k = if design.prestabilize {
            dlqr(sys, &design.q, &design.r)
                .map_err(MpcError::Prestabilization)?
                .k
        } else {
            DMatrix::zeros(nu, nx)
        };
        let nv = nu * n;
        let mut ref_sel = DMatrix::zeros(nx, np);
        ref_sel.view_mut((0, nx), (nx, nx)).fill_with_identity();
        let mut sx = vec![DMatrix::zeros(nx, np)];
        sx[0].view_mut((0, 0), (nx, nx)).fill_with_identity();
        if path == Condensing::Structured {
            let gamma = structured::impulse(design, &k);
            let kgamma = gamma.iter().map(|g| -&k * g).collect();
            let mut ux = Vec::with_capacity(n);
            for step in 0..n {
                let uxk = -&k * (&sx[step] - &ref_sel);
                sx.push(&sys.a * &sx[step] + &sys.b * &uxk);
                ux.push(uxk);
            }
            return Ok(Prediction {
                k,
                ref_sel,
                sx,
                sv: vec![],
                ux,
                uv: vec![],
                gamma: Some(gamma),
                kgamma,
            });
        }
        let mut sv = vec![DMatrix::zeros(nx, nv)];
        let (mut ux, mut uv) = (vec![], vec![]);
        for step in 0..n {
            let uxk = -&k * (&sx[step] - &ref_sel);
            let mut uvk = -&k * &sv[step];
            uvk.view_mut((0, step * nu), (nu, nu))
                .add_assign(&DMatrix::identity(nu, nu));
            sx.push(&sys.a * &sx[step] + &sys.b * &uxk);
            sv.push(&sys.a * &sv[step] + &sys.b * &uvk);
            ux.push(uxk);
            uv.push(uvk);
        }
        Ok(Prediction {
            k,
            ref_sel,
            sx,
            sv,
            ux,
            uv,
            gamma: None,
            kgamma: vec![],
        })
    }

    /// `nv` long, the blocks `v_j` (`j < k`) from `block(k - 1 - j)`, `v_k` from `last`.
    fn toeplitz_row(
        &self,
        k: usize,
        block: impl Fn(usize, &mut [Real]),
        last: Option<&[Real]>,
    ) -> DVector<Real> {
        let (nu, n) = (self.k.nrows(), self.sx.len() - 1);
        let mut a = DVector::zeros(nu * n);
        let s = a.as_mut_slice();
        for j in 0..k {
            block(k - 1 - j, &mut s[j * nu..(j + 1) * nu]);
        }
        if let Some(last) = last {
            s[k * nu..(k + 1) * nu].copy_from_slice(last);
        }
        a
    }

    /// Row `i` of `sv_k` (state `i` at step `k` as a map of `v`): on the structured path
    /// the blocks `Gamma_{k-1-j}[i, :]`.
    pub fn state_row(&self, k: usize, i: usize) -> DVector<Real> {
        match &self.gamma {
            None => self.sv[k].row(i).transpose(),
            Some(gamma) => self.toeplitz_row(
                k,
                |m, out| {
                    for (c, o) in out.iter_mut().enumerate() {
                        *o = gamma[m][(i, c)];
                    }
                },
                None,
            ),
        }
    }

    /// Row `j` of `uv_k` (input `j` at step `k` as a map of `v`): on the structured path
    /// the blocks `(-K Gamma_{k-1-j'})[j, :]`, then `e_j` at `v_k`.
    pub fn input_row(&self, k: usize, j: usize) -> DVector<Real> {
        match &self.gamma {
            None => self.uv[k].row(j).transpose(),
            Some(_) => {
                let nu = self.k.nrows();
                let mut unit = vec![0.0; nu];
                unit[j] = 1.0;
                self.toeplitz_row(
                    k,
                    |m, out| {
                        for (c, o) in out.iter_mut().enumerate() {
                            *o = self.kgamma[m][(j, c)];
                        }
                    },
                    Some(&unit),
                )
            }
        }
    }

    /// `c_i sv_k + d_i uv_k` for rows `c_i` of `c` and `d_i` of `d` (output `i` at step
    /// `k` as a map of `v`).
    fn output_row(
        &self,
        c: &DMatrix<Real>,
        d: &DMatrix<Real>,
        i: usize,
        k: usize,
    ) -> DVector<Real> {
        let (ci, di) = (c.row(i), d.row(i));
        match &self.gamma {
            None => (ci * &self.sv[k] + di * &self.uv[k]).transpose(),
            Some(gamma) => {
                let last: Vec<Real> = di.iter().copied().collect();
                self.toeplitz_row(
                    k,
                    |m, out| {
                        let block = ci * &gamma[m] + di * &self.kgamma[m];
                        out.copy_from_slice(block.as_slice());
                    },
                    Some(&last),
                )
            }
        }
    }
}

/// One signal component at one step as an affine map `a' v + b' p + c' q`.
struct Affine {
    a: DVector<Real>,
    b: DVector<Real>,
    c: DVector<Real>,
}

/// Which signal a group of rows bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Signal {
    State,
    Output,
    Rate,
}

/// Key of a row for the warm-start shift: its group, predicted step and side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct RowKey {
    group: usize,
    step: usize,
    side: u8,
}

/// The explicit slack of a soft row with a quadratic weight.
#[derive(Debug, Clone, Copy)]
pub(super) struct ExplicitSlack {
    /// The row of the other side sharing the slack (none for a one-sided bound).
    pub other: Option<usize>,
    /// The row `-s <= 0`.
    pub nonneg: usize,
    pub l1: Real,
    pub quadratic: Real,
}

/// A row of a state, output or rate bound, for the predicted violation.
#[derive(Debug, Clone, Copy)]
pub(super) struct SoftRow {
    pub row: usize,
    pub explicit: Option<ExplicitSlack>,
}

/// Every constraint row `G z <= h0 + Hx p + Hq q`, in the order: input bounds (step,
/// input, side), then state, output and rate bounds (bound, step, sides, the slack's
/// `s >= 0` row).
///
/// A hard input row has multiplier bound `+inf`. A hard state, output or rate row is an L1
/// row of weight [`HARD_PENALTY`] (see there). A soft row with only an L1 weight `w` has
/// multiplier bound `w`; one with a quadratic weight gets an explicit slack `s >= 0`,
/// shared by the two sides of its step, with cost `w s + rho s^2`.
#[derive(Debug, Clone)]
pub(super) struct ConstraintRows {
    pub g: DMatrix<Real>,
    pub h0: DVector<Real>,
    pub hx: DMatrix<Real>,
    pub hq: DMatrix<Real>,
    /// Multiplier bound of each row (`INFINITY`: hard).
    pub weight: Vec<Real>,
    /// `(l1, quadratic)` of each explicit slack `z[nv + i]`.
    pub slacks: Vec<(Real, Real)>,
    pub soft: Vec<SoftRow>,
    /// Rows of hard bounds (violated at the optimum: the hard problem is infeasible).
    pub hard: Vec<usize>,
    /// `G` row-major (the same entries).
    pub g_rows: Vec<Real>,
    keys: Vec<RowKey>,
    last_step: Vec<usize>,
}

struct RowsBuilder {
    nz: usize,
    n_slacks: usize,
    np: usize,
    nq: usize,
    /// The rows of `G`, row-major (`nz` each).
    g: Vec<Real>,
    h0: Vec<Real>,
    hx: Vec<DVector<Real>>,
    hq: Vec<DVector<Real>>,
    weight: Vec<Real>,
    keys: Vec<RowKey>,
}

impl RowsBuilder {
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        a: &DVector<Real>,
        slack: Option<usize>,
        h0: Real,
        b: &DVector<Real>,
        c: &DVector<Real>,
        sign: Real,
        weight: Real,
        key: RowKey,
    ) -> usize {
        let nv = a.len();
        let start = self.g.len();
        self.g.resize(start + self.nz, 0.0);
        let g = &mut self.g[start..];
        for (gc, &ac) in g.iter_mut().zip(a.as_slice()) {
            *gc = ac * sign;
        }
        if let Some(s) = slack {
            g[nv + s] = -1.0;
        }
        self.h0.push(h0);
        self.hx.push(b * -sign);
        self.hq.push(c * -sign);
        self.weight.push(weight);
        self.keys.push(key);
        self.h0.len() - 1
    }

    fn push_nonneg(&mut self, nv: usize, slack: usize, key: RowKey) -> usize {
        let start = self.g.len();
        self.g.resize(start + self.nz, 0.0);
        self.g[start + nv + slack] = -1.0;
        self.h0.push(0.0);
        self.hx.push(DVector::zeros(self.np));
        self.hq.push(DVector::zeros(self.nq));
        self.weight.push(Real::INFINITY);
        self.keys.push(key);
        self.h0.len() - 1
    }
}

/// The rows of state, output and rate bounds as they are pushed: their explicit slacks,
/// the rows of each for the predicted violation, the rows of hard bounds.
#[derive(Default)]
struct BoundRows {
    soft: Vec<SoftRow>,
    hard: Vec<usize>,
    slacks: Vec<(Real, Real)>,
}

impl BoundRows {
    /// Pushes bound `b`'s rows at each step of `rows` (step, affine map): its finite sides
    /// and, with an explicit slack, the slack's `s >= 0` row.
    fn group(
        &mut self,
        rb: &mut RowsBuilder,
        last_step: &mut Vec<usize>,
        b: &StateBound,
        softness: Softness,
        explicit: bool,
        rows: impl Iterator<Item = (usize, Affine)>,
    ) {
        let group = last_step.len();
        let nv = rb.nz - rb.n_slacks;
        let (w, rho) = match softness {
            Softness::Hard => (HARD_PENALTY, 0.0),
            Softness::Soft { l1, quadratic } => (l1, quadratic),
        };
        let mut last = 0;
        for (k, row) in rows {
            last = k;
            let slack = explicit.then_some(self.slacks.len());
            let mut sides = vec![];
            for (side, sign, hv) in [(0, 1.0, b.upper), (1, -1.0, -b.lower)] {
                if !hv.is_finite() {
                    continue;
                }
                if softness == Softness::Hard {
                    self.hard.push(rb.h0.len());
                }
                let weight = if slack.is_some() { Real::INFINITY } else { w };
                let key = RowKey {
                    group,
                    step: k,
                    side,
                };
                sides.push(rb.push(&row.a, slack, hv, &row.b, &row.c, sign, weight, key));
            }
            match slack {
                Some(s) => {
                    let key = RowKey {
                        group: group + 1,
                        step: k,
                        side: 0,
                    };
                    let nonneg = rb.push_nonneg(nv, s, key);
                    self.slacks.push((w, rho));
                    for (i, &r) in sides.iter().enumerate() {
                        self.soft.push(SoftRow {
                            row: r,
                            explicit: Some(ExplicitSlack {
                                other: sides.get(1 - i).copied(),
                                nonneg,
                                l1: w,
                                quadratic: rho,
                            }),
                        });
                    }
                }
                None => self.soft.extend(sides.iter().map(|&row| SoftRow {
                    row,
                    explicit: None,
                })),
            }
        }
        last_step.push(last);
        last_step.push(last);
    }
}

impl ConstraintRows {
    /// The rows of `design`; with `hard`, every soft bound is made hard.
    pub fn new(design: &Design, pred: &Prediction, hard: bool) -> Self {
        let sys = &design.sys;
        let (nx, nu, n) = (sys.n_states(), sys.n_inputs(), design.horizon);
        let (np, nq, nv) = (2 * nx, 2 * nu, nu * n);
        let softness = |b: &StateBound| if hard { Softness::Hard } else { b.softness };
        let explicit = |b: &StateBound| matches!(softness(b), Softness::Soft { quadratic, .. } if quadratic > 0.0);
        // The bounded signals, one group of steps per bound.
        let mut groups: Vec<(Signal, &StateBound, Vec<usize>)> = vec![];
        for b in &design.state_bounds {
            groups.push((Signal::State, b, (1..=n).collect()));
        }
        for b in &design.output_bounds {
            let d_row_zero = design.d.row(b.index).iter().all(|&v| v == 0.0);
            let first = usize::from(d_row_zero);
            groups.push((Signal::Output, b, (first..n).collect()));
        }
        for b in &design.rate_bounds {
            groups.push((Signal::Rate, b, (0..n).collect()));
        }
        let ns: usize = groups
            .iter()
            .filter(|(_, b, _)| explicit(b))
            .map(|(_, _, steps)| steps.len())
            .sum();
        let nz = nv + ns;
        let mut rb = RowsBuilder {
            nz,
            n_slacks: ns,
            np,
            nq,
            g: vec![],
            h0: vec![],
            hx: vec![],
            hq: vec![],
            weight: vec![],
            keys: vec![],
        };
        let mut last_step = vec![];
        let zq = DVector::zeros(nq);
        for k in 0..n {
            for j in 0..nu {
                let (a, b) = (pred.input_row(k, j), pred.ux[k].row(j).transpose());
                for (side, sign, hv) in [
                    (0, 1.0, design.input_bounds.upper[j]),
                    (1, -1.0, -design.input_bounds.lower[j]),
                ] {
                    if hv.is_finite() {
                        let key = RowKey {
                            group: j,
                            step: k,
                            side,
                        };
                        rb.push(&a, None, hv, &b, &zq, sign, Real::INFINITY, key);
                    }
                }
            }
        }
        last_step.extend(std::iter::repeat_n(n - 1, nu));
        let mut bounds = BoundRows::default();
        for (signal, b, steps) in &groups {
            let (softness, explicit) = (softness(b), explicit(b));
            let rows = steps
                .iter()
                .map(|&k| (k, Self::affine(design, pred, *signal, b.index, k)));
            bounds.group(&mut rb, &mut last_step, b, softness, explicit, rows);
        }
        let BoundRows {
            soft,
            hard: hard_rows,
            slacks,
        } = bounds;
        let m = rb.h0.len();
        // G column-major from its rows, eight rows (one cache line of a column) at a time.
        let mut g = DMatrix::zeros(m, nz);
        let gs = g.as_mut_slice();
        for i0 in (0..m).step_by(8) {
            let i1 = (i0 + 8).min(m);
            for c in 0..nz {
                for i in i0..i1 {
                    gs[c * m + i] = rb.g[i * nz + c];
                }
            }
        }
        let hx = DMatrix::from_fn(m, np, |i, c| rb.hx[i][c]);
        let hq = DMatrix::from_fn(m, nq, |i, c| rb.hq[i][c]);
        ConstraintRows {
            g,
            h0: DVector::from_vec(rb.h0),
            hx,
            hq,
            weight: rb.weight,
            slacks,
            soft: if hard { vec![] } else { soft },
            hard: hard_rows,
            g_rows: rb.g,
            keys: rb.keys,
            last_step,
        }
    }

    /// Component `index` of `signal` at step `k` as an affine map of `(v, p, q)`.
    fn affine(
        design: &Design,
        pred: &Prediction,
        signal: Signal,
        index: usize,
        k: usize,
    ) -> Affine {
        let nq = 2 * design.sys.n_inputs();
        let nu = design.sys.n_inputs();
        let mut c = DVector::zeros(nq);
        let (a, b) = match signal {
            Signal::State => (pred.state_row(k, index), pred.sx[k].row(index).transpose()),
            Signal::Output => {
                let (ci, di) = (design.c.row(index), design.d.row(index));
                (
                    pred.output_row(&design.c, &design.d, index, k),
                    (ci * &pred.sx[k] + di * &pred.ux[k]).transpose(),
                )
            }
            Signal::Rate if k == 0 => {
                c[nu + index] = -1.0;
                (pred.input_row(0, index), pred.ux[0].row(index).transpose())
            }
            Signal::Rate => (
                pred.input_row(k, index) - pred.input_row(k - 1, index),
                (pred.ux[k].row(index) - pred.ux[k - 1].row(index)).transpose(),
            ),
        };
        Affine { a, b, c }
    }
}

/// Warm-start map: row `i` takes the multiplier of the row one step later in the previous
/// solve (the same row at the group's last step), `None` if there is none.
pub(super) fn shift_map(rows: &ConstraintRows) -> Vec<Option<usize>> {
    let at: HashMap<RowKey, usize> = rows.keys.iter().enumerate().map(|(i, &k)| (k, i)).collect();
    rows.keys
        .iter()
        .map(|&key| {
            let step = (key.step + 1).min(rows.last_step[key.group]);
            at.get(&RowKey { step, ..key }).copied()
        })
        .collect()
}

/// `1/2 z'Hz + z'(F p + Fq q + fc) + [p; q]' C [p; q]`: the MPC cost
///
/// ```text
/// sum_{k=1..N} e_k' Q_k e_k + sum_{k<N} (U_k - U_ref)' R (U_k - U_ref)
///   + sum_{k<N} (U_k - U_{k-1})' S (U_k - U_{k-1}) + sum w s + rho s^2
/// ```
/// with `e_k = X_k - X_ref`, `Q_N` the terminal weight, `U_{-1} = U_prev`.
#[derive(Debug, Clone)]
pub(super) struct Cost {
    pub h: DMatrix<Real>,
    pub f: DMatrix<Real>,
    pub fq: DMatrix<Real>,
    pub fc: DVector<Real>,
    /// Constant over `[p; q]`.
    pub c: DMatrix<Real>,
}

impl Cost {
    /// The cost of `design` on `pred`'s path.
    pub fn new(design: &Design, pred: &Prediction, rows: &ConstraintRows) -> Self {
        if let Some(gamma) = &pred.gamma {
            return structured::cost(design, pred, gamma, rows);
        }
        let (nx, nu, n) = (design.sys.n_states(), design.sys.n_inputs(), design.horizon);
        let (np, nq, nv) = (2 * nx, 2 * nu, nu * n);
        let nz = nv + rows.slacks.len();
        let (q, r) = (&design.q, &design.r);
        let mut h = DMatrix::zeros(nz, nz);
        let mut f = DMatrix::zeros(nz, np);
        let mut fq = DMatrix::zeros(nz, nq);
        let mut fc = DVector::zeros(nz);
        let mut c = DMatrix::zeros(np + nq, np + nq);
        let mut add_constant = |lp: &DMatrix<Real>, w: &DMatrix<Real>| c += lp.transpose() * w * lp;
        let widen = |m: &DMatrix<Real>, qpart: Option<(usize, Real)>| {
            let mut out = DMatrix::zeros(m.nrows(), np + nq);
            out.view_mut((0, 0), (m.nrows(), np)).copy_from(m);
            if let Some((col, sign)) = qpart {
                for i in 0..m.nrows() {
                    out[(i, np + col + i)] = sign;
                }
            }
            out
        };
        for k in 0..=n {
            if k >= 1 {
                let qk = if k == n { &design.qn } else { q };
                let ek = &pred.sx[k] - &pred.ref_sel;
                let sq = pred.sv[k].transpose() * qk;
                // X_k depends on v_0..v_{k-1} only.
                add_twice_product(&mut h, &sq, &pred.sv[k], k * nu);
                f.view_mut((0, 0), (nv, np)).add_assign(&(&sq * &ek * 2.0));
                add_constant(&widen(&ek, None), qk);
            }
            if k < n {
                let ur = pred.uv[k].transpose() * r;
                // U_k depends on v_0..v_k only.
                add_twice_product(&mut h, &ur, &pred.uv[k], (k + 1) * nu);
                f.view_mut((0, 0), (nv, np))
                    .add_assign(&(&ur * &pred.ux[k] * 2.0));
                fq.view_mut((0, 0), (nv, nu)).add_assign(&(&ur * -2.0));
                add_constant(&widen(&pred.ux[k], Some((0, -1.0))), r);
            }
        }
        if let Some(s) = &design.rate_weight {
            for k in 0..n {
                let (dv, dp, prev) = if k == 0 {
                    (pred.uv[0].clone(), pred.ux[0].clone(), true)
                } else {
                    (
                        &pred.uv[k] - &pred.uv[k - 1],
                        &pred.ux[k] - &pred.ux[k - 1],
                        false,
                    )
                };
                let ds = dv.transpose() * s;
                h.view_mut((0, 0), (nv, nv)).add_assign(&(&ds * &dv * 2.0));
                f.view_mut((0, 0), (nv, np)).add_assign(&(&ds * &dp * 2.0));
                if prev {
                    fq.view_mut((0, nu), (nv, nu)).add_assign(&(&ds * -2.0));
                }
                add_constant(&widen(&dp, prev.then_some((nu, -1.0))), s);
            }
        }
        for (i, &(w, rho)) in rows.slacks.iter().enumerate() {
            h[(nv + i, nv + i)] = 2.0 * rho;
            fc[nv + i] = w;
        }
        let h = (&h + h.transpose()) * 0.5;
        Cost { h, f, fq, fc, c }
    }
}

/// nalgebra's product runs matrixmultiply when the result and the inner dimension all exceed
/// 5, its own loops otherwise: each entry is the same sum in the same order within one
/// path, but the paths round differently.
fn same_product_path(rows: usize, cols: usize, inner: usize, rows2: usize, cols2: usize) -> bool {
    let fast = |r: usize, c: usize| r > 5 && c > 5 && inner > 5;
    fast(rows, cols) == fast(rows2, cols2)
}

/// `h[..n, ..n] += (a b) 2` for `a` (`n x k`) and `b` (`k x n`) whose rows and columns from
/// `c` on are zero: only the leading `c x c` block is formed, bit for bit the same entries
/// (the same sums in the same order; the rest of the product is exactly zero) unless that
/// would change nalgebra's product path, which rounds differently; the block is added by
/// [`kernels::add_twice_product`] (bit for bit the formed product added twice).
fn add_twice_product(h: &mut DMatrix<Real>, a: &DMatrix<Real>, b: &DMatrix<Real>, c: usize) {
    let (n, k) = a.shape();
    let c = if same_product_path(n, n, k, c, c) {
        c.min(n)
    } else {
        n
    };
    kernels::add_twice_product(h, a, b, c);
}

/// The dual the solver sees, `min 1/2 lambda' D lambda + d' lambda, 0 <= lambda <= w`:
///
/// ```text
/// D = G H^-1 G',   d = h0 + Hx p + Hq q + G H^-1 (F p + Fq q + fc) = d0 + E p + Eq q
/// z = -H^-1 (F p + Fq q + fc + G' lambda)
/// ```
#[derive(Debug, Clone)]
pub(super) struct Dual {
    /// `D` as the solver is handed it.
    pub dmat: DualHessian,
    pub e: DMatrix<Real>,
    pub eq: DMatrix<Real>,
    pub d0: DVector<Real>,
    /// `-H^-1 G' lambda` of the plan.
    pub vl: PlanMap,
    /// `-H^-1 G'`'s first `nu` rows (those of `v_0`), column-major `nu x m` (the kernel's
    /// layout for `U_0`).
    pub mu: Vec<Real>,
    pub hinv_f: DMatrix<Real>,
    pub hinv_fq: DMatrix<Real>,
    pub hinv_fc: DVector<Real>,
}

/// The dual Hessian `D` as it is handed to the solver.
#[derive(Debug, Clone)]
pub(super) enum DualHessian {
    /// `D`, `m x m` (symmetric: row-major and column-major alike); [`DualBoxQp::new`] finds
    /// a sign pairing of its rows by itself.
    Dense(Vec<Real>),
    /// The distinct block `B` of a `D` whose rows `2i` and `2i + 1` are a row of `G` and its
    /// negation, `D_{2i+a, 2j+b} = (-1)^(a+b) B_ij`, row-major `m/2 x m/2`
    /// ([`DualBoxQp::paired`]): the dense `D` is never formed.
    Paired(Vec<Real>),
    /// Sign pairs as [`DualHessian::Paired`], `B` not formed: its columns on demand from the
    /// factor of the reversed Hessian ([`structured::FactorColumns`]) with `slots` cached
    /// ([`DualBoxQp::implicit`]); `diag` is `B_jj`.
    Implicit {
        l: Arc<DMatrix<Real>>,
        starts: Vec<usize>,
        diag: Vec<Real>,
        slots: usize,
    },
}

impl DualHessian {
    /// The solver of this `D` with multiplier bounds `upper` (`g` the rows of `G`, which
    /// the implicit storage shares).
    fn solver(
        self,
        upper: Vec<Real>,
        n_primal: usize,
        qp: crate::qp::QpSettings,
        g: &Arc<DMatrix<Real>>,
    ) -> DualBoxQp {
        match self {
            DualHessian::Dense(d) => DualBoxQp::new(d, upper, n_primal, qp),
            DualHessian::Paired(b) => DualBoxQp::paired(b, upper, n_primal, qp),
            DualHessian::Implicit {
                l,
                starts,
                diag,
                slots,
            } => {
                let source = structured::FactorColumns::new(l, g.clone(), starts);
                DualBoxQp::implicit(Arc::new(source), diag, slots, upper, n_primal, qp)
            }
        }
    }

    /// The dense `m x m` `D` (for tests).
    #[cfg(test)]
    fn dense(&self, m: usize) -> Vec<Real> {
        match self {
            DualHessian::Dense(d) => d.clone(),
            DualHessian::Paired(b) => {
                let h = m / 2;
                let sign = |i: usize| if i % 2 == 0 { 1.0 } else { -1.0 };
                (0..m * m)
                    .map(|k| {
                        let (i, j) = (k / m, k % m);
                        sign(i) * sign(j) * b[(i / 2) * h + j / 2]
                    })
                    .collect()
            }
            DualHessian::Implicit { .. } => panic!("the implicit D is not formed"),
        }
    }
}

/// `-H^-1 G' lambda` for the whole plan `v`.
#[derive(Debug, Clone)]
pub(super) enum PlanMap {
    /// `-H^-1 G'` on the rows of `v`, `nv x m` row-major (the exact path).
    Dense(Vec<Real>),
    /// Solved when the plan is asked for, by the factor of the Hessian (the structured
    /// path: `nz^2` doubles kept instead of `nv m`, and no set-up solve of `m` columns).
    Solve(structured::PlanSolve),
}

impl PlanMap {
    /// `-H^-1 G'` on the rows of `v` (`nv x m` row-major; for tests).
    #[cfg(test)]
    fn dense(&self, g: &DMatrix<Real>, nv: usize) -> Vec<Real> {
        match self {
            PlanMap::Dense(vl) => vl.clone(),
            PlanMap::Solve(s) => s.dense(g, nv),
        }
    }
}

/// The rows of `g` up to sign: `g_i = sign_i g_{rep_i}` exactly (bit for bit), with the
/// representatives `distinct` in first-seen order. The two sides of a bound are such a pair
/// (`a' z <= hi`, `-a' z <= -lo`), so most MPC rows come twice.
struct DistinctRows {
    distinct: Vec<usize>,
    rep: Vec<usize>,
    sign: Vec<Real>,
}

impl DistinctRows {
    /// Rows are compared on the bits of `s_i g_i` (`s_i` the sign that makes the first
    /// nonzero entry positive), first through a 64-bit hash of those bits, then entry by
    /// entry among the rows of the same hash: the same classes, in the same first-seen order,
    /// as keying a map on the whole rows, without a key per row.
    fn new(rows: &[Real], n: usize) -> Self {
        let m = rows.len() / n.max(1);
        let row = |i: usize| &rows[i * n..(i + 1) * n];
        let mut seen: HashMap<u64, Vec<usize>> = HashMap::with_capacity(m);
        let (mut distinct, mut norm, mut rep, mut sign) =
            (vec![], vec![], vec![0; m], vec![1.0; m]);
        for i in 0..m {
            // The sign that makes the first nonzero entry positive: rows equal after it are
            // equal up to sign, `s_i g_i = s_r g_r`, so `g_i = s_i s_r g_r`.
            let s: Real = match row(i).iter().find(|&&v| v != 0.0) {
                Some(&v) if v < 0.0 => -1.0,
                _ => 1.0,
            };
            let hash = row(i).iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, &v| {
                (h ^ (s * v).to_bits()).wrapping_mul(0x0000_0100_0000_01b3)
            });
            let same = |r: usize| {
                let t: Real = norm[r];
                row(distinct[r])
                    .iter()
                    .zip(row(i))
                    .all(|(&a, &b)| (t * a).to_bits() == (s * b).to_bits())
            };
            let class = seen.entry(hash).or_default();
            let r = match class.iter().copied().find(|&r| same(r)) {
                Some(r) => r,
                None => {
                    distinct.push(i);
                    norm.push(s);
                    class.push(distinct.len() - 1);
                    distinct.len() - 1
                }
            };
            (rep[i], sign[i]) = (r, s * norm[r]);
        }
        DistinctRows {
            distinct,
            rep,
            sign,
        }
    }
}

impl Dual {
    /// Forms the dual on the distinct rows of `G` only and expands by sign: a row and its
    /// negation give negated products, bit for bit (IEEE rounding is symmetric in sign, and
    /// each entry is the same sum in the same order), so `D`, `H^-1 G'` and `E` are exactly
    /// those of the full product at a quarter of the work for `D` and half for the rest.
    /// The solves are [`kernels::cholesky_solve`] (bit for bit nalgebra's) and `G H^-1 G'`
    /// skips the zero tail of each row of `G` ([`kernels::support_product`]: a predicted
    /// signal at step `k` depends on `v_0..v_k` only).
    pub fn new(cost: &Cost, rows: &ConstraintRows, nu: usize) -> Result<Self, MpcError> {
        let chol = cost.h.clone().cholesky().ok_or(MpcError::Hessian)?;
        let l = chol.l_dirty();
        let g = &rows.g;
        let (m, nz) = g.shape();
        let nv = nz - rows.slacks.len();
        let mut dr = DistinctRows::new(&rows.g_rows, nz);
        if !same_product_path(m, m, nz, dr.distinct.len(), dr.distinct.len()) {
            dr = DistinctRows {
                distinct: (0..m).collect(),
                rep: (0..m).collect(),
                sign: vec![1.0; m],
            };
        }
        let gd = g.select_rows(&dr.distinct);
        let hinv_gdt = kernels::cholesky_solve(l, &gd.transpose());
        let hinv_f = kernels::cholesky_solve(l, &cost.f);
        let hinv_fc =
            kernels::cholesky_solve(l, &DMatrix::from_column_slice(nz, 1, cost.fc.as_slice()));
        let hinv_fc = DVector::from_column_slice(hinv_fc.as_slice());
        let hinv_fq = kernels::cholesky_solve(l, &cost.fq);
        let dd = kernels::support_product(&gd, &hinv_gdt, &kernels::row_supports(&gd));
        let dd = (&dd + dd.transpose()) * 0.5;
        let (rep, sign) = (&dr.rep, &dr.sign);
        // `D` is exactly symmetric (`dd` is), so its row `i` is its column `i`:
        // `D_ij = s_i s_j dd[rep_j, rep_i]`, read down column `rep_i` of `dd`.
        let mut dmat = Vec::with_capacity(m * m);
        for i in 0..m {
            let col = dd.column(rep[i]);
            dmat.extend((0..m).map(|j| sign[i] * sign[j] * col[rep[j]]));
        }
        let mut vl = Vec::with_capacity(nv * m);
        for r in 0..nv {
            vl.extend((0..m).map(|j| -(sign[j] * hinv_gdt[(r, rep[j])])));
        }
        // `-H^-1 G'`'s first `nu` rows, column-major (the kernel's layout), from `vl`
        // (row-major, `m` columns).
        let mu = (0..m)
            .flat_map(|j| (0..nu).map(move |r| (r, j)))
            .map(|(r, j)| vl[r * m + j])
            .collect();
        let gd_hinv_f = &gd * &hinv_f;
        let e = DMatrix::from_fn(m, cost.f.ncols(), |i, c| {
            rows.hx[(i, c)] + sign[i] * gd_hinv_f[(rep[i], c)]
        });
        let d0 = &rows.h0 + g * &hinv_fc;
        let eq = &rows.hq + g * &hinv_fq;
        Ok(Dual {
            dmat: DualHessian::Dense(dmat),
            e,
            eq,
            d0,
            vl: PlanMap::Dense(vl),
            mu,
            hinv_f,
            hinv_fq,
            hinv_fc,
        })
    }
}

/// The rows of `[E Eq]` up to sign, bit for bit: row `i` is `sign_i` (`+-1`) times row
/// `distinct[rep_i]`. A product's row sum for a negated row is the negated sum (each
/// product and partial sum is negated exactly: IEEE rounding is symmetric in sign), so
/// `d_i = d0_i + sign_i (E p)_{rep_i}` is bit for bit `d0_i + (E p)_i` at half the products:
/// the two sides of a bound give negated rows. Rows are matched on their bits, so a pair
/// that is not exactly negated is two distinct rows.
#[derive(Debug, Clone)]
struct SignedRows {
    distinct: Vec<usize>,
    rep: Vec<usize>,
    sign: Vec<Real>,
}

impl SignedRows {
    /// The rows of `[a b[:, cols]]`.
    fn of_rows(a: &DMatrix<Real>, b: &DMatrix<Real>, cols: &[usize]) -> Self {
        let m = a.nrows();
        let row = |i: usize| -> Vec<Real> {
            a.row(i)
                .iter()
                .copied()
                .chain(cols.iter().map(|&c| b[(i, c)]))
                .collect()
        };
        let bits =
            |v: &[Real], s: Real| -> Vec<u64> { v.iter().map(|x| (s * x).to_bits()).collect() };
        let mut seen: HashMap<Vec<u64>, usize> = HashMap::with_capacity(m);
        let (mut distinct, mut rep, mut sign) = (vec![], vec![0; m], vec![1.0; m]);
        for i in 0..m {
            let v = row(i);
            if let Some(&r) = seen.get(&bits(&v, -1.0)) {
                (rep[i], sign[i]) = (r, -1.0);
                continue;
            }
            let r = *seen.entry(bits(&v, 1.0)).or_insert_with(|| {
                distinct.push(i);
                distinct.len() - 1
            });
            (rep[i], sign[i]) = (r, 1.0);
        }
        SignedRows {
            distinct,
            rep,
            sign,
        }
    }

    /// Whether rows `2i` and `2i + 1` are distinct row `i` and its negation for every `i`
    /// (every bound two-sided, no explicit slack): then [`Kernel::paired_affine`] forms `d`.
    ///
    /// [`Kernel::paired_affine`]: crate::qp::Kernel::paired_affine
    fn paired(&self) -> bool {
        self.rep.len() == 2 * self.distinct.len()
            && (self.rep.iter().zip(&self.sign).enumerate())
                .all(|(i, (&r, &s))| r == i / 2 && s == if i % 2 == 0 { 1.0 } else { -1.0 })
    }

    /// `d_i = (d0_i + sign_i t_{rep_i}) + sign_i tq_{rep_i}` (the `tq` term when given):
    /// `d0 + A p + B q` from `t = A p`, `tq = B q` on the distinct rows.
    #[inline]
    fn expand(&self, d0: &[Real], t: &[Real], tq: Option<&[Real]>, d: &mut [Real]) {
        let rows = d.iter_mut().zip(d0).zip(self.rep.iter().zip(&self.sign));
        match tq {
            None => {
                for ((d, &d0), (&r, &s)) in rows {
                    *d = d0 + s * t[r];
                }
            }
            Some(tq) => {
                for ((d, &d0), (&r, &s)) in rows {
                    *d = (d0 + s * t[r]) + s * tq[r];
                }
            }
        }
    }
}

/// Data of the condensed QP kept for [`super::CondensedQp`] (tests and oracles).
#[derive(Debug, Clone)]
pub(super) struct QpParts {
    pub cost: Cost,
    /// `G` (shared with an implicit dual Hessian's column source).
    pub g: Arc<DMatrix<Real>>,
    pub h0: DVector<Real>,
    pub hx: DMatrix<Real>,
    pub hq: DMatrix<Real>,
    pub row_weight: Vec<Real>,
    pub nu: usize,
}

fn rowmajor(m: &DMatrix<Real>) -> Vec<Real> {
    m.transpose().as_slice().to_vec()
}

/// `y += A x` for row-major `A`.
pub(super) fn add_matvec(a: &[Real], x: &[Real], y: &mut [Real]) {
    if x.is_empty() {
        return;
    }
    for (yi, row) in y.iter_mut().zip(a.chunks_exact(x.len())) {
        *yi += crate::qp::dot(row, x);
    }
}

/// The columns of `m` listed in `cols`, row-major.
fn columns(m: &DMatrix<Real>, cols: &[usize]) -> Vec<Real> {
    let mut out = Vec::with_capacity(m.nrows() * cols.len());
    for i in 0..m.nrows() {
        out.extend(cols.iter().map(|&j| m[(i, j)]));
    }
    out
}

/// The columns of `m` listed in `cols`, column-major.
fn colmajor_columns(m: &DMatrix<Real>, cols: &[usize]) -> Vec<Real> {
    let mut out = Vec::with_capacity(m.nrows() * cols.len());
    for &j in cols {
        out.extend(m.column(j).iter().copied());
    }
    out
}

/// The step-time part of a condensed problem and its solver.
#[derive(Debug, Clone)]
pub(super) struct Condensed {
    /// `d = d0 + E p + Eq q` on the distinct rows of `[E Eq]` up to sign
    /// ([`SignedRows`]): column-major, `Eq` over the used columns of `q` only.
    e: Vec<Real>,
    eq: Vec<Real>,
    d0: Vec<Real>,
    /// Row `i` of `[E Eq]` is `sign_i` times distinct row `rep_i`.
    e_rows: SignedRows,
    /// `e_rows` is in sign pairs ([`SignedRows::paired`]).
    paired: bool,
    /// `E p` and `Eq q` on the distinct rows (workspace).
    t: Vec<Real>,
    tq: Vec<Real>,
    /// `U_0 = u0c + U0 p + Mu lambda + U0q q`: `U0`, `Mu` column-major (for the kernel),
    /// `U0q` row-major.
    u0: Vec<Real>,
    u0c: Vec<Real>,
    u0q: Vec<Real>,
    mu: Vec<Real>,
    /// `v = vc + Vp p + Vq q + Vl lambda` (the whole plan), row-major; `Vl lambda` by
    /// [`PlanMap`].
    vc: Vec<Real>,
    vp: Vec<Real>,
    vq: Vec<Real>,
    vl: PlanMap,
    /// The columns of `q` that enter the problem, and their values at the last solve.
    q_cols: Vec<usize>,
    q_used: Vec<Real>,
    q_zero: bool,
    pub solver: DualBoxQp,
    shift: Vec<Option<usize>>,
    soft_rows: Vec<SoftRow>,
    /// The rows of `soft_rows` when none has an explicit slack (the common case: the
    /// predicted violation is then `max(0, max -slack)` over them).
    implicit_rows: Option<Vec<usize>>,
    hard_rows: Vec<usize>,
    pub parts: QpParts,
}

impl Condensed {
    /// Condenses `design` (with `hard`: every soft bound made hard).
    pub fn build(design: &Design, pred: &Prediction, hard: bool) -> Result<Self, MpcError> {
        let nu = design.sys.n_inputs();
        let nv = nu * design.horizon;
        let rows = ConstraintRows::new(design, pred, hard);
        let cost = Cost::new(design, pred, &rows);
        let dual = if pred.gamma.is_some() {
            structured::dual(&cost, &rows, nu, design.dual)?
        } else {
            Dual::new(&cost, &rows, nu)?
        };
        let nz = cost.h.nrows();
        let q_cols: Vec<usize> = (0..2 * nu)
            .filter(|&j| {
                cost.fq.column(j).iter().any(|&v| v != 0.0)
                    || rows.hq.column(j).iter().any(|&v| v != 0.0)
            })
            .collect();
        let u0 = &pred.ux[0] - dual.hinv_f.rows(0, nu);
        let neg = |m: DMatrix<Real>| -m;
        let shift = shift_map(&rows);
        let e_rows = SignedRows::of_rows(&dual.e, &dual.eq, &q_cols);
        let (e, eq) = (
            dual.e.select_rows(&e_rows.distinct),
            dual.eq.select_rows(&e_rows.distinct),
        );
        let r = e_rows.distinct.len();
        let g = Arc::new(rows.g);
        Ok(Condensed {
            e: e.as_slice().to_vec(),
            eq: colmajor_columns(&eq, &q_cols),
            t: vec![0.0; r],
            tq: vec![0.0; r],
            paired: e_rows.paired(),
            e_rows,
            d0: dual.d0.as_slice().to_vec(),
            u0: u0.as_slice().to_vec(),
            u0c: (-dual.hinv_fc.rows(0, nu)).as_slice().to_vec(),
            u0q: columns(&neg(dual.hinv_fq.rows(0, nu).into_owned()), &q_cols),
            mu: dual.mu,
            vc: (-dual.hinv_fc.rows(0, nv)).as_slice().to_vec(),
            vp: rowmajor(&(-dual.hinv_f.rows(0, nv))),
            vq: columns(&neg(dual.hinv_fq.rows(0, nv).into_owned()), &q_cols),
            vl: dual.vl,
            q_used: vec![0.0; q_cols.len()],
            q_cols,
            q_zero: true,
            solver: dual.dmat.solver(rows.weight.clone(), nz, design.qp, &g),
            shift,
            implicit_rows: rows
                .soft
                .iter()
                .map(|r| r.explicit.is_none().then_some(r.row))
                .collect(),
            soft_rows: rows.soft.clone(),
            hard_rows: rows.hard.clone(),
            parts: QpParts {
                row_weight: rows.weight,
                g,
                h0: rows.h0,
                hx: rows.hx,
                hq: rows.hq,
                cost,
                nu,
            },
        })
    }

    /// Solves for the parameters `(p, q)`, warm-started by shifting the previous solution;
    /// a warm start that does not end `Solved` is retried cold. A hard row violated at the
    /// optimum makes the status `Infeasible`.
    pub fn solve(&mut self, p: &[Real], q: &[Real], warm: bool) -> QpInfo {
        for (u, &j) in self.q_used.iter_mut().zip(&self.q_cols) {
            *u = q[j];
        }
        self.q_zero = self.q_used.iter().all(|&v| v == 0.0);
        let mut info = self.solve_relaxed(p, warm);
        // (A solve that ended with every multiplier zero knows its least slack.)
        if info.status == QpStatus::Solved
            && !self.solver.idle_least().is_some_and(|l| l >= -1e-9)
            && self
                .hard_rows
                .iter()
                .any(|&i| self.solver.slack()[i] < -1e-9)
        {
            info.status = QpStatus::Infeasible;
        }
        info
    }

    fn solve_relaxed(&mut self, p: &[Real], warm: bool) -> QpInfo {
        let kernel = self.solver.kernel();
        let scan = if self.q_zero && self.paired {
            // One pass: `E p` on the distinct rows, `d` expanded by sign, and its scan.
            let d = self.solver.linear_term_mut();
            Some(kernel.paired_affine(&self.e, p, &self.d0, &mut self.t, d))
        } else {
            // `-0.0` is the additive identity (`-0 + x = x` for every `x`, `+0` and `-0`
            // included), so `t` is each row's sum exactly as `d0 + sum` would add it.
            self.t.fill(-0.0);
            kernel.matvec_add(&self.e, p, &mut self.t);
            let tq = if self.q_zero {
                None
            } else {
                self.tq.fill(-0.0);
                kernel.matvec_add(&self.eq, &self.q_used, &mut self.tq);
                Some(&self.tq[..])
            };
            let d = self.solver.linear_term_mut();
            self.e_rows.expand(&self.d0, &self.t, tq, d);
            None
        };
        let solve = |solver: &mut DualBoxQp| match scan {
            Some(scan) => solver.solve_scanned(scan),
            None => solver.solve_in_place(),
        };
        if warm {
            self.solver.shift(&self.shift);
            let first = solve(&mut self.solver);
            if first.status == QpStatus::Solved {
                return first;
            }
            self.solver.reset();
            let mut second = self.solver.solve_in_place();
            second.iterations += first.iterations;
            return second;
        }
        self.solver.reset();
        solve(&mut self.solver)
    }

    /// `U_0` from the current multipliers (for the `p` of the last solve).
    pub fn first_input(&self, p: &[Real], u: &mut [Real]) {
        // (The kernel sums each row as `add_matvec` does, bit for bit.)
        let kernel = self.solver.kernel();
        u.copy_from_slice(&self.u0c);
        kernel.matvec_add(&self.u0, p, u);
        // With every multiplier zero the product adds nothing.
        if !self.solver.is_idle() {
            kernel.matvec_add(&self.mu, self.solver.lambda(), u);
        }
        if !self.q_zero {
            add_matvec(&self.u0q, &self.q_used, u);
        }
    }

    /// The pre-stabilized plan `v` from the current multipliers (allocates nothing).
    pub fn plan(&mut self, p: &[Real], v: &mut [Real]) {
        v.copy_from_slice(&self.vc);
        add_matvec(&self.vp, p, v);
        match &mut self.vl {
            PlanMap::Dense(vl) => add_matvec(vl, self.solver.lambda(), v),
            // With every multiplier zero the term is zero.
            PlanMap::Solve(s) if !self.solver.is_idle() => {
                s.add(&self.parts.g, self.solver.lambda(), v)
            }
            PlanMap::Solve(_) => {}
        }
        if !self.q_zero {
            add_matvec(&self.vq, &self.q_used, v);
        }
    }

    /// Largest predicted violation of a state, output or rate bound.
    pub fn predicted_violation(&self) -> Real {
        // Every multiplier zero and every slack positive: every term below is negative, so
        // the fold gives exactly 0.
        if self.solver.idle_least().is_some_and(|l| l > 0.0) {
            return 0.0;
        }
        let (slack, lambda) = (self.solver.slack(), self.solver.lambda());
        if let Some(rows) = &self.implicit_rows {
            // The same values folded in the same order as below.
            return rows.iter().map(|&r| -slack[r]).fold(0.0, Real::max);
        }
        self.soft_rows
            .iter()
            .map(|r| match r.explicit {
                None => -slack[r.row],
                Some(x) => {
                    let sum = match x.other {
                        Some(o) => lambda[r.row] + lambda[o] + lambda[x.nonneg],
                        None => lambda[r.row] + lambda[x.nonneg],
                    };
                    let s = ((sum - x.l1) / (2.0 * x.quadratic)).max(0.0);
                    s - slack[r.row]
                }
            })
            .fold(0.0, Real::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::mpc::{DualStorage, MpcSettings, TerminalWeight};
    use crate::control::InputBounds;
    use crate::model::{Quantity, StateLayout};
    use crate::qp::{DualColumns, Kernel};
    use proptest::prelude::*;

    fn fig5_sys() -> crate::lti::DiscreteSs {
        let p = crate::model::Params::study();
        crate::lti::c2d(&crate::model::paper_linear(&p).unwrap(), 0.2).unwrap()
    }

    /// fig5's MPC (soft L1 ball bound) at horizon `n`.
    fn fig5(n: usize) -> Design {
        let mut s = MpcSettings::study(StateLayout::new(2), 1.0);
        s.horizon = n;
        s.builder(&fig5_sys(), &InputBounds::study(2))
            .into_design()
            .unwrap()
            .0
    }

    /// Every other part the structured cost handles: a Riccati terminal weight, a rate
    /// weight, a soft ball bound with a quadratic weight (explicit slacks), a hard rate
    /// bound, a soft bound on an output with a feedthrough (`Y = x_ball + 0.1 x_0 + 0.05 u_0`).
    fn general(n: usize) -> Design {
        let sys = fig5_sys();
        let layout = StateLayout::new(2);
        let ball = layout.position(Quantity::BallPosition);
        let q = DMatrix::from_fn(
            10,
            10,
            |i, j| if i == j { 1.0 + 0.1 * i as Real } else { 0.0 },
        );
        crate::control::Mpc::builder(&sys, n)
            .weights(q, DMatrix::identity(2, 2) * 0.004)
            .terminal(TerminalWeight::Riccati)
            .rate_weight(DMatrix::from_row_slice(2, 2, &[0.02, 0.005, 0.005, 0.03]))
            .input_bounds(InputBounds::study(2))
            .state_bound(StateBound {
                index: ball,
                lower: -1.0,
                upper: 1.0,
                softness: Softness::Soft {
                    l1: 50.0,
                    quadratic: 10.0,
                },
            })
            .rate_bound(StateBound {
                index: 0,
                lower: -40.0,
                upper: 40.0,
                softness: Softness::Hard,
            })
            .outputs(
                DMatrix::from_fn(1, 10, |_, j| {
                    if j == ball {
                        1.0
                    } else if j == 0 {
                        0.1
                    } else {
                        0.0
                    }
                }),
                DMatrix::from_row_slice(1, 2, &[0.05, 0.0]),
            )
            .output_bound(StateBound {
                index: 0,
                lower: -1.2,
                upper: 1.2,
                softness: Softness::Soft {
                    l1: 30.0,
                    quadratic: 0.0,
                },
            })
            .into_design()
            .unwrap()
            .0
    }

    /// `max |a - b| / max |b|`.
    fn rel(a: &[Real], b: &[Real]) -> Real {
        assert_eq!(a.len(), b.len());
        let scale = b.iter().fold(0.0, |m: Real, v| m.max(v.abs()));
        let diff = a
            .iter()
            .zip(b)
            .fold(0.0, |m: Real, (x, y)| m.max((x - y).abs()));
        diff / scale.max(Real::MIN_POSITIVE)
    }

    /// The structured set-up against the exact one at a horizon where both run (N = 48, and
    /// N = 13 for the general design): the prediction, `H`, `F`, `Fq`, the constant, `D`,
    /// `E`, `d0`, `-H^-1 G'` to 1e-10 relative (measured: about 1e-13 and below), then the
    /// multipliers and the first input of the MPC from fig5-like states, some of which make
    /// the ball bound active, to 1e-9 relative.
    #[test]
    fn structured_set_up_agrees_with_the_exact_one() {
        let layout = StateLayout::new(2);
        for (name, design) in [("fig5", fig5(48)), ("general", general(13))] {
            let exact = Prediction::with(&design, Condensing::Exact).unwrap();
            let st = Prediction::with(&design, Condensing::Structured).unwrap();
            assert!(exact.gamma.is_none() && st.gamma.is_some());
            let (nx, nu) = (design.sys.n_states(), design.sys.n_inputs());
            for k in 0..exact.sv.len() {
                for i in 0..nx {
                    let (a, b) = (st.state_row(k, i), exact.state_row(k, i));
                    assert!(rel(a.as_slice(), b.as_slice()) <= 1e-12, "{name}");
                }
                for j in (0..nu).filter(|_| k < exact.uv.len()) {
                    let (a, b) = (st.input_row(k, j), exact.input_row(k, j));
                    assert!(rel(a.as_slice(), b.as_slice()) <= 1e-12, "{name}");
                }
            }
            let (re, rs) = (
                ConstraintRows::new(&design, &exact, false),
                ConstraintRows::new(&design, &st, false),
            );
            assert!(rel(rs.g.as_slice(), re.g.as_slice()) <= 1e-12, "{name}: G");
            let (ce, cs) = (
                Cost::new(&design, &exact, &re),
                Cost::new(&design, &st, &rs),
            );
            let tol = 1e-10;
            let check = |what: &str, a: &[Real], b: &[Real]| {
                let r = rel(a, b);
                println!("{name} {what}: {r:.1e}");
                assert!(r <= tol, "{name} {what}: {r:e}");
            };
            check("H", cs.h.as_slice(), ce.h.as_slice());
            check("F", cs.f.as_slice(), ce.f.as_slice());
            check("Fq", cs.fq.as_slice(), ce.fq.as_slice());
            check("c", cs.c.as_slice(), ce.c.as_slice());
            assert_eq!(cs.fc, ce.fc);
            let (de, ds) = (
                Dual::new(&ce, &re, nu).unwrap(),
                structured::dual(&cs, &rs, nu, DualStorage::Stored).unwrap(),
            );
            let (m, nv) = (re.g.nrows(), nu * design.horizon);
            check("D", &ds.dmat.dense(m), &de.dmat.dense(m));
            check("E", ds.e.as_slice(), de.e.as_slice());
            check("Eq", ds.eq.as_slice(), de.eq.as_slice());
            check("d0", ds.d0.as_slice(), de.d0.as_slice());
            check("H^-1 G'", &ds.vl.dense(&rs.g, nv), &de.vl.dense(&re.g, nv));
            check("mu", &ds.mu, &de.mu);
            check("H^-1 F", ds.hinv_f.as_slice(), de.hinv_f.as_slice());
            // The MPC's first input on fig5-like states.
            let (mut me, mut ms) = (
                Condensed::build(&design, &exact, false).unwrap(),
                Condensed::build(&design, &st, false).unwrap(),
            );
            let ball = layout.position(Quantity::BallPosition);
            let ball_rate = layout.rate(Quantity::BallPosition);
            let mut active = 0;
            for (b, v, z) in [
                (0.3, 0.0, 0.5),
                (0.8, 0.6, -0.3),
                (-0.9, -0.8, 1.0),
                (0.0, 0.0, 0.0),
            ] {
                let mut p = vec![0.0; 20];
                p[ball] = b;
                p[ball_rate] = v;
                p[layout.position(Quantity::Altitude(0))] = z;
                p[layout.position(Quantity::Altitude(1))] = -0.5 * z;
                let q = vec![0.0; 4];
                let (ie, is) = (me.solve(&p, &q, false), ms.solve(&p, &q, false));
                assert_eq!(ie.status, QpStatus::Solved, "{name}");
                assert_eq!(is.status, QpStatus::Solved, "{name}");
                active += usize::from(!me.solver.is_idle());
                let (mut ue, mut us) = (vec![0.0; 2], vec![0.0; 2]);
                me.first_input(&p, &mut ue);
                ms.first_input(&p, &mut us);
                let scale = ue.iter().fold(1.0, |m: Real, v| m.max(v.abs()));
                let du = ue
                    .iter()
                    .zip(&us)
                    .fold(0.0, |m: Real, (a, b)| m.max((a - b).abs()));
                println!("{name} U0 {ue:?}: {:.1e} relative", du / scale);
                assert!(du <= 1e-9 * scale, "{name}: U0 {ue:?} against {us:?}");
                let lam = rel(ms.solver.lambda(), me.solver.lambda());
                assert!(
                    lam <= 1e-9 || me.solver.is_idle(),
                    "{name}: multipliers {lam:e}"
                );
                // The whole plan (the structured one solved with the factor).
                let (mut ve, mut vs) = (vec![0.0; nv], vec![0.0; nv]);
                me.plan(&p, &mut ve);
                ms.plan(&p, &mut vs);
                let dv = rel(&vs, &ve);
                println!("{name} plan: {dv:.1e} relative");
                assert!(dv <= 1e-9, "{name}: plan {dv:e}");
            }
            assert!(active >= 1, "{name}: no state made a bound active");
            // fig5's rows come in sign pairs: the structured path hands the solver the
            // distinct block (the general design's explicit slacks have one-sided rows).
            assert_eq!(ms.solver.is_paired(), name == "fig5", "{name}");
            assert!(matches!(ds.dmat, DualHessian::Paired(_)) == (name == "fig5"));
        }
    }

    /// `Condensed::build`'s best time of 5 on each path, as ` Exact t ms Structured t ms`.
    fn build_times(design: &Design) -> String {
        let mut line = String::new();
        for path in [Condensing::Exact, Condensing::Structured] {
            let mut best = Real::INFINITY;
            for _ in 0..5 {
                let start = std::time::Instant::now();
                let pred = Prediction::with(design, path).unwrap();
                std::hint::black_box(Condensed::build(design, &pred, false).unwrap());
                best = best.min(start.elapsed().as_secs_f64() * 1e3);
            }
            line += &format!(" {path:?} {best:8.3} ms");
        }
        line
    }

    /// Prints `Condensed::build`'s time on both paths against the horizon (fig5), the
    /// measurement behind [`STRUCTURED_MIN_HORIZON`]:
    /// `cargo test --lib control::mpc::condense::tests::probe -- --ignored --nocapture`.
    #[test]
    #[ignore = "a measurement that prints; run by hand"]
    fn probe_condensing_crossover() {
        for n in [12, 16, 20, 25, 30, 35, 40, 50, 70, 100] {
            println!("N = {n:3}:{}", build_times(&fig5(n)));
        }
    }

    /// The MPC of `n` drones on the exact model's linearization (`2 (1 + 2n)` states, N =
    /// 12, the study's weights and soft ball bound), as `benches/mpc.rs` builds it.
    fn team(n: usize) -> Design {
        use crate::model::{Ball, Multibody, Variant};
        let mut p = crate::model::Params::study();
        p.m_drones = vec![10.0; n];
        let full = Multibody::new(&p, Variant::Exact, Ball::Sliding)
            .unwrap()
            .linearize()
            .unwrap()
            .full;
        let sys = crate::lti::c2d(&full, 0.2).unwrap();
        MpcSettings::study(StateLayout::new(n), p.half_length)
            .builder(&sys, &InputBounds::study(n))
            .into_design()
            .unwrap()
            .0
    }

    /// Prints `Condensed::build`'s time on both paths against the team size at N = 12:
    /// `cargo test --lib control::mpc::condense::tests::probe_team -- --ignored --nocapture`.
    #[test]
    #[ignore = "a measurement that prints; run by hand"]
    fn probe_team_crossover() {
        for drones in [2, 3, 4, 6, 8, 16] {
            println!("{drones:2} drones:{}", build_times(&team(drones)));
        }
    }

    /// A random stable system (6 states, 2 inputs): three damped rotations
    /// `0.9 [cos t, -sin t; sin t, cos t]` coupled by `0.05 R` (`|R_ij| <= 1`, so
    /// `|A| < 0.9 + 0.3`, spectral radius below 1 as `dlqr`'s design checks), unit weights,
    /// input bounds and a soft two-sided bound on `x_0`.
    fn stable(n: usize) -> Design {
        let v = |k: usize| ((k * 7919 + 13) as Real * 0.618_034).sin();
        let a = DMatrix::from_fn(6, 6, |i, j| {
            let t = 0.3 + 0.4 * (i / 2) as Real;
            let rot = match (i / 2 == j / 2, i % 2, j % 2) {
                (false, _, _) => 0.0,
                (true, 0, 0) | (true, 1, 1) => 0.9 * t.cos(),
                (true, 0, 1) => -0.9 * t.sin(),
                _ => 0.9 * t.sin(),
            };
            rot + 0.05 * v(i * 6 + j)
        });
        let b = DMatrix::from_fn(6, 2, |i, j| v(100 + i * 2 + j));
        let sys = crate::lti::DiscreteSs::new(a, b, 0.1).unwrap();
        crate::control::Mpc::builder(&sys, n)
            .weights(DMatrix::identity(6, 6), DMatrix::identity(2, 2) * 0.1)
            .input_bounds(InputBounds {
                lower: vec![-1.0; 2],
                upper: vec![1.0; 2],
            })
            .state_bound(StateBound {
                index: 0,
                lower: -0.5,
                upper: 0.5,
                softness: Softness::Soft {
                    l1: 50.0,
                    quadratic: 0.0,
                },
            })
            .into_design()
            .unwrap()
            .0
    }

    /// The implicit dual Hessian (columns formed from the plan's factor, 4 cached) against
    /// the stored distinct block at N = 40, 100 and 200 on fig5 and a random stable system:
    /// every column `D e_j` and every diagonal entry to 1e-12 relative (measured: at most
    /// 1.5e-14, fig5 at N = 200), and the implicit storage below a tenth of the block from
    /// N = 100 on (at N = 200: 29.6 kB against 2.88 MB).
    #[test]
    fn implicit_columns_equal_the_stored_block() {
        for n in [40, 100, 200] {
            for (name, design) in [("fig5", fig5(n)), ("stable", stable(n))] {
                let pred = Prediction::new(&design).unwrap();
                let with = |dual: DualStorage| {
                    let mut d = design.clone();
                    d.dual = dual;
                    Condensed::build(&d, &pred, false).unwrap().solver
                };
                let (st, im) = (
                    with(DualStorage::Stored),
                    with(DualStorage::Implicit { slots: 4 }),
                );
                assert!(st.is_paired() && im.is_implicit(), "{name} N = {n}");
                let m = st.n_rows();
                let (mut a, mut b) = (vec![0.0; m], vec![0.0; m]);
                let (mut col, mut diag): (Real, Real) = (0.0, 0.0);
                for j in 0..m {
                    st.dual_column(j, &mut a);
                    im.dual_column(j, &mut b);
                    col = col.max(rel(&b, &a));
                    let (x, y) = (st.dual_diagonal(j), im.dual_diagonal(j));
                    diag = diag.max((x - y).abs() / x.abs());
                }
                let (bs, bi) = (st.hessian_bytes(), im.hessian_bytes());
                println!("{name} N = {n}: columns {col:.1e}, diagonal {diag:.1e}, D {bs} B against {bi} B implicit");
                assert!(
                    col <= 1e-12 && diag <= 1e-12,
                    "{name} N = {n}: {col:e} {diag:e}"
                );
                assert!(n < 100 || 10 * bi < bs, "{name} N = {n}: {bi} of {bs}");
                assert!(im.columns_formed() <= m as u64 / 2, "each pair formed once");
                // A combination of seven columns in one product against the stored block's.
                let rows = ConstraintRows::new(&design, &pred, false);
                let cost = Cost::new(&design, &pred, &rows);
                let nu = design.sys.n_inputs();
                let implicit = DualStorage::Implicit { slots: 4 };
                let DualHessian::Implicit { l, starts, .. } =
                    structured::dual(&cost, &rows, nu, implicit).unwrap().dmat
                else {
                    panic!("{name} N = {n}: not implicit");
                };
                let source = structured::FactorColumns::new(l, Arc::new(rows.g.clone()), starts);
                let r = m / 2;
                let mut coef = vec![0.0; r];
                let mut want = vec![0.0; r];
                for k in 0..7 {
                    let p = (k * 37 + n) % r;
                    coef[p] = 1.0 + k as Real * 0.25 - if k % 2 == 0 { 2.0 } else { 0.0 };
                    st.dual_column(2 * p, &mut a);
                    for (w, pair) in want.iter_mut().zip(a.chunks_exact(2)) {
                        *w += coef[p] * pair[0];
                    }
                }
                let (mut work, mut got) = (vec![0.0; source.work_len()], vec![0.0; r]);
                assert!(source.combine(&coef, &mut work, &mut got));
                let comb = rel(&got, &want);
                println!("{name} N = {n}: seven columns combined {comb:.1e}");
                assert!(comb <= 1e-12, "{name} N = {n}: combined {comb:e}");
            }
        }
    }

    /// The path switches at [`STRUCTURED_MIN_HORIZON`]; the golden runs' horizon (12) is
    /// exact.
    #[test]
    fn the_structured_path_starts_at_its_horizon() {
        assert_eq!(Condensing::of(&fig5(12)), Condensing::Exact);
        assert_eq!(
            Condensing::of(&fig5(STRUCTURED_MIN_HORIZON - 1)),
            Condensing::Exact
        );
        assert_eq!(
            Condensing::of(&fig5(STRUCTURED_MIN_HORIZON)),
            Condensing::Structured
        );
    }

    proptest! {
        /// `d0 + A p + B q` formed on the distinct rows up to sign and expanded equals the
        /// full products (one `y += A x` each, as the step formed it before) bit for bit,
        /// on matrices whose rows are copies and negations of a few rows.
        #[test]
        fn folded_rows_give_the_full_product_bit_for_bit(
            base in prop::collection::vec(-1e3..1e3f64, 5 * 9),
            pick in prop::collection::vec((0..5usize, any::<bool>()), 1..40),
            p in prop::collection::vec(-10.0..10.0f64, 6),
            q in prop::collection::vec(-10.0..10.0f64, 3),
            d0 in prop::collection::vec(-1e3..1e3f64, 40),
        ) {
            let m = pick.len();
            let row = |i: usize, c: usize| {
                let (r, neg) = pick[i];
                if neg { -base[r * 9 + c] } else { base[r * 9 + c] }
            };
            let a = DMatrix::from_fn(m, 6, row);
            let b = DMatrix::from_fn(m, 3, |i, c| row(i, 6 + c));
            let d0 = &d0[..m];
            for cols in [vec![], vec![0, 2]] {
                let qs: Vec<Real> = cols.iter().map(|&c| q[c]).collect();
                let rows = SignedRows::of_rows(&a, &b, &cols);
                prop_assert!(rows.distinct.len() <= 5);
                for kernel in [Kernel::Portable, Kernel::detect()] {
                    let mut want = d0.to_vec();
                    kernel.matvec_add(a.as_slice(), &p, &mut want);
                    let bq = colmajor_columns(&b, &cols);
                    if !cols.is_empty() {
                        kernel.matvec_add(&bq, &qs, &mut want);
                    }
                    let ad = a.select_rows(&rows.distinct);
                    let bd = colmajor_columns(&b.select_rows(&rows.distinct), &cols);
                    let r = rows.distinct.len();
                    let (mut t, mut tq) = (vec![-0.0; r], vec![-0.0; r]);
                    kernel.matvec_add(ad.as_slice(), &p, &mut t);
                    let tq = (!cols.is_empty()).then(|| {
                        kernel.matvec_add(&bd, &qs, &mut tq);
                        &tq[..]
                    });
                    let mut got = vec![0.0; m];
                    rows.expand(d0, &t, tq, &mut got);
                    let bits = |v: &[Real]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    prop_assert_eq!(bits(&got), bits(&want), "{:?}", kernel);
                }
            }
        }
    }
}
