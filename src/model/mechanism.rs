//! A general planar mechanism and its Lagrangian engine.
//!
//! A [`Mechanism`] is `n` generalized coordinates `q`, a set of *points* `p_k(q)` in the
//! vertical plane `(x, z)` with a kinetic weight `w_k` and a gravity mass `m_k`, holonomic
//! constraints `C(q) = 0` and a generalized applied force `Q(q, q', u)`:
//!
//! ```text
//! T = 1/2 sum_k w_k |J_k q'|^2,   V = g sum_k m_k p_k,z,   J_k = dp_k/dq,   G = dC/dq
//! M(q) q'' - G' lambda = Q_u(q, u) - dV/dq - sum_k w_k J_k' (q' . d^2 p_k/dq^2 . q') + Q_v(q, q')
//!                        + sum_k J_k' F_k(u, p, p')       (forces at the points: drag)
//! G q''               = -q' . d^2 C/dq^2 . q'
//! ```
//!
//! The user writes the positions and constraints once, generic over num-dual's scalar types;
//! the [`Engine`] takes the Jacobians from dual numbers seeded along each coordinate and the
//! convective terms from one hyper-dual evaluation seeded with `q'` twice (exact to
//! round-off, no finite differences). The state is `x = [q', q]`.
//!
//! The engine also projects a state onto `C = 0`, `G q' = 0`, finds the hanging start (least
//! potential over the mechanism's dependent coordinates, the others held), and linearizes
//! at any operating point `(x0, u0)` by dual numbers through the whole right-hand side.

use super::MultibodyError;
use crate::lti::ContinuousSs;
use crate::Real;
use nalgebra::{DMatrix, DVector};
use num_dual::{Dual, Dual64, DualNum, HyperDual};

/// The scalar types a mechanism is evaluated in: `f64` and num-dual's (hyper-)dual numbers.
pub trait Scalar: DualNum<Primitive = Real> + Copy {}
impl<T: DualNum<Primitive = Real> + Copy> Scalar for T {}

/// A point of a body: kinetic weight `w` (kg, or kg m^2 for a direction vector) in
/// `T = 1/2 w |p'|^2` and gravity mass `m` (kg) in `V = m g p_z`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointMass {
    /// Kinetic weight `w`.
    pub kinetic: Real,
    /// Gravity mass `m`.
    pub gravity: Real,
}

/// A planar mechanism: what the user implements. Positions, constraints, forces and outputs
/// are generic over [`Scalar`] so that the engine can differentiate them.
pub trait Mechanism {
    /// Number of generalized coordinates `n`.
    fn n_coordinates(&self) -> usize;
    /// Number of inputs `m`.
    fn n_inputs(&self) -> usize;
    /// Number of holonomic constraints.
    fn n_constraints(&self) -> usize {
        0
    }
    /// The points, in the order [`Mechanism::evaluate`] writes them.
    fn points(&self) -> &[PointMass];
    /// Gravitational acceleration `g`, m/s^2 (acting along `-z`).
    fn gravity(&self) -> Real;
    /// Writes the point coordinates `[p_1x, p_1z, p_2x, ..]` (length `2 K`) and the
    /// constraint values `C(q)` at `q`.
    fn evaluate<D: Scalar>(&self, q: &[D], points: &mut [D], constraints: &mut [D]);
    /// Adds the generalized applied force `Q_u(q, u)` of the inputs (not gravity) to `force`.
    fn force<D: Scalar>(&self, q: &[D], u: &[D], force: &mut [D]);
    /// Adds the velocity-dependent generalized force `Q_v(q, q')` (damping) to `force`;
    /// `mass` is `M(q)`, column-major `n x n`, for forces defined through it. Default: none.
    fn dissipation<D: Scalar>(&self, _q: &[D], _v: &[D], _mass: &[D], _force: &mut [D]) {}
    /// Whether [`Mechanism::point_forces`] applies anything (the engine skips it otherwise).
    /// Default: no.
    fn has_point_forces(&self) -> bool {
        false
    }
    /// Adds forces `F_k` applied at the points (drag, for instance) to `forces` (`[F_1x,
    /// F_1z, ..]`, `2 K` long), given the points' positions `p` and velocities `p' = J q'`
    /// in the same layout and the input vector `u` (which may carry environment data after
    /// the `n_inputs` inputs, such as the wind); the engine adds `sum_k J_k' F_k` to the
    /// generalized force. Default: none.
    fn point_forces<D: Scalar>(&self, _u: &[D], _p: &[D], _pv: &[D], _forces: &mut [D]) {}
    /// Coordinates that the projection and the hanging start move (the others are held).
    fn dependent(&self) -> Vec<usize> {
        (0..self.n_coordinates()).collect()
    }
    /// Coordinates the projection moves where the dependent ones cannot close the
    /// constraints to first order.
    fn movable(&self) -> Vec<usize> {
        (0..self.n_coordinates()).collect()
    }
    /// Number of outputs `p` (default: the whole state).
    fn n_outputs(&self) -> usize {
        2 * self.n_coordinates()
    }
    /// Writes the outputs `y(x, u)` (default: `y = x`); linearized to `C`, `D`.
    fn output<D: Scalar>(&self, x: &[D], _u: &[D], y: &mut [D]) {
        y.copy_from_slice(x);
    }
}

