//! The dual Hessian `D = G H^-1 G'` as [`super::DualBoxQp`] stores it, and the only ways the
//! solver reads it: an entry `D_ij` (when a row enters the factor of the free set), a column
//! added to the slacks (`slack += D e_j t`, one multiplier moved) and a sum of columns (the
//! Newton step over the free set, the slacks recomputed from the nonzero multipliers).

use super::kernel::Kernel;
use crate::Real;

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
        }
    }

    /// `y += D e_j t` (row `j` of the symmetric `D`: contiguous), `t != 0`.
    #[inline]
    pub(super) fn add_column(&self, kernel: Kernel, j: usize, t: Real, y: &mut [Real]) {
        let m = y.len();
        match self {
            Hessian::Dense(v) => kernel.axpy(&v[j * m..(j + 1) * m], t, y),
            Hessian::Paired(b) => kernel.paired_gather_add(b, &[j], &[t], y),
        }
    }

    /// `y += sum_k D[:, cols[k]] x[k]` (rows of the symmetric `D`, which are its columns), in
    /// the order of `cols` (the same operations bit for bit on the dense and paired storage).
    #[inline]
    pub(super) fn add_columns(&self, kernel: Kernel, cols: &[usize], x: &[Real], y: &mut [Real]) {
        match self {
            Hessian::Dense(v) => kernel.gather_add(v, cols, x, y),
            Hessian::Paired(b) => kernel.paired_gather_add(b, cols, x, y),
        }
    }

    /// Whether `D` is stored as its distinct block of sign pairs.
    pub(super) fn is_paired(&self) -> bool {
        matches!(self, Hessian::Paired(_))
    }

    /// Bytes of the storage (capacities).
    pub(super) fn heap_bytes(&self) -> usize {
        let f = std::mem::size_of::<Real>();
        match self {
            Hessian::Dense(v) | Hessian::Paired(v) => f * v.capacity(),
        }
    }
}
