//! Observability of a sensor set on a discrete model: the rank of
//! `O = [C; CA; ..; C A^(n-1)]` (bounded SVD), its null space (the unobservable subspace)
//! named by state, the modes of `A` on it (detectability), the finite-horizon observability
//! Gramian, and what each drone's own sensors observe.
//!
//! The Gramian is the Fisher information of the initial state from `H` noisy samples,
//! `W_H = sum_{k=0}^{H-1} (A^k)' C' R^-1 C A^k` (SI units, `R = diag(sigma^2)`): the
//! infinite sum diverges on the study's marginal modes (the integrators at `z = 1`), so the
//! horizon is finite and stated ([`DEFAULT_GRAMIAN_HORIZON`] samples unless given).

use super::{EstimateError, SensorSet};
use crate::linalg;
use crate::lti::{obsv, DiscreteSs};
use crate::model::StateLayout;
use crate::Real;
use nalgebra::{Complex, DMatrix, SymmetricEigen};
use std::fmt;

/// Gramian horizon used by [`observability`], samples (5 s at the study's `Ts = 0.2 s`).
pub const DEFAULT_GRAMIAN_HORIZON: usize = 25;
/// At most this many candidates in [`minimal_sensor_sets`] (2^20 subsets).
pub const MAX_CANDIDATES: usize = 20;
/// An entry of a direction is named when at least this fraction of its largest entry.
pub const DOMINANT_FRACTION: Real = 0.1;
/// A mode of `A` on the unobservable subspace with `|z| >= 1 - DETECTABILITY_MARGIN` makes
/// the set undetectable.
/// (`1e-6`: a double integrator's Jordan block splits by about `sqrt(eps)` in floating point.)
pub const DETECTABILITY_MARGIN: Real = 1e-6;

/// A direction of the state space (unit vector), with its dominant states named.
#[derive(Debug, Clone, PartialEq)]
pub struct Direction {
    /// Unit vector in state order.
    pub vector: Vec<Real>,
    /// States whose entry is at least [`DOMINANT_FRACTION`] of the largest, by decreasing
    /// magnitude: `(name, entry)`.
    pub dominant: Vec<(String, Real)>,
}

impl Direction {
    fn new(v: &[Real], names: &[String]) -> Self {
        let norm = v
            .iter()
            .map(|x| x * x)
            .sum::<Real>()
            .sqrt()
            .max(Real::MIN_POSITIVE);
        // Sign: the largest entry positive.
        let big = v
            .iter()
            .cloned()
            .fold(0.0, |m: Real, x| if x.abs() > m.abs() { x } else { m });
        let s = if big < 0.0 { -1.0 / norm } else { 1.0 / norm };
        let vector: Vec<Real> = v.iter().map(|x| x * s).collect();
        let amax = vector.iter().fold(0.0, |m: Real, x| m.max(x.abs()));
        let mut dominant: Vec<(usize, String, Real)> = vector
            .iter()
            .zip(names)
            .enumerate()
            .filter(|(_, (x, _))| x.abs() >= DOMINANT_FRACTION * amax && x.abs() > 0.0)
            .map(|(i, (x, n))| (i, n.clone(), *x))
            .collect();
        // By decreasing magnitude (equal to 1e-9: in state order).
        dominant.sort_by(|a, b| {
            let key = |x: Real| (x.abs() * 1e9).round();
            key(b.2).total_cmp(&key(a.2)).then(a.0.cmp(&b.0))
        });
        let dominant = dominant.into_iter().map(|(_, n, x)| (n, x)).collect();
        Direction { vector, dominant }
    }

    /// The dominant state names only.
    pub fn states(&self) -> Vec<&str> {
        self.dominant.iter().map(|(n, _)| n.as_str()).collect()
    }
}

impl fmt::Display for Direction {
    /// `0.707 z1 + 0.707 z2`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, (n, x)) in self.dominant.iter().enumerate() {
            match (i, *x < 0.0) {
                (0, false) => write!(f, "{x:.3} {n}")?,
                (0, true) => write!(f, "-{:.3} {n}", -x)?,
                (_, false) => write!(f, " + {x:.3} {n}")?,
                (_, true) => write!(f, " - {:.3} {n}", -x)?,
            }
        }
        Ok(())
    }
}

