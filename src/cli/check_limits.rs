//! `tpm check-limits LOG.mcap [--limits FILE | --scene SCENE] [--json]`: would a robot with
//! these joint limits accept the command stream of a log? Per joint, the peak |q|, |q_dot|,
//! |q_ddot| and |q_dddot| of the command (finite differences, from rest before the first tick;
//! q is the initial position plus the integral of the command) against the limits.
//!
//! The limits: by default the log's own robot (`/robot_description`: position and velocity)
//! and scene (its `[limits]`, or the defaults: the LWR4's on a 7-joint arm, 10 rad/s^2 else);
//! `--scene` takes both from a scene file; `--limits` overrides any of them from a TOML file
//! (`lower`, `upper`, `velocity`, `acceleration`, `jerk`, one value per joint). Exit code 0 when
//! the stream is accepted, 1 when it breaks a limit, 2 for bad input.

use super::CliError;
use control::StreamCheck;
use control::joint_limits::{LimitValues, joint_limits};
use record::CommandLog;
use sim::{LimitsFile, Scene};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// A log written by `tpm run`.
    log: PathBuf,
    /// Limits file (TOML): any of lower, upper, velocity, acceleration, jerk, one value per
    /// joint; what it leaves out comes from the log's robot and scene.
    #[arg(long, value_name = "FILE", conflicts_with = "scene")]
    limits: Option<PathBuf>,
    /// Take the robot and `[limits]` from this scene instead of the log's own.
    #[arg(long, value_name = "SCENE")]
    scene: Option<PathBuf>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
}

/// The limits and the initial position, and where they came from.
struct Source {
    limits: Vec<LimitValues>,
    q0: Vec<f64>,
    what: String,
}

fn input(e: impl std::fmt::Display) -> CliError {
    CliError::input(e.to_string())
}

/// The scene's joint limits (as a run of it takes them), the q0 a run of it starts from (its own
/// or the default), and where the limits come from, for the report.
fn limits_of(
    scene: &Scene,
    urdf: &str,
    urdf_path: &Path,
) -> Result<(Vec<LimitValues>, Vec<f64>, String), CliError> {
    let robot = kinematics::parse_urdf(urdf)
        .map_err(|e| CliError::input(format!("{}: {e}", urdf_path.display())))?;
    let chain = sim::scene_chain(scene, &robot).map_err(input)?;
    let spec = scene.limits_for(chain.dof());
    let from = if !scene.spans.limits.is_empty() {
        " (URDF and [limits])".to_string()
    } else if spec == control::LimitsSpec::lwr4() {
        " (URDF; no [limits]: the LWR4 defaults)".to_string()
    } else {
        format!(
            " (URDF; no [limits]: the default {} rad/s^2 on every joint)",
            control::joint_limits::DEFAULT_ACCELERATION
        )
    };
    let limits = joint_limits(&chain, &spec).map_err(|e| {
        let at = scene.error_at(&scene.spans.limits, e.to_string());
        input(at)
    })?;
    let q0 = if scene.q0.is_empty() {
        sim::scene::default_q0(&chain)
    } else {
        scene.q0.clone()
    };
    Ok((limits, q0, from))
}

