//! `colift montecarlo FILE|BUILTIN --samples N --seed S [--jobs J] [--shard K/M] [--out DIR]`
//! and `colift montecarlo merge DIR... --out DIR`: Monte Carlo campaigns on the library's
//! engine ([`colift::campaign`]), the table streamed to CSV and Parquet, the report beside it.

use super::{input, internal, Failure};
use colift::campaign::table::{ParamMeta, FORMAT};
use colift::campaign::{
    builtin, table::TableWriter, Campaign, CampaignMeta, CampaignReport, ReportBuilder, RunOptions,
    SampleResult,
};
use colift::report::output::{self, OutputDir};
use colift::report::write_atomic;
use colift::scenario::{
    builtin as scenario_builtin, load_uncertain, Uncertainty, WorkLimits, ALLOW_LARGE_OPTION,
    BUILTINS, MAX_INTEGRATION_STEPS,
};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Most samples of one campaign under any allowance (sample indices stay exact and the
/// per-sample table stays within reach of a spreadsheet tool's reader).
pub const MAX_SAMPLES: u64 = 1 << 40;

/// Arguments of `colift montecarlo`.
#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct MonteCarlo {
    #[command(subcommand)]
    merge: Option<MergeCommand>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(clap::Subcommand, Debug)]
enum MergeCommand {
    /// Merge shards of one campaign (disjoint sample ranges) and recompute the report.
    Merge {
        /// Campaign folders written by `colift montecarlo --shard K/M`.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output folder of the merged campaign.
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(clap::Args, Debug)]
struct RunArgs {
    /// A scenario file with distributions, a built-in campaign (fig5-uncertain,
    /// fig5-spread-5/10/20, fig5-turbulence-light/moderate/severe, fig5-uncertain-sensors,
    /// fig5-hover-sensors, hover-uncertain-sensors) or a built-in scenario
    /// (fig3, fig4, fig5: nothing drawn).
    scenario: Option<String>,
    /// Number of samples.
    #[arg(long)]
    samples: Option<u64>,
    /// Campaign seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads [default: the cores available].
    #[arg(long)]
    jobs: Option<usize>,
    /// Run only shard K of M (1-based): samples floor((K-1) N / M) .. floor(K N / M).
    #[arg(long)]
    shard: Option<String>,
    /// Output folder [default: out/montecarlo/<name>, with `-shard-K-of-M` for a shard].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run even when the work estimate is above the limits.
    #[arg(long)]
    allow_large: bool,
    /// Measure samples per second on 1 job and on `--jobs` (no files written).
    #[arg(long)]
    bench: bool,
}

/// Runs the command.
pub fn run(args: MonteCarlo) -> Result<(), Failure> {
    match args.merge {
        Some(MergeCommand::Merge { dirs, out }) => merge(&dirs, &out),
        None => campaign(args.run),
    }
}

fn campaign(a: RunArgs) -> Result<(), Failure> {
    let Some(name) = a.scenario.clone() else {
        return Err(input(anyhow::anyhow!(
            "a scenario file or built-in campaign is required: `colift montecarlo FILE|BUILTIN --samples N --seed S`"
        )));
    };
    let Some(samples) = a.samples else {
        return Err(input(anyhow::anyhow!(
            "`--samples` is required (a number of samples, 1 to {MAX_SAMPLES})"
        )));
    };
    if samples == 0 || samples > MAX_SAMPLES {
        return Err(input(anyhow::anyhow!(
            "`--samples` = {samples}: allowed from 1 to {MAX_SAMPLES}"
        )));
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = a.jobs.unwrap_or(cores);
    if jobs == 0 || jobs > 1024 {
        return Err(input(anyhow::anyhow!(
            "`--jobs` = {jobs}: allowed from 1 to 1024"
        )));
    }
    let range = match &a.shard {
        None => 0..samples,
        Some(s) => shard_range(s, samples)?,
    };
    let limits = WorkLimits::allowing_large(a.allow_large);
    let campaign = resolve(&name, a.seed, &limits)?;
    let per_sample = campaign.scenario.check_work(&limits)?;
    let total = per_sample
        .integration_steps
        .saturating_mul(range.end - range.start);
    if total > MAX_INTEGRATION_STEPS && !a.allow_large {
        return Err(input(anyhow::anyhow!(
            "`--samples` = {samples}: {} samples x {} plant sub-steps = {total} sub-steps, above the limit of {MAX_INTEGRATION_STEPS}; use fewer samples, shards, or allow it ({ALLOW_LARGE_OPTION})",
            range.end - range.start,
            per_sample.integration_steps
        )));
    }
    if a.bench {
        return bench(&campaign, range, jobs);
    }
    let sc = &campaign.scenario;
    let out = a.out.clone().unwrap_or_else(|| {
        let base = PathBuf::from(sc.output.as_deref().unwrap_or("out")).join("montecarlo");
        match &a.shard {
            None => base.join(&sc.name),
            Some(s) => base.join(format!("{}-shard-{}", sc.name, s.replace('/', "-of-"))),
        }
    });
    output::probe(&out)?;
    let meta = meta_of(&campaign, &range);
    let folder = OutputDir::begin(&out)?;
    for note in folder.notes() {
        eprintln!("note: {note}");
    }
    let mut writer = TableWriter::new(folder.path(), &meta).map_err(internal)?;
    let bar = progress(range.end - range.start);
    let started = Instant::now();
    // Rows go to the files as they come, in sample order; the report keeps counts, sums and
    // sketches (ReportBuilder) and reads the rows back from samples.csv for what needs a
    // second pass, so memory does not grow with the samples.
    let mut builder = ReportBuilder::new(&meta);
    let options = RunOptions {
        jobs,
        ..RunOptions::default()
    };
    campaign
        .run(range.clone(), &options, &mut |r| {
            writer.write(&r).map_err(|e| e.to_string())?;
            if let Some(b) = &bar {
                b.inc(1);
            }
            builder.add(&r);
            Ok(())
        })
        .map_err(internal)?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let elapsed = started.elapsed().as_secs_f64();
    writer.finish().map_err(internal)?;
    let report = finish_report(folder.path(), &meta, &builder)?;
    folder.commit()?;
    print_summary(&report);
    let n = (range.end - range.start) as f64;
    println!(
        "\n{n} samples x {} runs in {elapsed:.2} s on {jobs} jobs: {:.1} samples/s\nwrote {}",
        sc.runs.len(),
        n / elapsed.max(1e-9),
        out.display()
    );
    Ok(())
}

/// The campaign of a name: a built-in campaign, a built-in scenario (nothing drawn), or a
/// scenario file with distributions (errors at file:line:column).
fn resolve(name: &str, seed: u64, limits: &WorkLimits) -> Result<Campaign, Failure> {
    let path = Path::new(name);
    if name.ends_with(".toml") || name.contains(std::path::MAIN_SEPARATOR) || path.exists() {
        if path.is_dir() {
            return Err(input(anyhow::anyhow!(
                "`{name}` is a directory, not a scenario file"
            )));
        }
        let (scenario, uncertainty) = load_uncertain(path, limits).map_err(input)?;
        return Ok(Campaign {
            scenario,
            uncertainty,
            seed,
        });
    }
    if BUILTINS.contains(&name) {
        return Ok(Campaign {
            scenario: scenario_builtin(name)?,
            uncertainty: Uncertainty::default(),
            seed,
        });
    }
    Ok(builtin::builtin(name, seed)?)
}

/// `K/M` with `1 <= K <= M <= samples`: samples `floor((K-1) N / M) .. floor(K N / M)`.
fn shard_range(s: &str, n: u64) -> Result<std::ops::Range<u64>, Failure> {
    let parsed = s
        .split_once('/')
        .and_then(|(k, m)| Some((k.trim().parse::<u64>().ok()?, m.trim().parse::<u64>().ok()?)));
    match parsed {
        Some((k, m)) if k >= 1 && k <= m && m <= n => {
            let at = |j: u64| ((j as u128 * n as u128) / m as u128) as u64;
            Ok(at(k - 1)..at(k))
        }
        _ => Err(input(anyhow::anyhow!(
            "`--shard` = {s:?}: K/M with 1 <= K <= M <= --samples ({n}), e.g. 1/4"
        ))),
    }
}

/// The campaign's description for `campaign.json`.
fn meta_of(c: &Campaign, range: &std::ops::Range<u64>) -> CampaignMeta {
    CampaignMeta {
        format: FORMAT.into(),
        scenario: colift::scenario::ScenarioFile::from_scenario(&c.scenario),
        seed: c.seed,
        start: range.start,
        end: range.end,
        series_below: RunOptions::default().series_below,
        parameters: c
            .uncertainty
            .params
            .iter()
            .map(|p| ParamMeta {
                key: p.key.clone(),
                dist: p.dist,
            })
            .collect(),
        streams: c.streams(),
    }
}

/// A progress bar with rate and ETA on stderr, when stderr is a terminal.
fn progress(len: u64) -> Option<indicatif::ProgressBar> {
    if !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "[{bar:40}] {pos}/{len} samples, {per_sec}, ETA {eta}",
    ) {
        bar.set_style(style);
    }
    Some(bar)
}

/// Writes REPORT.md, report.json and the figures of a campaign into `dir`, whose
/// `samples.csv` (complete) the report's second passes read back line by line.
fn finish_report(
    dir: &Path,
    meta: &CampaignMeta,
    builder: &ReportBuilder,
) -> Result<CampaignReport, Failure> {
    let report = builder
        .finish(&mut |visit| {
            colift::campaign::table::for_each_sample(dir, meta, false, &mut |r| {
                visit(&r.rows);
                Ok(())
            })
            .map_err(|e| e.to_string())
        })
        .map_err(|e| internal(anyhow::anyhow!("the report's pass over the table: {e}")))?;
    write_atomic(&dir.join("REPORT.md"), report.markdown().as_bytes()).map_err(internal)?;
    let json = serde_json::to_string_pretty(&report).map_err(internal)?;
    write_atomic(&dir.join("report.json"), json.as_bytes()).map_err(internal)?;
    let ecdf = builder.ecdf(colift::campaign::report::ECDF_POINTS);
    colift::campaign::figures::write(&dir.join("figures"), meta, &report, &ecdf)
        .map_err(internal)?;
    Ok(report)
}

fn print_summary(report: &CampaignReport) {
    for r in &report.runs {
        println!(
            "{}: P(ball leaves the beam) = {:.4} [{:.4}, {:.4}] ({} of {} samples)",
            r.run, r.p_fall.estimate, r.p_fall.low, r.p_fall.high, r.falls, r.n
        );
    }
    for c in &report.claims {
        println!("claim: {}: {} ({})", c.claim, c.verdict, c.evidence);
    }
}

fn merge(dirs: &[PathBuf], out: &Path) -> Result<(), Failure> {
    for d in dirs {
        if !d.join("campaign.json").is_file() {
            return Err(input(anyhow::anyhow!(
                "`{}` is not a campaign folder (no campaign.json)",
                d.display()
            )));
        }
    }
    output::probe(out)?;
    // The shards streamed in sample order, one sample in memory at a time.
    let (meta, order) = colift::campaign::table::merge_plan(dirs).map_err(input)?;
    let folder = OutputDir::begin(out)?;
    let mut writer = TableWriter::new(folder.path(), &meta).map_err(internal)?;
    let mut builder = ReportBuilder::new(&meta);
    for d in &order {
        let shard = colift::campaign::table::read_meta(d).map_err(input)?;
        let mut failed = None;
        let read = colift::campaign::table::for_each_sample(d, &shard, true, &mut |r| {
            if let Err(e) = writer.write(&r) {
                let text = e.to_string();
                failed = Some(e);
                return Err(text);
            }
            builder.add(&r);
            Ok(())
        });
        if let Some(e) = failed {
            return Err(internal(e));
        }
        read.map_err(input)?;
    }
    writer.finish().map_err(internal)?;
    let report = finish_report(folder.path(), &meta, &builder)?;
    folder.commit()?;
    print_summary(&report);
    println!(
        "merged {} folders, samples {}..{}\nwrote {}",
        dirs.len(),
        meta.start,
        meta.end,
        out.display()
    );
    Ok(())
}

/// User CPU seconds of this process (`/proc/self/stat`, clock ticks of 100 Hz).
fn user_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    Some(utime / 100.0)
}

