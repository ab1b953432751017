//! Extended Kalman filter on the exact nonlinear multibody model.
//!
//! State `x = [q', q]` in the study's coordinates (DESIGN.md section 1), input the lift
//! deviations `u` held over each sample `Ts`.
//!
//! * **Prediction.** The estimate is integrated over the hold by colift's own integrator
//!   (the [`MultibodyPlant`] of the exact model: Dormand-Prince 5(4), projected onto the
//!   constraints after every step), so the mean follows the nonlinear model exactly. The
//!   covariance goes through `F = exp(A_c Ts)`, `A_c = df/dx (x_hat, u)` from the
//!   mechanism's automatic differentiation ([`Multibody::linearize_at`], dual numbers): the
//!   Jacobian frozen at the start of the hold. Why not the variational equation
//!   `Phi' = A_c(x(t)) Phi`: it integrates `n + n^2` states (110 for two drones) with a
//!   Jacobian (12 dual evaluations) at every stage of every step; over the study's
//!   `Ts = 0.2 s` the frozen Jacobian differs from the flow's by `O(Ts^2 |dA_c/dt|)`, small
//!   beside the first-order error every EKF makes, and one Jacobian per sample is what a
//!   control loop can afford. `P = F P F' + Q_w`.
//! * **Constraints.** The closed chain makes the state live on `Phi(x) = [C(q); G(q) q'] =
//!   0`. After each update the estimate is projected onto it ([`Multibody::project`]) and
//!   the covariance onto its tangent space, `P = Pi P Pi'`, `Pi = I - J' (J J')^-1 J`,
//!   `J = dPhi/dx = [[0, G], [G, d(G q')/dq]]` (the last block from hyper-dual second
//!   derivatives), so that no variance accumulates along motions the mechanism cannot make.
//! * **Measurements.** The sensors of a [`SensorSet`] read one state each (`H` rows
//!   `e_j'`), and load cells ([`LoadCell`]) the cable tension
//!   `T_i = (f_i - m_di (g + z_i'')) / cos phi_i` of [`Multibody::cable_tensions_in`], with
//!   the input held over the hold that just ended; its Jacobian
//!   `dT_i/dx = (-m_di dz_i''/dx + T_i sin phi_i e_phi_i') / cos phi_i` takes `dz_i''/dx`
//!   from the same dual-number linearization. Rows are processed one scalar at a time from
//!   the prior's linearization (equal to the batch update for diagonal `R`).
//!
//! Allocation: the predict and update steps allocate (the mechanism's linearization,
//! projection and Jacobians return owned matrices); every filter buffer is allocated once.

use super::kalman::validate_general;
use super::{symmetrize, EstimateError, Filter, SensorSet, UpdateInfo};
use crate::model::{Multibody, StateLayout, Workspace};
use crate::sim::actuator::Expm;
use crate::sim::{MultibodyPlant, Plant, MULTIBODY_TOLERANCES};
use crate::Real;
use nalgebra::{DMatrix, DVector};

/// A load cell measuring the tension of drone `drone`'s cable (1..n), N.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadCell {
    /// Drone number, 1..n.
    pub drone: usize,
    /// Noise standard deviation, N (> 0).
    pub sigma: Real,
}

/// The extended Kalman filter (module documentation).
#[derive(Debug, Clone)]
pub struct ExtendedKalman {
    model: Multibody,
    plant: MultibodyPlant,
    ts: Real,
    layout: StateLayout,
    /// State index read by each linear sensor row.
    rows: Vec<usize>,
    cells: Vec<LoadCell>,
    r: Vec<Real>,
    q_w: DMatrix<Real>,
    x: DVector<Real>,
    p: DMatrix<Real>,
    u_last: Vec<Real>,
    work: Workspace<Real>,
    tension: Vec<Real>,
    h: DVector<Real>,
    pc: DVector<Real>,
    tmp: DMatrix<Real>,
}