/// Formats a list of directions as `[a; b]`.
pub(crate) fn list(d: &[Direction]) -> String {
    let v: Vec<String> = d.iter().map(|d| d.to_string()).collect();
    format!("[{}]", v.join("; "))
}

/// The unobservable part of one sensor set.
#[derive(Debug, Clone, PartialEq)]
pub struct Unobservable {
    /// Rank of the observability matrix.
    pub rank: usize,
    /// Basis of the unobservable subspace (null space of `O`), in reduced echelon form so
    /// that each vector starts at its own state (readable: `z1 + z2`, not a rotation of it).
    pub directions: Vec<Direction>,
    /// Eigenvalues of `A` restricted to the unobservable subspace.
    pub modes: Vec<Complex<Real>>,
    /// Every unobservable mode strictly inside the unit circle (by
    /// [`DETECTABILITY_MARGIN`]): a Kalman filter exists.
    pub detectable: bool,
}

impl Unobservable {
    /// Full rank.
    pub fn observable(&self) -> bool {
        self.directions.is_empty()
    }
}

/// The observability Gramian `W_H` over `horizon` samples (module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct Gramian {
    /// Horizon `H`, samples.
    pub horizon: usize,
    /// Largest eigenvalue of `W_H`.
    pub max_eigenvalue: Real,
    /// Smallest eigenvalue of `W_H` (about 0 when not observable).
    pub min_eigenvalue: Real,
    /// `max / min`, `None` when `W_H` is singular to working precision (not observable).
    pub condition: Option<Real>,
    /// The eigenvector of the smallest eigenvalue: the least observable direction.
    pub weakest: Direction,
}

/// What one drone's own sensors observe.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalObservability {
    /// Drone number, 1..n.
    pub drone: usize,
    /// Its sensors (the camera if it carries it).
    pub sensors: Vec<String>,
    /// Rank and unobservable directions with these sensors alone.
    pub unobservable: Unobservable,
}

/// The observability of a sensor set on a discrete model ([`observability`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ObservabilityReport {
    /// Number of states.
    pub n_states: usize,
    /// The sensors, in row order.
    pub sensors: Vec<String>,
    /// The team's unobservable part (all sensors together).
    pub team: Unobservable,
    /// The Gramian of all sensors.
    pub gramian: Gramian,
    /// Per drone, 1..n.
    pub per_drone: Vec<LocalObservability>,
}

impl ObservabilityReport {
    /// The team observes every state.
    pub fn observable(&self) -> bool {
        self.team.observable()
    }
}

fn check_dims(sys: &DiscreteSs, sensors: &SensorSet) -> Result<(), EstimateError> {
    if sys.n_states() != sensors.n_states() {
        return Err(EstimateError::Dimension(format!(
            "the model has {} states, the sensor set is for {} drones ({} states)",
            sys.n_states(),
            sensors.n_drones(),
            sensors.n_states()
        )));
    }
    Ok(())
}

