//! Bounded dense decompositions on user-derived data.
//!
//! nalgebra's `complex_eigenvalues`, `singular_values` and `symmetric_eigenvalues` iterate
//! without a limit, and its unshifted-restart QR has inputs on which it never converges
//! (nalgebra issues 611 and 1528). Every call here checks that its input is finite, gives the
//! iteration a limit of [`SWEEPS_PER_DIMENSION`] `x n` (LAPACK allows 30 `n`), and returns a
//! [`LinalgError`] instead of looping. A Schur iteration that stalls is retried on `A - cI`
//! (`c` the mean of the diagonal, eigenvalues shifted back) and on two similar matrices (`A'`,
//! then `H A H` with a fixed Householder reflector `H`), which break the cycles of the
//! unexceptional shift.

use crate::Real;
use nalgebra::{Complex, DMatrix, DVector, Schur, SymmetricEigen, SVD};

/// Iteration budget per dimension of every decomposition here.
pub const SWEEPS_PER_DIMENSION: usize = 100;

/// Why a decomposition could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinalgError {
    /// The input has a NaN or infinite entry.
    #[error("{what}: the matrix has a non-finite entry")]
    NonFinite {
        /// Which decomposition was asked for.
        what: &'static str,
    },
    /// The input is not square.
    #[error("{what}: the matrix is {rows}x{cols}, must be square")]
    NotSquare {
        /// Which decomposition was asked for.
        what: &'static str,
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
    },
    /// The iteration reached its limit.
    #[error("{what} did not converge within {iterations} iterations")]
    NoConvergence {
        /// Which decomposition was asked for.
        what: &'static str,
        /// The limit reached.
        iterations: usize,
    },
}

fn budget(n: usize) -> usize {
    SWEEPS_PER_DIMENSION * n.max(1)
}

fn check_real(what: &'static str, a: &DMatrix<Real>, square: bool) -> Result<(), LinalgError> {
    if square && !a.is_square() {
        return Err(LinalgError::NotSquare {
            what,
            rows: a.nrows(),
            cols: a.ncols(),
        });
    }
    if a.iter().any(|v| !v.is_finite()) {
        return Err(LinalgError::NonFinite { what });
    }
    Ok(())
}

/// Eigenvalues of a real square matrix (real Schur form `A = Z T Z'`, bounded), sorted by
/// decreasing modulus, then by imaginary and real part.
pub fn eigenvalues(a: &DMatrix<Real>) -> Result<Vec<Complex<Real>>, LinalgError> {
    const WHAT: &str = "eigenvalues (Schur)";
    check_real(WHAT, a, true)?;
    let n = a.nrows();
    if n == 0 {
        return Ok(Vec::new());
    }
    let reflected = || {
        // H = I - 2 v v' / v'v with v = (1, 2, .., n): orthogonal, so H A H ~ A.
        let v = DVector::from_fn(n, |i, _| (i + 1) as Real);
        let h = DMatrix::identity(n, n) - &v * v.transpose() * (2.0 / v.norm_squared());
        &h * a * &h
    };
    // A - c I with c the mean of the diagonal: a matrix near c I (a fast sampled system,
    // A = I + Ts Ac) keeps its eigenvalues' spread instead of their round-off.
    let c = a.trace() / n.max(1) as Real;
    let centred = || a - DMatrix::<Real>::identity(n, n) * c;
    let try_schur = |m: DMatrix<Real>| Schur::try_new(m, Real::EPSILON, budget(n));
    let (schur, shift) = try_schur(a.clone())
        .map(|s| (s, 0.0))
        .or_else(|| try_schur(centred()).map(|s| (s, c)))
        .or_else(|| try_schur(a.transpose()).map(|s| (s, 0.0)))
        .or_else(|| try_schur(reflected()).map(|s| (s, 0.0)))
        .ok_or(LinalgError::NoConvergence {
            what: WHAT,
            iterations: budget(n),
        })?;
    let mut ev: Vec<Complex<Real>> = schur
        .complex_eigenvalues()
        .iter()
        .map(|l| l + Complex::new(shift, 0.0))
        .collect();
    if ev.iter().any(|l| !(l.re.is_finite() && l.im.is_finite())) {
        return Err(LinalgError::NonFinite { what: WHAT });
    }
    ev.sort_by(|x, y| {
        y.norm()
            .total_cmp(&x.norm())
            .then(y.im.total_cmp(&x.im))
            .then(y.re.total_cmp(&x.re))
    });
    Ok(ev)
}

/// Spectral radius `max |l_i(A)|`.
pub fn spectral_radius(a: &DMatrix<Real>) -> Result<Real, LinalgError> {
    Ok(eigenvalues(a)?.first().map_or(0.0, |l| l.norm()))
}

/// Singular values of a real matrix, in decreasing order (bounded SVD).
pub fn singular_values(a: &DMatrix<Real>) -> Result<DVector<Real>, LinalgError> {
    if a.nrows().min(a.ncols()) == 0 {
        check_real("singular values (SVD)", a, false)?;
        return Ok(DVector::zeros(0));
    }
    svd(a, false, false).map(|s| s.singular_values)
}

