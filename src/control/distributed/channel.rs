//! The team's condensed prediction through a channel of fixed dimension: a drone's
//! products cost the same whatever the team size (issue 14).
//!
//! # The structure
//!
//! The exact model's linearization in the study's coordinates (`Linearization::full` of
//! [`crate::model::Multibody`]) is built from the orthonormal basis `N` of the motions the
//! constraints allow (`nq x dof`, `dof = 4` on the exact model for any number of drones: the
//! beam's three and the ball's one) and lets every other motion decay at `w`
//! ([`crate::model::CONSTRAINT_DECAY`]); with `P = I - N N'`,
//!
//! ```text
//! A_c = [[N Av N' - 2w P, N Aq N' - w^2 P], [I, 0]],   B_c = [[N Bu], [0]]
//!     = Lambda_c + V D_c V',   Lambda_c = [[-2w, -w^2], [1, 0]] (x) I_nq,   V = I_2 (x) N
//! ```
//!
//! `Lambda_c` is one `2 x 2` block on every coordinate (so block diagonal over the drones'
//! states and the ball's), `V` has `q = 2 dof = 8` orthonormal columns and `Lambda_c`
//! commutes with `V V'`. The zero-order hold keeps all of it:
//!
//! ```text
//! A = exp(A_c Ts) = Lambda + V D V',   B = V B_r,   Lambda V = V Lambda_r,   Lambda' V = V Lambda_r'
//! A^k = Lambda^k + V (A_r^k - Lambda_r^k) V',   A_r = V' A V,  Lambda_r = V' Lambda V
//! ```
//!
//! (`A = Lambda P + V A_r V'` acts on two orthogonal invariant subspaces.) So drone `j`'s
//! rows of `A^k` reach drone `i`'s states only through the `q`-dimensional channel
//! `V_i' x_i` (`V_i`: the rows of `V` at drone `i`'s states), and the prediction is
//!
//! ```text
//! E_k = X_k - X_ref = L_k + V W_k,        L_k = Lambda^k X_0 - X_ref  (block by block: local)
//! W_k = sum_i c_i,k,   c_i,k = G_k V_i' x_i + sum_{j<k} A_r^(k-1-j) b_r,i u_i,j,   G_k = A_r^k - Lambda_r^k
//! E'QE = sum_k W_k' (V'QV) W_k + 2 h_k' W_k + L_k'QL_k,   h_k = sum_i V_i' Q_i L_i,k
//! Gamma_i' Q E = Gamma_r,i' y,   y_k = (V'QV) W_k + h_k,   Gamma_r,i' Q_r Gamma_r,i = Gamma_i' Q Gamma_i
//! ```
//!
//! with the ball's two states a block of their own (every drone reads them; the load's part
//! of `W` enters as a share, as the agents split `Phi_L X_L / M` today). Per drone and
//! round: `c_i` (`q N^2 / 2` flops), its own rows `E_i` (`4 (4 + q) N`), the gradient
//! (`q N^2 / 2 + q^2 N`), against `n N^2 / 2` each through [`super::TeamPrediction`]
//! (`n = 2 + 4M`); the team shares `W` and `h` (`q N` numbers each) instead of `E` (`n N`).
//!
//! # The construction (from the discrete model alone)
//!
//! [`ChannelPrediction::new`] does not use the physics above; it finds the structure in any
//! [`DiscreteSs`] of the study's layout and checks it:
//!
//! 1. `V`: the reachable subspace `span(B, AB, A^2 B, ..)`, block Krylov with two
//!    Gram-Schmidt passes and an SVD of each new block; a direction is kept when its
//!    singular value exceeds [`RANK_TOLERANCE`] times `|B|_F` (first block) or `|A|_F`;
//!    the Krylov steps compound round-off, so the basis is refined by up to
//!    [`REFINEMENTS`] subspace iterations `V <- orth(A V)` (the dominant invariant subspace
//!    of that dimension), and `q` is the least dimension, from the rank of `B` up, whose
//!    refined basis has `max(|A V - V A_r| / max|A|, |B - V V' B| / max|B|)` below
//!    [`CHANNEL_TOLERANCE`]` / 10`. This finds the reachable subspace when it is the
//!    dominant one (on the team models its modes have `|lambda| >= 0.9`, the constraint
//!    decay `exp(-5 Ts) = 0.37`); otherwise the checks below refuse the model.
//! 2. `D`: least squares on the off-diagonal blocks, `A_ij = V_i D V_j'` (`i != j`, blocks:
//!    the ball's two states, each drone's four); its normal equations are `q^2 x q^2`,
//!    `(I - sum_b G_b (x) G_b) vec D = vec(V'AV - sum_b V_b' A_bb V_b)`, `G_b = V_b'V_b`,
//!    solved by SVD.
//! 3. `Lambda_b = A_bb - V_b D V_b'`.
//!
//! Then three relative residuals ([`ChannelFit`]): the off-diagonal blocks
//! `max |A - Lambda - V D V'| / max |A|`, `B`'s part outside `V`, and the commutation
//! `max(|Lambda V - V Lambda_r|, |Lambda' V - V Lambda_r'|) / max |A|`; above
//! [`CHANNEL_TOLERANCE`] the model has no exact channel and `new` says which residual failed
//! ([`ChannelError::NotExact`]). Nothing assumes identical drones: drone masses enter `N`
//! and `D`, not `Lambda`.

