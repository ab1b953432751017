//! `montecarlo_raw(scenario, samples, seed, ...)`: a Monte Carlo campaign on the library's
//! engine ([`colift::campaign::Campaign::run`]) for the sample range `start..stop` of a
//! campaign of `samples`, with the GIL released. The scenario is resolved as `colift
//! montecarlo` resolves it (a built-in campaign, a built-in scenario with nothing drawn, a
//! scenario file with distributions), or is TOML text or a dict. The rows come back as
//! columns in the order of the CLI's `samples.csv` (`sample, run, <parameters>, <metrics>,
//! stop`), handed to `colift._montecarlo`, which makes them a `SampleTable`.
//!
//! Sample `i` of a campaign seeded `s` depends only on `(s, i)` (the campaign module's
//! documentation lists its random streams), so any split of a range gives the same rows.

use crate::errors;
use colift::campaign::{
    builtin as campaign_builtin, Campaign, CampaignError, RunOptions, METRICS, SERIES_SAMPLES,
};
use colift::scenario::{
    self, builtin as scenario_builtin, parse_uncertain, LoadError, ScenarioError, ScenarioFile,
    Uncertainty, WorkLimits, ALLOW_LARGE_OPTION, MAX_INTEGRATION_STEPS,
};
use colift::sim::SampleClock;
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::Path;

/// Most samples of one campaign (the CLI's limit: sample indices stay exact).
pub const MAX_SAMPLES: u64 = 1 << 40;

/// Most worker threads.
pub const MAX_JOBS: usize = 1024;

/// The scenario error behind a text's load error, for `.value` / `.allowed`.
fn detail(text: &str, limits: &WorkLimits) -> Option<ScenarioError> {
    let file: ScenarioFile = toml::from_str(text).ok()?;
    file.to_scenario_with(limits).err()
}

fn from_text(
    py: Python<'_>,
    name: &str,
    text: &str,
    from_dict: bool,
    limits: &WorkLimits,
) -> PyResult<(scenario::Scenario, Uncertainty)> {
    parse_uncertain(name, text, limits).map_err(|e| {
        let d = detail(text, limits);
        errors::load(py, &e, from_dict, d.as_ref())
    })
}

/// The campaign of a scenario argument (see the module documentation).
fn resolve(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    seed: u64,
    limits: &WorkLimits,
) -> PyResult<Campaign> {
    let pair = |(scenario, uncertainty)| Campaign {
        scenario,
        uncertainty,
        seed,
    };
    if obj.downcast::<PyDict>().is_ok() {
        let text = crate::simulate::dict_to_toml(py, obj)?;
        return from_text(py, "<dict>", &text, true, limits).map(pair);
    }
    let path = if let Ok(s) = obj.extract::<String>() {
        if campaign_builtin::names().contains(&s) {
            return campaign_builtin::builtin(&s, seed).map_err(|e| errors::scenario(py, &e));
        }
        if scenario::BUILTINS.contains(&s.as_str()) {
            let sc = scenario_builtin(&s).map_err(|e| errors::scenario(py, &e))?;
            return Ok(pair((sc, Uncertainty::default())));
        }
        if s.contains('\n') || s.contains('=') {
            return from_text(py, "<string>", &s, false, limits).map(pair);
        }
        std::path::PathBuf::from(s)
    } else {
        let os = py.import("os")?;
        if !obj.is_instance(&os.getattr("PathLike")?)? {
            return Err(pyo3::exceptions::PyTypeError::new_err(format!(
                "scenario: a built-in campaign ({}), a built-in scenario ({}), a path, TOML text or a dict, not {}",
                campaign_builtin::names().join(", "),
                scenario::BUILTINS.join(", "),
                obj.get_type().name()?
            )));
        }
        os.call_method1("fspath", (obj,))?.extract()?
    };
    load_path(py, &path, limits).map(pair)
}

