//! colift's Python extension `colift._colift` (PyO3, abi3): the Rust library's models,
//! linear systems, LQR, MPC (dense, sparse, offset-free, distributed), estimators and simulator with numpy arrays in and out. The pure-Python
//! package `colift` (beside this crate) re-exports it with exceptions and result types.

mod arrays;
mod dmpc;
mod errors;
mod estimate;
mod filters;
mod linear;
mod model;
mod montecarlo;
mod mpc;
mod offset_free;
mod simulate;
mod sparse;
mod stepping;

use pyo3::prelude::*;

#[pymodule]
fn _colift(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<model::PyParams>()?;
    m.add_class::<model::PyModel>()?;
    m.add_function(wrap_pyfunction!(model::paper_linear, m)?)?;
    m.add_function(wrap_pyfunction!(model::state_names, m)?)?;
    m.add_function(wrap_pyfunction!(model::input_names, m)?)?;
    m.add_class::<linear::PyContinuous>()?;
    m.add_class::<linear::PyDiscrete>()?;
    m.add_class::<linear::DareResult>()?;
    m.add_class::<linear::LqrResult>()?;
    m.add_function(wrap_pyfunction!(linear::c2d, m)?)?;
    m.add_function(wrap_pyfunction!(linear::ctrb, m)?)?;
    m.add_function(wrap_pyfunction!(linear::obsv, m)?)?;
    m.add_function(wrap_pyfunction!(linear::dare, m)?)?;
    m.add_function(wrap_pyfunction!(linear::dlqr, m)?)?;
    m.add_class::<mpc::PyStepInfo>()?;
    m.add_class::<mpc::PyMpcBuilder>()?;
    m.add_class::<mpc::PyMpc>()?;
    m.add_function(wrap_pyfunction!(simulate::simulate_raw, m)?)?;
    m.add_function(wrap_pyfunction!(montecarlo::montecarlo_raw, m)?)?;
    m.add("CAMPAIGNS", colift::campaign::builtin::names())?;
    m.add_class::<estimate::PySensorSet>()?;
    m.add_class::<estimate::PyUpdateInfo>()?;
    m.add_class::<estimate::PySteadyStateKalman>()?;
    m.add_class::<estimate::PyTimeVaryingKalman>()?;
    m.add_function(wrap_pyfunction!(estimate::observability_raw, m)?)?;
    m.add_function(wrap_pyfunction!(estimate::minimal_sensor_sets, m)?)?;
    m.add_class::<model::PyPlant>()?;
    m.add_class::<sparse::PySparseMpc>()?;
    m.add_class::<dmpc::PyDmpc>()?;
    m.add_class::<dmpc::PyDmpcInfo>()?;
    m.add_class::<dmpc::PyDmpcStats>()?;
    m.add_class::<filters::PyExtendedKalman>()?;
    m.add_class::<filters::PyConsensusKalman>()?;
    m.add_class::<offset_free::PyDisturbanceModel>()?;
    m.add_class::<offset_free::PyOffsetFreeInfo>()?;
    m.add_class::<offset_free::PyOffsetFreeMpc>()?;
    m.add("BUILTINS", colift::scenario::BUILTINS.to_vec())?;
    Ok(())
}
