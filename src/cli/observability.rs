//! `colift observability FILE [--json]`: the observability of a scenario's sensor set on its
//! design model ([`colift::estimate::observability`]): rank, unobservable directions named
//! by state with their modes, the Gramian's condition and weakest direction, per drone what
//! its own sensors observe, and the minimal sensor sets (observable, detectable) among the
//! scenario's sensors.

use super::{input, scenario_by_name_or_file, Failure};
use colift::estimate::{
    minimal_sensor_sets, observability, ObservabilityReport, Requirement, SensorSet, Unobservable,
    DEFAULT_GRAMIAN_HORIZON, MAX_CANDIDATES,
};
use colift::report::Table;
use colift::scenario::WorkLimits;
use colift::Real;
use serde_json::{json, Value};

fn modes(u: &Unobservable) -> String {
    u.modes
        .iter()
        .map(|z| {
            if z.im.abs() < 1e-12 {
                format!("{:.4}", z.re)
            } else {
                format!(
                    "{:.4} {} {:.4}i",
                    z.re,
                    if z.im < 0.0 { "-" } else { "+" },
                    z.im.abs()
                )
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn verdict(u: &Unobservable) -> &'static str {
    if u.observable() {
        "observable"
    } else if u.detectable {
        "detectable (unobservable modes stable)"
    } else {
        "not detectable"
    }
}

fn unobservable_json(u: &Unobservable) -> Value {
    json!({
        "rank": u.rank,
        "observable": u.observable(),
        "detectable": u.detectable,
        "directions": u.directions.iter().map(|d| json!({
            "text": d.to_string(),
            "states": d.states(),
            "vector": d.vector,
        })).collect::<Vec<_>>(),
        "modes": u.modes.iter().map(|z| [z.re, z.im]).collect::<Vec<_>>(),
    })
}

/// The command.
pub(crate) fn run(scenario: &str, json_out: bool) -> Result<(), Failure> {
    let sc = scenario_by_name_or_file(scenario, &WorkLimits::default())?;
    if sc.sensors.is_empty() {
        return Err(input(anyhow::anyhow!(
            "scenario `{}` has no sensors: add `[[sensor]]` tables (kind, drone, sigma, rate, \
             latency, dropout)",
            sc.name
        )));
    }
    let (set, left_out) = sc.sensor_set()?;
    let design = sc.design(sc.ts)?;
    let report = observability(&design.discrete, &set).map_err(input)?;
    let minimal = |need| -> Result<Option<Vec<SensorSet>>, Failure> {
        if set.len() > MAX_CANDIDATES || set.is_empty() {
            return Ok(None);
        }
        Ok(Some(
            minimal_sensor_sets(&design.discrete, &set, need).map_err(input)?,
        ))
    };
    let observable_sets = minimal(Requirement::Observable)?;
    let detectable_sets = minimal(Requirement::Detectable)?;
    if json_out {
        let sets = |s: &Option<Vec<SensorSet>>| {
            s.as_ref()
                .map(|v| v.iter().map(|s| s.names()).collect::<Vec<_>>())
        };
        let g = &report.gramian;
        let value = json!({
            "scenario": sc.name,
            "design": format!("{:?}", sc.design).to_lowercase(),
            "ts": sc.ts,
            "n_states": report.n_states,
            "sensors": report.sensors,
            "left_out": left_out,
            "team": unobservable_json(&report.team),
            "gramian": {
                "horizon": g.horizon,
                "max_eigenvalue": g.max_eigenvalue,
                "min_eigenvalue": g.min_eigenvalue,
                "condition": g.condition,
                "weakest": g.weakest.to_string(),
            },
            "per_drone": report.per_drone.iter().map(|l| json!({
                "drone": l.drone,
                "sensors": l.sensors,
                "unobservable": unobservable_json(&l.unobservable),
            })).collect::<Vec<_>>(),
            "minimal_observable_sets": sets(&observable_sets),
            "minimal_detectable_sets": sets(&detectable_sets),
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&value).map_err(super::internal)?
        );
        return Ok(());
    }
    print!(
        "{}",
        text(
            &sc.name,
            &format!("{:?}", sc.design).to_lowercase(),
            sc.ts,
            &report,
            &left_out,
            &observable_sets,
            &detectable_sets
        )
    );
    Ok(())
}

fn text(
    name: &str,
    design: &str,
    ts: Real,
    r: &ObservabilityReport,
    left_out: &[String],
    observable_sets: &Option<Vec<SensorSet>>,
    detectable_sets: &Option<Vec<SensorSet>>,
) -> String {
    let mut s = String::new();
    s += &format!(
        "scenario `{name}`: {} sensors [{}] on the {design} design model at Ts = {ts} s ({} states)\n",
        r.sensors.len(),
        r.sensors.join(", "),
        r.n_states
    );
    if !left_out.is_empty() {
        s += &format!(
            "left out of the linear analysis: {} (a load cell reads a constraint force, not a state)\n",
            left_out.join(", ")
        );
    }
    s += &format!(
        "\nteam: rank {} of {}: {}\n",
        r.team.rank,
        r.n_states,
        verdict(&r.team)
    );
    for d in &r.team.directions {
        s += &format!("  unobservable direction: {d}\n");
    }
    if !r.team.modes.is_empty() {
        s += &format!("  modes of A on them: {}\n", modes(&r.team));
    }
    let g = &r.gramian;
    s += &format!(
        "Gramian over {} samples ({} s): condition {}, weakest direction {}\n",
        g.horizon,
        g.horizon as Real * ts,
        g.condition
            .map_or("infinite (singular)".into(), |c| format!("{c:.3e}")),
        g.weakest
    );
    if g.horizon != DEFAULT_GRAMIAN_HORIZON {
        s += "  (not the default horizon)\n";
    }
    let mut table = Table::new([
        "drone",
        "own sensors",
        "rank",
        "verdict",
        "unobservable directions",
    ]);
    for l in &r.per_drone {
        let dirs: Vec<String> = l
            .unobservable
            .directions
            .iter()
            .map(|d| d.to_string())
            .collect();
        table.row([
            l.drone.to_string(),
            if l.sensors.is_empty() {
                "-".into()
            } else {
                l.sensors.join(", ")
            },
            format!("{} of {}", l.unobservable.rank, r.n_states),
            verdict(&l.unobservable).to_string(),
            if dirs.is_empty() {
                "-".into()
            } else {
                dirs.join("; ")
            },
        ]);
    }
    s += &format!("\nper drone, its own sensors alone:\n{table}");
    for (what, sets) in [
        ("observable", observable_sets),
        ("detectable", detectable_sets),
    ] {
        match sets {
            None => {
                s += &format!(
                "\nminimal {what} sets: not enumerated ({} candidates; at most {MAX_CANDIDATES})\n",
                r.sensors.len()
            )
            }
            Some(v) if v.is_empty() => {
                s += &format!("\nminimal {what} sets among these sensors: none\n")
            }
            Some(v) => {
                s += &format!("\nminimal {what} sets among these sensors ({}):\n", v.len());
                for set in v {
                    s += &format!("  {{{}}}\n", set.names().join(", "));
                }
            }
        }
    }
    s
}

/// The measurement log of run `label` of `sc` (`None` without sensors), writing
/// `dir/measurements/<label>.csv` (sample 0 of the scenario's seed, as the run itself).
pub(crate) fn measurement_log(
    sc: &colift::scenario::Scenario,
    dir: &std::path::Path,
    label: &str,
) -> Result<Option<colift::sim::MeasurementLog<colift::report::AtomicFile>>, Failure> {
    let Some(suite) = sc.sensor_suite(0)? else {
        return Ok(None);
    };
    let folder = dir.join("measurements");
    std::fs::create_dir_all(&folder).map_err(super::internal)?;
    let file = colift::report::AtomicFile::create(&folder.join(format!("{label}.csv")))
        .map_err(super::internal)?;
    let n_inputs = sc.layout().n_drones;
    Ok(Some(
        colift::sim::MeasurementLog::new(suite, file, sc.ts, n_inputs).map_err(super::internal)?,
    ))
}
