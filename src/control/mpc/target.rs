//! Steady-state targets for an output reference.

use super::MpcError;
use crate::lti::DiscreteSs;
use crate::Real;
use nalgebra::DMatrix;

/// The steady state `(X_s, U_s)` that puts the output `Y = C X + D U` at a reference `r`:
/// the least-squares, minimum-norm solution of
///
/// ```text
/// [ A - I  B ] [ X_s ]   [ 0 ]
/// [ C      D ] [ U_s ] = [ r ]
/// ```
///
/// by the pseudo-inverse `M^+` (singular values below `1e-12 sigma_max max(rows, cols)`
/// count as zero), formed once. A target exists when the residual `M z - [0; r]` is zero
/// to `1e-8 (1 + ||r||_inf)` (infinity norm); otherwise [`SteadyState::target`] returns
/// [`MpcError::NoTarget`].
#[derive(Debug, Clone)]
pub struct SteadyState {
    nx: usize,
    nu: usize,
    ny: usize,
    /// `M^+ [0; I]`, row-major `(nx + nu) x ny`.
    solve: Vec<Real>,
    /// `M M^+ [0; I] - [0; I]`, row-major `(nx + ny) x ny`.
    residual: Vec<Real>,
}

/// Relative residual above which an output reference has no steady state.
pub const TARGET_TOLERANCE: Real = 1e-8;

impl SteadyState {
    /// The target map of `sys` with outputs `C` (`ny x nx`) and `D` (`ny x nu`).
    pub fn new(sys: &DiscreteSs, c: &DMatrix<Real>, d: &DMatrix<Real>) -> Result<Self, MpcError> {
        let (nx, nu, ny) = (sys.n_states(), sys.n_inputs(), c.nrows());
        if c.shape() != (ny, nx) || d.shape() != (ny, nu) {
            return Err(MpcError::Invalid {
                key: "outputs".into(),
                value: format!("C {:?}, D {:?}", c.shape(), d.shape()),
                allowed: format!("C ny x {nx} and D ny x {nu}"),
            });
        }
        let mut m = DMatrix::zeros(nx + ny, nx + nu);
        m.view_mut((0, 0), (nx, nx))
            .copy_from(&(&sys.a - DMatrix::identity(nx, nx)));
        m.view_mut((0, nx), (nx, nu)).copy_from(&sys.b);
        m.view_mut((nx, 0), (ny, nx)).copy_from(c);
        m.view_mut((nx, nx), (ny, nu)).copy_from(d);
        let svd = crate::linalg::svd(&m, true, true).map_err(|e| MpcError::Invalid {
            key: "outputs".into(),
            value: "[[A - I, B], [C, D]]".into(),
            allowed: format!("finite entries and a convergent SVD ({e})"),
        })?;
        let smax = svd.singular_values.iter().copied().fold(0.0, Real::max);
        let eps = 1e-12 * smax * (nx + ny).max(nx + nu) as Real;
        let pinv = svd.pseudo_inverse(eps).map_err(|e| MpcError::Invalid {
            key: "outputs".into(),
            value: "[[A - I, B], [C, D]]".into(),
            allowed: format!("a matrix with a pseudo-inverse ({e})"),
        })?;
        let mut sel = DMatrix::zeros(nx + ny, ny);
        sel.view_mut((nx, 0), (ny, ny)).fill_with_identity();
        let solve = &pinv * &sel;
        let residual = &m * &solve - &sel;
        Ok(SteadyState {
            nx,
            nu,
            ny,
            solve: solve.transpose().as_slice().to_vec(),
            residual: residual.transpose().as_slice().to_vec(),
        })
    }

    /// Number of outputs.
    pub fn n_outputs(&self) -> usize {
        self.ny
    }

    /// Writes the target for output reference `r` into `xs` (`nx`) and `us` (`nu`).
    /// Allocates nothing.
    ///
    /// # Errors
    /// [`MpcError::Invalid`] for a wrong length of `r`, `xs` or `us`;
    /// [`MpcError::NoTarget`] if no steady state reaches `r` (the least-squares `xs`, `us`
    /// are written all the same).
    pub fn target(&self, r: &[Real], xs: &mut [Real], us: &mut [Real]) -> Result<(), MpcError> {
        if r.len() != self.ny || xs.len() != self.nx || us.len() != self.nu {
            return Err(MpcError::Invalid {
                key: "output_reference".into(),
                value: format!("lengths r {}, xs {}, us {}", r.len(), xs.len(), us.len()),
                allowed: format!("{}, {}, {}", self.ny, self.nx, self.nu),
            });
        }
        let row = |m: &[Real], i: usize| -> Real {
            m[i * self.ny..(i + 1) * self.ny]
                .iter()
                .zip(r)
                .map(|(a, b)| a * b)
                .sum()
        };
        for (i, x) in xs.iter_mut().chain(us.iter_mut()).enumerate() {
            *x = row(&self.solve, i);
        }
        let residual = (0..self.nx + self.ny)
            .map(|i| row(&self.residual, i).abs())
            .fold(0.0, Real::max);
        let scale = 1.0 + r.iter().map(|v| v.abs()).fold(0.0, Real::max);
        if residual.is_finite() && residual <= TARGET_TOLERANCE * scale {
            Ok(())
        } else {
            Err(MpcError::NoTarget {
                residual,
                tolerance: TARGET_TOLERANCE * scale,
            })
        }
    }
}
