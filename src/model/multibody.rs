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
//! selects the angle rates), which linearizes to exactly the study's `phi'' += -mu phi'`,
//! and, with [`Multibody::with_drag`], the aerodynamic drag on every body from its velocity
//! relative to the wind ([`crate::air::drag`]), as point forces through the Jacobians.
//!
//! The engine (Jacobians, convective terms, multipliers, projection, hanging start,
//! linearization at any point) is the general one of [`super::mechanism`]: `Multibody`
//! implements [`Mechanism`] and keeps the study's own linearization at rest.
//!
//! Holonomic constraints `C(q) = 0` enter through Lagrange multipliers at acceleration
//! level, `G q'' = -q' . d^2 C / dq^2 . q'`, and the state is projected back onto `C = 0`,
//! `G q' = 0` after every integrator step. The exact model closes the chain,
//! `(|e_n - e_1|^2 - 4L^2) / 4L = 0`; the study's model leaves that closure out. Drones
//! between the two ends (more than two drones) hang their cables on the beam at their own
//! abscissa, two constraints each, in both variants.
//!
//! # Drones on a position loop
//!
//! By default every drone moves only vertically (a rigid rail). With
//! [`Multibody::with_position_loop`] each drone also has a horizontal offset `y_i` from its
//! abscissa, appended to the coordinates, `q = [x, z_1..z_n, phi_1..phi_n, y_1..y_n]`; the
//! drone is the point `(a_i + y_i, z_i)` and its cable hangs from there, and the drone's own
//! position loop holds it as a spring and damper, the generalized force
//! `Q_yi = -k_i y_i - c_i y_i'` ([`PositionLoop`]); drag acts on `y_i` through the
//! Jacobians as on every other coordinate, and the energy counts `1/2 k_i y_i^2`. The
//! state the model's methods take is `[q', q]` in that order; the plant and the simulator
//! carry it as the *extended* state `[x', z', phi', x, z, phi, y', y]` (the study's state,
//! then the offsets' rates and the offsets), converted by [`Multibody::to_extended`] and
//! [`Multibody::from_extended`], so that the controllers read the study's state as its
//! prefix. Without a loop both orders are the study's state and nothing changes.

use super::mechanism::{
    self, gravity_force, kinematics, least_squares, mass, null_space, potential_hessian, Mechanism,
    PointMass, Scalar, Workspace,
};
use super::{ParamError, Params, StateLayout};
use crate::air::{drag, TeamDrag};
use crate::lti::ContinuousSs;
use crate::Real;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// The drones' horizontal position loops (see the module documentation): drone `i` is held
/// at its abscissa by the force `-k_i y_i - c_i y_i'`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PositionLoop {
    /// Stiffness `k_i` of each drone's loop, N/m (finite and > 0).
    pub stiffness: Vec<Real>,
    /// Damping `c_i` of each drone's loop, N s/m (finite and >= 0).
    pub damping: Vec<Real>,
}

impl PositionLoop {
    /// The same stiffness and damping for each of `n` drones.
    pub fn uniform(n: usize, stiffness: Real, damping: Real) -> Self {
        PositionLoop {
            stiffness: vec![stiffness; n],
            damping: vec![damping; n],
        }
    }

    /// Checks the loop for `n` drones: one stiffness and one damping each, stiffness finite
    /// and `> 0`, damping finite and `>= 0`.
    pub fn validate(&self, n: usize) -> Result<(), ParamError> {
        for (field, v) in [("stiffness", &self.stiffness), ("damping", &self.damping)] {
            if v.len() != n {
                return Err(ParamError {
                    field: format!("position_loop.{field}"),
                    value: v.len() as Real,
                    allowed: format!("one value per drone ({n})"),
                });
            }
        }
        for (i, &k) in self.stiffness.iter().enumerate() {
            if !(k.is_finite() && k > 0.0) {
                return Err(ParamError {
                    field: format!("position_loop.stiffness[{i}]"),
                    value: k,
                    allowed: "finite and > 0, N/m".into(),
                });
            }
        }
        for (i, &c) in self.damping.iter().enumerate() {
            if !(c.is_finite() && c >= 0.0) {
                return Err(ParamError {
                    field: format!("position_loop.damping[{i}]"),
                    value: c,
                    allowed: "finite and >= 0, N s/m".into(),
                });
            }
        }
        Ok(())
    }
}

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

