//! A deterministic, mergeable streaming quantile sketch with a computed rank-error bound
//! (a compactor hierarchy in the manner of Manku, Rajagopalan and Lindsay 1998, "Approximate
//! medians and other quantiles in one pass and with limited memory"; KLL's compactors
//! without its random offsets, so the result is a function of the input order alone).
//!
//! Level `h` holds values of weight `2^h`. A value enters level 0; when a level holds more
//! than `k` values it is *compacted*: sorted, and of its first `2 floor(len / 2)` values every
//! other one (offset 0 or 1, alternating with the level's compaction count) moves up with
//! twice the weight, the others are dropped (an odd last value stays). For any `v` the
//! weighted count of kept values `<= v` then differs from the count before by at most the
//! level's weight `2^h`, so with `c_h` compactions at level `h` the sketch's rank of every
//! value is within
//!
//! `E = sum_h c_h 2^h` (at most `N floor(log2(N / k) + 1) / k`, `N` values pushed)
//!
//! of the exact rank `#{x_i <= v}` ([`QuantileSketch::rank_error_bound`], kept exactly).
//! Up to `k` values nothing is compacted (`E = 0`): the sketch is the sorted data and its
//! quantiles are the exact type-7 quantiles. Memory: at most `k` values per level after
//! each push (a level is allocated once with room for `3 k / 2 + 1`: 12 KB at `k = 1024`)
//! and `floor(log2(N / k)) + 2` levels: independent of `N` but for that logarithm (at the
//! 2^40 samples a campaign may have, 32 levels).
//!
//! [`QuantileSketch::merge`] appends another sketch's levels to this one's and compacts; the
//! bound adds (`E = E_a + E_b +` the new compactions). The campaign report feeds its sketches
//! in sample order only (a merged campaign replays its shards' rows in order), so sharding
//! never changes a file.

use crate::Real;

/// Values a level holds before it is compacted, for the campaign report.
pub const SKETCH_K: usize = 1024;

/// The sketch (module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct QuantileSketch {
    k: usize,
    levels: Vec<Vec<Real>>,
    compactions: Vec<u64>,
    n: u64,
}

impl QuantileSketch {
    /// An empty sketch compacting levels above `k` values (`k` at least 2, made even).
    pub fn new(k: usize) -> Self {
        QuantileSketch {
            k: (k.max(2) + 1) & !1,
            levels: vec![],
            compactions: vec![],
            n: 0,
        }
    }

    /// Adds a value (callers give finite values; a NaN would sort above every number).
    pub fn push(&mut self, v: Real) {
        if self.levels.is_empty() {
            self.add_level();
        }
        self.levels[0].push(v);
        self.n += 1;
        if self.levels[0].len() > self.k {
            self.compact_from(0);
        }
    }

    /// Adds every value of `other` (same `k` or not): the bound is the sum of both bounds
    /// and of the compactions the merge makes.
    pub fn merge(&mut self, other: &QuantileSketch) {
        while self.levels.len() < other.levels.len() {
            self.add_level();
        }
        for (h, l) in other.levels.iter().enumerate() {
            self.levels[h].extend_from_slice(l);
            self.compactions[h] += other.compactions[h];
        }
        self.n += other.n;
        self.compact_from(0);
    }

    /// A new top level, with room for the `3 k / 2` values a level can hold in a stream
    /// (at most `k`, and `k / 2` from below before it compacts), so it never reallocates.
    fn add_level(&mut self) {
        self.levels.push(Vec::with_capacity(3 * self.k / 2 + 1));
        self.compactions.push(0);
    }

    fn compact_from(&mut self, from: usize) {
        let mut h = from;
        while h < self.levels.len() {
            if self.levels[h].len() > self.k {
                let mut level = std::mem::take(&mut self.levels[h]);
                level.sort_by(|a, b| a.total_cmp(b));
                let even = level.len() & !1;
                let offset = (self.compactions[h] % 2) as usize;
                let up: Vec<Real> = level[..even]
                    .iter()
                    .skip(offset)
                    .step_by(2)
                    .copied()
                    .collect();
                let rest = level.len() - even;
                level.drain(..even);
                debug_assert_eq!(level.len(), rest);
                self.levels[h] = level;
                self.compactions[h] += 1;
                if h + 1 == self.levels.len() {
                    self.add_level();
                }
                self.levels[h + 1].extend_from_slice(&up);
            }
            h += 1;
        }
    }

    /// Values pushed.
    pub fn len(&self) -> u64 {
        self.n
    }

    /// No value pushed.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// `k`.
    pub fn k(&self) -> usize {
        self.k
    }

