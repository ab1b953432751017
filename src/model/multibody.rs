//! The nonlinear multibody model of drones, cables, beam and ball (DESIGN.md sections 1-2).
//!
//! Generalized coordinates are the study's, `q = [x, z_1..z_n, phi_1..phi_n]`. Every body
//! is a set of *points* `p_k(q)` with a kinetic weight `w_k` and a gravity mass `m_k`:
//!
//! ```text
//! T = 1/2 sum_k w_k |J_k q'|^2,      V = g sum_k m_k p_k,z,      J_k = dp_k/dq
//! ```
//!
//! * drone `i`: the point `(a_i, z_i)`, weight and mass `m_di`;
//! * cable end `i`: `e_i = (a_i + s_i h sin phi_i, z_i - h cos phi_i)` (`s_i = +1` for a drone
//!   left of the centre: positive angles tilt inward), massless;
//! * beam: with `c = (e_n - e_1) / 2L` and centre `O = e_1 + L c`, the rod `S(s) = O + s c`
//!   has `T = 1/2 rho int |S'|^2 ds = f (1/2 m_B |O'|^2 + 1/2 m_B L^2/3 |c'|^2)`: the points
//!   `O` (weight `f m_B`, mass `m_B`) and `c` (weight `f m_B L^2 / 3`, no mass), with the
//!   kinetic factor `f = 2` in the study's model (`rho = m_B / L`) and `1` in the exact one;
//! * ball: `O + x c` (weight and mass `m_b`), and for a rolling solid ball the pseudo-point
//!   `(x, 0)` of weight `2/5 m_b` (its spin `x'/r`, in the limit of a small ball).
//!
//! Lagrange's equations are then `sum_k w_k J_k' (J_k q'' + J_k' q') = Q + G' lambda`: the
//! Jacobians come from dual numbers seeded along each coordinate, and the convective
//! accelerations `J_k' q' = q'' . d^2 p_k / dq^2 . q'` from one hyper-dual evaluation
//! seeded with `q'` twice (num-dual: exact to round-off, no finite differences).
//! Generalized forces: lifts on `z_i`, gravity, and the cable damping `-mu M(q) P q'` (`P`
//! selects the angle rates), which linearizes to exactly the study's `phi'' += -mu phi'`.
//!
//! Holonomic constraints `C(q) = 0` enter through Lagrange multipliers at acceleration
//! level, `G q'' = -q' . d^2 C / dq^2 . q'`, and the state is projected back onto `C = 0`,
//! `G q' = 0` after every integrator step. The exact model closes the chain,
//! `(|e_n - e_1|^2 - 4L^2) / 4L = 0`; the study's model leaves that closure out. Drones
//! between the two ends (more than two drones) hang their cables on the beam at their own
//! abscissa, two constraints each, in both variants.

use super::{Layout, ParamError, Params};
use crate::lti::ContinuousSs;
use crate::Real;
use nalgebra::{DMatrix, DVector};
use num_dual::{Dual64, DualNum, HyperDual64};
use serde::{Deserialize, Serialize};

/// Which model of the system.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// The study's model: beam kinetic mass counted twice, beam length not enforced.
    Paper,
    /// The physical model: true beam inertia, closed kinematic chain.
    Exact,
}

/// How the ball moves on the beam.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Ball {
    /// A point mass sliding without friction (the study's ball).
    #[default]
    Sliding,
    /// A solid ball rolling without slipping: inertia factor 7/5 on its motion along the beam.
    Rolling,
}

/// The two physical slips of the study's model (DESIGN.md section 2), each switchable so
/// that its effect can be measured alone.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Slips {
    /// The beam's kinetic energy taken with `rho = m_B / L`: twice its mass.
    pub double_beam_mass: bool,
    /// The beam-length closure `|e_n - e_1| = 2L` not enforced.
    pub open_chain: bool,
}

impl Variant {
    /// The slips of the variant: both in the study's model, none in the exact one.
    pub fn slips(self) -> Slips {
        let paper = self == Variant::Paper;
        Slips {
            double_beam_mass: paper,
            open_chain: paper,
        }
    }
}

/// A failure of the model's numerics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MultibodyError {
    /// Bad parameters.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The mass matrix (with the constraints) is singular at this configuration.
    #[error("singular mass or constraint matrix at q = {0:?}")]
    Singular(Vec<Real>),
    /// The requested configuration cannot be placed on the mechanism.
    #[error("cannot make the state consistent with the mechanism: {0}")]
    Inconsistent(String),
}

