//! The step's dense kernels on column-major matrices, with an AVX2 path chosen at run time
//! and a portable fallback:
//!
//! * [`Kernel::matvec_add`], `y += A x` in the summation order of [`super::dot`] for each
//!   row (four partial sums over the columns `j = l mod 4`, combined as
//!   `(s0 + s2) + (s1 + s3) + tail`), vectorized across rows instead of along them;
//! * [`Kernel::gather_add`], `y += sum_k A[:, c_k] x_k` as one chain `y_i + a x` per column
//!   in the order given (the order of one axpy per column).
//!
//! Both paths do the same IEEE multiplications and additions in the same order (no fused
//! multiply-add, which would round differently), so they agree bit for bit (tested) and a
//! step's result does not depend on the CPU's vector width.

use crate::Real;

/// Which implementation of the kernel runs (`Avx2` on a CPU without it runs `Portable`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// Portable code (what the compiler makes of it for the build's target).
    Portable,
    /// AVX2 (x86-64, detected at run time).
    Avx2,
}

impl Kernel {
    /// The fastest kernel this CPU runs.
    pub fn detect() -> Self {
        if has_avx2() {
            Kernel::Avx2
        } else {
            Kernel::Portable
        }
    }

    /// `y += A x`, `A` column-major with `y.len()` rows and `x.len()` columns.
    ///
    /// # Panics
    /// If `a.len() != y.len() * x.len()`.
    #[inline]
    pub fn matvec_add(self, a: &[Real], x: &[Real], y: &mut [Real]) {
        assert_eq!(a.len(), x.len() * y.len(), "A must be rows x columns");
        match self {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the CPU reported AVX2 (checked on every call, so an `Avx2` made by
            // hand on another CPU runs the portable code).
            Kernel::Avx2 if has_avx2() => unsafe { matvec_avx2(a, x, y) },
            _ => dot4_matvec(a, x, y),
        }
    }

    /// `y += a t` (one column).
    #[inline]
    pub fn axpy(self, a: &[Real], t: Real, y: &mut [Real]) {
        self.matvec_add(a, std::slice::from_ref(&t), y);
    }

    /// `y += sum_k A[:, cols[k]] x[k]` for the columns `cols` of a column-major `A` with
    /// `y.len()` rows (here: rows of the symmetric `D`, which are its columns).
    ///
    /// # Panics
    /// If `x` and `cols` differ in length or a column is out of `a`.
    #[inline]
    pub fn gather_add(self, a: &[Real], cols: &[usize], x: &[Real], y: &mut [Real]) {
        assert_eq!(cols.len(), x.len());
        let n = y.len();
        assert!(
            cols.iter().all(|&c| (c + 1) * n <= a.len()),
            "column out of A"
        );
        let at = |k: usize| cols[k] * n;
        match self {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as in `matvec_add`.
            Kernel::Avx2 if has_avx2() => unsafe { gather_avx2(a, cols, x, y) },
            _ => chain(a, x, y, at),
        }
    }
}

/// Whether this CPU runs the `Avx2` kernel (std caches the answer).
#[inline]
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

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn matvec_avx2(a: &[Real], x: &[Real], y: &mut [Real]) {
    dot4_matvec(a, x, y);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn gather_avx2(a: &[Real], cols: &[usize], x: &[Real], y: &mut [Real]) {
    let n = y.len();
    chain(a, x, y, |k| cols[k] * n);
}

/// `dot4_block` over blocks of 8 rows, one of 4, then row by row (each row's sum is the
/// same whatever block it is in).
#[inline(always)]
fn dot4_matvec(a: &[Real], x: &[Real], y: &mut [Real]) {
    let n = y.len();
    let mut r0 = 0;
    while r0 + 8 <= n {
        dot4_block::<8>(a, x, y, r0);
        r0 += 8;
    }
    if r0 + 4 <= n {
        dot4_block::<4>(a, x, y, r0);
        r0 += 4;
    }
    for r in r0..n {
        dot4_block::<1>(a, x, y, r);
    }
}

/// Rows `r0..r0 + B` of `y += A x`, each as [`super::dot`] sums it. The columns are taken
/// four at a time from `chunks_exact` slices, so the loop carries no index arithmetic or
/// bounds checks beyond one per column (the same operations in the same order as before).
#[inline(always)]
fn dot4_block<const B: usize>(a: &[Real], x: &[Real], y: &mut [Real], r0: usize) {
    let n = y.len();
    let mut acc = [[0.0; B]; 4];
    let chunks = x.len() / 4;
    for (quad, xq) in a[..4 * chunks * n]
        .chunks_exact(4 * n)
        .zip(x.chunks_exact(4))
    {
        for (l, acc) in acc.iter_mut().enumerate() {
            let xj = xq[l];
            let col: &[Real; B] = quad[l * n + r0..][..B].try_into().unwrap();
            for r in 0..B {
                acc[r] += col[r] * xj;
            }
        }
    }
    for r in 0..B {
        let tail: Real = (4 * chunks..x.len())
            .map(|j| a[j * n + r0 + r] * x[j])
            .sum();
        y[r0 + r] += (acc[0][r] + acc[2][r]) + (acc[1][r] + acc[3][r]) + tail;
    }
}

/// `y_i <- y_i + a_{i, at(k)} x_k` for `k = 0, 1, ..`, rows in blocks of 32 and 8 kept in
/// registers across the columns, then one by one.
#[inline(always)]
fn chain(a: &[Real], x: &[Real], y: &mut [Real], at: impl Fn(usize) -> usize + Copy) {
    let n = y.len();
    let mut r0 = 0;
    while r0 + 32 <= n {
        chain_block::<32>(a, x, y, r0, at);
        r0 += 32;
    }
    while r0 + 8 <= n {
        chain_block::<8>(a, x, y, r0, at);
        r0 += 8;
    }
    for r in r0..n {
        chain_block::<1>(a, x, y, r, at);
    }
}

#[inline(always)]
fn chain_block<const B: usize>(
    a: &[Real],
    x: &[Real],
    y: &mut [Real],
    r0: usize,
    at: impl Fn(usize) -> usize,
) {
    let out: &mut [Real; B] = (&mut y[r0..r0 + B]).try_into().unwrap();
    let mut acc = *out;
    for (k, &xk) in x.iter().enumerate() {
        let c = at(k) + r0;
        let col: &[Real; B] = a[c..c + B].try_into().unwrap();
        for r in 0..B {
            acc[r] += col[r] * xk;
        }
    }
    *out = acc;
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Both kernels equal, bit for bit, the row-major products they replace (`dot` per
        /// row; one axpy per column), at every row count (blocks of 32 and 8 and the tail)
        /// and column count (chunks of four and the tail).
        #[test]
        fn kernels_equal_the_plain_products(
            rows in 0..80usize,
            cols in 0..24usize,
            seed in prop::collection::vec(-1.0..1.0f64, 80 * 24 + 80 + 24),
        ) {
            let a: Vec<Real> = seed[..rows * cols].iter().map(|v| v * 3.0).collect();
            let x = &seed[80 * 24..80 * 24 + cols];
            let y0 = &seed[80 * 24 + 24..80 * 24 + 24 + rows];
            let mut want = y0.to_vec();
            for (i, w) in want.iter_mut().enumerate() {
                let row: Vec<Real> = (0..cols).map(|j| a[j * rows + i]).collect();
                *w += crate::qp::dot(&row, x);
            }
            // Every other column, gathered, as one axpy per column.
            let picked: Vec<usize> = (0..cols).step_by(2).collect();
            let xs: Vec<Real> = picked.iter().map(|&j| x[j]).collect();
            let mut axpys = y0.to_vec();
            for (&j, &t) in picked.iter().zip(&xs) {
                for (i, yi) in axpys.iter_mut().enumerate() {
                    *yi += a[j * rows + i] * t;
                }
            }
            for kernel in [Kernel::Portable, Kernel::detect(), Kernel::Avx2] {
                let mut y = y0.to_vec();
                kernel.matvec_add(&a, x, &mut y);
                prop_assert_eq!(&y, &want, "{:?}", kernel);
                let mut g = y0.to_vec();
                kernel.gather_add(&a, &picked, &xs, &mut g);
                prop_assert_eq!(&g, &axpys, "{:?}", kernel);
            }
        }
    }
}
