//! Disturbance-augmented model for offset-free control.
//!
//! The plant `x+ = A x + B u + B_d d`, `y = C x + v`, with constant disturbances
//! `d+ = d` (integrating disturbances): a horizontal force on the load ([`LOAD_FORCE`], N,
//! at the beam's centre) and a lift bias per drone (`bias1..`, N, entering as the inputs
//! do: `B_d`'s bias columns are `B`'s). The augmented state `[x; d]` has
//!
//! ```text
//! A_a = [[A, B_d], [0, I]],   B_a = [B; 0],   C_a = [C, 0]
//! ```
//!
//! and a Kalman filter on it estimates `d` from the measurements alone. The augmented pair
//! is detectable only if `(A, C)` is and `rank [[A - I, B_d], [C, 0]] = n_x + n_d`
//! (Pannocchia and Rawlings 2003), so `n_d` is at most the number of measurements
//! (checked first, then the detectability of the augmented pair by the same test as every
//! filter, naming the undetectable directions: [`EstimateError::Undetectable`]).
//! With `n_d` equal to the number of measurements and a stable closed loop, the filter's
//! steady state reproduces the measurements exactly (the innovation is zero), so the
//! target computed from `d_hat` puts the controlled outputs at their reference whatever
//! the true disturbance: offset-free ([`crate::control::OffsetFreeMpc`]).
//!
//! In the loop ([`OffsetFreeKalman`], an [`Estimator`]) the augmented model is filtered by
//! the time-varying Kalman filter of [`KalmanEstimator`] on the readings as they arrive:
//! the rows present at each sample (multi-rate sensors, dropouts), a late reading applied
//! at the sample it was taken; the simulator hands `d_hat` to the controller
//! ([`crate::control::Controller::read_disturbance`]).
//!
//! The force columns come from the mechanism's automatic differentiation: the exact model
//! with two more inputs, horizontal forces at the beam's centre and on the ball (point
//! forces `J_k' F`), linearized at rest by dual numbers, with the constraints enforced; the
//! continuous `[B, B_load, B_ball]` is held over the sample with `A` (zero-order hold).
//! The load force alone is invisible at steady state to the camera and the altitudes (it
//! only deflects the cables): a cable angle must be measured for it to be detectable.

use super::kalman::validate_general;
use super::UpdateInfo;
use super::{EstimateError, Estimator, KalmanEstimator, KalmanKind, Reading, SteadyStateKalman};
use crate::lti::{c2d, ContinuousSs, DiscreteSs};
use crate::model::{Engine, Mechanism, Multibody, PointMass, Scalar};
use crate::Real;
use nalgebra::DMatrix;

/// Name of the load-force disturbance (horizontal, at the beam's centre).
pub const LOAD_FORCE: &str = "load_force_x";
/// Name of the ball-force disturbance (horizontal, on the ball: its drag).
pub const BALL_FORCE: &str = "ball_force_x";

/// The plant model with its disturbance channels (module documentation).
#[derive(Debug, Clone)]
pub struct DisturbanceModel {
    plant: DiscreteSs,
    b_d: DMatrix<Real>,
    names: Vec<String>,
    state_names: Vec<String>,
}

/// The exact model with horizontal forces at the beam's centre and on the ball as two extra
/// inputs.
struct LoadForced<'a>(&'a Multibody);

