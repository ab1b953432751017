//! Linear time-invariant systems: continuous `x' = A x + B u, y = C x + D u` and discrete
//! `x+ = Ad x + Bd u, y = C x + D u` as distinct types (python-control's `ss(A, B, C, D)`),
//! the zero-order hold between them, and the controllability and observability matrices.
//!
//! ZOH by the augmented-matrix exponential:
//! `exp([[A, B], [0, 0]] Ts) = [[Ad, Bd], [0, I]]`; `C` and `D` carry over unchanged.

use crate::linalg::{self, LinalgError};
use crate::Real;
use nalgebra::{Complex, DMatrix};

/// Errors building or converting a linear system.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LtiError {
    /// Matrix sizes do not fit together.
    #[error("dimension mismatch: {0}")]
    Dimension(String),
    /// A matrix entry is NaN or infinite.
    #[error("matrix `{0}` has a non-finite entry")]
    NonFinite(&'static str),
    /// The sampling period is not a finite positive number.
    #[error("sampling period Ts = {0}: must be finite and > 0")]
    SamplingPeriod(Real),
}

/// Continuous-time system `x' = A x + B u`, `y = C x + D u`.
#[derive(Debug, Clone, PartialEq)]
pub struct ContinuousSs {
    /// State matrix, n x n.
    pub a: DMatrix<Real>,
    /// Input matrix, n x m.
    pub b: DMatrix<Real>,
    /// Output matrix, p x n (`I` when built by [`ContinuousSs::new`]).
    pub c: DMatrix<Real>,
    /// Feedthrough matrix, p x m (`0` when built by [`ContinuousSs::new`]).
    pub d: DMatrix<Real>,
}

/// Discrete-time system `x[k+1] = A x[k] + B u[k]`, `y[k] = C x[k] + D u[k]` with sampling
/// period `ts`.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteSs {
    /// State matrix, n x n.
    pub a: DMatrix<Real>,
    /// Input matrix, n x m.
    pub b: DMatrix<Real>,
    /// Output matrix, p x n (`I` when built by [`DiscreteSs::new`]).
    pub c: DMatrix<Real>,
    /// Feedthrough matrix, p x m (`0` when built by [`DiscreteSs::new`]).
    pub d: DMatrix<Real>,
    /// Sampling period, s.
    pub ts: Real,
}

/// Checks `C` (p x n) and `D` (p x m) against `A` (n x n) and `B` (n x m).
fn check_output(
    a: &DMatrix<Real>,
    b: &DMatrix<Real>,
    c: &DMatrix<Real>,
    d: &DMatrix<Real>,
) -> Result<(), LtiError> {
    if c.ncols() != a.nrows() || d.nrows() != c.nrows() || d.ncols() != b.ncols() {
        return Err(LtiError::Dimension(format!(
            "C is {}x{}, D is {}x{} with {} states and {} inputs: need C p x {} and D p x {}",
            c.nrows(),
            c.ncols(),
            d.nrows(),
            d.ncols(),
            a.nrows(),
            b.ncols(),
            a.nrows(),
            b.ncols()
        )));
    }
    if c.iter().any(|v| !v.is_finite()) {
        return Err(LtiError::NonFinite("C"));
    }
    if d.iter().any(|v| !v.is_finite()) {
        return Err(LtiError::NonFinite("D"));
    }
    Ok(())
}

fn check(a: &DMatrix<Real>, b: &DMatrix<Real>) -> Result<(), LtiError> {
    if !a.is_square() || a.nrows() != b.nrows() {
        return Err(LtiError::Dimension(format!(
            "A is {}x{}, B is {}x{}: need A square with as many rows as B",
            a.nrows(),
            a.ncols(),
            b.nrows(),
            b.ncols()
        )));
    }
    if a.iter().any(|v| !v.is_finite()) {
        return Err(LtiError::NonFinite("A"));
    }
    if b.iter().any(|v| !v.is_finite()) {
        return Err(LtiError::NonFinite("B"));
    }
    Ok(())
}