/// Every work vector of one evaluation of the right-hand side, in scalar type `D`: allocated
/// once by [`Workspace::new`], reused by every call.
#[derive(Debug, Clone)]
pub struct Workspace<D> {
    qd: Vec<Dual<D>>,
    pd: Vec<Dual<D>>,
    cd: Vec<Dual<D>>,
    qh: Vec<HyperDual<D>>,
    ph: Vec<HyperDual<D>>,
    ch: Vec<HyperDual<D>>,
    /// Points' Jacobian, column-major `2K x n`.
    j: Vec<D>,
    /// Point positions, velocities and applied forces (`2K` each).
    pp: Vec<D>,
    pv: Vec<D>,
    pf: Vec<D>,
    /// Constraint Jacobian, column-major `nc x n`.
    g: Vec<D>,
    conv: Vec<D>,
    conv_c: Vec<D>,
    mass: Vec<D>,
    rhs: Vec<D>,
    /// The linear system `[[M, -G'], [G, 0]]`, column-major, and its LU factors.
    kkt: Vec<D>,
    lu: Vec<D>,
    /// Right-hand side, then the solution `[q''; lambda]`.
    sol: Vec<D>,
    b: Vec<D>,
    /// `M` for its Cholesky factorization when there are no constraints (real path).
    chol: Option<DMatrix<Real>>,
    chol_rhs: DVector<Real>,
    /// A state `2 n` long, for a mechanism's own use (a reordered copy of its input).
    pub(crate) state: Vec<Real>,
}

impl<D: Scalar> Workspace<D> {
    /// A workspace sized for `mech`.
    pub fn new<M: Mechanism>(mech: &M) -> Self {
        let (nq, np, nc) = (
            mech.n_coordinates(),
            2 * mech.points().len(),
            mech.n_constraints(),
        );
        let z = D::zero();
        let nk = nq + nc;
        Workspace {
            qd: vec![Dual::new(z, z); nq],
            pd: vec![Dual::new(z, z); np],
            cd: vec![Dual::new(z, z); nc],
            qh: vec![HyperDual::new(z, z, z, z); nq],
            ph: vec![HyperDual::new(z, z, z, z); np],
            ch: vec![HyperDual::new(z, z, z, z); nc],
            j: vec![z; np * nq],
            pp: vec![z; np],
            pv: vec![z; np],
            pf: vec![z; np],
            g: vec![z; nc * nq],
            conv: vec![z; np],
            conv_c: vec![z; nc],
            mass: vec![z; nq * nq],
            rhs: vec![z; nq],
            kkt: vec![z; nk * nk],
            lu: vec![z; nk * nk],
            sol: vec![z; nk],
            b: vec![z; nk],
            chol: Some(DMatrix::zeros(nq, nq)),
            chol_rhs: DVector::zeros(nq),
            state: vec![0.0; 2 * nq],
        }
    }

    /// Generalized accelerations `q''` of the last evaluation.
    pub fn accelerations(&self) -> &[D] {
        &self.sol[..self.rhs.len()]
    }

    /// Constraint multipliers `lambda` of the last evaluation.
    pub fn multipliers(&self) -> &[D] {
        &self.sol[self.rhs.len()..]
    }
}

/// Why the linear system of one evaluation has no unique solution by elimination.
struct NeedsLeastSquares;

/// Jacobians `J`, `G` of the points and constraints at `q` into the workspace (one
/// dual-number evaluation per coordinate).
fn jacobians_into<M: Mechanism, D: Scalar>(mech: &M, q: &[D], ws: &mut Workspace<D>) {
    let nq = q.len();
    let (np, nc) = (ws.pd.len(), ws.cd.len());
    for (d, &v) in ws.qd.iter_mut().zip(q) {
        *d = Dual::new(v, D::zero());
    }
    for col in 0..nq {
        ws.qd[col].eps = D::one();
        mech.evaluate(&ws.qd, &mut ws.pd, &mut ws.cd);
        ws.qd[col].eps = D::zero();
        for r in 0..np {
            ws.j[col * np + r] = ws.pd[r].eps;
        }
        for r in 0..nc {
            ws.g[col * nc + r] = ws.cd[r].eps;
        }
    }
}