/// A point of a body.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Point {
    kinetic: Real,
    gravity: Real,
}

/// Positions, Jacobians and second derivatives of every point and constraint at `q`.
struct Kinematics {
    /// `2 K` point coordinates.
    p: DVector<Real>,
    /// `2 K x n` Jacobian.
    j: DMatrix<Real>,
    /// Constraint values.
    c: DVector<Real>,
    /// Constraint Jacobian `G`.
    g: DMatrix<Real>,
}

/// The model: its configuration is data (masses, lengths, number of drones).
#[derive(Debug, Clone, PartialEq)]
pub struct Multibody {
    params: Params,
    slips: Slips,
    ball: Ball,
    layout: Layout,
    /// Abscissa of drone `i` (and of its cable's attachment on the beam, at rest).
    anchors: Vec<Real>,
    inward: Vec<Real>,
    points: Vec<Point>,
    hover: Vec<Real>,
}

/// A linear model of the multibody system at rest (`q' = 0`, `x = 0`, cables vertical).
#[derive(Debug, Clone)]
pub struct Linearization {
    /// In minimal coordinates `[xi', xi]`, `q = q0 + N xi` (8 states for the exact two-drone
    /// model, 10 for the study's).
    pub minimal: ContinuousSs,
    /// Orthonormal basis `N` of the motions the constraints allow (`n x dof`).
    pub basis: DMatrix<Real>,
    /// In the study's coordinates `[q', q]`: on the allowed motions it is the minimal model;
    /// motions that break a constraint (which a consistent plant never makes) decay at
    /// [`CONSTRAINT_DECAY`] rad/s, decoupled, so the pair stays stabilizable.
    pub full: ContinuousSs,
}

/// Rate (rad/s, critically damped) at which the 10-coordinate linear model of a constrained
/// variant lets constraint-violating motions decay.
pub const CONSTRAINT_DECAY: Real = 5.0;

impl Multibody {
    /// Builds the model of `variant` for the given parameters (validated).
    pub fn new(params: &Params, variant: Variant, ball: Ball) -> Result<Self, ParamError> {
        Self::with_slips(params, variant.slips(), ball)
    }

    /// Builds the model with any combination of the study's slips.
    pub fn with_slips(params: &Params, slips: Slips, ball: Ball) -> Result<Self, ParamError> {
        params.validate()?;
        let n = params.n_drones();
        let l = params.half_length;
        let anchors: Vec<Real> = (0..n)
            .map(|i| -l + 2.0 * l * i as Real / (n - 1) as Real)
            .collect();
        let inward = anchors
            .iter()
            .map(|&a| if a > 0.0 { -1.0 } else { 1.0 })
            .collect();
        let f = if slips.double_beam_mass { 2.0 } else { 1.0 };
        let mut points: Vec<Point> = params
            .m_drones
            .iter()
            .map(|&m| Point {
                kinetic: m,
                gravity: m,
            })
            .collect();
        let (mb, m_beam) = (params.m_ball, params.m_beam);
        points.push(Point {
            kinetic: f * m_beam,
            gravity: m_beam,
        });
        points.push(Point {
            kinetic: f * m_beam * l * l / 3.0,
            gravity: 0.0,
        });
        points.push(Point {
            kinetic: mb,
            gravity: mb,
        });
        if ball == Ball::Rolling {
            points.push(Point {
                kinetic: 0.4 * mb,
                gravity: 0.0,
            });
        }
        Ok(Multibody {
            hover: (0..n).map(|i| params.hover_lift(i)).collect(),
            params: params.clone(),
            slips,
            ball,
            layout: Layout::new(n),
            anchors,
            inward,
            points,
        })
    }

    /// The slips of this model.
    pub fn slips(&self) -> Slips {
        self.slips
    }

    /// The state layout.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Number of generalized coordinates.
    pub fn n_coordinates(&self) -> usize {
        self.layout.n_positions()
    }

    /// Number of holonomic constraints.
    pub fn n_constraints(&self) -> usize {
        usize::from(!self.slips.open_chain) + 2 * (self.layout.n_drones - 2)
    }

