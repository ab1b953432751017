//! State estimation when each drone measures only part of the state: sensors as data,
//! observability (rank, unobservable directions named by state, Gramian, per drone, the
//! minimal sensor sets), and Kalman filters (steady-state from colift's DARE on the dual
//! problem; time-varying with multi-rate and missing measurements).
//!
//! ```
//! use colift::estimate::{observability, SensorSet, Measured, Sensor};
//! use colift::{lti::c2d, model::{paper_linear, Params}};
//! let sys = c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap();
//! // A camera on the beam sees the ball relative to the beam, not the team's altitude.
//! let camera = SensorSet::new(2, vec![Measured { sensor: Sensor::BallCamera, sigma: 0.01 }]).unwrap();
//! let report = observability(&sys, &camera).unwrap();
//! assert!(!report.observable() && !report.team.detectable);
//! ```
//!
//! Randomness: this module draws none; its tests use the streams `estimate-initial`,
//! `estimate-process` and `estimate-measurement` of [`crate::random::Stream`].

mod consistency;
mod distributed;
mod disturbance;
mod ekf;
mod estimator;
mod kalman;
mod observability;
mod sensor;

pub use consistency::{
    chi_square_interval, nees, nees_on_range, ChiSquareMean, Consistency, SampleConsistency,
};
pub use distributed::{ConsensusEstimator, ConsensusKalman, DroneWise, Traffic};
pub use disturbance::{
    AugmentedNoise, DisturbanceModel, OffsetFreeEstimator, OffsetFreeKalman, BALL_FORCE, LOAD_FORCE,
};
pub use ekf::{ExtendedKalman, LoadCell};
pub use estimator::{EkfEstimator, Estimator, KalmanEstimator, KalmanKind, Reading};
pub use kalman::{SteadyStateKalman, TimeVaryingKalman, UpdateInfo};
pub use observability::{
    minimal_sensor_sets, observability, observability_over, Direction, Gramian, LocalObservability,
    ObservabilityReport, Requirement, Unobservable, DEFAULT_GRAMIAN_HORIZON, DETECTABILITY_MARGIN,
    DOMINANT_FRACTION, MAX_CANDIDATES,
};
pub use sensor::{Measured, Sensor, SensorSet};

use crate::control::LqrError;
use nalgebra::DMatrix;

/// One recursive filter, whatever it is (steady-state, time-varying, extended,
/// disturbance-augmented), for a caller that holds its measurement vector (the loop's
/// [`Estimator`] also handles late readings): a time update with the input applied
/// over the hold, a measurement update with the rows present this sample, and its estimate
/// with its covariance. After construction neither update allocates (the extended filter
/// excepted: see [`ExtendedKalman`]).
pub trait Filter {
    /// Length of the estimate.
    fn n_states(&self) -> usize;
    /// Length of a measurement vector.
    fn n_measurements(&self) -> usize;
    /// Time update over one hold with input `u`.
    ///
    /// # Errors
    /// Where the model cannot be advanced (the extended filter's integration).
    fn time_update(&mut self, u: &[Real]) -> Result<(), EstimateError>;
    /// Measurement update with the rows `i` where `valid[i]` (a sensor that did not report
    /// this sample is not valid); a valid but non-finite value is skipped and counted.
    fn measurement_update(&mut self, y: &[Real], valid: &[bool]) -> UpdateInfo;
    /// The current estimate.
    fn estimate(&self) -> &[Real];
    /// Its covariance (the prior after a time update, the posterior after a measurement
    /// update).
    fn covariance(&self) -> &DMatrix<Real>;
}
use crate::linalg::LinalgError;
use crate::Real;

