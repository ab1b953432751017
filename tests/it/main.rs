//! One integration-test binary (links once).

mod actuator;
mod air;
pub mod alloc;
mod campaign;
mod cli;
mod darex;
mod distributed;
mod ekf;
mod estimate;
mod examples;
mod files;
mod lqr;
mod model;
mod mpc;
mod mpc_builder;
mod multibody;
mod oracle;
mod plot;
mod position_loop;
mod qp;
mod report;
mod sensors;
mod sim;
mod sparse;
mod support;
mod team;
