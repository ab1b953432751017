//! Measurement noise on the fed-back state: the controller reads
//!
//! ```text
//! y_k = x_k + sigma .* n_k,   n_k ~ N(0, I), independent over states and samples
//! ```
//!
//! with one standard deviation per state (state order; 0: that state is read exactly),
//! while observers, the record and the CSV keep the true `x_k`. This is the baseline an
//! estimator has to beat.
//!
//! Random streams (see [`crate::random`]): the noise of the state named `<state>` (the
//! CSV names: `x`, `z1`, `phi2_dot`, ..) is the stream `measurement-noise-<state>` at
//! `(seed, sample)`; sample `k` of a run uses its `k`-th normal (drawn for every state
//! whose sigma is not 0).

use crate::model::StateLayout;
use crate::random::Stream;
use crate::Real;

/// Noise added to the state the controller reads, built once per run set-up.
#[derive(Debug, Clone)]
pub struct Sensing {
    sigma: Vec<Real>,
    names: Vec<String>,
    streams: Vec<Stream>,
    seed: u64,
    sample: u64,
}

/// A measurement noise standard deviation out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("sigma of state {index} (`{name}`) = {value}: must be finite and >= 0")]
pub struct SensingError {
    /// State index (state order).
    pub index: usize,
    /// Its name.
    pub name: String,
    /// Value given.
    pub value: Real,
}

impl Sensing {
    /// Noise of standard deviations `sigma` (state order, one per state of a layout of
    /// `sigma.len() / 2 - 1` positions) drawn from `measurement-noise-<state>` at `(seed, sample)`.
    pub fn new(sigma: &[Real], seed: u64, sample: u64) -> Result<Self, SensingError> {
        let n = sigma.len();
        let layout = StateLayout::new((n / 2).saturating_sub(1) / 2);
        let layout_names = layout.state_names();
        let names: Vec<String> = (0..n)
            .map(|i| {
                format!(
                    "measurement-noise-{}",
                    layout_names
                        .get(i)
                        .cloned()
                        .unwrap_or_else(|| format!("state{i}"))
                )
            })
            .collect();
        for (index, &value) in sigma.iter().enumerate() {
            if !(value.is_finite() && value >= 0.0) {
                return Err(SensingError {
                    index,
                    name: layout_names.get(index).cloned().unwrap_or_default(),
                    value,
                });
            }
        }
        Ok(Sensing {
            sigma: sigma.to_vec(),
            streams: names.iter().map(|s| Stream::new(seed, sample, s)).collect(),
            names,
            seed,
            sample,
        })
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.sigma.len()
    }

    /// Whether every sigma is 0 (the measurement is the state).
    pub fn is_exact(&self) -> bool {
        self.sigma.iter().all(|&s| s == 0.0)
    }

    /// The stream name of state `i`.
    pub fn stream_name(&self, i: usize) -> &str {
        &self.names[i]
    }

    /// Back to the start of a run (streams rewound).
    pub fn reset(&mut self) {
        for (s, n) in self.streams.iter_mut().zip(&self.names) {
            *s = Stream::new(self.seed, self.sample, n);
        }
    }

    /// The measurement of `x` into `y` (allocates nothing).
    pub fn measure(&mut self, x: &[Real], y: &mut [Real]) {
        for i in 0..x.len() {
            y[i] = if self.sigma[i] != 0.0 {
                x[i] + self.sigma[i] * self.streams[i].normal()
            } else {
                x[i]
            };
        }
    }
}
