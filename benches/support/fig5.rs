//! The fig5 run's controller inputs (shared by the tests and the benchmarks).

use colift::scenario::{builtin, PlantKind};

/// The states the controllers see over fig5 on the discrete plant, in run order (`X`, `X_ref`).
pub fn fig5_states() -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut sc = builtin("fig5").unwrap();
    sc.plant = PlantKind::Discrete;
    sc.execute().unwrap()[0]
        .1
        .samples
        .iter()
        .map(|s| (s.x.clone(), s.x_ref.clone()))
        .collect()
}
