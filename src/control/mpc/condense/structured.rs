//! The structured set-up of long horizons: the prediction and the condensed cost from the
//! pre-stabilized impulse response `Gamma_m = A_cl^m B` (`A_cl = A - B K`), in `O(N^2)`
//! small blocks instead of the `O(N^3)` dense sums of the exact path.
//!
//! Every signal the cost weighs is, in `v`, a block Toeplitz map: at stage `k` the block of
//! `v_j` depends on `d = k - j` only,
//!
//! ```text
//! X_k:   Xc(d) = Gamma_{d-1} (d >= 1)          U_k:  Uc(d) = I (d = 0), -K Gamma_{d-1} (d >= 1)
//! dU_k:  Uc(d) - Uc(d-1)                       (all zero for d < 0)
//! ```
//!
//! so with `Yc(t) = [Xc(t); Uc(t); dUc(t)]` and `W = blkdiag(Q, R, S)` the Hessian's block
//! `(i, j)`, `i <= j`, `delta = j - i`, is
//!
//! ```text
//! H_ij = 2 (T_delta(N - j) + Gamma_{N-1-i}' Q_N Gamma_{N-1-j}),
//! T_delta(L) = sum_{t < L} Yc(t + delta)' W Yc(t)     (a running sum over L)
//! ```
//!
//! whose terms are the blocks of one Gram product `Y' W Y`, `Y = [Yc(0) .. Yc(N-1)]`.
//!
//! The linear terms use the adjoint recursion: for `d >= 2`, `Yc(d) = C_y Gamma_{d-2}` with
//! `C_y = [A_cl; -K A_cl; K - K A_cl]`, so with `Z_k = W L_k` (`L_k` the signals' parts in
//! `[p; q]`), `lambda_{N+1} = Q_N e_N`, `lambda_m = C_y' Z_m + A_cl' lambda_{m+1}`:
//!
//! ```text
//! [F Fq]_j = 2 (Yc(0)' Z_j + Yc(1)' Z_{j+1} + B' lambda_{j+2})
//! ```
//!
//! The dual ([`dual`]) factors the reversed Hessian once; the solver gets the distinct block
//! of `D` directly when the rows come in sign pairs, `U_0`'s multiplier map comes from the
//! factor's trailing block, and the plan is solved with the factor when it is asked for
//! ([`PlanSolve`]), so neither the dense `D` nor `H^-1 G'` is formed.
//!
//! These round differently from the exact path's sums (not bit for bit), which is why they
//! are used only from [`super::STRUCTURED_MIN_HORIZON`] on, where the golden runs never go;
//! `condense`'s tests hold the two paths together.

use super::super::builder::{Design, DualStorage};
use super::{ConstraintRows, Cost};
use crate::qp::DualColumns;
use crate::Real;
use nalgebra::DMatrix;
use std::sync::Arc;

/// `Gamma_m = A_cl^m B`, `m = 0..n`.
pub(super) fn impulse(design: &Design, k: &DMatrix<Real>) -> Vec<DMatrix<Real>> {
    let sys = &design.sys;
    let acl = &sys.a - &sys.b * k;
    let mut out = Vec::with_capacity(design.horizon);
    let mut g = sys.b.clone();
    for _ in 0..design.horizon {
        let next = &acl * &g;
        out.push(g);
        g = next;
    }
    out
}