/// Why a sensor set, an analysis or a filter could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EstimateError {
    /// A team needs at least one drone.
    #[error("n_drones = {0}: must be at least 1")]
    Drones(usize),
    /// A sensor names a drone that is not in the team.
    #[error("sensor `{sensor}`: drone {drone}: must be 1 to {n_drones}")]
    SensorDrone {
        /// The sensor.
        sensor: String,
        /// The drone given.
        drone: usize,
        /// Drones in the team.
        n_drones: usize,
    },
    /// A noise standard deviation that is not finite and positive.
    #[error("sensor `{sensor}`: sigma = {sigma}: must be finite and > 0")]
    SensorSigma {
        /// The sensor.
        sensor: String,
        /// The value given.
        sigma: Real,
    },
    /// A sensor that reads no state (the load cell: a constraint force), so it has no row
    /// of `C` in the linear analysis.
    #[error(
        "sensor `{0}` reads a cable tension, a constraint force and not a state: the linear \
         analysis and the filters take the other sensors"
    )]
    NotAState(String),
    /// The same sensor twice.
    #[error("sensor `{0}` is listed twice")]
    DuplicateSensor(String),
    /// Sizes that do not fit.
    #[error("dimension mismatch: {0}")]
    Dimension(String),
    /// A Gramian horizon out of range.
    #[error("Gramian horizon = {0} samples: must be 1 to 10000")]
    Horizon(usize),
    /// Too many candidates to enumerate.
    #[error("{given} candidate sensors: at most {max} (2^{max} subsets) can be enumerated")]
    TooManyCandidates {
        /// Candidates given.
        given: usize,
        /// The limit.
        max: usize,
    },
    /// The sensor set leaves an unstable or marginal mode unobservable: no filter can
    /// estimate it.
    #[error(
        "sensors [{sensors}] are not detectable: unobservable directions {directions} carry \
         modes {modes} on or outside the unit circle"
    )]
    Undetectable {
        /// The sensors.
        sensors: String,
        /// Basis of the unobservable subspace, named by state.
        directions: String,
        /// Eigenvalues of `A` on it.
        modes: String,
    },
    /// The process noise covariance is not valid.
    #[error("Q_w {0}: must be finite, symmetric, positive semidefinite")]
    ProcessNoise(String),
    /// The initial covariance is not valid.
    #[error("P0 {0}")]
    InitialCovariance(String),
    /// `C P C' + R` is not positive definite.
    #[error("the innovation covariance C P C' + R is not positive definite")]
    InnovationCovariance,
    /// The dual Riccati equation failed.
    #[error("filter Riccati equation (DARE on the dual problem): {0}")]
    Riccati(#[from] LqrError),
    /// A bounded decomposition failed.
    #[error(transparent)]
    Linalg(#[from] LinalgError),
    /// The nonlinear model could not be advanced or linearized.
    #[error("model: {0}")]
    Model(String),
}

/// Two-sided 95 % interval `[q_0.025, q_0.975]` of the chi-square law with `dof` degrees of
/// freedom, by the Wilson-Hilferty approximation
/// `q_p = k (1 - 2/(9k) + z_p sqrt(2/(9k)))^3`, `z_0.975 = 1.959963984540054`. Relative
/// error against tables (checked in the tests): the upper quantile below 1 % from `k = 3`,
/// both below 1 % from `k = 10`, 0.1 % from `k = 100`, 0.01 % from `k = 1000`; the lower
/// quantile is poor for small `k` (about 16 % at `k = 3`). For a test of an average of `M` samples of `chi2(k)`, divide
/// `chi_square_95(M k)` by `M`.
///
/// # Panics
/// If `dof == 0`.
pub fn chi_square_95(dof: usize) -> (Real, Real) {
    assert!(dof > 0, "chi-square with 0 degrees of freedom");
    const Z: Real = 1.959963984540054;
    let k = dof as Real;
    let h = 2.0 / (9.0 * k);
    let q = |z: Real| k * (1.0 - h + z * h.sqrt()).powi(3).max(0.0);
    (q(-Z), q(Z))
}

/// `out = a b` without allocating (square `n x n`, the filters' covariance products).
fn mul_into(out: &mut DMatrix<Real>, a: &DMatrix<Real>, b: &DMatrix<Real>) {
    let n = a.nrows();
    for j in 0..n {
        for i in 0..n {
            let mut acc = 0.0;
            for k in 0..n {
                acc += a[(i, k)] * b[(k, j)];
            }
            out[(i, j)] = acc;
        }
    }
}

/// `P = (P + P') / 2`, in place.
fn symmetrize(p: &mut DMatrix<Real>) {
    let n = p.nrows();
    for j in 0..n {
        for i in 0..j {
            let v = 0.5 * (p[(i, j)] + p[(j, i)]);
            p[(i, j)] = v;
            p[(j, i)] = v;
        }
    }
}