    /// Nothing compacted: ranks and quantiles are exact.
    pub fn is_exact(&self) -> bool {
        self.compactions.iter().all(|&c| c == 0)
    }

    /// `E = sum_h c_h 2^h`: every rank the sketch gives is within `E` of the exact one.
    pub fn rank_error_bound(&self) -> u64 {
        self.compactions
            .iter()
            .enumerate()
            .map(|(h, &c)| c << h)
            .sum()
    }

    /// Values held (the memory, in `f64`s).
    pub fn retained(&self) -> usize {
        self.levels.iter().map(Vec::len).sum()
    }

    /// The held values sorted with their cumulative weights, to query.
    pub fn sorted(&self) -> SortedSketch {
        let mut items: Vec<(Real, u64)> = self
            .levels
            .iter()
            .enumerate()
            .flat_map(|(h, l)| l.iter().map(move |&v| (v, 1u64 << h)))
            .collect();
        items.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut total = 0;
        let mut values = Vec::with_capacity(items.len());
        let mut cum = Vec::with_capacity(items.len());
        for (v, w) in items {
            total += w;
            values.push(v);
            cum.push(total);
        }
        SortedSketch {
            values,
            cum,
            n: self.n,
            error: self.rank_error_bound(),
        }
    }
}

/// A sketch's values in order with their cumulative weights ([`QuantileSketch::sorted`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SortedSketch {
    values: Vec<Real>,
    /// `cum[i]`: the weight of `values[..=i]`.
    cum: Vec<u64>,
    n: u64,
    error: u64,
}

impl SortedSketch {
    /// Values summarized.
    pub fn len(&self) -> u64 {
        self.n
    }

    /// No value.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The sketch's rank-error bound `E`.
    pub fn rank_error_bound(&self) -> u64 {
        self.error
    }

    /// The value of 0-based rank `j` (`j < len`): the first held value whose cumulative
    /// weight exceeds `j` (the `j`-th order statistic when exact, else a value whose exact
    /// rank is within `E` of `j`).
    pub fn at_rank(&self, j: u64) -> Real {
        let i = self.cum.partition_point(|&c| c <= j);
        self.values[i.min(self.values.len() - 1)]
    }

    /// Type-7 quantile (linear interpolation between the values of ranks `floor(h)` and
    /// `floor(h) + 1`, `h = (n - 1) q`); `NaN` when empty. Exact when the sketch is.
    pub fn quantile(&self, q: Real) -> Real {
        match self.n {
            0 => Real::NAN,
            1 => self.values[0],
            n => {
                let h = (n - 1) as Real * q.clamp(0.0, 1.0);
                let lo = h.floor() as u64;
                let hi = (lo + 1).min(n - 1);
                let (a, b) = (self.at_rank(lo), self.at_rank(hi));
                a + (h - lo as Real) * (b - a)
            }
        }
    }

    /// Weight of the held values below `v` and at `v`.
    fn counts(&self, v: Real) -> (u64, u64) {
        // Numeric comparison (`-0 = 0`, as the mid-ranks of `stats::ranks`); the values are
        // sorted by `total_cmp`, which orders finite numbers the same way.
        let lo = self.values.partition_point(|x| *x < v);
        let hi = self.values.partition_point(|x| *x <= v);
        let below = if lo == 0 { 0 } else { self.cum[lo - 1] };
        let at = if hi == 0 { 0 } else { self.cum[hi - 1] } - below;
        (below, at)
    }

    /// Mid-rank of `v` (1-based, ties averaged: `#{x < v} + (#{x = v} + 1) / 2`), as the
    /// exact mid-rank of a value of the data when the sketch is exact.
    pub fn mid_rank(&self, v: Real) -> Real {
        let (below, at) = self.counts(v);
        below as Real + (at as Real + 1.0) / 2.0
    }

