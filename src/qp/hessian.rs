//! The dual Hessian `D = G H^-1 G'` as [`super::DualBoxQp`] stores it, and the only ways the
//! solver reads it: an entry `D_ij` (when a row enters the factor of the free set), a column
//! added to the slacks (`slack += D e_j t`, one multiplier moved) and a sum of columns (the
//! Newton step over the free set, the slacks recomputed from the nonzero multipliers).
//!
//! [`Hessian::Implicit`] stores no block of `D`: a [`DualColumns`] source computes a column
//! `B e_j` of the distinct block of sign pairs on demand, and a cache of a bounded number of
//! columns (least recently used out) keeps those of the rows in play. Its memory is
//! `(slots + 3) r + O(r)` doubles for `r = m/2` distinct rows (linear in the horizon),
//! against `r^2` for [`Hessian::Paired`]; the diagonal `B_jj` is kept whole (the entering
//! rules and the dependency test read it). Its columns round differently from a stored
//! block (they are the source's, not the set-up's), so it is used only where chosen
//! explicitly or from the horizon the MPC measured.

use super::kernel::Kernel;
use crate::Real;
use std::sync::{Arc, Mutex, MutexGuard};

/// A source of the columns of the distinct block `B` of a paired dual Hessian
/// (`D_{2i+a, 2j+b} = (-1)^(a+b) B_ij`, `B` symmetric positive semidefinite, `r x r`).
///
/// A column must be a deterministic function of `j` (the same bits every time it is
/// formed): the cache may drop a column and form it again.
pub trait DualColumns: std::fmt::Debug + Send + Sync {
    /// `r`, the number of distinct rows.
    fn size(&self) -> usize;
    /// Length of the workspace [`DualColumns::column`] needs.
    fn work_len(&self) -> usize;
    /// `out = B e_j` (`r` long), with `work` ([`DualColumns::work_len`] long) to spare;
    /// allocates nothing.
    fn column(&self, j: usize, work: &mut [Real], out: &mut [Real]);

    /// `out = B c` for a combination `c` of columns (`r` long) in about the time of one
    /// column, with `work` to spare, returning true; or false (the default: the solver then
    /// sums the columns one by one). A sum of many columns that are not cached (the slacks
    /// recomputed from every nonzero multiplier) is then one product instead of one
    /// column formed per multiplier.
    fn combine(&self, c: &[Real], work: &mut [Real], out: &mut [Real]) -> bool {
        let _ = (c, work, out);
        false
    }
}

/// Marks an empty slot or a column without one.
const NONE: u32 = u32::MAX;

/// The columns of [`Hessian::Implicit`] formed so far: `slots` of `r` doubles.
#[derive(Debug, Clone)]
struct Cache {
    cols: Vec<Real>,
    /// The column in each slot (`NONE`: empty).
    tag: Vec<u32>,
    /// The slot of each column (`NONE`: not cached).
    slot_of: Vec<u32>,
    /// The clock at each slot's last use (the least recent is replaced).
    used: Vec<u64>,
    clock: u64,
    work: Vec<Real>,
    /// A combination of columns and its product ([`DualColumns::combine`]), `r` each.
    coef: Vec<Real>,
    comb: Vec<Real>,
    /// Columns formed since construction (each a call of [`DualColumns::column`]).
    formed: u64,
}

/// `D` by its columns on demand ([`Hessian::Implicit`]). The cache is behind a mutex (the
/// solver reads `D` through `&self`; a solver stays `Send + Sync`), locked once per read of
/// `D` and never contended: a solver is used by one thread at a time.
#[derive(Debug)]
pub(super) struct Implicit {
    source: Arc<dyn DualColumns>,
    /// `B_jj`.
    diag: Vec<Real>,
    cache: Mutex<Cache>,
}

impl Clone for Implicit {
    fn clone(&self) -> Self {
        Implicit {
            source: self.source.clone(),
            diag: self.diag.clone(),
            cache: Mutex::new(self.lock().clone()),
        }
    }
}

impl Implicit {
    /// `slots >= 1` cached columns.
    pub(super) fn new(source: Arc<dyn DualColumns>, diag: Vec<Real>, slots: usize) -> Self {
        let r = source.size();
        assert_eq!(
            diag.len(),
            r,
            "the diagonal must have one entry per distinct row"
        );
        let slots = slots.clamp(1, r.max(1));
        let cache = Cache {
            cols: vec![0.0; slots * r],
            tag: vec![NONE; slots],
            slot_of: vec![NONE; r],
            used: vec![0; slots],
            clock: 0,
            work: vec![0.0; source.work_len()],
            coef: vec![0.0; r],
            comb: vec![0.0; r],
            formed: 0,
        };
        Implicit {
            source,
            diag,
            cache: Mutex::new(cache),
        }
    }