impl ContinuousSs {
    /// Checked constructor with the whole state as output: `C = I`, `D = 0`.
    pub fn new(a: DMatrix<Real>, b: DMatrix<Real>) -> Result<Self, LtiError> {
        check(&a, &b)?;
        let (n, m) = (a.nrows(), b.ncols());
        Ok(ContinuousSs {
            a,
            b,
            c: DMatrix::identity(n, n),
            d: DMatrix::zeros(n, m),
        })
    }

    /// Checked constructor of `x' = A x + B u`, `y = C x + D u` (python-control's
    /// `ss(A, B, C, D)`).
    pub fn with_output(
        a: DMatrix<Real>,
        b: DMatrix<Real>,
        c: DMatrix<Real>,
        d: DMatrix<Real>,
    ) -> Result<Self, LtiError> {
        check(&a, &b)?;
        check_output(&a, &b, &c, &d)?;
        Ok(ContinuousSs { a, b, c, d })
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.a.nrows()
    }

    /// Number of inputs.
    pub fn n_inputs(&self) -> usize {
        self.b.ncols()
    }

    /// Number of outputs.
    pub fn n_outputs(&self) -> usize {
        self.c.nrows()
    }

    /// Eigenvalues of `A` (see [`sorted_eigenvalues`]; NaN entries where the bounded Schur
    /// iteration fails, [`ContinuousSs::try_poles`] says why).
    pub fn poles(&self) -> Vec<Complex<Real>> {
        sorted_eigenvalues(&self.a)
    }

    /// Eigenvalues of `A` by decreasing modulus, or why the bounded Schur iteration failed.
    pub fn try_poles(&self) -> Result<Vec<Complex<Real>>, LinalgError> {
        linalg::eigenvalues(&self.a)
    }

    /// Rank of the controllability matrix `[B, AB, .., A^(n-1) B]` (SVD, relative tolerance;
    /// 0 where the bounded SVD fails, [`ContinuousSs::try_controllability_rank`] says why).
    pub fn controllability_rank(&self) -> usize {
        controllability_rank(&self.a, &self.b).unwrap_or(0)
    }

    /// Rank of the controllability matrix, or why the bounded SVD failed.
    pub fn try_controllability_rank(&self) -> Result<usize, LinalgError> {
        controllability_rank(&self.a, &self.b)
    }
}

impl ContinuousSs {
    /// The modes the input cannot move (PBH test, [`UncontrollableMode`]).
    pub fn uncontrollable_modes(&self) -> Result<Vec<UncontrollableMode>, LinalgError> {
        uncontrollable_modes(&self.a, &self.b)
    }

    /// Stabilizable: every uncontrollable mode is stable (`Re l < 0`).
    pub fn is_stabilizable(&self) -> Result<bool, LinalgError> {
        Ok(self
            .uncontrollable_modes()?
            .iter()
            .all(|m| m.eigenvalue.re < 0.0))
    }
}

impl DiscreteSs {
    /// The modes the input cannot move (PBH test, [`UncontrollableMode`]).
    pub fn uncontrollable_modes(&self) -> Result<Vec<UncontrollableMode>, LinalgError> {
        uncontrollable_modes(&self.a, &self.b)
    }

    /// Stabilizable: every uncontrollable mode is stable (`|l| < 1`).
    pub fn is_stabilizable(&self) -> Result<bool, LinalgError> {
        Ok(self
            .uncontrollable_modes()?
            .iter()
            .all(|m| m.eigenvalue.norm() < 1.0))
    }
}

impl DiscreteSs {
    /// Checked constructor with the whole state as output: `C = I`, `D = 0`.
    pub fn new(a: DMatrix<Real>, b: DMatrix<Real>, ts: Real) -> Result<Self, LtiError> {
        let (n, m) = (a.nrows(), b.ncols());
        Self::with_output(a, b, DMatrix::identity(n, n), DMatrix::zeros(n, m), ts)
    }

