//! Monte Carlo campaigns: every run (controller) of a scenario on many draws of its
//! uncertain plant, in parallel, reproducibly, in bounded memory.
//!
//! Randomness: the campaign seed `s` is the run seed of every sample. Sample `i` draws its
//! plant parameters from `Stream::new(s, i, "params")` ([`crate::scenario::distribution`])
//! and then runs as [`Scenario::run_sample`]`(.., i)` with the scenario's `seed` and
//! `[air].seed` both set to `s` and `[air]`'s sample set to `i`
//! ([`crate::scenario::AirSpec::sample`]): the turbulence (`"air.turbulence"`), the lift noise
//! (`"actuator-noise-<j>"`), the measurement noise (`"measurement-noise-<state>"`) and the
//! sensors' readings (`"sensor-noise-<name>"`, `"sensor-dropout-<name>"`) are
//! the streams `(s, i, name)` ([`Campaign::streams`] lists the ones a campaign uses). The
//! seeds a scenario file gives (`seed`, `[air].seed`) pick the realization of a plain
//! `colift simulate`; a campaign replaces them by its own, so sample `i` of a campaign
//! seeded `s` is exactly `colift simulate` of the drawn plant with `seed = s`,
//! `[air].seed = s`, run as sample `i`. Every
//! controller is designed once on the nominal scenario and runs on the same drawn plant of
//! each sample (paired comparison: every controller sees the same turbulence and noise
//! streams too). A sample's rows depend only on `(s, i)`, so
//! [`Campaign::run`] over any sample range, on any number of jobs, gives the same rows to the
//! bit; shards of disjoint ranges merge ([`merge`]) into the unsharded table.
//!
//! The engine: `jobs` workers on a rayon pool each build their controllers once and take
//! sample indices in increasing order from a shared counter; results come back over a
//! channel and are handed to the caller strictly in sample order through a reorder window
//! of [`RunOptions::window`] samples (a worker waits while its next index is that far ahead
//! of the next one to hand over), so memory does not grow with the number of samples.
//!
//! Per (sample, run) row ([`Row`], columns [`METRICS`]): the drawn parameters, whether the
//! ball left the beam, the number of crossings and the first one's time, peak `|x|`, time
//! off the beam (`Ts` times the samples with `|x| > L`), final and RMS altitude tracking
//! error, recovery (the longest settling time after a state event, `|x| < 0.1 m` and
//! `|z - z_ref| < 0.1 m` until the next event, censored at the window's length when it does
//! not settle), peak `|F|`, control effort `sum_k |U_k|^2 Ts`, lowest altitude, bound
//! excess, unsolved steps, the stop reason, and on the multibody plants the cable tensions:
//! the least tension of any cable over the run (`min_cable_tension_n`, N) and whether a
//! cable would have had to push (`cable_pushed`: 1 when a tension went below zero, where
//! the rigid-cable model does not hold, else 0), both from the scenario's
//! [`crate::sim::TensionWatch`] observing the run ([`Scenario::tension_watch`], every sample
//! and every accepted plant sub-step, in the sample's own wind); both are empty on the
//! linear plants, which have no cables to watch.

pub mod builtin;
pub mod figures;
pub mod report;
pub mod sketch;
pub mod stats;
pub mod table;

pub use report::{CampaignReport, Ecdf, Replay, ReportBuilder};
pub use sketch::{QuantileSketch, SortedSketch};
pub use table::{merge, read_dir, write_dir, CampaignMeta, Row, SeriesRow, METRICS};

use crate::control::Controller;
use crate::model::{Quantity, StateLayout};
use crate::report::MetricsAccumulator;
use crate::scenario::{Scenario, ScenarioError, Uncertainty, WorkLimits};
use crate::sim::{EventAction, Observer, Run, Step};
use crate::Real;
use std::collections::BTreeMap;
use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Condvar, Mutex};

/// Samples whose time series are kept for the percentile envelopes (the first ones by
/// index, so every sharding keeps the same set).
pub const SERIES_SAMPLES: u64 = 200;

/// A campaign: the nominal scenario, its uncertain parameters and the seed.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// The scenario with every distribution at its nominal value.
    pub scenario: Scenario,
    /// What is drawn per sample.
    pub uncertainty: Uncertainty,
    /// Campaign seed.
    pub seed: u64,
}

