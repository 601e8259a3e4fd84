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
//!
//! When the log has the measured positions of `/joint_states`, the integrated command is
//! compared with them tick by tick: an arm that could not follow its command (too weak to hold
//! itself on the Rapier arm) leaves a command that, integrated, runs away from the arm and
//! beyond the limits while the arm stays within them. Past [`LAG_REPORTED`], the table says so
//! under `arm lag`, with how far beyond its limits the arm and the command went, and each joint
//! rejected on position says where its measured positions were. The verdict stays the command's:
//! it is the stream a real arm's controller would receive.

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
    /// Each joint's position unit: "rad", or "m" for a prismatic joint.
    units: Vec<&'static str>,
}

fn input(e: impl std::fmt::Display) -> CliError {
    CliError::input(e.to_string())
}

/// The scene's joint limits (as a run of it takes them), the q0 a run of it starts from (its own
/// or the default), where the limits come from (`what`, to follow "limits from" in the report)
/// and the joints' units.
fn limits_of(scene: &Scene, urdf: &str, urdf_path: &Path) -> Result<Source, CliError> {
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
    let units = chain
        .joints()
        .iter()
        .map(|j| match j.kind {
            kinematics::JointKind::Prismatic => "m",
            _ => "rad",
        })
        .collect();
    Ok(Source {
        limits,
        q0,
        what: from,
        units,
    })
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
    let mut src = match (&args.scene, &logged_scene) {
        (Some(path), _) => {
            let scene = Scene::load(path).map_err(input)?;
            let urdf = std::fs::read_to_string(&scene.robot_path)
                .map_err(|e| CliError::input(format!("{}: {e}", scene.robot_path.display())))?;
            let mut src = limits_of(&scene, &urdf, &scene.robot_path)?;
            if let Some(s) = logged_scene.as_ref().filter(|s| !s.q0.is_empty()) {
                src.q0 = s.q0.clone();
            }
            src.what = format!("scene {}{}", path.display(), src.what);
            src
        }
        (None, Some(scene)) => {
            let urdf = log.urdf.as_deref().ok_or_else(|| {
                CliError::input(format!(
                    "{}: no /robot_description in the log: give --scene",
                    args.log.display()
                ))
            })?;
            let mut src = limits_of(scene, urdf, &args.log)?;
            src.what = format!("the log's scene `{}`{}", scene.name, src.what);
            src
        }
        (None, None) => {
            return Err(CliError::input(format!(
                "{}: the log holds no scene: give --scene",
                args.log.display()
            )));
        }
    };
    let limits = &mut src.limits;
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
        for l in limits.iter_mut() {
            if file.acceleration.is_none() {
                l.acceleration = f64::INFINITY;
            }
            if file.jerk.is_none() {
                l.jerk = f64::INFINITY;
            }
        }
        src.what = format!("{}, overridden by {}", src.what, path.display());
    }
    let limits = &src.limits;
    if limits.len() != log.joint_names.len() || src.q0.len() != limits.len() {
        return Err(CliError::input(format!(
            "{}: the log commands {} joints, the robot has {}",
            args.log.display(),
            log.joint_names.len(),
            limits.len()
        )));
    }
    Ok(src)
}

/// A lag of the arm behind its integrated command beyond this (rad, or m) is reported: the
/// threshold of `tpm run`'s `physics lag passed` line (its summary's `lag_onset.threshold`).
const LAG_REPORTED: f64 = sim::LAG_ONSET;

/// One joint's integrated command against its measured positions (`/joint_states`).
#[derive(Clone, Copy, Debug)]
struct JointLag {
    /// max |q_integrated - q_measured| over the ticks.
    max: f64,
    /// When (s).
    time: f64,
    /// The measured positions' range.
    q_min: f64,
    q_max: f64,
    /// Ticks at which the measured position was beyond [lower, upper] (the tolerance of the
    /// command's check).
    beyond: usize,
}

impl JointLag {
    const NONE: JointLag = JointLag {
        max: 0.0,
        time: 0.0,
        q_min: f64::INFINITY,
        q_max: f64::NEG_INFINITY,
        beyond: 0,
    };