/// Fills the linear system `[[M, -G'], [G, 0]] [q''; lambda] = [rhs; -q' C'' q']` of state
/// `(q, v)` and input `u` into the workspace.
fn assemble<M: Mechanism, D: Scalar>(mech: &M, q: &[D], v: &[D], u: &[D], ws: &mut Workspace<D>) {
    let nq = q.len();
    let (np, nc) = (ws.pd.len(), ws.cd.len());
    jacobians_into(mech, q, ws);
    for i in 0..nq {
        ws.qh[i] = HyperDual::new(q[i], v[i], v[i], D::zero());
    }
    mech.evaluate(&ws.qh, &mut ws.ph, &mut ws.ch);
    for (c, h) in ws.conv.iter_mut().zip(&ws.ph) {
        *c = h.eps1eps2;
    }
    for (c, h) in ws.conv_c.iter_mut().zip(&ws.ch) {
        *c = h.eps1eps2;
    }
    // M = sum_k w_k J_k' J_k, one triangle mirrored (each term is symmetric in a, b to the
    // bit); a coordinate a point does not depend on adds nothing and is skipped.
    let jm = &ws.j;
    let mass = &mut ws.mass;
    mass.fill(D::zero());
    for (k, pt) in mech.points().iter().enumerate() {
        for b in 0..nq {
            let (b0, b1) = (jm[b * np + 2 * k], jm[b * np + 2 * k + 1]);
            if b0.is_zero() && b1.is_zero() {
                continue;
            }
            for a in b..nq {
                let t = jm[a * np + 2 * k] * b0 + jm[a * np + 2 * k + 1] * b1;
                let w = t * pt.kinetic;
                mass[b * nq + a] += w;
                if a != b {
                    mass[a * nq + b] += w;
                }
            }
        }
    }
    let g = mech.gravity();
    let rhs = &mut ws.rhs;
    rhs.fill(D::zero());
    for (k, pt) in mech.points().iter().enumerate() {
        if pt.gravity != 0.0 {
            for a in 0..nq {
                rhs[a] -= jm[a * np + 2 * k + 1] * (pt.gravity * g);
            }
        }
    }
    mech.force(q, u, rhs);
    if mech.has_point_forces() {
        // Positions and velocities J q' are the hyper-dual evaluation's value and eps1.
        for (r, h) in ws.ph.iter().enumerate() {
            ws.pp[r] = h.re;
            ws.pv[r] = h.eps1;
            ws.pf[r] = D::zero();
        }
        mech.point_forces(u, &ws.pp, &ws.pv, &mut ws.pf);
        for a in 0..nq {
            for r in 0..np {
                rhs[a] += jm[a * np + r] * ws.pf[r];
            }
        }
    }
    for (k, pt) in mech.points().iter().enumerate() {
        let (c0, c1) = (ws.conv[2 * k], ws.conv[2 * k + 1]);
        for a in 0..nq {
            let (a0, a1) = (jm[a * np + 2 * k], jm[a * np + 2 * k + 1]);
            if a0.is_zero() && a1.is_zero() {
                continue;
            }
            rhs[a] -= (a0 * c0 + a1 * c1) * pt.kinetic;
        }
    }
    mech.dissipation(q, v, &ws.mass, &mut ws.rhs);
    let nk = nq + nc;
    for b in 0..nq {
        for a in 0..nq {
            ws.kkt[b * nk + a] = ws.mass[b * nq + a];
        }
        for r in 0..nc {
            ws.kkt[b * nk + nq + r] = ws.g[b * nc + r];
            ws.kkt[(nq + r) * nk + b] = -ws.g[b * nc + r];
        }
    }
    for r in 0..nc {
        for s in 0..nc {
            ws.kkt[(nq + s) * nk + nq + r] = D::zero();
        }
    }
    ws.b[..nq].copy_from_slice(&ws.rhs);
    for r in 0..nc {
        ws.b[nq + r] = -ws.conv_c[r];
    }
}

