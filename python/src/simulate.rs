//! `simulate(scenario)`: a built-in name, a scenario file path, TOML text or a dict, with
//! the command line's overrides (`plant`, `design`, `ts`, `ball`, `allow_large`). The runs
//! go with the GIL released; each run's steps are recorded into flat arrays (sample times on
//! the grid, as the CSV prints them) and handed to `colift._simulation`, which makes them
//! `RunResult`s (numpy arrays, a pandas DataFrame shaped like the CLI's CSV, the outcome).

use crate::arrays::{table, to_py1};
use crate::errors;
use crate::mpc::status_name;
use colift::control::StepStatus;
use colift::model::{Ball, Quantity, Variant};
use colift::scenario::{
    self, LoadError, PlantKind, Scenario, ScenarioError, ScenarioFile, WorkLimits,
};
use colift::sim::{Observer, Run, SampleClock, Step, StopReason};
use colift::study::SweepOptions;
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::PathBuf;

/// Where a scenario comes from.
enum Source {
    Builtin(String),
    File(PathBuf),
    Text {
        name: String,
        text: String,
        from_dict: bool,
    },
}

/// The string keys of a dict with their values, `None` values left out (`None` means "the
/// default"), in the dict's order.
fn entries<'py>(
    py: Python<'py>,
    d: &Bound<'py, PyDict>,
    key: &str,
) -> PyResult<Vec<(String, String, Bound<'py, PyAny>)>> {
    let mut out = vec![];
    for (k, val) in d.iter() {
        let name: String = k.extract().map_err(|_| {
            errors::value_error(
                py,
                format!("scenario dict: key {k} at `{key}` is not a string"),
                Some(key),
                None,
                Some("string keys"),
            )
        })?;
        if val.is_none() {
            continue;
        }
        let path = if key.is_empty() {
            name.clone()
        } else {
            format!("{key}.{name}")
        };
        out.push((name, path, val));
    }
    Ok(out)
}

/// A dict that is a section (a distribution, `{"dist": ..}`, is written inline, as
/// scenario files write it).
fn is_section(v: &Bound<'_, PyAny>) -> bool {
    v.downcast::<PyDict>()
        .is_ok_and(|d| !d.contains("dist").unwrap_or(false))
}

/// A list of sections (`[[runs]]`, `[[events]]`).
fn sections<'py>(v: &Bound<'py, PyAny>) -> Option<Vec<Bound<'py, PyAny>>> {
    use pyo3::types::PyTuple;
    if !(v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>()) {
        return None;
    }
    let items: Vec<Bound<'py, PyAny>> = v.try_iter().ok()?.collect::<PyResult<_>>().ok()?;
    (!items.is_empty() && items.iter().all(is_section)).then_some(items)
}

/// A dict as a TOML table, in the dict's order: dicts are sub-tables, lists of dicts arrays
/// of tables, the rest values.
fn fill_table(
    py: Python<'_>,
    d: &Bound<'_, PyDict>,
    key: &str,
    table: &mut toml_edit::Table,
) -> PyResult<()> {
    for (name, path, val) in entries(py, d, key)? {
        let item = if is_section(&val) {
            let mut sub = toml_edit::Table::new();
            fill_table(py, val.downcast::<PyDict>()?, &path, &mut sub)?;
            toml_edit::Item::Table(sub)
        } else if let Some(items) = sections(&val) {
            let mut array = toml_edit::ArrayOfTables::new();
            for (i, x) in items.iter().enumerate() {
                let mut sub = toml_edit::Table::new();
                fill_table(
                    py,
                    x.downcast::<PyDict>()?,
                    &format!("{path}[{i}]"),
                    &mut sub,
                )?;
                array.push(sub);
            }
            toml_edit::Item::ArrayOfTables(array)
        } else {
            toml_edit::Item::Value(to_toml(py, &val, &path)?)
        };
        table.insert(&name, item);
    }
    Ok(())
}

