//! `tpm sweep SPEC.toml --out DIR`: random scenes x a grid of settings (the sweep crate does
//! the work); `tpm sweep merge DIR... --out DIR` joins shard outputs.

use super::CliError;
use super::stop::Stop;
use std::io::IsTerminal;
use std::path::PathBuf;
use sweep::{Logs, Progress, Shard, SweepError, SweepOptions};

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum LogsArg {
    /// No MCAP log.
    None,
    /// The runs with a contact or an error.
    Failures,
    /// Every run.
    All,
}

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct Args {
    #[command(subcommand)]
    command: Option<Command>,
    /// Sweep file (TOML), e.g. scenes/sweeps/cluttered.toml.
    #[arg(required = true)]
    spec: Option<PathBuf>,
    /// Output folder: scenes/, results.parquet, timing.csv, summary.md, figures, logs/.
    #[arg(long, value_name = "DIR", required = true)]
    out: Option<PathBuf>,
    /// Number of random scenes [default: the sweep file's `scenes`].
    #[arg(long, value_name = "N")]
    count: Option<u64>,
    /// Runs at once [default: every core].
    #[arg(long, value_name = "J")]
    jobs: Option<usize>,
    /// Run the I-th of N deterministic slices (scenes with index = I mod N); `auto` reads
    /// SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT or JOB_COMPLETION_INDEX/TPM_SHARD_COUNT.
    #[arg(long, value_name = "I/N|auto")]
    shard: Option<String>,
    /// Which runs keep their MCAP log (`logs/<index>-<setting>.mcap`).
    #[arg(long, value_enum, default_value = "failures")]
    logs: LogsArg,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Join the output folders of a sweep's shards into the files of one unsharded run.
    Merge(MergeArgs),
}

#[derive(clap::Args)]
struct MergeArgs {
    /// The shards' output folders.
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Folder for the merged results.parquet, summary.md, figures, scenes/ and logs/.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

fn cli_error(e: SweepError) -> CliError {
    if e.is_input() {
        CliError::input(e.to_string())
    } else {
        CliError::runtime(e.to_string())
    }
}

fn report(outcome: &sweep::Outcome, jobs: Option<usize>) {
    let runs = outcome.rows.len();
    let rate = runs as f64 / outcome.wall_seconds.max(1e-9);
    match jobs {
        Some(j) => println!(
            "{runs} runs in {:.1} s on {j} worker(s): {rate:.2} runs/s, {:.2} runs/s per worker",
            outcome.wall_seconds,
            rate / j as f64
        ),
        None => println!("{runs} runs merged"),
    }
    if let Ok(md) = std::fs::read_to_string(&outcome.summary) {
        // The per-setting table: the first block of table lines.
        for line in md
            .lines()
            .skip_while(|l| !l.starts_with('|'))
            .take_while(|l| l.starts_with('|'))
        {
            println!("{line}");
        }
    }
    println!("summary {}", outcome.summary.display());
    let failed = failed_runs(outcome);
    if let Some(first) = outcome.rows.iter().find(|r| r.status != "ok") {
        eprintln!(
            "warning: {failed} of {runs} runs failed (results.parquet `status`); the first, scene {} `{}`: {}",
            first.index, first.setting, first.status
        );
    }
}

/// Runs of `outcome` that ended with an error instead of a result.
fn failed_runs(outcome: &sweep::Outcome) -> usize {
    outcome.rows.iter().filter(|r| r.status != "ok").count()
}

pub fn main(args: Args) -> Result<(), CliError> {
    if let Some(Command::Merge(m)) = args.command {
        super::report::warn_of_the_figures_font();
        let outcome = sweep::merge(&m.dirs, &m.out).map_err(cli_error)?;
        report(&outcome, None);
        return Ok(());
    }
    let (Some(spec_path), Some(out)) = (args.spec, args.out) else {
        return Err(CliError::input("usage: tpm sweep SPEC.toml --out DIR"));
    };
    let spec = sweep::Spec::load(&spec_path).map_err(|e| CliError::input(e.to_string()))?;
    if args.count == Some(0) {
        return Err(CliError::input("--count must be at least 1"));
    }
    let jobs = match args.jobs {
        Some(0) => return Err(CliError::input("--jobs must be at least 1")),
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let shard = match args.shard.as_deref() {
        None => Ok(Shard::WHOLE),
        Some("auto") => Shard::from_env(&|name| std::env::var(name).ok()),
        Some(text) => Shard::parse(text),
    }
    .map_err(CliError::input)?;
    let options = SweepOptions {
        out,
        count: args.count,
        jobs,
        shard,
        logs: match args.logs {
            LogsArg::None => Logs::None,
            LogsArg::Failures => Logs::Failures,
            LogsArg::All => Logs::All,
        },
    };

    super::report::warn_of_the_figures_font();
    // SIGINT, SIGTERM and SIGHUP stop the sweep like a run: finished runs are written.
    let stop = Stop::install();
    let bar = if std::io::stderr().is_terminal() {
        let bar = indicatif::ProgressBar::new(0);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{msg} [{bar:30}] {pos}/{len} runs  {per_sec}  ETA {eta}",
        ) {
            bar.set_style(style.progress_chars("#>-"));
        }
        bar
    } else {
        indicatif::ProgressBar::hidden()
    };
    let progress = |event: Progress| match event {
        Progress::Drawing { scenes } => {
            bar.set_message(format!("drawing {scenes} scenes"));
            if bar.is_hidden() {
                eprintln!(
                    "shard {}/{}: drawing {scenes} scenes",
                    shard.index, shard.count
                );
            }
        }
        Progress::Runs { done, total } => {
            if done == 0 {
                bar.set_length(total as u64);
                bar.set_message(format!("shard {}/{}", shard.index, shard.count));
                if bar.is_hidden() {
                    eprintln!("{total} runs on {jobs} worker(s)");
                }
            }
            bar.set_position(done as u64);
            // Without a terminal: a line at every tenth.
            if bar.is_hidden() && total >= 10 && done > 0 && done % (total / 10) == 0 {
                eprintln!("{done}/{total} runs");
            }
        }
    };
    let outcome = sweep::run(&spec, &options, &stop.flag, &progress).map_err(cli_error)?;
    bar.finish_and_clear();
    report(&outcome, Some(jobs));
    let runs = outcome.rows.len();
    if runs > 0 && failed_runs(&outcome) == runs && !outcome.interrupted {
        return Err(CliError::runtime(format!(
            "every one of the {runs} runs failed (the warning above names the first): no result to compare"
        )));
    }
    if outcome.interrupted {
        return Err(CliError {
            message: format!(
                "interrupted: {} of {} runs finished and written; run the sweep again for the rest",
                outcome.rows.len(),
                outcome.runs_planned
            ),
            code: stop.exit_code(),
        });
    }
    Ok(())
}