/// The condensed cost of `design` by the structure (see the module documentation).
pub(super) fn cost(
    design: &Design,
    pred: &super::Prediction,
    gamma: &[DMatrix<Real>],
    rows: &ConstraintRows,
) -> Cost {
    let sys = &design.sys;
    let (nx, nu, n) = (sys.n_states(), sys.n_inputs(), design.horizon);
    let (np, nq, nv) = (2 * nx, 2 * nu, nu * n);
    let npq = np + nq;
    let nz = nv + rows.slacks.len();
    let k = &pred.k;
    let rate = design.rate_weight.as_ref();
    // Stacked signals: X (nx), U (nu), dU (nu, with a rate weight).
    let ny = nx + nu + if rate.is_some() { nu } else { 0 };
    let mut w = DMatrix::zeros(ny, ny);
    w.view_mut((0, 0), (nx, nx)).copy_from(&design.q);
    w.view_mut((nx, nx), (nu, nu)).copy_from(&design.r);
    if let Some(s) = rate {
        w.view_mut((nx + nu, nx + nu), (nu, nu)).copy_from(s);
    }
    // Yc(t), t = 0..N-1 (`Uc(t - 1)` at t = 0 is zero).
    let uc = |t: usize| -> DMatrix<Real> {
        if t == 0 {
            DMatrix::identity(nu, nu)
        } else {
            -k * &gamma[t - 1]
        }
    };
    let mut yc = Vec::with_capacity(n);
    let mut u_prev = DMatrix::zeros(nu, nu);
    for t in 0..n {
        let mut y = DMatrix::zeros(ny, nu);
        if t >= 1 {
            y.view_mut((0, 0), (nx, nu)).copy_from(&gamma[t - 1]);
        }
        let u = uc(t);
        y.view_mut((nx, 0), (nu, nu)).copy_from(&u);
        if rate.is_some() {
            y.view_mut((nx + nu, 0), (nu, nu))
                .copy_from(&(&u - &u_prev));
        }
        u_prev = u;
        yc.push(y);
    }
    // The Gram matrix of the stacked signals, `M = Y' W Y` with `Y = [Yc(0) .. Yc(N-1)]`:
    // its block `(a, b)` is `Yc(a)' W Yc(b)`, every term of the running sums in one product.
    let mut ymat = DMatrix::zeros(ny, nv);
    for (t, y) in yc.iter().enumerate() {
        ymat.columns_mut(t * nu, nu).copy_from(y);
    }
    let gram = ymat.transpose() * (&w * &ymat);
    // The terminal term of every block at once: `Gt' Q_N Gt`, `Gt = [Gamma_{N-1} .. Gamma_0]`.
    let mut gt = DMatrix::zeros(nx, nv);
    for j in 0..n {
        gt.view_mut((0, j * nu), (nx, nu))
            .copy_from(&gamma[n - 1 - j]);
    }
    let terminal = gt.transpose() * (&design.qn * &gt);

    // The Hessian, block by block: `T_delta(len) = sum_{t < len} M(t + delta, t)`.
    let mut h = DMatrix::zeros(nz, nz);
    let mut t_run = vec![0.0; nu * nu];
    for delta in 0..n {
        t_run.fill(0.0);
        for len in 1..=n - delta {
            let (ta, tb) = ((len - 1 + delta) * nu, (len - 1) * nu);
            for b in 0..nu {
                let col = &gram.as_slice()[(tb + b) * nv + ta..(tb + b) * nv + ta + nu];
                for (a, &g) in col.iter().enumerate() {
                    t_run[a * nu + b] += g;
                }
            }
            let j = n - len;
            let i = j - delta;
            for a in 0..nu {
                for b in 0..nu {
                    let (ia, jb) = (i * nu + a, j * nu + b);
                    let v = 2.0 * (t_run[a * nu + b] + terminal[(ia, jb)]);
                    h[(ia, jb)] = v;
                    h[(jb, ia)] = v;
                }
            }
        }
    }

    // The signals' parts in [p; q]: L_k (the state part of L_0 left out: X_0 is not
    // weighed), Z_k = W L_k.
    let ek = |step: usize| -> DMatrix<Real> {
        let mut e = DMatrix::zeros(nx, npq);
        e.view_mut((0, 0), (nx, np))
            .copy_from(&(&pred.sx[step] - &pred.ref_sel));
        e
    };
    // Every L_k stacked (block row k of `lt`), so that `Z_k = W L_k` for all k is one product
    // (the memory of `lt` read as the `ny x (N npq)` matrix of all columns of all L_k) and
    // the constant `sum_k L_k' W L_k` another.
    let mut lt = DMatrix::zeros(ny * n, npq);
    for step in 0..n {
        let mut l = lt.view_mut((step * ny, 0), (ny, npq));
        if step >= 1 {
            l.view_mut((0, 0), (nx, npq)).copy_from(&ek(step));
        }
        l.view_mut((nx, 0), (nu, np)).copy_from(&pred.ux[step]);
        for i in 0..nu {
            l[(nx + i, np + i)] = -1.0;
        }
        if rate.is_some() {
            if step == 0 {
                l.view_mut((nx + nu, 0), (nu, np)).copy_from(&pred.ux[0]);
                for i in 0..nu {
                    l[(nx + nu + i, np + nu + i)] = -1.0;
                }
            } else {
                l.view_mut((nx + nu, 0), (nu, np))
                    .copy_from(&(&pred.ux[step] - &pred.ux[step - 1]));
            }
        }
    }
    let wide = DMatrix::from_column_slice(ny, n * npq, lt.as_slice());
    let zt = DMatrix::from_column_slice(ny * n, npq, (&w * &wide).as_slice());
    let z = |step: usize| zt.view((step * ny, 0), (ny, npq));
    let mut c = lt.transpose() * &zt;
    let en = ek(n);
    let qn_en = &design.qn * &en;
    c += en.transpose() * &qn_en;

    // The adjoint recursion for [F Fq].
    let acl = &sys.a - &sys.b * k;
    let mut cy = DMatrix::zeros(ny, nx);
    cy.view_mut((0, 0), (nx, nx)).copy_from(&acl);
    let k_acl = k * &acl;
    cy.view_mut((nx, 0), (nu, nx)).copy_from(&(-&k_acl));
    if rate.is_some() {
        cy.view_mut((nx + nu, 0), (nu, nx)).copy_from(&(k - &k_acl));
    }
    let (acl_t, cy_t, b_t) = (acl.transpose(), cy.transpose(), sys.b.transpose());
    // lambda_m for m = 2..=N+1 (index m).
    let mut lambda = vec![DMatrix::zeros(nx, npq); n + 2];
    lambda[n + 1] = qn_en;
    for m in (2..=n).rev() {
        let mut next = &acl_t * &lambda[m + 1];
        if m < n {
            next += &cy_t * z(m);
        }
        lambda[m] = next;
    }
    let mut fall = DMatrix::zeros(nz, npq);
    for j in 0..n {
        let mut fj = yc[0].transpose() * z(j) + &b_t * &lambda[j + 2];
        if j + 1 < n {
            fj += yc[1].transpose() * z(j + 1);
        }
        fall.view_mut((j * nu, 0), (nu, npq)).copy_from(&(fj * 2.0));
    }
    let f = fall.columns(0, np).into_owned();
    let fq = fall.columns(np, nq).into_owned();
    let mut fc = nalgebra::DVector::zeros(nz);
    for (i, &(w, rho)) in rows.slacks.iter().enumerate() {
        h[(nv + i, nv + i)] = 2.0 * rho;
        fc[nv + i] = w;
    }
    Cost { h, f, fq, fc, c }
}