/// Solves the assembled system by Gaussian elimination with partial pivoting (on the real
/// parts), accepted if finite with a residual below `1e-9 max(|b|, 1)`.
fn solve_assembled<D: Scalar>(ws: &mut Workspace<D>) -> Result<(), NeedsLeastSquares> {
    let n = ws.b.len();
    ws.lu.copy_from_slice(&ws.kkt);
    ws.sol.copy_from_slice(&ws.b);
    let (lu, x) = (&mut ws.lu, &mut ws.sol);
    for i in 0..n {
        let mut piv = i;
        let mut best = lu[i * n + i].re().abs();
        for r in i + 1..n {
            let v = lu[i * n + r].re().abs();
            if v > best {
                best = v;
                piv = r;
            }
        }
        if !(best > 0.0) {
            return Err(NeedsLeastSquares);
        }
        if piv != i {
            for c in 0..n {
                lu.swap(c * n + i, c * n + piv);
            }
            x.swap(i, piv);
        }
        let inv = D::one() / lu[i * n + i];
        for r in i + 1..n {
            lu[i * n + r] *= inv;
        }
        for c in i + 1..n {
            let p = lu[c * n + i];
            for r in i + 1..n {
                let l = lu[i * n + r];
                lu[c * n + r] -= l * p;
            }
        }
    }
    for i in 0..n {
        let xi = x[i];
        for r in i + 1..n {
            x[r] -= lu[i * n + r] * xi;
        }
    }
    for i in (0..n).rev() {
        let xi = x[i] / lu[i * n + i];
        x[i] = xi;
        for r in 0..i {
            x[r] -= lu[i * n + r] * xi;
        }
    }
    let scale = ws.b.iter().fold(1.0, |m: Real, v| m.max(v.re().abs()));
    for r in 0..n {
        let mut res = -ws.b[r].re();
        for c in 0..n {
            res += ws.kkt[c * n + r].re() * ws.sol[c].re();
        }
        if !(res.abs() <= 1e-9 * scale) || !ws.sol[r].re().is_finite() {
            return Err(NeedsLeastSquares);
        }
    }
    Ok(())
}

/// The minimum-norm least-squares solution of `a y = b` (singular values below `1e-12` of the
/// largest count as zero), by a bounded SVD ([`crate::linalg::svd`]); `None` if it does not
/// converge, an input is not finite or the solution is not finite.
pub(crate) fn least_squares(a: &DMatrix<Real>, b: &DVector<Real>) -> Option<DVector<Real>> {
    if b.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let svd = crate::linalg::svd(a, true, true).ok()?;
    let eps = 1e-12 * svd.singular_values.max();
    svd.solve(b, eps)
        .ok()
        .filter(|y| y.iter().all(|v| v.is_finite()))
}

/// Singular values of `a` by a bounded SVD (`None`: no convergence or a non-finite entry).
pub(crate) fn singular_values(a: &DMatrix<Real>) -> Option<DVector<Real>> {
    crate::linalg::singular_values(a).ok()
}

/// Orthonormal basis of the null space of `g`: the column space of `g'` (its left singular
/// vectors above `1e-10` of the largest singular value: redundant rows count once) completed
/// to an orthonormal basis by Gram-Schmidt on the identity. `None` if the bounded SVD fails.
pub(crate) fn null_space(g: &DMatrix<Real>) -> Option<DMatrix<Real>> {
    let n = g.ncols();
    let svd = crate::linalg::svd(&g.transpose(), true, false).ok()?;
    let largest = svd.singular_values.max();
    let rank = svd
        .singular_values
        .iter()
        .filter(|&&s| s > 1e-10 * largest)
        .count();
    let u = svd.u?;
    let mut cols: Vec<DVector<Real>> = (0..rank).map(|i| u.column(i).into_owned()).collect();
    let mut out = Vec::new();
    for e in 0..n {
        let mut v = DVector::zeros(n);
        v[e] = 1.0;
        for _ in 0..2 {
            for c in &cols {
                let d = c.dot(&v);
                v -= c * d;
            }
        }
        let norm = v.norm();
        if norm > 1e-8 {
            v /= norm;
            cols.push(v.clone());
            out.push(v);
        }
        if out.len() == n - rank {
            break;
        }
    }
    Some(DMatrix::from_columns(&out))
}