/// `--bench`: the same samples on 1 job and on `jobs`, wall and user CPU time, no files.
fn bench(c: &Campaign, range: std::ops::Range<u64>, jobs: usize) -> Result<(), Failure> {
    let n = (range.end - range.start) as f64;
    let mut times = vec![];
    let mut first: Option<Vec<SampleResult>> = None;
    for j in [1, jobs] {
        let cpu0 = user_cpu_seconds();
        let t0 = Instant::now();
        let results = c
            .collect(
                range.clone(),
                &RunOptions {
                    jobs: j,
                    ..RunOptions::default()
                },
            )
            .map_err(internal)?;
        let wall = t0.elapsed().as_secs_f64();
        let cpu = cpu0.zip(user_cpu_seconds()).map(|(a, b)| b - a);
        match &first {
            None => first = Some(results),
            Some(f) if *f != results => {
                return Err(internal(anyhow::anyhow!(
                    "results differ between 1 and {j} jobs"
                )))
            }
            Some(_) => {}
        }
        println!(
            "jobs {j}: {n} samples in {wall:.3} s wall, {} s user CPU: {:.2} samples/s, {:.2} samples/s per core (by CPU time)",
            cpu.map_or("?".into(), |c| format!("{c:.2}")),
            n / wall,
            cpu.map_or(f64::NAN, |c| n / c.max(1e-9)),
        );
        times.push(wall);
    }
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "speed-up 1 -> {jobs} jobs: {:.2}x (identical results); load average {}",
        times[0] / times[1],
        load.split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" ")
    );
    Ok(())
}