    /// Lift of each drone at hover (the inputs are deviations from these), N.
    pub fn hover_lifts(&self) -> &[Real] {
        &self.hover
    }

    /// Points and constraints at `q`, in any number type.
    fn evaluate<D: DualNum<Primitive = Real> + Copy>(
        &self,
        q: &[D],
        p: &mut Vec<D>,
        c: &mut Vec<D>,
    ) {
        let n = self.layout.n_drones;
        let (l, h) = (self.params.half_length, self.params.cable);
        let end = |i: usize| {
            let phi = q[1 + n + i];
            [
                phi.sin() * (self.inward[i] * h) + self.anchors[i],
                q[1 + i] - phi.cos() * h,
            ]
        };
        p.clear();
        for i in 0..n {
            p.push(D::from(self.anchors[i]));
            p.push(q[1 + i]);
        }
        let (first, last) = (end(0), end(n - 1));
        let dir = [
            (last[0] - first[0]) * (0.5 / l),
            (last[1] - first[1]) * (0.5 / l),
        ];
        let centre = [first[0] + dir[0] * l, first[1] + dir[1] * l];
        p.extend_from_slice(&centre);
        p.extend_from_slice(&dir);
        p.push(centre[0] + dir[0] * q[0]);
        p.push(centre[1] + dir[1] * q[0]);
        if self.ball == Ball::Rolling {
            p.push(q[0]);
            p.push(D::from(0.0));
        }
        c.clear();
        if !self.slips.open_chain {
            let (dx, dz) = (last[0] - first[0], last[1] - first[1]);
            c.push((dx * dx + dz * dz - 4.0 * l * l) * (0.25 / l));
        }
        for i in 1..n - 1 {
            let e = end(i);
            c.push(e[0] - centre[0] - dir[0] * self.anchors[i]);
            c.push(e[1] - centre[1] - dir[1] * self.anchors[i]);
        }
    }

    /// Point coordinates `[p_1x, p_1z, ..]` (drones, beam centre, beam direction, ball, and
    /// the rolling pseudo-point) and constraint values at `q`.
    pub fn positions(&self, q: &[Real]) -> (DVector<Real>, DVector<Real>) {
        let (mut p, mut c) = (Vec::new(), Vec::new());
        self.evaluate(q, &mut p, &mut c);
        (DVector::from_vec(p), DVector::from_vec(c))
    }

    /// Jacobians of the point coordinates and of the constraints at `q` (automatic
    /// differentiation).
    pub fn jacobians(&self, q: &[Real]) -> (DMatrix<Real>, DMatrix<Real>) {
        let kin = self.kinematics(q);
        (kin.j, kin.g)
    }

    /// Values and Jacobians (one dual-number evaluation per coordinate).
    fn kinematics(&self, q: &[Real]) -> Kinematics {
        let nq = q.len();
        let (mut pd, mut cd) = (Vec::new(), Vec::new());
        let mut qd: Vec<Dual64> = q.iter().map(|&v| Dual64::from(v)).collect();
        let (mut p, mut c) = (DVector::zeros(0), DVector::zeros(0));
        let (mut j, mut g) = (DMatrix::zeros(0, 0), DMatrix::zeros(0, 0));
        for col in 0..nq {
            qd[col].eps = 1.0;
            self.evaluate(&qd, &mut pd, &mut cd);
            qd[col].eps = 0.0;
            if col == 0 {
                p = DVector::from_iterator(pd.len(), pd.iter().map(|d| d.re));
                c = DVector::from_iterator(cd.len(), cd.iter().map(|d| d.re));
                j = DMatrix::zeros(pd.len(), nq);
                g = DMatrix::zeros(cd.len(), nq);
            }
            for (r, d) in pd.iter().enumerate() {
                j[(r, col)] = d.eps;
            }
            for (r, d) in cd.iter().enumerate() {
                g[(r, col)] = d.eps;
            }
        }
        Kinematics { p, j, c, g }
    }

