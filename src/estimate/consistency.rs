//! Filter consistency over a Monte Carlo campaign: the normalized estimation error squared
//! (NEES) and innovation squared (NIS) at chosen samples, their means over runs and the
//! two-sided 95 % chi-square bounds of those means (Bar-Shalom, Li and Kirubarajan,
//! *Estimation with Applications to Tracking and Navigation*, section 5.4).
//!
//! ```text
//! NEES_k = e_k' P_k|k^-1 e_k,   e_k = x_k - x_hat_k|k    chi2(n) for a consistent filter
//! NIS_k  = nu_k' S_k^-1 nu_k    (over the rows present)  chi2(rows)
//! ```
//!
//! Over `M` independent runs the sum of the NEES at one sample is `chi2(M n)`, so the mean
//! is inside `chi_square_95(M n) / M` with probability 0.95; the NIS likewise with the rows
//! summed over the runs as degrees of freedom. The per-state squares `e_i^2 / P_ii` (each
//! `chi2(1)`, mean 1) say in which direction a filter is optimistic (> 1) or conservative
//! (< 1).
//!
//! [`Consistency`] is a [`crate::sim::Observer`]: pass it to every run of a campaign
//! ([`crate::scenario::Scenario::run_sample`]); it reads the estimate and its covariance at
//! each chosen sample ([`crate::sim::Observer::estimate`]) and the true state of the same
//! sample ([`crate::sim::Observer::sample`]), and allocates nothing while a run goes.
//! Randomness: none here.

use super::{chi_square_95, EstimateError};
use crate::Real;
use nalgebra::DMatrix;

/// `e' P^-1 e` with `e = x - x_hat`, by a Cholesky factor of `P` (allocates; the observer
/// [`Consistency`] uses its own buffers). A `P` that is not positive definite, or sizes
/// that do not agree, are [`EstimateError::Dimension`] saying which.
pub fn nees(x: &[Real], x_hat: &[Real], p: &DMatrix<Real>) -> Result<Real, EstimateError> {
    let n = x.len();
    if x_hat.len() != n || p.shape() != (n, n) {
        return Err(EstimateError::Dimension(format!(
            "NEES of {} states with an estimate of {} and a {}x{} covariance",
            n,
            x_hat.len(),
            p.nrows(),
            p.ncols()
        )));
    }
    let mut l = DMatrix::zeros(n, n);
    let mut y = vec![0.0; n];
    let e: Vec<Real> = x.iter().zip(x_hat).map(|(a, b)| a - b).collect();
    nees_into(&e, p, &mut l, &mut y)
}

/// The NEES on the range of a singular `P` (a filter whose covariance lives on a tangent
/// space, such as [`super::ExtendedKalman`]'s on the closed chain): with
/// `P = V diag(lambda) V'`, the sum of `(v_i' e)^2 / lambda_i` over the eigenvalues above
/// `rel_tol * lambda_max`, and their number, the degrees of freedom (allocates).
pub fn nees_on_range(
    x: &[Real],
    x_hat: &[Real],
    p: &DMatrix<Real>,
    rel_tol: Real,
) -> Result<(Real, usize), EstimateError> {
    let n = x.len();
    if x_hat.len() != n || p.shape() != (n, n) || p.iter().any(|v| !v.is_finite()) {
        return Err(EstimateError::Dimension(format!(
            "NEES of {n} states with an estimate of {} and a finite {n}x{n} covariance \
             (got {}x{})",
            x_hat.len(),
            p.nrows(),
            p.ncols()
        )));
    }
    let sym = (p + p.transpose()) * 0.5;
    let eig = sym.symmetric_eigen();
    let top = eig.eigenvalues.iter().cloned().fold(0.0, Real::max);
    let e = nalgebra::DVector::from_iterator(n, x.iter().zip(x_hat).map(|(a, b)| a - b));
    let (mut sum, mut dof) = (0.0, 0);
    for (i, &l) in eig.eigenvalues.iter().enumerate() {
        if l > rel_tol * top && l > 0.0 {
            let c = eig.eigenvectors.column(i).dot(&e);
            sum += c * c / l;
            dof += 1;
        }
    }
    Ok((sum, dof))
}

