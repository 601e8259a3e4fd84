//! `tpm run SCENE.toml`: simulate one scene, log it to MCAP, print the summary.

use super::stop::Stop;
use super::{CliError, write_stdout};
use control::Policy;
use priority::SolverKind;
use sim::{PhysicsMode, Prepared, RunOptions, Scene, SimError};
use std::io::{IsTerminal, Write};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Scene file (TOML).
    scene: PathBuf,
    /// Insertion policy of the control-point tasks [default: the scene's].
    #[arg(long, value_parser = super::names::<Policy>(Policy::NAMES))]
    policy: Option<Policy>,
    /// Priority solver [default: the scene's].
    #[arg(long, value_parser = super::names::<SolverKind>(SolverKind::NAMES))]
    solver: Option<SolverKind>,
    /// The Rapier arm, or exact integration of the command [default: the scene's].
    #[arg(long, value_parser = super::names::<PhysicsMode>(PhysicsMode::NAMES))]
    physics: Option<PhysicsMode>,
    /// MCAP log to write [default: the scene's `output`].
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Simulated time, s [default: the scene's].
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    duration: Option<f64>,
    /// Also write the summary as JSON.
    #[arg(long, value_name = "FILE")]
    summary_json: Option<PathBuf>,
    /// Do not write the MCAP log.
    #[arg(long)]
    no_log: bool,
    /// How a reordering of the stack is carried out: `instant` (the report's switch, a step in
    /// the command) or a blend time in seconds [default: the scene's `transition`, 0.1 s].
    #[arg(long, value_name = "instant|S", value_parser = transition)]
    transition: Option<f64>,
}

pub(super) fn transition(s: &str) -> Result<f64, String> {
    match s {
        "instant" => Ok(0.0),
        _ => match s.parse::<f64>() {
            Ok(t) if t.is_finite() && t >= 0.0 => Ok(t),
            _ => Err(format!(
                "expected `instant` or a time >= 0 in seconds, got `{s}`"
            )),
        },
    }
}

impl Args {
    /// The scene's overrides.
    pub fn options(&self) -> RunOptions {
        RunOptions {
            policy: self.policy,
            solver: self.solver,
            physics: self.physics,
            output: self.out.clone(),
            duration: self.duration,
            transition: self.transition,
            record: !self.no_log,
        }
    }
}

/// Errors found before the first tick are the user's input (exit 2); later ones are not.
fn prepare_error(e: SimError) -> CliError {
    CliError::input(e.to_string())
}

pub fn main(args: Args) -> Result<(), CliError> {
    if let Some(d) = args.duration
        && !(d.is_finite() && d > 0.0)
    {
        return Err(CliError::input(format!(
            "--duration must be a positive number of seconds, got {d}"
        )));
    }
    let scene = Scene::load(&args.scene).map_err(|e| CliError::input(e.to_string()))?;
    let mut prepared = Prepared::new(scene, &args.options()).map_err(prepare_error)?;
    for w in &prepared.warnings {
        eprintln!("warning: {w}");
    }

    let stop = Stop::install();
    let terminal = std::io::stderr().is_terminal();
    let mut last_shown = -1i64;
    let mut progress = |t: f64, total: f64| {
        if !terminal {
            return;
        }
        let percent = ((t / total) * 100.0).round() as i64;
        if percent != last_shown {
            last_shown = percent;
            let filled = (percent.clamp(0, 100) / 4) as usize;
            let mut err = std::io::stderr().lock();
            let _ = write!(
                err,
                "\r[{}{}] {percent:3}%  t = {t:.2} / {total:.2} s",
                "#".repeat(filled),
                " ".repeat(25 - filled)
            );
            let _ = err.flush();
        }
    };
    let result = ::report::run_logged(&mut prepared, &stop.flag, &mut progress, &mut |_| {});
    if terminal {
        let _ = writeln!(std::io::stderr());
    }
    let summary = result.map_err(|e| match e {
        SimError::Diverged { .. } | SimError::NotFinite { .. } => {
            CliError::runtime(format!("{}: {e}", args.scene.display()))
        }
        e => CliError::runtime(e.to_string()),
    })?;
    let mut text = summary.table();
    if prepared.record {
        text.push_str(&format!(
            "log                    {}\n",
            prepared.output.display()
        ));
    }
    write_stdout(&text)?;
    if let Some(path) = &args.summary_json {
        let json =
            serde_json::to_string_pretty(&summary).map_err(|e| CliError::runtime(e.to_string()))?;
        std::fs::write(path, json + "\n")
            .map_err(|e| CliError::runtime(format!("{}: {e}", path.display())))?;
    }
    if summary.interrupted {
        return Err(CliError {
            message: format!(
                "interrupted by {}: the run stopped early; the log is closed",
                stop.signal_name()
            ),
            code: stop.exit_code(),
        });
    }
    Ok(())
}