    /// Second directional derivatives `u . d^2/dq^2 . v` of every point coordinate and
    /// constraint (one hyper-dual evaluation).
    pub fn second_derivatives(
        &self,
        q: &[Real],
        u: &[Real],
        v: &[Real],
    ) -> (DVector<Real>, DVector<Real>) {
        let qh: Vec<HyperDual64> = (0..q.len())
            .map(|i| HyperDual64::new(q[i], u[i], v[i], 0.0))
            .collect();
        let (mut p, mut c) = (Vec::new(), Vec::new());
        self.evaluate(&qh, &mut p, &mut c);
        (
            DVector::from_iterator(p.len(), p.iter().map(|d| d.eps1eps2)),
            DVector::from_iterator(c.len(), c.iter().map(|d| d.eps1eps2)),
        )
    }

    /// Mass matrix `M = sum_k w_k J_k' J_k`.
    fn mass(&self, j: &DMatrix<Real>) -> DMatrix<Real> {
        let nq = j.ncols();
        let mut m = DMatrix::zeros(nq, nq);
        for (k, pt) in self.points.iter().enumerate() {
            let jk = j.rows(2 * k, 2);
            m += jk.transpose() * jk * pt.kinetic;
        }
        m
    }

    /// Generalized force of gravity and lifts `hover + u`, `-dV/dq + sum f_i dz_i/dq`.
    fn static_force(&self, j: &DMatrix<Real>, u: &[Real]) -> DVector<Real> {
        let g = self.params.gravity;
        let mut f = DVector::zeros(j.ncols());
        for (k, pt) in self.points.iter().enumerate() {
            if pt.gravity != 0.0 {
                f -= j.row(2 * k + 1).transpose() * (pt.gravity * g);
            }
        }
        for i in 0..self.layout.n_drones {
            f[1 + i] += self.hover[i] + u[i];
        }
        f
    }

