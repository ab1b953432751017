//! colift: modelling, control and simulation of drones that carry a load together.
//!
//! The pipeline reads as the math:
//!
//! ```text
//! Params -> model::paper_linear | Multibody::linearize -> ContinuousSs -> c2d(Ts) -> DiscreteSs
//!        -> control::dlqr / control::Mpc::new -> sim::Simulator on a Plant
//!           (LinearPlant, or MultibodyPlant: the study's or the exact nonlinear model)
//!        -> report (metrics, figures, CSV) -> study (the reference study's claims, REPORT.md)
//! ```
//!
//! Cargo features: `cli` (default) builds the `colift` binary and implies `plot`, the
//! figures (`report::write_figure`, `study::Study::write_figures`). Without them
//! (`--no-default-features`) the library has no command-line or plotting dependency.
//!
//! ```
//! use colift::{model::{Params, paper_linear}, lti::c2d, control::dlqr};
//! use nalgebra::DMatrix;
//! let sys = paper_linear(&Params::study()).unwrap();
//! let dsys = c2d(&sys, 0.2).unwrap();
//! let lqr = dlqr(&dsys, &DMatrix::identity(10, 10), &(DMatrix::identity(2, 2) * 0.004)).unwrap();
//! assert!(lqr.closed_loop_poles.iter().all(|p| p.norm() < 1.0));
//! ```

#![deny(missing_docs)]

pub mod control;
pub mod lti;
pub mod model;
pub mod ode;
pub mod qp;
pub mod report;
pub mod scenario;
pub mod sim;
pub mod study;

/// Scalar type used throughout (a trial in f32 is a one-line change).
pub type Real = f64;
