//! One integration-test binary (links once).

pub mod alloc;
mod cli;
mod darex;
mod estimate;
mod examples;
mod files;
mod lqr;
mod model;
mod mpc;
mod mpc_builder;
mod multibody;
mod oracle;
mod qp;
mod report;
mod sim;
mod support;