    /// Splits a state `[q', q]` into `(q, q')`.
    fn split<'a>(&self, x: &'a [Real]) -> (&'a [Real], &'a [Real]) {
        let nq = self.n_coordinates();
        (&x[nq..], &x[..nq])
    }

    /// Generalized accelerations `q''` and constraint multipliers at state `x = [q', q]`
    /// with lifts `hover + u`.
    pub fn accelerations(
        &self,
        x: &[Real],
        u: &[Real],
    ) -> Result<(DVector<Real>, DVector<Real>), MultibodyError> {
        let (q, v) = self.split(x);
        let nq = q.len();
        let kin = self.kinematics(q);
        let m = self.mass(&kin.j);
        let (conv, conv_c) = self.second_derivatives(q, v, v);
        let mut rhs = self.static_force(&kin.j, u);
        for (k, pt) in self.points.iter().enumerate() {
            rhs -= kin.j.rows(2 * k, 2).transpose() * conv.rows(2 * k, 2) * pt.kinetic;
        }
        let mu = self.params.damping;
        if mu != 0.0 {
            let mut pv = DVector::zeros(nq);
            let n = self.layout.n_drones;
            pv.rows_mut(1 + n, n)
                .copy_from(&DVector::from_column_slice(&v[1 + n..]));
            rhs -= &m * pv * mu;
        }
        let nc = kin.c.len();
        let singular = || MultibodyError::Singular(q.to_vec());
        if nc == 0 {
            let a = m.cholesky().ok_or_else(singular)?.solve(&rhs);
            return Ok((a, DVector::zeros(0)));
        }
        // [[M, -G'], [G, 0]] [q''; lambda] = [rhs; -q' C'' q']. M alone may be singular (a
        // middle cable's angle carries no mass); the system is regular unless constraints
        // are redundant (three or more parallel cables), where q'' is still unique and the
        // minimum-norm least-squares solution gives it.
        let mut kkt = DMatrix::zeros(nq + nc, nq + nc);
        kkt.view_mut((0, 0), (nq, nq)).copy_from(&m);
        kkt.view_mut((0, nq), (nq, nc))
            .copy_from(&(-kin.g.transpose()));
        kkt.view_mut((nq, 0), (nc, nq)).copy_from(&kin.g);
        let mut b = DVector::zeros(nq + nc);
        b.rows_mut(0, nq).copy_from(&rhs);
        b.rows_mut(nq, nc).copy_from(&(-conv_c));
        let sol = kkt
            .clone()
            .lu()
            .solve(&b)
            .filter(|y| {
                y.iter().all(|v| v.is_finite())
                    && (&kkt * y - &b).amax() <= 1e-9 * b.amax().max(1.0)
            })
            .or_else(|| least_squares(&kkt, &b))
            .ok_or_else(singular)?;
        Ok((sol.rows(0, nq).into_owned(), sol.rows(nq, nc).into_owned()))
    }

    /// The state derivative `[q''; q']`.
    pub fn derivative(
        &self,
        x: &[Real],
        u: &[Real],
        dx: &mut [Real],
    ) -> Result<(), MultibodyError> {
        let nq = self.n_coordinates();
        let (a, _) = self.accelerations(x, u)?;
        dx[..nq].copy_from_slice(a.as_slice());
        dx[nq..].copy_from_slice(&x[..nq]);
        Ok(())
    }

    /// Largest constraint residual `|C(q)|` (m) and velocity residual `|G q'|` (m/s).
    pub fn constraint_residual(&self, x: &[Real]) -> (Real, Real) {
        let (q, v) = self.split(x);
        let kin = self.kinematics(q);
        let gv = &kin.g * DVector::from_column_slice(v);
        (kin.c.amax(), gv.amax())
    }

    /// Total mechanical energy with constant lifts `hover + u`, their work counted as a
    /// potential: `T + V - sum_i f_i z_i`.
    pub fn energy(&self, x: &[Real], u: &[Real]) -> Real {
        let (q, v) = self.split(x);
        let kin = self.kinematics(q);
        let vel = &kin.j * DVector::from_column_slice(v);
        let g = self.params.gravity;
        let mut e = 0.0;
        for (k, pt) in self.points.iter().enumerate() {
            e += 0.5 * pt.kinetic * (vel[2 * k].powi(2) + vel[2 * k + 1].powi(2));
            e += pt.gravity * g * kin.p[2 * k + 1];
        }
        for i in 0..self.layout.n_drones {
            e -= (self.hover[i] + u[i]) * q[1 + i];
        }
        e
    }

    /// Indices of the cable angles among the coordinates.
    fn angles(&self) -> std::ops::Range<usize> {
        let n = self.layout.n_drones;
        1 + n..1 + 2 * n
    }

    /// Projects `x` onto the mechanism: the cable angles move (least squares) until
    /// `C(q) = 0`, then the rates take the closest consistent value (`G q' = 0`). Where the
    /// angles alone cannot close the chain to first order (three or more drones with
    /// vertical cables: the drone altitudes are then coupled), the altitudes move too. A no-op without constraints. Returns the largest change.
    pub fn project(&self, x: &mut [Real]) -> Result<Real, MultibodyError> {
        if self.n_constraints() == 0 {
            return Ok(0.0);
        }
        let nq = self.n_coordinates();
        let before = x.to_vec();
        let angles = self.angles();
        let n = self.layout.n_drones;
        for _ in 0..50 {
            let kin = self.kinematics(&x[nq..]);
            if kin.c.amax() <= 1e-14 {
                break;
            }
            // Least-norm step over the movable coordinates: the angles, or the angles and
            // the altitudes where the angles' constraint Jacobian is (nearly) rank deficient.
            let ga = kin.g.columns(angles.start, angles.len()).into_owned();
            let sv = ga.singular_values();
            let well_posed = sv.len() == kin.c.len() && sv.min() > 1e-6 * sv.max().max(1.0);
            let cols = if well_posed {
                angles.clone()
            } else {
                1..1 + 2 * n
            };
            let gm = kin.g.columns(cols.start, cols.len()).into_owned();
            let step = least_squares(&(&gm * gm.transpose()), &kin.c)
                .map(|y| gm.transpose() * y)
                .ok_or_else(|| {
                    MultibodyError::Inconsistent("the cables cannot close the chain here".into())
                })?;
            for (a, s) in cols.zip(step.iter()) {
                x[nq + a] -= s;
            }
        }
        let kin = self.kinematics(&x[nq..]);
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

    /// A consistent start at rest: the ball and the drone altitudes of `x` kept, every rate
    /// zero, the cable angles those of the hanging load (least potential energy on
    /// `C(q) = 0`, found by Newton's method on the first-order conditions; the reduced
    /// Hessian is checked positive definite).
    pub fn hanging_start(&self, x: &[Real]) -> Result<Vec<Real>, MultibodyError> {
        let nq = self.n_coordinates();
        let mut s = x.to_vec();
        s[..nq].fill(0.0);
        if self.n_constraints() == 0 {
            // Nothing ties the angles: the load hangs with the cables vertical.
            for a in self.angles() {
                s[nq + a] = 0.0;
            }
            return Ok(s);
        }
        self.project(&mut s)?;
        let angles: Vec<usize> = self.angles().collect();
        let na = angles.len();
        let zero_u = vec![0.0; self.layout.n_drones];
        let mut nu = DVector::<Real>::zeros(self.n_constraints());
        for _ in 0..50 {
            let q = s[nq..].to_vec();
            let kin = self.kinematics(&q);
            // Gradient of V over the angles (lifts do no work on them) and of C.
            let grad_v = -self.static_force(&kin.j, &zero_u);
            let ga = DMatrix::from_fn(kin.g.nrows(), na, |r, c| kin.g[(r, angles[c])]);
            let h = self.potential_hessian(&q, &angles, &nu);
            let ga_t = ga.transpose();
            let residual_grad: DVector<Real> =
                DVector::from_fn(na, |a, _| grad_v[angles[a]]) + &ga_t * &nu;
            let nc = nu.len();
            let mut kkt = DMatrix::zeros(na + nc, na + nc);
            kkt.view_mut((0, 0), (na, na)).copy_from(&h);
            kkt.view_mut((0, na), (na, nc)).copy_from(&ga_t);
            kkt.view_mut((na, 0), (nc, na)).copy_from(&ga);
            let mut b = DVector::zeros(na + nc);
            b.rows_mut(0, na).copy_from(&(-&residual_grad));
            b.rows_mut(na, nc).copy_from(&(-&kin.c));
            let step = least_squares(&kkt, &b).ok_or_else(|| {
                MultibodyError::Inconsistent(
                    "no hanging configuration (singular conditions)".into(),
                )
            })?;
            for a in 0..na {
                s[nq + angles[a]] += step[a];
            }
            nu += step.rows(na, nc);
            if step.amax() <= 1e-13 && residual_grad.amax() <= 1e-9 {
                // A minimum: the Hessian is positive definite on the constraints' null space.
                let basis = null_space(&ga);
                let reduced = basis.transpose() * &h * &basis;
                if reduced.nrows() > 0 && reduced.cholesky().is_none() {
                    return Err(MultibodyError::Inconsistent(
                        "the stationary configuration is not a minimum of the potential".into(),
                    ));
                }
                self.project(&mut s)?;
                return Ok(s);
            }
        }
        Err(MultibodyError::Inconsistent(
            "Newton's method for the hanging configuration did not converge".into(),
        ))
    }

    /// Hessian of `V + mu' C` over the coordinates `coords` at `q` (hyper-dual numbers seeded
    /// along each pair of coordinates).
    fn potential_hessian(&self, q: &[Real], coords: &[usize], mu: &DVector<Real>) -> DMatrix<Real> {
        let (nq, na) = (q.len(), coords.len());
        let mut h = DMatrix::zeros(na, na);
        let (mut e, mut f) = (vec![0.0; nq], vec![0.0; nq]);
        for a in 0..na {
            for b in 0..=a {
                e.fill(0.0);
                f.fill(0.0);
                e[coords[a]] = 1.0;
                f[coords[b]] = 1.0;
                let (pp, cc) = self.second_derivatives(q, &e, &f);
                let gravity: Real = self
                    .points
                    .iter()
                    .enumerate()
                    .map(|(k, pt)| pt.gravity * self.params.gravity * pp[2 * k + 1])
                    .sum();
                let v = gravity + mu.dot(&cc);
                h[(a, b)] = v;
                h[(b, a)] = v;
            }
        }
        h
    }

    /// Linear model at rest (`x = 0`, cables vertical, drones level), inputs the lift
    /// deviations. Every derivative is exact: at rest the convective terms vanish to second
    /// order and the static force is zero, so `M(q0) dq'' = -K dq - mu M P dq' + B du +
    /// G' dlambda` with `K` the Hessian of `V - lambda0' C` from hyper-dual numbers.
    pub fn linearize(&self) -> Result<Linearization, MultibodyError> {
        let nq = self.n_coordinates();
        let n = self.layout.n_drones;
        let q0 = vec![0.0; nq];
        let kin = self.kinematics(&q0);
        let m = self.mass(&kin.j);
        let zero_u = vec![0.0; n];
        let force = self.static_force(&kin.j, &zero_u);
        // Static multipliers: force + G' lambda0 = 0 (least squares; zero for these layouts).
        let gt = kin.g.transpose();
        let lambda0 = if kin.c.is_empty() {
            DVector::zeros(0)
        } else {
            least_squares(&(&kin.g * &gt), &(-(&kin.g * &force)))
                .ok_or_else(|| MultibodyError::Singular(q0.clone()))?
        };
        let imbalance = &force + &gt * &lambda0;
        if imbalance.amax() > 1e-9 * force.amax().max(1.0) {
            return Err(MultibodyError::Inconsistent(format!(
                "the rest configuration is not an equilibrium (residual force {:.3e})",
                imbalance.amax()
            )));
        }
        let all: Vec<usize> = (0..nq).collect();
        let k = self.potential_hessian(&q0, &all, &(-&lambda0));
        let mut bq = DMatrix::zeros(nq, n);
        for i in 0..n {
            bq[(1 + i, i)] = 1.0;
        }
        let mut p = DMatrix::zeros(nq, nq);
        for a in self.angles() {
            p[(a, a)] = 1.0;
        }
        let basis = if kin.c.is_empty() {
            DMatrix::identity(nq, nq)
        } else {
            null_space(&kin.g)
        };
        let mr = basis.transpose() * &m * &basis;
        let mr_chol = mr
            .cholesky()
            .ok_or_else(|| MultibodyError::Singular(q0.clone()))?;
        let aq = -mr_chol.solve(&(basis.transpose() * &k * &basis));
        let av = -mr_chol.solve(&(basis.transpose() * &m * &p * &basis)) * self.params.damping;
        let bu = mr_chol.solve(&(basis.transpose() * &bq));
        let minimal = second_order(&av, &aq, &bu);
        // The study's coordinates: q = N xi on the allowed motions, decay elsewhere.
        let perp = DMatrix::identity(nq, nq) - &basis * basis.transpose();
        let w = CONSTRAINT_DECAY;
        let full = second_order(
            &(&basis * &av * basis.transpose() - &perp * (2.0 * w)),
            &(&basis * &aq * basis.transpose() - &perp * (w * w)),
            &(&basis * &bu),
        );
        Ok(Linearization {
            minimal: ContinuousSs::new(minimal.0, minimal.1)
                .map_err(|_| MultibodyError::Singular(q0.clone()))?,
            basis,
            full: ContinuousSs::new(full.0, full.1).map_err(|_| MultibodyError::Singular(q0))?,
        })
    }
}