    /// The tick at time `t`: the command integrated to it `q` ([`StreamCheck::q`]) against the
    /// measured position `m`, the joint's limits `l`.
    fn add(&mut self, t: f64, q: f64, m: f64, l: &LimitValues) {
        let lag = (q - m).abs();
        if lag > self.max {
            self.max = lag;
            self.time = t;
        }
        self.q_min = self.q_min.min(m);
        self.q_max = self.q_max.max(m);
        if l.beyond_position(m) {
            self.beyond += 1;
        }
    }
}

/// The log's commands through `check`, and per joint the lag of the measured positions behind
/// the command as `check` integrates it; `None` without measured positions.
fn check_and_lags(
    log: &CommandLog,
    limits: &[LimitValues],
    check: &mut StreamCheck,
) -> Option<Vec<JointLag>> {
    let measured = log.measured_q.as_ref();
    let mut lags = measured.map(|_| vec![JointLag::NONE; limits.len()]);
    for (i, (&t, u)) in log.t.iter().zip(&log.commanded).enumerate() {
        check.push(t, u);
        if let (Some(lags), Some(m)) = (lags.as_mut(), measured) {
            for (((lag, &q), &mj), l) in lags.iter_mut().zip(check.q()).zip(&m[i]).zip(limits) {
                lag.add(t, q, mj, l);
            }
        }
    }
    lags
}

/// Everything check-limits reports on a log.
struct Report<'a> {
    path: &'a Path,
    src: &'a Source,
    log: &'a CommandLog,
    check: StreamCheck,
    period: f64,
    position_limited: usize,
    scaled: usize,
    reorderings: usize,
    step: Option<(f64, f64)>,
    /// Per joint, from `/joint_states`; `None` without it.
    lag: Option<Vec<JointLag>>,
}

impl Report<'_> {
    /// The joint with the largest lag, and its lag; `None` without measured positions.
    fn worst_lag(&self) -> Option<(usize, JointLag)> {
        let lag = self.lag.as_ref()?;
        lag.iter()
            .copied()
            .enumerate()
            .max_by(|a, b| a.1.max.total_cmp(&b.1.max))
    }

    /// Whether the arm fell further behind its command than [`LAG_REPORTED`]; `None` without
    /// measured positions.
    fn lagged(&self) -> Option<bool> {
        self.worst_lag().map(|(_, l)| l.max > LAG_REPORTED)
    }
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
    let lag = check_and_lags(&log, &src.limits, &mut check);
    let count = |v: &[bool]| v.iter().filter(|b| **b).count();
    let report = Report {
        path: &args.log,
        src: &src,
        log: &log,
        check,
        period,
        position_limited: count(&log.position_limited),
        scaled: count(&log.task_scaled),
        reorderings: count(&log.order_changed),
        step: log.largest_step_at_reordering(),
        lag,
    };
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json(&report))
                .map_err(|e| CliError::runtime(e.to_string()))?
        );
    } else {
        print!("{}", table(&report));
    }
    if report.check.accepted() {
        Ok(())
    } else {
        Err(CliError::runtime(format!(
            "{}: a robot with these limits rejects the stream",
            args.log.display()
        )))
    }
}

/// The report as one JSON object (`--json`).
fn json(r: &Report) -> serde_json::Value {
    let joints: Vec<_> = r
        .log
        .joint_names
        .iter()
        .zip(r.check.joints())
        .enumerate()
        .map(|(i, (name, c))| {
            let finite = |v: f64| v.is_finite().then_some(v);
            let lag = r.lag.as_ref().map(|l| l[i]);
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
                "lag_max": lag.map(|l| l.max), "lag_time": lag.map(|l| l.time),
                "measured_q_min": lag.map(|l| l.q_min), "measured_q_max": lag.map(|l| l.q_max),
                "measured_position_violations": lag.map(|l| l.beyond),
            })
        })
        .collect();
    serde_json::json!({
        "log": r.path.display().to_string(),
        "limits": r.src.what,
        "ticks": r.check.ticks(),
        "period": r.period,
        "first_tick_step": r.check.first_jump(),
        "position_limited_ticks": r.position_limited,
        "scaled_task_ticks": r.scaled,
        "reorderings": r.reorderings,
        "largest_step_at_reordering": r.step.map(|s| s.0),
        "joints": joints,
        "lag_threshold": LAG_REPORTED,
        "lagged": r.lagged(),
        "accepted": r.check.accepted(),
    })
}

