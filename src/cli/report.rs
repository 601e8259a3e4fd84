//! `tpm report`: every seed scene under both policies and both solvers; logs, figures and
//! `results.md` (the `report` crate does the work).

use super::stop::Stop;
use super::{CliError, write_stdout};
use ::report::{Progress, ReportOptions};
use sim::PhysicsMode;
use std::fmt::Write as _;
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
    /// Folder for the MCAP logs, the figures and results.md.
    #[arg(long, value_name = "DIR", default_value = "logs/report")]
    out: PathBuf,
    /// Simulated time of every run, s [default: each scene's].
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// The Rapier arm, or exact integration of the command [default: each scene's].
    #[arg(long, value_parser = super::names::<PhysicsMode>(PhysicsMode::NAMES))]
    physics: Option<PhysicsMode>,
    /// Folder holding far.toml, near.toml, on-path.toml, cluttered-2.toml, cluttered-3.toml.
    #[arg(long, value_name = "DIR", default_value = "scenes")]
    scenes: PathBuf,
    /// Runs at once.
    #[arg(long, value_name = "N", default_value_t = 2)]
    jobs: usize,
    /// How a reordering of the stack is carried out: `instant` (the report's switch), a blend
    /// time in seconds, or `scene` (each scene's `transition`).
    #[arg(long, value_name = "instant|S|scene", default_value = "instant", value_parser = transition)]
    transition: Transition,
}

/// `--transition`: a time (0 for `instant`) or each scene's.
#[derive(Clone, Copy, Debug)]
struct Transition(Option<f64>);

fn transition(s: &str) -> Result<Transition, String> {
    if s == "scene" {
        return Ok(Transition(None));
    }
    super::run::transition(s)
        .map(|t| Transition(Some(t)))
        .map_err(|_| format!("expected `instant`, `scene` or a time >= 0 in seconds, got `{s}`"))
}

/// Progress and warnings on stderr; a closed or full stderr is ignored, never a panic.
fn note(text: &str) {
    let mut err = std::io::stderr().lock();
    let _ = err.write_all(text.as_bytes()).and_then(|()| err.flush());
}

/// `--duration` and `--jobs`.
fn check(args: &Args) -> Result<(), CliError> {
    if let Some(d) = args.duration
        && !(d.is_finite() && d > 0.0)
    {
        return Err(CliError::input(format!(
            "--duration must be a positive number of seconds, got {d}"
        )));
    }
    if let Some(d) = args.duration
        && d > MAX_REPORT_DURATION
    {
        return Err(CliError::input(format!(
            "--duration {d}: more than the limit of {MAX_REPORT_DURATION} s (the report keeps every tick of its runs in memory for the figures)"
        )));
    }
    if args.jobs == 0 {
        return Err(CliError::input("--jobs must be at least 1"));
    }
    Ok(())
}

/// Simulated time of one report run: its figures keep every tick in memory.
pub const MAX_REPORT_DURATION: f64 = 600.0;

/// The figures' font, said once before anything runs (`tpm report` and `tpm sweep`): a
/// `TPM_FONT` that cannot be read or is not a font is passed over for the default fonts, so
/// that a misspelt path does not go unnoticed; without any font the figures have no text.
pub(crate) fn warn_of_the_figures_font() {
    let choice = ::report::font_choice();
    if let Some((font, why)) = &choice.tpm_font_passed_over {
        note(&format!(
            "warning: TPM_FONT={}: {why}; the figures use the first default font found \
             (DejaVu Sans, Liberation Sans) instead\n",
            font.display()
        ));
    }
    if choice.loaded.is_none() {
        note(
            "warning: no TrueType font found (set TPM_FONT, or install fonts-dejavu-core): \
             figures have no text\n",
        );
    }
}

pub fn main(args: Args) -> Result<(), CliError> {
    check(&args)?;
    warn_of_the_figures_font();
    let options = ReportOptions {
        out: args.out.clone(),
        scenes: args.scenes.clone(),
        duration: args.duration,
        physics: args.physics,
        jobs: args.jobs,
        transition: args.transition.0,
    };
    let stop = Stop::install();
    let started = Instant::now();
    let terminal = std::io::stderr().is_terminal();
    // Per run: percent done (terminal status line).
    let status: Mutex<Vec<(String, i64)>> = Mutex::new(Vec::new());
    let progress = |event: Progress| match event {
        Progress::Started {
            label,
            index,
            total,
        } => {
            if !terminal {
                note(&format!("[{:>2}/{total}] {label} started\n", index + 1));
            } else if let Ok(mut s) = status.lock() {
                s.push((label.to_string(), 0));
            }
        }
        Progress::Running {
            label, t, duration, ..
        } => {
            if terminal && let Ok(mut s) = status.lock() {
                let percent = (100.0 * t / duration).round() as i64;
                if let Some(entry) = s.iter_mut().find(|e| e.0 == label)
                    && entry.1 != percent
                {
                    entry.1 = percent;
                    let line: Vec<String> = s.iter().map(|(l, p)| format!("{l} {p:3}%")).collect();
                    note(&format!("\r\x1b[K{}", line.join("  ")));
                }
            }
        }
        Progress::Finished {
            label,
            index,
            total,
            wall_seconds,
        } => {
            if terminal {
                if let Ok(mut s) = status.lock() {
                    s.retain(|e| e.0 != label);
                }
                note("\r\x1b[K");
            }
            note(&format!(
                "[{:>2}/{total}] {label} done in {wall_seconds:.1} s\n",
                index + 1
            ));
        }
    };
    let plan = ::report::plan();
    let runs = ::report::run_all(&options, &plan, &stop.flag, &progress).map_err(|e| {
        if matches!(e, ::report::ReportError::Interrupted) {
            CliError {
                message: format!(
                    "interrupted by {}: the runs stopped early; their logs are closed",
                    stop.signal_name()
                ),
                code: stop.exit_code(),
            }
        } else if e.is_input() {
            CliError::input(e.to_string())
        } else {
            CliError::runtime(e.to_string())
        }
    })?;
    let files =
        ::report::write(&options.out, &runs).map_err(|e| CliError::runtime(e.to_string()))?;
    let mut text = String::new();
    for f in &files.findings {
        let _ = writeln!(
            text,
            "{} {}: {} ({})",
            f.section,
            f.claim,
            f.verdict(),
            f.measured
        );
    }
    if let Some((at, d)) = &files.comparison.closed_loop_max {
        let _ = writeln!(
            text,
            "TPM vs Siciliano–Slotine, closed loop: max |Δq̇_cmd| = {d:.3e} rad/s ({at})"
        );
    }
    if let Some(d) = files.comparison.same_state_undamped_rel {
        let _ = writeln!(
            text,
            "TPM vs Siciliano–Slotine, same state, undamped: max relative Δq̇ = {d:.3e}"
        );
    }
    let _ = writeln!(
        text,
        "{} runs, {} figures, table {} ({:.1} s)",
        runs.len(),
        files.figures.len(),
        files.results.display(),
        started.elapsed().as_secs_f64()
    );
    write_stdout(&text)
}