use crate::lti::DiscreteSs;
use crate::model::{Quantity, StateLayout};
use crate::Real;
use nalgebra::DMatrix;

/// A direction of the reachable subspace is kept when its singular value exceeds this
/// times `|B|_F` (the first Krylov block) or `|A|_F` (the others); the dimension is then
/// decided after refinement (module docs, step 1).
pub const RANK_TOLERANCE: Real = 1e-9;

/// The most subspace iterations refining the reachable subspace's basis.
pub const REFINEMENTS: usize = 100;

/// The largest relative residual of the structure checks for which the channel is exact.
pub const CHANNEL_TOLERANCE: Real = 1e-10;

/// A channel prediction that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChannelError {
    /// An argument out of its domain.
    #[error("`{key}` = {value}: {allowed}")]
    Invalid {
        /// The argument.
        key: String,
        /// What was given.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// The model is not block diagonal plus a channel through its reachable subspace.
    #[error(
        "the model is not block diagonal plus a channel of dimension {rank}: {what} {value:.3e} > {tolerance:.1e} (relative)"
    )]
    NotExact {
        /// Dimension of the reachable subspace found.
        rank: usize,
        /// Which residual failed.
        what: &'static str,
        /// Its value.
        value: Real,
        /// The tolerance ([`CHANNEL_TOLERANCE`]).
        tolerance: Real,
    },
}

/// The numbers of the decomposition `A = Lambda + V D V'`, `B = V V' B` (all relative).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelFit {
    /// Channel dimension `q` (that of the reachable subspace; the Krylov steps may have
    /// found more directions, spurious ones, which the refinement drops).
    pub rank: usize,
    /// Smallest singular value kept in the Krylov steps, relative to its step's scale.
    pub smallest_kept: Real,
    /// Largest singular value dropped, relative to its step's scale (0 if none).
    pub largest_dropped: Real,
    /// Subspace iterations after which the kept basis was best (0: the Krylov basis).
    pub refined: usize,
    /// `max(max |A V - V A_r| / max |A|, max |B - V V' B| / max |B|)` of the basis kept.
    pub invariance: Real,
    /// `max |A - Lambda - V D V'| / max |A|` (the off-diagonal blocks; zero on the diagonal
    /// blocks by construction).
    pub a_residual: Real,
    /// `max |B - V V' B| / max |B|`.
    pub b_residual: Real,
    /// `max(|Lambda V - V Lambda_r|, |Lambda' V - V Lambda_r'|) / max |A|`.
    pub commutation: Real,
}

