//! The team's condensed prediction, split by drone.
//!
//! ```text
//! X_k = A^k X_0 + sum_{j<k} A^(k-1-j) B U_j,   k = 1..N
//! E   = stack_k (X_k - X_ref) = Phi X_0 - 1 (x) X_ref + sum_i Gamma_i U_i
//! Gamma_i: column j, stage k  =  A^(k-1-j) b_i  (j < k),  b_i = column i of B
//! ```
//!
//! Drone `i` owns the Markov parameters `A^t b_i` (its input's effect on every predicted
//! state) and the columns of `Phi` of the states it measures. Products with `Gamma_i` are
//! convolutions with the Markov parameters, `O(n N^2)` flops, no `nN x N` matrix stored.

use crate::lti::DiscreteSs;
use crate::Real;
use nalgebra::DMatrix;

/// The condensed prediction of a team model over horizon `N`.
#[derive(Debug, Clone)]
pub struct TeamPrediction {
    /// Number of states `n`.
    pub n: usize,
    /// Number of inputs (drones) `M`.
    pub m: usize,
    /// Horizon `N`.
    pub horizon: usize,
    /// `Phi` (`nN x n`): stage `k` (rows `(k-1) n ..`) is `A^k`.
    pub phi: DMatrix<Real>,
    /// Markov parameters per drone: `markov[i]` is `n x N`, column `t` is `A^t b_i`.
    pub markov: Vec<DMatrix<Real>>,
}

impl TeamPrediction {
    /// The prediction of `sys` over `horizon` stages.
    pub fn new(sys: &DiscreteSs, horizon: usize) -> Self {
        let (n, m) = (sys.a.nrows(), sys.b.ncols());
        let mut phi = DMatrix::zeros(n * horizon, n);
        let mut p = sys.a.clone();
        for k in 0..horizon {
            phi.view_mut((k * n, 0), (n, n)).copy_from(&p);
            p = &sys.a * &p;
        }
        let markov = (0..m)
            .map(|i| {
                let mut mk = DMatrix::zeros(n, horizon);
                let mut v = sys.b.column(i).into_owned();
                for t in 0..horizon {
                    mk.set_column(t, &v);
                    v = &sys.a * &v;
                }
                mk
            })
            .collect();
        TeamPrediction {
            n,
            m,
            horizon,
            phi,
            markov,
        }
    }

    /// `out = Gamma_i u` (`out`: `nN`, `u`: `N`).
    pub fn apply(&self, i: usize, u: &[Real], out: &mut [Real]) {
        let (n, nh) = (self.n, self.horizon);
        let mk = self.markov[i].as_slice();
        out.fill(0.0);
        for k in 1..=nh {
            let row = &mut out[(k - 1) * n..k * n];
            for (j, &uj) in u.iter().enumerate().take(k) {
                if uj != 0.0 {
                    let col = &mk[(k - 1 - j) * n..(k - j) * n];
                    for (r, &c) in row.iter_mut().zip(col) {
                        *r += c * uj;
                    }
                }
            }
        }
    }

    /// `out = Gamma_i' v` (`v`: `nN`, `out`: `N`).
    pub fn apply_transpose(&self, i: usize, v: &[Real], out: &mut [Real]) {
        markov_transpose(self.markov[i].as_slice(), self.n, self.horizon, v, out);
    }

    /// `Gamma_i' W Gamma_i` (`N x N`) for the diagonal stage weight `w` (length `n`).
    pub fn gram(&self, i: usize, w: &[Real]) -> DMatrix<Real> {
        let (n, nh) = (self.n, self.horizon);
        let mk = &self.markov[i];
        // c[(a, b)] = m_a' W m_b
        let mut c = DMatrix::zeros(nh, nh);
        for a in 0..nh {
            for b in a..nh {
                let s: Real = (0..n).map(|r| mk[(r, a)] * w[r] * mk[(r, b)]).sum();
                c[(a, b)] = s;
                c[(b, a)] = s;
            }
        }
        markov_gram(&c, nh)
    }

    /// Rows of `Gamma_i` at state `index` (`N x N`, lower triangular): stage `k`, input `j`.
    pub fn rows_of(&self, i: usize, index: usize) -> DMatrix<Real> {
        let nh = self.horizon;
        let mut g = DMatrix::zeros(nh, nh);
        for k in 1..=nh {
            for j in 0..k {
                g[(k - 1, j)] = self.markov[i][(index, k - 1 - j)];
            }
        }
        g
    }
}

/// The transposed convolution with Markov parameters of `block` rows:
/// `out_j = sum_{j < k <= N} m_{k-1-j}' v_k` over the horizon `N = nh`, with `m_t` the
/// `t`-th column-major block of `mk` and `v_k` the `k`-th block of `v` (`N block` long).
pub(super) fn markov_transpose(mk: &[Real], block: usize, nh: usize, v: &[Real], out: &mut [Real]) {
    for (j, o) in out.iter_mut().enumerate() {
        let mut s = 0.0;
        for k in j + 1..=nh {
            let col = &mk[(k - 1 - j) * block..(k - j) * block];
            let vk = &v[(k - 1) * block..k * block];
            s += col.iter().zip(vk).map(|(a, b)| a * b).sum::<Real>();
        }
        *o = s;
    }
}

/// `Gamma' W Gamma` (`N x N`) from the Markov parameters' products `c[(a, b)] = m_a' W m_b`:
/// entry `(j, l)` is `sum_{d < N - max(j, l)} c[(d + max(j, l) - j, d + max(j, l) - l)]`.
pub(super) fn markov_gram(c: &DMatrix<Real>, nh: usize) -> DMatrix<Real> {
    let mut g = DMatrix::zeros(nh, nh);
    for j in 0..nh {
        for l in j..nh {
            let top = j.max(l);
            let s: Real = (0..nh - top).map(|d| c[(d + top - j, d + top - l)]).sum();
            g[(j, l)] = s;
            g[(l, j)] = s;
        }
    }
    g
}
