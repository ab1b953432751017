//! Animations of runs (feature `animate`): the drones, cables, beam and ball drawn to scale
//! with the lift forces as arrows, the altitude references as markers, the ball red off the
//! beam and the events captioned; several runs side by side on one clock.
//!
//! One [`Scene`] (per frame, drawing primitives in world coordinates with named styles; see
//! [`scene`](Animation::scene) for the geometry) is built from the runs' samples and drawn
//! by two renderers of the same primitives:
//!
//! * a self-contained HTML page ([`page`]): the scene as JSON, the drawing code and the
//!   style sheet inline, nothing fetched; play, pause, speed, a time slider, and the runs'
//!   plots (ball `x`, altitudes, lift deviations) with a cursor at the current time;
//! * an animated GIF ([`gif_bytes`]): plotters' bitmap backend and the `gif` crate, a small
//!   fixed palette and frames that store only what changed.
//!
//! [`write_animation`] writes both, each atomically; [`write_study`] every experiment of a
//! reproduced study; [`read_samples`] reads a run back from its CSV file, so a run folder
//! can be animated without running it again.

mod csv;
mod html;
mod raster;
mod scene;

pub use csv::{crossings, read_samples, CsvError};
pub use html::page;
pub use raster::{frames_at, gif_bytes, panel_size, render_rgb, GifError, GifOptions};
pub use scene::{
    event_marks, Animation, Bodies, EventMark, Frame, Geometry, Point, RunInput, RunScene, Scene,
    SceneError, Shape, Style, View, BALL_CLIP, BALL_RADIUS, EVENT_CAPTION, LIFT_LENGTH, MAX_FRAMES,
    TEXT_SIZE,
};

use crate::report::write_atomic;
use crate::scenario::Scenario;
use crate::sim::Run;
use crate::study::{Progress, Study};
use std::path::{Path, PathBuf};

impl<'a> Animation<'a> {
    /// The animation of `runs` (label and run, with its samples: [`Run::samples`] is filled
    /// by `Simulator::run`, or by a [`crate::sim::Recorder`]) of scenario `sc`.
    pub fn of_scenario(title: String, sc: &'a Scenario, runs: &[(&'a str, &'a Run)]) -> Self {
        Animation {
            title,
            params: &sc.params,
            bounds: &sc.input_bounds,
            events: &sc.events,
            runs: runs
                .iter()
                .map(|&(label, run)| RunInput {
                    label,
                    samples: &run.samples,
                    crossings: &run.crossings,
                    stopped: None,
                })
                .collect(),
            // The scenario converted to a plant, so its model builds; without one, no
            // tensions are shown.
            tensions: crate::report::TensionColumns::of(sc).ok().flatten(),
        }
    }
}

/// Writes `dir/animation.html` and `.gif` from the run CSV files of a `simulate` folder
/// (`dir/<label>.csv` for each run of `sc`, in run order; a run without its file is left
/// out). The falls are found between samples ([`crossings`]).
pub fn write_folder(
    dir: &Path,
    sc: &Scenario,
    options: &GifOptions,
) -> Result<Written, AnimateError> {
    let layout = sc.layout();
    let mut runs: Vec<(String, Run)> = vec![];
    for spec in &sc.runs {
        let path = dir.join(format!("{}.csv", spec.label));
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(source) => return Err(AnimateError::Io { path, source }),
        };
        let samples = read_samples(&text, layout).map_err(|source| AnimateError::Csv {
            path: path.clone(),
            source,
        })?;
        let run = Run {
            crossings: crossings(&samples, layout, sc.params.half_length),
            final_state: samples.last().map(|s| s.x.clone()).unwrap_or_default(),
            final_time: samples.last().map_or(0.0, |s| s.t),
            final_sample: samples.len().checked_sub(1),
            ts: sc.ts,
            peak_ball: peak(&samples, layout),
            notes: vec![],
            stopped: None,
            samples,
        };
        runs.push((spec.label.clone(), run));
    }
    let refs: Vec<(&str, &Run)> = runs.iter().map(|(l, r)| (l.as_str(), r)).collect();
    let title = format!(
        "{}: plant {}, controllers designed on the {} model",
        sc.name,
        sc.plant.name(),
        format!("{:?}", sc.design).to_lowercase()
    );
    write_animation(
        &dir.join("animation"),
        &Animation::of_scenario(title, sc, &refs),
        options,
    )
}