impl Mechanism for LoadForced<'_> {
    fn n_coordinates(&self) -> usize {
        self.0.n_coordinates()
    }
    fn n_inputs(&self) -> usize {
        Mechanism::n_inputs(self.0) + 2
    }
    fn n_constraints(&self) -> usize {
        Mechanism::n_constraints(self.0)
    }
    fn points(&self) -> &[PointMass] {
        self.0.points()
    }
    fn gravity(&self) -> Real {
        self.0.gravity()
    }
    fn evaluate<D: Scalar>(&self, q: &[D], points: &mut [D], constraints: &mut [D]) {
        self.0.evaluate(q, points, constraints)
    }
    fn force<D: Scalar>(&self, q: &[D], u: &[D], force: &mut [D]) {
        self.0.force(q, &u[..u.len() - 2], force)
    }
    fn dissipation<D: Scalar>(&self, q: &[D], v: &[D], mass: &[D], force: &mut [D]) {
        self.0.dissipation(q, v, mass, force)
    }
    fn has_point_forces(&self) -> bool {
        true
    }
    fn point_forces<D: Scalar>(&self, u: &[D], p: &[D], pv: &[D], forces: &mut [D]) {
        let m = u.len() - 2;
        if self.0.has_point_forces() {
            self.0.point_forces(&u[..m], p, pv, forces);
        }
        // The points: the drones, the beam's centre, its direction, the ball.
        let centre = 2 * self.0.layout().n_drones;
        forces[centre] += u[m];
        forces[centre + 4] += u[m + 1];
    }
    fn dependent(&self) -> Vec<usize> {
        self.0.dependent()
    }
    fn movable(&self) -> Vec<usize> {
        self.0.movable()
    }
}

impl DisturbanceModel {
    /// The model of `model` (no drag: the design model) linearized at rest and sampled at
    /// `ts`, with the load force, the force on the ball and a lift bias per drone:
    /// `d = [load_force_x, ball_force_x, bias1, ..]`.
    /// The plant part is [`Multibody::linearize`]'s `full` model (constraint-breaking
    /// motions decaying), sampled with a zero-order hold.
    pub fn load_and_bias(model: &Multibody, ts: Real) -> Result<Self, EstimateError> {
        let all: Vec<usize> = (1..=model.layout().n_drones).collect();
        Self::load_and_bias_on(model, ts, &all)
    }

    /// [`DisturbanceModel::load_and_bias`] with lift biases on the drones numbered `drones`
    /// only (1..n, in order): `d = [load_force_x, ball_force_x, bias<i> for i in drones]`.
    ///
    /// With more than two drones on the rigid load, lift biases that add no net vertical
    /// force and no torque on the load (an internal force: `+1, -2, +1` N on three drones)
    /// move nothing, so no sensor of the state sees them, and they move no controlled
    /// output either: biases on the two outer drones `[1, n]` carry every bias that acts
    /// (as its equivalent net force and torque), and a bias on every drone leaves the
    /// augmented pair with directions no sensor sees.
    ///
    /// # Errors
    /// [`EstimateError::Dimension`] for a drone outside 1..n or listed out of order.
    pub fn load_and_bias_on(
        model: &Multibody,
        ts: Real,
        drones: &[usize],
    ) -> Result<Self, EstimateError> {
        let n_drones = model.layout().n_drones;
        if drones.iter().any(|&d| d == 0 || d > n_drones) || drones.windows(2).any(|w| w[0] >= w[1])
        {
            return Err(EstimateError::Dimension(format!(
                "biased drones {drones:?}: numbers 1 to {n_drones}, increasing"
            )));
        }
        let err = |e: String| EstimateError::Model(e);
        let lin = model.linearize().map_err(|e| err(e.to_string()))?;
        let layout = model.layout();
        let (n, m) = (layout.n_states(), layout.n_inputs());
        let engine = Engine::new(LoadForced(model));
        let forced = engine
            .linearize_at(&vec![0.0; n], &vec![0.0; m + 2])
            .map_err(|e| err(e.to_string()))?;
        let mut b = DMatrix::zeros(n, m + 2);
        b.view_mut((0, 0), (n, m)).copy_from(&lin.full.b);
        b.set_column(m, &forced.b.column(m));
        b.set_column(m + 1, &forced.b.column(m + 1));
        let cont = ContinuousSs::new(lin.full.a.clone(), b).map_err(|e| err(e.to_string()))?;
        let disc = c2d(&cont, ts).map_err(|e| err(e.to_string()))?;
        let plant = DiscreteSs::new(disc.a.clone(), disc.b.columns(0, m).into_owned(), ts)
            .map_err(|e| err(e.to_string()))?;
        let mut b_d = DMatrix::zeros(n, 2 + drones.len());
        b_d.set_column(0, &disc.b.column(m));
        b_d.set_column(1, &disc.b.column(m + 1));
        for (j, &d) in drones.iter().enumerate() {
            b_d.set_column(2 + j, &plant.b.column(d - 1));
        }
        let mut names = vec![LOAD_FORCE.to_string(), BALL_FORCE.to_string()];
        names.extend(drones.iter().map(|i| format!("bias{i}")));
        Ok(DisturbanceModel {
            plant,
            b_d,
            names,
            state_names: layout.state_names(),
        })
    }