/// The accelerations of state `x = [q', q]` with input `u` into `ws` (real numbers): by
/// elimination, or where the system is singular but consistent (redundant constraints) the
/// minimum-norm least-squares solution, which still gives the unique `q''`.
pub(crate) fn accelerations_into<M: Mechanism>(
    mech: &M,
    x: &[Real],
    u: &[Real],
    ws: &mut Workspace<Real>,
) -> Result<(), MultibodyError> {
    let nq = mech.n_coordinates();
    let (v, q) = x.split_at(nq);
    assemble(mech, q, v, u, ws);
    if mech.n_constraints() == 0 {
        // M q'' = Q by Cholesky, in place: the matrix is moved through the factorization and
        // back into the workspace.
        let mut m = ws.chol.take().unwrap_or_else(|| DMatrix::zeros(nq, nq));
        m.as_mut_slice().copy_from_slice(&ws.mass);
        let chol =
            nalgebra::Cholesky::new(m).ok_or_else(|| MultibodyError::Singular(q.to_vec()))?;
        ws.chol_rhs.as_mut_slice().copy_from_slice(&ws.rhs);
        chol.solve_mut(&mut ws.chol_rhs);
        ws.chol = Some(chol.unpack_dirty());
        if ws.chol_rhs.iter().any(|v| !v.is_finite()) {
            return Err(MultibodyError::Singular(q.to_vec()));
        }
        ws.sol.copy_from_slice(ws.chol_rhs.as_slice());
        return Ok(());
    }
    if solve_assembled(ws).is_ok() {
        return Ok(());
    }
    let n = ws.b.len();
    let kkt = DMatrix::from_column_slice(n, n, &ws.kkt);
    let b = DVector::from_column_slice(&ws.b);
    let y = least_squares(&kkt, &b).ok_or_else(|| MultibodyError::Singular(q.to_vec()))?;
    if (&kkt * &y - &b).amax() > 1e-6 * b.amax().max(1.0) {
        return Err(MultibodyError::Singular(q.to_vec()));
    }
    ws.sol.copy_from_slice(y.as_slice());
    Ok(())
}

/// A mechanism with its Lagrangian engine: equations of motion, projection, hanging start,
/// linearization. The right-hand side runs in a [`Workspace`] allocated once.
#[derive(Debug, Clone)]
pub struct Engine<M: Mechanism> {
    mech: M,
    ws: Workspace<Real>,
}

impl<M: Mechanism> Engine<M> {
    /// The engine of `mech` (its workspace allocated here).
    pub fn new(mech: M) -> Self {
        let ws = Workspace::new(&mech);
        Engine { mech, ws }
    }

    /// The mechanism.
    pub fn mechanism(&self) -> &M {
        &self.mech
    }

    /// Number of states `2 n`.
    pub fn n_states(&self) -> usize {
        2 * self.mech.n_coordinates()
    }

    /// Writes `x' = [q''; q']` at state `x = [q', q]` with input `u` (no allocation).
    ///
    /// # Panics
    /// If `x` or `dx` is not `2 n` long or `u` not `n_inputs` long (a programming error).
    pub fn derivative(
        &mut self,
        x: &[Real],
        u: &[Real],
        dx: &mut [Real],
    ) -> Result<(), MultibodyError> {
        derivative_into(&self.mech, x, u, dx, &mut self.ws)
    }

    /// Generalized accelerations `q''` and multipliers `lambda` at `x`, `u`.
    ///
    /// # Panics
    /// If `x` is not `2 n` long or `u` not `n_inputs` long (a programming error).
    pub fn accelerations(
        &mut self,
        x: &[Real],
        u: &[Real],
    ) -> Result<(Vec<Real>, Vec<Real>), MultibodyError> {
        accelerations_into(&self.mech, x, u, &mut self.ws)?;
        Ok((
            self.ws.accelerations().to_vec(),
            self.ws.multipliers().to_vec(),
        ))
    }

    /// Largest constraint residual `|C(q)|` and velocity residual `|G q'|`.
    ///
    /// # Panics
    /// If `x` is not `2 n` long (a programming error).
    pub fn constraint_residual(&self, x: &[Real]) -> (Real, Real) {
        constraint_residual(&self.mech, x)
    }

    /// Mechanical energy `T + V` (inputs and damping excluded).
    ///
    /// # Panics
    /// If `x` is not `2 n` long (a programming error).
    pub fn energy(&self, x: &[Real]) -> Real {
        energy(&self.mech, x)
    }

    /// Projects `x` onto `C(q) = 0` (least-norm moves of the dependent coordinates, or of
    /// the movable ones where those cannot close the constraints) and `G q' = 0` (least
    /// change of the rates). Returns the largest change.
    ///
    /// # Panics
    /// If `x` is not `2 n` long (a programming error).
    pub fn project(&self, x: &mut [Real]) -> Result<Real, MultibodyError> {
        project(&self.mech, x)
    }

    /// A consistent start at rest: every rate zero, the dependent coordinates at the least
    /// potential on `C(q) = 0` (Newton's method; the reduced Hessian checked positive
    /// definite), the others kept from `x`.
    pub fn hanging_start(&self, x: &[Real]) -> Result<Vec<Real>, MultibodyError> {
        hanging_start(&self.mech, x)
    }

    /// Linear model `dx' = A dx + B du`, `dy = C dx + D du` at any operating point
    /// `(x0, u0)`: the exact Jacobians of the right-hand side and of the outputs, by dual
    /// numbers seeded along each state and input.
    pub fn linearize_at(&self, x0: &[Real], u0: &[Real]) -> Result<ContinuousSs, MultibodyError> {
        linearize_at(&self.mech, x0, u0)
    }
}

