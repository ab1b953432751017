//! colift: modelling, control and simulation of drones that carry a load together, and a
//! toolkit for linear control of systems of one's own.
//!
//! # Pipeline
//!
//! The modules follow the math, each one's output the next one's input:
//!
//! ```text
//! model     Params, Multibody (the study's mechanism), Mechanism + Engine (one's own)
//!             | linearize() at rest, linearize_at(x0, u0); model::paper_linear
//!             v
//! lti       ContinuousSs (x' = A x + B u, y = C x + D u) --c2d(Ts)--> DiscreteSs; ctrb, obsv
//!             v
//! control   dare / dlqr -> LqrController;  MpcBuilder / Mpc::new(MpcSettings) -> Mpc
//!             |  (the Controller trait: step(x, x_ref, u) -> StepInfo)
//! qp          the MPC's condensed QP: QpProblem (primal front door), DualBoxQp (the solver)
//!             v
//! sim       Simulator: a Controller on a Plant (LinearPlant, MultibodyPlant) with events
//!             and Observers; ends with a Run (samples, StopReason, Notes)
//!             v
//! scenario  experiments as data (built-ins, TOML files), validated, then executed
//!             v
//! study     the reference study: runs, claims, Table II, slips, slack sweep (typed results)
//! report    metrics, Markdown, CSV, figures (feature `plot`)
//! animate   runs as a scene: an HTML page and a GIF (feature `animate`)
//! ```
//!
//! `ode` holds the adaptive Dormand-Prince integrator the nonlinear plants use; `random` the
//! counter-based random streams (one per `(seed, sample, name)`) every random draw comes from.
//!
//! # Failure policy
//!
//! One policy holds throughout the crate:
//!
//! * **Construction validates.** A constructor that takes data (systems, settings and their
//!   `validate()`, builders, scenarios, simulators) checks it and returns a `Result`; its
//!   error (a `thiserror` enum per module) names the field or key, the value given and what
//!   is allowed (`q[3] = -1: finite and >= 0`). What is built is then valid.
//! * **A solver outcome is data, not an error.** A QP that stops at its iteration limit or is
//!   infeasible, an MPC step that falls back, a run that diverges: these are statuses inside
//!   `Ok` ([`qp::QpStatus`], [`control::StepStatus`] in a step's [`control::StepInfo`],
//!   [`sim::StopReason`] in a [`sim::Run`]). A step always returns an input.
//! * **Numerical failure of a model is an error.** A singular mass or constraint matrix, a
//!   Riccati equation without a stabilizing solution, an integrator that cannot advance:
//!   `Err` with what failed (in a run, the chained error inside
//!   [`sim::StopReason::PlantFailed`]).
//! * **Misuse is a panic, documented.** Slices of the wrong length handed to a step or an
//!   evaluation are a programming error, listed under `# Panics` on the method; bad *data*
//!   (a file, a setting, a state) never panics.
//! * **No NaN leaves the crate unreported.** Non-finite inputs are refused at construction or
//!   reported by status (`StepStatus::BadInput`, a divergence stop), never passed on silently.
//! * **No heap allocation in a control step.** Work memory is allocated when a controller,
//!   QP or simulator is built; `Controller::step` and the linear simulation loop allocate
//!   nothing (a counting-allocator test checks it).
//!
//! # Features
//!
//! Cargo features: `cli` (default) builds the `colift` binary and implies `plot`, the
//! figures (`report::write_figure`, `study::Study::write_figures`). Without them
//! (`--no-default-features`) the library has no command-line or plotting dependency.
//!
//! # Examples
//!
//! A system of one's own, `p'' = u` (state `[p', p]`, output `p`): the zero-order hold
//! against its closed form `Ad = [[1, 0], [T, 1]]`, `Bd = [T, T^2/2]'`, then the
//! controllability and observability ranks.
//!
//! ```
//! use colift::lti::{c2d, ctrb, matrix_rank, obsv, ContinuousSs};
//! use nalgebra::DMatrix;
//!
//! let sys = ContinuousSs::with_output(
//!     DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 1.0, 0.0]),
//!     DMatrix::from_row_slice(2, 1, &[1.0, 0.0]),
//!     DMatrix::from_row_slice(1, 2, &[0.0, 1.0]),
//!     DMatrix::zeros(1, 1),
//! )
//! .unwrap();
//! let t = 0.1;
//! let d = c2d(&sys, t).unwrap();
//! let (ad, bd) = (
//!     DMatrix::from_row_slice(2, 2, &[1.0, 0.0, t, 1.0]),
//!     DMatrix::from_row_slice(2, 1, &[t, t * t / 2.0]),
//! );
//! assert!((&d.a - ad).amax() < 1e-15 && (&d.b - bd).amax() < 1e-15);
//! assert_eq!(d.c, sys.c); // C and D carry over
//! assert_eq!(matrix_rank(&ctrb(&d.a, &d.b).unwrap()), Some(2));
//! assert_eq!(matrix_rank(&obsv(&d.a, &d.c).unwrap()), Some(2));
//! // Observing the velocity only loses the position: rank 1.
//! let velocity = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
//! assert_eq!(matrix_rank(&obsv(&d.a, &velocity).unwrap()), Some(1));
//! // Construction validates: a non-positive sampling period is refused.
//! assert!(c2d(&sys, 0.0).is_err());
//! ```
//!
//! The study's model, discretized and controlled by an LQR:
//!
//! ```
//! use colift::{model::{Params, paper_linear}, lti::c2d, control::dlqr};
//! use nalgebra::DMatrix;
//! let sys = paper_linear(&Params::study()).unwrap();
//! let dsys = c2d(&sys, 0.2).unwrap();
//! let lqr = dlqr(&dsys, &DMatrix::identity(10, 10), &(DMatrix::identity(2, 2) * 0.004)).unwrap();
//! assert!(lqr.closed_loop_poles.iter().all(|p| p.norm() < 1.0));
//! ```
//!
//! Runnable examples (`cargo run --release --example <name>`): `lqr_own_system` (an LQR on a
//! mass-spring-damper), `mpc_double_integrator` (a constrained MPC, no drones),
//! `cart_pole` (a mechanism of one's own through [`model::Mechanism`]).

#![deny(missing_docs)]

pub mod air;
#[cfg(feature = "animate")]
pub mod animate;
pub mod campaign;
pub mod control;
pub mod estimate;
pub mod linalg;
pub mod lti;
pub mod model;
pub mod ode;
pub mod qp;
pub mod random;
pub mod report;
pub mod scenario;
pub mod sim;
pub mod study;

/// Scalar type used throughout (a trial in f32 is a one-line change).
pub type Real = f64;