/// Rank of `O` and the unobservable subspace of `(A, C)`.
pub(crate) fn unobservable(
    a: &DMatrix<Real>,
    c: &DMatrix<Real>,
    names: &[String],
) -> Result<Unobservable, EstimateError> {
    let n = a.nrows();
    // Orthonormal null-space basis N (n x d) of O.
    let null: DMatrix<Real> = if c.nrows() == 0 {
        DMatrix::identity(n, n)
    } else {
        let o = obsv(a, c).map_err(|e| EstimateError::Dimension(e.to_string()))?;
        let svd = linalg::svd(&o, false, true)?;
        let rank = linalg::rank_of(&svd.singular_values, o.nrows(), o.ncols());
        let vt = svd.v_t.as_ref().expect("V asked for");
        // Rows of V' beyond the rank, and (if O has fewer rows than n) the complement.
        let mut rows: Vec<Vec<Real>> = (rank..vt.nrows())
            .map(|i| vt.row(i).iter().cloned().collect())
            .collect();
        if vt.nrows() < n {
            // Complete with the orthogonal complement of V's rows (Gram-Schmidt on e_j).
            let mut basis: Vec<Vec<Real>> = (0..vt.nrows())
                .map(|i| vt.row(i).iter().cloned().collect())
                .collect();
            for j in 0..n {
                let mut e = vec![0.0; n];
                e[j] = 1.0;
                for b in &basis {
                    let d: Real = b.iter().zip(&e).map(|(x, y)| x * y).sum();
                    e.iter_mut().zip(b).for_each(|(x, y)| *x -= d * y);
                }
                let nrm = e.iter().map(|x| x * x).sum::<Real>().sqrt();
                if nrm > 1e-8 {
                    e.iter_mut().for_each(|x| *x /= nrm);
                    basis.push(e.clone());
                    rows.push(e);
                }
            }
        }
        DMatrix::from_fn(n, rows.len(), |i, j| rows[j][i])
    };
    let d = null.ncols();
    let modes = if d == 0 {
        Vec::new()
    } else {
        linalg::eigenvalues(&(null.transpose() * a * &null))?
    };
    let detectable = modes.iter().all(|z| z.norm() < 1.0 - DETECTABILITY_MARGIN);
    let directions = echelon(&null.transpose())
        .iter()
        .map(|v| Direction::new(v, names))
        .collect();
    Ok(Unobservable {
        rank: n - d,
        directions,
        modes,
        detectable,
    })
}

/// Reduced row echelon form of the rows of `m` (d x n, full row rank), partial pivoting;
/// entries below `1e-10` of the row's largest set to 0.
fn echelon(m: &DMatrix<Real>) -> Vec<Vec<Real>> {
    let (d, n) = m.shape();
    let mut r: Vec<Vec<Real>> = (0..d).map(|i| m.row(i).iter().cloned().collect()).collect();
    let mut row = 0;
    for col in 0..n {
        if row == d {
            break;
        }
        let (p, pv) = (row..d)
            .map(|i| (i, r[i][col].abs()))
            .fold((row, 0.0), |b, x| if x.1 > b.1 { x } else { b });
        if pv < 1e-9 {
            continue;
        }
        r.swap(row, p);
        let piv = r[row][col];
        r[row].iter_mut().for_each(|x| *x /= piv);
        for i in 0..d {
            if i != row {
                let f = r[i][col];
                if f != 0.0 {
                    let src = r[row].clone();
                    r[i].iter_mut().zip(&src).for_each(|(x, y)| *x -= f * y);
                }
            }
        }
        row += 1;
    }
    for v in &mut r {
        let amax = v.iter().fold(0.0, |m: Real, x| m.max(x.abs()));
        v.iter_mut().for_each(|x| {
            if x.abs() < 1e-10 * amax {
                *x = 0.0
            }
        });
    }
    r
}

/// The finite-horizon Gramian of `(A, C, R)`.
fn gramian(
    a: &DMatrix<Real>,
    c: &DMatrix<Real>,
    r: &DMatrix<Real>,
    horizon: usize,
    names: &[String],
) -> Result<Gramian, EstimateError> {
    let n = a.nrows();
    let rinv = DMatrix::from_diagonal(&r.diagonal().map(|s| 1.0 / s));
    let ctrc = c.transpose() * rinv * c;
    let mut w = DMatrix::zeros(n, n);
    let mut ak = DMatrix::identity(n, n);
    for _ in 0..horizon {
        w += ak.transpose() * &ctrc * &ak;
        ak = a * ak;
    }
    if w.iter().any(|x| !x.is_finite()) {
        return Err(EstimateError::Linalg(linalg::LinalgError::NonFinite {
            what: "observability Gramian",
        }));
    }
    let budget = linalg::SWEEPS_PER_DIMENSION * n.max(1);
    let eig = SymmetricEigen::try_new(w, Real::EPSILON, budget).ok_or(
        linalg::LinalgError::NoConvergence {
            what: "observability Gramian eigenvalues",
            iterations: budget,
        },
    )?;
    let (imin, imax) = (eig.eigenvalues.imin(), eig.eigenvalues.imax());
    let (lmin, lmax) = (eig.eigenvalues[imin], eig.eigenvalues[imax]);
    let singular = lmin.is_nan() || lmin <= lmax * (n as Real) * 1e-13;
    let weakest: Vec<Real> = eig.eigenvectors.column(imin).iter().cloned().collect();
    Ok(Gramian {
        horizon,
        max_eigenvalue: lmax,
        min_eigenvalue: lmin,
        condition: if singular || lmax <= 0.0 {
            None
        } else {
            Some(lmax / lmin)
        },
        weakest: Direction::new(&weakest, names),
    })
}