/// The minimum-norm least-squares solution of `a y = b` (singular values below `1e-12` of
/// the largest count as zero).
fn least_squares(a: &DMatrix<Real>, b: &DVector<Real>) -> Option<DVector<Real>> {
    let svd = a.clone().svd(true, true);
    let eps = 1e-12 * svd.singular_values.max();
    svd.solve(b, eps)
        .ok()
        .filter(|y| y.iter().all(|v| v.is_finite()))
}

/// `[v'; q'] = [[Av, Aq], [I, 0]] [v; q] + [[B], [0]] u` as `(A, B)`.
fn second_order(
    av: &DMatrix<Real>,
    aq: &DMatrix<Real>,
    bu: &DMatrix<Real>,
) -> (DMatrix<Real>, DMatrix<Real>) {
    let n = av.nrows();
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    a.view_mut((0, 0), (n, n)).copy_from(av);
    a.view_mut((0, n), (n, n)).copy_from(aq);
    a.view_mut((n, 0), (n, n)).fill_with_identity();
    let mut b = DMatrix::zeros(2 * n, bu.ncols());
    b.view_mut((0, 0), (n, bu.ncols())).copy_from(bu);
    (a, b)
}

/// Orthonormal basis of the null space of `g`: the column space of `g'` (its left
/// singular vectors above `1e-10` of the largest singular value: redundant rows count once)
/// completed to an orthonormal basis by Gram-Schmidt on the identity.
fn null_space(g: &DMatrix<Real>) -> DMatrix<Real> {
    let n = g.ncols();
    let svd = g.transpose().svd(true, false);
    let largest = svd.singular_values.max();
    let rank = svd
        .singular_values
        .iter()
        .filter(|&&s| s > 1e-10 * largest)
        .count();
    let u = svd.u.expect("requested U");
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
    DMatrix::from_columns(&out)
}
