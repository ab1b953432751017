//! Distributed estimation: each drone runs its own filter of the whole team's state on its
//! own measurements and exchanges messages with its neighbours only.
//!
//! The filter is the hybrid consensus on measurements and information (Battistelli, Chisci
//! et al., 2015) in information form. Node `i` holds a prior `(x_i, P_i)`; at a sample:
//!
//! 1. its prior information `Omega_i = P_i^-1`, `v_i = Omega_i x_i` and its measurements'
//!    `Q_i = H_i' R_i^-1 H_i`, `q_i = H_i' R_i^-1 y_i` (the rows it owns that reported);
//! 2. `L` rounds of average consensus: each node sends its four quantities to each
//!    neighbour and replaces each by the Metropolis-weighted mean over itself and its
//!    neighbours, `w_ij = 1 / (1 + max(deg_i, deg_j))`, `w_ii = 1 - sum_j w_ij`;
//! 3. its posterior `Omega_i + omega Q_i`, `x_i = (Omega_i + omega Q_i)^-1 (v_i + omega q_i)`
//!    with `omega = N` (the number of drones) when `L > 0`, `omega = 1` when `L = 0`.
//!
//! As `L` grows every average is exact, the nodes agree, and `N` times the mean of the
//! `Q_i` is the centralized `H' R^-1 H`: the estimates approach the centralized Kalman
//! filter's. With `L = 0` (no messages) each node is the Kalman filter of its own sensors:
//! directions its sensors do not observe keep a growing covariance.
//!
//! Each message carries `v`, `q` (`n` numbers each) and the upper triangles of `Omega`,
//! `Q` (`n (n + 1) / 2` each), 8 bytes a number; [`ConsensusKalman::traffic`] counts them.
//! The prediction is each node's own, `x_i = A x_i + B u`, `P_i = A P_i A' + Q_w` (the input
//! known to every drone). After construction nothing allocates.

use super::{mul_into, symmetrize, EstimateError, SensorSet, UpdateInfo};
use crate::lti::DiscreteSs;
use crate::Real;
use nalgebra::{DMatrix, DVector};

/// Messages and bytes sent so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Traffic {
    /// Messages (one per neighbour per round per node).
    pub messages: u64,
    /// Bytes (8 per number).
    pub bytes: u64,
}

#[derive(Debug, Clone)]
struct Node {
    /// `(global row, state index, 1 / r)` of each row it owns.
    rows: Vec<(usize, usize, Real)>,
    x: DVector<Real>,
    p: DMatrix<Real>,
    v: DVector<Real>,
    om: DMatrix<Real>,
    q: DVector<Real>,
    qm: DMatrix<Real>,
}

/// The consensus filter (module documentation).
#[derive(Debug, Clone)]
pub struct ConsensusKalman {
    a: DMatrix<Real>,
    a_t: DMatrix<Real>,
    b: DMatrix<Real>,
    q_w: DMatrix<Real>,
    nodes: Vec<Node>,
    /// Per node: `(j, w_ij)` over itself and its neighbours.
    weights: Vec<Vec<(usize, Real)>>,
    rounds: usize,
    traffic: Traffic,
    next: Vec<(DVector<Real>, DMatrix<Real>, DVector<Real>, DMatrix<Real>)>,
    tmp: DMatrix<Real>,
    chol: DMatrix<Real>,
    col: DVector<Real>,
}

