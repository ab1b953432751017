//! The progress bar of `simulate`: an [`Observer`] that advances an indicatif bar (on
//! stderr, only when stderr is a terminal) by the control steps of every run, with the
//! estimated time left.

use colift::sim::{Observer, Step};

/// Samples between two updates of the bar (an update is an atomic add; drawing is rate
/// limited by indicatif).
const EVERY: usize = 64;

/// Advances a bar over the steps of all runs of a scenario.
pub struct StepProgress {
    bar: Option<indicatif::ProgressBar>,
    pending: u64,
}

impl StepProgress {
    /// A bar over `steps` control steps, labelled `what`; none when stderr is not a terminal.
    pub fn new(steps: u64, what: &str) -> Self {
        use std::io::IsTerminal;
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::new(steps);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{msg} [{bar:40}] {percent:>3}% {elapsed_precise} elapsed, ETA {eta_precise}",
            ) {
                bar.set_style(style.progress_chars("=> "));
            }
            bar.set_message(what.to_string());
            bar
        });
        StepProgress { bar, pending: 0 }
    }

    /// Names the run now simulated.
    pub fn run(&mut self, label: &str) {
        if let Some(bar) = &self.bar {
            bar.set_message(label.to_string());
        }
    }

    /// Removes the bar.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

impl Observer for StepProgress {
    fn sample(&mut self, step: &Step<'_>) {
        self.pending += 1;
        if step.k % EVERY == 0 {
            if let Some(bar) = &self.bar {
                bar.inc(self.pending);
            }
            self.pending = 0;
        }
    }

    fn finish(&mut self, _end: &colift::sim::End<'_>) {
        if let Some(bar) = &self.bar {
            bar.inc(self.pending);
        }
        self.pending = 0;
    }
}