fn source(args: &Args, log: &CommandLog) -> Result<Source, CliError> {
    let logged_scene = match &log.scene_text {
        Some(text) => {
            let path = log
                .run
                .get("scene_path")
                .map_or_else(|| args.log.clone(), PathBuf::from);
            Some(Scene::parse(&path, text).map_err(input)?)
        }
        None => None,
    };
    let (mut limits, q0, mut what) = match (&args.scene, &logged_scene) {
        (Some(path), _) => {
            let scene = Scene::load(path).map_err(input)?;
            let urdf = std::fs::read_to_string(&scene.robot_path)
                .map_err(|e| CliError::input(format!("{}: {e}", scene.robot_path.display())))?;
            let (limits, own_q0, from) = limits_of(&scene, &urdf, &scene.robot_path)?;
            let q0 = match &logged_scene {
                Some(s) if !s.q0.is_empty() => s.q0.clone(),
                _ => own_q0,
            };
            (limits, q0, format!("scene {}{from}", path.display()))
        }
        (None, Some(scene)) => {
            let urdf = log.urdf.as_deref().ok_or_else(|| {
                CliError::input(format!(
                    "{}: no /robot_description in the log: give --scene",
                    args.log.display()
                ))
            })?;
            let (limits, q0, from) = limits_of(scene, urdf, &args.log)?;
            (
                limits,
                q0,
                format!("the log's scene `{}`{from}", scene.name),
            )
        }
        (None, None) => {
            return Err(CliError::input(format!(
                "{}: the log holds no scene: give --scene",
                args.log.display()
            )));
        }
    };
    if let Some(path) = &args.limits {
        let file = LimitsFile::load(path).map_err(input)?;
        let n = limits.len();
        for (key, values) in [
            ("lower", &file.lower),
            ("upper", &file.upper),
            ("velocity", &file.velocity),
            ("acceleration", &file.acceleration),
            ("jerk", &file.jerk),
        ] {
            let Some(values) = values else { continue };
            if values.len() != n {
                return Err(CliError::input(format!(
                    "{}: {key} has {} values, the robot has {n} joints",
                    path.display(),
                    values.len()
                )));
            }
            for (l, &v) in limits.iter_mut().zip(values) {
                match key {
                    "lower" => l.lower = v,
                    "upper" => l.upper = v,
                    "velocity" => l.velocity = v,
                    "acceleration" => l.acceleration = v,
                    _ => l.jerk = v,
                }
            }
        }
        // What a limits file leaves out of acceleration and jerk is not checked.
        for l in &mut limits {
            if file.acceleration.is_none() {
                l.acceleration = f64::INFINITY;
            }
            if file.jerk.is_none() {
                l.jerk = f64::INFINITY;
            }
        }
        what = format!("{}, overridden by {}", what, path.display());
    }
    if limits.len() != log.joint_names.len() || q0.len() != limits.len() {
        return Err(CliError::input(format!(
            "{}: the log commands {} joints, the robot has {}",
            args.log.display(),
            log.joint_names.len(),
            limits.len()
        )));
    }
    Ok(Source { limits, q0, what })
}

pub fn main(args: Args) -> Result<(), CliError> {
    let log = CommandLog::read(&args.log).map_err(input)?;
    let src = source(&args, &log)?;
    let period = log.period().filter(|p| *p > 0.0).ok_or_else(|| {
        CliError::input(format!(
            "{}: no control period in the log's metadata",
            args.log.display()
        ))
    })?;
    let mut check = StreamCheck::new(&src.limits, &src.q0, period);
    for (t, u) in log.t.iter().zip(&log.commanded) {
        check.push(*t, u);
    }
    let count = |v: &[bool]| v.iter().filter(|b| **b).count();
    let position_limited = count(&log.position_limited);
    let scaled = count(&log.task_scaled);
    let reorderings = count(&log.order_changed);
    let step = log.largest_step_at_reordering();
    if args.json {
        let joints: Vec<_> = log
            .joint_names
            .iter()
            .zip(check.joints())
            .map(|(name, c)| {
                let finite = |v: f64| v.is_finite().then_some(v);
                serde_json::json!({
                    "joint": name,
                    "q_min": c.q_min, "q_max": c.q_max,
                    "lower": finite(c.limit.lower), "upper": finite(c.limit.upper),
                    "qdot": c.qdot, "velocity": finite(c.limit.velocity),
                    "qddot": c.qddot, "qddot_time": c.qddot_time,
                    "qddot_after_first": c.qddot_after_first,
                    "acceleration": finite(c.limit.acceleration),
                    "qdddot": c.qdddot, "jerk": finite(c.limit.jerk),
                    "violations": {
                        "position": c.position_violations, "velocity": c.velocity_violations,
                        "acceleration": c.acceleration_violations, "jerk": c.jerk_violations,
                    },
                    "first_violation": c.first_violation,
                    "accepted": c.accepted(),
                })
            })
            .collect();
        let out = serde_json::json!({
            "log": args.log.display().to_string(),
            "limits": src.what,
            "ticks": check.ticks(),
            "period": period,
            "first_tick_step": check.first_jump(),
            "position_limited_ticks": position_limited,
            "scaled_task_ticks": scaled,
            "reorderings": reorderings,
            "largest_step_at_reordering": step.map(|s| s.0),
            "joints": joints,
            "accepted": check.accepted(),
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&out).map_err(|e| CliError::runtime(e.to_string()))?
        );
    } else {
        print!(
            "{}",
            table(
                &args.log,
                &src,
                &log,
                &check,
                period,
                position_limited,
                scaled,
                reorderings,
                step
            )
        );
    }
    if check.accepted() {
        Ok(())
    } else {
        Err(CliError::runtime(format!(
            "{}: a robot with these limits rejects the stream",
            args.log.display()
        )))
    }
}

