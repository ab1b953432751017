//! The step's dense kernels on column-major matrices, with an AVX2 path chosen at run time
//! and a portable fallback:
//!
//! * [`Kernel::matvec_add`], `y += A x` in the summation order of [`super::dot`] for each
//!   row (four partial sums over the columns `j = l mod 4`, combined as
//!   `(s0 + s2) + (s1 + s3) + tail`), vectorized across rows instead of along them;
//! * [`Kernel::gather_add`], `y += sum_k A[:, c_k] x_k` as one chain `y_i + a x` per column
//!   in the order given (the order of one axpy per column);
//! * [`Kernel::paired_affine`], the MPC step's linear term in one pass: `t = A x` on the
//!   distinct rows of a problem whose rows come in sign pairs (the two sides of a bound),
//!   `d_{2i} = d0_{2i} + t_i`, `d_{2i+1} = d0_{2i+1} - t_i`, and a [`Scan`] of `d` (finite?
//!   least entry?) for the solver's idle check, without a second pass.
//!
//! The AVX2 path is written with `std::arch` intrinsics on raw column pointers (bounds
//! checked once per call, not per column): blocks of 8 rows (two registers per partial
//! sum), one of 4, then single rows as the portable code sums them.
//!
//! Both paths do the same IEEE multiplications and additions in the same order (no fused
//! multiply-add, which would round differently), so they agree bit for bit (tested) and a
//! step's result does not depend on the CPU's vector width.

use super::Bound;
use crate::Real;

/// What one pass over a vector `v` found: `finite = sum_i (v_i - v_i)` (0 when every entry
/// is finite, NaN otherwise) and `least = min_i v_i` (`+inf` for an empty vector; the sign
/// of a zero minimum is unspecified).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scan {
    /// 0 if every entry is finite, NaN otherwise.
    pub finite: Real,
    /// The smallest entry.
    pub least: Real,
}

impl Scan {
    /// The scan of `v` in four lanes (vectorizable).
    #[inline]
    pub fn of(v: &[Real]) -> Scan {
        let chunks = v.chunks_exact(4);
        let (mut finite, mut least) = (0.0, Real::INFINITY);
        for &x in chunks.remainder() {
            finite += x - x;
            least = if x < least { x } else { least };
        }
        let (mut f, mut l) = ([0.0; 4], [Real::INFINITY; 4]);
        for c in chunks {
            for k in 0..4 {
                f[k] += c[k] - c[k];
                l[k] = if c[k] < l[k] { c[k] } else { l[k] };
            }
        }
        for k in 0..4 {
            finite += f[k];
            least = if l[k] < least { l[k] } else { least };
        }
        Scan { finite, least }
    }

    /// Whether every entry was finite.
    #[inline]
    pub fn is_finite(&self) -> bool {
        self.finite == 0.0
    }
}