impl ExtendedKalman {
    /// The filter of `sensors` and `cells` (rows in that order) on `model` sampled at `ts`,
    /// process noise `q_w` (per sample), from `x0` (projected onto the mechanism) with
    /// covariance `p0`. The sensor set must be detectable on the model linearized at rest
    /// (checked as for the linear filters; a load cell counts with its linearization).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        model: Multibody,
        ts: Real,
        sensors: &SensorSet,
        cells: &[LoadCell],
        q_w: &DMatrix<Real>,
        x0: &[Real],
        p0: &DMatrix<Real>,
    ) -> Result<Self, EstimateError> {
        let layout = model.layout();
        let n = layout.n_states();
        if !(ts.is_finite() && ts > 0.0) {
            return Err(EstimateError::Dimension(format!(
                "Ts = {ts}: must be finite and > 0"
            )));
        }
        if sensors.n_drones() != layout.n_drones {
            return Err(EstimateError::Dimension(format!(
                "the sensor set is for {} drones, the model has {}",
                sensors.n_drones(),
                layout.n_drones
            )));
        }
        for c in cells {
            if c.drone == 0 || c.drone > layout.n_drones {
                return Err(EstimateError::SensorDrone {
                    sensor: format!("tension{}", c.drone),
                    drone: c.drone,
                    n_drones: layout.n_drones,
                });
            }
            if !(c.sigma.is_finite() && c.sigma > 0.0) {
                return Err(EstimateError::SensorSigma {
                    sensor: format!("tension{}", c.drone),
                    sigma: c.sigma,
                });
            }
        }
        if x0.len() != n || x0.iter().any(|v| !v.is_finite()) {
            return Err(EstimateError::Dimension(format!(
                "x0 must have {n} finite entries"
            )));
        }
        if p0.shape() != (n, n) || p0.iter().any(|v| !v.is_finite()) {
            return Err(EstimateError::InitialCovariance(format!(
                "must be a finite {n}x{n} matrix"
            )));
        }
        let c = sensors.c();
        let rows: Vec<usize> = (0..c.nrows())
            .map(|i| (0..n).find(|&j| c[(i, j)] != 0.0).unwrap_or(0))
            .collect();
        let mut r: Vec<Real> = sensors.sensors().iter().map(|m| m.sigma.powi(2)).collect();
        r.extend(cells.iter().map(|c| c.sigma.powi(2)));
        let mut filter = ExtendedKalman {
            plant: MultibodyPlant::new("ekf", model.clone(), ts, MULTIBODY_TOLERANCES),
            work: model.workspace(),
            model,
            ts,
            layout,
            rows,
            cells: cells.to_vec(),
            r,
            q_w: q_w.clone(),
            x: DVector::from_column_slice(x0),
            p: p0.clone(),
            u_last: vec![0.0; layout.n_inputs()],
            tension: vec![0.0; layout.n_drones],
            h: DVector::zeros(n),
            pc: DVector::zeros(n),
            tmp: DMatrix::zeros(n, n),
        };
        // Detectability of the rows, linearized at rest (the design point).
        let rest = vec![0.0; n];
        let lin = filter.linearized(&rest, &vec![0.0; layout.n_inputs()])?;
        let hmat = filter.jacobian_rows(&rest, &lin)?;
        let f = Self::transition(&lin, ts);
        let sys = crate::lti::DiscreteSs::new(f, DMatrix::zeros(n, layout.n_inputs()), ts)
            .map_err(|e| EstimateError::Dimension(e.to_string()))?;
        let mut names = sensors.names();
        names.extend(cells.iter().map(|c| format!("tension{}", c.drone)));
        // The mechanism's constraints count as observed: a closed chain's drift along a
        // broken constraint (an integrator of the raw linearization) is no motion of the
        // plant, and the filter keeps its covariance off it.
        let jc = filter.constraint_jacobian(&rest);
        let mut rows_all = DMatrix::zeros(hmat.nrows() + jc.nrows(), n);
        rows_all.view_mut((0, 0), hmat.shape()).copy_from(&hmat);
        rows_all
            .view_mut((hmat.nrows(), 0), jc.shape())
            .copy_from(&jc);
        names.extend((1..=jc.nrows()).map(|i| format!("mechanism_constraint{i}")));
        validate_general(&sys, &rows_all, &names, &layout.state_names(), q_w)?;
        filter
            .model
            .project(filter.x.as_mut_slice())
            .map_err(model_err)?;
        filter.project_covariance()?;
        Ok(filter)
    }

    /// `A_c` at `(x, u)`.
    fn linearized(&self, x: &[Real], u: &[Real]) -> Result<DMatrix<Real>, EstimateError> {
        Ok(self.model.linearize_at(x, u).map_err(model_err)?.a)
    }

    fn transition(a_c: &DMatrix<Real>, ts: Real) -> DMatrix<Real> {
        let mut e = Expm::new(a_c.clone());
        e.compute(ts);
        e.result
    }

    /// Predicted measurements and their Jacobian at `x` with the held input `u_last`.
    fn jacobian_rows(
        &mut self,
        x: &[Real],
        a_c: &DMatrix<Real>,
    ) -> Result<DMatrix<Real>, EstimateError> {
        let n = self.layout.n_states();
        let m = self.rows.len() + self.cells.len();
        let mut hm = DMatrix::zeros(m, n);
        for (i, &j) in self.rows.iter().enumerate() {
            hm[(i, j)] = 1.0;
        }
        if !self.cells.is_empty() {
            self.tensions(x)?;
            for (k, c) in self.cells.iter().enumerate() {
                let d = c.drone - 1;
                let (zi, phi_i) = self.indices(d);
                let phi = x[phi_i];
                let md = self.model.params().m_drones[d];
                let row = self.rows.len() + k;
                for j in 0..n {
                    hm[(row, j)] = -md * a_c[(zi, j)] / phi.cos();
                }
                hm[(row, phi_i)] += self.tension[d] * phi.tan();
            }
        }
        Ok(hm)
    }

    /// (row of `z_i''` in `A_c`, state index of `phi_i`) for drone index `d` (0-based).
    fn indices(&self, d: usize) -> (usize, usize) {
        let n = self.layout.n_drones;
        let nq = self.layout.n_positions();
        (1 + d, nq + 1 + n + d)
    }

    fn tensions(&mut self, x: &[Real]) -> Result<(), EstimateError> {
        self.model
            .cable_tensions_in(x, &self.u_last, &mut self.work, &mut self.tension)
            .map_err(model_err)
    }

    /// `J = dPhi/dx` of the constraints at `x` (module documentation).
    fn constraint_jacobian(&self, x: &[Real]) -> DMatrix<Real> {
        let nq = self.layout.n_positions();
        let nc = self.model.n_constraints();
        let (q, v) = (&x[nq..], &x[..nq]);
        let (_, g) = self.model.jacobians(q);
        let mut j = DMatrix::zeros(2 * nc, 2 * nq);
        j.view_mut((0, nq), (nc, nq)).copy_from(&g);
        j.view_mut((nc, 0), (nc, nq)).copy_from(&g);
        let mut e = vec![0.0; nq];
        for col in 0..nq {
            e[col] = 1.0;
            let (_, c2) = self.model.second_derivatives(q, v, &e);
            e[col] = 0.0;
            for r in 0..nc {
                j[(nc + r, nq + col)] = c2[r];
            }
        }
        j
    }

    /// Orthonormal basis `N` of the tangent space of the mechanism's states at `x`: the
    /// eigenvectors of `J' J` with eigenvalue at most `1e-10` of the largest (null(J); a
    /// redundant constraint loses no direction).
    fn tangent_basis(&self, x: &[Real]) -> Result<DMatrix<Real>, EstimateError> {
        let n = self.layout.n_states();
        let j = self.constraint_jacobian(x);
        if j.nrows() == 0 {
            return Ok(DMatrix::identity(n, n));
        }
        let jtj = j.transpose() * &j;
        if jtj.iter().any(|v| !v.is_finite()) {
            return Err(EstimateError::Model(
                "non-finite constraint Jacobian".into(),
            ));
        }
        let eig = nalgebra::SymmetricEigen::new(jtj);
        let top = eig.eigenvalues.amax().max(Real::MIN_POSITIVE);
        let keep: Vec<usize> = (0..n)
            .filter(|&i| eig.eigenvalues[i] <= 1e-10 * top)
            .collect();
        let mut basis = DMatrix::zeros(n, keep.len());
        for (c, &i) in keep.iter().enumerate() {
            basis.set_column(c, &eig.eigenvectors.column(i));
        }
        Ok(basis)
    }

    fn project_covariance(&mut self) -> Result<(), EstimateError> {
        let basis = self.tangent_basis(self.x.as_slice())?;
        if basis.ncols() == basis.nrows() {
            return Ok(());
        }
        let pi = &basis * basis.transpose();
        self.tmp = &pi * &self.p * &pi;
        symmetrize(&mut self.tmp);
        std::mem::swap(&mut self.p, &mut self.tmp);
        Ok(())
    }

    /// The model the filter runs on.
    pub fn model(&self) -> &Multibody {
        &self.model
    }

    /// Sample time, s.
    pub fn ts(&self) -> Real {
        self.ts
    }

    /// Time update: the estimate integrated over the hold with `u`, `P = F P F' + Q_w`.
    ///
    /// # Errors
    /// [`EstimateError::Model`] if the model cannot be linearized or integrated there (the
    /// estimate is then left where it was).
    ///
    /// # Panics
    /// If `u` does not have one entry per drone.
    pub fn predict(&mut self, u: &[Real]) -> Result<(), EstimateError> {
        assert_eq!(u.len(), self.u_last.len(), "u has the wrong length");
        let a_c = self.linearized(self.x.as_slice(), u)?;
        let f = Self::transition(&a_c, self.ts);
        let mut next = self.x.clone();
        self.plant
            .advance(next.as_mut_slice(), u, &mut |_, _| {})
            .map_err(|e| EstimateError::Model(e.to_string()))?;
        self.x = next;
        self.u_last.copy_from_slice(u);
        self.p = &f * &self.p * f.transpose() + &self.q_w;
        symmetrize(&mut self.p);
        self.project_covariance()
    }

    /// Measurement update with the rows where `valid[i]` (sensors first, then load cells);
    /// a valid non-finite value is skipped and counted. The estimate is then projected onto
    /// the mechanism and the covariance onto its tangent space.
    ///
    /// # Errors
    /// [`EstimateError::Model`] if the model cannot be evaluated at the prior.
    ///
    /// # Panics
    /// If `y` or `valid` does not have one entry per row.
    pub fn update(&mut self, y: &[Real], valid: &[bool]) -> Result<UpdateInfo, EstimateError> {
        let m = self.r.len();
        assert_eq!(y.len(), m, "y has the wrong length");
        assert_eq!(valid.len(), m, "valid has the wrong length");
        let prior = self.x.clone();
        let a_c = if self.cells.is_empty() {
            DMatrix::zeros(0, 0)
        } else {
            self.linearized(prior.as_slice(), &self.u_last.clone())?
        };
        let hm = self.jacobian_rows(prior.as_slice(), &a_c)?;
        let mut info = UpdateInfo {
            nis: 0.0,
            rows_used: 0,
            rows_rejected: 0,
        };
        let n_lin = self.rows.len();
        for i in 0..m {
            if !valid[i] {
                continue;
            }
            if !y[i].is_finite() {
                info.rows_rejected += 1;
                continue;
            }
            // Innovation from the prior's prediction, linearized about it: y - h(x_prior) -
            // H (x - x_prior) for the current iterate x.
            let predicted = if i < n_lin {
                prior[self.rows[i]]
            } else {
                self.tension[self.cells[i - n_lin].drone - 1]
            };
            self.h.copy_from(&hm.row(i).transpose());
            let shift = self.h.dot(&(&self.x - &prior));
            let nu = y[i] - predicted - shift;
            self.pc.gemv(1.0, &self.p, &self.h, 0.0);
            let s = self.h.dot(&self.pc) + self.r[i];
            self.x.axpy(nu / s, &self.pc, 1.0);
            self.p.ger(-1.0 / s, &self.pc, &self.pc, 1.0);
            info.nis += nu * nu / s;
            info.rows_used += 1;
        }
        symmetrize(&mut self.p);
        self.model
            .project(self.x.as_mut_slice())
            .map_err(model_err)?;
        self.project_covariance()?;
        Ok(info)
    }

    /// Current estimate.
    pub fn state(&self) -> &[Real] {
        self.x.as_slice()
    }

    /// Sets the input held over the last hold (what the load cells' model reads) without a
    /// time update (at the start of a run, for instance).
    ///
    /// # Panics
    /// If `u` does not have one entry per drone.
    pub fn set_input(&mut self, u: &[Real]) {
        self.u_last.copy_from_slice(u);
    }

    /// The measurement Jacobian `H` (rows: sensors, then load cells) at the current estimate
    /// with the last input (allocates: a diagnostic).
    pub fn measurement_jacobian(&mut self) -> Result<DMatrix<Real>, EstimateError> {
        let x = self.x.clone();
        let u = self.u_last.clone();
        let a_c = self.linearized(x.as_slice(), &u)?;
        self.jacobian_rows(x.as_slice(), &a_c)
    }

    /// Current covariance.
    pub fn covariance(&self) -> &DMatrix<Real> {
        &self.p
    }

    /// The predicted measurement rows at the current estimate with the last input (sensors,
    /// then load cells): what a noise-free sensor would read.
    pub fn predicted_measurements(&mut self) -> Result<Vec<Real>, EstimateError> {
        let x = self.x.clone();
        let mut out: Vec<Real> = self.rows.iter().map(|&j| x[j]).collect();
        if !self.cells.is_empty() {
            self.tensions(x.as_slice())?;
            out.extend(self.cells.iter().map(|c| self.tension[c.drone - 1]));
        }
        Ok(out)
    }
}

impl Filter for ExtendedKalman {
    fn n_states(&self) -> usize {
        self.layout.n_states()
    }
    fn n_measurements(&self) -> usize {
        self.r.len()
    }
    fn time_update(&mut self, u: &[Real]) -> Result<(), EstimateError> {
        self.predict(u)
    }
    /// A model failure at the prior leaves the estimate unchanged and reports every valid
    /// row as rejected.
    fn measurement_update(&mut self, y: &[Real], valid: &[bool]) -> UpdateInfo {
        match self.update(y, valid) {
            Ok(i) => i,
            Err(_) => UpdateInfo {
                nis: 0.0,
                rows_used: 0,
                rows_rejected: valid.iter().filter(|&&v| v).count(),
            },
        }
    }
    fn estimate(&self) -> &[Real] {
        self.state()
    }
    fn covariance(&self) -> &DMatrix<Real> {
        &self.p
    }
}

fn model_err(e: crate::model::MultibodyError) -> EstimateError {
    EstimateError::Model(e.to_string())
}