    /// Checked constructor of `x+ = A x + B u`, `y = C x + D u` at period `ts`.
    pub fn with_output(
        a: DMatrix<Real>,
        b: DMatrix<Real>,
        c: DMatrix<Real>,
        d: DMatrix<Real>,
        ts: Real,
    ) -> Result<Self, LtiError> {
        check(&a, &b)?;
        check_output(&a, &b, &c, &d)?;
        if !(ts.is_finite() && ts > 0.0) {
            return Err(LtiError::SamplingPeriod(ts));
        }
        Ok(DiscreteSs { a, b, c, d, ts })
    }

    /// Number of outputs.
    pub fn n_outputs(&self) -> usize {
        self.c.nrows()
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.a.nrows()
    }

    /// Number of inputs.
    pub fn n_inputs(&self) -> usize {
        self.b.ncols()
    }

    /// Eigenvalues of `A` (NaN entries where the bounded Schur iteration fails).
    pub fn poles(&self) -> Vec<Complex<Real>> {
        sorted_eigenvalues(&self.a)
    }

    /// Eigenvalues of `A` by decreasing modulus, or why the bounded Schur iteration failed.
    pub fn try_poles(&self) -> Result<Vec<Complex<Real>>, LinalgError> {
        linalg::eigenvalues(&self.a)
    }

    /// Rank of the controllability matrix (0 where the bounded SVD fails).
    pub fn controllability_rank(&self) -> usize {
        controllability_rank(&self.a, &self.b).unwrap_or(0)
    }

    /// Rank of the controllability matrix, or why the bounded SVD failed.
    pub fn try_controllability_rank(&self) -> Result<usize, LinalgError> {
        controllability_rank(&self.a, &self.b)
    }
}

/// Zero-order-hold discretization at period `ts` (exact matrix exponential); `C` and `D`
/// carry over.
pub fn c2d(sys: &ContinuousSs, ts: Real) -> Result<DiscreteSs, LtiError> {
    if !(ts.is_finite() && ts > 0.0) {
        return Err(LtiError::SamplingPeriod(ts));
    }
    let (n, m) = (sys.a.nrows(), sys.b.ncols());
    let mut aug = DMatrix::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(&sys.a * ts));
    aug.view_mut((0, n), (n, m)).copy_from(&(&sys.b * ts));
    let e = aug.exp();
    DiscreteSs::with_output(
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
        sys.c.clone(),
        sys.d.clone(),
        ts,
    )
}

/// Controllability matrix `[B, AB, .., A^(n-1) B]` (n x nm), as python-control's `ctrb`.
pub fn ctrb(a: &DMatrix<Real>, b: &DMatrix<Real>) -> Result<DMatrix<Real>, LtiError> {
    check(a, b)?;
    Ok(controllability_matrix(a, b))
}

/// `[B, AB, .., A^(n-1) B]` of a checked pair.
fn controllability_matrix(a: &DMatrix<Real>, b: &DMatrix<Real>) -> DMatrix<Real> {
    let (n, m) = (a.nrows(), b.ncols());
    let mut c = DMatrix::zeros(n, n * m);
    let mut blk = b.clone();
    for k in 0..n {
        c.view_mut((0, k * m), (n, m)).copy_from(&blk);
        if k + 1 < n {
            blk = a * &blk;
        }
    }
    c
}

/// Observability matrix `[C; CA; ..; C A^(n-1)]` (pn x n), as python-control's `obsv`.
pub fn obsv(a: &DMatrix<Real>, c: &DMatrix<Real>) -> Result<DMatrix<Real>, LtiError> {
    check(&a.transpose(), &c.transpose())?;
    Ok(ctrb(&a.transpose(), &c.transpose())?.transpose())
}

/// Numerical rank of `m`: singular values above `max(rows, cols) 1e-12` times the largest
/// ([`linalg::rank_of`] of the bounded [`linalg::singular_values`]; `None` if the SVD did not
/// converge or `m` has a non-finite entry).
pub fn matrix_rank(m: &DMatrix<Real>) -> Option<usize> {
    if m.is_empty() {
        return Some(0);
    }
    let sv = linalg::singular_values(m).ok()?;
    Some(linalg::rank_of(&sv, m.nrows(), m.ncols()))
}