/// Rows of one block of the factor and its solves, and columns of one block of `W' W`.
const NB: usize = 64;

/// A blocked Cholesky factor `H = L L'` (blocks of [`NB`] rows from 0) with the inverses of
/// its diagonal blocks, so that its factorization and triangular solves are matrix
/// products (matrixmultiply) apart from the small diagonal blocks.
struct Factor {
    l: DMatrix<Real>,
    lt: DMatrix<Real>,
    /// `L_kk^-1` and its transpose for each diagonal block `k`.
    inv: Vec<DMatrix<Real>>,
    invt: Vec<DMatrix<Real>>,
}

impl Factor {
    /// Right-looking blocked Cholesky: per block column `L_11 = chol(A_11)`,
    /// `L_21 = A_21 L_11'^-1`, `A_22 -= L_21 L_21'`. `None` unless `h` is positive definite.
    fn new(mut a: DMatrix<Real>) -> Option<Self> {
        let n = a.nrows();
        let mut l = DMatrix::zeros(n, n);
        let (mut inv, mut invt) = (vec![], vec![]);
        let mut k0 = 0;
        while k0 < n {
            let kb = NB.min(n - k0);
            let l11 = a
                .view((k0, k0), (kb, kb))
                .into_owned()
                .cholesky()?
                .l_dirty()
                .lower_triangle();
            let mut i11 = DMatrix::identity(kb, kb);
            if !l11.solve_lower_triangular_mut(&mut i11) {
                return None;
            }
            l.view_mut((k0, k0), (kb, kb)).copy_from(&l11);
            let rest = n - k0 - kb;
            if rest > 0 {
                let i11t = i11.transpose();
                let mut l21 = DMatrix::zeros(rest, kb);
                l21.gemm(1.0, &a.view((k0 + kb, k0), (rest, kb)), &i11t, 0.0);
                let l21t = l21.transpose();
                a.view_mut((k0 + kb, k0 + kb), (rest, rest))
                    .gemm(-1.0, &l21, &l21t, 1.0);
                l.view_mut((k0 + kb, k0), (rest, kb)).copy_from(&l21);
                invt.push(i11t);
            } else {
                invt.push(i11.transpose());
            }
            inv.push(i11);
            k0 += kb;
        }
        if !l.iter().all(|v| v.is_finite()) {
            return None;
        }
        let lt = l.transpose();
        Some(Factor { l, lt, inv, invt })
    }