/// `[q''; q']` into `dx`.
pub(crate) fn derivative_into<M: Mechanism>(
    mech: &M,
    x: &[Real],
    u: &[Real],
    dx: &mut [Real],
    ws: &mut Workspace<Real>,
) -> Result<(), MultibodyError> {
    let nq = mech.n_coordinates();
    accelerations_into(mech, x, u, ws)?;
    dx[..nq].copy_from_slice(ws.accelerations());
    dx[nq..].copy_from_slice(&x[..nq]);
    Ok(())
}

/// Positions, Jacobians and constraints at `q`, as matrices (allocating; for the projection,
/// the hanging start and the linearization).
pub(crate) struct Kinematics {
    /// `2 K` point coordinates.
    pub p: DVector<Real>,
    /// `2 K x n` Jacobian.
    pub j: DMatrix<Real>,
    /// Constraint values.
    pub c: DVector<Real>,
    /// Constraint Jacobian `G`.
    pub g: DMatrix<Real>,
}

/// Values and Jacobians at `q` (one dual-number evaluation per coordinate).
pub(crate) fn kinematics<M: Mechanism>(mech: &M, q: &[Real]) -> Kinematics {
    let nq = q.len();
    let (np, nc) = (2 * mech.points().len(), mech.n_constraints());
    let mut pd = vec![Dual64::from(0.0); np];
    let mut cd = vec![Dual64::from(0.0); nc];
    let mut qd: Vec<Dual64> = q.iter().map(|&v| Dual64::from(v)).collect();
    let mut p = DVector::zeros(np);
    let mut c = DVector::zeros(nc);
    let mut j = DMatrix::zeros(np, nq);
    let mut g = DMatrix::zeros(nc, nq);
    for col in 0..nq {
        qd[col].eps = 1.0;
        mech.evaluate(&qd, &mut pd, &mut cd);
        qd[col].eps = 0.0;
        if col == 0 {
            p = DVector::from_iterator(np, pd.iter().map(|d| d.re));
            c = DVector::from_iterator(nc, cd.iter().map(|d| d.re));
        }
        for (r, d) in pd.iter().enumerate() {
            j[(r, col)] = d.eps;
        }
        for (r, d) in cd.iter().enumerate() {
            g[(r, col)] = d.eps;
        }
    }
    if nq == 0 {
        let (mut pr, mut cr) = (vec![0.0; np], vec![0.0; nc]);
        mech.evaluate(q, &mut pr, &mut cr);
        p = DVector::from_vec(pr);
        c = DVector::from_vec(cr);
    }
    Kinematics { p, j, c, g }
}

/// Second directional derivatives `u . d^2/dq^2 . v` of every point coordinate and
/// constraint (one hyper-dual evaluation).
pub(crate) fn second_derivatives<M: Mechanism>(
    mech: &M,
    q: &[Real],
    u: &[Real],
    v: &[Real],
) -> (DVector<Real>, DVector<Real>) {
    let qh: Vec<HyperDual<Real>> = (0..q.len())
        .map(|i| HyperDual::new(q[i], u[i], v[i], 0.0))
        .collect();
    let z = HyperDual::new(0.0, 0.0, 0.0, 0.0);
    let (mut p, mut c) = (
        vec![z; 2 * mech.points().len()],
        vec![z; mech.n_constraints()],
    );
    mech.evaluate(&qh, &mut p, &mut c);
    (
        DVector::from_iterator(p.len(), p.iter().map(|d| d.eps1eps2)),
        DVector::from_iterator(c.len(), c.iter().map(|d| d.eps1eps2)),
    )
}

/// Mass matrix `M = sum_k w_k J_k' J_k`.
pub(crate) fn mass<M: Mechanism>(mech: &M, j: &DMatrix<Real>) -> DMatrix<Real> {
    let nq = j.ncols();
    let mut m = DMatrix::zeros(nq, nq);
    for (k, pt) in mech.points().iter().enumerate() {
        let jk = j.rows(2 * k, 2);
        m += jk.transpose() * jk * pt.kinetic;
    }
    m
}

/// Generalized force of gravity `-dV/dq`.
pub(crate) fn gravity_force<M: Mechanism>(mech: &M, j: &DMatrix<Real>) -> DVector<Real> {
    let g = mech.gravity();
    let mut f = DVector::zeros(j.ncols());
    for (k, pt) in mech.points().iter().enumerate() {
        if pt.gravity != 0.0 {
            f -= j.row(2 * k + 1).transpose() * (pt.gravity * g);
        }
    }
    f
}

