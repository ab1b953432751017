//! `colift plot DIR`: the figure of a run folder, re-drawn from the files the commands
//! write (the run CSVs and `summary.json` of `simulate`, or a `runs/<plant>-<design>/<figN>`
//! folder of `reproduce`), over a chosen time range, as PNG, SVG or PDF. `simulate` draws
//! its figure with the same code, from the files it has just written. With `--animate`,
//! also the folder's animation, HTML and GIF ([`colift::animate::write_folder`]).

use super::{input, internal, Failure};
use colift::report::figure::title_of;
use colift::report::{write_figure, FigureData, FigureRun, FigureSpec, Format, RunTable};
use colift::scenario::{builtin, PlantKind, Scenario};
use colift::sim::{Crossing, Event, EventAction};
use colift::Real;
use std::path::{Path, PathBuf};

/// `--format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FormatArg {
    /// Bitmap, 1200 px wide.
    Png,
    /// Vector; text as outlines of the embedded typeface.
    Svg,
    /// Vector, one page; text as outlines of the embedded typeface.
    Pdf,
}

impl From<FormatArg> for Format {
    fn from(f: FormatArg) -> Self {
        match f {
            FormatArg::Png => Format::Png,
            FormatArg::Svg => Format::Svg,
            FormatArg::Pdf => Format::Pdf,
        }
    }
}

/// The flags of `colift plot`.
#[derive(clap::Args, Debug, Clone)]
pub struct PlotArgs {
    /// A run folder: `simulate`'s `<out>/<scenario>` (CSV per run and summary.json), or
    /// `reproduce`'s `<out>/runs/<plant>-<design>/<fig3|fig4|fig5>`.
    pub dir: PathBuf,
    /// Start of the time range, s [default: 0].
    #[arg(long, allow_negative_numbers = true)]
    pub from: Option<Real>,
    /// End of the time range, s [default: the end of the runs].
    #[arg(long, allow_negative_numbers = true)]
    pub to: Option<Real>,
    /// File format [default: the extension of `--out`, else png].
    #[arg(long, value_enum)]
    pub format: Option<FormatArg>,
    /// The figure file [default: DIR/figures/<scenario>[-<from>-<to>s].<format>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write the runs' animation from the folder's CSVs: DIR/animation.html (a
    /// self-contained page) and DIR/animation.gif, as `simulate --animate` does.
    #[arg(long)]
    pub animate: bool,
}

/// A run folder, read.
pub struct Folder {
    /// The scenario its runs ran.
    pub scenario: Scenario,
    /// Label, table and the crossings the simulation located, per run.
    pub runs: Vec<(String, RunTable, Option<Vec<Crossing>>)>,
}

fn bad(what: String) -> Failure {
    input(anyhow::anyhow!(what))
}

/// Reads a run folder (see [`PlotArgs::dir`]); every problem is bad input naming the file.
pub fn read_folder(dir: &Path) -> Result<Folder, Failure> {
    if !dir.exists() {
        return Err(bad(format!("`{}`: no such folder", dir.display())));
    }
    if !dir.is_dir() {
        return Err(bad(format!(
            "`{}` is not a folder (give a run folder: simulate's <out>/<scenario>, or reproduce's <out>/runs/<plant>-<design>/<figN>)",
            dir.display()
        )));
    }
    let summary = dir.join("summary.json");
    let (scenario, listed): (Scenario, Vec<(String, String, Option<Vec<Crossing>>)>) =
        if summary.is_file() {
            read_summary(&summary)?
        } else {
            reproduce_folder(dir)?
        };
    let mut runs = vec![];
    for (label, csv, crossings) in listed {
        let path = dir.join(&csv);
        let text = std::fs::read_to_string(&path)
            .map_err(|e| bad(format!("`{}`: {e}", path.display())))?;
        let table =
            RunTable::parse_csv(&text).map_err(|e| bad(format!("`{}`: {e}", path.display())))?;
        runs.push((label, table, crossings));
    }
    if runs.is_empty() {
        return Err(bad(format!("`{}`: no runs listed", dir.display())));
    }
    Ok(Folder { scenario, runs })
}

