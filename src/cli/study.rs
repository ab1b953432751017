//! The study-level commands: `compare` (the experiments on the physical plant), `bench`
//! (the study's Table II), `reproduce` (the report) and `sweep-slack`; each calls
//! [`colift::study`] and prints.

use super::{flag_error, internal, Failure, Setup, Softening};
use colift::report::output::OutputDir;
use colift::study::{
    self, claims_short, compare_markdown, runs_table, write_json, write_run_csvs, Progress,
    Setting, SlackSweep, StudyOptions, Table2,
};
use std::path::Path;

/// A progress bar over `len` units; each [`Progress`] report advances it.
fn progress(len: usize) -> Result<indicatif::ProgressBar, Failure> {
    let bar = indicatif::ProgressBar::new(len as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg:>24} [{bar:40}] {pos}/{len}")
            .map_err(internal)?,
    );
    Ok(bar)
}

/// The callback that advances `bar`.
fn advance(bar: &indicatif::ProgressBar) -> impl FnMut(Progress) + '_ {
    move |p| {
        bar.set_message(p.message);
        bar.inc(1);
    }
}

/// The output folder `target`, locked and staged; what was cleaned up is printed as a note.
fn begin(target: &Path) -> Result<OutputDir, Failure> {
    let folder = OutputDir::begin(target)?;
    for note in folder.notes() {
        eprintln!("note: {note}");
    }
    Ok(folder)
}

fn failed(e: study::StudyError) -> Failure {
    match e {
        study::StudyError::Scenario(e) => e.into(),
        e => internal(e),
    }
}

pub(super) fn compare(out: &Path) -> Result<(), Failure> {
    let options = StudyOptions {
        settings: Setting::ALL.to_vec(),
        timing_repeat: 0,
        slips: false,
    };
    let bar = progress(options.work())?;
    let study = study::reproduce(&options, &mut advance(&bar)).map_err(failed)?;
    bar.finish_and_clear();
    let folder = begin(&out.join("compare"))?;
    let dir = folder.path();
    write_run_csvs(&study.settings, dir).map_err(failed)?;
    let md = compare_markdown(&study.settings);
    colift::report::write_atomic(&dir.join("compare.md"), md.as_bytes()).map_err(internal)?;
    write_json(&dir.join("compare.json"), &study.settings).map_err(failed)?;
    let dir = folder.target().to_path_buf();
    folder.commit()?;
    println!(
        "The study's claims in each setting (plant/design model): reproduced yes, partly or no\n"
    );
    print!("{}", study::verdicts_by_setting(&study.settings));
    println!(
        "\nThe statements, colift's figures and why: {}",
        dir.join("compare.md").display()
    );
    println!("\nEvery run\n");
    print!("{}", runs_table(&study.settings));
    println!("\nwrote {}", dir.display());
    Ok(())
}

pub(super) fn bench(repeat: usize, out: &Path) -> Result<(), Failure> {
    let bar = progress(2 * repeat)?;
    let t2 = Table2::measure(repeat, &mut advance(&bar)).map_err(failed)?;
    bar.finish_and_clear();
    let folder = begin(&out.join("bench"))?;
    let dir = folder.path();
    colift::report::write_atomic(&dir.join("table2.md"), t2.markdown().as_bytes())
        .map_err(internal)?;
    write_json(&dir.join("table2.json"), &t2).map_err(failed)?;
    let dir = folder.target().to_path_buf();
    folder.commit()?;
    println!("{}\n", t2.legend());
    print!("{}", t2.table());
    println!("\nwrote {}", dir.display());
    Ok(())
}

pub(super) fn reproduce(out: &Path, repeat: usize, animate: bool) -> Result<(), Failure> {
    let started = std::time::Instant::now();
    let options = StudyOptions {
        timing_repeat: repeat,
        ..StudyOptions::default()
    };
    let figures = options.settings.len() * study::Experiment::ALL.len();
    let animations = if animate { figures } else { 0 };
    let bar = progress(options.work() + figures + animations)?;
    let study = study::reproduce(&options, &mut advance(&bar)).map_err(failed)?;
    // Built in `out/.reproduce.staging-PID`, then each of its entries (REPORT.md,
    // summary.json, runs/, figures/) renamed into `out`: `out` is shared with other commands.
    let folder = OutputDir::begin_contents(out, "reproduce")?;
    for note in folder.notes() {
        eprintln!("note: {note}");
    }
    study
        .write_figures(folder.path(), &mut advance(&bar))
        .map_err(failed)?;
    let animated = if animate {
        super::animate::study(&study, folder.path(), &mut advance(&bar))?
    } else {
        vec![]
    };
    bar.finish_and_clear();
    study.write(folder.path()).map_err(failed)?;
    folder.commit()?;
    println!(
        "The study's claims on its own model (full report: {})\n",
        out.join("REPORT.md").display()
    );
    if let Some(set) = study.settings.first() {
        print!("{}", claims_short(&set.claims));
    }
    if let Some(t2) = &study.timing {
        println!("\nTable II: {}\n", t2.legend());
        print!("{}", t2.table());
    }
    if !animated.is_empty() {
        let kb = |n: usize| n.div_ceil(1024);
        println!(
            "\n{} animations in {}: {} KB of HTML, {} KB of GIF",
            animated.len(),
            out.join("animations").display(),
            kb(animated.iter().map(|w| w.html_bytes).sum()),
            kb(animated.iter().map(|w| w.gif_bytes).sum())
        );
    }
    println!(
        "\n{} figures, {} runs; {:.1} s",
        study.figures.len() * 2,
        study.settings.iter().map(|s| s.runs.len()).sum::<usize>(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

pub(super) fn sweep_slack(setup: &Setup, out: &Path) -> Result<(), Failure> {
    let options = &setup.overrides();
    let cases = study::SweepSoftening::cases().len();
    let bar = progress(cases)?;
    // A scenario error names the flag that caused it (`--ball`, `--ts`), as `simulate` does.
    let sweep: SlackSweep =
        study::sweep_slack(options, &mut advance(&bar)).map_err(|e| match e {
            study::StudyError::Scenario(e) => flag_error(e, setup, &Softening::default()),
            e => internal(e),
        })?;
    bar.finish_and_clear();
    let table = sweep.table();
    let folder = begin(&out.join("sweep-slack"))?;
    let dir = folder.path();
    colift::report::write_atomic(&dir.join("sweep.md"), table.markdown().as_bytes())
        .map_err(internal)?;
    write_json(&dir.join("sweep.json"), &sweep).map_err(failed)?;
    let dir = folder.target().to_path_buf();
    folder.commit()?;
    let plant = options.plant.unwrap_or_default().name();
    println!("MPC ball-bound softening, fig3 and fig5 on the {plant} plant (err: final max |z - z_ref|; off: time with |x| > L; min z: lowest altitude)\n");
    print!("{table}");
    println!("\nwrote {}", dir.display());
    Ok(())
}