    /// The cache (a poisoned lock is taken over: the cache is valid between any two of its
    /// operations, and a column is written whole before it is tagged).
    fn lock(&self) -> MutexGuard<'_, Cache> {
        self.cache.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Calls `f` with column `j` of `B` (formed into the least recently used slot if it is
    /// not cached).
    #[inline]
    fn with_column<T>(&self, j: usize, f: impl FnOnce(&[Real]) -> T) -> T {
        let mut c = self.lock();
        let c = &mut *c;
        let r = self.diag.len();
        c.clock += 1;
        let slot = match c.slot_of[j] {
            NONE => {
                let (mut s, mut oldest) = (0, u64::MAX);
                for (k, &u) in c.used.iter().enumerate() {
                    if u < oldest {
                        (s, oldest) = (k, u);
                    }
                }
                if c.tag[s] != NONE {
                    c.slot_of[c.tag[s] as usize] = NONE;
                    c.tag[s] = NONE;
                }
                self.source
                    .column(j, &mut c.work, &mut c.cols[s * r..(s + 1) * r]);
                c.formed += 1;
                c.tag[s] = j as u32;
                c.slot_of[j] = s as u32;
                s
            }
            s => s as usize,
        };
        c.used[slot] = c.clock;
        f(&c.cols[slot * r..(slot + 1) * r])
    }

    /// `y_{2i} += B_ij t`, `y_{2i+1} -= B_ij t` for the column `c` of `D` (`t` signed for an
    /// odd `c`).
    #[inline]
    fn add(&self, c: usize, x: Real, y: &mut [Real]) {
        let t = if c % 2 == 0 { x } else { -x };
        self.with_column(c / 2, |col| {
            for (pair, &b) in y.chunks_exact_mut(2).zip(col) {
                let p = b * t;
                pair[0] += p;
                pair[1] -= p;
            }
        });
    }

    /// `y += sum_k D[:, cols[k]] x[k]`: the cached columns one by one, the others (when
    /// there are two or more and the source combines) as one product `B c`.
    fn add_columns(&self, cols: &[usize], x: &[Real], y: &mut [Real]) {
        let mut guard = self.lock();
        let uncached = cols
            .iter()
            .filter(|&&j| guard.slot_of[j / 2] == NONE)
            .count();
        if uncached >= 2 {
            let c = &mut *guard;
            c.coef.fill(0.0);
            for (&j, &t) in cols.iter().zip(x) {
                if c.slot_of[j / 2] == NONE {
                    c.coef[j / 2] += if j % 2 == 0 { t } else { -t };
                }
            }
            if self.source.combine(&c.coef, &mut c.work, &mut c.comb) {
                for (pair, &p) in y.chunks_exact_mut(2).zip(&c.comb) {
                    pair[0] += p;
                    pair[1] -= p;
                }
                for (&j, &t) in cols.iter().zip(x) {
                    let cached = c.slot_of[j / 2] != NONE;
                    if cached {
                        let (s, r) = (c.slot_of[j / 2] as usize, self.diag.len());
                        let t = if j % 2 == 0 { t } else { -t };
                        for (pair, &b) in y.chunks_exact_mut(2).zip(&c.cols[s * r..(s + 1) * r]) {
                            let p = b * t;
                            pair[0] += p;
                            pair[1] -= p;
                        }
                    }
                }
                return;
            }
        }
        drop(guard);
        for (&j, &t) in cols.iter().zip(x) {
            self.add(j, t, y);
        }
    }

    fn heap_bytes(&self) -> usize {
        let c = self.lock();
        let f = std::mem::size_of::<Real>();
        f * (self.diag.capacity()
            + c.cols.capacity()
            + c.work.capacity()
            + c.used.capacity()
            + c.coef.capacity()
            + c.comb.capacity())
            + std::mem::size_of::<u32>() * (c.tag.capacity() + c.slot_of.capacity())
    }
}

/// The dual Hessian as the solver stores it.
#[derive(Debug, Clone)]
pub(super) enum Hessian {
    /// `D` row-major, `m x m`.
    Dense(Vec<Real>),
    /// Rows and columns in sign pairs (rows `2i`, `2i + 1` of `G` are a row and its
    /// negation, the two sides of a bound): `D_{2i+a, 2j+b} = (-1)^(a+b) B_ij`, the
    /// distinct block `B` row-major, `m/2 x m/2` (a quarter of the memory). A negation is
    /// exact, so every product and sum the solver forms is the dense one bit for bit.
    Paired(Vec<Real>),
    /// Rows and columns in sign pairs as [`Hessian::Paired`], the columns of `B` formed on
    /// demand by a [`DualColumns`] source and cached in a bounded number of slots.
    Implicit(Implicit),
}

/// The distinct block `B` of a row-major `m x m` matrix whose rows and columns come in
/// exact sign pairs (`D_{2i+1, j} = -D_{2i, j}` and `D_{i, 2j+1} = -D_{i, 2j}`, compared on
/// their bits), or `None`.
pub(super) fn paired_block(dmat: &[Real], m: usize) -> Option<Vec<Real>> {
    if m == 0 || m % 2 != 0 {
        return None;
    }
    let neg = |a: Real, b: Real| (-a).to_bits() == b.to_bits();
    for i in (0..m).step_by(2) {
        let (even, odd) = (&dmat[i * m..(i + 1) * m], &dmat[(i + 1) * m..(i + 2) * m]);
        let rows = even.iter().zip(odd).all(|(&a, &b)| neg(a, b));
        let cols = even.chunks_exact(2).all(|p| neg(p[0], p[1]));
        if !(rows && cols) {
            return None;
        }
    }
    let r = m / 2;
    let mut b = Vec::with_capacity(r * r);
    for i in 0..r {
        b.extend(dmat[2 * i * m..(2 * i + 1) * m].iter().step_by(2));
    }
    Some(b)
}

impl Hessian {
    /// `D_ij` of the `m x m` `D`.
    #[inline]
    pub(super) fn entry(&self, m: usize, i: usize, j: usize) -> Real {
        match self {
            Hessian::Dense(v) => v[i * m + j],
            Hessian::Paired(b) => {
                let x = b[(i / 2) * (m / 2) + j / 2];
                if (i ^ j) & 1 == 0 {
                    x
                } else {
                    -x
                }
            }
            Hessian::Implicit(h) => {
                let (p, q) = (i / 2, j / 2);
                let x = if p == q {
                    h.diag[p]
                } else {
                    h.with_column(q, |col| col[p])
                };
                if (i ^ j) & 1 == 0 {
                    x
                } else {
                    -x
                }
            }
        }
    }