/// How to run a range of samples.
#[derive(Debug, Clone, Copy)]
pub struct RunOptions {
    /// Worker threads (at least 1).
    pub jobs: usize,
    /// Reorder window, samples (at least `jobs`).
    pub window: u64,
    /// Keep the time series of samples below this index ([`SERIES_SAMPLES`]).
    pub series_below: u64,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            jobs: 1,
            window: 64,
            series_below: SERIES_SAMPLES,
        }
    }
}

/// Everything one sample produced: one row per run, and the time series if kept.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleResult {
    /// Sample index.
    pub sample: u64,
    /// One row per run of the scenario, in run order.
    pub rows: Vec<Row>,
    /// Time series per run (empty unless the sample is below `series_below`).
    pub series: Vec<SeriesRow>,
}

/// Why a campaign could not run.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// The nominal scenario's controllers could not be built.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The caller's sink refused a result.
    #[error("{0}")]
    Sink(String),
}

impl Campaign {
    /// Runs samples `range` and hands each result to `sink` in increasing sample order.
    /// Identical results for any `options.jobs` and any split of a range into sub-ranges.
    pub fn run(
        &self,
        range: Range<u64>,
        options: &RunOptions,
        sink: &mut dyn FnMut(SampleResult) -> Result<(), String>,
    ) -> Result<(), CampaignError> {
        // Check the controllers once before any thread starts (the work limits are the
        // caller's: a campaign runs what it was allowed).
        self.controllers()?;
        let jobs = options.jobs.max(1);
        let window = options.window.max(jobs as u64);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(jobs)
            .build()
            .map_err(|e| CampaignError::Sink(format!("cannot start {jobs} threads: {e}")))?;
        let next = AtomicU64::new(range.start);
        let handed = Mutex::new(range.start);
        let moved = Condvar::new();
        let stop = AtomicBool::new(false);
        let (tx, rx) = std::sync::mpsc::channel::<SampleResult>();
        let mut failure = None;
        pool.in_place_scope(|scope| {
            for _ in 0..jobs {
                let tx = tx.clone();
                let (next, handed, moved, stop) = (&next, &handed, &moved, &stop);
                let end = range.end;
                scope.spawn(move |_| {
                    let Ok(mut controllers) = self.controllers() else {
                        return;
                    };
                    loop {
                        let i = next.fetch_add(1, Ordering::SeqCst);
                        if i >= end || stop.load(Ordering::SeqCst) {
                            return;
                        }
                        let mut h = handed.lock().expect("no worker panics holding it");
                        while i >= *h + window && !stop.load(Ordering::SeqCst) {
                            h = moved.wait(h).expect("no worker panics holding it");
                        }
                        drop(h);
                        let result = self.sample(&mut controllers, i, options.series_below);
                        if tx.send(result).is_err() {
                            return;
                        }
                    }
                });
            }
            drop(tx);
            let mut pending = BTreeMap::new();
            let mut want = range.start;
            for result in rx.iter() {
                pending.insert(result.sample, result);
                while let Some(r) = pending.remove(&want) {
                    if let Err(e) = sink(r) {
                        failure = Some(e);
                        stop.store(true, Ordering::SeqCst);
                    }
                    want += 1;
                    *handed.lock().expect("no worker panics holding it") = want;
                    moved.notify_all();
                }
                if failure.is_some() {
                    break;
                }
            }
            stop.store(true, Ordering::SeqCst);
            moved.notify_all();
        });
        match failure {
            Some(e) => Err(CampaignError::Sink(e)),
            None if next.load(Ordering::SeqCst) < range.end && range.start < range.end => Err(
                CampaignError::Sink("a worker could not build its controllers".into()),
            ),
            None => Ok(()),
        }
    }

    /// Every run's controller, designed on the nominal scenario.
    fn controllers(&self) -> Result<Vec<Box<dyn Controller>>, ScenarioError> {
        Ok(self.scenario.prepare(&WorkLimits::unlimited())?.controllers)
    }

