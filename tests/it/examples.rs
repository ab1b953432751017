//! The runnable examples, run: each example's `main` checks its own outcome (bounds held,
//! the loop settled, the simulator equal to a plain loop) and returns an error otherwise.
//! `cargo test` also builds them as examples; this runs them (about a second in all).

#[path = "../../examples/cart_pole.rs"]
mod cart_pole;
#[path = "../../examples/lqr_own_system.rs"]
mod lqr_own_system;
#[path = "../../examples/mpc_double_integrator.rs"]
mod mpc_double_integrator;

#[test]
fn lqr_own_system_settles_and_matches_a_plain_loop() {
    lqr_own_system::main().unwrap();
}

#[test]
fn mpc_double_integrator_holds_its_bounds_and_arrives() {
    mpc_double_integrator::main().unwrap();
}

#[test]
fn cart_pole_is_stabilized_upright() {
    cart_pole::main().unwrap();
}