    /// `x[start.., :] <- L[start.., start..]^-1 x[start.., :]`, the rows of `x` before
    /// `start` being zero: block by block, the update as one product, the diagonal block by
    /// its inverse (a trailing block of a triangular inverse is the inverse of the trailing
    /// block).
    fn forward(&self, x: &mut DMatrix<Real>, start: usize) {
        let (n, c) = (self.l.nrows(), x.ncols());
        let mut r0 = start;
        while r0 < n {
            let k = r0 / NB;
            let r1 = ((k + 1) * NB).min(n);
            let nb = r1 - r0;
            if r0 > start {
                let (done, mut cur) = x.rows_range_pair_mut(start..r0, r0..r1);
                cur.gemm(
                    -1.0,
                    &self.l.view((r0, start), (nb, r0 - start)),
                    &done,
                    1.0,
                );
            }
            let off = r0 - k * NB;
            let mut y = DMatrix::zeros(nb, c);
            y.gemm(
                1.0,
                &self.inv[k].view((off, off), (nb, nb)),
                &x.rows(r0, nb),
                0.0,
            );
            x.rows_mut(r0, nb).copy_from(&y);
            r0 = r1;
        }
    }

    /// `x <- L'^-1 x`, block by block from the bottom.
    fn backward(&self, x: &mut DMatrix<Real>) {
        let (n, c) = (self.l.nrows(), x.ncols());
        let blocks = self.inv.len();
        for k in (0..blocks).rev() {
            let r0 = k * NB;
            let r1 = ((k + 1) * NB).min(n);
            let nb = r1 - r0;
            if r1 < n {
                let (mut cur, done) = x.rows_range_pair_mut(r0..r1, r1..n);
                cur.gemm(-1.0, &self.lt.view((r0, r1), (nb, n - r1)), &done, 1.0);
            }
            let mut y = DMatrix::zeros(nb, c);
            y.gemm(1.0, &self.invt[k], &x.rows(r0, nb), 0.0);
            x.rows_mut(r0, nb).copy_from(&y);
        }
    }
}

/// `-H^-1 G' lambda` of the plan from the factor `J H J = L L'` of the reversed Hessian:
/// `G' lambda` over the nonzero multipliers, then a forward and a back substitution
/// (`O(nz^2)` per plan, as the dense `nv x m` product it replaces, without storing it).
#[derive(Debug, Clone)]
pub(in crate::control::mpc) struct PlanSolve {
    /// `L`, column-major `nz x nz` (its strict upper triangle zero; shared with an implicit
    /// dual Hessian's [`FactorColumns`]).
    l: Arc<DMatrix<Real>>,
    /// The right-hand side and solution in reversed order (`nz`).
    work: Vec<Real>,
}