/// The value `Iterator::sum` starts from (a tail summed from it rounds as `.sum()` does).
#[inline(always)]
fn sum_neutral() -> Real {
    std::iter::empty::<Real>().sum()
}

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
            Kernel::Avx2 if has_avx2() && !x.is_empty() => unsafe { matvec_avx2(a, x, y) },
            _ => dot4_matvec(a, x, y),
        }
    }

    /// `t = A x` (`A` column-major, `t.len()` rows, each row summed as
    /// [`Kernel::matvec_add`] sums it onto `-0.0`), then `d_{2i} = d0_{2i} + t_i` and
    /// `d_{2i+1} = d0_{2i+1} - t_i`, and the [`Scan`] of `d`: the linear term of a problem
    /// whose rows `2i` and `2i + 1` are negations of each other, formed on the distinct rows
    /// and expanded (bit for bit `d0 + sign * t`, as the two-pass expansion forms it).
    ///
    /// # Panics
    /// If `a.len() != t.len() * x.len()` or `d`, `d0` are not `2 t.len()` long.
    #[inline]
    pub fn paired_affine(
        self,
        a: &[Real],
        x: &[Real],
        d0: &[Real],
        t: &mut [Real],
        d: &mut [Real],
    ) -> Scan {
        let r = t.len();
        assert_eq!(a.len(), r * x.len(), "A must be rows x columns");
        assert!(
            d.len() == 2 * r && d0.len() == 2 * r,
            "d and d0 must be 2 rows long"
        );
        match self {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as in `matvec_add`.
            Kernel::Avx2 if has_avx2() && !x.is_empty() => unsafe { paired_avx2(a, x, d0, t, d) },
            _ => {
                t.fill(-0.0);
                dot4_matvec(a, x, t);
                for (i, &ti) in t.iter().enumerate() {
                    d[2 * i] = d0[2 * i] + ti;
                    d[2 * i + 1] = d0[2 * i + 1] - ti;
                }
                Scan::of(d)
            }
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

    /// [`Kernel::gather_add`] on a matrix whose rows and columns come in sign pairs, given
    /// by its distinct block: `A_{2i+a, 2j+b} = (-1)^(a+b) B_ij` with `B` row-major
    /// `y.len()/2` square (here: the paired dual Hessian, read by rows as its columns). For
    /// each column `c` in order, with `p_i = B[c/2][i] (s_c x_c)` (`s_c = -1` for odd `c`),
    /// `y_{2i} += p_i` and `y_{2i+1} -= p_i`: the same roundings as `y + A[:, c] x_c` (a
    /// negation is exact), with half the multiplications and loads.
    ///
    /// # Panics
    /// If `y` is odd in length, `b` not `y.len()/2` square, `x` and `cols` differ in length
    /// or a column is out of range.
    #[inline]
    pub fn paired_gather_add(self, b: &[Real], cols: &[usize], x: &[Real], y: &mut [Real]) {
        assert_eq!(cols.len(), x.len());
        let r = y.len() / 2;
        assert!(
            y.len() % 2 == 0 && b.len() == r * r,
            "B must be y.len()/2 square"
        );
        assert!(cols.iter().all(|&c| c < 2 * r), "column out of A");
        match self {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as in `matvec_add`.
            Kernel::Avx2 if has_avx2() => unsafe { paired_gather_avx2(b, cols, x, y) },
            _ => paired_chain(b, cols, x, y),
        }
    }

    /// The solver's entering scan: the first row of the largest score among the rows whose
    /// score exceeds `tol` (> 0), or `None`. The score of row `i` is `-s_i` at
    /// [`Bound::Lower`], `s_i` at [`Bound::Upper`] and 0 at [`Bound::Free`] (a `NaN` score
    /// never wins); with `scale`, the row of the largest `score_i scale_i` among those with
    /// `score_i > tol`. Only comparisons decide, so every kernel picks the same row as the
    /// plain loop (tested).
    ///
    /// # Panics
    /// If `status`, `slack` (and `scale`) differ in length.
    #[inline]
    pub fn entering(
        self,
        status: &[Bound],
        slack: &[Real],
        scale: Option<&[Real]>,
        tol: Real,
    ) -> Option<usize> {
        assert_eq!(status.len(), slack.len());
        if let Some(scale) = scale {
            assert_eq!(scale.len(), slack.len());
        }
        match self {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as in `matvec_add`.
            Kernel::Avx2 if has_avx2() => unsafe { entering_avx2(status, slack, scale, tol) },
            _ => entering_plain(status, slack, scale, tol),
        }
    }
}

/// [`Kernel::entering`] as one loop (the reference).
#[inline(always)]
fn entering_plain(
    status: &[Bound],
    slack: &[Real],
    scale: Option<&[Real]>,
    tol: Real,
) -> Option<usize> {
    // The score `-s` (`Lower`), `s` (`Upper`) or a zero (`Free`, never above the
    // tolerance) as one product, without a branch on the bound.
    const DIRECTION: [Real; 3] = [-1.0, 1.0, 0.0];
    if let Some(scale) = scale {
        let (mut best, mut best_score) = (usize::MAX, 0.0);
        for (i, (&b, s)) in status.iter().zip(slack).enumerate() {
            let score = DIRECTION[b as usize] * s;
            if score > tol && score * scale[i] > best_score {
                (best, best_score) = (i, score * scale[i]);
            }
        }
        return (best != usize::MAX).then_some(best);
    }
    let (mut best, mut best_score) = (usize::MAX, tol);
    for (i, (&b, s)) in status.iter().zip(slack).enumerate() {
        let score = DIRECTION[b as usize] * s;
        if score > best_score {
            (best, best_score) = (i, score);
        }
    }
    (best != usize::MAX).then_some(best)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn entering_avx2(
    status: &[Bound],
    slack: &[Real],
    scale: Option<&[Real]>,
    tol: Real,
) -> Option<usize> {
    match scale {
        // SAFETY: the lengths agree (checked by the caller).
        Some(scale) => unsafe { avx2::entering::<true>(status, slack, scale.as_ptr(), tol) },
        None => unsafe { avx2::entering::<false>(status, slack, slack.as_ptr(), tol) },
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
    avx2::matvec(a, x, y);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn paired_avx2(a: &[Real], x: &[Real], d0: &[Real], t: &mut [Real], d: &mut [Real]) -> Scan {
    avx2::paired(a, x, d0, t, d)
}

/// The AVX2 kernels. Every function here runs only where the CPU has AVX2 and is called
/// with sizes checked by the public wrappers (`a` is `y.len() x x.len()`, `x` not empty).
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{dot4_block, sum_neutral, Real, Scan};
    use std::arch::x86_64::*;

    /// Rows `0..4V` of `A x` from `a`, a pointer to row `r0` of column 0 of a column-major
    /// `A` with `n` rows: register `v` holds rows `4v..4v + 4`, each row summed as
    /// [`super::super::dot`] sums it (four partial sums over `j mod 4` started at `+0`,
    /// `(s0 + s2) + (s1 + s3) + tail`, the tail summed from `sum_neutral`).
    ///
    /// With `MASKED` (and `V = 1`) only the lanes of `mask` are read (the others are 0).
    ///
    /// # Safety
    /// AVX2; `a.add(j * n + 4V - 1)` is inside the matrix for every column `j < x.len()`
    /// (with `MASKED`: `a.add(j * n + l)` for every lane `l` of `mask`).
    #[inline(always)]
    unsafe fn rows<const V: usize, const MASKED: bool>(
        a: *const Real,
        n: usize,
        x: &[Real],
        mask: __m256i,
    ) -> [__m256d; V] {
        // SAFETY: the caller's contract.
        let load = |p: *const Real| unsafe {
            if MASKED {
                _mm256_maskload_pd(p, mask)
            } else {
                _mm256_loadu_pd(p)
            }
        };
        let quads = x.len() / 4;
        let mut acc = [[_mm256_setzero_pd(); V]; 4];
        let mut col = a;
        for xq in x.chunks_exact(4) {
            for (l, acc) in acc.iter_mut().enumerate() {
                let xj = _mm256_set1_pd(xq[l]);
                let c = col.wrapping_add(l * n);
                for (v, acc) in acc.iter_mut().enumerate() {
                    let av = load(c.wrapping_add(4 * v));
                    *acc = _mm256_add_pd(*acc, _mm256_mul_pd(av, xj));
                }
            }
            col = col.wrapping_add(4 * n);
        }
        let mut tail = [_mm256_set1_pd(sum_neutral()); V];
        for &xj in &x[4 * quads..] {
            let xj = _mm256_set1_pd(xj);
            for (v, tail) in tail.iter_mut().enumerate() {
                let av = load(col.wrapping_add(4 * v));
                *tail = _mm256_add_pd(*tail, _mm256_mul_pd(av, xj));
            }
            col = col.wrapping_add(n);
        }
        let mut out = [_mm256_setzero_pd(); V];
        for v in 0..V {
            let even = _mm256_add_pd(acc[0][v], acc[2][v]);
            let odd = _mm256_add_pd(acc[1][v], acc[3][v]);
            out[v] = _mm256_add_pd(_mm256_add_pd(even, odd), tail[v]);
        }
        out
    }

    /// `y += A x`: blocks of 8 rows, one of 4, and the last 1 to 3 rows as one masked block.
    #[target_feature(enable = "avx2")]
    pub(super) fn matvec(a: &[Real], x: &[Real], y: &mut [Real]) {
        let n = y.len();
        let (ap, yp) = (a.as_ptr(), y.as_mut_ptr());
        let mut r0 = 0;
        let all = _mm256_set1_epi64x(-1);
        // SAFETY: rows `r0..r0 + 8` (or 4, or the lanes of `mask`) exist in every column
        // and in `y`.
        unsafe {
            while r0 + 8 <= n {
                let s = rows::<2, false>(ap.add(r0), n, x, all);
                for (v, s) in s.into_iter().enumerate() {
                    let yv = yp.add(r0 + 4 * v);
                    _mm256_storeu_pd(yv, _mm256_add_pd(_mm256_loadu_pd(yv), s));
                }
                r0 += 8;
            }
            if r0 + 4 <= n {
                let [s] = rows::<1, false>(ap.add(r0), n, x, all);
                let yv = yp.add(r0);
                _mm256_storeu_pd(yv, _mm256_add_pd(_mm256_loadu_pd(yv), s));
                r0 += 4;
            }
            if r0 < n {
                // Lanes `0..n - r0` (1 to 3).
                let rest = (n - r0) as i64;
                let mask =
                    _mm256_cmpgt_epi64(_mm256_set1_epi64x(rest), _mm256_set_epi64x(3, 2, 1, 0));
                let [s] = rows::<1, true>(ap.add(r0), n, x, mask);
                let yv = yp.add(r0);
                let sum = _mm256_add_pd(_mm256_maskload_pd(yv, mask), s);
                _mm256_maskstore_pd(yv, mask, sum);
            }
        }
    }

    /// `d[8b..8b + 8]` from the sums `s` of distinct rows `4b..4b + 4`: `(t0, -t0, t1, -t1)`
    /// and `(t2, -t2, t3, -t3)` added to `d0`, and the scan lanes updated.
    ///
    /// # Safety
    /// AVX2; `d0` and `d` hold entries `0..8` from the given pointers.
    #[inline(always)]
    unsafe fn expand4(
        s: __m256d,
        d0: *const Real,
        d: *mut Real,
        fin: &mut __m256d,
        least: &mut __m256d,
    ) {
        let ns = _mm256_xor_pd(s, _mm256_set1_pd(-0.0));
        let lo = _mm256_unpacklo_pd(s, ns); // t0 -t0 t2 -t2
        let hi = _mm256_unpackhi_pd(s, ns); // t1 -t1 t3 -t3
        let halves = [
            _mm256_permute2f128_pd::<0x20>(lo, hi), // t0 -t0 t1 -t1
            _mm256_permute2f128_pd::<0x31>(lo, hi), // t2 -t2 t3 -t3
        ];
        for (k, h) in halves.into_iter().enumerate() {
            // SAFETY: the caller's contract.
            let dv = unsafe { _mm256_add_pd(_mm256_loadu_pd(d0.add(4 * k)), h) };
            unsafe { _mm256_storeu_pd(d.add(4 * k), dv) };
            *fin = _mm256_add_pd(*fin, _mm256_sub_pd(dv, dv));
            *least = _mm256_min_pd(*least, dv);
        }
    }

    /// Distinct rows `i0..i0 + 4V` of [`super::Kernel::paired_gather_add`]: the even and the
    /// odd entries of `y` (`y0` points at entry `2 i0`) de-interleaved into registers once,
    /// then per column one load of `B`'s row, one product, one addition and one
    /// subtraction per four rows, and interleaved back.
    ///
    /// # Safety
    /// AVX2; `b` is `r x r` with `i0 + 4V <= r`, `y0` holds `8V` entries, every column in
    /// `cols` is below `2r`, `x` as long as `cols`.
    #[inline(always)]
    pub(super) unsafe fn paired_block<const V: usize>(
        b: *const Real,
        r: usize,
        cols: &[usize],
        x: &[Real],
        y0: *mut Real,
        i0: usize,
    ) {
        let (mut even, mut odd) = ([_mm256_setzero_pd(); V], [_mm256_setzero_pd(); V]);
        for v in 0..V {
            // SAFETY: the caller's contract.
            let (lo, hi) = unsafe {
                (
                    _mm256_loadu_pd(y0.add(8 * v)),     // e0 o0 e1 o1
                    _mm256_loadu_pd(y0.add(8 * v + 4)), // e2 o2 e3 o3
                )
            };
            // unpack: e0 e2 e1 e3 / o0 o2 o1 o3, then lanes (0, 2, 1, 3).
            even[v] = _mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_unpacklo_pd(lo, hi));
            odd[v] = _mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_unpackhi_pd(lo, hi));
        }
        for (&c, &xc) in cols.iter().zip(x) {
            // `s_c x_c`: the sign bit flipped for an odd column (an exact negation).
            let xs = Real::from_bits(xc.to_bits() ^ (((c & 1) as u64) << 63));
            let xv = _mm256_set1_pd(xs);
            // SAFETY: row `c / 2` of `b`, entries `i0..i0 + 4V`.
            let row = unsafe { b.add((c / 2) * r + i0) };
            for v in 0..V {
                let p = _mm256_mul_pd(unsafe { _mm256_loadu_pd(row.add(4 * v)) }, xv);
                even[v] = _mm256_add_pd(even[v], p);
                odd[v] = _mm256_sub_pd(odd[v], p);
            }
        }
        for v in 0..V {
            // e0 o0 e2 o2 / e1 o1 e3 o3, then the 128-bit halves back in order.
            let a = _mm256_unpacklo_pd(even[v], odd[v]);
            let c = _mm256_unpackhi_pd(even[v], odd[v]);
            // SAFETY: the caller's contract.
            unsafe {
                _mm256_storeu_pd(y0.add(8 * v), _mm256_permute2f128_pd::<0x20>(a, c));
                _mm256_storeu_pd(y0.add(8 * v + 4), _mm256_permute2f128_pd::<0x31>(a, c));
            }
        }
    }

    /// [`super::Kernel::entering`] four rows at a time: each lane keeps the first row of
    /// its largest value (strictly greater replaces), then the lanes are merged (the
    /// largest value, the lowest row among equals), then the last rows one by one. The
    /// value of a row is its score (`SCALED`: its score times `scale`, or 0 when the score
    /// does not exceed `tol`), starting from `tol` (`SCALED`: 0).
    ///
    /// # Safety
    /// AVX2; `status` and `slack` of one length, and with `SCALED` `scale` that many
    /// entries (otherwise not read).
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn entering<const SCALED: bool>(
        status: &[super::Bound],
        slack: &[Real],
        scale: *const Real,
        tol: Real,
    ) -> Option<usize> {
        let n = slack.len();
        let floor = if SCALED { 0.0 } else { tol };
        let (st, sp) = (status.as_ptr().cast::<u8>(), slack.as_ptr());
        let (tolv, neg) = (_mm256_set1_pd(tol), _mm256_set1_pd(-0.0));
        let (lower, upper) = (_mm256_setzero_si256(), _mm256_set1_epi64x(1));
        let (mut best, mut at) = (_mm256_set1_pd(floor), _mm256_set1_epi64x(-1));
        let (mut idx, four) = (_mm256_set_epi64x(3, 2, 1, 0), _mm256_set1_epi64x(4));
        let blocks = n / 4;
        for q in 0..blocks {
            // SAFETY: rows `4q..4q + 4` exist in all three (`Bound` is one byte:
            // `repr(u8)`).
            let (b, s) = unsafe {
                let b4 = u32::from_le_bytes(st.add(4 * q).cast::<[u8; 4]>().read());
                (
                    _mm256_cvtepu8_epi64(_mm_cvtsi32_si128(b4 as i32)),
                    _mm256_loadu_pd(sp.add(4 * q)),
                )
            };
            let is_lower = _mm256_castsi256_pd(_mm256_cmpeq_epi64(b, lower));
            let is_upper = _mm256_castsi256_pd(_mm256_cmpeq_epi64(b, upper));
            let score = _mm256_or_pd(
                _mm256_and_pd(is_lower, _mm256_xor_pd(s, neg)),
                _mm256_and_pd(is_upper, s),
            );
            let value = if SCALED {
                // SAFETY: as above.
                let c = unsafe { _mm256_loadu_pd(scale.add(4 * q)) };
                let over = _mm256_cmp_pd::<_CMP_GT_OQ>(score, tolv);
                _mm256_and_pd(over, _mm256_mul_pd(score, c))
            } else {
                score
            };
            let gt = _mm256_cmp_pd::<_CMP_GT_OQ>(value, best);
            best = _mm256_blendv_pd(best, value, gt);
            at = _mm256_castpd_si256(_mm256_blendv_pd(
                _mm256_castsi256_pd(at),
                _mm256_castsi256_pd(idx),
                gt,
            ));
            idx = _mm256_add_epi64(idx, four);
        }
        let (mut bv, mut bi) = ([0.0; 4], [0i64; 4]);
        // SAFETY: four lanes into four entries.
        unsafe {
            _mm256_storeu_pd(bv.as_mut_ptr(), best);
            _mm256_storeu_si256(bi.as_mut_ptr().cast(), at);
        }
        let (mut win, mut win_value) = (usize::MAX, floor);
        for l in 0..4 {
            if bi[l] >= 0 {
                let i = bi[l] as usize;
                if bv[l] > win_value || (bv[l] == win_value && i < win) {
                    (win, win_value) = (i, bv[l]);
                }
            }
        }
        const DIRECTION: [Real; 3] = [-1.0, 1.0, 0.0];
        for i in 4 * blocks..n {
            let score = DIRECTION[status[i] as usize] * slack[i];
            let value = if SCALED {
                // SAFETY: row `i` exists.
                let c = unsafe { *scale.add(i) };
                if score > tol {
                    score * c
                } else {
                    0.0
                }
            } else {
                score
            };
            if value > win_value {
                (win, win_value) = (i, value);
            }
        }
        (win != usize::MAX).then_some(win)
    }

    /// [`super::Kernel::paired_affine`].
    #[target_feature(enable = "avx2")]
    pub(super) fn paired(
        a: &[Real],
        x: &[Real],
        d0: &[Real],
        t: &mut [Real],
        d: &mut [Real],
    ) -> Scan {
        let r = t.len();
        let (ap, d0p, dp) = (a.as_ptr(), d0.as_ptr(), d.as_mut_ptr());
        let mut fin = _mm256_setzero_pd();
        let mut least = _mm256_set1_pd(Real::INFINITY);
        let all = _mm256_set1_epi64x(-1);
        let mut r0 = 0;
        // SAFETY: distinct rows `r0..r0 + 8` (or 4) exist in every column, and `d`, `d0`
        // hold rows `2 r0..2 r0 + 16` (or 8).
        unsafe {
            while r0 + 8 <= r {
                let [s0, s1] = rows::<2, false>(ap.add(r0), r, x, all);
                expand4(s0, d0p.add(2 * r0), dp.add(2 * r0), &mut fin, &mut least);
                expand4(
                    s1,
                    d0p.add(2 * r0 + 8),
                    dp.add(2 * r0 + 8),
                    &mut fin,
                    &mut least,
                );
                r0 += 8;
            }
            if r0 + 4 <= r {
                let [s] = rows::<1, false>(ap.add(r0), r, x, all);
                expand4(s, d0p.add(2 * r0), dp.add(2 * r0), &mut fin, &mut least);
                r0 += 4;
            }
        }
        let (mut f, mut l) = ([0.0; 4], [0.0; 4]);
        // SAFETY: four lanes each.
        unsafe {
            _mm256_storeu_pd(f.as_mut_ptr(), fin);
            _mm256_storeu_pd(l.as_mut_ptr(), least);
        }
        let mut scan = Scan {
            finite: (f[0] + f[1]) + (f[2] + f[3]),
            least: l
                .into_iter()
                .fold(Real::INFINITY, |m, v| if v < m { v } else { m }),
        };
        for i in r0..r {
            t[i] = -0.0;
            dot4_block::<1>(a, x, t, i);
            let (lo, hi) = (d0[2 * i] + t[i], d0[2 * i + 1] - t[i]);
            (d[2 * i], d[2 * i + 1]) = (lo, hi);
            for v in [lo, hi] {
                scan.finite += v - v;
                scan.least = if v < scan.least { v } else { scan.least };
            }
        }
        scan
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn gather_avx2(a: &[Real], cols: &[usize], x: &[Real], y: &mut [Real]) {
    let n = y.len();
    chain(a, x, y, |k| cols[k] * n);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn paired_gather_avx2(b: &[Real], cols: &[usize], x: &[Real], y: &mut [Real]) {
    let r = y.len() / 2;
    let mut i0 = 0;
    // SAFETY: distinct rows `i0..i0 + 4V` exist in every row of `b` (`r` long) and `y`
    // holds entries `2 i0..2 (i0 + 4V)`; every column is below `2r` (checked by the caller).
    unsafe {
        while i0 + 16 <= r {
            avx2::paired_block::<4>(b.as_ptr(), r, cols, x, y.as_mut_ptr().add(2 * i0), i0);
            i0 += 16;
        }
        while i0 + 4 <= r {
            avx2::paired_block::<1>(b.as_ptr(), r, cols, x, y.as_mut_ptr().add(2 * i0), i0);
            i0 += 4;
        }
    }
    for i in i0..r {
        paired_block::<1>(b, cols, x, y, i);
    }
}

/// [`Kernel::paired_gather_add`]: distinct rows in blocks of 16 and 4 kept in registers
/// across the columns, then one by one.
#[inline(always)]
fn paired_chain(b: &[Real], cols: &[usize], x: &[Real], y: &mut [Real]) {
    let r = y.len() / 2;
    let mut i0 = 0;
    while i0 + 16 <= r {
        paired_block::<16>(b, cols, x, y, i0);
        i0 += 16;
    }
    while i0 + 4 <= r {
        paired_block::<4>(b, cols, x, y, i0);
        i0 += 4;
    }
    for i in i0..r {
        paired_block::<1>(b, cols, x, y, i);
    }
}

#[inline(always)]
fn paired_block<const B: usize>(b: &[Real], cols: &[usize], x: &[Real], y: &mut [Real], i0: usize) {
    let r = y.len() / 2;
    let (mut even, mut odd) = ([0.0; B], [0.0; B]);
    for k in 0..B {
        (even[k], odd[k]) = (y[2 * (i0 + k)], y[2 * (i0 + k) + 1]);
    }
    for (&c, &xc) in cols.iter().zip(x) {
        let xs = if c % 2 == 0 { xc } else { -xc };
        let row: &[Real; B] = b[(c / 2) * r + i0..][..B].try_into().unwrap();
        for k in 0..B {
            let p = row[k] * xs;
            even[k] += p;
            odd[k] -= p;
        }
    }
    for k in 0..B {
        (y[2 * (i0 + k)], y[2 * (i0 + k) + 1]) = (even[k], odd[k]);
    }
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

        /// The paired gather equals the dense gather on the expanded matrix bit for bit, at
        /// every size (blocks of 16, 4 and single distinct rows) and column list.
        #[test]
        fn paired_gather_equals_the_dense_gather(
            r in 0..40usize,
            seed in prop::collection::vec(-1.0..1.0f64, 40 * 40 + 80 + 12),
            picks in prop::collection::vec(0..80usize, 0..12),
        ) {
            let m = 2 * r;
            let b: Vec<Real> = seed[..r * r].iter().map(|v| v * 5.0).collect();
            let mut dense = vec![0.0; m * m];
            for i in 0..m {
                for j in 0..m {
                    let v = b[(i / 2) * r + j / 2];
                    dense[i * m + j] = if (i + j) % 2 == 0 { v } else { -v };
                }
            }
            let cols: Vec<usize> = if m == 0 { vec![] } else { picks.iter().map(|c| c % m).collect() };
            let x: Vec<Real> = seed[40 * 40 + 80..][..cols.len()].to_vec();
            let y0 = &seed[40 * 40..40 * 40 + m];
            let bits = |v: &[Real]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            for kernel in [Kernel::Portable, Kernel::detect(), Kernel::Avx2] {
                let (mut want, mut got) = (y0.to_vec(), y0.to_vec());
                kernel.gather_add(&dense, &cols, &x, &mut want);
                kernel.paired_gather_add(&b, &cols, &x, &mut got);
                prop_assert_eq!(bits(&got), bits(&want), "{:?}", kernel);
            }
        }

        /// The entering scan picks the plain loop's row on every kernel, with and without
        /// the scale, at every length (blocks of four and the tail), with ties (repeated
        /// slacks), free rows, and a `NaN` or infinite slack.
        #[test]
        fn entering_scan_picks_the_plain_loops_row(
            n in 0..40usize,
            seed in prop::collection::vec(-1.0..1.0f64, 40 * 3),
            ties in 0..4usize,
            poison in prop::option::of((0..40usize, prop::sample::select(vec![Real::NAN, Real::INFINITY, Real::NEG_INFINITY]))),
            tol in prop::sample::select(vec![1e-10, 0.3]),
        ) {
            let status: Vec<Bound> = seed[..n].iter().map(|v| match ((v + 1.0) * 1.5) as usize {
                0 => Bound::Lower,
                1 => Bound::Upper,
                _ => Bound::Free,
            }).collect();
            let mut slack: Vec<Real> = (0..n).map(|i| (seed[40 + i] * 4.0).round() / (1.0 + ties as Real)).collect();
            if let Some((i, v)) = poison {
                if n > 0 {
                    slack[i % n] = v;
                }
            }
            let scale: Vec<Real> = seed[80..80 + n].iter().map(|v| 0.5 + v.abs()).collect();
            for sc in [None, Some(&scale[..])] {
                let want = entering_plain(&status, &slack, sc, tol);
                for kernel in [Kernel::Portable, Kernel::detect(), Kernel::Avx2] {
                    prop_assert_eq!(kernel.entering(&status, &slack, sc, tol), want, "{:?}", kernel);
                }
            }
        }

        /// The fused linear term equals the product on `-0.0` expanded by sign
        /// (`d0 + 1 * t`, `d0 + (-1) * t`, the two-pass form) bit for bit, at every row count
        /// (blocks of 8 and 4 and single rows) and column count, and its scan is the scan of
        /// `d` (a NaN or infinity in `x` makes it not finite).
        #[test]
        fn paired_affine_equals_the_expanded_product(
            rows in 0..40usize,
            cols in 1..24usize,
            seed in prop::collection::vec(-1.0..1.0f64, 40 * 24 + 80 + 24),
            poison in prop::option::of((0..24usize, prop::sample::select(vec![Real::NAN, Real::INFINITY]))),
        ) {
            let a: Vec<Real> = seed[..rows * cols].iter().map(|v| v * 3.0).collect();
            let mut x = seed[40 * 24..40 * 24 + cols].to_vec();
            if let Some((j, v)) = poison {
                x[j % cols] = v;
            }
            let d0: Vec<Real> = seed[40 * 24 + 24..40 * 24 + 24 + 2 * rows].iter().map(|v| v * 7.0).collect();
            let mut t = vec![-0.0; rows];
            Kernel::Portable.matvec_add(&a, &x, &mut t);
            let mut want = vec![0.0; 2 * rows];
            for i in 0..2 * rows {
                let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
                want[i] = d0[i] + sign * t[i / 2];
            }
            let bits = |v: &[Real]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            for kernel in [Kernel::Portable, Kernel::detect(), Kernel::Avx2] {
                let (mut tw, mut d) = (vec![0.0; rows], vec![0.0; 2 * rows]);
                let scan = kernel.paired_affine(&a, &x, &d0, &mut tw, &mut d);
                let of = Scan::of(&want);
                prop_assert_eq!(scan.is_finite(), of.is_finite(), "{:?}", kernel);
                if of.is_finite() {
                    prop_assert_eq!(bits(&d), bits(&want), "{:?}", kernel);
                    prop_assert_eq!(scan.least, of.least, "{:?}", kernel);
                } else {
                    // (A NaN's sign and payload are not specified.)
                    let same = d.iter().zip(&want).all(|(g, w)| g.to_bits() == w.to_bits() || (g.is_nan() && w.is_nan()));
                    prop_assert!(same, "{:?}", kernel);
                }
            }
        }
    }
}
