//! A run read back from its CSV file (`report::CsvWriter`'s columns), so a run folder can be
//! animated without running it again (`colift plot DIR`).
//!
//! Every control-step row becomes a [`Sample`] (state from the named position and rate
//! columns, input from `F1..Fn`, reference from `z1_ref..`); the last row, the plant's final
//! state with no input, is dropped. The file has no sub-step states, so the crossings of
//! `|x| = L` are found between samples by linear interpolation (the simulator's own,
//! finer crossing times are in the run's summary; an excursion that starts and ends inside
//! one hold is seen only by the simulator).

use crate::control::StepInfo;
use crate::model::{Quantity, StateLayout};
use crate::sim::{Crossing, Sample};
use crate::Real;

/// A CSV file that is not a run of the expected layout.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CsvError {
    /// A column the layout needs is missing.
    #[error("column `{0}` missing from the header")]
    Column(String),
    /// A cell is not a number.
    #[error("line {line}, column `{column}`: `{value}` is not a number")]
    Number {
        /// Line number (1-based; the header is line 1).
        line: usize,
        /// Column name.
        column: String,
        /// The cell.
        value: String,
    },
}

/// The control steps of a run's CSV text, for `n_drones` drones.
pub fn read_samples(text: &str, layout: StateLayout) -> Result<Vec<Sample>, CsvError> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h.trim() == name)
            .ok_or_else(|| CsvError::Column(name.into()))
    };
    let t_col = col("t")?;
    let states: Vec<(usize, usize, String)> = layout
        .reading_order()
        .into_iter()
        .map(|(name, index)| col(&name).map(|c| (c, index, name)))
        .collect::<Result<_, _>>()?;
    let inputs: Vec<(usize, String)> = layout
        .input_names()
        .into_iter()
        .map(|name| col(&name).map(|c| (c, name)))
        .collect::<Result<_, _>>()?;
    let refs: Vec<(usize, usize, String)> = (0..layout.n_drones)
        .map(|i| {
            let name = format!("z{}_ref", i + 1);
            col(&name).map(|c| (c, layout.position(Quantity::Altitude(i)), name))
        })
        .collect::<Result<_, _>>()?;
    let mut samples = vec![];
    for (k, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').collect();
        let number = |c: usize, name: &str| -> Result<Real, CsvError> {
            let v = cells.get(c).copied().unwrap_or("").trim();
            v.parse().map_err(|_| CsvError::Number {
                line: k + 2,
                column: name.into(),
                value: v.into(),
            })
        };
        // The final row (the plant's last state) has no input.
        if inputs
            .iter()
            .any(|(c, _)| cells.get(*c).is_none_or(|v| v.trim().is_empty()))
        {
            continue;
        }
        let mut x = vec![0.0; layout.n_states()];
        for (c, index, name) in &states {
            x[*index] = number(*c, name)?;
        }
        let mut x_ref = vec![0.0; layout.n_states()];
        for (c, index, name) in &refs {
            x_ref[*index] = number(*c, name)?;
        }
        samples.push(Sample {
            t: number(t_col, "t")?,
            u: inputs
                .iter()
                .map(|(c, name)| number(*c, name))
                .collect::<Result<_, _>>()?,
            x,
            x_ref,
            info: StepInfo::static_law(false),
            step_ns: 0,
        });
    }
    Ok(samples)
}

/// Outward crossings of `|x| = L` between consecutive samples, timed by linear interpolation.
pub fn crossings(samples: &[Sample], layout: StateLayout, half_length: Real) -> Vec<Crossing> {
    let i = layout.position(Quantity::BallPosition);
    samples
        .windows(2)
        .filter_map(|w| {
            let (a, b) = (w[0].x[i], w[1].x[i]);
            (a.abs() <= half_length && b.abs() > half_length).then(|| {
                let side = b.signum();
                let u = (side * half_length - a) / (b - a);
                Crossing {
                    t: w[0].t + u * (w[1].t - w[0].t),
                    side: side as i8,
                }
            })
        })
        .collect()
}