/// The condensed prediction of a team model through its channel (module docs).
#[derive(Debug, Clone)]
pub struct ChannelPrediction {
    /// Number of states `n`.
    pub n: usize,
    /// Number of inputs (drones) `M`.
    pub m: usize,
    /// Horizon `N`.
    pub horizon: usize,
    /// Channel dimension `q`.
    pub q: usize,
    /// The decomposition's residuals.
    pub fit: ChannelFit,
    /// `V` (`n x q`, orthonormal columns).
    pub v: DMatrix<Real>,
    /// The state indices of each block: block 0 the ball's `[x', x]`, block `i + 1` drone
    /// `i`'s `[z_i', phi_i', z_i, phi_i]`.
    pub blocks: Vec<Vec<usize>>,
    /// `(Lambda_b^k)'` (column-major: column `s` is row `s` of `Lambda_b^k`), `k = 1..N`, per
    /// block: `lambda_pow[b][k - 1]`.
    lambda_pow: Vec<Vec<DMatrix<Real>>>,
    /// `G_k V_b'` (`q x |b|`), `k = 1..N`, per block.
    gv: Vec<Vec<DMatrix<Real>>>,
    /// `V_b' Q_b` (`q x |b|`) per block.
    vq: Vec<DMatrix<Real>>,
    /// `V_b'` (`q x |b|`: column `s` is row `s` of `V_b`) per block.
    vbt: Vec<DMatrix<Real>>,
    /// `Q_b` (the diagonal) per block.
    qb: Vec<Vec<Real>>,
    /// `Q_r = V' Q V` (`q x q`).
    pub qr: DMatrix<Real>,
    /// Markov parameters in the channel per drone: `markov[i]` is `q x N`, column `t` is
    /// `A_r^t V' b_i`.
    pub markov: Vec<DMatrix<Real>>,
}

fn invalid(key: &str, value: String, allowed: &str) -> ChannelError {
    ChannelError::Invalid {
        key: key.into(),
        value,
        allowed: allowed.into(),
    }
}

/// Orthonormal directions of `cand` outside `v` with singular values above `tol`; the
/// smallest kept and the largest dropped singular values (divided by `scale`).
fn new_directions(
    v: &DMatrix<Real>,
    mut cand: DMatrix<Real>,
    tol: Real,
    scale: Real,
) -> (DMatrix<Real>, Real, Real) {
    for _ in 0..2 {
        if v.ncols() > 0 {
            cand -= v * (v.transpose() * &cand);
        }
    }
    let n = cand.nrows();
    if cand.ncols() == 0 {
        return (DMatrix::zeros(n, 0), Real::INFINITY, 0.0);
    }
    let svd = cand.svd(true, false);
    let u = svd.u.expect("computed");
    let (mut kept, mut small, mut big) = (vec![], Real::INFINITY, 0.0 as Real);
    for (c, &s) in svd.singular_values.iter().enumerate() {
        if s > tol {
            kept.push(c);
            small = small.min(s / scale);
        } else {
            big = big.max(s / scale);
        }
    }
    let mut out = DMatrix::zeros(n, kept.len());
    for (o, &c) in kept.iter().enumerate() {
        out.set_column(o, &u.column(c));
    }
    (out, small, big)
}

fn select(a: &DMatrix<Real>, rows: &[usize], cols: &[usize]) -> DMatrix<Real> {
    DMatrix::from_fn(rows.len(), cols.len(), |r, c| a[(rows[r], cols[c])])
}

fn select_rows(a: &DMatrix<Real>, rows: &[usize]) -> DMatrix<Real> {
    DMatrix::from_fn(rows.len(), a.ncols(), |r, c| a[(rows[r], c)])
}