/// `simulate`'s summary: the scenario, and each run's label, CSV and crossings.
#[allow(clippy::type_complexity)]
fn read_summary(
    path: &Path,
) -> Result<(Scenario, Vec<(String, String, Option<Vec<Crossing>>)>), Failure> {
    let at = |e: String| bad(format!("`{}`: {e}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| at(e.to_string()))?;
    let json: serde_json::Value = serde_json::from_str(&text).map_err(|e| at(e.to_string()))?;
    // The events are read apart: `Event` flattens its action, which serde cannot combine
    // with refusing unknown fields.
    let mut value = json["scenario"].clone();
    let events = value
        .as_object_mut()
        .and_then(|o| o.insert("events".into(), serde_json::Value::Array(vec![])))
        .unwrap_or(serde_json::Value::Null);
    let mut scenario: Scenario =
        serde_json::from_value(value).map_err(|e| at(format!("`scenario`: {e}")))?;
    for (i, e) in events.as_array().into_iter().flatten().enumerate() {
        let bad_event = || at(format!("`scenario.events[{i}]`: not an event: {e}"));
        let t = e["t"].as_f64().ok_or_else(bad_event)?;
        let index = e["index"].as_u64().ok_or_else(bad_event)? as usize;
        let value = e["value"].as_f64().ok_or_else(bad_event)?;
        let action = match e["kind"].as_str() {
            Some("set_state") => EventAction::SetState { index, value },
            Some("set_reference") => EventAction::SetReference { index, value },
            _ => return Err(bad_event()),
        };
        scenario.events.push(Event { t, action });
    }
    let runs = json["runs"]
        .as_array()
        .ok_or_else(|| at("`runs`: missing or not a list".into()))?;
    let mut listed = vec![];
    for (i, r) in runs.iter().enumerate() {
        let field = |k: &str| {
            r[k].as_str()
                .map(String::from)
                .ok_or_else(|| at(format!("`runs[{i}].{k}`: missing or not text")))
        };
        let (label, csv) = (field("label")?, field("csv")?);
        if csv.contains('/') || csv.contains('\\') || csv.starts_with('.') {
            return Err(at(format!(
                "`runs[{i}].csv` = {csv:?}: must name a file in the folder"
            )));
        }
        let crossings = r["metrics"]["crossings"].as_array().map(|list| {
            list.iter()
                .filter_map(|c| {
                    Some(Crossing {
                        t: c["t"].as_f64()?,
                        side: c["side"].as_i64()? as i8,
                    })
                })
                .collect()
        });
        listed.push((label, csv, crossings));
    }
    Ok((scenario, listed))
}

/// `reproduce`'s `runs/<plant>-<design>/<figN>`: the built-in scenario in that setting,
/// each run's CSV by label (crossings interpolated from the CSV).
#[allow(clippy::type_complexity)]
fn reproduce_folder(
    dir: &Path,
) -> Result<(Scenario, Vec<(String, String, Option<Vec<Crossing>>)>), Failure> {
    let name = |p: &Path| p.file_name().and_then(|n| n.to_str()).map(String::from);
    let not_a_run_folder = || {
        bad(format!(
            "`{}`: no summary.json, and not a reproduce folder runs/<plant>-<design>/<fig3|fig4|fig5>: not a run folder",
            dir.display()
        ))
    };
    let scenario_name = name(dir).ok_or_else(not_a_run_folder)?;
    let setting = dir
        .canonicalize()
        .ok()
        .and_then(|d| d.parent().and_then(|p| name(p)))
        .ok_or_else(not_a_run_folder)?;
    let found = colift::study::Setting::ALL
        .into_iter()
        .find(|s| s.folder() == setting);
    let (Some(setting), Ok(mut sc)) = (found, builtin(&scenario_name)) else {
        return Err(not_a_run_folder());
    };
    sc.plant = setting.plant;
    sc.design = setting.design;
    let _: PlantKind = sc.plant;
    let listed = sc
        .runs
        .iter()
        .map(|r| (r.label.clone(), format!("{}.csv", r.label), None))
        .collect();
    Ok((sc, listed))
}

/// The figure of a folder over `range`.
pub fn figure(folder: &Folder, range: Option<(Real, Real)>) -> Result<FigureData, Failure> {
    let sc = &folder.scenario;
    let mut runs = vec![];
    for (label, table, crossings) in &folder.runs {
        let spec = sc.runs.iter().find(|r| &r.label == label).ok_or_else(|| {
            bad(format!(
                "run `{label}` is not a run of scenario `{}`",
                sc.name
            ))
        })?;
        runs.push(FigureRun {
            label,
            controller: &spec.controller,
            table,
            crossings: crossings.as_deref(),
        });
    }
    FigureData::build(&FigureSpec {
        title: title_of(sc),
        scenario: sc,
        runs,
        range,
    })
    .map_err(|e| bad(format!("`--from`/`--to`: {e}")))
}

/// `simulate`'s figure: `dir/figures/<scenario>.png` and `.svg`, from the files just written.
pub fn simulate_figure(dir: &Path) -> Result<Vec<PathBuf>, Failure> {
    let folder = read_folder(dir).map_err(|e| match e {
        Failure::Input(e) | Failure::Internal(e) => internal(e),
    })?;
    let fig = figure(&folder, None).map_err(|e| match e {
        Failure::Input(e) | Failure::Internal(e) => internal(e),
    })?;
    let mut written = write_figure(
        &dir.join("figures").join(&folder.scenario.name),
        &fig,
        &[Format::Png, Format::Svg],
    )
    .map_err(internal)?;
    // With an estimator: each run's true and estimated states with the 95 % band.
    let runs = folder.runs.iter().map(|(l, t, _)| (l.as_str(), t));
    for (stem, fig) in colift::report::estimate_figures(&folder.scenario, runs).map_err(internal)? {
        let stem = dir.join("figures").join(stem);
        written.extend(write_figure(&stem, &fig, &[Format::Png, Format::Svg]).map_err(internal)?);
    }
    Ok(written)
}

/// `colift plot`.
pub fn plot(args: &PlotArgs) -> Result<(), Failure> {
    let from_ext = args
        .out
        .as_ref()
        .and_then(|p| p.extension())
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let format = match (args.format, from_ext.as_deref()) {
        (Some(f), None) => f.into(),
        (Some(f), Some(ext)) => {
            let f: Format = f.into();
            if f.extension() != ext {
                return Err(bad(format!(
                    "`--out` ends in .{ext} but `--format` is {}: give one, or make them agree",
                    f.extension()
                )));
            }
            f
        }
        (None, Some("png")) | (None, None) => Format::Png,
        (None, Some("svg")) => Format::Svg,
        (None, Some("pdf")) => Format::Pdf,
        (None, Some(ext)) => {
            return Err(bad(format!(
                "`--out` ends in .{ext}: allowed are .png, .svg, .pdf (or give `--format`)"
            )))
        }
    };
    for (flag, v) in [("--from", args.from), ("--to", args.to)] {
        if let Some(v) = v {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(format!(
                    "`{flag}` = {v}: must be a time of 0 s or later"
                )));
            }
        }
    }
    let folder = read_folder(&args.dir)?;
    let range = match (args.from, args.to) {
        (None, None) => None,
        (from, to) => Some((from.unwrap_or(0.0), to.unwrap_or(Real::INFINITY))),
    };
    let end = folder
        .runs
        .iter()
        .filter_map(|r| r.1.column("t").and_then(|t| t.last().copied()))
        .fold(0.0, Real::max);
    let range = range.map(|(a, b)| (a, if b.is_finite() { b } else { end.max(a) + 1e-9 }));
    let fig = figure(&folder, range)?;
    let path = match &args.out {
        Some(p) => p.clone(),
        None => {
            let mut stem = folder.scenario.name.clone();
            if let Some((a, b)) = range {
                stem.push_str(&format!(
                    "-{}-{}s",
                    colift::report::tick(a),
                    colift::report::tick(b.min(end))
                ));
            }
            args.dir
                .join("figures")
                .join(format!("{stem}.{}", format.extension()))
        }
    };
    if path.is_dir() {
        return Err(bad(format!(
            "`--out` = {}: is a folder; give a file name",
            path.display()
        )));
    }
    let stem = path.with_extension("");
    let written = write_figure(&stem, &fig, &[format]).map_err(internal)?;
    // `write_figure` names the file by the format; honour a different spelling of `--out`.
    if let Some(w) = written.first() {
        if *w != path {
            std::fs::rename(w, &path).map_err(internal)?;
        }
    }
    println!("wrote {}", path.display());
    if args.animate {
        let w = colift::animate::write_folder(
            &args.dir,
            &folder.scenario,
            &colift::animate::GifOptions::default(),
        )
        .map_err(|e| match e {
            // A run CSV that is not a run of the scenario: the folder's fault.
            e @ colift::animate::AnimateError::Csv { .. } => bad(e.to_string()),
            e => internal(e),
        })?;
        println!("{}", super::animate::describe(&w, &args.dir));
    }
    Ok(())
}