impl PlanSolve {
    /// `v[q] += (-H^-1 G' lambda)[q]` for the rows `q` of `v` (`G` is `m x nz`).
    pub fn add(&mut self, g: &DMatrix<Real>, lambda: &[Real], v: &mut [Real]) {
        let nz = self.l.nrows();
        let (gs, m) = (g.as_slice(), g.nrows());
        let x = &mut self.work;
        // x = J G' lambda.
        x.fill(0.0);
        for (j, &lj) in lambda.iter().enumerate() {
            if lj != 0.0 {
                for (t, xt) in x.iter_mut().enumerate() {
                    *xt += lj * gs[(nz - 1 - t) * m + j];
                }
            }
        }
        let l = self.l.as_slice();
        // L y = x (by columns), then L' x = y (dots down the columns).
        let first = x.iter().position(|&v| v != 0.0).unwrap_or(nz);
        substitute(l, nz, first, x);
        for (q, vq) in v.iter_mut().enumerate() {
            *vq -= x[nz - 1 - q];
        }
    }

    /// `-H^-1 G'` on the rows of `v` (`nv x m` row-major), column by column (for tests).
    #[cfg(test)]
    pub fn dense(&self, g: &DMatrix<Real>, nv: usize) -> Vec<Real> {
        let m = g.nrows();
        let mut solve = self.clone();
        let mut out = vec![0.0; nv * m];
        let mut lambda = vec![0.0; m];
        let mut v = vec![0.0; nv];
        for j in 0..m {
            lambda[j] = 1.0;
            v.fill(0.0);
            solve.add(g, &lambda, &mut v);
            lambda[j] = 0.0;
            for q in 0..nv {
                out[q * m + j] = v[q];
            }
        }
        out
    }
}

/// The columns of the distinct block `B` of a paired `D = G H^-1 G'` on demand
/// ([`DualColumns`]): `B e_j = G_e H^-1 g_{2j}` (`G_e` the rows `2i` of `G`) by a forward and
/// a back substitution with the factor `J H J = L L'` the plan keeps (the reversed row
/// `J g_{2j}` is zero before its start: the forward solve begins there), then one pass down
/// the columns of `G`, each over the pairs whose rows reach it (a row at predicted step `k`
/// is zero past `v_k`: about half of `G`). `O(nz^2 + m nz)` flops, `nz` doubles of work,
/// `O(m + nz)` indices of its own: `L` and `G` are shared with the plan and the oracles.
#[derive(Debug)]
pub(in crate::control::mpc) struct FactorColumns {
    l: Arc<DMatrix<Real>>,
    /// `G`, `m x nz` column-major.
    g: Arc<DMatrix<Real>>,
    /// Where the reversed row `J g_{2j}` starts being nonzero.
    starts: Vec<usize>,
    /// The pairs by their support `nz - start`, longest first, and for each column `q` of
    /// `G` how many of them reach it (support above `q`).
    by_support: Vec<u32>,
    reach: Vec<u32>,
}

/// `x <- L^-T L^-1 x` in place (`L` lower triangular `nz x nz`, stored by columns in `l`),
/// the forward substitution from row `first` on (the rows of `x` before it are zero).
fn substitute(l: &[Real], nz: usize, first: usize, x: &mut [Real]) {
    for t in first..nz {
        let col = &l[t * nz..(t + 1) * nz];
        let yt = x[t] / col[t];
        x[t] = yt;
        for (xk, &lk) in x[t + 1..].iter_mut().zip(&col[t + 1..]) {
            *xk -= lk * yt;
        }
    }
    for t in (0..nz).rev() {
        let col = &l[t * nz..(t + 1) * nz];
        let s = crate::qp::dot(&col[t + 1..], &x[t + 1..]);
        x[t] = (x[t] - s) / col[t];
    }
}

