//! The condensing's dense set-up products, each bit for bit what nalgebra computes (the same
//! IEEE multiplications and additions in the same order for every entry, no fused
//! multiply-add), arranged for the cache and vectorized across right-hand sides:
//!
//! * [`cholesky_solve`]: `H^-1 B` from `H = L L'`, as `nalgebra::Cholesky::solve`;
//! * [`add_twice_product`]: `h[..c, ..c] += 2 (a b)` without the temporary product;
//! * [`support_product`]: `A B` skipping the exact zeros of `A`'s rows past their support.
//!
//! An AVX2 path is chosen at run time for the solve; both paths round alike, so the result
//! does not depend on the CPU (tested against nalgebra bit for bit on both).

use crate::Real;
use nalgebra::DMatrix;

/// Right-hand sides solved together (one cache pass over `L` for all of them).
const W: usize = 8;
/// Lanes of one back-substitution pass (its eight partial sums per lane stay in registers).
const HALF: usize = 4;

/// Whether this CPU runs the AVX2 path (std caches the answer).
fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Which path [`cholesky_solve_with`] takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Path {
    Portable,
    Avx2,
}

/// `H^-1 B` for the Cholesky factor `L` of `H` (its lower triangle, diagonal included; the
/// strict upper triangle is not read), bit for bit `nalgebra::Cholesky::solve(B)`: per
/// column of `B` the forward substitution
///
/// ```text
/// y_j = (b_j - L_j0 y_0 - L_j1 y_1 - ... - L_j,j-1 y_j-1) / L_jj
/// ```
///
/// subtracting in order of `i` (what nalgebra's one axpy per column of `L` does to entry
/// `j`), then the back substitution `x_i = (y_i - L[i+1.., i] . x[i+1..]) / L_ii` with
/// nalgebra's dot product (eight partial sums over `k mod 8`, combined as
/// `((((0 + (s0 + s4)) + (s1 + s5)) + (s2 + s6)) + (s3 + s7))`, then the tail in order).
/// [`W`] columns are solved together, row by row, so `L` is read once per block.
pub(super) fn cholesky_solve(l: &DMatrix<Real>, b: &DMatrix<Real>) -> DMatrix<Real> {
    let path = if has_avx2() {
        Path::Avx2
    } else {
        Path::Portable
    };
    cholesky_solve_with(path, l, b)
}

/// [`cholesky_solve`] on a given path (`Avx2` on a CPU without it runs the portable code).
pub(super) fn cholesky_solve_with(
    path: Path,
    l: &DMatrix<Real>,
    b: &DMatrix<Real>,
) -> DMatrix<Real> {
    let n = l.nrows();
    assert_eq!(l.ncols(), n, "L must be square");
    assert_eq!(b.nrows(), n, "B must have as many rows as L");
    let cols = b.ncols();
    let mut out = DMatrix::zeros(n, cols);
    if n == 0 || cols == 0 {
        return out;
    }
    let lc = l.as_slice();
    // Row j of the lower triangle, `L[j, 0..=j]`, contiguous.
    let mut lr = vec![0.0; n * n];
    for i in 0..n {
        for j in i..n {
            lr[j * n + i] = lc[i * n + j];
        }
    }
    let avx2 = path == Path::Avx2 && has_avx2();
    // The block, row-major `n x W` (unused lanes zero: they solve to zero).
    let mut x = vec![0.0; n * W];
    for c0 in (0..cols).step_by(W) {
        let w = W.min(cols - c0);
        for t in 0..W {
            let col = if t < w { Some(b.column(c0 + t)) } else { None };
            for j in 0..n {
                x[j * W + t] = col.as_ref().map_or(0.0, |c| c[j]);
            }
        }
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            // SAFETY: the CPU reported AVX2.
            unsafe { solve_block_avx2(&lr, lc, n, &mut x) };
        } else {
            solve_block(&lr, lc, n, &mut x);
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = avx2;
            solve_block(&lr, lc, n, &mut x);
        }
        for t in 0..w {
            let mut col = out.column_mut(c0 + t);
            for j in 0..n {
                col[j] = x[j * W + t];
            }
        }
    }
    out
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn solve_block_avx2(lr: &[Real], lc: &[Real], n: usize, x: &mut [Real]) {
    solve_block(lr, lc, n, x);
}

