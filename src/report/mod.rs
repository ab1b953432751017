//! Results people and tools read: run metrics, step-response measures, figures, CSV
//! trajectories (streamed), JSON summaries, aligned terminal and Markdown tables, all
//! written atomically (temporary file, then rename).

mod columns;
#[cfg(feature = "plot")]
mod estimates;
#[cfg(feature = "plot")]
pub mod figure;
mod metrics;
pub mod output;
#[cfg(feature = "plot")]
mod plot;
mod response;
mod table;
#[cfg(feature = "plot")]
mod vector;

pub use columns::{CsvColumns, TensionColumns};
#[cfg(feature = "plot")]
pub use estimates::{estimate_figure, estimate_figures, has_estimates};
#[cfg(feature = "plot")]
pub use figure::{FigureData, FigureRun, FigureSpec, RunTable};
pub use metrics::{Metrics, MetricsAccumulator, StepTimes, TimingStats, INPUT_BOUND_TOLERANCE};
#[cfg(feature = "plot")]
pub(crate) use plot::{
    chart as plot_chart, header as plot_header, header_height as plot_header_height, register_font,
};
#[cfg(feature = "plot")]
pub use plot::{
    figure_size, render, render_painting, tick, write_figure, write_painting, Format, Painting,
    PlotError, FIGURE_SIZE,
};
pub use response::{rise_time, settling_time};
pub use table::{metric_cells, run_columns, Table};

use crate::control::{StepInfo, StepStatus};
use crate::model::StateLayout;
use crate::sim::{End, Observer, Run, SampleClock, Step};
use crate::Real;
use std::io::Write;
use std::path::Path;