    /// `col[c] = D_(rows[c]), i` for every `c` (one match on the storage, not one per
    /// entry; the same entries as [`Hessian::entry`]).
    #[inline]
    pub(super) fn gather_column(&self, m: usize, i: usize, rows: &[usize], col: &mut [Real]) {
        let sign = |j: usize, x: Real| if (i ^ j) & 1 == 0 { x } else { -x };
        match self {
            Hessian::Dense(v) => {
                for (c, &j) in col.iter_mut().zip(rows) {
                    *c = v[j * m + i];
                }
            }
            Hessian::Paired(b) => {
                let (r, half) = (m / 2, i / 2);
                for (c, &j) in col.iter_mut().zip(rows) {
                    *c = sign(j, b[(j / 2) * r + half]);
                }
            }
            Hessian::Implicit(h) => {
                let half = i / 2;
                h.with_column(half, |b| {
                    for (c, &j) in col.iter_mut().zip(rows) {
                        let x = if j / 2 == half {
                            h.diag[half]
                        } else {
                            b[j / 2]
                        };
                        *c = sign(j, x);
                    }
                })
            }
        }
    }

    /// `y += D e_j t` (row `j` of the symmetric `D`: contiguous), `t != 0`.
    #[inline]
    pub(super) fn add_column(&self, kernel: Kernel, j: usize, t: Real, y: &mut [Real]) {
        let m = y.len();
        match self {
            Hessian::Dense(v) => kernel.axpy(&v[j * m..(j + 1) * m], t, y),
            Hessian::Paired(b) => kernel.paired_gather_add(b, &[j], &[t], y),
            Hessian::Implicit(h) => h.add(j, t, y),
        }
    }

    /// `y += sum_k D[:, cols[k]] x[k]` (rows of the symmetric `D`, which are its columns), in
    /// the order of `cols` (the same operations bit for bit on the dense and paired storage).
    #[inline]
    pub(super) fn add_columns(&self, kernel: Kernel, cols: &[usize], x: &[Real], y: &mut [Real]) {
        match self {
            Hessian::Dense(v) => kernel.gather_add(v, cols, x, y),
            Hessian::Paired(b) => kernel.paired_gather_add(b, cols, x, y),
            Hessian::Implicit(h) => h.add_columns(cols, x, y),
        }
    }