/// The report as a table.
fn table(r: &Report) -> String {
    let (src, log, check) = (r.src, r.log, &r.check);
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
        r.path.display(),
        check.ticks(),
        r.period,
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
    let _ = writeln!(s, "position-limited ticks {}", r.position_limited);
    let _ = writeln!(s, "ticks with a scaled task {}", r.scaled);
    match r.step {
        Some((v, t)) => {
            let _ = writeln!(
                s,
                "reorderings            {}; largest one-tick command change at one {v:.4} rad/s (t = {t:.3} s)",
                r.reorderings
            );
        }
        None => {
            let _ = writeln!(s, "reorderings            0");
        }
    }
    lag_lines(&mut s, r);
    verdict(&mut s, r);
    s
}

/// How far `[lo, hi]` reaches beyond the limits `l` (0 within them).
fn beyond(lo: f64, hi: f64, l: &LimitValues) -> f64 {
    (l.lower - lo).max(hi - l.upper).max(0.0)
}

/// The joint whose `[lo, hi]` (of `ranges`) reaches furthest beyond its limits, and how far.
fn furthest_beyond(
    ranges: impl Iterator<Item = (f64, f64)>,
    limits: &[LimitValues],
) -> (usize, f64) {
    ranges
        .zip(limits)
        .map(|((lo, hi), l)| beyond(lo, hi, l))
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or((0, 0.0))
}

/// The lag lines, when the arm fell further behind its command than [`LAG_REPORTED`]: the
/// largest lag, and how far beyond the position limits the measured positions and the command
/// went.
fn lag_lines(s: &mut String, r: &Report) {
    let (Some(lag), Some((j, worst))) = (&r.lag, r.worst_lag()) else {
        return;
    };
    if worst.max <= LAG_REPORTED {
        return;
    }
    let (names, units, limits) = (&r.log.joint_names, &r.src.units, &r.src.limits);
    let _ = writeln!(
        s,
        "arm lag                the arm lagged its command: up to {:.3} {} ({} at {:.3} s) between the integrated command and /joint_states",
        worst.max, units[j], names[j], worst.time
    );
    let within = lag.iter().filter(|l| l.beyond == 0).count();
    let _ = write!(
        s,
        "                       the measured positions stayed within [lower, upper] on {within} of {} joints",
        lag.len()
    );
    let (m, m_by) = furthest_beyond(lag.iter().map(|l| (l.q_min, l.q_max)), limits);
    if within < lag.len() {
        let _ = write!(
            s,
            ", the others at most {m_by:.4} {} beyond ({})",
            units[m], names[m]
        );
    }
    let joints = r.check.joints();
    let (c, c_by) = furthest_beyond(joints.iter().map(|c| (c.q_min, c.q_max)), limits);
    if joints.iter().any(|c| c.position_violations > 0) {
        let _ = write!(
            s,
            "; the command up to {c_by:.4} {} beyond ({})",
            units[c], names[c]
        );
    }
    s.push('\n');
}

/// The verdict: accepted, or each joint that breaks a limit (with, when the arm lagged, where
/// its measured positions were for a joint beyond its position limits).
fn verdict(s: &mut String, r: &Report) {
    let check = &r.check;
    if check.accepted() {
        let _ = writeln!(s, "verdict                accepted: no limit is broken");
        return;
    }
    let lag = r.lag.as_ref().filter(|_| r.lagged() == Some(true));
    let _ = writeln!(s, "verdict                REJECTED:");
    for (j, (name, c)) in r.log.joint_names.iter().zip(check.joints()).enumerate() {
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
        if let Some(m) = lag.map(|l| l[j]).filter(|_| c.position_violations > 0) {
            let unit = r.src.units[j];
            let _ = write!(s, "    measured {:.4} to {:.4} {unit}: ", m.q_min, m.q_max);
            let _ = if m.beyond == 0 {
                write!(s, "within its position limits")
            } else {
                let by = beyond(m.q_min, m.q_max, &c.limit);
                write!(
                    s,
                    "at most {by:.4} {unit} beyond its position limits ({} ticks)",
                    m.beyond
                )
            };
            let by = beyond(c.q_min, c.q_max, &c.limit);
            let _ = writeln!(s, "; the command {by:.4} {unit} beyond");
        }
    }
}
