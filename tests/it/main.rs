//! One integration-test binary (links once).

mod alloc;
mod cli;
mod lqr;
mod model;
mod mpc;
mod multibody;
mod report;
mod sim;