/// Eigenvalues of a real square matrix, sorted by decreasing modulus, then by argument
/// (bounded Schur iteration, [`linalg::eigenvalues`]). Never loops: where the iteration fails
/// or the input is not finite, every entry is NaN; use [`try_sorted_eigenvalues`] for the
/// reason.
pub fn sorted_eigenvalues(a: &DMatrix<Real>) -> Vec<Complex<Real>> {
    try_sorted_eigenvalues(a)
        .unwrap_or_else(|_| vec![Complex::new(Real::NAN, Real::NAN); a.nrows()])
}

/// Eigenvalues of a real square matrix, sorted by decreasing modulus, or why the bounded
/// Schur iteration failed.
pub fn try_sorted_eigenvalues(a: &DMatrix<Real>) -> Result<Vec<Complex<Real>>, LinalgError> {
    linalg::eigenvalues(a)
}

fn controllability_rank(a: &DMatrix<Real>, b: &DMatrix<Real>) -> Result<usize, LinalgError> {
    let mut c = controllability_matrix(a, b);
    // Scale columns so that the growth of A^k does not swamp the rank decision.
    for mut col in c.column_iter_mut() {
        let nrm = col.norm();
        if nrm > 0.0 {
            col /= nrm;
        }
    }
    let sv = linalg::singular_values(&c)?;
    Ok(linalg::rank_of(&sv, c.nrows(), c.ncols()))
}

/// A mode of `A` that the input cannot move, found by the PBH test: an eigenvalue `l` with
/// `rank [A - l I, B] < n`, and the direction `w` (`|w| = 1`) with `w^H [A - l I, B] = 0`: a
/// left eigenvector of `A` orthogonal to every column of `B`, so `w^H x` evolves as
/// `e^(l t)` (continuous) or `l^k` (discrete) whatever the input.
#[derive(Debug, Clone, PartialEq)]
pub struct UncontrollableMode {
    /// The eigenvalue.
    pub eigenvalue: Complex<Real>,
    /// How many independent directions the input cannot reach at it (the rank deficiency).
    pub multiplicity: usize,
    /// `w`, unit length, its largest entry real and positive.
    pub direction: Vec<Complex<Real>>,
    /// `sigma_min([A - l I, B]) / max(1, sigma_max([A, B]))`: how close to exact the test is.
    pub residual: Real,
}

/// Relative tolerance of [`ContinuousSs::uncontrollable_modes`] (and the discrete one): a singular value of `[A - l I, B]` below
/// this times `max(1, sigma_max([A, B]))` counts as zero. Loose against round-off on purpose:
/// a computed eigenvalue of multiplicity two carries an error near `sqrt(eps)`.
pub const PBH_TOLERANCE: Real = 1e-7;

