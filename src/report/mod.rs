//! Results people and tools read: run metrics, step-response measures, figures, CSV
//! trajectories (streamed), JSON summaries, aligned terminal and Markdown tables, all
//! written atomically (temporary file, then rename).

mod metrics;
#[cfg(feature = "plot")]
mod plot;
mod response;
mod table;

pub use metrics::{Metrics, MetricsAccumulator, TimingStats};
#[cfg(feature = "plot")]
pub use plot::{write_figure, Figure, PlotError, FIGURE_SIZE};
pub use response::{rise_time, settling_time};
pub use table::{metric_cells, run_columns, Table};

use crate::model::Layout;
use crate::sim::Run;
use std::io::Write;
use std::path::Path;

/// A file written under a temporary name in its folder and renamed into place by
/// [`AtomicFile::commit`]; dropped without a commit (an error, a panic), the temporary file
/// is removed, so a reader never sees a half-written file.
pub struct AtomicFile {
    path: std::path::PathBuf,
    tmp: std::path::PathBuf,
    file: Option<std::io::BufWriter<std::fs::File>>,
}

impl AtomicFile {
    /// Creates the folder if needed and opens the temporary file.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir)?;
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
        let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
        let file = std::fs::File::create(&tmp)?;
        Ok(AtomicFile {
            path: path.to_path_buf(),
            tmp,
            file: Some(std::io::BufWriter::new(file)),
        })
    }

    /// Flushes, syncs and renames the file into place.
    pub fn commit(mut self) -> std::io::Result<()> {
        let file = self.file.take().expect("not yet committed");
        let file = file.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&self.tmp, &self.path)
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.file.as_mut().expect("not yet committed").write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.file.as_mut().expect("not yet committed").flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `bytes` to `path` atomically (see [`AtomicFile`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes)?;
    f.commit()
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

/// A run's trajectory as CSV, row by row: one row per control step, then the final state.
pub struct CsvWriter<W: Write> {
    out: W,
    layout: Layout,
    /// State indices in reading order (the header's order).
    columns: Vec<usize>,
    /// State indices of the altitude references.
    references: Vec<usize>,
    last_reference: Vec<crate::Real>,
    line: String,
}

impl<W: Write> CsvWriter<W> {
    /// Writes the header.
    pub fn new(mut out: W, layout: Layout) -> std::io::Result<Self> {
        writeln!(out, "{}", csv_header(layout).join(","))?;
        Ok(CsvWriter {
            out,
            layout,
            columns: layout.reading_order().into_iter().map(|(_, i)| i).collect(),
            references: (0..layout.n_drones)
                .map(|i| layout.position(crate::model::Quantity::Altitude(i)))
                .collect(),
            last_reference: vec![],
            line: String::new(),
        })
    }

    fn row(
        &mut self,
        t: f64,
        x: &[f64],
        u: Option<&[f64]>,
        r: &[f64],
        info: Option<&crate::control::StepInfo>,
    ) -> std::io::Result<()> {
        let mut fields = vec![fmt(t)];
        fields.extend(self.columns.iter().map(|&i| fmt(x[i])));
        match u {
            Some(u) => fields.extend(u.iter().map(|&v| fmt(v))),
            None => fields.extend((0..self.layout.n_inputs()).map(|_| String::new())),
        }
        fields.extend(self.references.iter().map(|&i| fmt(r[i])));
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
        self.line.clear();
        self.line.push_str(&fields.join(","));
        self.line.push('\n');
        self.out.write_all(self.line.as_bytes())
    }

    /// Writes one control step.
    pub fn sample(&mut self, s: &crate::sim::Sample) -> std::io::Result<()> {
        self.last_reference.clone_from(&s.x_ref);
        self.row(s.t, &s.x, Some(&s.u), &s.x_ref, Some(&s.info))
    }

    /// Writes the final state (if any step was written) and returns the writer.
    pub fn finish(mut self, run: &Run) -> std::io::Result<W> {
        if !self.last_reference.is_empty() {
            let r = std::mem::take(&mut self.last_reference);
            self.row(run.final_time, &run.final_state, None, &r, None)?;
        }
        Ok(self.out)
    }
}

/// The trajectory of a run as CSV text.
pub fn run_csv(layout: Layout, run: &Run) -> String {
    let write = || -> std::io::Result<Vec<u8>> {
        let mut w = CsvWriter::new(Vec::new(), layout)?;
        for s in &run.samples {
            w.sample(s)?;
        }
        w.finish(run)
    };
    String::from_utf8(write().expect("writing to memory")).expect("CSV is UTF-8")
}

/// Formats a number for files: shortest round-trip form, so output is deterministic.
pub fn fmt(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else {
        format!("{v}")
    }
}