/// A file written under a temporary name in its folder and renamed into place by
/// [`AtomicFile::commit`]; dropped without a commit (an error, a panic), the temporary file
/// is removed, so a reader never sees a half-written file. The temporary name carries the
/// PID (`.name.tmp-PID`) and is registered for [`output::remove_registered`] (a signal
/// handler) until the commit; [`output::remove_stale`] removes those of dead processes.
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
        output::register(&tmp);
        let file = match std::fs::File::create(&tmp) {
            Ok(f) => f,
            Err(e) => {
                output::unregister(&tmp);
                return Err(e);
            }
        };
        Ok(AtomicFile {
            path: path.to_path_buf(),
            tmp,
            file: Some(std::io::BufWriter::new(file)),
        })
    }

    /// Flushes, syncs and renames the file into place.
    pub fn commit(mut self) -> std::io::Result<()> {
        let Some(file) = self.file.take() else {
            return Ok(());
        };
        let renamed = file
            .into_inner()
            .map_err(|e| e.into_error())
            .and_then(|f| f.sync_all())
            .and_then(|()| std::fs::rename(&self.tmp, &self.path));
        if renamed.is_err() {
            // Never leak the temporary file on a failed write, sync or rename.
            let _ = std::fs::remove_file(&self.tmp);
        }
        output::unregister(&self.tmp);
        renamed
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
            output::unregister(&self.tmp);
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
/// references, the step report (status, iterations, predicted violation, and
/// `hard_feasible`: `1` or `0` when the step checked whether its problem with every soft
/// bound made hard was feasible (`--check-feasibility`), empty when it did not), then `k`,
/// the sample index (empty on a final row inside a hold, where a plant failed). Further
/// columns ([`CsvWriter::with_columns`], such as the cable tensions `T1..Tn`) follow `k`.
pub fn csv_header(layout: StateLayout) -> Vec<String> {
    let mut h = vec!["t".to_string()];
    h.extend(layout.reading_order().into_iter().map(|(n, _)| n));
    h.extend(layout.input_names());
    h.extend((1..=layout.n_drones).map(|i| format!("z{i}_ref")));
    h.extend(
        [
            "status",
            "iterations",
            "predicted_violation",
            "hard_feasible",
            "k",
        ]
        .map(String::from),
    );
    h
}

/// A run's trajectory as CSV, row by row: one row per control step, then the last state
/// the plant accepted (at the end, or before a failure) at its true time. Sample times are
/// grid times ([`SampleClock`]): `k Ts` printed as the decimal it names (`15.4`, not
/// `15.399999999999999`). As an [`Observer`] it streams a run; a write error stops the
/// writing and is returned by [`CsvWriter::into_inner`]. Writing a row allocates nothing
/// once the line buffer has grown to a row's length.
pub struct CsvWriter<W: Write> {
    out: W,
    layout: StateLayout,
    clock: SampleClock,
    /// State indices in reading order (the header's order).
    columns: Vec<usize>,
    /// State indices of the altitude references.
    references: Vec<usize>,
    last_reference: Vec<Real>,
    last_sample: Option<usize>,
    /// The last status written and its name (recomputed when the status changes).
    status: Option<(StepStatus, String)>,
    line: String,
    error: Option<std::io::Error>,
    /// With estimate columns: `x_hat` then its sd (state order) of the current step.
    estimate: Option<Vec<Real>>,
    /// Further columns ([`CsvColumns`]) and a row's values of each.
    extra: Vec<(Box<dyn CsvColumns + Send>, Vec<Real>)>,
}

impl<W: Write> CsvWriter<W> {
    /// Writes the header; `ts` is the sampling period of the run.
    pub fn new(out: W, layout: StateLayout, ts: Real) -> std::io::Result<Self> {
        Self::create(out, layout, ts, vec![], false)
    }

    /// Writes the header with `extra`'s columns after `k` (see [`CsvColumns`]).
    pub fn with_columns(
        out: W,
        layout: StateLayout,
        ts: Real,
        extra: Vec<Box<dyn CsvColumns + Send>>,
    ) -> std::io::Result<Self> {
        Self::create(out, layout, ts, extra, false)
    }

    /// [`CsvWriter::with_columns`] with the estimate of a run with an estimator in the loop
    /// after the other columns (DESIGN.md section 7): `<state>_hat` in reading order, then
    /// `<state>_sd` (empty on the final row inside a hold).
    pub fn with_estimates(
        out: W,
        layout: StateLayout,
        ts: Real,
        extra: Vec<Box<dyn CsvColumns + Send>>,
    ) -> std::io::Result<Self> {
        Self::create(out, layout, ts, extra, true)
    }

    fn create(
        mut out: W,
        layout: StateLayout,
        ts: Real,
        extra: Vec<Box<dyn CsvColumns + Send>>,
        estimates: bool,
    ) -> std::io::Result<Self> {
        let mut header = csv_header(layout);
        header.extend(extra.iter().flat_map(|c| c.names()));
        if estimates {
            for suffix in ["hat", "sd"] {
                header.extend(
                    layout
                        .reading_order()
                        .into_iter()
                        .map(|(n, _)| format!("{n}_{suffix}")),
                );
            }
        }
        writeln!(out, "{}", header.join(","))?;
        Ok(CsvWriter {
            estimate: estimates.then(|| vec![Real::NAN; 2 * layout.n_states()]),
            out,
            layout,
            clock: SampleClock::new(ts),
            columns: layout.reading_order().into_iter().map(|(_, i)| i).collect(),
            references: (0..layout.n_drones)
                .map(|i| layout.position(crate::model::Quantity::Altitude(i)))
                .collect(),
            last_reference: vec![],
            last_sample: None,
            status: None,
            line: String::new(),
            error: None,
            extra: extra
                .into_iter()
                .map(|c| {
                    let n = c.names().len();
                    (c, vec![0.0; n])
                })
                .collect(),
        })
    }

    fn row(
        &mut self,
        t: Real,
        x: &[Real],
        u: Option<&[Real]>,
        info: Option<&StepInfo>,
        k: Option<usize>,
        extra: Extra<'_, '_>,
    ) -> std::io::Result<()> {
        use std::fmt::Write as _;
        let line = &mut self.line;
        line.clear();
        push_num(line, t);
        for &i in &self.columns {
            line.push(',');
            push_num(line, x[i]);
        }
        for j in 0..self.layout.n_inputs() {
            line.push(',');
            if let Some(u) = u {
                push_num(line, u[j]);
            }
        }
        for &i in &self.references {
            line.push(',');
            push_num(line, self.last_reference.get(i).copied().unwrap_or(0.0));
        }
        match info {
            Some(info) => {
                if self.status.as_ref().map(|s| s.0) != Some(info.status) {
                    let name = serde_json::to_value(info.status)
                        .ok()
                        .and_then(|v| v.as_str().map(String::from))
                        .unwrap_or_default();
                    self.status = Some((info.status, name));
                }
                let name = self.status.as_ref().map_or("", |s| s.1.as_str());
                let _ = write!(line, ",{name},{},", info.iterations);
                push_num(line, info.predicted_violation);
            }
            None => line.push_str(",,,"),
        }
        line.push(',');
        match info.and_then(|i| i.hard_feasible) {
            Some(true) => line.push('1'),
            Some(false) => line.push('0'),
            None => {}
        }
        line.push(',');
        if let Some(k) = k {
            let _ = write!(line, "{k}");
        }
        for (source, values) in &mut self.extra {
            let filled = match extra {
                Extra::Step(s) => source.step(s, values),
                Extra::End(e) => source.end(e, values),
            };
            for &v in values.iter() {
                line.push(',');
                if filled {
                    push_num(line, v);
                }
            }
        }
        if let Some(e) = &self.estimate {
            let n = e.len() / 2;
            for half in [0, n] {
                for &i in &self.columns {
                    line.push(',');
                    if u.is_some() {
                        push_num(line, e[half + i]);
                    }
                }
            }
        }
        line.push('\n');
        self.out.write_all(self.line.as_bytes())
    }

    /// Writes one control step.
    pub fn write_sample(&mut self, s: &Step<'_>) -> std::io::Result<()> {
        self.last_reference.clear();
        self.last_reference.extend_from_slice(s.x_ref);
        self.last_sample = Some(s.k);
        self.row(
            self.clock.time(s.k),
            s.x,
            Some(s.u),
            Some(&s.info),
            Some(s.k),
            Extra::Step(s),
        )
    }

    /// Writes the last accepted state (if any step was written and the state is newer than
    /// the last step's), with the last reference and no input.
    pub fn write_end(&mut self, end: &End<'_>) -> std::io::Result<()> {
        if self.last_sample.is_none() || end.sample == self.last_sample {
            return Ok(());
        }
        let t = end.sample.map_or(end.t, |k| self.clock.time(k));
        self.row(t, end.x, None, None, end.sample, Extra::End(end))
    }

    /// The writer, or the first write error met while observing.
    pub fn into_inner(self) -> std::io::Result<W> {
        match self.error {
            Some(e) => Err(e),
            None => Ok(self.out),
        }
    }
}

/// What the further columns of a row are computed from.
#[derive(Clone, Copy)]
enum Extra<'a, 'b> {
    Step(&'a Step<'b>),
    End(&'a End<'b>),
}

impl<W: Write> Observer for CsvWriter<W> {
    fn estimate(&mut self, e: &crate::sim::EstimateStep<'_>) {
        if let Some(v) = &mut self.estimate {
            let n = e.x_hat.len();
            v[..n].copy_from_slice(e.x_hat);
            v[n..].copy_from_slice(e.sd);
        }
    }

    fn sample(&mut self, step: &Step<'_>) {
        if self.error.is_none() {
            self.error = self.write_sample(step).err();
        }
    }

    fn finish(&mut self, end: &End<'_>) {
        if self.error.is_none() {
            self.error = self.write_end(end).err();
        }
    }
}

/// Appends a number as [`fmt`] formats it, without allocating.
fn push_num(line: &mut String, v: Real) {
    use std::fmt::Write as _;
    if v == 0.0 {
        line.push('0');
    } else {
        let _ = write!(line, "{v}");
    }
}

/// The trajectory of a recorded run as CSV text.
pub fn run_csv(layout: StateLayout, run: &Run) -> String {
    run_csv_with(layout, run, vec![])
}

/// The trajectory of a recorded run as CSV text, with `extra`'s columns after `k`.
pub fn run_csv_with(
    layout: StateLayout,
    run: &Run,
    extra: Vec<Box<dyn CsvColumns + Send>>,
) -> String {
    let write = move || -> std::io::Result<Vec<u8>> {
        let mut w = CsvWriter::with_columns(Vec::new(), layout, run.ts, extra)?;
        for (k, s) in run.samples.iter().enumerate() {
            w.write_sample(&s.view(k))?;
        }
        w.write_end(&run.end())?;
        w.into_inner()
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