    /// `m` values at evenly spaced ranks `floor((2 j + 1) n / (2 m))`, `j < m` (every value,
    /// in order, when `m >= n` and the sketch is exact): an ECDF of `m` equal steps within
    /// `1 / (2 m) + E / n` of the exact one.
    pub fn spread(&self, m: usize) -> Vec<Real> {
        if self.n == 0 {
            return vec![];
        }
        let m = m.max(1) as u64;
        let m = if self.error == 0 { m.min(self.n) } else { m };
        (0..m)
            .map(|j| self.at_rank(((2 * j + 1) * self.n) / (2 * m)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign::stats::quantile;
    use proptest::prelude::*;

    fn exact_rank(sorted: &[Real], v: Real) -> u64 {
        sorted.partition_point(|x| *x <= v) as u64
    }

    /// The sketch's count of values `<= v`.
    fn sketch_rank(s: &SortedSketch, v: Real) -> u64 {
        let (below, at) = s.counts(v);
        below + at
    }

    #[test]
    fn exact_up_to_k_values_and_type7_quantiles() {
        let mut s = QuantileSketch::new(64);
        let mut st = crate::random::Stream::new(1, 0, "test-sketch");
        let v: Vec<Real> = (0..64).map(|_| st.normal()).collect();
        for &x in &v {
            s.push(x);
        }
        assert!(s.is_exact());
        let mut sorted = v.clone();
        sorted.sort_by(|a, b| a.total_cmp(b));
        let q = s.sorted();
        for p in [0.0, 0.05, 0.3, 0.5, 0.95, 1.0] {
            assert_eq!(q.quantile(p), quantile(&sorted, p));
        }
        assert_eq!(q.spread(1000), sorted);
        assert_eq!(
            q.mid_rank(sorted[10]),
            crate::campaign::stats::ranks(&v)[v.iter().position(|&x| x == sorted[10]).unwrap()]
        );
        s.push(1.0);
        assert!(!s.is_exact());
        // Signed zeros are one value, as in the mid-ranks of `stats::ranks`.
        let mut z = QuantileSketch::new(8);
        for x in [0.0, -0.0, 1.0, -0.0] {
            z.push(x);
        }
        let q = z.sorted();
        assert_eq!(q.mid_rank(0.0), 2.0);
        assert_eq!(q.mid_rank(-0.0), 2.0);
        assert_eq!(sketch_rank(&q, 0.0), 3);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// Every rank within the sketch's own bound of the exact rank, the bound within the
        /// documented `N floor(log2(N/k) + 1) / k`, for streams and merges, with ties.
        #[test]
        fn ranks_within_the_bound(
            seed in 0u64..1000,
            n in 1usize..6000,
            k in 2usize..80,
            ties in 0u32..3,
            split in 0.0f64..1.0,
        ) {
            let mut st = crate::random::Stream::new(seed, 0, "test-sketch");
            let v: Vec<Real> = (0..n)
                .map(|_| {
                    let x = st.normal();
                    if ties > 0 { (x * 3.0).round() } else { x }
                })
                .collect();
            let cut = (split * n as Real) as usize;
            let mut a = QuantileSketch::new(k);
            let mut b = QuantileSketch::new(k);
            for &x in &v[..cut] { a.push(x); }
            for &x in &v[cut..] { b.push(x); }
            let mut whole = QuantileSketch::new(k);
            for &x in &v { whole.push(x); }
            a.merge(&b);
            let mut sorted = v.clone();
            sorted.sort_by(|x, y| x.total_cmp(y));
            for s in [&whole, &a] {
                prop_assert_eq!(s.len(), n as u64);
                let kk = s.k() as Real;
                let levels = ((n as Real / kk).log2().floor() + 1.0).max(1.0);
                let q = s.sorted();
                let e = q.rank_error_bound();
                if s.is_exact() { prop_assert_eq!(e, 0); }
                let bound = n as Real * levels / kk;
                // The merge adds the parts' bounds: each part within its own form.
                if std::ptr::eq(s, &whole) {
                    prop_assert!(e as Real <= bound + 1e-9, "E = {} > {}", e, bound);
                    prop_assert!(s.retained() <= (s.k() + 1) * (levels as usize + 1));
                }
                for &x in sorted.iter().step_by(7).chain([sorted[0] - 1.0, sorted[n - 1]].iter()) {
                    let (r, rs) = (exact_rank(&sorted, x), sketch_rank(&q, x));
                    prop_assert!(r.abs_diff(rs) <= e, "v {}: exact {} sketch {} E {}", x, r, rs, e);
                }
                for p in [0.05, 0.5, 0.95] {
                    let got = q.quantile(p);
                    let j = ((n - 1) as Real * p).floor() as u64;
                    // The returned value lies between the order statistics E ranks away.
                    let lo = sorted[j.saturating_sub(e) as usize];
                    let hi = sorted[((j + 1 + e) as usize).min(n - 1)];
                    prop_assert!(got >= lo && got <= hi, "q {}: {} not in [{}, {}]", p, got, lo, hi);
                }
            }
            // Deterministic: the same stream gives the same sketch.
            let mut again = QuantileSketch::new(k);
            for &x in &v { again.push(x); }
            prop_assert_eq!(again, whole);
        }
    }
}