/// The observability of `sensors` on `sys` (its `A`; its own `C` is not used): the team's
/// rank, unobservable directions and modes, the Gramian over
/// [`DEFAULT_GRAMIAN_HORIZON`] samples, and per drone what its own sensors observe.
pub fn observability(
    sys: &DiscreteSs,
    sensors: &SensorSet,
) -> Result<ObservabilityReport, EstimateError> {
    observability_over(sys, sensors, DEFAULT_GRAMIAN_HORIZON)
}

/// [`observability`] with the Gramian over `horizon` samples (1 to 10000).
pub fn observability_over(
    sys: &DiscreteSs,
    sensors: &SensorSet,
    horizon: usize,
) -> Result<ObservabilityReport, EstimateError> {
    check_dims(sys, sensors)?;
    if !(1..=10_000).contains(&horizon) {
        return Err(EstimateError::Horizon(horizon));
    }
    let names = StateLayout::new(sensors.n_drones()).state_names();
    let team = unobservable(&sys.a, &sensors.c(), &names)?;
    let gramian = gramian(&sys.a, &sensors.c(), &sensors.r(), horizon, &names)?;
    let mut per_drone = Vec::with_capacity(sensors.n_drones());
    for drone in 1..=sensors.n_drones() {
        let local = sensors.local(drone);
        per_drone.push(LocalObservability {
            drone,
            sensors: local.names(),
            unobservable: unobservable(&sys.a, &local.c(), &names)?,
        });
    }
    Ok(ObservabilityReport {
        n_states: sys.n_states(),
        sensors: sensors.names(),
        team,
        gramian,
        per_drone,
    })
}

/// What a sensor set must achieve in [`minimal_sensor_sets`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Requirement {
    /// Every state observable (rank `n`).
    Observable,
    /// Every unobservable mode stable (a Kalman filter exists).
    Detectable,
}

/// The minimal subsets of `candidates` (at most [`MAX_CANDIDATES`]) that meet `need` on
/// `sys`: each meets it and no proper subset does. Subsets are enumerated by size, and
/// supersets of a set already found are skipped, which is what makes each found set minimal.
/// Sets are returned by size, then in candidate order.
pub fn minimal_sensor_sets(
    sys: &DiscreteSs,
    candidates: &SensorSet,
    need: Requirement,
) -> Result<Vec<SensorSet>, EstimateError> {
    check_dims(sys, candidates)?;
    let k = candidates.len();
    if k > MAX_CANDIDATES {
        return Err(EstimateError::TooManyCandidates {
            given: k,
            max: MAX_CANDIDATES,
        });
    }
    let names = StateLayout::new(candidates.n_drones()).state_names();
    let mut found: Vec<u32> = Vec::new();
    let mut masks: Vec<u32> = (1..(1u32 << k)).collect();
    masks.sort_by_key(|m| m.count_ones());
    for m in masks {
        if found.iter().any(|f| f & m == *f) {
            continue;
        }
        let idx: Vec<usize> = (0..k).filter(|i| m & (1 << i) != 0).collect();
        let u = unobservable(&sys.a, &candidates.subset(&idx).c(), &names)?;
        let ok = match need {
            Requirement::Observable => u.observable(),
            Requirement::Detectable => u.detectable,
        };
        if ok {
            found.push(m);
        }
    }
    let mut sets: Vec<Vec<usize>> = found
        .iter()
        .map(|m| (0..k).filter(|i| m & (1 << i) != 0).collect())
        .collect();
    sets.sort_by(|a, b| a.len().cmp(&b.len()).then_with(|| a.cmp(b)));
    Ok(sets.iter().map(|s| candidates.subset(s)).collect())
}
