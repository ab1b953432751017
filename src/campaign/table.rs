//! The campaign's files: the per-(sample, run) table as CSV and Apache Parquet, the kept
//! time series as CSV, the campaign's description (`campaign.json`), and merging shards.
//!
//! A campaign folder holds `campaign.json`, `samples.csv`, `samples.parquet` (feature
//! `parquet`), `series.csv`, and the report (`REPORT.md`, `report.json`, `figures/`).
//! Numbers are written in Rust's shortest round-trip form (`{:?}`), so reading a table back
//! and writing it again gives the same bytes: merged shards equal the unsharded campaign file
//! for file. Missing values (a metric a run does not have, such as the first crossing of a
//! ball that stayed) are empty cells in CSV and nulls in Parquet.

use super::{ExtraValues, SampleResult};
use crate::report::{write_atomic, AtomicFile, Metrics};
use crate::scenario::{Distribution, ScenarioFile};
use crate::sim::TensionSummary;
use crate::Real;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The metric columns of a row, in order: name (with unit) and meaning.
pub const METRICS: [(&str, &str); 18] = [
    (
        "fell",
        "1 if the ball left the beam (|x| crossed L outward), else 0",
    ),
    ("crossings", "outward crossings of |x| = L"),
    ("first_crossing_s", "time of the first crossing, s"),
    ("peak_abs_x_m", "largest |x|, m"),
    ("time_off_beam_s", "Ts times the samples with |x| > L, s"),
    (
        "final_tracking_error_m",
        "max_i |z_i - z_i,ref| at the end, m",
    ),
    (
        "rms_tracking_error_m",
        "RMS over samples and drones of z_i - z_i,ref, m",
    ),
    (
        "recovery_s",
        "longest settling time after a state event (censored at the window), s",
    ),
    ("peak_force_n", "largest |F_i| applied, N"),
    ("control_effort_n2s", "sum over samples of |U|^2 Ts, N^2 s"),
    (
        "lowest_altitude_m",
        "lowest drone altitude at the samples, m",
    ),
    (
        "input_bounds_exceeded",
        "1 if an applied force left its bounds",
    ),
    ("unsolved_steps", "controller steps not solved"),
    (
        "max_predicted_violation",
        "largest predicted soft-bound violation",
    ),
    (
        "final_time_s",
        "time the run ended (its duration unless stopped), s",
    ),
    ("stopped", "1 if the run stopped early"),
    (
        "min_cable_tension_n",
        "least tension of any cable over the run, N (multibody plants; empty on the linear ones)",
    ),
    (
        "cable_pushed",
        "1 if a cable would have had to push (tension < 0: the rigid-cable model does not hold there), else 0 (multibody plants; empty on the linear ones)",
    ),
];

/// Index of a metric column by name.
pub fn metric_index(name: &str) -> usize {
    METRICS
        .iter()
        .position(|(n, _)| *n == name)
        .expect("a metric of the table")
}

/// The metric values of a run in [`METRICS`] order.
pub(crate) fn metric_values(
    m: &Metrics,
    e: &ExtraValues,
    tension: Option<&TensionSummary>,
) -> Vec<Option<Real>> {
    vec![
        Some(Real::from(u8::from(!m.crossings.is_empty()))),
        Some(m.crossings.len() as Real),
        m.first_crossing,
        Some(m.peak_ball.value),
        Some(e.off_beam),
        Some(m.final_tracking_error),
        Some(e.rms_tracking),
        e.recovery,
        Some(e.peak_force),
        Some(e.effort),
        Some(m.lowest_altitude),
        Some(Real::from(u8::from(m.input_bounds_exceeded))),
        Some(m.unsolved_steps as Real),
        Some(m.max_predicted_violation),
        Some(e.final_time),
        Some(Real::from(u8::from(e.stopped))),
        tension.and_then(|t| t.least()).map(|p| p.value),
        tension.map(|t| Real::from(u8::from(!t.valid()))),
    ]
}

