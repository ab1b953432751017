//! `--animate` on `simulate` and `reproduce`: the runs as a self-contained HTML page and a
//! GIF ([`colift::animate`]).

use super::{internal, Failure};
use colift::animate::{write_animation, Animation, GifOptions, Written};
use colift::scenario::Scenario;
use colift::sim::{Observer, Recorder, Run, Step};
use std::path::Path;

/// The runs of a `simulate --animate`, with their samples (memory grows with the runs;
/// nothing is kept without `--animate`).
pub(super) struct Recorded {
    on: bool,
    runs: Vec<(String, Run)>,
}

/// Keeps every step when animating, nothing otherwise.
pub(super) struct MaybeRecorder(Option<Recorder>);

impl Observer for MaybeRecorder {
    fn sample(&mut self, step: &Step<'_>) {
        if let Some(r) = &mut self.0 {
            r.sample(step);
        }
    }
}

impl Recorded {
    pub(super) fn new(on: bool) -> Self {
        Recorded { on, runs: vec![] }
    }

    /// The observer of the next run.
    pub(super) fn recorder(&self) -> MaybeRecorder {
        MaybeRecorder(self.on.then(Recorder::default))
    }

    /// Keeps `run` with the samples its recorder saw.
    pub(super) fn keep(&mut self, label: &str, run: &Run, recorder: MaybeRecorder) {
        if let Some(r) = recorder.0 {
            let mut run = run.clone();
            run.samples = r.samples;
            self.runs.push((label.to_string(), run));
        }
    }

    /// Writes `dir/animation.html` and `.gif` when animating.
    pub(super) fn write(&self, sc: &Scenario, dir: &Path) -> Result<Option<Written>, Failure> {
        if !self.on {
            return Ok(None);
        }
        let runs: Vec<(&str, &Run)> = self.runs.iter().map(|(l, r)| (l.as_str(), r)).collect();
        let title = format!(
            "{}: plant {}, controllers designed on the {} model",
            sc.name,
            sc.plant.name(),
            format!("{:?}", sc.design).to_lowercase()
        );
        let mut animation = Animation::of_scenario(title, sc, &runs);
        let stopped: Vec<Option<String>> = self
            .runs
            .iter()
            .map(|(_, r)| r.stopped.as_ref().map(|s| s.to_string()))
            .collect();
        for (input, why) in animation.runs.iter_mut().zip(&stopped) {
            input.stopped = why.as_deref();
        }
        let w = write_animation(&dir.join("animation"), &animation, &GifOptions::default())
            .map_err(internal)?;
        Ok(Some(w))
    }
}

/// `animation: DIR/animation.html (312 KB), DIR/animation.gif (640 KB, 250 frames)`.
pub(super) fn describe(w: &Written, dir: &Path) -> String {
    let name = |p: &Path| {
        dir.join(p.file_name().unwrap_or_default())
            .display()
            .to_string()
    };
    format!(
        "animation: {} ({} KB), {} ({} KB, {} frames)",
        name(&w.html),
        w.html_bytes.div_ceil(1024),
        name(&w.gif),
        w.gif_bytes.div_ceil(1024),
        w.gif_frames
    )
}

/// Writes every experiment of `study` as `dir/animations/<figure stem>.html` and `.gif`.
pub(super) fn study(
    study: &colift::study::Study,
    dir: &Path,
    progress: &mut dyn FnMut(colift::study::Progress),
) -> Result<Vec<Written>, Failure> {
    colift::animate::write_study(
        study,
        &dir.join("animations"),
        &GifOptions::default(),
        progress,
    )
    .map_err(internal)
}