    /// Any plant with disturbance columns `b_d` (`n_x x n_d`) named `names`; the plant's
    /// states named `state_names`.
    pub fn new(
        plant: DiscreteSs,
        b_d: DMatrix<Real>,
        names: Vec<String>,
        state_names: Vec<String>,
    ) -> Result<Self, EstimateError> {
        let n = plant.n_states();
        if b_d.nrows() != n || b_d.ncols() != names.len() || state_names.len() != n {
            return Err(EstimateError::Dimension(format!(
                "B_d is {}x{} with {} names and {} state names, the plant has {n} states",
                b_d.nrows(),
                b_d.ncols(),
                names.len(),
                state_names.len()
            )));
        }
        Ok(DisturbanceModel {
            plant,
            b_d,
            names,
            state_names,
        })
    }

    /// The plant part `(A, B)`.
    pub fn plant(&self) -> &DiscreteSs {
        &self.plant
    }

    /// `B_d` (`n_x x n_d`).
    pub fn b_d(&self) -> &DMatrix<Real> {
        &self.b_d
    }

    /// Names of the disturbances.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Number of disturbances.
    pub fn n_disturbances(&self) -> usize {
        self.names.len()
    }

    /// The augmented model `(A_a, B_a)` of the module documentation.
    pub fn augmented(&self) -> DiscreteSs {
        let (n, nd, m) = (
            self.plant.n_states(),
            self.n_disturbances(),
            self.plant.n_inputs(),
        );
        let mut a = DMatrix::identity(n + nd, n + nd);
        a.view_mut((0, 0), (n, n)).copy_from(&self.plant.a);
        a.view_mut((0, n), (n, nd)).copy_from(&self.b_d);
        let mut b = DMatrix::zeros(n + nd, m);
        b.view_mut((0, 0), (n, m)).copy_from(&self.plant.b);
        DiscreteSs::new(a, b, self.plant.ts).expect("sizes built to fit")
    }

    /// Names of the augmented states: the plant's, then `d_<name>`.
    pub fn augmented_names(&self) -> Vec<String> {
        let mut v = self.state_names.clone();
        v.extend(self.names.iter().map(|d| format!("d_{d}")));
        v
    }
}

/// The Kalman filter of the augmented model on measurements `y = C x` (module
/// documentation): steady-state gain from colift's DARE on the dual problem.
#[derive(Debug, Clone)]
pub struct OffsetFreeEstimator {
    kf: SteadyStateKalman,
    n_plant: usize,
    /// The unobservable (stable) directions of the augmented pair, if any, named.
    pub unobservable: Vec<String>,
}

impl OffsetFreeEstimator {
    /// The filter of `model` with measurement matrix `c` (`p x n_x`, rows named `rows`),
    /// noise covariance `r`, process noise `q_x` on the plant states and `q_d` on the
    /// disturbances (their random walk: the filter's speed), from zero.
    ///
    /// # Errors
    /// [`EstimateError::Dimension`] if there are more disturbances than measurements;
    /// [`EstimateError::Undetectable`] if the augmented pair is not detectable (naming the
    /// directions, with the disturbances as `d_<name>`).
    pub fn new(
        model: &DisturbanceModel,
        c: &DMatrix<Real>,
        r: &DMatrix<Real>,
        rows: &[String],
        q_x: &DMatrix<Real>,
        q_d: &DMatrix<Real>,
    ) -> Result<Self, EstimateError> {
        let (n, nd) = (model.plant.n_states(), model.n_disturbances());
        if nd > c.nrows() {
            return Err(EstimateError::Dimension(format!(
                "{nd} disturbances [{}] but {} measurements: an augmented model is detectable \
                 only with at most as many disturbances as measurements",
                model.names.join(", "),
                c.nrows()
            )));
        }
        if c.ncols() != n || q_x.shape() != (n, n) || q_d.shape() != (nd, nd) {
            return Err(EstimateError::Dimension(format!(
                "C must have {n} columns, Q_x be {n}x{n} and Q_d {nd}x{nd}"
            )));
        }
        let aug = model.augmented();
        let mut ca = DMatrix::zeros(c.nrows(), n + nd);
        ca.view_mut((0, 0), (c.nrows(), n)).copy_from(c);
        let mut q = DMatrix::zeros(n + nd, n + nd);
        q.view_mut((0, 0), (n, n)).copy_from(q_x);
        q.view_mut((n, n), (nd, nd)).copy_from(q_d);
        let names = model.augmented_names();
        let u = validate_general(&aug, &ca, rows, &names, &q)?;
        let kf =
            SteadyStateKalman::with_outputs(&aug, &ca, r, rows, &names, &q, &vec![0.0; n + nd])?;
        Ok(OffsetFreeEstimator {
            kf,
            n_plant: n,
            unobservable: u.directions.iter().map(|d| d.to_string()).collect(),
        })
    }