/// One (sample, run) row.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Sample index.
    pub sample: u64,
    /// Run label.
    pub run: String,
    /// Drawn parameters, in the campaign's parameter order.
    pub params: Vec<Real>,
    /// Metrics in [`METRICS`] order.
    pub values: Vec<Option<Real>>,
    /// Why the run stopped early (or why it did not run).
    pub stop: Option<String>,
}

impl Row {
    /// A metric by name.
    pub fn get(&self, name: &str) -> Option<Real> {
        self.values[metric_index(name)]
    }
}

/// One sample time of a kept run: ball position and altitudes.
#[derive(Debug, Clone, PartialEq)]
pub struct SeriesRow {
    /// Sample index of the campaign.
    pub sample: u64,
    /// Run index.
    pub run: usize,
    /// Control step `k` (time `k Ts`).
    pub k: u64,
    /// `x, z1, .., zn`.
    pub values: Vec<Real>,
}

/// An uncertain parameter as `campaign.json` records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamMeta {
    /// Dotted key: the column name.
    pub key: String,
    /// Its distribution.
    pub dist: Distribution,
}

/// What `campaign.json` holds: enough to recompute the report and to check shards.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignMeta {
    /// Format marker.
    pub format: String,
    /// The nominal scenario (what the controllers are designed on), as a scenario file.
    pub scenario: ScenarioFile,
    /// Campaign seed.
    pub seed: u64,
    /// First sample index.
    pub start: u64,
    /// One past the last sample index.
    pub end: u64,
    /// Samples below this index keep their time series.
    pub series_below: u64,
    /// The uncertain parameters, in column order.
    pub parameters: Vec<ParamMeta>,
    /// Random streams a sample uses.
    pub streams: Vec<String>,
}

/// The format marker of `campaign.json`.
pub const FORMAT: &str = "colift-campaign-2";

impl CampaignMeta {
    /// Run labels.
    pub fn runs(&self) -> Vec<String> {
        self.scenario.runs.iter().map(|r| r.label.clone()).collect()
    }

    /// Names of the series columns after `sample, run, k, t`.
    pub fn series_names(&self) -> Vec<String> {
        let n = self.scenario.params.n_drones();
        std::iter::once("x".to_string())
            .chain((1..=n).map(|i| format!("z{i}")))
            .collect()
    }

    /// The header of `samples.csv`.
    pub fn header(&self) -> Vec<String> {
        ["sample", "run"]
            .iter()
            .map(|s| s.to_string())
            .chain(self.parameters.iter().map(|p| p.key.clone()))
            .chain(METRICS.iter().map(|(n, _)| n.to_string()))
            .chain(std::iter::once("stop".to_string()))
            .collect()
    }
}

/// Why campaign files could not be read, written or merged.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// Input or output failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// A file is not what a campaign writes.
    #[error("{path}:{line}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// 1-based line (0: the whole file).
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// Shards that do not belong together.
    #[error("{0}")]
    Mismatch(String),
    /// The Parquet writer failed.
    #[error("{path}: Parquet: {message}")]
    Parquet {
        /// The file.
        path: PathBuf,
        /// Cause.
        message: String,
    },
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> TableError + '_ {
    move |source| TableError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// A CSV field: numbers as `{:?}`, text quoted when it holds a comma, quote or newline.
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn number(v: Option<Real>) -> String {
    v.map_or(String::new(), |v| format!("{v:?}"))
}

