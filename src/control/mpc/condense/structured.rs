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
//! The linear terms use the adjoint recursion: for `d >= 2`, `Yc(d) = C_y Gamma_{d-2}` with
//! `C_y = [A_cl; -K A_cl; K - K A_cl]`, so with `Z_k = W L_k` (`L_k` the signals' parts in
//! `[p; q]`), `lambda_{N+1} = Q_N e_N`, `lambda_m = C_y' Z_m + A_cl' lambda_{m+1}`:
//!
//! ```text
//! [F Fq]_j = 2 (Yc(0)' Z_j + Yc(1)' Z_{j+1} + B' lambda_{j+2})
//! ```
//!
//! These round differently from the exact path's sums (not bit for bit), which is why they
//! are used only from [`super::STRUCTURED_MIN_HORIZON`] on, where the golden runs never go;
//! `condense`'s tests hold the two paths together.

use super::super::builder::Design;
use super::{ConstraintRows, Cost};
use crate::Real;
use nalgebra::DMatrix;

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

/// `sv_k` and `uv_k` (`k = 0..=N`, `uv` to `N - 1`) by block copies of `Gamma` and
/// `-K Gamma`: `sv_k[:, j] = Gamma_{k-1-j}`, `uv_k[:, j] = -K Gamma_{k-1-j}` (`j < k`), `I`
/// (`j = k`).
pub(super) fn prediction_blocks(
    design: &Design,
    k: &DMatrix<Real>,
    gamma: &[DMatrix<Real>],
) -> (Vec<DMatrix<Real>>, Vec<DMatrix<Real>>) {
    let (nx, nu, n) = (design.sys.n_states(), design.sys.n_inputs(), design.horizon);
    let nv = nu * n;
    let kg: Vec<DMatrix<Real>> = gamma.iter().map(|g| -k * g).collect();
    let mut sv = Vec::with_capacity(n + 1);
    let mut uv = Vec::with_capacity(n);
    for step in 0..=n {
        let mut s = DMatrix::zeros(nx, nv);
        for j in 0..step {
            s.view_mut((0, j * nu), (nx, nu))
                .copy_from(&gamma[step - 1 - j]);
        }
        sv.push(s);
        if step < n {
            let mut u = DMatrix::zeros(nu, nv);
            for j in 0..step {
                u.view_mut((0, j * nu), (nu, nu))
                    .copy_from(&kg[step - 1 - j]);
            }
            u.view_mut((0, step * nu), (nu, nu)).fill_with_identity();
            uv.push(u);
        }
    }
    (sv, uv)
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
    let wy: Vec<DMatrix<Real>> = yc.iter().map(|y| &w * y).collect();
    // The terminal term of every block at once: `Gt' Q_N Gt`, `Gt = [Gamma_{N-1} .. Gamma_0]`.
    let mut gt = DMatrix::zeros(nx, nv);
    for j in 0..n {
        gt.view_mut((0, j * nu), (nx, nu))
            .copy_from(&gamma[n - 1 - j]);
    }
    let terminal = gt.transpose() * (&design.qn * &gt);

    // The Hessian, block by block (column-major blocks: dots of contiguous columns).
    let mut h = DMatrix::zeros(nz, nz);
    let dot = |a: &[Real], b: &[Real]| a.iter().zip(b).map(|(x, y)| x * y).sum::<Real>();
    let mut t_run = vec![0.0; nu * nu];
    for delta in 0..n {
        t_run.fill(0.0);
        for len in 1..=n - delta {
            let (ya, wb) = (&yc[len - 1 + delta], &wy[len - 1]);
            for a in 0..nu {
                for b in 0..nu {
                    t_run[a * nu + b] += dot(
                        &ya.as_slice()[a * ny..(a + 1) * ny],
                        &wb.as_slice()[b * ny..(b + 1) * ny],
                    );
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
    let mut c = DMatrix::zeros(npq, npq);
    let mut z = Vec::with_capacity(n);
    for step in 0..n {
        let mut l = DMatrix::zeros(ny, npq);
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
        let zk = &w * &l;
        c += l.transpose() * &zk;
        z.push(zk);
    }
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
            next += &cy_t * &z[m];
        }
        lambda[m] = next;
    }
    let mut fall = DMatrix::zeros(nz, npq);
    for j in 0..n {
        let mut fj = yc[0].transpose() * &z[j] + &b_t * &lambda[j + 2];
        if j + 1 < n {
            fj += yc[1].transpose() * &z[j + 1];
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

/// The dual on the structured path: with `J` the reversal of `z`, `J H J = L L'` (so
/// `H = U U'`, `U = J L J` upper triangular), `W = L^-1 J G_d'` for the distinct rows `G_d`
/// of `G` up to sign. A row of `G` at predicted step `k` is zero past `v_k`, so its column of
/// `J G_d'` is zero before `nz - s` (`s` its support) and so is its column of `W`: the solves
/// start there. Then `D_d = G_d H^-1 G_d' = W' W` on the distinct rows (one triangle, by
/// blocks over their common support), `H^-1 G_d' = J L'^-1 W`, both expanded by sign.
pub(super) fn dual(cost: &Cost, rows: &ConstraintRows) -> Result<super::Dual, super::MpcError> {
    let h = &cost.h;
    let nz = h.nrows();
    let g = &rows.g;
    let m = g.nrows();
    let nv = nz - rows.slacks.len();
    let rev = |i: usize| nz - 1 - i;
    let hr = DMatrix::from_fn(nz, nz, |i, j| h[(rev(i), rev(j))]);
    let factor = Factor::new(hr).ok_or(super::MpcError::Hessian)?;
    let dr = super::DistinctRows::new(g);
    let r = dr.distinct.len();
    // Where each distinct row's reversed column starts (`nz - support`), columns sorted by it.
    let start_of = |i: usize| {
        let row = g.row(dr.distinct[i]);
        let support = (0..nz).rev().find(|&c| row[c] != 0.0).map_or(0, |c| c + 1);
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
    let mut w = DMatrix::from_fn(nz, r, |t, c| g[(dr.distinct[order[c]], rev(t))]);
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
    // D_d = W' W, block (I, J >= I) over the rows from J's start (I's columns start earlier).
    let wt = w.transpose();
    let mut dd = DMatrix::zeros(r, r);
    let mut i0 = 0;
    while i0 < r {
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
    for i in 0..r {
        for j in 0..i {
            dd[(i, j)] = dd[(j, i)];
        }
    }
    // H^-1 G_d' = J L'^-1 W (reversed rows).
    factor.backward(&mut w);
    let xr = w;
    // H^-1 B for the small right-hand sides.
    let solve = |b: &DMatrix<Real>| -> Result<DMatrix<Real>, super::MpcError> {
        let mut y = DMatrix::from_fn(nz, b.ncols(), |t, c| b[(rev(t), c)]);
        factor.forward(&mut y, 0);
        factor.backward(&mut y);
        Ok(DMatrix::from_fn(nz, b.ncols(), |t, c| y[(rev(t), c)]))
    };
    let hinv_f = solve(&cost.f)?;
    let hinv_fq = solve(&cost.fq)?;
    let hinv_fc = solve(&DMatrix::from_column_slice(nz, 1, cost.fc.as_slice()))?;
    let hinv_fc = nalgebra::DVector::from_column_slice(hinv_fc.as_slice());
    let (rep, sign) = (&dr.rep, &dr.sign);
    // Row i of G is sign_i times distinct row rep_i, whose column of W is pos[rep_i].
    let col: Vec<usize> = rep.iter().map(|&q| pos[q]).collect();
    let mut dmat = Vec::with_capacity(m * m);
    for i in 0..m {
        let di = dd.column(col[i]);
        let si = sign[i];
        dmat.extend(col.iter().zip(sign).map(|(&cj, &sj)| si * sj * di[cj]));
    }
    let mut vl = Vec::with_capacity(nv * m);
    for q in 0..nv {
        let row = xr.row(rev(q));
        vl.extend(col.iter().zip(sign).map(|(&cj, &sj)| -(sj * row[cj])));
    }
    let gd = g.select_rows(&dr.distinct);
    let gd_hinv_f = &gd * &hinv_f;
    let e = DMatrix::from_fn(m, cost.f.ncols(), |i, c| {
        rows.hx[(i, c)] + sign[i] * gd_hinv_f[(rep[i], c)]
    });
    let d0 = &rows.h0 + g * &hinv_fc;
    let eq = &rows.hq + g * &hinv_fq;
    Ok(super::Dual {
        dmat,
        e,
        eq,
        d0,
        vl,
        hinv_f,
        hinv_fq,
        hinv_fc,
    })
}