/// The largest `|x|` over the samples, and when.
fn peak(samples: &[crate::sim::Sample], layout: crate::model::StateLayout) -> crate::sim::Peak {
    let i = layout.position(crate::model::Quantity::BallPosition);
    samples
        .iter()
        .fold(crate::sim::Peak { t: 0.0, value: 0.0 }, |p, s| {
            if s.x[i].abs() > p.value {
                crate::sim::Peak {
                    t: s.t,
                    value: s.x[i].abs(),
                }
            } else {
                p
            }
        })
}

/// Writes the animation of every experiment of every setting of `study` as
/// `dir/<figure stem>.html` and `.gif` (`fig3`, `fig5-exact`, ..., the figures' names).
pub fn write_study(
    study: &Study,
    dir: &Path,
    options: &GifOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<Vec<Written>, AnimateError> {
    let mut written = vec![];
    for set in &study.settings {
        for es in &set.scenarios {
            let stem = set.setting().figure_stem(es.experiment);
            progress(Progress {
                message: format!("animation {stem}"),
            });
            let runs: Vec<(&str, &Run)> = set
                .runs_of(es.experiment)
                .map(|r| (r.run.as_str(), &r.trajectory))
                .collect();
            let title = format!(
                "{}: plant {}, controllers designed on the {} model",
                es.scenario.name,
                set.plant.name(),
                format!("{:?}", set.design).to_lowercase()
            );
            let mut animation = Animation::of_scenario(title, &es.scenario, &runs);
            for (input, r) in animation.runs.iter_mut().zip(set.runs_of(es.experiment)) {
                input.stopped = r.stopped.as_deref();
            }
            written.push(write_animation(&dir.join(stem), &animation, options)?);
        }
    }
    Ok(written)
}

/// An animation that could not be made or written.
#[derive(Debug, thiserror::Error)]
pub enum AnimateError {
    /// The scene could not be built.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The GIF could not be made.
    #[error(transparent)]
    Gif(#[from] GifError),
    /// A run's CSV file is not a run of the scenario's layout.
    #[error("`{path}`: {source}")]
    Csv {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: CsvError,
    },
    /// The page could not be serialized.
    #[error("animation page: {0}")]
    Json(#[from] serde_json::Error),
    /// A file could not be written.
    #[error("cannot write `{path}`: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// What [`write_animation`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// The page.
    pub html: PathBuf,
    /// Its size, bytes.
    pub html_bytes: usize,
    /// The GIF.
    pub gif: PathBuf,
    /// Its size, bytes.
    pub gif_bytes: usize,
    /// Frames in the GIF.
    pub gif_frames: usize,
}

/// Writes `<stem>.html` and `<stem>.gif` (each atomically).
pub fn write_animation(
    stem: &Path,
    animation: &Animation,
    options: &GifOptions,
) -> Result<Written, AnimateError> {
    let scene = animation.scene()?;
    let html = page(&scene)?;
    let (gif, gif_frames) = gif_bytes(&scene, options)?;
    let paths = [stem.with_extension("html"), stem.with_extension("gif")];
    for (path, bytes) in paths.iter().zip([html.as_bytes(), &gif]) {
        write_atomic(path, bytes).map_err(|source| AnimateError::Io {
            path: path.clone(),
            source,
        })?;
    }
    let [html_path, gif_path] = paths;
    Ok(Written {
        html: html_path,
        html_bytes: html.len(),
        gif: gif_path,
        gif_bytes: gif.len(),
        gif_frames,
    })
}

#[cfg(test)]
mod tests;