/// Every uncontrollable mode of a checked pair `(A, B)` by the PBH test on each distinct
/// eigenvalue (the bounded eigenvalues and complex SVD of [`linalg`]); for a complex pair both
/// members are listed. Their multiplicities add up to `n - rank(ctrb(A, B))` when `A` is
/// diagonalizable.
fn uncontrollable_modes(
    a: &DMatrix<Real>,
    b: &DMatrix<Real>,
) -> Result<Vec<UncontrollableMode>, LinalgError> {
    let n = a.nrows();
    let mut ab = DMatrix::zeros(n, n + b.ncols());
    ab.view_mut((0, 0), (n, n)).copy_from(a);
    ab.view_mut((0, n), (n, b.ncols())).copy_from(b);
    let scale = linalg::singular_values(&ab)?.max().max(1.0);
    // Distinct eigenvalues: within 1e-6 of each other (relative) they are one.
    let mut distinct: Vec<Complex<Real>> = vec![];
    for l in linalg::eigenvalues(a)? {
        if !distinct
            .iter()
            .any(|d| (d - l).norm() <= 1e-6 * l.norm().max(1.0))
        {
            distinct.push(l);
        }
    }
    let mut modes = vec![];
    for l in distinct {
        let mut m: DMatrix<Complex<Real>> = ab.map(|v| Complex::new(v, 0.0));
        for i in 0..n {
            m[(i, i)] -= l;
        }
        let svd = linalg::svd_complex(&m, true, false)?;
        let sv = &svd.singular_values;
        let small = sv.iter().filter(|&&s| s <= PBH_TOLERANCE * scale).count();
        if small == 0 {
            continue;
        }
        let (k, smin) = sv
            .iter()
            .enumerate()
            .min_by(|x, y| x.1.total_cmp(y.1))
            .map(|(k, &s)| (k, s))
            .unwrap_or((0, 0.0));
        let Some(u) = svd.u.as_ref() else { continue };
        let mut w: Vec<Complex<Real>> = u.column(k).iter().copied().collect();
        // Phase: the largest entry real and positive.
        if let Some(big) = w
            .iter()
            .copied()
            .max_by(|x, y| x.norm().total_cmp(&y.norm()))
        {
            if big.norm() > 0.0 {
                let phase = big.conj() / big.norm();
                w.iter_mut().for_each(|v| *v *= phase);
            }
        }
        modes.push(UncontrollableMode {
            eigenvalue: l,
            multiplicity: small,
            direction: w,
            residual: smin / scale,
        });
    }
    Ok(modes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pbh_finds_the_mode_the_input_cannot_reach() {
        // x1' = -x1 + u, x2' = -2 x2, x3' = 3 x3 + u: the mode -2 along x2 is uncontrollable.
        let a = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![-1.0, -2.0, 3.0]));
        let b = DMatrix::from_column_slice(3, 1, &[1.0, 0.0, 1.0]);
        let sys = ContinuousSs::new(a.clone(), b.clone()).unwrap();
        let modes = sys.uncontrollable_modes().unwrap();
        assert_eq!(modes.len(), 1);
        assert!((modes[0].eigenvalue - Complex::new(-2.0, 0.0)).norm() < 1e-12);
        assert_eq!(modes[0].multiplicity, 1);
        let w = &modes[0].direction;
        assert!((w[1] - Complex::new(1.0, 0.0)).norm() < 1e-12, "{w:?}");
        assert!(w[0].norm() < 1e-12 && w[2].norm() < 1e-12);
        assert!(sys.is_stabilizable().unwrap());
        assert_eq!(sys.controllability_rank(), 2);
        // The same mode unstable: not stabilizable.
        let mut a2 = a;
        a2[(1, 1)] = 0.5;
        assert!(!ContinuousSs::new(a2, b).unwrap().is_stabilizable().unwrap());
    }

    #[test]
    fn pbh_on_a_rotation_no_input_reaches() {
        // x' = [[0, 1], [-1, 0]] x (an oscillator with no input) beside x3' = -x3 + u.
        let a = DMatrix::from_row_slice(3, 3, &[-0.1, 1.0, 0.0, -1.0, -0.1, 0.0, 0.0, 0.0, -1.0]);
        let b = DMatrix::from_column_slice(3, 1, &[0.0, 0.0, 1.0]);
        let modes = DiscreteSs::new(a, b, 1.0)
            .unwrap()
            .uncontrollable_modes()
            .unwrap();
        assert_eq!(modes.len(), 2, "{modes:?}");
        for m in &modes {
            assert!(
                (m.eigenvalue.re + 0.1).abs() < 1e-12
                    && (m.eigenvalue.im.abs() - 1.0).abs() < 1e-12
            );
            assert!(m.direction[2].norm() < 1e-12);
            // w^H A = l w^H: a left eigenvector.
            let resid: Real = (0..3)
                .map(|j| {
                    let wa: Complex<Real> = (0..3)
                        .map(|i| {
                            m.direction[i].conj()
                                * [[-0.1, 1.0, 0.0], [-1.0, -0.1, 0.0], [0.0, 0.0, -1.0]][i][j]
                        })
                        .sum();
                    (wa - m.eigenvalue * m.direction[j].conj()).norm()
                })
                .sum();
            assert!(resid < 1e-12, "{resid}");
        }
    }

    #[test]
    fn zoh_scalar_closed_form() {
        let (a, b, ts) = (-0.7, 2.0, 0.3);
        let d = c2d(
            &ContinuousSs::new(
                DMatrix::from_element(1, 1, a),
                DMatrix::from_element(1, 1, b),
            )
            .unwrap(),
            ts,
        )
        .unwrap();
        assert!((d.a[(0, 0)] - (a * ts).exp()).abs() < 1e-14);
        assert!((d.b[(0, 0)] - b * ((a * ts).exp() - 1.0) / a).abs() < 1e-14);
    }

    #[test]
    fn zoh_double_integrator_closed_form() {
        let ts = 0.2;
        let sys = ContinuousSs::new(
            DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]),
            DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        )
        .unwrap();
        let d = c2d(&sys, ts).unwrap();
        let ad = DMatrix::from_row_slice(2, 2, &[1.0, ts, 0.0, 1.0]);
        let bd = DMatrix::from_row_slice(2, 1, &[ts * ts / 2.0, ts]);
        assert!((d.a - ad).amax() < 1e-15);
        assert!((d.b - bd).amax() < 1e-15);
    }

    #[test]
    fn zoh_rejects_bad_period() {
        let sys = ContinuousSs::new(DMatrix::zeros(1, 1), DMatrix::zeros(1, 1)).unwrap();
        for ts in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(c2d(&sys, ts), Err(LtiError::SamplingPeriod(_))));
        }
    }

    /// `ctrb` and `obsv` against their definitions on a 3-state chain, the duality
    /// `obsv(A, C) = ctrb(A', C')'`, and the known ranks: full from the chain's end, 1 from a
    /// decoupled mode.
    #[test]
    fn ctrb_obsv_definitions_and_ranks() {
        let a = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -2.0, -3.0, -4.0]);
        let b = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]);
        let c = DMatrix::from_row_slice(1, 3, &[1.0, 0.0, 0.0]);
        let k = ctrb(&a, &b).unwrap();
        let want = DMatrix::from_columns(&[
            b.column(0).into_owned(),
            (&a * &b).column(0).into_owned(),
            (&a * &a * &b).column(0).into_owned(),
        ]);
        assert_eq!(k, want);
        let o = obsv(&a, &c).unwrap();
        let want = DMatrix::from_rows(&[
            c.row(0).into_owned(),
            (&c * &a).row(0).into_owned(),
            (&c * &a * &a).row(0).into_owned(),
        ]);
        assert!((&o - &want).amax() < 1e-15);
        assert_eq!(matrix_rank(&k), Some(3));
        assert_eq!(matrix_rank(&o), Some(3));
        let diag = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 2.0, 3.0]));
        let e1 = DMatrix::from_row_slice(3, 1, &[1.0, 0.0, 0.0]);
        assert_eq!(matrix_rank(&ctrb(&diag, &e1).unwrap()), Some(1));
        assert_eq!(matrix_rank(&obsv(&diag, &e1.transpose()).unwrap()), Some(1));
        assert!(matches!(obsv(&a, &b), Err(LtiError::Dimension(_))));
    }

    #[test]
    fn output_matrices_default_and_carry_over() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let sys = ContinuousSs::new(a.clone(), b.clone()).unwrap();
        assert_eq!(sys.c, DMatrix::identity(2, 2));
        assert_eq!(sys.d, DMatrix::zeros(2, 1));
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        let d = DMatrix::from_element(1, 1, 0.5);
        let sys = ContinuousSs::with_output(a.clone(), b.clone(), c.clone(), d.clone()).unwrap();
        let dsys = c2d(&sys, 0.1).unwrap();
        assert_eq!((dsys.c, dsys.d), (c, d));
        let bad = DMatrix::zeros(1, 3);
        assert!(matches!(
            ContinuousSs::with_output(a, b, bad, DMatrix::zeros(1, 1)),
            Err(LtiError::Dimension(_))
        ));
    }

    #[test]
    fn controllability_of_uncontrollable_pair() {
        let sys = ContinuousSs::new(
            DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 2.0]),
            DMatrix::from_row_slice(2, 1, &[1.0, 0.0]),
        )
        .unwrap();
        assert_eq!(sys.controllability_rank(), 1);
    }
}