fn load_path(
    py: Python<'_>,
    path: &Path,
    limits: &WorkLimits,
) -> PyResult<(scenario::Scenario, Uncertainty)> {
    if !path.is_file() {
        return Err(pyo3::exceptions::PyFileNotFoundError::new_err(format!(
            "scenario `{}`: no such file, and not a built-in campaign ({}), a built-in scenario ({}) or TOML text",
            path.display(),
            campaign_builtin::names().join(", "),
            scenario::BUILTINS.join(", ")
        )));
    }
    let text = std::fs::read_to_string(path).map_err(|e| {
        pyo3::exceptions::PyOSError::new_err(format!("scenario `{}`: {e}", path.display()))
    })?;
    let name = path.display().to_string();
    parse_uncertain(&name, &text, limits).map_err(|e| {
        let d = match &e {
            LoadError::Invalid { .. } => detail(&text, limits),
            LoadError::Io { .. } => None,
        };
        errors::load(py, &e, false, d.as_ref())
    })
}

fn bad_int(py: Python<'_>, key: &str, value: u64, allowed: &str) -> PyErr {
    errors::value_error(
        py,
        format!("`{key}` = {value}: allowed {allowed}"),
        Some(key),
        value.into_pyobject(py).ok().map(|v| v.into_any().unbind()),
        Some(allowed),
    )
}

/// The rows of a range as columns.
#[derive(Default)]
struct Columns {
    sample: Vec<i64>,
    run: Vec<String>,
    params: Vec<Vec<f64>>,
    metrics: Vec<Vec<f64>>,
    stop: Vec<Option<String>>,
    // The kept time series (as `series.csv`): sample, run, k, t, then x, z1, .., zn.
    s_sample: Vec<i64>,
    s_run: Vec<String>,
    s_k: Vec<i64>,
    s_t: Vec<f64>,
    s_values: Vec<Vec<f64>>,
}