#[inline(always)]
fn solve_block(lr: &[Real], lc: &[Real], n: usize, x: &mut [Real]) {
    forward(lr, n, x);
    for h in 0..W / HALF {
        backward(lc, n, x, h * HALF);
    }
}

/// Forward substitution on the block, two rows at a time (row `j + 1` takes its term of
/// `y_j` last, as in the one-row order).
#[inline(always)]
fn forward(lr: &[Real], n: usize, x: &mut [Real]) {
    let mut j = 0;
    while j + 1 < n {
        let (done, rest) = x.split_at_mut(j * W);
        let (r0, r1) = (&lr[j * n..j * n + j], &lr[(j + 1) * n..(j + 1) * n + j]);
        let mut a0: [Real; W] = rest[..W].try_into().unwrap();
        let mut a1: [Real; W] = rest[W..2 * W].try_into().unwrap();
        for ((xi, &l0), &l1) in done.chunks_exact(W).zip(r0).zip(r1) {
            for t in 0..W {
                let c = -xi[t];
                a0[t] = c * l0 + a0[t];
                a1[t] = c * l1 + a1[t];
            }
        }
        let (d0, l10, d1) = (lr[j * n + j], lr[(j + 1) * n + j], lr[(j + 1) * n + j + 1]);
        for t in 0..W {
            let y0 = a0[t] / d0;
            rest[t] = y0;
            rest[W + t] = ((-y0) * l10 + a1[t]) / d1;
        }
        j += 2;
    }
    if j < n {
        let (done, rest) = x.split_at_mut(j * W);
        let mut a0: [Real; W] = rest[..W].try_into().unwrap();
        for (xi, &l0) in done.chunks_exact(W).zip(&lr[j * n..j * n + j]) {
            for t in 0..W {
                a0[t] = (-xi[t]) * l0 + a0[t];
            }
        }
        let d0 = lr[j * n + j];
        for t in 0..W {
            rest[t] = a0[t] / d0;
        }
    }
}

/// Back substitution `L' x = y` on lanes `h..h + HALF` of the block, each lane's dot product
/// in nalgebra's order.
#[inline(always)]
fn backward(lc: &[Real], n: usize, x: &mut [Real], h: usize) {
    for i in (0..n).rev() {
        let col = &lc[i * n + i + 1..(i + 1) * n];
        let (head, tail) = x.split_at_mut((i + 1) * W);
        let len = col.len();
        let full = len / 8 * 8;
        let mut acc = [[0.0; HALF]; 8];
        for (lq, xq) in col[..full]
            .chunks_exact(8)
            .zip(tail[..full * W].chunks_exact(8 * W))
        {
            for s in 0..8 {
                let l = lq[s];
                let xr = &xq[s * W + h..s * W + h + HALF];
                for t in 0..HALF {
                    acc[s][t] += l * xr[t];
                }
            }
        }
        let mut res = [0.0; HALF];
        for t in 0..HALF {
            res[t] += acc[0][t] + acc[4][t];
            res[t] += acc[1][t] + acc[5][t];
            res[t] += acc[2][t] + acc[6][t];
            res[t] += acc[3][t] + acc[7][t];
        }
        for (k, &l) in col[full..].iter().enumerate() {
            let xr = &tail[(full + k) * W + h..(full + k) * W + h + HALF];
            for t in 0..HALF {
                res[t] += l * xr[t];
            }
        }
        let d = lc[i * n + i];
        let xi = &mut head[i * W + h..i * W + h + HALF];
        for t in 0..HALF {
            xi[t] = (xi[t] - res[t]) / d;
        }
    }
}

/// nalgebra multiplies with matrixmultiply when the result's two dimensions and the inner
/// one all exceed 5, with its own loops otherwise (the two round differently).
pub(super) fn fast_product(rows: usize, cols: usize, inner: usize) -> bool {
    rows > 5 && cols > 5 && inner > 5
}