impl ChannelPrediction {
    /// The channel prediction of `sys` (the study's layout, `2 (1 + 2M)` states, one input
    /// per drone) over `horizon` stages with the diagonal state weight `q` (one per state).
    ///
    /// # Errors
    /// [`ChannelError::Invalid`] for a model not of the study's layout, a horizon outside
    /// 1 to 500, a weight of the wrong length or not finite and `>= 0`, or a model that is
    /// not finite; [`ChannelError::NotExact`] when a residual exceeds [`CHANNEL_TOLERANCE`].
    pub fn new(sys: &DiscreteSs, horizon: usize, q: &[Real]) -> Result<Self, ChannelError> {
        let (n, m) = (sys.a.nrows(), sys.b.ncols());
        if m < 1 || StateLayout::new(m).n_states() != n || sys.a.ncols() != n || sys.b.nrows() != n
        {
            return Err(invalid(
                "model",
                format!("{n} states, {m} inputs"),
                "the study's layout: 2 (1 + 2M) states for M drones",
            ));
        }
        if !(1..=500).contains(&horizon) {
            return Err(invalid("horizon", horizon.to_string(), "1 to 500"));
        }
        if q.len() != n || q.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(invalid(
                "q",
                format!("{} entries", q.len()),
                &format!("{n} finite entries >= 0"),
            ));
        }
        if sys.a.iter().chain(sys.b.iter()).any(|v| !v.is_finite()) {
            return Err(invalid("model", "not finite".into(), "finite A and B"));
        }
        let (a, b) = (&sys.a, &sys.b);
        let layout = StateLayout::new(m);
        let mut blocks = vec![vec![
            layout.rate(Quantity::BallPosition),
            layout.position(Quantity::BallPosition),
        ]];
        for i in 0..m {
            blocks.push(vec![
                layout.rate(Quantity::Altitude(i)),
                layout.rate(Quantity::CableAngle(i)),
                layout.position(Quantity::Altitude(i)),
                layout.position(Quantity::CableAngle(i)),
            ]);
        }
        // 1. The reachable subspace.
        let (na, nb) = (
            a.norm().max(Real::MIN_POSITIVE),
            b.norm().max(Real::MIN_POSITIVE),
        );
        let mut v = DMatrix::zeros(n, 0);
        let (mut smallest_kept, mut largest_dropped) = (Real::INFINITY, 0.0 as Real);
        let (mut new, s, d) = new_directions(&v, b.clone(), RANK_TOLERANCE * nb, nb);
        let first_block = new.ncols();
        smallest_kept = smallest_kept.min(s);
        largest_dropped = largest_dropped.max(d);
        while new.ncols() > 0 && v.ncols() < n {
            let k = v.ncols();
            v = v.resize_horizontally(k + new.ncols(), 0.0);
            v.view_mut((0, k), (n, new.ncols())).copy_from(&new);
            let cand = a * &new;
            let (next, s, d) = new_directions(&v, cand, RANK_TOLERANCE * na, na);
            if next.ncols() > 0 {
                smallest_kept = smallest_kept.min(s);
            }
            largest_dropped = largest_dropped.max(d);
            new = next;
        }
        // The Krylov directions found late carry the round-off of the earlier ones divided
        // by their small singular values (team-4: 2.8e-3, leaving `|A V - V A_r|` at 1e-10;
        // 5 drones of unequal mass: two spurious directions above 1e-6). So the basis is
        // refined by subspace iteration `V <- orth(A V)`, which converges to the dominant
        // invariant subspace of its dimension, and the dimension is the least `q'` (from the
        // rank of `B`'s block up) whose refined basis is invariant and holds `B` to
        // `CHANNEL_TOLERANCE / 10`: on the team models the reachable subspace is the dominant
        // one (its modes `|lambda| >= 0.9` against the constraint decay's `exp(-5 Ts) = 0.37`).
        // If no dimension passes, the Krylov basis is kept and the checks below refuse it.
        let amax = a.amax().max(Real::MIN_POSITIVE);
        let bmax = b.amax().max(Real::MIN_POSITIVE);
        let score = |v: &DMatrix<Real>| -> Real {
            let av = a * v;
            let inv = (&av - v * (v.transpose() * &av)).amax() / amax;
            let outside = (b - v * (v.transpose() * b)).amax() / bmax;
            inv.max(outside)
        };
        let mut best = score(&v);
        let mut refined = 0;
        if v.ncols() > 0 && v.ncols() < n {
            for dim in first_block.max(1)..=v.ncols() {
                let mut it = v.columns(0, dim).into_owned();
                let (mut keep, mut keep_score, mut keep_k) = (it.clone(), score(&it), 0);
                let mut stall = 0;
                for k in 1..=REFINEMENTS {
                    it = (a * &it).qr().q();
                    let s = score(&it);
                    if s < keep_score {
                        keep_score = s;
                        keep.copy_from(&it);
                        keep_k = k;
                        stall = 0;
                    } else {
                        stall += 1;
                        if stall >= 5 {
                            break;
                        }
                    }
                }
                if keep_score <= 0.1 * CHANNEL_TOLERANCE {
                    v = keep;
                    best = keep_score;
                    refined = keep_k;
                    break;
                }
            }
        }
        let r = v.ncols();
        let vb: Vec<DMatrix<Real>> = blocks.iter().map(|bl| select_rows(&v, bl)).collect();
        // 2. D from the off-diagonal blocks.
        let avr = v.transpose() * a * &v;
        let mut normal = DMatrix::<Real>::identity(r * r, r * r);
        let mut rhs = avr.clone();
        for (bl, vbb) in blocks.iter().zip(&vb) {
            let g = vbb.transpose() * vbb;
            normal -= g.kronecker(&g);
            rhs -= vbb.transpose() * select(a, bl, bl) * vbb;
        }
        let dvec = if r == 0 {
            DMatrix::zeros(0, 1)
        } else {
            normal
                .svd(true, true)
                .solve(&DMatrix::from_column_slice(r * r, 1, rhs.as_slice()), 1e-13)
                .map_err(|e| invalid("model", e.to_string(), "a solvable channel fit"))?
        };
        let dm = DMatrix::from_column_slice(r, r, dvec.as_slice());
        // 3. Lambda's blocks and the checks.
        let lambda: Vec<DMatrix<Real>> = blocks
            .iter()
            .zip(&vb)
            .map(|(bl, vbb)| select(a, bl, bl) - vbb * &dm * vbb.transpose())
            .collect();
        let vdv = &v * &dm * v.transpose();
        let mut block_of = vec![0; n];
        for (k, bl) in blocks.iter().enumerate() {
            for &s in bl {
                block_of[s] = k;
            }
        }
        let mut a_res: Real = 0.0;
        for c in 0..n {
            for rr in 0..n {
                if block_of[rr] != block_of[c] {
                    a_res = a_res.max((a[(rr, c)] - vdv[(rr, c)]).abs());
                }
            }
        }
        let a_residual = a_res / amax;
        let b_residual = (b - &v * (v.transpose() * b)).amax() / bmax;
        let mut lv = DMatrix::zeros(n, r);
        let mut ltv = DMatrix::zeros(n, r);
        for ((bl, vbb), lam) in blocks.iter().zip(&vb).zip(&lambda) {
            let x = lam * vbb;
            let y = lam.transpose() * vbb;
            for (o, &s) in bl.iter().enumerate() {
                lv.set_row(s, &x.row(o));
                ltv.set_row(s, &y.row(o));
            }
        }
        let lr = v.transpose() * &lv;
        let commutation = (&lv - &v * &lr)
            .amax()
            .max((&ltv - &v * (v.transpose() * &ltv)).amax())
            / amax;
        let fit = ChannelFit {
            rank: r,
            smallest_kept: if r == 0 { 0.0 } else { smallest_kept },
            largest_dropped,
            refined,
            invariance: best,
            a_residual,
            b_residual,
            commutation,
        };
        for (what, value) in [
            ("off-diagonal blocks of A", a_residual),
            ("B outside the channel", b_residual),
            ("commutation of Lambda with V V'", commutation),
        ] {
            if value.is_nan() || value > CHANNEL_TOLERANCE {
                return Err(ChannelError::NotExact {
                    rank: r,
                    what,
                    value,
                    tolerance: CHANNEL_TOLERANCE,
                });
            }
        }
        // The prediction's pieces.
        let mut lambda_pow = vec![];
        for lam in &lambda {
            let mut p = lam.clone();
            let mut pows = vec![];
            for _ in 0..horizon {
                pows.push(p.transpose());
                p = lam * &p;
            }
            lambda_pow.push(pows);
        }
        let mut gv: Vec<Vec<DMatrix<Real>>> = vec![vec![]; blocks.len()];
        let (mut ak, mut lk) = (avr.clone(), lr.clone());
        for _ in 0..horizon {
            let g = &ak - &lk;
            for (b_i, vbb) in vb.iter().enumerate() {
                gv[b_i].push(&g * vbb.transpose());
            }
            ak = &avr * &ak;
            lk = &lr * &lk;
        }
        let qb: Vec<Vec<Real>> = blocks
            .iter()
            .map(|bl| bl.iter().map(|&s| q[s]).collect())
            .collect();
        let vq: Vec<DMatrix<Real>> = vb
            .iter()
            .zip(&qb)
            .map(|(vbb, qq)| {
                let mut t = vbb.transpose();
                for (c, &w) in qq.iter().enumerate() {
                    t.column_mut(c).scale_mut(w);
                }
                t
            })
            .collect();
        let mut qr = DMatrix::zeros(r, r);
        for (vqb, vbb) in vq.iter().zip(&vb) {
            qr += vqb * vbb;
        }
        let br = v.transpose() * b;
        let markov = (0..m)
            .map(|i| {
                let mut mk = DMatrix::zeros(r, horizon);
                let mut x = br.column(i).into_owned();
                for t in 0..horizon {
                    mk.set_column(t, &x);
                    x = &avr * &x;
                }
                mk
            })
            .collect();
        Ok(ChannelPrediction {
            n,
            m,
            horizon,
            q: r,
            fit,
            v,
            blocks,
            lambda_pow,
            gv,
            vq,
            vbt: vb.iter().map(|x| x.transpose()).collect(),
            qb,
            qr,
            markov,
        })
    }

    /// The state indices drone `i` reads of its own, `[z_i', phi_i', z_i, phi_i]`.
    pub fn own_states(&self, i: usize) -> &[usize] {
        &self.blocks[i + 1]
    }

    /// The ball's state indices `[x', x]`.
    pub fn load_states(&self) -> &[usize] {
        &self.blocks[0]
    }

    /// Drone `i`'s contribution to the channel trajectory `W` (`out`: `q N`; stage `k` at
    /// `(k - 1) q ..`): `c_i,k = G_k (V_i' own + V_L' load) + sum_{j<k} A_r^(k-1-j) b_r,i u_j`,
    /// with `own` its four states (in [`ChannelPrediction::own_states`]' order), `load` its
    /// share of the ball's two (the team's shares sum to the ball's states; `0` to leave
    /// them to another drone) and `u` its plan (`N`). `W = sum_i c_i`.
    pub fn contribution(
        &self,
        i: usize,
        own: &[Real],
        load: &[Real],
        u: &[Real],
        out: &mut [Real],
    ) {
        let (r, nh) = (self.q, self.horizon);
        let mk = self.markov[i].as_slice();
        for k in 1..=nh {
            let row = &mut out[(k - 1) * r..k * r];
            // G_k V_b' is q x |b|, column-major: column c at c q ..
            let (g, gl) = (
                self.gv[i + 1][k - 1].as_slice(),
                self.gv[0][k - 1].as_slice(),
            );
            row.fill(0.0);
            for (col, &xc) in g.chunks_exact(r).zip(own) {
                for (x, &gv) in row.iter_mut().zip(col) {
                    *x += gv * xc;
                }
            }
            for (col, &xc) in gl.chunks_exact(r).zip(load) {
                for (x, &gv) in row.iter_mut().zip(col) {
                    *x += gv * xc;
                }
            }
            for (j, &uj) in u.iter().enumerate().take(k) {
                if uj != 0.0 {
                    let col = &mk[(k - 1 - j) * r..(k - j) * r];
                    for (x, &c) in row.iter_mut().zip(col) {
                        *x += c * uj;
                    }
                }
            }
        }
    }

    /// The team's predicted error at block `b`'s states (`out`: `|b| N`, stage `k` at
    /// `(k - 1) |b| ..`): `Lambda_b^k x - x_ref + V_b W_k`.
    fn block_error(&self, b: usize, x: &[Real], x_ref: &[Real], w: &[Real], out: &mut [Real]) {
        let (r, nh) = (self.q, self.horizon);
        let nb = self.blocks[b].len();
        let vbt = self.vbt[b].as_slice();
        for k in 1..=nh {
            let pt = self.lambda_pow[b][k - 1].as_slice();
            let wk = &w[(k - 1) * r..k * r];
            let o = &mut out[(k - 1) * nb..k * nb];
            for (s, e) in o.iter_mut().enumerate() {
                let ps = &pt[s * nb..(s + 1) * nb];
                let vs = &vbt[s * r..(s + 1) * r];
                let lx: Real = ps.iter().zip(x).map(|(a, b)| a * b).sum();
                let vw: Real = vs.iter().zip(wk).map(|(a, b)| a * b).sum();
                *e = lx + vw - x_ref[s];
            }
        }
    }

    /// The team's predicted error `E` at drone `i`'s own states (`out`: `4 N`, stage `k` at
    /// `4 (k - 1) ..`, the states in [`ChannelPrediction::own_states`]' order) from its own
    /// states `own`, their reference `own_ref` and the channel trajectory `w` (`q N`).
    pub fn own_error(
        &self,
        i: usize,
        own: &[Real],
        own_ref: &[Real],
        w: &[Real],
        out: &mut [Real],
    ) {
        self.block_error(i + 1, own, own_ref, w, out);
    }

    /// The team's predicted error at the ball's states `[x', x]` (`out`: `2 N`).
    pub fn load_error(&self, load: &[Real], load_ref: &[Real], w: &[Real], out: &mut [Real]) {
        self.block_error(0, load, load_ref, w, out);
    }

    /// Block `b`'s term of `h` (`out`: `q N`): `V_b' Q_b (Lambda_b^k x - x_ref)`; and its
    /// term `sum_k L_b,k' Q_b L_b,k` of the cost, returned.
    fn block_offset(&self, b: usize, x: &[Real], x_ref: &[Real], out: &mut [Real]) -> Real {
        let (r, nh) = (self.q, self.horizon);
        let nb = self.blocks[b].len();
        let vq = self.vq[b].as_slice();
        let qb = &self.qb[b];
        let mut cost = 0.0;
        let mut l = [0.0; 4];
        for k in 1..=nh {
            let pt = self.lambda_pow[b][k - 1].as_slice();
            let l = &mut l[..nb];
            for (s, e) in l.iter_mut().enumerate() {
                let lx: Real = pt[s * nb..(s + 1) * nb]
                    .iter()
                    .zip(x)
                    .map(|(a, b)| a * b)
                    .sum();
                *e = lx - x_ref[s];
            }
            for (&e, &w) in l.iter().zip(qb) {
                cost += w * e * e;
            }
            let row = &mut out[(k - 1) * r..k * r];
            row.fill(0.0);
            for (col, &e) in vq.chunks_exact(r).zip(l.iter()) {
                for (h, &v) in row.iter_mut().zip(col) {
                    *h += v * e;
                }
            }
        }
        cost
    }

    /// Drone `i`'s term `h_i` of the summed cost vector `h` (`out`: `q N`), `h_i,k = V_i'
    /// Q_i (Lambda_i^k own - own_ref)`; returns its constant term `sum_k L_i,k' Q_i L_i,k`
    /// of the team cost. `h = sum_i h_i + h_L` ([`ChannelPrediction::load_offset`]).
    pub fn own_offset(&self, i: usize, own: &[Real], own_ref: &[Real], out: &mut [Real]) -> Real {
        self.block_offset(i + 1, own, own_ref, out)
    }

    /// The ball's term `h_L` of `h` and of the constant (as [`ChannelPrediction::own_offset`];
    /// linear in `(load, load_ref)` for `h`, so drones may add shares of it).
    pub fn load_offset(&self, load: &[Real], load_ref: &[Real], out: &mut [Real]) -> Real {
        self.block_offset(0, load, load_ref, out)
    }

    /// `y = (I (x) Q_r) W + h` (`q N`), the team's weighted error in the channel: every
    /// drone's gradient is `Gamma_r,i' y`.
    pub fn weighted(&self, w: &[Real], h: &[Real], out: &mut [Real]) {
        let (r, nh) = (self.q, self.horizon);
        let qr = self.qr.as_slice();
        for k in 0..nh {
            let wk = &w[k * r..(k + 1) * r];
            let o = &mut out[k * r..(k + 1) * r];
            o.copy_from_slice(&h[k * r..(k + 1) * r]);
            for (col, &wc) in qr.chunks_exact(r).zip(wk) {
                for (x, &qv) in o.iter_mut().zip(col) {
                    *x += qv * wc;
                }
            }
        }
    }

    /// `Gamma_i' Q E` (`out`: `N`) from `y` of [`ChannelPrediction::weighted`].
    pub fn gradient(&self, i: usize, y: &[Real], out: &mut [Real]) {
        let mk = self.markov[i].as_slice();
        super::prediction::markov_transpose(mk, self.q, self.horizon, y, out);
    }

    /// `E' Q E` from `W`, `h` and the summed constant `c0` (the offsets' returns):
    /// `sum_k W_k' Q_r W_k + 2 h_k' W_k + c0`.
    pub fn cost(&self, w: &[Real], h: &[Real], c0: Real) -> Real {
        let (r, nh) = (self.q, self.horizon);
        let mut s = c0;
        for k in 0..nh {
            let wk = &w[k * r..(k + 1) * r];
            for o in 0..r {
                let qw: Real = (0..r).map(|c| self.qr[(o, c)] * wk[c]).sum();
                s += wk[o] * (qw + 2.0 * h[k * r + o]);
            }
        }
        s
    }

    /// `Gamma_i' Q Gamma_i` (`N x N`) through the channel: `Gamma_r,i' (I (x) Q_r) Gamma_r,i`.
    pub fn gram(&self, i: usize) -> DMatrix<Real> {
        self.gram_weighted(i, &self.qr)
    }

    /// `Gamma_r,i' (I (x) P) Gamma_r,i` (`N x N`) for a `q x q` weight `P` in the channel
    /// (ADMM's penalty metric; [`ChannelPrediction::gram`] is `P = Q_r`).
    pub fn gram_weighted(&self, i: usize, p: &DMatrix<Real>) -> DMatrix<Real> {
        let mk = &self.markov[i];
        let c = mk.transpose() * p * mk;
        super::prediction::markov_gram(&c, self.horizon)
    }

    /// Rows of `Gamma_i` at state `index` (`N x N`, lower triangular: stage `k`, input `j`),
    /// `V[index] A_r^(k-1-j) b_r,i` (the ball's for the ball bound).
    pub fn rows_of(&self, i: usize, index: usize) -> DMatrix<Real> {
        let nh = self.horizon;
        let vrow = self.v.row(index);
        let h: Vec<Real> = (0..nh)
            .map(|t| vrow.dot(&self.markov[i].column(t).transpose()))
            .collect();
        let mut g = DMatrix::zeros(nh, nh);
        for k in 1..=nh {
            for j in 0..k {
                g[(k - 1, j)] = h[k - 1 - j];
            }
        }
        g
    }
}