/// Runs samples `start..stop` of a campaign of `samples`; returns a dict (see
/// `colift._montecarlo`).
#[pyfunction]
#[pyo3(signature = (scenario, samples, *, seed = 1, jobs = None, start = 0, stop = None, allow_large = false, series = false))]
#[allow(clippy::too_many_arguments)]
pub fn montecarlo_raw<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    samples: u64,
    seed: u64,
    jobs: Option<usize>,
    start: u64,
    stop: Option<u64>,
    allow_large: bool,
    series: bool,
) -> PyResult<Bound<'py, PyDict>> {
    if samples == 0 || samples > MAX_SAMPLES {
        return Err(bad_int(
            py,
            "samples",
            samples,
            &format!("from 1 to {MAX_SAMPLES}"),
        ));
    }
    let stop = stop.unwrap_or(samples);
    if stop > samples {
        return Err(bad_int(
            py,
            "stop",
            stop,
            &format!("from `start` ({start}) to `samples` ({samples})"),
        ));
    }
    if start > stop {
        return Err(bad_int(
            py,
            "start",
            start,
            &format!("from 0 to `stop` ({stop})"),
        ));
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = jobs.unwrap_or(cores);
    if jobs == 0 || jobs > MAX_JOBS {
        return Err(bad_int(
            py,
            "jobs",
            jobs as u64,
            &format!("from 1 to {MAX_JOBS}"),
        ));
    }
    let limits = WorkLimits::allowing_large(allow_large);
    let campaign = resolve(py, scenario, seed, &limits)?;
    let per_sample = campaign
        .scenario
        .check_work(&limits)
        .map_err(|e| errors::scenario(py, &e))?;
    let n = stop - start;
    let total = per_sample.integration_steps.saturating_mul(n);
    if total > MAX_INTEGRATION_STEPS && !allow_large {
        return Err(errors::value_error(
            py,
            format!(
                "`samples`: {n} samples x {} plant sub-steps = {total} sub-steps, above the limit of {MAX_INTEGRATION_STEPS}; use fewer samples, a range (`start`, `stop`), or allow it (`allow_large=True`, the CLI's {ALLOW_LARGE_OPTION})",
                per_sample.integration_steps
            ),
            Some("samples"),
            n.into_pyobject(py).ok().map(|v| v.into_any().unbind()),
            Some(&format!(
                "at most {MAX_INTEGRATION_STEPS} plant sub-steps over the range"
            )),
        ));
    }
    let np = campaign.uncertainty.params.len();
    let n_drones = campaign.scenario.params.n_drones();
    let mut cols = Columns {
        params: vec![vec![]; np],
        metrics: vec![vec![]; METRICS.len()],
        s_values: vec![vec![]; 1 + n_drones],
        ..Columns::default()
    };
    let options = RunOptions {
        jobs,
        // The time series of the first SERIES_SAMPLES samples, as the CLI keeps them.
        series_below: if series { SERIES_SAMPLES } else { 0 },
        ..RunOptions::default()
    };
    let labels: Vec<String> = campaign
        .scenario
        .runs
        .iter()
        .map(|r| r.label.clone())
        .collect();
    let clock = SampleClock::new(campaign.scenario.ts);
    let mut interrupted: Option<PyErr> = None;
    let outcome = py.allow_threads(|| {
        campaign.run(start..stop, &options, &mut |r| {
            // Ctrl-C in a notebook or a script: checked between samples (the main thread
            // only; elsewhere this is a no-op).
            if let Err(e) = Python::with_gil(|py| py.check_signals()) {
                interrupted = Some(e);
                return Err("interrupted".into());
            }
            for row in r.rows {
                cols.sample.push(row.sample as i64);
                cols.run.push(row.run);
                for (c, v) in cols.params.iter_mut().zip(&row.params) {
                    c.push(*v);
                }
                for (c, v) in cols.metrics.iter_mut().zip(&row.values) {
                    c.push(v.unwrap_or(f64::NAN));
                }
                cols.stop.push(row.stop);
            }
            for p in r.series {
                cols.s_sample.push(p.sample as i64);
                cols.s_run.push(labels[p.run].clone());
                cols.s_k.push(p.k as i64);
                cols.s_t.push(clock.time(p.k as usize));
                for (c, v) in cols.s_values.iter_mut().zip(&p.values) {
                    c.push(*v);
                }
            }
            Ok(())
        })
    });
    if let Some(e) = interrupted {
        return Err(e);
    }
    outcome.map_err(|e| match e {
        CampaignError::Scenario(s) => errors::scenario(py, &s),
        CampaignError::Sink(m) => errors::numerical_error(py, m),
    })?;
    let keys: Vec<String> = campaign
        .uncertainty
        .params
        .iter()
        .map(|p| p.key.clone())
        .collect();
    let d = PyDict::new(py);
    d.set_item("name", &campaign.scenario.name)?;
    d.set_item("description", &campaign.scenario.description)?;
    d.set_item("half_length", campaign.scenario.params.half_length)?;
    d.set_item("seed", seed)?;
    d.set_item("samples", samples)?;
    d.set_item("start", start)?;
    d.set_item("stop", stop)?;
    d.set_item("runs", &labels)?;
    d.set_item("parameters", &keys)?;
    d.set_item(
        "metrics",
        METRICS.iter().map(|(n, _)| *n).collect::<Vec<_>>(),
    )?;
    d.set_item(
        "metric_docs",
        METRICS.iter().map(|(_, m)| *m).collect::<Vec<_>>(),
    )?;
    d.set_item("streams", campaign.streams())?;
    d.set_item("sample", PyArray1::from_vec(py, cols.sample))?;
    d.set_item("run", cols.run)?;
    let params = PyDict::new(py);
    for (k, c) in keys.iter().zip(cols.params) {
        params.set_item(k, PyArray1::from_vec(py, c))?;
    }
    d.set_item("param_columns", params)?;
    let metrics = PyDict::new(py);
    for ((name, _), c) in METRICS.iter().zip(cols.metrics) {
        metrics.set_item(*name, PyArray1::from_vec(py, c))?;
    }
    d.set_item("metric_columns", metrics)?;
    d.set_item("stop_reason", cols.stop)?;
    if series {
        let sd = PyDict::new(py);
        sd.set_item("sample", PyArray1::from_vec(py, cols.s_sample))?;
        sd.set_item("run", cols.s_run)?;
        sd.set_item("k", PyArray1::from_vec(py, cols.s_k))?;
        sd.set_item("t", PyArray1::from_vec(py, cols.s_t))?;
        let names = std::iter::once("x".to_string()).chain((1..=n_drones).map(|i| format!("z{i}")));
        for (name, c) in names.zip(cols.s_values) {
            sd.set_item(name, PyArray1::from_vec(py, c))?;
        }
        d.set_item("series", sd)?;
        d.set_item("series_below", SERIES_SAMPLES)?;
    }
    Ok(d)
}