/// matrixmultiply's block of the inner dimension (`D_KC`): up to it, an entry of a product
/// is one sum, so `C + 2 (A B)` in one call rounds as `C + 2 P` from `P = A B`.
const KC: usize = 256;

/// `h[..c, ..c] += (a[..c, :] b[:, ..c]) * 2`, bit for bit as forming the product (with
/// nalgebra's `*`) and adding twice each entry. On matrixmultiply's path the product is
/// accumulated into `h` by one `gemm(2, a, b, 1)` (`h + 2 s` rounded once, as before: the
/// factor 2 is exact); on nalgebra's own path (a dimension of at most 5) each entry is
/// `a_i0 b_0j + a_i1 b_1j + ...` in that order (its one axpy per inner index), then added
/// twice.
pub(super) fn add_twice_product(
    h: &mut DMatrix<Real>,
    a: &DMatrix<Real>,
    b: &DMatrix<Real>,
    c: usize,
) {
    let k = a.ncols();
    assert_eq!(b.nrows(), k, "inner dimensions differ");
    assert!(c <= a.nrows() && c <= b.ncols() && c <= h.nrows() && c <= h.ncols());
    if c == 0 {
        return;
    }
    if fast_product(c, c, k) {
        if k <= KC {
            h.view_mut((0, 0), (c, c))
                .gemm(2.0, &a.rows(0, c), &b.columns(0, c), 1.0);
        } else {
            let p = a.rows(0, c) * b.columns(0, c);
            for j in 0..c {
                for i in 0..c {
                    h[(i, j)] += p[(i, j)] * 2.0;
                }
            }
        }
        return;
    }
    // Column-major slices: column `t` of `a` and column `j` of `h`, their first `c` rows.
    let (an, hn) = (a.nrows(), h.nrows());
    let (a_s, h_s) = (a.as_slice(), h.as_mut_slice());
    let mut col = vec![0.0; c];
    for j in 0..c {
        if k == 0 {
            col.fill(0.0);
        } else {
            let bj = b[(0, j)];
            for (ci, &ai) in col.iter_mut().zip(&a_s[..c]) {
                *ci = ai * bj;
            }
        }
        for t in 1..k {
            let bt = b[(t, j)];
            for (ci, &ai) in col.iter_mut().zip(&a_s[t * an..t * an + c]) {
                *ci = ai * bt + *ci;
            }
        }
        for (hi, &ci) in h_s[j * hn..j * hn + c].iter_mut().zip(&col) {
            *hi += ci * 2.0;
        }
    }
}

/// Rows per block of [`support_product`].
const BLOCK: usize = 32;

/// `A B` where row `i` of `A` is zero from column `support[i]` on, bit for bit `A * B`:
/// each block of [`BLOCK`] rows is multiplied over the inner columns up to its largest
/// support only. On matrixmultiply's path the skipped terms are exact zeros added to each
/// entry's sum (and its blocks of the inner dimension start at 0 either way), so only the
/// sign of an entry that is exactly zero could differ; a block whose shortened product would
/// take nalgebra's own path keeps at least 6 inner columns. Off that path: `A * B`.
pub(super) fn support_product(
    a: &DMatrix<Real>,
    b: &DMatrix<Real>,
    support: &[usize],
) -> DMatrix<Real> {
    let (m, k) = a.shape();
    let n = b.ncols();
    assert_eq!(support.len(), m);
    if !fast_product(m, n, k) {
        return a * b;
    }
    let mut out = DMatrix::zeros(m, n);
    let mut r0 = 0;
    while r0 < m {
        // A last block of at most 5 rows joins the one before (the path stays the same).
        let mut len = BLOCK.min(m - r0);
        if m - r0 - len <= 5 {
            len = m - r0;
        }
        let inner = support[r0..r0 + len]
            .iter()
            .copied()
            .max()
            .unwrap_or(0)
            .max(6)
            .min(k);
        out.rows_mut(r0, len)
            .gemm(1.0, &a.view((r0, 0), (len, inner)), &b.rows(0, inner), 0.0);
        r0 += len;
    }
    out
}