    /// Whether `D` is stored as its distinct block of sign pairs.
    pub(super) fn is_paired(&self) -> bool {
        matches!(self, Hessian::Paired(_))
    }

    /// Whether `D` is formed on demand ([`Hessian::Implicit`]).
    pub(super) fn is_implicit(&self) -> bool {
        matches!(self, Hessian::Implicit(_))
    }

    /// Columns the implicit storage has formed since construction (0 for a stored `D`).
    pub(super) fn columns_formed(&self) -> u64 {
        match self {
            Hessian::Implicit(h) => h.lock().formed,
            _ => 0,
        }
    }

    /// Bytes of the storage (capacities).
    pub(super) fn heap_bytes(&self) -> usize {
        let f = std::mem::size_of::<Real>();
        match self {
            Hessian::Dense(v) | Hessian::Paired(v) => f * v.capacity(),
            Hessian::Implicit(h) => h.heap_bytes(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qp::{DualBoxQp, QpSettings};
    use proptest::prelude::*;

    /// Columns read from a stored `B` (row-major `r x r`, symmetric).
    #[derive(Debug)]
    struct Stored {
        b: Vec<Real>,
        r: usize,
    }

    impl DualColumns for Stored {
        fn size(&self) -> usize {
            self.r
        }
        fn work_len(&self) -> usize {
            1
        }
        fn column(&self, j: usize, work: &mut [Real], out: &mut [Real]) {
            work[0] = 0.0;
            out.copy_from_slice(&self.b[j * self.r..(j + 1) * self.r]);
        }
    }

    proptest! {
        /// With the columns of a stored `B`, the implicit storage solves bit for bit as the
        /// paired one (status, iterations, multipliers, slacks, bounds) over warm-started
        /// rounds, with a cache of 1, 2 or every column: the cache (slots replaced, columns
        /// formed again) never changes a result. A cache of every column forms each at most
        /// once, and the implicit storage is smaller than the paired block.
        #[test]
        fn implicit_storage_solves_as_the_paired(
            g in prop::collection::vec(-1.0..1.0f64, 16 * 6),
            dvals in prop::collection::vec(-1.0..1.0f64, 4 * 32),
        ) {
            let (r, nz) = (16, 6);
            let m = 2 * r;
            let mut b = vec![0.0; r * r];
            for i in 0..r {
                for j in 0..r {
                    b[i * r + j] = (0..nz).map(|c| g[i * nz + c] * g[j * nz + c]).sum::<Real>()
                        + if i == j { 1e-3 } else { 0.0 };
                }
            }
            let diag: Vec<Real> = (0..r).map(|i| b[i * r + i]).collect();
            let upper: Vec<Real> = (0..m)
                .map(|i| if i % 4 < 2 { 2.0 } else { Real::INFINITY })
                .collect();
            let settings = QpSettings::default();
            let source: Arc<dyn DualColumns> = Arc::new(Stored { b: b.clone(), r });
            let mut paired = DualBoxQp::paired(b, upper.clone(), nz, settings);
            let mut implicit: Vec<DualBoxQp> = [1, 2, r]
                .iter()
                .map(|&s| DualBoxQp::implicit(source.clone(), diag.clone(), s, upper.clone(), nz, settings))
                .collect();
            let bits = |v: &[Real]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let mut d = vec![0.0; m];
            for round in 0..4 {
                for i in 0..r {
                    let (t, e) = (dvals[32 * round + 2 * i] * 3.0, dvals[32 * round + 2 * i + 1].abs());
                    (d[2 * i], d[2 * i + 1]) = (1.0 + e - t, 1.0 + e + t);
                }
                let a = paired.solve(&d);
                for other in &mut implicit {
                    prop_assert!(other.is_implicit() && !other.is_paired());
                    let o = other.solve(&d);
                    prop_assert_eq!(a, o);
                    prop_assert_eq!(bits(paired.lambda()), bits(other.lambda()));
                    prop_assert_eq!(bits(paired.slack()), bits(other.slack()));
                    prop_assert_eq!(paired.bounds(), other.bounds());
                }
            }
            prop_assert!(implicit[2].columns_formed() <= r as u64);
            prop_assert!(implicit[0].heap_bytes() < paired.heap_bytes());
        }
    }
}