    /// The filter on the augmented model.
    pub fn filter(&self) -> &SteadyStateKalman {
        &self.kf
    }

    /// Mutable access (predict, update).
    pub fn filter_mut(&mut self) -> &mut SteadyStateKalman {
        &mut self.kf
    }

    /// The plant-state estimate `x_hat`.
    pub fn state(&self) -> &[Real] {
        &self.kf.state()[..self.n_plant]
    }

    /// The disturbance estimate `d_hat`.
    pub fn disturbance(&self) -> &[Real] {
        &self.kf.state()[self.n_plant..]
    }
}

/// Noise and start of an [`OffsetFreeKalman`]: measurement variances, process noise on the
/// plant states and the disturbances' random walk, the initial estimate and covariance.
#[derive(Debug, Clone)]
pub struct AugmentedNoise {
    /// Measurement noise variance of each row of `C`.
    pub r: Vec<Real>,
    /// Process noise covariance on the plant states (`n_x x n_x`), per sample.
    pub q_x: DMatrix<Real>,
    /// The disturbances' random walk covariance (`n_d x n_d`), per sample.
    pub q_d: DMatrix<Real>,
    /// Initial plant-state estimate.
    pub x0: Vec<Real>,
    /// Initial covariance of the plant states (`n_x x n_x`).
    pub p0_x: DMatrix<Real>,
    /// Initial covariance of the disturbances (`n_d x n_d`), around `d = 0`.
    pub p0_d: DMatrix<Real>,
}

/// The disturbance-augmented time-varying Kalman filter in the loop (module
/// documentation): [`KalmanEstimator`] (time-varying kind) on `(A_a, B_a, C_a)` with the
/// prior `[x0; 0]`, `blkdiag(P0_x, P0_d)` and the process noise `blkdiag(Q_x, Q_d)`. As an
/// [`Estimator`] its state, standard deviations and covariance are the plant's (the first
/// `n_x` states: the run CSV's `_hat`/`_sd` columns and the figures), and
/// [`Estimator::disturbance`] is `d_hat`. Allocates nothing per step.
#[derive(Debug, Clone)]
pub struct OffsetFreeKalman {
    kf: KalmanEstimator,
    n_plant: usize,
    p_plant: DMatrix<Real>,
    names: Vec<String>,
}