/// `e' P^-1 e` into the buffers `l` (the Cholesky factor) and `y` (`L^-1 e`).
fn nees_into(
    e: &[Real],
    p: &DMatrix<Real>,
    l: &mut DMatrix<Real>,
    y: &mut [Real],
) -> Result<Real, EstimateError> {
    let n = e.len();
    for j in 0..n {
        let mut d = p[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if !(d.is_finite() && d > 0.0) {
            return Err(EstimateError::Dimension(format!(
                "the covariance is not positive definite (pivot {d:e} at state {j})"
            )));
        }
        let d = d.sqrt();
        l[(j, j)] = d;
        for i in j + 1..n {
            let mut s = 0.5 * (p[(i, j)] + p[(j, i)]);
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / d;
        }
    }
    let mut sum = 0.0;
    for i in 0..n {
        let mut s = e[i];
        for k in 0..i {
            s -= l[(i, k)] * y[k];
        }
        y[i] = s / l[(i, i)];
        sum += y[i] * y[i];
    }
    Ok(sum)
}

/// Two-sided interval of the chi-square law with `dof` degrees of freedom holding
/// probability `confidence` (0 < confidence < 1), by the Wilson-Hilferty approximation of
/// [`chi_square_95`] with `z = Phi^-1((1 + confidence) / 2)`
/// ([`crate::scenario::distribution::normal_quantile`]). For `m` tests at once, each at
/// `1 - 0.05 / m`, all hold together with probability at least 0.95 (Bonferroni).
///
/// # Panics
/// If `dof == 0` or `confidence` is not inside (0, 1).
pub fn chi_square_interval(dof: usize, confidence: Real) -> (Real, Real) {
    assert!(dof > 0, "chi-square with 0 degrees of freedom");
    assert!(
        confidence > 0.0 && confidence < 1.0,
        "confidence {confidence}: must be inside (0, 1)"
    );
    let z = crate::scenario::distribution::normal_quantile(0.5 * (1.0 + confidence));
    let k = dof as Real;
    let h = 2.0 / (9.0 * k);
    let q = |z: Real| k * (1.0 - h + z * h.sqrt()).powi(3).max(0.0);
    (q(-z), q(z))
}

/// A sum of chi-square variables over runs: its mean and the 95 % bounds of that mean.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChiSquareMean {
    /// The mean over the runs (per run for the NEES, per row for the NIS).
    pub mean: Real,
    /// Lower 95 % bound of the mean.
    pub lower: Real,
    /// Upper 95 % bound of the mean.
    pub upper: Real,
    /// Degrees of freedom of the sum.
    pub dof: usize,
    /// What the sum was divided by (runs for the NEES, rows for the NIS).
    pub count: usize,
}

impl ChiSquareMean {
    /// `sum`, a `chi2(dof)` variable at a consistent filter, as a mean over `count`:
    /// `sum / count` inside `chi_square_95(dof) / count`. `None` when `dof` or `count` is 0.
    pub fn of(sum: Real, dof: usize, count: usize) -> Option<ChiSquareMean> {
        if dof == 0 || count == 0 {
            return None;
        }
        let (lo, hi) = chi_square_95(dof);
        let c = count as Real;
        Some(ChiSquareMean {
            mean: sum / c,
            lower: lo / c,
            upper: hi / c,
            dof,
            count,
        })
    }

    /// Whether the mean is inside its 95 % bounds.
    pub fn inside(&self) -> bool {
        (self.lower..=self.upper).contains(&self.mean)
    }

    /// The bounds of the mean at `confidence` ([`chi_square_interval`]).
    pub fn bounds_at(&self, confidence: Real) -> (Real, Real) {
        let (lo, hi) = chi_square_interval(self.dof, confidence);
        let c = self.count as Real;
        (lo / c, hi / c)
    }

    /// Whether the mean is inside its bounds at `confidence`.
    pub fn inside_at(&self, confidence: Real) -> bool {
        let (lo, hi) = self.bounds_at(confidence);
        (lo..=hi).contains(&self.mean)
    }
}

impl std::fmt::Display for ChiSquareMean {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.3} in [{:.3}, {:.3}]{}",
            self.mean,
            self.lower,
            self.upper,
            if self.inside() { "" } else { " (outside)" }
        )
    }
}

/// The consistency of one sample over the runs seen.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleConsistency {
    /// Sample index `k`.
    pub k: usize,
    /// Runs that reached `k` with a positive definite covariance.
    pub runs: usize,
    /// Mean NEES per run, `chi2(runs n) / runs` bounds.
    pub nees: Option<ChiSquareMean>,
    /// Mean NIS per row present, `chi2(rows) / rows` bounds.
    pub nis: Option<ChiSquareMean>,
    /// Mean of `e_i^2 / P_ii` over the runs, per state (1 at a consistent filter).
    pub per_state: Vec<Real>,
}

impl std::fmt::Display for SampleConsistency {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "k = {}, {} runs: mean NEES ", self.k, self.runs)?;
        match &self.nees {
            Some(m) => write!(f, "{m}")?,
            None => write!(f, "-")?,
        }
        write!(f, "; mean NIS per row ")?;
        match &self.nis {
            Some(m) => write!(f, "{m} ({} rows)", m.dof),
            None => write!(f, "- (no rows)"),
        }
    }
}

/// NEES and NIS at chosen samples, summed over every run it observes (module docs).
#[derive(Debug, Clone)]
pub struct Consistency {
    at: Vec<usize>,
    n: usize,
    pending: Option<usize>,
    x_hat: Vec<Real>,
    p: DMatrix<Real>,
    chol: DMatrix<Real>,
    e: Vec<Real>,
    y: Vec<Real>,
    nees: Vec<Real>,
    runs: Vec<usize>,
    nis: Vec<Real>,
    rows: Vec<usize>,
    per_state: Vec<Vec<Real>>,
    failed: usize,
}