impl ConsensusKalman {
    /// The filter of `sensors` on `sys`, node `d` (1..n) owning `sensors.local(d)`,
    /// neighbours `edges` (pairs of drones, 1..n, undirected), `rounds` exchanges per
    /// sample, every node starting from `x0` with covariance `p0` (positive definite).
    pub fn new(
        sys: &DiscreteSs,
        sensors: &SensorSet,
        edges: &[(usize, usize)],
        rounds: usize,
        q_w: &DMatrix<Real>,
        x0: &[Real],
        p0: &DMatrix<Real>,
    ) -> Result<Self, EstimateError> {
        let n = sys.n_states();
        let nd = sensors.n_drones();
        if n != sensors.n_states() || x0.len() != n || p0.shape() != (n, n) {
            return Err(EstimateError::Dimension(format!(
                "the model has {n} states; the sensor set {}, x0 {}, P0 {:?}",
                sensors.n_states(),
                x0.len(),
                p0.shape()
            )));
        }
        if q_w.shape() != (n, n) || q_w.iter().any(|v| !v.is_finite()) {
            return Err(EstimateError::ProcessNoise(format!(
                "must be a finite {n}x{n}"
            )));
        }
        if p0.clone().cholesky().is_none() {
            return Err(EstimateError::InitialCovariance(
                "must be symmetric positive definite (its inverse is the prior information)".into(),
            ));
        }
        if rounds > 10_000 {
            return Err(EstimateError::Dimension(format!(
                "rounds = {rounds}: at most 10000"
            )));
        }
        let mut adj = vec![Vec::new(); nd];
        for &(i, j) in edges {
            if i == 0 || j == 0 || i > nd || j > nd || i == j {
                return Err(EstimateError::Dimension(format!(
                    "edge ({i}, {j}): drones must be distinct, 1 to {nd}"
                )));
            }
            if !adj[i - 1].contains(&(j - 1)) {
                adj[i - 1].push(j - 1);
                adj[j - 1].push(i - 1);
            }
        }
        let weights = (0..nd)
            .map(|i| {
                let mut w: Vec<(usize, Real)> = adj[i]
                    .iter()
                    .map(|&j| (j, 1.0 / (1.0 + adj[i].len().max(adj[j].len()) as Real)))
                    .collect();
                let own = 1.0 - w.iter().map(|p| p.1).sum::<Real>();
                w.push((i, own));
                w
            })
            .collect();
        let c = sensors.c();
        let nodes = (1..=nd)
            .map(|d| {
                let rows = (0..sensors.len())
                    .filter(|&r| sensors.owner(&sensors.sensors()[r].sensor) == Some(d))
                    .map(|r| {
                        let j = (0..n).find(|&j| c[(r, j)] != 0.0).unwrap_or(0);
                        (r, j, 1.0 / sensors.sensors()[r].sigma.powi(2))
                    })
                    .collect();
                Node {
                    rows,
                    x: DVector::from_column_slice(x0),
                    p: p0.clone(),
                    v: DVector::zeros(n),
                    om: DMatrix::zeros(n, n),
                    q: DVector::zeros(n),
                    qm: DMatrix::zeros(n, n),
                }
            })
            .collect();
        let z = || {
            (
                DVector::zeros(n),
                DMatrix::zeros(n, n),
                DVector::zeros(n),
                DMatrix::zeros(n, n),
            )
        };
        Ok(ConsensusKalman {
            a: sys.a.clone(),
            a_t: sys.a.transpose(),
            b: sys.b.clone(),
            q_w: q_w.clone(),
            nodes,
            weights,
            rounds,
            traffic: Traffic::default(),
            next: (0..nd).map(|_| z()).collect(),
            tmp: DMatrix::zeros(n, n),
            chol: DMatrix::zeros(n, n),
            col: DVector::zeros(n),
        })
    }

    /// Numbers in one message: `2 n + n (n + 1)`.
    pub fn message_len(&self) -> usize {
        let n = self.a.nrows();
        2 * n + n * (n + 1)
    }

    /// Messages and bytes sent so far.
    pub fn traffic(&self) -> Traffic {
        self.traffic
    }

    /// Exchange rounds per sample.
    pub fn rounds(&self) -> usize {
        self.rounds
    }

    /// Node `d`'s (1..n) estimate.
    pub fn state(&self, d: usize) -> &[Real] {
        self.nodes[d - 1].x.as_slice()
    }

    /// Node `d`'s (1..n) covariance.
    pub fn covariance(&self, d: usize) -> &DMatrix<Real> {
        &self.nodes[d - 1].p
    }

    /// Every node's time update with the input `u`.
    ///
    /// # Panics
    /// If `u` does not have one entry per input.
    pub fn predict(&mut self, u: &[Real]) {
        assert_eq!(u.len(), self.b.ncols(), "u has the wrong length");
        let n = self.a.nrows();
        for node in &mut self.nodes {
            self.col.copy_from(&node.x);
            node.x.gemv(1.0, &self.a, &self.col, 0.0);
            for (k, &uk) in u.iter().enumerate() {
                for i in 0..n {
                    node.x[i] += self.b[(i, k)] * uk;
                }
            }
            mul_into(&mut self.tmp, &self.a, &node.p);
            mul_into(&mut node.p, &self.tmp, &self.a_t);
            node.p.zip_apply(&self.q_w, |a, b| *a += b);
            symmetrize(&mut node.p);
        }
    }