    /// Collects [`Campaign::run`] over `range` (for tests and small campaigns).
    pub fn collect(
        &self,
        range: Range<u64>,
        options: &RunOptions,
    ) -> Result<Vec<SampleResult>, CampaignError> {
        let mut out = vec![];
        self.run(range, options, &mut |r| {
            out.push(r);
            Ok(())
        })?;
        Ok(out)
    }

    /// The plant scenario of sample `i`: the nominal with the draws written in, and the draws.
    pub fn plant_of(&self, i: u64) -> (Scenario, Vec<Real>, Result<(), String>) {
        let draws = self.uncertainty.draw(self.seed, i);
        let mut plant = self.scenario.clone();
        plant.seed = self.seed;
        // The filters know the plant no better than the controllers' design: their model is
        // the nominal scenario's parameters, not the drawn ones (a built-in sets it already).
        if let Some(e) = &mut plant.estimator {
            e.model.get_or_insert_with(|| self.scenario.params.clone());
        }
        if let Some(air) = &mut plant.air {
            air.seed = self.seed;
            air.sample = i;
        }
        let applied = self
            .uncertainty
            .apply(&mut plant, &draws)
            .and_then(|()| plant.validate().map_err(|e| e.to_string()));
        (plant, draws, applied)
    }

    /// The random streams a sample uses, by name: `params` always, then the turbulence,
    /// the lift noise of each drone, the measurement noise of each state and each sensor's
    /// noise and (with a dropout probability) dropouts, when the scenario has them (every
    /// one opened at `(seed, sample)`).
    pub fn streams(&self) -> Vec<String> {
        let sc = &self.scenario;
        let mut out = vec![crate::scenario::distribution::PARAMS_STREAM.to_string()];
        if sc.air.as_ref().is_some_and(|a| a.turbulence.is_some()) {
            out.push(crate::air::wind::TURBULENCE_STREAM.into());
        }
        for (j, d) in sc.actuator.iter().enumerate() {
            if d.noise_sd > 0.0 {
                out.push(format!("actuator-noise-{}", j + 1));
            }
        }
        let names = sc.layout().state_names();
        for (i, &s) in sc.measurement.iter().enumerate() {
            if s > 0.0 {
                out.push(format!("measurement-noise-{}", names[i]));
            }
        }
        for c in sc.sensor_channels().unwrap_or_default() {
            let name = c.sensor.to_string();
            out.push(format!("sensor-noise-{name}"));
            if c.dropout > 0.0 {
                out.push(format!("sensor-dropout-{name}"));
            }
        }
        out
    }

    /// Runs every controller on sample `i`'s plant.
    fn sample(
        &self,
        controllers: &mut [Box<dyn Controller>],
        i: u64,
        series_below: u64,
    ) -> SampleResult {
        let (plant, draws, applied) = self.plant_of(i);
        let layout = plant.layout();
        let mut rows = vec![];
        let mut series = vec![];
        for (run_index, (c, spec)) in controllers.iter_mut().zip(&self.scenario.runs).enumerate() {
            let mut row = Row {
                sample: i,
                run: spec.label.clone(),
                params: draws.clone(),
                values: vec![None; METRICS.len()],
                stop: None,
            };
            if let Err(e) = &applied {
                row.stop = Some(format!("draw refused: {e}"));
                rows.push(row);
                continue;
            }
            let mut metrics = MetricsAccumulator::new(layout, &plant.input_bounds);
            let mut extra = Extra::new(&plant, i < series_below);
            let mut watch = match plant.tension_watch() {
                Ok(w) => w,
                Err(e) => {
                    row.stop = Some(format!("not run: {e}"));
                    rows.push(row);
                    continue;
                }
            };
            let mut observers: Vec<&mut dyn Observer> = vec![&mut metrics, &mut extra];
            if let Some(w) = watch.as_mut() {
                observers.push(w);
            }
            match plant.run_sample(c.as_mut(), &mut observers, i) {
                Ok(run) => {
                    let m = metrics.finish(&run);
                    let tension = watch.as_ref().map(|w| w.summary());
                    row.values = table::metric_values(&m, &extra.finish(&run), tension);
                    row.stop = run.stopped.as_ref().map(|s| s.to_string());
                    for (k, point) in extra.series.iter().enumerate() {
                        series.push(SeriesRow {
                            sample: i,
                            run: run_index,
                            k: k as u64,
                            values: point.clone(),
                        });
                    }
                }
                Err(e) => row.stop = Some(format!("not run: {e}")),
            }
            rows.push(row);
        }
        SampleResult {
            sample: i,
            rows,
            series,
        }
    }
}

