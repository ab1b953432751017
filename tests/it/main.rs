//! One integration-test binary (links once).

mod cli;
mod lqr;
mod model;
mod mpc;
mod sim;