impl OffsetFreeKalman {
    /// The filter of `model` on the rows of `c` (`p x n_x`, named `row_names`) with `noise`;
    /// `rows[i]` is the row of `c` that channel `i` of the run's sensor suite feeds
    /// (`None`: not used), `latency` the largest latency of a used channel, samples.
    ///
    /// # Errors
    /// The checks of [`OffsetFreeEstimator::new`] (at most as many disturbances as rows, the
    /// augmented pair detectable, naming the directions) and of [`KalmanEstimator::new`].
    pub fn new(
        model: &DisturbanceModel,
        c: &DMatrix<Real>,
        row_names: &[String],
        noise: &AugmentedNoise,
        rows: Vec<Option<usize>>,
        latency: usize,
    ) -> Result<Self, EstimateError> {
        let (n, nd) = (model.plant.n_states(), model.n_disturbances());
        if nd > c.nrows() {
            return Err(EstimateError::Dimension(format!(
                "{nd} disturbances [{}] but {} measurements: an augmented model is detectable \
                 only with at most as many disturbances as measurements",
                model.names.join(", "),
                c.nrows()
            )));
        }
        let square = |m: &DMatrix<Real>, k: usize| m.shape() == (k, k);
        let fits = [
            ("C", c.ncols() == n),
            ("Q_x", square(&noise.q_x, n)),
            ("Q_d", square(&noise.q_d, nd)),
            ("P0_x", square(&noise.p0_x, n)),
            ("P0_d", square(&noise.p0_d, nd)),
            ("x0", noise.x0.len() == n),
        ];
        if let Some((what, _)) = fits.iter().find(|(_, ok)| !ok) {
            return Err(EstimateError::Dimension(format!(
                "{what} does not fit {n} plant states and {nd} disturbances (C: {n} columns; \
                 Q_x, P0_x: {n}x{n}; Q_d, P0_d: {nd}x{nd}; x0: {n})"
            )));
        }
        let aug = model.augmented();
        let mut ca = DMatrix::zeros(c.nrows(), n + nd);
        ca.view_mut((0, 0), (c.nrows(), n)).copy_from(c);
        let block = |x: &DMatrix<Real>, d: &DMatrix<Real>| {
            let mut m = DMatrix::zeros(n + nd, n + nd);
            m.view_mut((0, 0), (n, n)).copy_from(x);
            m.view_mut((n, n), (nd, nd)).copy_from(d);
            m
        };
        let mut x0 = noise.x0.clone();
        x0.resize(n + nd, 0.0);
        let kf = KalmanEstimator::with_outputs(
            KalmanKind::TimeVarying,
            &aug,
            &ca,
            &noise.r,
            row_names,
            &model.augmented_names(),
            &block(&noise.q_x, &noise.q_d),
            &x0,
            &block(&noise.p0_x, &noise.p0_d),
            rows,
            latency,
            false,
        )?;
        let mut f = OffsetFreeKalman {
            kf,
            n_plant: n,
            p_plant: DMatrix::zeros(n, n),
            names: model.names.clone(),
        };
        f.copy_block();
        Ok(f)
    }

    /// Names of the disturbances (the order of [`Estimator::disturbance`]).
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The covariance of the whole augmented state `[x; d]`.
    pub fn augmented_covariance(&self) -> &DMatrix<Real> {
        self.kf.covariance()
    }

    /// The standard deviations of `d_hat` into `out` (one per disturbance).
    pub fn disturbance_sd(&self, out: &mut [Real]) {
        let p = self.kf.covariance();
        for (i, o) in out.iter_mut().enumerate() {
            *o = p[(self.n_plant + i, self.n_plant + i)].max(0.0).sqrt();
        }
    }

    fn copy_block(&mut self) {
        let n = self.n_plant;
        self.p_plant
            .copy_from(&self.kf.covariance().view((0, 0), (n, n)));
    }
}

impl Estimator for OffsetFreeKalman {
    fn n_states(&self) -> usize {
        self.n_plant
    }
    fn reset(&mut self) {
        self.kf.reset();
        self.copy_block();
    }
    fn update(&mut self, k: usize, arrived: &[Option<Reading>]) -> UpdateInfo {
        let info = self.kf.update(k, arrived);
        self.copy_block();
        info
    }
    fn predict(&mut self, u: &[Real]) {
        self.kf.predict(u);
        self.copy_block();
    }
    fn state(&self) -> &[Real] {
        &self.kf.state()[..self.n_plant]
    }
    fn sd(&self, out: &mut [Real]) {
        for (i, o) in out.iter_mut().enumerate().take(self.n_plant) {
            *o = self.p_plant[(i, i)].max(0.0).sqrt();
        }
    }
    fn covariance(&self) -> &DMatrix<Real> {
        &self.p_plant
    }
    fn disturbance(&self) -> &[Real] {
        &self.kf.state()[self.n_plant..]
    }
}