#[allow(clippy::too_many_arguments)]
fn table(
    path: &Path,
    src: &Source,
    log: &CommandLog,
    check: &StreamCheck,
    period: f64,
    position_limited: usize,
    scaled: usize,
    reorderings: usize,
    step: Option<(f64, f64)>,
) -> String {
    let mut s = String::new();
    let lim = |v: f64| {
        if v.is_finite() {
            format!("{v:.4}")
        } else {
            "-".into()
        }
    };
    let pct = |v: f64, l: f64| {
        if l.is_finite() {
            format!("{:.1}%", 100.0 * v / l)
        } else {
            "-".into()
        }
    };
    let _ = writeln!(
        s,
        "log {}: {} ticks of {} s; limits from {}",
        path.display(),
        check.ticks(),
        period,
        src.what
    );
    let _ = writeln!(
        s,
        "\n{:<10} {:>9} {:>9} {:>9} {:>9} | {:>8} {:>8} {:>6} | {:>9} {:>8} {:>7} | {:>9} {:>8} | {:>5}",
        "joint",
        "q min",
        "q max",
        "lower",
        "upper",
        "|q_dot|",
        "limit",
        "%",
        "|q_ddot|",
        "limit",
        "at [s]",
        "|q_dddot|",
        "limit",
        "ok"
    );
    for (name, c) in log.joint_names.iter().zip(check.joints()) {
        let l = &c.limit;
        let _ = writeln!(
            s,
            "{:<10} {:>9.4} {:>9.4} {:>9} {:>9} | {:>8.4} {:>8} {:>6} | {:>9.2} {:>8} {:>7.3} | {:>9.0} {:>8} | {:>5}",
            name,
            c.q_min,
            c.q_max,
            lim(l.lower),
            lim(l.upper),
            c.qdot,
            lim(l.velocity),
            pct(c.qdot, l.velocity),
            c.qddot,
            lim(l.acceleration),
            c.qddot_time,
            c.qdddot,
            lim(l.jerk),
            if c.accepted() { "yes" } else { "NO" }
        );
    }
    let _ = writeln!(
        s,
        "\nfirst tick             {:.4} rad/s from rest; peak |q_ddot| after it {:.2} rad/s^2",
        check.first_jump(),
        check
            .joints()
            .iter()
            .map(|c| c.qddot_after_first)
            .fold(0.0, f64::max)
    );
    let _ = writeln!(s, "position-limited ticks {position_limited}");
    let _ = writeln!(s, "ticks with a scaled task {scaled}");
    match step {
        Some((v, t)) => {
            let _ = writeln!(
                s,
                "reorderings            {reorderings}; largest one-tick command change at one {v:.4} rad/s (t = {t:.3} s)"
            );
        }
        None => {
            let _ = writeln!(s, "reorderings            0");
        }
    }
    if check.accepted() {
        let _ = writeln!(s, "verdict                accepted: no limit is broken");
    } else {
        let _ = writeln!(s, "verdict                REJECTED:");
        for (name, c) in log.joint_names.iter().zip(check.joints()) {
            if c.accepted() {
                continue;
            }
            let _ = writeln!(
                s,
                "  {name}: ticks beyond position {}, velocity {}, acceleration {}, jerk {}; first at t = {:.3} s",
                c.position_violations,
                c.velocity_violations,
                c.acceleration_violations,
                c.jerk_violations,
                c.first_violation.unwrap_or(0.0)
            );
        }
    }
    s
}