fn constraint_residual<M: Mechanism>(mech: &M, x: &[Real]) -> (Real, Real) {
    let nq = mech.n_coordinates();
    let (v, q) = x.split_at(nq);
    let kin = kinematics(mech, q);
    let gv = &kin.g * DVector::from_column_slice(v);
    (kin.c.amax(), gv.amax())
}

fn energy<M: Mechanism>(mech: &M, x: &[Real]) -> Real {
    let nq = mech.n_coordinates();
    let (v, q) = x.split_at(nq);
    let kin = kinematics(mech, q);
    let vel = &kin.j * DVector::from_column_slice(v);
    let g = mech.gravity();
    let mut e = 0.0;
    for (k, pt) in mech.points().iter().enumerate() {
        e += 0.5 * pt.kinetic * (vel[2 * k].powi(2) + vel[2 * k + 1].powi(2));
        e += pt.gravity * g * kin.p[2 * k + 1];
    }
    e
}

pub(crate) fn project<M: Mechanism>(mech: &M, x: &mut [Real]) -> Result<Real, MultibodyError> {
    if mech.n_constraints() == 0 {
        return Ok(0.0);
    }
    let nq = mech.n_coordinates();
    let before = x.to_vec();
    let dependent = mech.dependent();
    let movable = mech.movable();
    for _ in 0..50 {
        let kin = kinematics(mech, &x[nq..]);
        if kin.c.amax() <= 1e-14 {
            break;
        }
        // Least-norm step over the dependent coordinates, or over the movable ones where the
        // dependent ones' constraint Jacobian is (nearly) rank deficient.
        let ga = kin.g.select_columns(dependent.iter());
        let sv = singular_values(&ga).ok_or_else(|| MultibodyError::Singular(x[nq..].to_vec()))?;
        let well_posed = sv.len() == kin.c.len() && sv.min() > 1e-6 * sv.max().max(1.0);
        let cols = if well_posed { &dependent } else { &movable };
        let gm = kin.g.select_columns(cols.iter());
        let step = least_squares(&(&gm * gm.transpose()), &kin.c)
            .map(|y| gm.transpose() * y)
            .ok_or_else(|| {
                MultibodyError::Inconsistent("the constraints cannot be closed here".into())
            })?;
        for (&a, s) in cols.iter().zip(step.iter()) {
            x[nq + a] -= s;
        }
    }
    let kin = kinematics(mech, &x[nq..]);
    if !(kin.c.amax() <= 1e-10) {
        return Err(MultibodyError::Inconsistent(format!(
            "constraint residual {:.3e} m after projection",
            kin.c.amax()
        )));
    }
    // Rates: the least change (Euclidean) that satisfies G q' = 0.
    let v = DVector::from_column_slice(&x[..nq]);
    let gv = &kin.g * &v;
    let y = least_squares(&(&kin.g * kin.g.transpose()), &gv)
        .ok_or_else(|| MultibodyError::Singular(x[nq..].to_vec()))?;
    let v = v - kin.g.transpose() * y;
    x[..nq].copy_from_slice(v.as_slice());
    Ok(x.iter()
        .zip(&before)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, Real::max))
}

/// Hessian of `V + mu' C` over the coordinates `coords` at `q` (hyper-dual numbers seeded
/// along each pair of coordinates).
pub(crate) fn potential_hessian<M: Mechanism>(
    mech: &M,
    q: &[Real],
    coords: &[usize],
    mu: &DVector<Real>,
) -> DMatrix<Real> {
    let (nq, na) = (q.len(), coords.len());
    let mut h = DMatrix::zeros(na, na);
    let (mut e, mut f) = (vec![0.0; nq], vec![0.0; nq]);
    for a in 0..na {
        for b in 0..=a {
            e.fill(0.0);
            f.fill(0.0);
            e[coords[a]] = 1.0;
            f[coords[b]] = 1.0;
            let (pp, cc) = second_derivatives(mech, q, &e, &f);
            let gravity: Real = mech
                .points()
                .iter()
                .enumerate()
                .map(|(k, pt)| pt.gravity * mech.gravity() * pp[2 * k + 1])
                .sum();
            let v = gravity + mu.dot(&cc);
            h[(a, b)] = v;
            h[(b, a)] = v;
        }
    }
    h
}