/// A Python value as a TOML value (dicts as inline tables, lists, tuples, str, bool, int,
/// float, numpy scalars and arrays).
fn to_toml(py: Python<'_>, v: &Bound<'_, PyAny>, key: &str) -> PyResult<toml_edit::Value> {
    use pyo3::types::{PyBool, PyFloat, PyInt, PyString, PyTuple};
    use toml_edit::Value;
    if let Ok(d) = v.downcast::<PyDict>() {
        let mut t = toml_edit::InlineTable::new();
        for (name, path, val) in entries(py, d, key)? {
            t.insert(&name, to_toml(py, &val, &path)?);
        }
        return Ok(Value::InlineTable(t));
    }
    if v.is_instance_of::<PyBool>() {
        return Ok(Value::from(v.extract::<bool>()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(Value::from(v.extract::<i64>()?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(Value::from(v.extract::<f64>()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(Value::from(v.extract::<String>()?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut array = toml_edit::Array::new();
        for (i, x) in v.try_iter()?.enumerate() {
            array.push(to_toml(py, &x?, &format!("{key}[{i}]"))?);
        }
        return Ok(Value::Array(array));
    }
    // numpy scalars and arrays.
    if v.hasattr("tolist")? {
        let plain = v.call_method0("tolist")?;
        if !plain.is(v) {
            return to_toml(py, &plain, key);
        }
    }
    Err(errors::value_error(
        py,
        format!(
            "scenario dict: `{key}` has a value of type {} that TOML cannot hold",
            v.get_type().name()?
        ),
        Some(key),
        Some(v.clone().unbind()),
        Some("dict, list, str, bool, int or float"),
    ))
}

/// A scenario dict as TOML text, in the dict's order (`None` values left out; the order
/// matters to a campaign, which draws its parameters in the order given).
pub fn dict_to_toml(py: Python<'_>, obj: &Bound<'_, PyAny>) -> PyResult<String> {
    let mut doc = toml_edit::DocumentMut::new();
    fill_table(py, obj.downcast::<PyDict>()?, "", doc.as_table_mut())?;
    Ok(doc.to_string())
}

fn source(py: Python<'_>, obj: &Bound<'_, PyAny>) -> PyResult<Source> {
    if obj.downcast::<PyDict>().is_ok() {
        let text = dict_to_toml(py, obj)?;
        return Ok(Source::Text {
            name: "<dict>".into(),
            text,
            from_dict: true,
        });
    }
    if let Ok(s) = obj.extract::<String>() {
        if scenario::BUILTINS.contains(&s.as_str()) {
            return Ok(Source::Builtin(s));
        }
        if s.contains('\n') || s.contains('=') {
            return Ok(Source::Text {
                name: "<string>".into(),
                text: s,
                from_dict: false,
            });
        }
        return Ok(Source::File(PathBuf::from(s)));
    }
    let os = py.import("os")?;
    if obj.is_instance(&os.getattr("PathLike")?)? {
        let p: PathBuf = os.call_method1("fspath", (obj,))?.extract()?;
        return Ok(Source::File(p));
    }
    Err(pyo3::exceptions::PyTypeError::new_err(format!(
        "scenario: a built-in name ({}), a path, TOML text or a dict, not {}",
        scenario::BUILTINS.join(", "),
        obj.get_type().name()?
    )))
}

/// The scenario error behind a load error, for `.value` / `.allowed`.
fn detail(text: &str, limits: &WorkLimits) -> Option<ScenarioError> {
    let file: ScenarioFile = toml::from_str(text).ok()?;
    file.to_scenario_with(limits).err()
}

fn load(py: Python<'_>, src: &Source, limits: &WorkLimits) -> PyResult<Scenario> {
    match src {
        Source::Builtin(name) => scenario::builtin(name).map_err(|e| errors::scenario(py, &e)),
        Source::File(path) => {
            if !path.exists() {
                return Err(pyo3::exceptions::PyFileNotFoundError::new_err(format!(
                    "scenario `{}`: no such file, and not a built-in ({}) or TOML text",
                    path.display(),
                    scenario::BUILTINS.join(", ")
                )));
            }
            scenario::load_with(path, limits).map_err(|e| {
                let d = match &e {
                    LoadError::Invalid { .. } => std::fs::read_to_string(path)
                        .ok()
                        .and_then(|t| detail(&t, limits)),
                    LoadError::Io { .. } => None,
                };
                errors::load(py, &e, false, d.as_ref())
            })
        }
        Source::Text {
            name,
            text,
            from_dict,
        } => scenario::parse_with(name, text, limits).map_err(|e| {
            let d = detail(text, limits);
            errors::load(py, &e, *from_dict, d.as_ref())
        }),
    }
}

fn choice<T: Copy>(
    py: Python<'_>,
    key: &str,
    given: Option<&str>,
    table: &[(&str, T)],
) -> PyResult<Option<T>> {
    let Some(g) = given else { return Ok(None) };
    match table.iter().find(|(n, _)| *n == g) {
        Some((_, v)) => Ok(Some(*v)),
        None => {
            let names: Vec<&str> = table.iter().map(|(n, _)| *n).collect();
            Err(errors::value_error(
                py,
                format!("`{key}` = {g:?}: must be one of {}", names.join(", ")),
                Some(key),
                Some(g.into_pyobject(py)?.into_any().unbind()),
                Some(&names.join(", ")),
            ))
        }
    }
}

/// Every control step of a run in flat arrays.
#[derive(Default)]
struct Recorder {
    clock: Option<SampleClock>,
    t: Vec<f64>,
    k: Vec<i64>,
    x: Vec<f64>,
    u: Vec<f64>,
    x_ref: Vec<f64>,
    status: Vec<StepStatus>,
    iterations: Vec<i64>,
    violation: Vec<f64>,
    hard: Vec<i8>,
    step_ns: Vec<u64>,
}

impl Observer for Recorder {
    fn sample(&mut self, s: &Step<'_>) {
        let clock = self.clock.expect("clock");
        self.t.push(clock.time(s.k));
        self.k.push(s.k as i64);
        self.x.extend_from_slice(s.x);
        self.u.extend_from_slice(s.u);
        self.x_ref.extend_from_slice(s.x_ref);
        self.status.push(s.info.status);
        self.iterations.push(s.info.iterations as i64);
        self.violation.push(s.info.predicted_violation);
        self.hard.push(match s.info.hard_feasible {
            Some(true) => 1,
            Some(false) => 0,
            None => -1,
        });
        self.step_ns.push(s.step_ns);
    }
}

fn stop_dict<'py>(py: Python<'py>, s: &StopReason) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("message", s.to_string())?;
    d.set_item("t", s.t())?;
    match s {
        StopReason::Diverged {
            state,
            name,
            value,
            bound,
            ..
        } => {
            d.set_item("kind", "diverged")?;
            d.set_item("state", *state)?;
            d.set_item("name", name)?;
            d.set_item("value", *value)?;
            d.set_item("bound", *bound)?;
        }
        StopReason::PlantFailed { error, .. } => {
            d.set_item("kind", "plant_failed")?;
            d.set_item("error", error.to_string())?;
        }
        StopReason::Inconsistent { error, .. } => {
            d.set_item("kind", "inconsistent")?;
            d.set_item("error", error.to_string())?;
        }
    }
    Ok(d)
}

fn run_dict<'py>(
    py: Python<'py>,
    sc: &Scenario,
    label: &str,
    rec: Recorder,
    run: &Run,
) -> PyResult<Bound<'py, PyDict>> {
    let layout = sc.layout();
    let (nx, nu) = (layout.n_states(), layout.n_inputs());
    let n = rec.t.len();
    let d = PyDict::new(py);
    d.set_item("label", label)?;
    d.set_item("t", to_py1(py, &rec.t))?;
    d.set_item("k", PyArray1::from_vec(py, rec.k))?;
    d.set_item("x", table(py, rec.x, n, nx))?;
    d.set_item("u", table(py, rec.u, n, nu))?;
    d.set_item("x_ref", table(py, rec.x_ref, n, nx))?;
    d.set_item(
        "status",
        rec.status
            .iter()
            .map(|s| status_name(*s))
            .collect::<Vec<_>>(),
    )?;
    d.set_item("iterations", PyArray1::from_vec(py, rec.iterations))?;
    d.set_item("predicted_violation", to_py1(py, &rec.violation))?;
    d.set_item("hard_feasible", PyArray1::from_vec(py, rec.hard))?;
    d.set_item("step_ns", PyArray1::from_vec(py, rec.step_ns))?;
    d.set_item("final_state", to_py1(py, &run.final_state))?;
    let clock = SampleClock::new(run.ts);
    d.set_item(
        "final_time",
        run.final_sample.map_or(run.final_time, |k| clock.time(k)),
    )?;
    d.set_item("final_sample", run.final_sample)?;
    let last = if n > 0 { Some((n - 1) as usize) } else { None };
    d.set_item("end_row", last.is_some() && run.final_sample != last)?;
    d.set_item(
        "crossings",
        run.crossings
            .iter()
            .map(|c| (c.t, c.side))
            .collect::<Vec<_>>(),
    )?;
    d.set_item("peak_ball", (run.peak_ball.t, run.peak_ball.value))?;
    d.set_item(
        "notes",
        run.notes
            .iter()
            .map(|n| (n.t, n.at_start, n.change.clone()))
            .collect::<Vec<_>>(),
    )?;
    d.set_item(
        "stopped",
        run.stopped.as_ref().map(|s| stop_dict(py, s)).transpose()?,
    )?;
    Ok(d)
}

/// Runs a scenario; returns a dict (see `colift._simulation`).
#[pyfunction]
#[pyo3(signature = (scenario, *, plant = None, design = None, ts = None, ball = None, allow_large = false))]
pub fn simulate_raw<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    plant: Option<&str>,
    design: Option<&str>,
    ts: Option<f64>,
    ball: Option<&str>,
    allow_large: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let limits = WorkLimits::allowing_large(allow_large);
    let src = source(py, scenario)?;
    let mut sc = load(py, &src, &limits)?;
    let options = SweepOptions {
        plant: choice(
            py,
            "plant",
            plant,
            &[
                ("discrete", PlantKind::Discrete),
                ("paper-linear", PlantKind::PaperLinear),
                ("paper-nonlinear", PlantKind::PaperNonlinear),
                ("exact", PlantKind::Exact),
            ],
        )?,
        design: choice(
            py,
            "design",
            design,
            &[("paper", Variant::Paper), ("exact", Variant::Exact)],
        )?,
        ts,
        ball: choice(
            py,
            "ball",
            ball,
            &[("sliding", Ball::Sliding), ("rolling", Ball::Rolling)],
        )?,
    };
    if let Some(t) = ts {
        if !(t.is_finite() && t > 0.0) {
            return Err(errors::value_error(
                py,
                format!("`ts` = {t}: must be finite and > 0"),
                Some("ts"),
                Some(t.into_pyobject(py)?.into_any().unbind()),
                Some("finite and > 0"),
            ));
        }
    }
    options.apply(&mut sc);
    let sc = sc;
    let results = py.allow_threads(|| -> Result<Vec<(Recorder, Run)>, ScenarioError> {
        let prepared = sc.prepare(&limits)?;
        let mut out = vec![];
        for mut c in prepared.controllers {
            let mut rec = Recorder {
                clock: Some(SampleClock::new(sc.ts)),
                ..Default::default()
            };
            let run = sc.run_observed(c.as_mut(), &mut [&mut rec])?;
            out.push((rec, run));
        }
        Ok(out)
    });
    let results = results.map_err(|e| errors::scenario(py, &e))?;
    let layout = sc.layout();
    let d = PyDict::new(py);
    d.set_item("name", &sc.name)?;
    d.set_item("description", &sc.description)?;
    d.set_item("plant", sc.plant.name())?;
    d.set_item(
        "design",
        match sc.design {
            Variant::Paper => "paper",
            Variant::Exact => "exact",
        },
    )?;
    d.set_item("ts", sc.ts)?;
    d.set_item("duration", sc.duration)?;
    d.set_item("half_length", sc.params.half_length)?;
    d.set_item("state_names", layout.state_names())?;
    d.set_item("input_names", layout.input_names())?;
    d.set_item("reading_order", layout.reading_order())?;
    d.set_item(
        "altitudes",
        (0..layout.n_drones)
            .map(|i| layout.position(Quantity::Altitude(i)))
            .collect::<Vec<_>>(),
    )?;
    let runs = PyList::empty(py);
    for ((rec, run), spec) in results.into_iter().zip(&sc.runs) {
        runs.append(run_dict(py, &sc, &spec.label, rec, &run)?)?;
    }
    d.set_item("runs", runs)?;
    Ok(d)
}