/// The two switches that turn the exact model into the study's ("paper") model, one per
/// physical slip of the study (DESIGN.md section 2), so that each slip's effect can be
/// measured alone: both off is the exact model, both on the study's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct PaperSwitches {
    /// The beam's kinetic energy taken with `rho = m_B / L`: twice its mass.
    pub double_beam_mass: bool,
    /// The beam-length closure `|e_n - e_1| = 2L` not enforced.
    pub open_chain: bool,
}

impl Variant {
    /// The switches of the variant: both on in the study's model, both off in the exact one.
    pub fn switches(self) -> PaperSwitches {
        let paper = self == Variant::Paper;
        PaperSwitches {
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

/// The model: its configuration is data (masses, lengths, number of drones).
#[derive(Debug, Clone, PartialEq)]
pub struct Multibody {
    params: Params,
    switches: PaperSwitches,
    ball: Ball,
    layout: StateLayout,
    /// Abscissa of drone `i` (and of its cable's attachment on the beam, at rest).
    anchors: Vec<Real>,
    inward: Vec<Real>,
    points: Vec<PointMass>,
    hover: Vec<Real>,
    /// Aerodynamic drag of the bodies, if any ([`Multibody::with_drag`]).
    drag: Option<TeamDrag>,
    /// The drones' horizontal position loops, if any ([`Multibody::with_position_loop`]).
    position_loop: Option<PositionLoop>,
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
        Self::with_switches(params, variant.switches(), ball)
    }

    /// Builds the model with any combination of the study's slips.
    pub fn with_switches(
        params: &Params,
        slips: PaperSwitches,
        ball: Ball,
    ) -> Result<Self, ParamError> {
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
        let mut points: Vec<PointMass> = params
            .m_drones
            .iter()
            .map(|&m| PointMass {
                kinetic: m,
                gravity: m,
            })
            .collect();
        let (mb, m_beam) = (params.m_ball, params.m_beam);
        points.push(PointMass {
            kinetic: f * m_beam,
            gravity: m_beam,
        });
        points.push(PointMass {
            kinetic: f * m_beam * l * l / 3.0,
            gravity: 0.0,
        });
        points.push(PointMass {
            kinetic: mb,
            gravity: mb,
        });
        if ball == Ball::Rolling {
            points.push(PointMass {
                kinetic: 0.4 * mb,
                gravity: 0.0,
            });
        }
        Ok(Multibody {
            hover: (0..n).map(|i| params.hover_lift(i)).collect(),
            params: params.clone(),
            switches: slips,
            ball,
            layout: StateLayout::new(n),
            anchors,
            inward,
            points,
            drag: None,
            position_loop: None,
        })
    }

    /// The model with each drone free to move horizontally, held by its position loop
    /// (see the module documentation): `n` coordinates `y_i` more, after the angles.
    pub fn with_position_loop(mut self, pl: PositionLoop) -> Result<Self, ParamError> {
        pl.validate(self.layout.n_drones)?;
        self.position_loop = Some(pl);
        Ok(self)
    }

    /// The position loops, if any.
    pub fn position_loop(&self) -> Option<&PositionLoop> {
        self.position_loop.as_ref()
    }

    /// Indices of the horizontal offsets `y_i` among the coordinates (empty on a rigid rail).
    pub fn offsets(&self) -> std::ops::Range<usize> {
        let n = self.layout.n_drones;
        match self.position_loop {
            Some(_) => 1 + 2 * n..1 + 3 * n,
            None => 0..0,
        }
    }

    /// Number of states beyond the study's, `2 n` with a position loop (else 0).
    pub fn n_extra_states(&self) -> usize {
        2 * self.offsets().len()
    }

    /// The model's state `[q', q]` from the extended state `e = [x', z', phi', x, z, phi,
    /// y', y]` (see the module documentation); a copy without a position loop.
    ///
    /// # Panics
    /// If `e` or `out` is not `2 n_coordinates()` long (a programming error).
    pub fn from_extended(&self, e: &[Real], out: &mut [Real]) {
        let s = self.layout.n_positions();
        let m = self.offsets().len();
        out[..s].copy_from_slice(&e[..s]);
        out[s..s + m].copy_from_slice(&e[2 * s..2 * s + m]);
        out[s + m..2 * s + m].copy_from_slice(&e[s..2 * s]);
        out[2 * s + m..].copy_from_slice(&e[2 * s + m..]);
    }

    /// The extended state from the model's state `[q', q]` (inverse of
    /// [`Multibody::from_extended`]).
    ///
    /// # Panics
    /// If `x` or `out` is not `2 n_coordinates()` long (a programming error).
    pub fn to_extended(&self, x: &[Real], out: &mut [Real]) {
        let s = self.layout.n_positions();
        let m = self.offsets().len();
        out[..s].copy_from_slice(&x[..s]);
        out[2 * s..2 * s + m].copy_from_slice(&x[s..s + m]);
        out[s..2 * s].copy_from_slice(&x[s + m..2 * s + m]);
        out[2 * s + m..].copy_from_slice(&x[2 * s + m..]);
    }

    /// The model with aerodynamic drag on its bodies ([`crate::air::drag`]): the wind comes
    /// in the input vector after the lifts, `u = [F_1, .., F_n, w_x, w_z]` (without it, still
    /// air). Drag that is zero on every body leaves the model as it was.
    pub fn with_drag(mut self, drag: TeamDrag) -> Self {
        self.drag = drag.is_active().then_some(drag);
        self
    }

    /// The drag of the bodies, if any.
    pub fn drag(&self) -> Option<&TeamDrag> {
        self.drag.as_ref()
    }

    /// The wind `(w_x, w_z)` carried by an input vector `[F_1, .., F_n, w_x, w_z]` (zero if it
    /// carries none).
    fn wind<D: Scalar>(&self, u: &[D]) -> [D; 2] {
        let n = self.layout.n_drones;
        if u.len() >= n + 2 {
            [u[n], u[n + 1]]
        } else {
            [D::zero(), D::zero()]
        }
    }

    /// Tension of every cable, N, at state `x` with input `u` (the lifts, optionally followed
    /// by the wind `w_x, w_z`), in a workspace from [`Multibody::workspace`]; with a
    /// position loop `x` is the *extended* state the plant carries
    /// ([`Multibody::to_extended`]). From drone `i`'s
    /// equation of motion along its rail, `m_di z_i'' = f_i - m_di g + D_zi - T_i cos phi_i`
    /// (`f_i` its lift, `D_zi` the vertical drag on it, the cable pulling it toward the
    /// cable's end), so `T_i = (f_i + D_zi - m_di (g + z_i'')) / cos phi_i`. A negative
    /// tension is a cable that would have to push: the rigid-cable model is not valid there.
    ///
    /// # Panics
    /// If `x` is not `2 n_coordinates()` long, `u` shorter than one per drone, `out` not one
    /// per drone, or `ws` not from this model (a programming error).
    pub fn cable_tensions_in(
        &self,
        x: &[Real],
        u: &[Real],
        ws: &mut Workspace<Real>,
        out: &mut [Real],
    ) -> Result<(), MultibodyError> {
        let mut state = std::mem::take(&mut ws.state);
        let x = if self.position_loop.is_some() {
            self.from_extended(x, &mut state);
            &state[..]
        } else {
            x
        };
        let result = mechanism::accelerations_into(self, x, u, ws);
        let n = self.layout.n_drones;
        let nq = self.n_coordinates();
        let g = self.params.gravity;
        let w = self.wind(u);
        let acc = ws.accelerations();
        let horizontal = self.offsets().start;
        for i in 0..n {
            if result.is_err() {
                break;
            }
            let m = self.params.m_drones[i];
            let dz = match &self.drag {
                Some(d) if self.position_loop.is_some() => {
                    let k = 0.5 * d.rho * d.drone.drag_area();
                    drag::quadratic(k, [x[horizontal + i] - w[0], x[1 + i] - w[1]])[1]
                }
                Some(d) => {
                    let k = 0.5 * d.rho * d.drone.drag_area();
                    drag::quadratic(k, [-w[0], x[1 + i] - w[1]])[1]
                }
                None => 0.0,
            };
            let phi = x[nq + 1 + n + i];
            out[i] = (self.hover[i] + u[i] + dz - m * (g + acc[1 + i])) / phi.cos();
        }
        ws.state = state;
        result
    }

    /// The switches this model was built with.
    pub fn switches(&self) -> PaperSwitches {
        self.switches
    }

    /// The state layout.
    pub fn layout(&self) -> StateLayout {
        self.layout
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Number of generalized coordinates (`1 + 2n`, and `n` more with a position loop).
    pub fn n_coordinates(&self) -> usize {
        self.layout.n_positions() + self.offsets().len()
    }

    /// Number of holonomic constraints.
    pub fn n_constraints(&self) -> usize {
        usize::from(!self.switches.open_chain) + 2 * (self.layout.n_drones - 2)
    }

    /// Lift of each drone at hover (the inputs are deviations from these), N.
    pub fn hover_lifts(&self) -> &[Real] {
        &self.hover
    }

    /// Point coordinates `[p_1x, p_1z, ..]` (drones, beam centre, beam direction, ball, and
    /// the rolling pseudo-point) and constraint values at `q`.
    pub fn positions(&self, q: &[Real]) -> (DVector<Real>, DVector<Real>) {
        let mut p = vec![0.0; 2 * self.points.len()];
        let mut c = vec![0.0; self.n_constraints()];
        self.evaluate(q, &mut p, &mut c);
        (DVector::from_vec(p), DVector::from_vec(c))
    }

    /// Jacobians of the point coordinates and of the constraints at `q` (automatic
    /// differentiation).
    pub fn jacobians(&self, q: &[Real]) -> (DMatrix<Real>, DMatrix<Real>) {
        let kin = kinematics(self, q);
        (kin.j, kin.g)
    }

    /// Second directional derivatives `u . d^2/dq^2 . v` of every point coordinate and
    /// constraint (one hyper-dual evaluation).
    pub fn second_derivatives(
        &self,
        q: &[Real],
        u: &[Real],
        v: &[Real],
    ) -> (DVector<Real>, DVector<Real>) {
        mechanism::second_derivatives(self, q, u, v)
    }

    /// Generalized force of gravity and lifts `hover + u`, `-dV/dq + sum f_i dz_i/dq`.
    fn static_force(&self, j: &DMatrix<Real>, u: &[Real]) -> DVector<Real> {
        let mut f = gravity_force(self, j);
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

    /// A workspace for [`Multibody::derivative_in`] (allocated once per plant).
    pub fn workspace(&self) -> Workspace<Real> {
        Workspace::new(self)
    }

    /// Generalized accelerations `q''` and constraint multipliers at state `x = [q', q]`
    /// with lifts `hover + u`: `[[M, -G'], [G, 0]] [q''; lambda] = [Q; -q' C'' q']` by
    /// elimination; where it is singular but consistent (redundant constraints: three or
    /// more parallel cables; `M` alone is singular whenever a middle cable's angle carries no
    /// mass) the minimum-norm least-squares solution, which still gives the unique `q''`.
    /// A singular, inconsistent system is [`MultibodyError::Singular`].
    ///
    /// # Panics
    /// If `x` is not `2 n_coordinates()` long or `u` not one per drone (a programming error).
    pub fn accelerations(
        &self,
        x: &[Real],
        u: &[Real],
    ) -> Result<(DVector<Real>, DVector<Real>), MultibodyError> {
        let mut ws = self.workspace();
        mechanism::accelerations_into(self, x, u, &mut ws)?;
        Ok((
            DVector::from_column_slice(ws.accelerations()),
            DVector::from_column_slice(ws.multipliers()),
        ))
    }

    /// The state derivative `[q''; q']` (allocates a workspace; see
    /// [`Multibody::derivative_in`]).
    ///
    /// # Panics
    /// If `x` or `dx` is not `2 n_coordinates()` long or `u` not one per drone (a
    /// programming error).
    pub fn derivative(
        &self,
        x: &[Real],
        u: &[Real],
        dx: &mut [Real],
    ) -> Result<(), MultibodyError> {
        let mut ws = self.workspace();
        self.derivative_in(x, u, dx, &mut ws)
    }

    /// The state derivative `[q''; q']` in a workspace from [`Multibody::workspace`]: no
    /// allocation.
    ///
    /// # Panics
    /// If `x` or `dx` is not `2 n_coordinates()` long, `u` not one per drone, or `ws` not
    /// from this model (a programming error).
    pub fn derivative_in(
        &self,
        x: &[Real],
        u: &[Real],
        dx: &mut [Real],
        ws: &mut Workspace<Real>,
    ) -> Result<(), MultibodyError> {
        mechanism::derivative_into(self, x, u, dx, ws)
    }

    /// Linear model at any operating point `(x0, u0)` in the study's coordinates: the exact
    /// Jacobians `A = df/dx`, `B = df/du` of the right-hand side the plant integrates (dual
    /// numbers), outputs the whole state (`C = I`, `D = 0`).
    pub fn linearize_at(&self, x0: &[Real], u0: &[Real]) -> Result<ContinuousSs, MultibodyError> {
        mechanism::linearize_at(self, x0, u0)
    }

    /// Largest constraint residual `|C(q)|` (m) and velocity residual `|G q'|` (m/s).
    ///
    /// # Panics
    /// If `x` is not `2 n_coordinates()` long (a programming error).
    pub fn constraint_residual(&self, x: &[Real]) -> (Real, Real) {
        let (q, v) = self.split(x);
        let kin = kinematics(self, q);
        let gv = &kin.g * DVector::from_column_slice(v);
        (kin.c.amax(), gv.amax())
    }

    /// Total mechanical energy with constant lifts `hover + u`, their work counted as a
    /// potential: `T + V - sum_i f_i z_i` (and `+ sum_i 1/2 k_i y_i^2` with a position loop).
    ///
    /// # Panics
    /// If `x` is not `2 n_coordinates()` long or `u` not one per drone (a programming error).
    pub fn energy(&self, x: &[Real], u: &[Real]) -> Real {
        let (q, v) = self.split(x);
        let kin = kinematics(self, q);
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
        if let Some(pl) = &self.position_loop {
            for (k, a) in pl.stiffness.iter().zip(self.offsets()) {
                e += 0.5 * k * q[a] * q[a];
            }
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
    /// vertical cables: the drone altitudes are then coupled), the altitudes move too. A
    /// no-op without constraints. Returns the largest change.
    ///
    /// # Panics
    /// If `x` is not `2 n_coordinates()` long (a programming error).
    pub fn project(&self, x: &mut [Real]) -> Result<Real, MultibodyError> {
        mechanism::project(self, x)
    }

    /// A consistent start at rest: the ball and the drone altitudes of `x` kept, every rate
    /// zero, the cable angles those of the hanging load (least potential energy on
    /// `C(q) = 0`, found by Newton's method on the first-order conditions; the reduced
    /// Hessian is checked positive definite).
    pub fn hanging_start(&self, x: &[Real]) -> Result<Vec<Real>, MultibodyError> {
        if self.n_constraints() == 0 {
            // Nothing ties the angles: the load hangs with the cables vertical.
            let nq = self.n_coordinates();
            let mut s = x.to_vec();
            s[..nq].fill(0.0);
            for a in self.angles() {
                s[nq + a] = 0.0;
            }
            return Ok(s);
        }
        mechanism::hanging_start(self, x)
    }

    /// Linear model at rest (`x = 0`, cables vertical, drones level), inputs the lift
    /// deviations. Every derivative is exact: at rest the convective terms vanish to second
    /// order and the static force is zero, so `M(q0) dq'' = -K dq - mu M P dq' + B du +
    /// G' dlambda` with `K` the Hessian of `V - lambda0' C` from hyper-dual numbers (plus
    /// the loops' `k_i` and `c_i` on the offsets, with a position loop).
    /// Any other operating point: [`Multibody::linearize_at`].
    ///
    /// ```
    /// use colift::model::{paper_linear, Ball, Multibody, Params, Variant};
    ///
    /// let p = Params::study();
    /// // The study's variant at rest is the study's linear model.
    /// let lin = Multibody::new(&p, Variant::Paper, Ball::Sliding).unwrap().linearize().unwrap();
    /// let paper = paper_linear(&p).unwrap();
    /// assert!((&lin.full.a - &paper.a).amax() < 1e-9 * paper.a.amax());
    /// assert!((&lin.full.b - &paper.b).amax() < 1e-9 * paper.b.amax());
    /// // The exact variant closes the chain: two degrees of freedom fewer, 8 minimal states.
    /// let exact = Multibody::new(&p, Variant::Exact, Ball::Sliding).unwrap().linearize().unwrap();
    /// assert_eq!((exact.minimal.n_states(), exact.full.n_states()), (8, 10));
    /// ```
    pub fn linearize(&self) -> Result<Linearization, MultibodyError> {
        let nq = self.n_coordinates();
        let n = self.layout.n_drones;
        let q0 = vec![0.0; nq];
        let kin = kinematics(self, &q0);
        let m = mass(self, &kin.j);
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
        let mut k = potential_hessian(self, &q0, &all, &(-&lambda0));
        let mut loop_damping = DMatrix::zeros(nq, nq);
        if let Some(pl) = &self.position_loop {
            for (i, a) in self.offsets().enumerate() {
                k[(a, a)] += pl.stiffness[i];
                loop_damping[(a, a)] = pl.damping[i];
            }
        }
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
            null_space(&kin.g).ok_or_else(|| MultibodyError::Singular(q0.clone()))?
        };
        let mr = basis.transpose() * &m * &basis;
        let mr_chol = mr
            .cholesky()
            .ok_or_else(|| MultibodyError::Singular(q0.clone()))?;
        let aq = -mr_chol.solve(&(basis.transpose() * &k * &basis));
        let mut av = -mr_chol.solve(&(basis.transpose() * &m * &p * &basis)) * self.params.damping;
        if self.position_loop.is_some() {
            av -= mr_chol.solve(&(basis.transpose() * &loop_damping * &basis));
        }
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

impl Mechanism for Multibody {
    fn n_coordinates(&self) -> usize {
        Multibody::n_coordinates(self)
    }

    fn n_inputs(&self) -> usize {
        self.layout.n_inputs()
    }

    fn n_constraints(&self) -> usize {
        Multibody::n_constraints(self)
    }

    fn points(&self) -> &[PointMass] {
        &self.points
    }

    fn gravity(&self) -> Real {
        self.params.gravity
    }

    fn evaluate<D: Scalar>(&self, q: &[D], p: &mut [D], c: &mut [D]) {
        let n = self.layout.n_drones;
        let (l, h) = (self.params.half_length, self.params.cable);
        let horizontal = self.offsets().start;
        let on_loop = self.position_loop.is_some();
        let end = |i: usize| {
            let phi = q[1 + n + i];
            let x = if on_loop {
                phi.sin() * (self.inward[i] * h) + q[horizontal + i] + self.anchors[i]
            } else {
                phi.sin() * (self.inward[i] * h) + self.anchors[i]
            };
            [x, q[1 + i] - phi.cos() * h]
        };
        for i in 0..n {
            p[2 * i] = if on_loop {
                q[horizontal + i] + self.anchors[i]
            } else {
                D::from(self.anchors[i])
            };
            p[2 * i + 1] = q[1 + i];
        }
        let (first, last) = (end(0), end(n - 1));
        let dir = [
            (last[0] - first[0]) * (0.5 / l),
            (last[1] - first[1]) * (0.5 / l),
        ];
        let centre = [first[0] + dir[0] * l, first[1] + dir[1] * l];
        let k = 2 * n;
        p[k..k + 2].copy_from_slice(&centre);
        p[k + 2..k + 4].copy_from_slice(&dir);
        p[k + 4] = centre[0] + dir[0] * q[0];
        p[k + 5] = centre[1] + dir[1] * q[0];
        if self.ball == Ball::Rolling {
            p[k + 6] = q[0];
            p[k + 7] = D::from(0.0);
        }
        let mut r = 0;
        if !self.switches.open_chain {
            let (dx, dz) = (last[0] - first[0], last[1] - first[1]);
            c[0] = (dx * dx + dz * dz - 4.0 * l * l) * (0.25 / l);
            r = 1;
        }
        for i in 1..n - 1 {
            let e = end(i);
            c[r] = e[0] - centre[0] - dir[0] * self.anchors[i];
            c[r + 1] = e[1] - centre[1] - dir[1] * self.anchors[i];
            r += 2;
        }
    }

    /// Lifts `hover_i + u_i` on `z_i`, and the position loops' springs `-k_i y_i` on `y_i`.
    fn force<D: Scalar>(&self, q: &[D], u: &[D], force: &mut [D]) {
        for i in 0..self.layout.n_drones {
            force[1 + i] += u[i] + self.hover[i];
        }
        if let Some(pl) = &self.position_loop {
            for (k, a) in pl.stiffness.iter().zip(self.offsets()) {
                force[a] -= q[a] * *k;
            }
        }
    }

    /// The cable damping `-mu M(q) P q'`, and the position loops' dampers `-c_i y_i'`.
    fn dissipation<D: Scalar>(&self, _q: &[D], v: &[D], mass: &[D], force: &mut [D]) {
        if let Some(pl) = &self.position_loop {
            for (c, a) in pl.damping.iter().zip(self.offsets()) {
                force[a] -= v[a] * *c;
            }
        }
        let nq = v.len();
        let mu = self.params.damping;
        if mu != 0.0 {
            for (a, f) in force.iter_mut().enumerate() {
                let mut s = D::zero();
                for b in self.angles() {
                    s += mass[b * nq + a] * v[b];
                }
                *f -= s * mu;
            }
        }
    }

    fn dependent(&self) -> Vec<usize> {
        self.angles().collect()
    }

    fn has_point_forces(&self) -> bool {
        self.drag.is_some()
    }

    /// Drag on the drones, the ball and (distributed) the beam, from each point's velocity
    /// relative to the wind `u[n..n + 2]` (see [`crate::air::drag`]).
    fn point_forces<D: Scalar>(&self, u: &[D], _p: &[D], pv: &[D], f: &mut [D]) {
        let Some(d) = &self.drag else { return };
        let n = self.layout.n_drones;
        let w = self.wind(u);
        let half = 0.5 * d.rho;
        let rel = |k: usize| [pv[2 * k] - w[0], pv[2 * k + 1] - w[1]];
        let kd = half * d.drone.drag_area();
        if kd > 0.0 {
            for i in 0..n {
                let fd = drag::quadratic(kd, rel(i));
                f[2 * i] += fd[0];
                f[2 * i + 1] += fd[1];
            }
        }
        let (centre, dir, ball) = (n, n + 1, n + 2);
        let kb = half * d.ball.drag_area();
        if kb > 0.0 {
            let fd = drag::quadratic(kb, rel(ball));
            f[2 * ball] += fd[0];
            f[2 * ball + 1] += fd[1];
        }
        let kbeam = half * d.beam.drag_area();
        if kbeam > 0.0 {
            // f(s) = -(k / 2L) |r(s)| r(s), r(s) = O' + s c' - w; on O: int f ds, on c:
            // int s f ds, by Gauss-Legendre on [-L, L].
            let l = self.params.half_length;
            let per_length = kbeam / (2.0 * l);
            let (o, c) = (rel(centre), [pv[2 * dir], pv[2 * dir + 1]]);
            for &(xi, wt) in drag::GAUSS_8.iter() {
                let s = xi * l;
                let r = [o[0] + c[0] * s, o[1] + c[1] * s];
                let fd = drag::quadratic(per_length, r);
                let wl = wt * l;
                f[2 * centre] += fd[0] * wl;
                f[2 * centre + 1] += fd[1] * wl;
                f[2 * dir] += fd[0] * (wl * s);
                f[2 * dir + 1] += fd[1] * (wl * s);
            }
        }
    }

    fn movable(&self) -> Vec<usize> {
        (1..1 + 2 * self.layout.n_drones).collect()
    }
}
