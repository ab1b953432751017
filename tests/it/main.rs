//! One integration-test binary (links once).

pub mod alloc;
mod cli;
mod darex;
mod files;
mod lqr;
mod model;
mod mpc;
mod multibody;
mod report;
mod sim;
