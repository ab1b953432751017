//! Results people and tools read: run metrics, CSV trajectories, JSON summaries,
//! aligned terminal tables, all written atomically (temporary file, then rename).

mod claims;
mod metrics;
mod plot;
mod table;

pub use claims::{rise_time, settling_time, Claim, Experiments};
pub use metrics::{Metrics, TimingStats};
pub use plot::{write_figure, Figure, PlotError, FIGURE_SIZE};
pub use table::Table;

use crate::model::Layout;
use crate::sim::Run;
use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename,
/// so that a reader never sees a half-written file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// CSV header: `t`, the positions and rates in reading order, the inputs, the altitude
/// references, then the step report (status, iterations, predicted violation).
pub fn csv_header(layout: Layout) -> Vec<String> {
    let mut h = vec!["t".to_string()];
    h.extend(layout.reading_order().into_iter().map(|(n, _)| n));
    h.extend(layout.input_names());
    h.extend((1..=layout.n_drones).map(|i| format!("z{i}_ref")));
    h.extend(["status", "iterations", "predicted_violation"].map(String::from));
    h
}

/// The trajectory of a run as CSV text (one row per control step, then the final state).
pub fn run_csv(layout: Layout, run: &Run) -> String {
    let cols = layout.reading_order();
    let mut out = csv_header(layout).join(",");
    out.push('\n');
    let z_refs: Vec<usize> = (0..layout.n_drones)
        .map(|i| layout.position(crate::model::Quantity::Altitude(i)))
        .collect();
    let mut row = |t: f64,
                   x: &[f64],
                   u: Option<&[f64]>,
                   r: &[f64],
                   info: Option<&crate::control::StepInfo>| {
        let mut fields = vec![fmt(t)];
        fields.extend(cols.iter().map(|&(_, i)| fmt(x[i])));
        match u {
            Some(u) => fields.extend(u.iter().map(|&v| fmt(v))),
            None => fields.extend((0..layout.n_inputs()).map(|_| String::new())),
        }
        fields.extend(z_refs.iter().map(|&i| fmt(r[i])));
        match info {
            Some(i) => fields.extend([
                serde_json::to_value(i.status)
                    .ok()
                    .and_then(|v| v.as_str().map(String::from))
                    .unwrap_or_default(),
                i.iterations.to_string(),
                fmt(i.predicted_violation),
            ]),
            None => fields.extend([String::new(), String::new(), String::new()]),
        }
        out.push_str(&fields.join(","));
        out.push('\n');
    };
    for s in &run.samples {
        row(s.t, &s.x, Some(&s.u), &s.x_ref, Some(&s.info));
    }
    if let Some(last) = run.samples.last() {
        row(run.final_time, &run.final_state, None, &last.x_ref, None);
    }
    out
}

/// Formats a number for files: shortest round-trip form, so output is deterministic.
pub fn fmt(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else {
        format!("{v}")
    }
}