/// The support of each row of `a`: one past its last nonzero entry.
pub(super) fn row_supports(a: &DMatrix<Real>) -> Vec<usize> {
    (0..a.nrows())
        .map(|i| {
            (0..a.ncols())
                .rev()
                .find(|&c| a[(i, c)] != 0.0)
                .map_or(0, |c| c + 1)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn bits(m: &DMatrix<Real>) -> Vec<u64> {
        m.iter().map(|v| v.to_bits()).collect()
    }

    /// A symmetric positive definite matrix from the entries of `v` (`n x n` of them).
    fn spd(n: usize, v: &[Real]) -> DMatrix<Real> {
        let a = DMatrix::from_fn(n, n, |i, j| v[i * n + j]);
        &a * a.transpose() + DMatrix::identity(n, n) * (n as Real)
    }

    proptest! {
        /// The blocked solve equals nalgebra's `Cholesky::solve` bit for bit on both paths,
        /// across sizes that exercise the eight-sum dot, its tail, odd rows and partial
        /// blocks of right-hand sides.
        #[test]
        fn cholesky_solve_is_nalgebras_bit_for_bit(
            n in 1..40usize,
            cols in 1..20usize,
            v in prop::collection::vec(-3.0..3.0f64, 40 * 40),
            w in prop::collection::vec(-1e3..1e3f64, 40 * 20),
        ) {
            let h = spd(n, &v);
            let b = DMatrix::from_fn(n, cols, |i, j| w[i * 20 + j]);
            let chol = h.clone().cholesky().unwrap();
            let want = chol.solve(&b);
            for path in [Path::Portable, Path::Avx2] {
                let got = cholesky_solve_with(path, chol.l_dirty(), &b);
                prop_assert_eq!(bits(&got), bits(&want), "{:?}", path);
            }
        }

        /// `h += 2 (a b)` on the leading block equals forming the product and adding it
        /// twice, bit for bit, on both of nalgebra's product paths.
        #[test]
        fn add_twice_product_is_the_formed_product_bit_for_bit(
            n in 1..30usize,
            k in 1..12usize,
            c in 0..30usize,
            v in prop::collection::vec(-1e2..1e2f64, 30 * 12 * 3 + 900),
        ) {
            let c = c.min(n);
            let a = DMatrix::from_fn(n, k, |i, j| v[i * 12 + j]);
            let b = DMatrix::from_fn(k, n, |i, j| v[360 + i * 30 + j]);
            let h0 = DMatrix::from_fn(n, n, |i, j| v[720 + (i * 30 + j) % 900]);
            let mut want = h0.clone();
            if c > 0 {
                let p = a.rows(0, c) * b.columns(0, c);
                for j in 0..c {
                    for i in 0..c {
                        want[(i, j)] += p[(i, j)] * 2.0;
                    }
                }
            }
            let mut got = h0;
            add_twice_product(&mut got, &a, &b, c);
            prop_assert_eq!(bits(&got), bits(&want));
        }

        /// The product over each block's support equals the full product bit for bit, on
        /// staircase matrices like the MPC's constraint rows (supports growing with the row).
        #[test]
        fn support_product_is_the_full_product_bit_for_bit(
            m in 1..80usize,
            k in 1..40usize,
            n in 1..20usize,
            v in prop::collection::vec(-1e2..1e2f64, 80 * 40),
            w in prop::collection::vec(-1e2..1e2f64, 40 * 20),
            step in 1..4usize,
        ) {
            let a = DMatrix::from_fn(m, k, |i, j| {
                if j < (1 + i * step / 2).min(k) { v[i * 40 + j] } else { 0.0 }
            });
            let b = DMatrix::from_fn(k, n, |i, j| w[i * 20 + j]);
            let support = row_supports(&a);
            let got = support_product(&a, &b, &support);
            prop_assert_eq!(bits(&got), bits(&(&a * &b)));
        }
    }
}
