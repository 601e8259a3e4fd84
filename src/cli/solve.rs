//! `tpm solve STACK.json [--solver tpm|ss|pinv] [--damping LAMBDA_MAX[,THRESHOLD]] [--json]`:
//! solves a prioritized stack of linear tasks and prints x, each task's residual
//! `||A_k x - b_k||`, the task priority matrix F and each task's dependency state.
//!
//! F exists only for the TPM (eq. 2); for `ss` and `pinv` it is printed as `null` (JSON) or
//! omitted (text) rather than computed by another algorithm than the one that produced x:
//! with damping, x of Siciliano–Slotine is not `A^# F b` for the TPM's F.

use super::{CliError, write_stdout};
use kinematics::TextError;
use priority::json::{StackJson, StackJsonError, parse_stack_json};
use priority::{Damping, PriorityError, Solver, SolverKind, TaskState};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// The stack: {"n": N, "tasks": [{"name": "...", "A": [[...], ...], "b": [...]}, ...]},
    /// tasks from the highest priority.
    stack: PathBuf,
    /// Which solution to compute: the Task Priority Matrix (§1.3), Siciliano–Slotine (§1.2) or
    /// the unprioritized A^# b.
    #[arg(long, default_value = "tpm", value_parser = super::names::<SolverKind>(SolverKind::NAMES))]
    solver: SolverKind,
    /// Damped pseudo-inverses: LAMBDA_MAX, or LAMBDA_MAX,THRESHOLD (the smallest singular value
    /// below which damping starts; default sqrt(2) LAMBDA_MAX). `0` solves exactly.
    /// [default: lambda_max 0.0354, threshold 0.05]
    #[arg(
        long,
        value_name = "LAMBDA_MAX[,THRESHOLD]",
        allow_hyphen_values = true
    )]
    damping: Option<String>,
    /// Print one JSON object {"x", "residuals", "F", "states"} instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Output<'a> {
    x: &'a [f64],
    residuals: &'a [f64],
    #[serde(rename = "F")]
    f: Option<Vec<Vec<f64>>>,
    states: Vec<&'static str>,
}

fn state_name(s: TaskState) -> &'static str {
    match s {
        TaskState::Independent => "independent",
        TaskState::Partial => "partial",
        TaskState::Dependent => "dependent",
    }
}

/// `LAMBDA_MAX[,THRESHOLD]`; `0` is no damping.
fn parse_damping(text: &str) -> Result<Damping, CliError> {
    let bad = || {
        CliError::input(format!(
            "--damping {text:?}: expected LAMBDA_MAX or LAMBDA_MAX,THRESHOLD, finite and >= 0"
        ))
    };
    let number = |s: &str| -> Result<f64, CliError> {
        let v: f64 = s.trim().parse().map_err(|_| bad())?;
        if v.is_finite() && v >= 0.0 {
            Ok(v)
        } else {
            Err(bad())
        }
    };
    let mut parts = text.split(',');
    let lambda_max = number(parts.next().unwrap_or(""))?;
    let threshold = parts.next().map(number).transpose()?;
    if parts.next().is_some() {
        return Err(bad());
    }
    Ok(match threshold {
        _ if lambda_max == 0.0 => Damping::none(),
        Some(sigma_threshold) => Damping {
            sigma_threshold,
            lambda_max,
        },
        None => Damping::with_lambda_max(lambda_max),
    })
}

/// Stack files larger than this are refused before they are read.
pub const MAX_STACK_BYTES: u64 = 64 << 20;

/// Reads and checks the file; every error names the file, and the line and column, or the
/// task and row, where one is at fault.
fn load(path: &Path) -> Result<StackJson, CliError> {
    let file = path.display();
    let text = kinematics::read_text(path, MAX_STACK_BYTES).map_err(|e| match e {
        TextError::Utf8 { line, column, .. } => {
            CliError::input(format!("{file}:{line}:{column}: invalid UTF-8"))
        }
        e => CliError::input(format!("{file}: {e}")),
    })?;
    parse_stack_json(&text).map_err(|e| match e {
        StackJsonError::Json {
            line,
            column,
            message,
        } if line > 0 => CliError::input(format!("{file}:{line}:{column}: {message}")),
        StackJsonError::Task {
            line,
            column,
            task,
            message,
            ..
        } if line > 0 => CliError::input(format!("{file}:{line}:{column}: {task}: {message}")),
        e => CliError::input(format!("{file}: {e}")),
    })
}

pub fn main(args: Args) -> Result<(), CliError> {
    let damping = match &args.damping {
        Some(text) => parse_damping(text)?,
        None => Damping::default(),
    };
    let parsed = load(&args.stack)?;
    let stack = &parsed.stack;
    let kind = args.solver;
    let mut solver = Solver::new(stack.n(), stack.rows(), stack.len());
    let sol = solver.solve(kind, stack, &damping).map_err(|e| {
        let file = args.stack.display();
        match e {
            PriorityError::NonFinite { task, row, .. }
            | PriorityError::NonFiniteTarget { task, row }
            | PriorityError::TooLarge { task, row } => {
                CliError::input(format!("{file}: {}, row {row}: {e}", parsed.label(task)))
            }
            e => CliError::input(format!("{file}: {e}")),
        }
    })?;
    let f: Option<Vec<Vec<f64>>> = sol
        .f()
        .map(|f| f.row_iter().map(|r| r.iter().copied().collect()).collect());
    let states: Vec<&'static str> = sol.states().iter().map(|&s| state_name(s)).collect();

    let mut out = String::new();
    if args.json {
        let x: Vec<f64> = sol.x().iter().copied().collect();
        let output = Output {
            x: &x,
            residuals: sol.residuals(),
            f,
            states,
        };
        out = serde_json::to_string(&output)
            .map_err(|e| CliError::runtime(format!("cannot write JSON: {e}")))?;
        out.push('\n');
    } else {
        let d = if damping == Damping::none() {
            "none".to_string()
        } else {
            format!(
                "lambda_max {}, threshold {}",
                damping.lambda_max, damping.sigma_threshold
            )
        };
        let _ = writeln!(out, "solver: {}, damping: {d}", kind);
        let x: Vec<String> = sol.x().iter().map(|v| format!("{v:.6}")).collect();
        let _ = writeln!(out, "x = [{}]", x.join(", "));
        let _ = writeln!(
            out,
            "{:>4}  {:<20} {:>4}  {:<12} {:>12}",
            "task", "name", "rows", "state", "residual"
        );
        for (k, (name, state)) in parsed.names.iter().zip(&states).enumerate() {
            let name = name.as_deref().unwrap_or("-");
            let _ = writeln!(
                out,
                "{k:>4}  {name:<20} {:>4}  {state:<12} {:>12.3e}",
                stack.task_rows(k).len(),
                sol.residuals()[k]
            );
        }
        if let Some(f) = &f {
            let _ = writeln!(out, "F ({0} x {0}, rows in stack order):", f.len());
            for row in f {
                let cells: Vec<String> = row.iter().map(|v| format!("{v:>9.4}")).collect();
                let _ = writeln!(out, "  {}", cells.join(" "));
            }
        }
    }
    write_stdout(&out)
}