impl FactorColumns {
    /// The source of the factor `l`, the rows `g` and the starts of the pairs' reversed rows.
    pub fn new(l: Arc<DMatrix<Real>>, g: Arc<DMatrix<Real>>, starts: Vec<usize>) -> Self {
        assert_eq!(g.nrows(), 2 * starts.len(), "G must have two rows per pair");
        assert_eq!(g.ncols(), l.nrows(), "G and L must share nz");
        let nz = l.nrows();
        let mut by_support: Vec<u32> = (0..starts.len() as u32).collect();
        by_support.sort_by_key(|&i| starts[i as usize]);
        let reach = (0..nz)
            .map(|q| starts.iter().filter(|&&s| nz - s > q).count() as u32)
            .collect();
        FactorColumns {
            l,
            g,
            starts,
            by_support,
            reach,
        }
    }
}

impl DualColumns for FactorColumns {
    fn size(&self) -> usize {
        self.starts.len()
    }

    fn work_len(&self) -> usize {
        self.l.nrows()
    }

    fn column(&self, j: usize, work: &mut [Real], out: &mut [Real]) {
        let (l, g) = (self.l.as_slice(), self.g.as_slice());
        let (nz, m) = (self.l.nrows(), self.g.nrows());
        let x = &mut work[..nz];
        // x = J g_{2j}, then L y = x (by columns from the start), then L' x = y.
        for (t, xt) in x.iter_mut().enumerate() {
            *xt = g[(nz - 1 - t) * m + 2 * j];
        }
        substitute(l, nz, self.starts[j], x);
        self.rows_times(x, out);
    }

    fn combine(&self, c: &[Real], work: &mut [Real], out: &mut [Real]) -> bool {
        let (l, g) = (self.l.as_slice(), self.g.as_slice());
        let (nz, m) = (self.l.nrows(), self.g.nrows());
        let x = &mut work[..nz];
        // x = J G_e' c down the columns of G (over the pairs that reach each), then the two
        // substitutions from the first nonzero.
        for (q, xq) in x.iter_mut().rev().enumerate() {
            let col = &g[q * m..(q + 1) * m];
            let mut s = 0.0;
            for &i in &self.by_support[..self.reach[q] as usize] {
                let i = i as usize;
                s += c[i] * col[2 * i];
            }
            *xq = s;
        }
        let first = x.iter().position(|&v| v != 0.0).unwrap_or(nz);
        substitute(l, nz, first, x);
        self.rows_times(x, out);
        true
    }
}

impl FactorColumns {
    /// `out_i = g_{2i} . h` with `h_q = x_{nz-1-q}`, down the columns of `G` over the pairs
    /// that reach column `q` (the others' entries there are zero).
    fn rows_times(&self, x: &[Real], out: &mut [Real]) {
        let g = self.g.as_slice();
        let (nz, m) = (self.l.nrows(), self.g.nrows());
        out.fill(0.0);
        for q in 0..nz {
            let hq = x[nz - 1 - q];
            if hq != 0.0 {
                let col = &g[q * m..(q + 1) * m];
                for &i in &self.by_support[..self.reach[q] as usize] {
                    let i = i as usize;
                    out[i] += col[2 * i] * hq;
                }
            }
        }
    }
}

