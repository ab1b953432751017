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
//!
//! In the loop ([`ConsensusEstimator`], [`DroneWise`]): each drone's node is fed the readings
//! of the sensors it carries, and drone `d` applies its own lift computed from its own
//! node's estimate (the controller of the run on that estimate, its `d`-th input taken):
//! see [`DroneWise`] for the choices made.

use super::{mul_into, symmetrize, EstimateError, Estimator, Reading, SensorSet, UpdateInfo};
use crate::control::{Controller, StepInfo, StepStatus};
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
        if rounds > 0 && nd > 1 {
            // Breadth-first from drone 1: with messages, every drone must be reached (the
            // posterior's factor N assumes averages over the whole team).
            let mut seen = vec![false; nd];
            let mut queue = vec![0];
            seen[0] = true;
            while let Some(i) = queue.pop() {
                for &j in &adj[i] {
                    if !seen[j] {
                        seen[j] = true;
                        queue.push(j);
                    }
                }
            }
            if let Some(d) = seen.iter().position(|s| !s) {
                return Err(EstimateError::Dimension(format!(
                    "the neighbour graph does not reach drone {} from drone 1: with messages \
                     (rounds > 0) it must be connected",
                    d + 1
                )));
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

    /// Number of nodes (drones).
    pub fn n_nodes(&self) -> usize {
        self.nodes.len()
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.a.nrows()
    }

    /// Number of inputs.
    pub fn n_inputs(&self) -> usize {
        self.b.ncols()
    }

    /// Directed links (each undirected edge counted both ways): the messages of one round.
    pub fn links(&self) -> usize {
        self.weights.iter().map(|w| w.len() - 1).sum()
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

/// The consensus filter in the loop ([`Estimator`]): channel `i` of the run's
/// [`crate::sim::SensorSuite`] feeds row `rows[i]` of the filter's sensor set (`None`: not
/// used, a load cell), node `d` reading the rows drone `d` owns.
///
/// Late readings are handled as [`super::EkfEstimator`] does: the whole filter is kept for
/// each of the last `max latency + 1` samples, and a reading taken at `j < k` is applied at
/// `j` by filtering again from there with the inputs applied since (the exchange rounds of
/// those samples are sent again, and counted). [`Estimator::state`] and
/// [`Estimator::covariance`] are drone 1's node; [`Estimator::node_states`] holds every
/// node's. A measurement update that fails (a node's information matrix not positive
/// definite) leaves the estimates as predicted and is counted ([`Self::failures`]).
///
/// Allocation: with latency 0 nothing is allocated per sample; with latency a kept filter
/// is a clone (it allocates).
#[derive(Debug, Clone)]
pub struct ConsensusEstimator {
    filter: ConsensusKalman,
    initial: ConsensusKalman,
    rows: Vec<Option<usize>>,
    hist_f: Vec<ConsensusKalman>,
    hist_u: Vec<Vec<Real>>,
    hist_y: Vec<Vec<Real>>,
    y: Vec<Real>,
    valid: Vec<bool>,
    stacked: Vec<Real>,
    traffic: Traffic,
    k: usize,
    failures: usize,
}

impl ConsensusEstimator {
    /// The loop's estimator around `filter` (at its initial estimates); `rows` maps the
    /// suite's channels to the filter's rows, `n_rows` the number of rows of its sensor set,
    /// `latency` the largest latency of a used channel, samples.
    pub fn new(
        filter: ConsensusKalman,
        rows: Vec<Option<usize>>,
        n_rows: usize,
        latency: usize,
    ) -> Result<Self, EstimateError> {
        if rows.iter().flatten().any(|&r| r >= n_rows) {
            return Err(EstimateError::Dimension(format!(
                "a channel feeds a row beyond the filter's {n_rows} rows"
            )));
        }
        let depth = latency + 1;
        let (n, m, nd) = (filter.n_states(), filter.n_inputs(), filter.n_nodes());
        let mut e = ConsensusEstimator {
            hist_f: if depth > 1 {
                vec![filter.clone(); depth]
            } else {
                vec![]
            },
            initial: filter.clone(),
            filter,
            rows,
            hist_u: vec![vec![0.0; m]; depth],
            hist_y: vec![vec![Real::NAN; n_rows]; depth],
            y: vec![Real::NAN; n_rows],
            valid: vec![false; n_rows],
            stacked: vec![0.0; n * nd],
            traffic: Traffic::default(),
            k: 0,
            failures: 0,
        };
        e.reset();
        Ok(e)
    }

    /// The filter.
    pub fn filter(&self) -> &ConsensusKalman {
        &self.filter
    }

    /// Measurement updates that failed since the last reset.
    pub fn failures(&self) -> usize {
        self.failures
    }

    fn depth(&self) -> usize {
        self.hist_y.len()
    }

    fn apply(&mut self, slot: usize) -> UpdateInfo {
        for (i, &v) in self.hist_y[slot].iter().enumerate() {
            self.y[i] = v;
            self.valid[i] = v.is_finite();
        }
        let before = self.filter.traffic();
        let info = match self.filter.update(&self.y, &self.valid) {
            Ok(info) => info,
            Err(_) => {
                self.failures += 1;
                UpdateInfo {
                    nis: 0.0,
                    rows_used: 0,
                    rows_rejected: 0,
                }
            }
        };
        let after = self.filter.traffic();
        self.traffic.messages += after.messages - before.messages;
        self.traffic.bytes += after.bytes - before.bytes;
        info
    }

    fn stack(&mut self) {
        let n = self.filter.n_states();
        for d in 1..=self.filter.n_nodes() {
            self.stacked[(d - 1) * n..d * n].copy_from_slice(self.filter.state(d));
        }
    }
}

impl Estimator for ConsensusEstimator {
    fn n_states(&self) -> usize {
        self.filter.n_states()
    }

    fn reset(&mut self) {
        self.filter.clone_from(&self.initial);
        for y in &mut self.hist_y {
            y.fill(Real::NAN);
        }
        for u in &mut self.hist_u {
            u.fill(0.0);
        }
        self.traffic = Traffic::default();
        self.k = 0;
        self.failures = 0;
        self.stack();
    }

    fn update(&mut self, k: usize, arrived: &[Option<Reading>]) -> UpdateInfo {
        let depth = self.depth();
        self.k = k;
        let slot = k % depth;
        if depth > 1 {
            self.hist_f[slot].clone_from(&self.filter);
        }
        self.hist_y[slot].fill(Real::NAN);
        let hist_y = &mut self.hist_y;
        let (earliest, rejected) =
            super::estimator::file_readings(k, depth, arrived, &self.rows, |s, row, v| {
                hist_y[s][row] = v;
            });
        let mut info = UpdateInfo {
            nis: 0.0,
            rows_used: 0,
            rows_rejected: rejected,
        };
        if earliest < k {
            self.filter.clone_from(&self.hist_f[earliest % depth]);
            for j in earliest..k {
                let i = self.apply(j % depth);
                info.rows_used += i.rows_used;
                info.rows_rejected += i.rows_rejected;
                self.filter.predict(&self.hist_u[j % depth]);
                let next = (j + 1) % depth;
                self.hist_f[next].clone_from(&self.filter);
            }
        }
        let i = self.apply(slot);
        info.rows_used += i.rows_used;
        info.rows_rejected += i.rows_rejected;
        self.stack();
        info
    }

    fn predict(&mut self, u: &[Real]) {
        let slot = self.k % self.depth();
        let m = self.hist_u[slot].len();
        self.hist_u[slot].copy_from_slice(&u[..m]);
        self.filter.predict(&self.hist_u[slot]);
        self.stack();
    }

    fn state(&self) -> &[Real] {
        self.filter.state(1)
    }

    fn sd(&self, out: &mut [Real]) {
        let p = self.filter.covariance(1);
        for (i, o) in out.iter_mut().enumerate() {
            *o = p[(i, i)].max(0.0).sqrt();
        }
    }

    fn covariance(&self) -> &DMatrix<Real> {
        self.filter.covariance(1)
    }

    fn nodes(&self) -> usize {
        self.filter.n_nodes()
    }

    fn node_states(&self) -> &[Real] {
        &self.stacked
    }

    fn traffic(&self) -> Option<Traffic> {
        Some(self.traffic)
    }
}

/// One controller per drone, each reading its own drone's estimate: drone `d` runs its own
/// copy of the run's controller (LQR: `u = -K (x_hat_d - x_ref)`, its row `d` applied; MPC:
/// the MPC solved from `x_hat_d`, its own first input applied, with its own warm start) and
/// applies input `d`.
///
/// [`Controller::step`] takes either one state (every drone reads it: the inputs are then
/// those of the single controller) or the team's estimates stacked node by node
/// (`n_drones * n` numbers, what [`crate::sim::Estimation`] hands the controller when its
/// estimator has several nodes, [`Estimator::node_states`]).
///
/// The choices made (documented, not hidden): each drone's controller is the whole team's
/// (it predicts the other drones' inputs from its own estimate, and only its own is
/// applied); the filters' time update uses the lifts actually applied, as if each drone
/// broadcast its lift (the [`ConsensusKalman`] model: "the input known to every drone"),
/// those numbers not counted in [`Traffic`]. The step reports the worst status, the sum of
/// the drones' solver iterations, whether any input saturated and the largest violations.
pub struct DroneWise {
    drones: Vec<Box<dyn Controller>>,
    scratch: Vec<Vec<Real>>,
}

impl DroneWise {
    /// One controller per drone (drone `d` is `drones[d - 1]`), `n_inputs` inputs each (one
    /// lift per drone: `n_inputs` must be the number of drones).
    ///
    /// # Panics
    /// If there is no controller, or `n_inputs` is not the number of controllers.
    pub fn new(drones: Vec<Box<dyn Controller>>, n_inputs: usize) -> Self {
        assert!(
            !drones.is_empty() && n_inputs == drones.len(),
            "one controller per drone, one lift per drone"
        );
        DroneWise {
            scratch: vec![vec![0.0; n_inputs]; drones.len()],
            drones,
        }
    }

    /// Number of drones.
    pub fn n_drones(&self) -> usize {
        self.drones.len()
    }
}

impl std::fmt::Debug for DroneWise {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DroneWise")
            .field("label", &self.label())
            .field("drones", &self.drones.len())
            .finish()
    }
}

fn worse(a: StepStatus, b: StepStatus) -> StepStatus {
    if a == StepStatus::Solved {
        b
    } else {
        a
    }
}

impl Controller for DroneWise {
    fn label(&self) -> &str {
        self.drones[0].label()
    }

    /// # Panics
    /// If `x` is neither one state nor one per drone (`x_ref.len()` numbers each).
    fn step(&mut self, x: &[Real], x_ref: &[Real], u: &mut [Real]) -> StepInfo {
        let n = x_ref.len();
        let nd = self.drones.len();
        assert!(
            x.len() == n || x.len() == nd * n,
            "x has {} numbers: one state ({n}) or one per drone ({})",
            x.len(),
            nd * n
        );
        let mut info: Option<StepInfo> = None;
        for (d, c) in self.drones.iter_mut().enumerate() {
            let xd = if x.len() == n {
                x
            } else {
                &x[d * n..(d + 1) * n]
            };
            let i = c.step(xd, x_ref, &mut self.scratch[d]);
            u[d] = self.scratch[d][d];
            info = Some(match info {
                None => i,
                Some(a) => StepInfo {
                    status: worse(a.status, i.status),
                    iterations: a.iterations + i.iterations,
                    saturated: a.saturated || i.saturated,
                    predicted_violation: a.predicted_violation.max(i.predicted_violation),
                    current_violation: a.current_violation.max(i.current_violation),
                    hard_feasible: match (a.hard_feasible, i.hard_feasible) {
                        (Some(p), Some(q)) => Some(p && q),
                        (p, q) => p.or(q),
                    },
                },
            });
        }
        info.expect("at least one drone")
    }

    fn reset(&mut self) {
        for c in &mut self.drones {
            c.reset();
        }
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