pub(crate) fn hanging_start<M: Mechanism>(
    mech: &M,
    x: &[Real],
) -> Result<Vec<Real>, MultibodyError> {
    let nq = mech.n_coordinates();
    let mut s = x.to_vec();
    s[..nq].fill(0.0);
    if mech.n_constraints() > 0 {
        project(mech, &mut s)?;
    }
    let dep = mech.dependent();
    let na = dep.len();
    let mut nu = DVector::<Real>::zeros(mech.n_constraints());
    for _ in 0..50 {
        let q = s[nq..].to_vec();
        let kin = kinematics(mech, &q);
        // Gradient of V over the dependent coordinates and of C.
        let grad_v = -gravity_force(mech, &kin.j);
        let ga = DMatrix::from_fn(kin.g.nrows(), na, |r, c| kin.g[(r, dep[c])]);
        let h = potential_hessian(mech, &q, &dep, &nu);
        let ga_t = ga.transpose();
        let residual_grad: DVector<Real> =
            DVector::from_fn(na, |a, _| grad_v[dep[a]]) + &ga_t * &nu;
        let nc = nu.len();
        let mut kkt = DMatrix::zeros(na + nc, na + nc);
        kkt.view_mut((0, 0), (na, na)).copy_from(&h);
        kkt.view_mut((0, na), (na, nc)).copy_from(&ga_t);
        kkt.view_mut((na, 0), (nc, na)).copy_from(&ga);
        let mut b = DVector::zeros(na + nc);
        b.rows_mut(0, na).copy_from(&(-&residual_grad));
        b.rows_mut(na, nc).copy_from(&(-&kin.c));
        let step = least_squares(&kkt, &b).ok_or_else(|| {
            MultibodyError::Inconsistent("no hanging configuration (singular conditions)".into())
        })?;
        for a in 0..na {
            s[nq + dep[a]] += step[a];
        }
        nu += step.rows(na, nc);
        if step.amax() <= 1e-13 && residual_grad.amax() <= 1e-9 {
            // A minimum: the Hessian is positive definite on the constraints' null space.
            let basis = if nc == 0 {
                DMatrix::identity(na, na)
            } else {
                null_space(&ga).ok_or_else(|| MultibodyError::Singular(q.clone()))?
            };
            let reduced = basis.transpose() * &h * &basis;
            if reduced.nrows() > 0 && reduced.cholesky().is_none() {
                return Err(MultibodyError::Inconsistent(
                    "the stationary configuration is not a minimum of the potential".into(),
                ));
            }
            if nc > 0 {
                project(mech, &mut s)?;
            }
            return Ok(s);
        }
    }
    Err(MultibodyError::Inconsistent(
        "Newton's method for the hanging configuration did not converge".into(),
    ))
}

pub(crate) fn linearize_at<M: Mechanism>(
    mech: &M,
    x0: &[Real],
    u0: &[Real],
) -> Result<ContinuousSs, MultibodyError> {
    let nq = mech.n_coordinates();
    let (nx, nu, ny) = (2 * nq, mech.n_inputs(), mech.n_outputs());
    if x0.len() != nx || u0.len() != nu {
        return Err(MultibodyError::Inconsistent(format!(
            "operating point with {} states and {} inputs: the mechanism has {nx} and {nu}",
            x0.len(),
            u0.len()
        )));
    }
    let mut ws = Workspace::<Dual64>::new(mech);
    let mut xd: Vec<Dual64> = x0.iter().map(|&v| Dual64::from(v)).collect();
    let mut ud: Vec<Dual64> = u0.iter().map(|&v| Dual64::from(v)).collect();
    let mut yd = vec![Dual64::from(0.0); ny];
    let (mut a, mut b) = (DMatrix::zeros(nx, nx), DMatrix::zeros(nx, nu));
    let (mut c, mut d) = (DMatrix::zeros(ny, nx), DMatrix::zeros(ny, nu));
    let singular = || MultibodyError::Singular(x0[nq..].to_vec());
    for s in 0..nx + nu {
        if s < nx {
            xd[s].eps = 1.0;
        } else {
            ud[s - nx].eps = 1.0;
        }
        let (v, q) = xd.split_at(nq);
        assemble(mech, q, v, &ud, &mut ws);
        solve_assembled(&mut ws).map_err(|_| singular())?;
        mech.output(&xd, &ud, &mut yd);
        let (col_x, col_y) = if s < nx {
            (a.column_mut(s), c.column_mut(s))
        } else {
            (b.column_mut(s - nx), d.column_mut(s - nx))
        };
        let (mut col_x, mut col_y) = (col_x, col_y);
        for r in 0..nq {
            col_x[r] = ws.sol[r].eps;
            col_x[nq + r] = xd[r].eps;
        }
        for r in 0..ny {
            col_y[r] = yd[r].eps;
        }
        if s < nx {
            xd[s].eps = 0.0;
        } else {
            ud[s - nx].eps = 0.0;
        }
    }
    ContinuousSs::with_output(a, b, c, d).map_err(|_| singular())
}