/// Splits one CSV record (RFC 4180 quoting) into fields.
fn split_csv(line: &str) -> Vec<String> {
    let mut out = vec![];
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', true) => quoted = false,
            ('"', false) if cur.is_empty() => quoted = true,
            (',', false) => out.push(std::mem::take(&mut cur)),
            (c, _) => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// Streams a campaign's table and series to a folder (CSV, Parquet), in sample order.
pub struct TableWriter {
    dir: PathBuf,
    meta: CampaignMeta,
    csv: std::io::BufWriter<AtomicFile>,
    series: std::io::BufWriter<AtomicFile>,
    #[cfg(feature = "parquet")]
    parquet: parquet_table::ParquetTable,
}

impl TableWriter {
    /// Starts the files of `meta`'s campaign in `dir` (an existing folder).
    pub fn new(dir: &Path, meta: &CampaignMeta) -> Result<Self, TableError> {
        let path = dir.join("samples.csv");
        let mut csv = std::io::BufWriter::new(AtomicFile::create(&path).map_err(io(&path))?);
        let header: Vec<String> = meta.header().iter().map(|h| field(h)).collect();
        writeln!(csv, "{}", header.join(",")).map_err(io(&path))?;
        let spath = dir.join("series.csv");
        let mut series = std::io::BufWriter::new(AtomicFile::create(&spath).map_err(io(&spath))?);
        writeln!(series, "sample,run,k,t,{}", meta.series_names().join(",")).map_err(io(&spath))?;
        Ok(TableWriter {
            dir: dir.to_path_buf(),
            meta: meta.clone(),
            csv,
            series,
            #[cfg(feature = "parquet")]
            parquet: parquet_table::ParquetTable::new(&dir.join("samples.parquet"), meta)?,
        })
    }

    /// Appends one sample's rows and series.
    pub fn write(&mut self, r: &SampleResult) -> Result<(), TableError> {
        let path = self.dir.join("samples.csv");
        for row in &r.rows {
            let mut cells = vec![row.sample.to_string(), field(&row.run)];
            cells.extend(row.params.iter().map(|&v| number(Some(v))));
            cells.extend(row.values.iter().map(|&v| number(v)));
            cells.push(row.stop.as_deref().map_or(String::new(), field));
            writeln!(self.csv, "{}", cells.join(",")).map_err(io(&path))?;
            #[cfg(feature = "parquet")]
            self.parquet.push(row)?;
        }
        let spath = self.dir.join("series.csv");
        let runs = self.meta.runs();
        for s in &r.series {
            let t = crate::sim::SampleClock::new(self.meta.scenario.ts).time(s.k as usize);
            let mut cells = vec![
                s.sample.to_string(),
                field(&runs[s.run]),
                s.k.to_string(),
                format!("{t:?}"),
            ];
            cells.extend(s.values.iter().map(|&v| format!("{v:?}")));
            writeln!(self.series, "{}", cells.join(",")).map_err(io(&spath))?;
        }
        Ok(())
    }

    /// Closes every file and writes `campaign.json`.
    pub fn finish(self) -> Result<(), TableError> {
        let path = self.dir.join("samples.csv");
        let csv = self
            .csv
            .into_inner()
            .map_err(|e| io(&path)(e.into_error()))?;
        csv.commit().map_err(io(&path))?;
        let spath = self.dir.join("series.csv");
        let series = self
            .series
            .into_inner()
            .map_err(|e| io(&spath)(e.into_error()))?;
        series.commit().map_err(io(&spath))?;
        #[cfg(feature = "parquet")]
        self.parquet.finish()?;
        let mpath = self.dir.join("campaign.json");
        let json = serde_json::to_string_pretty(&self.meta).expect("the description serializes");
        write_atomic(&mpath, json.as_bytes()).map_err(io(&mpath))
    }
}

/// Writes a whole campaign (description, rows, series) to `dir`.
pub fn write_dir(
    dir: &Path,
    meta: &CampaignMeta,
    results: &[SampleResult],
) -> Result<(), TableError> {
    let mut w = TableWriter::new(dir, meta)?;
    for r in results {
        w.write(r)?;
    }
    w.finish()
}

/// Reads a campaign folder back: its description and every sample's rows and series (all
/// in memory; [`for_each_sample`] streams).
pub fn read_dir(dir: &Path) -> Result<(CampaignMeta, Vec<SampleResult>), TableError> {
    let meta = read_meta(dir)?;
    let mut results = vec![];
    for_each_sample(dir, &meta, true, &mut |r| {
        results.push(r);
        Ok(())
    })?;
    Ok((meta, results))
}

/// A campaign folder's description (`campaign.json`), checked for its format.
pub fn read_meta(dir: &Path) -> Result<CampaignMeta, TableError> {
    let mpath = dir.join("campaign.json");
    let text = std::fs::read_to_string(&mpath).map_err(io(&mpath))?;
    let meta: CampaignMeta = serde_json::from_str(&text).map_err(|e| TableError::Format {
        path: mpath.clone(),
        line: e.line(),
        message: format!("not a campaign description: {e}"),
    })?;
    if meta.format != FORMAT {
        return Err(TableError::Format {
            path: mpath,
            line: 0,
            message: format!("format {:?}, expected {FORMAT:?}", meta.format),
        });
    }
    Ok(meta)
}

/// Streams a campaign folder's samples in order to `f`: `samples.csv` read line by line
/// (one sample's rows in memory at a time) and, with `series`, each sample's kept series
/// from `series.csv` (bounded: the first [`CampaignMeta::series_below`] samples). The rows
/// must be in sample order, every sample of `meta`'s range with every run in run order (as
/// [`TableWriter`] writes them). An error of `f` stops the stream
/// ([`TableError::Mismatch`] carries it).
pub fn for_each_sample(
    dir: &Path,
    meta: &CampaignMeta,
    series: bool,
    f: &mut dyn FnMut(SampleResult) -> Result<(), String>,
) -> Result<(), TableError> {
    use std::io::BufRead;
    let runs = meta.runs();
    let np = meta.parameters.len();
    let bad = |path: &Path, line: usize, message: String| TableError::Format {
        path: path.to_path_buf(),
        line,
        message,
    };
    let parse = |s: &str, path: &Path, line: usize| -> Result<Option<Real>, TableError> {
        if s.is_empty() {
            return Ok(None);
        }
        s.parse::<Real>()
            .map(Some)
            .map_err(|_| bad(path, line, format!("`{s}` is not a number")))
    };
    let mut kept: std::collections::BTreeMap<u64, Vec<SeriesRow>> = Default::default();
    if series {
        let spath = dir.join("series.csv");
        let file = std::fs::File::open(&spath).map_err(io(&spath))?;
        let width = 4 + meta.series_names().len();
        for (n, line) in std::io::BufReader::new(file).lines().enumerate().skip(1) {
            let line = line.map_err(io(&spath))?;
            let f = split_csv(&line);
            if f.len() != width {
                return Err(bad(
                    &spath,
                    n + 1,
                    format!("{} fields, expected {width}", f.len()),
                ));
            }
            let sample: u64 = f[0]
                .parse()
                .map_err(|_| bad(&spath, n + 1, "bad sample index".into()))?;
            if !(meta.start..meta.end).contains(&sample) {
                return Err(bad(
                    &spath,
                    n + 1,
                    format!("sample {sample} outside {}..{}", meta.start, meta.end),
                ));
            }
            let run = runs
                .iter()
                .position(|r| *r == f[1])
                .ok_or_else(|| bad(&spath, n + 1, format!("unknown run {:?}", f[1])))?;
            let k: u64 = f[2]
                .parse()
                .map_err(|_| bad(&spath, n + 1, "bad step".into()))?;
            let mut values = vec![];
            for s in &f[4..] {
                values.push(parse(s, &spath, n + 1)?.unwrap_or(Real::NAN));
            }
            kept.entry(sample).or_default().push(SeriesRow {
                sample,
                run,
                k,
                values,
            });
        }
    }
    let path = dir.join("samples.csv");
    let file = std::fs::File::open(&path).map_err(io(&path))?;
    let mut lines = std::io::BufReader::new(file).lines().enumerate();
    let header: Vec<String> = match lines.next() {
        Some((_, l)) => split_csv(&l.map_err(io(&path))?),
        None => vec![],
    };
    if header != meta.header() {
        return Err(bad(
            &path,
            1,
            "the header does not match campaign.json".into(),
        ));
    }
    let mut current = SampleResult {
        sample: meta.start,
        rows: vec![],
        series: vec![],
    };
    let mut hand = |current: &mut SampleResult, line: usize| -> Result<(), TableError> {
        let labels: Vec<&str> = current.rows.iter().map(|r| r.run.as_str()).collect();
        if labels != runs.iter().map(String::as_str).collect::<Vec<_>>() {
            return Err(bad(
                &path,
                line,
                format!(
                    "sample {} has runs {labels:?}, expected {runs:?}",
                    current.sample
                ),
            ));
        }
        let next = SampleResult {
            sample: current.sample + 1,
            rows: vec![],
            series: vec![],
        };
        let mut done = std::mem::replace(current, next);
        done.series = kept.remove(&done.sample).unwrap_or_default();
        f(done).map_err(TableError::Mismatch)
    };
    for (n, line) in lines {
        let line = line.map_err(io(&path))?;
        let f = split_csv(&line);
        if f.len() != header.len() {
            return Err(bad(
                &path,
                n + 1,
                format!("{} fields, expected {}", f.len(), header.len()),
            ));
        }
        let sample: u64 = f[0]
            .parse()
            .map_err(|_| bad(&path, n + 1, "bad sample index".into()))?;
        if sample == current.sample + 1 && current.rows.len() == runs.len() {
            hand(&mut current, n + 1)?;
        }
        if sample != current.sample || sample >= meta.end {
            return Err(bad(
                &path,
                n + 1,
                format!(
                    "sample {sample} out of order (expected {} in {}..{})",
                    current.sample, meta.start, meta.end
                ),
            ));
        }
        let mut params = vec![];
        for s in &f[2..2 + np] {
            params.push(
                parse(s, &path, n + 1)?
                    .ok_or_else(|| bad(&path, n + 1, "a drawn parameter is empty".into()))?,
            );
        }
        let mut values = vec![];
        for s in &f[2 + np..2 + np + METRICS.len()] {
            values.push(parse(s, &path, n + 1)?);
        }
        let stop = f.last().filter(|s| !s.is_empty()).cloned();
        current.rows.push(Row {
            sample,
            run: f[1].clone(),
            params,
            values,
            stop,
        });
    }
    if current.sample < meta.end {
        hand(&mut current, 0)?;
    }
    if current.sample != meta.end {
        return Err(bad(
            &path,
            0,
            format!("samples {}..{} are missing", current.sample, meta.end),
        ));
    }
    Ok(())
}

/// Merges campaign folders of one campaign (same scenario, seed and parameters; disjoint
/// sample ranges that together are one range) into one description and one table, in
/// sample order: what the unsharded campaign would hold. Holds every row; a caller that
/// streams reads the shards one at a time in the order [`merge_plan`] gives.
pub fn merge(dirs: &[PathBuf]) -> Result<(CampaignMeta, Vec<SampleResult>), TableError> {
    let (meta, order) = merge_plan(dirs)?;
    let mut results = vec![];
    for d in &order {
        results.extend(read_dir(d)?.1);
    }
    Ok((meta, results))
}

/// The merged description of campaign folders and the folders in sample order, from their
/// `campaign.json` alone (the checks of [`merge`]: the same campaign, ranges that join
/// without gap or overlap).
pub fn merge_plan(dirs: &[PathBuf]) -> Result<(CampaignMeta, Vec<PathBuf>), TableError> {
    let mut parts = dirs
        .iter()
        .map(|d| read_meta(d).map(|m| (d.clone(), m)))
        .collect::<Result<Vec<_>, _>>()?;
    let Some(first) = parts.first() else {
        return Err(TableError::Mismatch("no campaign folder to merge".into()));
    };
    let reference = first.1.clone();
    for (d, m) in &parts {
        let mut a = m.clone();
        (a.start, a.end) = (reference.start, reference.end);
        if a != reference {
            return Err(TableError::Mismatch(format!(
                "{} is not a shard of the same campaign as {} (scenario, seed, parameters or series differ)",
                d.display(),
                dirs[0].display()
            )));
        }
    }
    parts.sort_by_key(|(_, m)| m.start);
    let mut meta = parts[0].1.clone();
    let mut end = meta.start;
    let mut order = vec![];
    for (d, m) in parts {
        if m.start != end {
            return Err(TableError::Mismatch(if m.start < end {
                format!(
                    "{} overlaps another shard (samples {}..{}, already up to {end})",
                    d.display(),
                    m.start,
                    m.end
                )
            } else {
                format!("samples {end}..{} are in no shard given", m.start)
            }));
        }
        end = m.end;
        order.push(d);
    }
    meta.end = end;
    Ok((meta, order))
}

#[cfg(feature = "parquet")]
mod parquet_table {
    //! `samples.parquet`: the same columns as `samples.csv` (`sample` INT64, `run` and `stop`
    //! UTF-8, parameters DOUBLE, metrics optional DOUBLE), uncompressed, in row groups of
    //! [`ROW_GROUP`] rows, so the file depends only on the rows.

    use super::{CampaignMeta, Row, TableError};
    use crate::report::AtomicFile;
    use parquet::basic::{ConvertedType, Repetition, Type as Physical};
    use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, Int64Type};
    use parquet::file::properties::WriterProperties;
    use parquet::file::writer::SerializedFileWriter;
    use parquet::schema::types::Type;
    use std::path::{Path, PathBuf};
    use std::sync::Arc;

    /// Rows per row group.
    pub const ROW_GROUP: usize = 4096;

    /// The rows of the row group being filled, by column (allocated once for
    /// [`ROW_GROUP`] rows: about 230 bytes a row with five parameters, 0.9 MB, whatever the
    /// number of samples).
    pub struct ParquetTable {
        path: PathBuf,
        writer: SerializedFileWriter<AtomicFile>,
        rows: usize,
        sample: Vec<i64>,
        /// Run labels, and each row's index into them.
        labels: Vec<String>,
        run: Vec<u32>,
        /// `[parameter][row]`.
        params: Vec<Vec<f64>>,
        /// `[metric]`: the present values, and per row whether present.
        values: Vec<(Vec<f64>, Vec<i16>)>,
        stop: (Vec<ByteArray>, Vec<i16>),
    }

    fn pq(path: &Path) -> impl Fn(parquet::errors::ParquetError) -> TableError + '_ {
        move |e| TableError::Parquet {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }

    impl ParquetTable {
        pub fn new(path: &Path, meta: &CampaignMeta) -> Result<Self, TableError> {
            let col = |name: &str, t: Physical, rep: Repetition, utf8: bool| {
                let b = Type::primitive_type_builder(name, t).with_repetition(rep);
                let b = if utf8 {
                    b.with_converted_type(ConvertedType::UTF8)
                } else {
                    b
                };
                b.build().map(Arc::new).map_err(pq(path))
            };
            let mut fields = vec![
                col("sample", Physical::INT64, Repetition::REQUIRED, false)?,
                col("run", Physical::BYTE_ARRAY, Repetition::REQUIRED, true)?,
            ];
            for p in &meta.parameters {
                fields.push(col(&p.key, Physical::DOUBLE, Repetition::REQUIRED, false)?);
            }
            for (m, _) in super::METRICS {
                fields.push(col(m, Physical::DOUBLE, Repetition::OPTIONAL, false)?);
            }
            fields.push(col(
                "stop",
                Physical::BYTE_ARRAY,
                Repetition::OPTIONAL,
                true,
            )?);
            let schema = Type::group_type_builder("campaign")
                .with_fields(fields)
                .build()
                .map_err(pq(path))?;
            let file = AtomicFile::create(path).map_err(super::io(path))?;
            let props = WriterProperties::builder()
                .set_created_by("colift".into())
                .build();
            let writer = SerializedFileWriter::new(file, Arc::new(schema), Arc::new(props))
                .map_err(pq(path))?;
            Ok(ParquetTable {
                path: path.to_path_buf(),
                writer,
                rows: 0,
                sample: Vec::with_capacity(ROW_GROUP),
                labels: meta.runs(),
                run: Vec::with_capacity(ROW_GROUP),
                params: meta
                    .parameters
                    .iter()
                    .map(|_| Vec::with_capacity(ROW_GROUP))
                    .collect(),
                values: super::METRICS
                    .iter()
                    .map(|_| (Vec::with_capacity(ROW_GROUP), Vec::with_capacity(ROW_GROUP)))
                    .collect(),
                stop: (vec![], Vec::with_capacity(ROW_GROUP)),
            })
        }

        pub fn push(&mut self, row: &Row) -> Result<(), TableError> {
            self.sample.push(row.sample as i64);
            let run = match self.labels.iter().position(|l| *l == row.run) {
                Some(i) => i,
                None => {
                    self.labels.push(row.run.clone());
                    self.labels.len() - 1
                }
            };
            self.run.push(run as u32);
            for (col, &v) in self.params.iter_mut().zip(&row.params) {
                col.push(v);
            }
            for ((v, d), &x) in self.values.iter_mut().zip(&row.values) {
                if let Some(x) = x {
                    v.push(x);
                }
                d.push(i16::from(x.is_some()));
            }
            if let Some(s) = &row.stop {
                self.stop.0.push(ByteArray::from(s.as_str()));
            }
            self.stop.1.push(i16::from(row.stop.is_some()));
            self.rows += 1;
            if self.rows == ROW_GROUP {
                self.flush()?;
            }
            Ok(())
        }

        fn flush(&mut self) -> Result<(), TableError> {
            if self.rows == 0 {
                return Ok(());
            }
            let path = self.path.clone();
            let e = pq(&path);
            let mut group = self.writer.next_row_group().map_err(&e)?;
            let mut column = 0usize;
            let np = self.params.len();
            while let Some(mut c) = group.next_column().map_err(&e)? {
                if column == 0 {
                    c.typed::<Int64Type>()
                        .write_batch(&self.sample, None, None)
                        .map_err(&e)?;
                } else if column == 1 {
                    let v: Vec<ByteArray> = self
                        .run
                        .iter()
                        .map(|&r| ByteArray::from(self.labels[r as usize].as_str()))
                        .collect();
                    c.typed::<ByteArrayType>()
                        .write_batch(&v, None, None)
                        .map_err(&e)?;
                } else if column < 2 + np {
                    c.typed::<DoubleType>()
                        .write_batch(&self.params[column - 2], None, None)
                        .map_err(&e)?;
                } else if column < 2 + np + self.values.len() {
                    let (v, d) = &self.values[column - 2 - np];
                    c.typed::<DoubleType>()
                        .write_batch(v, Some(d), None)
                        .map_err(&e)?;
                } else {
                    c.typed::<ByteArrayType>()
                        .write_batch(&self.stop.0, Some(&self.stop.1), None)
                        .map_err(&e)?;
                }
                c.close().map_err(&e)?;
                column += 1;
            }
            group.close().map_err(&e)?;
            self.rows = 0;
            self.sample.clear();
            self.run.clear();
            for c in &mut self.params {
                c.clear();
            }
            for (v, d) in &mut self.values {
                v.clear();
                d.clear();
            }
            self.stop.0.clear();
            self.stop.1.clear();
            Ok(())
        }

        pub fn finish(mut self) -> Result<(), TableError> {
            self.flush()?;
            let path = self.path.clone();
            let file = self.writer.into_inner().map_err(pq(&path))?;
            file.commit().map_err(super::io(&path))
        }
    }
}

#[cfg(all(test, feature = "parquet"))]
mod tests {
    #[test]
    fn csv_fields_round_trip() {
        let f = super::field("t = 1 s: a, \"b\"");
        assert_eq!(
            super::split_csv(&format!("1,{f},")),
            ["1", "t = 1 s: a, \"b\"", ""]
        );
    }
}
