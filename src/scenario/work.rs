//! The work a scenario asks for, estimated before anything runs, and the limits above which
//! it is refused unless allowed.
//!
//! Per run: `K = ceil(duration / Ts - 1e-9)` control steps (the simulator's count), `K + 1`
//! CSV rows (every step and the final state), `s` plant sub-steps per hold (`1` on the
//! discrete plant, [`CONTINUOUS_SUBSTEPS`](super::CONTINUOUS_SUBSTEPS) on the paper-linear
//! one, at least `ceil(Ts / h_max)` on the integrated nonlinear plants) and about
//! [`CSV_BYTES_PER_FIELD`] bytes per CSV field. Over all runs:
//!
//! ```text
//! recorded steps    = runs (K + 1)
//! integration steps = runs K s
//! CSV bytes         = runs (K + 1) fields CSV_BYTES_PER_FIELD
//! ```

use crate::Real;
use serde::Serialize;

/// Default limit on the CSV rows of a scenario, over all runs.
pub const MAX_RECORDED_STEPS: u64 = 10_000_000;

/// Default limit on the CSV bytes of a scenario, over all runs (2 GB).
pub const MAX_CSV_BYTES: u64 = 2_000_000_000;

/// Default limit on the plant sub-steps of a scenario, over all runs.
pub const MAX_INTEGRATION_STEPS: u64 = 1_000_000_000;

/// Most control steps of one run under any allowance: beyond `2^53` the sample times `k Ts`
/// are no longer exact in `f64`.
pub const MAX_SAMPLES_PER_RUN: u64 = 1 << 53;

/// Estimated bytes of one CSV field: a number in its shortest round-trip form (at most 24
/// characters, typically 15 to 19) and its comma.
pub const CSV_BYTES_PER_FIELD: u64 = 20;

/// The command-line option that lifts the limits ([`WorkLimits::unlimited`]).
pub const ALLOW_LARGE_OPTION: &str = "--allow-large";

/// What a scenario asks for, before it runs ([`Scenario::work_estimate`](super::Scenario::work_estimate)).
/// Counts saturate at `u64::MAX`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct WorkEstimate {
    /// Runs of the scenario.
    pub runs: u64,
    /// Control steps of each run, `K`.
    pub samples_per_run: u64,
    /// CSV rows of each run, `K + 1`.
    pub rows_per_run: u64,
    /// CSV rows over all runs.
    pub recorded_steps: u64,
    /// Plant sub-steps per hold (a lower bound on the adaptive nonlinear plants).
    pub substeps_per_sample: u64,
    /// Plant sub-steps over all runs.
    pub integration_steps: u64,
    /// Fields of a CSV row.
    pub csv_fields: u64,
    /// Estimated bytes of a CSV row.
    pub csv_bytes_per_row: u64,
    /// Estimated CSV bytes over all runs.
    pub csv_bytes: u64,
}

impl WorkEstimate {
    /// The estimate for `runs` runs of `duration` at `ts`, `substeps` plant sub-steps per
    /// hold (`substeps_per_sample` is then `max(1, substeps)`) and `csv_fields` per row.
    pub fn new(runs: usize, duration: Real, ts: Real, substeps: Real, csv_fields: usize) -> Self {
        let samples = saturating(crate::sim::step_count(duration, ts));
        let rows = samples.saturating_add(1);
        let runs = runs as u64;
        let substeps = saturating(substeps.ceil().max(1.0));
        let fields = csv_fields as u64;
        let row_bytes = fields.saturating_mul(CSV_BYTES_PER_FIELD);
        let recorded = runs.saturating_mul(rows);
        WorkEstimate {
            runs,
            samples_per_run: samples,
            rows_per_run: rows,
            recorded_steps: recorded,
            substeps_per_sample: substeps,
            integration_steps: runs.saturating_mul(samples).saturating_mul(substeps),
            csv_fields: fields,
            csv_bytes_per_row: row_bytes,
            csv_bytes: recorded.saturating_mul(row_bytes),
        }
    }
}

/// `v` as a count, `u64::MAX` when it does not fit (also for NaN, which cannot occur on
/// validated input).
pub(crate) fn saturating(v: Real) -> u64 {
    if v >= u64::MAX as Real || v.is_nan() {
        u64::MAX
    } else {
        v as u64
    }
}