    /// Every node's measurement update from the team's measurement vector `y` (in the sensor
    /// set's row order; node `d` reads only its own rows where `valid`), with the rounds of
    /// exchange. Returns, for the record, the rows used over all nodes (the NIS is not
    /// formed: each node's innovation covariance differs).
    ///
    /// # Errors
    /// [`EstimateError::InnovationCovariance`] if a node's information matrix is not
    /// positive definite (its estimate is then left as predicted).
    ///
    /// # Panics
    /// If `y` or `valid` is shorter than the sensor set.
    pub fn update(&mut self, y: &[Real], valid: &[bool]) -> Result<UpdateInfo, EstimateError> {
        let mut info = UpdateInfo {
            nis: 0.0,
            rows_used: 0,
            rows_rejected: 0,
        };
        // 1. Local information.
        for node in &mut self.nodes {
            node.om.copy_from(&node.p);
            if !invert_spd(&mut node.om, &mut self.chol) {
                return Err(EstimateError::InnovationCovariance);
            }
            node.v.gemv(1.0, &node.om, &node.x, 0.0);
            node.q.fill(0.0);
            node.qm.fill(0.0);
            for &(r, j, w) in &node.rows {
                if !valid[r] {
                    continue;
                }
                if !y[r].is_finite() {
                    info.rows_rejected += 1;
                    continue;
                }
                node.q[j] += w * y[r];
                node.qm[(j, j)] += w;
                info.rows_used += 1;
            }
        }
        // 2. Consensus rounds.
        let len = self.message_len() as u64;
        for _ in 0..self.rounds {
            for (i, w) in self.weights.iter().enumerate() {
                let (v, om, q, qm) = &mut self.next[i];
                v.fill(0.0);
                om.fill(0.0);
                q.fill(0.0);
                qm.fill(0.0);
                for &(j, wij) in w {
                    let nj = &self.nodes[j];
                    v.axpy(wij, &nj.v, 1.0);
                    om.zip_apply(&nj.om, |a, b| *a += wij * b);
                    q.axpy(wij, &nj.q, 1.0);
                    qm.zip_apply(&nj.qm, |a, b| *a += wij * b);
                    if j != i {
                        self.traffic.messages += 1;
                        self.traffic.bytes += 8 * len;
                    }
                }
            }
            for (node, (v, om, q, qm)) in self.nodes.iter_mut().zip(&self.next) {
                node.v.copy_from(v);
                node.om.copy_from(om);
                node.q.copy_from(q);
                node.qm.copy_from(qm);
            }
        }
        // 3. Posterior.
        let omega = if self.rounds > 0 {
            self.nodes.len() as Real
        } else {
            1.0
        };
        for node in &mut self.nodes {
            node.om.zip_apply(&node.qm, |a, b| *a += omega * b);
            node.v.axpy(omega, &node.q, 1.0);
            node.p.copy_from(&node.om);
            if !invert_spd(&mut node.p, &mut self.chol) {
                return Err(EstimateError::InnovationCovariance);
            }
            symmetrize(&mut node.p);
            node.x.gemv(1.0, &node.p, &node.v, 0.0);
        }
        Ok(info)
    }
}

/// `m = m^-1` for a symmetric positive definite `m` by Cholesky (`l` the work matrix);
/// `false` if it is not positive definite.
fn invert_spd(m: &mut DMatrix<Real>, l: &mut DMatrix<Real>) -> bool {
    let n = m.nrows();
    l.fill(0.0);
    for j in 0..n {
        let mut d = m[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        l[(j, j)] = d;
        for i in j + 1..n {
            let mut s = m[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / d;
        }
    }
    // Columns of the inverse: solve L L' x = e_c, written into m column by column (m is no
    // longer read).
    for c in 0..n {
        // Forward: L z = e_c, z in m's column c.
        for i in 0..n {
            let mut s = if i == c { 1.0 } else { 0.0 };
            for k in 0..i {
                s -= l[(i, k)] * m[(k, c)];
            }
            m[(i, c)] = s / l[(i, i)];
        }
        // Back: L' x = z.
        for i in (0..n).rev() {
            let mut s = m[(i, c)];
            for k in i + 1..n {
                s -= l[(k, i)] * m[(k, c)];
            }
            m[(i, c)] = s / l[(i, i)];
        }
    }
    true
}