impl Consistency {
    /// The statistics of `n_states` states at the samples `at` (sorted, duplicates
    /// dropped).
    pub fn at(samples: &[usize], n_states: usize) -> Consistency {
        let mut at = samples.to_vec();
        at.sort_unstable();
        at.dedup();
        let m = at.len();
        Consistency {
            at,
            n: n_states,
            pending: None,
            x_hat: vec![0.0; n_states],
            p: DMatrix::zeros(n_states, n_states),
            chol: DMatrix::zeros(n_states, n_states),
            e: vec![0.0; n_states],
            y: vec![0.0; n_states],
            nees: vec![0.0; m],
            runs: vec![0; m],
            nis: vec![0.0; m],
            rows: vec![0; m],
            per_state: vec![vec![0.0; n_states]; m],
            failed: 0,
        }
    }

    /// The samples observed.
    pub fn samples(&self) -> &[usize] {
        &self.at
    }

    /// Samples at which the covariance was not positive definite (left out of the NEES).
    pub fn failed(&self) -> usize {
        self.failed
    }

    /// The statistics of every sample, in order.
    pub fn report(&self) -> Vec<SampleConsistency> {
        (0..self.at.len())
            .map(|i| SampleConsistency {
                k: self.at[i],
                runs: self.runs[i],
                nees: ChiSquareMean::of(self.nees[i], self.runs[i] * self.n, self.runs[i]),
                nis: ChiSquareMean::of(self.nis[i], self.rows[i], self.rows[i]),
                per_state: self.per_state[i]
                    .iter()
                    .map(|s| s / self.runs[i].max(1) as Real)
                    .collect(),
            })
            .collect()
    }
}

impl crate::sim::Observer for Consistency {
    fn estimate(&mut self, e: &crate::sim::EstimateStep<'_>) {
        self.pending = None;
        if let Ok(i) = self.at.binary_search(&e.k) {
            if e.x_hat.len() != self.n || e.covariance.shape() != (self.n, self.n) {
                return;
            }
            self.x_hat.copy_from_slice(e.x_hat);
            self.p.copy_from(e.covariance);
            self.nis[i] += e.update.nis;
            self.rows[i] += e.update.rows_used;
            self.pending = Some(i);
        }
    }

    fn sample(&mut self, s: &crate::sim::Step<'_>) {
        let Some(i) = self.pending.take() else {
            return;
        };
        if s.x.len() != self.n {
            return;
        }
        for j in 0..self.n {
            self.e[j] = s.x[j] - self.x_hat[j];
        }
        match nees_into(&self.e, &self.p, &mut self.chol, &mut self.y) {
            Ok(v) => {
                self.nees[i] += v;
                self.runs[i] += 1;
                for j in 0..self.n {
                    self.per_state[i][j] += self.e[j] * self.e[j] / self.p[(j, j)];
                }
            }
            Err(_) => self.failed += 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The NEES of a known covariance: `e' P^-1 e` by hand for a 2x2.
    #[test]
    fn nees_of_a_two_by_two() {
        let p = DMatrix::from_row_slice(2, 2, &[4.0, 1.0, 1.0, 2.0]);
        // P^-1 = [2, -1; -1, 4] / 7; e = (1, 2): (2 - 4 + 16) / 7 = 2.
        let v = nees(&[1.0, 2.0], &[0.0, 0.0], &p).unwrap();
        assert!((v - 2.0).abs() < 1e-15, "{v}");
        let bad = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(nees(&[1.0, 0.0], &[0.0, 0.0], &bad).is_err());
        // On the range of a singular P: only the direction (1, 1) / sqrt 2, variance 2.
        let singular = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        let (v, dof) = nees_on_range(&[1.0, 3.0], &[0.0, 0.0], &singular, 1e-9).unwrap();
        assert_eq!(dof, 1);
        assert!((v - 4.0).abs() < 1e-12, "{v}");
        let (v, dof) = nees_on_range(&[1.0, 2.0], &[0.0, 0.0], &p, 1e-9).unwrap();
        assert_eq!(dof, 2);
        assert!((v - 2.0).abs() < 1e-12, "{v}");
    }

    #[test]
    fn the_mean_bounds_divide_by_the_count() {
        let m = ChiSquareMean::of(1000.0, 1000, 100).unwrap();
        let (lo, hi) = chi_square_95(1000);
        assert_eq!((m.mean, m.lower, m.upper), (10.0, lo / 100.0, hi / 100.0));
        assert!(m.inside());
        assert!(ChiSquareMean::of(0.0, 0, 0).is_none());
        // At 95 % the general interval is chi_square_95's; wider at 99.6 %.
        let (a, b) = chi_square_interval(1000, 0.95);
        assert!((a - lo).abs() < 1e-9 * lo && (b - hi).abs() < 1e-9 * hi);
        let (a, b) = m.bounds_at(1.0 - 0.05 / 12.0);
        assert!(a < lo / 100.0 && b > hi / 100.0);
        // Against the tables: chi2(10) at 99 %: 2.156 and 25.188 (Wilson-Hilferty: 3 % low, 0.3 % high).
        let (a, b) = chi_square_interval(10, 0.99);
        assert!(
            (a / 2.156 - 1.0).abs() < 0.05 && (b / 25.188 - 1.0).abs() < 0.01,
            "{a} {b}"
        );
    }
}