/// The metrics of a run that [`crate::report::Metrics`] does not hold, streamed.
pub(crate) struct Extra {
    layout: StateLayout,
    ts: Real,
    half: Real,
    off_samples: u64,
    steps: u64,
    tracking_sq: Real,
    effort: Real,
    peak_force: Real,
    /// Windows `(from, until)` after each state event.
    windows: Vec<(Real, Real)>,
    /// Per window: the time of the last unsettled sample, whether the last one was.
    last_bad: Vec<Option<Real>>,
    last_state_bad: Vec<bool>,
    seen: Vec<bool>,
    keep: bool,
    series: Vec<Vec<Real>>,
}

/// What [`Extra`] measured.
pub(crate) struct ExtraValues {
    pub off_beam: Real,
    pub rms_tracking: Real,
    pub effort: Real,
    pub peak_force: Real,
    pub recovery: Option<Real>,
    pub final_time: Real,
    pub stopped: bool,
}

impl Extra {
    fn new(sc: &Scenario, keep: bool) -> Self {
        let mut windows = vec![];
        for (j, e) in sc.events.iter().enumerate() {
            if let EventAction::SetState { .. } = e.action {
                let until = sc.events.get(j + 1).map_or(sc.duration, |n| n.t);
                if until > e.t + 1e-9 {
                    windows.push((e.t, until));
                }
            }
        }
        let n = windows.len();
        Extra {
            layout: sc.layout(),
            ts: sc.ts,
            half: sc.params.half_length,
            off_samples: 0,
            steps: 0,
            tracking_sq: 0.0,
            effort: 0.0,
            peak_force: 0.0,
            windows,
            last_bad: vec![None; n],
            last_state_bad: vec![false; n],
            seen: vec![false; n],
            keep,
            series: vec![],
        }
    }

    fn finish(&self, run: &Run) -> ExtraValues {
        let recovery = self
            .windows
            .iter()
            .enumerate()
            .map(|(w, &(from, until))| {
                if !self.seen[w] || self.last_state_bad[w] {
                    until - from
                } else {
                    self.last_bad[w].map_or(0.0, |t| t + self.ts - from)
                }
            })
            .reduce(Real::max);
        let steps = self.steps.max(1) as Real;
        ExtraValues {
            off_beam: self.off_samples as Real * self.ts,
            rms_tracking: (self.tracking_sq / steps).sqrt(),
            effort: self.effort,
            peak_force: self.peak_force,
            recovery,
            final_time: run.final_time,
            stopped: run.stopped.is_some(),
        }
    }
}

impl Observer for Extra {
    fn sample(&mut self, s: &Step<'_>) {
        let l = self.layout;
        let x = s.x[l.position(Quantity::BallPosition)];
        self.off_samples += u64::from(x.abs() > self.half);
        self.steps += 1;
        let n = l.n_drones;
        let mut sq = 0.0;
        let mut settled = x.abs() < 0.1;
        for i in 0..n {
            let k = l.position(Quantity::Altitude(i));
            let e = s.x[k] - s.x_ref[k];
            sq += e * e;
            settled &= e.abs() < 0.1;
        }
        self.tracking_sq += sq / n as Real;
        let u2: Real = s.u.iter().map(|u| u * u).sum();
        self.effort += u2 * self.ts;
        self.peak_force = s.u.iter().fold(self.peak_force, |m, u| m.max(u.abs()));
        for (w, &(from, until)) in self.windows.iter().enumerate() {
            if s.t >= from - 1e-9 && s.t < until - 1e-9 {
                self.seen[w] = true;
                self.last_state_bad[w] = !settled;
                if !settled {
                    self.last_bad[w] = Some(s.t);
                }
            }
        }
        if self.keep {
            let mut v = Vec::with_capacity(1 + n);
            v.push(x);
            v.extend((0..n).map(|i| s.x[l.position(Quantity::Altitude(i))]));
            self.series.push(v);
        }
    }
}