/// The singular value decomposition of a real matrix (bounded), with `U` and `V'` where asked.
pub fn svd(
    a: &DMatrix<Real>,
    compute_u: bool,
    compute_v: bool,
) -> Result<SVD<Real, nalgebra::Dyn, nalgebra::Dyn>, LinalgError> {
    const WHAT: &str = "singular values (SVD)";
    check_real(WHAT, a, false)?;
    let n = a.nrows().max(a.ncols());
    SVD::try_new(a.clone(), compute_u, compute_v, Real::EPSILON, budget(n)).ok_or(
        LinalgError::NoConvergence {
            what: WHAT,
            iterations: budget(n),
        },
    )
}

/// Numerical rank from singular values `sv` of a `rows x cols` matrix: those above
/// `max(rows, cols) 1e-12` times the largest.
pub fn rank_of(sv: &DVector<Real>, rows: usize, cols: usize) -> usize {
    let tol = sv.max() * (rows.max(cols) as Real) * 1e-12;
    sv.iter().filter(|&&s| s > tol).count()
}

/// Singular values of a complex matrix, in decreasing order (bounded SVD).
pub fn singular_values_complex(a: &DMatrix<Complex<Real>>) -> Result<DVector<Real>, LinalgError> {
    const WHAT: &str = "singular values (complex SVD)";
    if a.iter().any(|v| !(v.re.is_finite() && v.im.is_finite())) {
        return Err(LinalgError::NonFinite { what: WHAT });
    }
    let n = a.nrows().max(a.ncols());
    SVD::try_new(a.clone(), false, false, Real::EPSILON, budget(n))
        .map(|s| s.singular_values)
        .ok_or(LinalgError::NoConvergence {
            what: WHAT,
            iterations: budget(n),
        })
}

/// The singular value decomposition of a complex matrix (bounded), with `U` and `V^H` where
/// asked (the singular values unordered: find the one wanted by value).
pub fn svd_complex(
    a: &DMatrix<Complex<Real>>,
    compute_u: bool,
    compute_v: bool,
) -> Result<SVD<Complex<Real>, nalgebra::Dyn, nalgebra::Dyn>, LinalgError> {
    const WHAT: &str = "singular values (complex SVD)";
    if a.iter().any(|v| !(v.re.is_finite() && v.im.is_finite())) {
        return Err(LinalgError::NonFinite { what: WHAT });
    }
    let n = a.nrows().max(a.ncols());
    SVD::try_new(a.clone(), compute_u, compute_v, Real::EPSILON, budget(n)).ok_or(
        LinalgError::NoConvergence {
            what: WHAT,
            iterations: budget(n),
        },
    )
}

/// Eigenvalues of a symmetric matrix (its lower triangle is read), unordered (bounded
/// Jacobi-free implicit QR).
pub fn symmetric_eigenvalues(a: &DMatrix<Real>) -> Result<DVector<Real>, LinalgError> {
    const WHAT: &str = "symmetric eigenvalues";
    check_real(WHAT, a, true)?;
    let n = a.nrows();
    if n == 0 {
        return Ok(DVector::zeros(0));
    }
    SymmetricEigen::try_new(a.clone(), Real::EPSILON, budget(n))
        .map(|e| e.eigenvalues)
        .ok_or(LinalgError::NoConvergence {
            what: WHAT,
            iterations: budget(n),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigenvalues_of_a_rotation_and_a_scaling() {
        let a = DMatrix::from_row_slice(3, 3, &[0.0, -2.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.5]);
        let ev = eigenvalues(&a).unwrap();
        assert!((ev[0] - Complex::new(0.0, 2.0)).norm() < 1e-14);
        assert!((ev[1] - Complex::new(0.0, -2.0)).norm() < 1e-14);
        assert!((ev[2] - Complex::new(0.5, 0.0)).norm() < 1e-14);
        assert!((spectral_radius(&a).unwrap() - 2.0).abs() < 1e-14);
        assert!(eigenvalues(&DMatrix::zeros(0, 0)).unwrap().is_empty());
        assert_eq!(
            symmetric_eigenvalues(&DMatrix::zeros(0, 0)).unwrap().len(),
            0
        );
    }

    #[test]
    fn non_finite_and_non_square_inputs_are_errors() {
        let mut a = DMatrix::<Real>::identity(2, 2);
        a[(0, 1)] = Real::NAN;
        assert!(matches!(
            eigenvalues(&a),
            Err(LinalgError::NonFinite { .. })
        ));
        assert!(matches!(
            singular_values(&a),
            Err(LinalgError::NonFinite { .. })
        ));
        assert!(matches!(
            symmetric_eigenvalues(&DMatrix::zeros(2, 3)),
            Err(LinalgError::NotSquare { .. })
        ));
    }

    #[test]
    fn singular_values_of_a_known_matrix() {
        let a = DMatrix::from_row_slice(2, 2, &[3.0, 0.0, 4.0, 5.0]);
        let s = singular_values(&a).unwrap();
        // A'A = [[25, 20], [20, 25]]: eigenvalues 45 and 5.
        assert!((s[0] - 45f64.sqrt()).abs() < 1e-13 && (s[1] - 5f64.sqrt()).abs() < 1e-13);
    }
}