impl std::fmt::Display for WorkEstimate {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(
            f,
            "{} run{} x {} rows = {} recorded steps, {} plant sub-steps, about {} of CSV",
            self.runs,
            if self.runs == 1 { "" } else { "s" },
            count(self.rows_per_run),
            count(self.recorded_steps),
            count(self.integration_steps),
            bytes(self.csv_bytes)
        )
    }
}

/// Upper limits on the work of a scenario; [`Default`] is the house limits
/// ([`MAX_RECORDED_STEPS`], [`MAX_CSV_BYTES`], [`MAX_INTEGRATION_STEPS`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct WorkLimits {
    /// Most CSV rows over all runs.
    pub max_recorded_steps: u64,
    /// Most CSV bytes over all runs.
    pub max_csv_bytes: u64,
    /// Most plant sub-steps over all runs.
    pub max_integration_steps: u64,
}

impl Default for WorkLimits {
    fn default() -> Self {
        WorkLimits {
            max_recorded_steps: MAX_RECORDED_STEPS,
            max_csv_bytes: MAX_CSV_BYTES,
            max_integration_steps: MAX_INTEGRATION_STEPS,
        }
    }
}

impl WorkLimits {
    /// No limit but [`MAX_SAMPLES_PER_RUN`] (what [`ALLOW_LARGE_OPTION`] selects).
    pub fn unlimited() -> Self {
        WorkLimits {
            max_recorded_steps: u64::MAX,
            max_csv_bytes: u64::MAX,
            max_integration_steps: u64::MAX,
        }
    }

    /// The default limits, or none if `allow_large`.
    pub fn allowing_large(allow_large: bool) -> Self {
        if allow_large {
            Self::unlimited()
        } else {
            Self::default()
        }
    }

    /// The first limit `estimate` exceeds, as text (`None` if within every limit).
    pub fn exceeded(&self, estimate: &WorkEstimate) -> Option<String> {
        if estimate.samples_per_run > MAX_SAMPLES_PER_RUN {
            Some(format!(
                "{} control steps per run, beyond the {} at which sample times stop being exact (no option allows it)",
                count(estimate.samples_per_run),
                count(MAX_SAMPLES_PER_RUN)
            ))
        } else if estimate.recorded_steps > self.max_recorded_steps {
            Some(format!(
                "above the limit of {} recorded steps",
                count(self.max_recorded_steps)
            ))
        } else if estimate.csv_bytes > self.max_csv_bytes {
            Some(format!(
                "above the limit of {} of CSV",
                bytes(self.max_csv_bytes)
            ))
        } else if estimate.integration_steps > self.max_integration_steps {
            Some(format!(
                "above the limit of {} plant sub-steps",
                count(self.max_integration_steps)
            ))
        } else {
            None
        }
    }
}

/// A count for people: digits grouped by thousands below a billion, `e` notation above.
pub(crate) fn count(v: u64) -> String {
    if v == u64::MAX {
        return "more than 1.8e19".into();
    }
    if v >= 1_000_000_000 {
        return format!("{:.1e}", v as Real);
    }
    let digits = v.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// Bytes for people, in decimal units.
fn bytes(v: u64) -> String {
    if v == u64::MAX {
        return "more than 1.8e19 bytes".into();
    }
    let units = [(1e12, "TB"), (1e9, "GB"), (1e6, "MB"), (1e3, "kB")];
    for (scale, unit) in units {
        if v as Real >= scale {
            return format!("{:.1} {unit}", v as Real / scale);
        }
    }
    format!("{v} bytes")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimate_counts_steps_rows_and_bytes() {
        // 50 s at 0.2 s: 250 steps and the final row, two runs, 40 sub-steps a hold.
        let e = WorkEstimate::new(2, 50.0, 0.2, 40.0, 18);
        assert_eq!(e.samples_per_run, 250);
        assert_eq!(e.rows_per_run, 251);
        assert_eq!(e.recorded_steps, 502);
        assert_eq!(e.integration_steps, 2 * 250 * 40);
        assert_eq!(e.csv_bytes, 502 * 18 * CSV_BYTES_PER_FIELD);
        assert!(WorkLimits::default().exceeded(&e).is_none());
        // Extremes saturate instead of overflowing.
        let e = WorkEstimate::new(3, 1e300, 5e-324, 1e300, 18);
        assert_eq!(e.samples_per_run, u64::MAX);
        assert_eq!(e.csv_bytes, u64::MAX);
        assert!(WorkLimits::unlimited().exceeded(&e).is_some());
        assert_eq!(count(1_234_567), "1,234,567");
        assert_eq!(bytes(2_000_000_000), "2.0 GB");
    }
}