/// The dual on the structured path: with `J` the reversal of `z`, `J H J = L L'` (so
/// `H = U U'`, `U = J L J` upper triangular), `W = L^-1 J G_d'` for the distinct rows `G_d`
/// of `G` up to sign. A row of `G` at predicted step `k` is zero past `v_k`, so its column of
/// `J G_d'` is zero before `nz - s` (`s` its support) and so is its column of `W`: the solves
/// start there. Then `D_d = G_d H^-1 G_d' = W' W` on the distinct rows (one triangle, by
/// blocks over their common support), handed to the solver as the distinct block of sign
/// pairs when the rows of `G` come in pairs `g, -g` (else expanded by sign). Of
/// `H^-1 G_d' = J L'^-1 W` only the first `nu` rows are formed (those of `U_0`: the last
/// `nu` of the back substitution, which needs only the trailing `nu x nu` block of `L`);
/// the plan solves with `L` when it is asked for ([`PlanSolve`]).
///
/// With an implicit storage ([`DualStorage`]) `W' W` is not formed: only its diagonal (the
/// squared column norms of `W`), and the solver forms the columns from the factor
/// ([`FactorColumns`]).
pub(super) fn dual(
    cost: &Cost,
    rows: &ConstraintRows,
    nu: usize,
    storage: DualStorage,
) -> Result<super::Dual, super::MpcError> {
    let h = &cost.h;
    let nz = h.nrows();
    let g = &rows.g;
    let m = g.nrows();
    let rev = |i: usize| nz - 1 - i;
    // `J H J` (column-major, `(i, j) -> (nz-1-i, nz-1-j)`) is `H`'s entries in reverse order.
    let mut hr = DMatrix::zeros(nz, nz);
    for (a, &b) in hr.as_mut_slice().iter_mut().zip(h.as_slice().iter().rev()) {
        *a = b;
    }
    let factor = Factor::new(hr).ok_or(super::MpcError::Hessian)?;
    let g_row = |i: usize| &rows.g_rows[i * nz..(i + 1) * nz];
    let dr = super::DistinctRows::new(&rows.g_rows, nz);
    let r = dr.distinct.len();
    // Where each distinct row's reversed column starts (`nz - support`), columns sorted by it.
    let start_of = |i: usize| {
        let row = g_row(dr.distinct[i]);
        let support = row.iter().rposition(|&v| v != 0.0).map_or(0, |c| c + 1);
        nz - support
    };
    let starts: Vec<usize> = (0..r).map(start_of).collect();
    let mut order: Vec<usize> = (0..r).collect();
    order.sort_by_key(|&i| starts[i]);
    // pos[i]: the column of distinct row i in W.
    let mut pos = vec![0; r];
    for (c, &i) in order.iter().enumerate() {
        pos[i] = c;
    }
    // Column c of W starts as the reversed row `distinct[order[c]]` of G.
    let mut w = DMatrix::zeros(nz, r);
    for (c, wc) in w.as_mut_slice().chunks_exact_mut(nz).enumerate() {
        for (a, &b) in wc.iter_mut().zip(g_row(dr.distinct[order[c]]).iter().rev()) {
            *a = b;
        }
    }
    // Forward solves by blocks of columns, each from its first column's start.
    let mut c0 = 0;
    while c0 < r {
        let cb = NB.min(r - c0);
        let s0 = starts[order[c0]];
        let mut block = w.columns(c0, cb).into_owned();
        factor.forward(&mut block, s0);
        w.columns_mut(c0, cb).copy_from(&block);
        c0 += cb;
    }
    let (rep, sign) = (&dr.rep, &dr.sign);
    // Row i of G is sign_i times distinct row rep_i, whose column of W is pos[rep_i].
    let col: Vec<usize> = rep.iter().map(|&q| pos[q]).collect();
    let paired = m % 2 == 0
        && (0..m / 2).all(|i| col[2 * i] == col[2 * i + 1] && sign[2 * i] == -sign[2 * i + 1]);
    let slots = match storage {
        DualStorage::Stored => None,
        DualStorage::Implicit { slots } => {
            if !paired {
                return Err(super::MpcError::Invalid {
                    key: "dual_hessian".into(),
                    value: format!("{storage:?}"),
                    allowed: "the implicit dual Hessian needs every bound two-sided and no \
                              quadratic slack weight (rows in sign pairs); use Stored"
                        .into(),
                });
            }
            Some(slots)
        }
    };
    // D_d = W' W, block (I, J >= I) over the rows from J's start (I's columns start earlier);
    // only the upper triangle of `dd` is formed and read.
    let wt = w.transpose();
    let mut dd = DMatrix::zeros(if slots.is_some() { 0 } else { r }, r);
    let mut i0 = 0;
    while slots.is_none() && i0 < r {
        let ib = NB.min(r - i0);
        let mut j0 = i0;
        while j0 < r {
            let jb = NB.min(r - j0);
            let s = starts[order[j0]];
            let mut blk = dd.view_mut((i0, j0), (ib, jb));
            blk.gemm(
                1.0,
                &wt.view((i0, s), (ib, nz - s)),
                &w.view((s, j0), (nz - s, jb)),
                0.0,
            );
            j0 += jb;
        }
        i0 += ib;
    }
    let upper = |a: usize, b: usize| if a <= b { dd[(a, b)] } else { dd[(b, a)] };
    // The first `nu` rows of `H^-1 G_d'`: rows `nz - nu..` of `L'^-1 W`, by the back
    // substitution on the trailing block (`tail` row `t - (nz - nu)`).
    let t0 = nz - nu;
    let l = &factor.l;
    let mut tail = DMatrix::zeros(nu, r);
    for c in 0..r {
        for t in (t0..nz).rev() {
            let mut s = w[(t, c)];
            for k in t + 1..nz {
                s -= l[(k, t)] * tail[(k - t0, c)];
            }
            tail[(t - t0, c)] = s / l[(t, t)];
        }
    }
    // H^-1 B for the small right-hand sides.
    let solve = |b: &DMatrix<Real>| -> DMatrix<Real> {
        let mut y = DMatrix::from_fn(nz, b.ncols(), |t, c| b[(rev(t), c)]);
        factor.forward(&mut y, 0);
        factor.backward(&mut y);
        DMatrix::from_fn(nz, b.ncols(), |t, c| y[(rev(t), c)])
    };
    let hinv_f = solve(&cost.f);
    let hinv_fq = solve(&cost.fq);
    let hinv_fc = solve(&DMatrix::from_column_slice(nz, 1, cost.fc.as_slice()));
    let hinv_fc = nalgebra::DVector::from_column_slice(hinv_fc.as_slice());
    let factor_l = Arc::new(factor.l);
    let dmat = if let Some(slots) = slots {
        let half = m / 2;
        super::DualHessian::Implicit {
            l: factor_l.clone(),
            starts: (0..half).map(|i| starts[rep[2 * i]]).collect(),
            diag: (0..half)
                .map(|i| w.column(col[2 * i]).norm_squared())
                .collect(),
            slots,
        }
    } else if paired {
        let half = m / 2;
        let mut b = Vec::with_capacity(half * half);
        for i in 0..half {
            let (ci, si) = (col[2 * i], sign[2 * i]);
            b.extend((0..half).map(|j| si * sign[2 * j] * upper(ci, col[2 * j])));
        }
        super::DualHessian::Paired(b)
    } else {
        let mut dmat = Vec::with_capacity(m * m);
        for i in 0..m {
            let (ci, si) = (col[i], sign[i]);
            dmat.extend(
                col.iter()
                    .zip(sign)
                    .map(|(&cj, &sj)| si * sj * upper(ci, cj)),
            );
        }
        super::DualHessian::Dense(dmat)
    };
    let mut mu = Vec::with_capacity(nu * m);
    for (&cj, &sj) in col.iter().zip(sign) {
        // Row q of `H^-1 G'` is row `rev(q) = nz - 1 - q` of `L'^-1 W`.
        mu.extend((0..nu).map(|q| -(sj * tail[(nu - 1 - q, cj)])));
    }
    let gd = g.select_rows(&dr.distinct);
    let (gd_hinv_f, gd_hinv_fq) = (&gd * &hinv_f, &gd * &hinv_fq);
    let gd_hinv_fc = &gd * &hinv_fc;
    let e = DMatrix::from_fn(m, cost.f.ncols(), |i, c| {
        rows.hx[(i, c)] + sign[i] * gd_hinv_f[(rep[i], c)]
    });
    let eq = DMatrix::from_fn(m, cost.fq.ncols(), |i, c| {
        rows.hq[(i, c)] + sign[i] * gd_hinv_fq[(rep[i], c)]
    });
    let d0 = nalgebra::DVector::from_fn(m, |i, _| rows.h0[i] + sign[i] * gd_hinv_fc[rep[i]]);
    Ok(super::Dual {
        dmat,
        e,
        eq,
        d0,
        vl: super::PlanMap::Solve(PlanSolve {
            l: factor_l,
            work: vec![0.0; nz],
        }),
        mu,
        hinv_f,
        hinv_fq,
        hinv_fc,
    })
}
