//! Scene files: TOML, every key known (unknown keys are errors), every error with the file,
//! line and column and what was expected.

use crate::obstacles::ObstacleSpec;
use control::de::{exact, exact_opt};
use control::{
    ControlPointSpec, ControllerConfig, ElevationMode, LimitsSpec, OrientationTarget, Policy,
    Repulsion, TaskSpec, TimeLaw, Trajectory,
};
use nalgebra::{Point3, Vector3};
use priority::{Damping, SolverKind};
use serde::Deserialize;
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// A scene file that could not be read or is not a valid scene.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What failed underneath.
        source: std::io::Error,
    },
    /// `line` and `column` are 1-based; 0 when the error has no place in the file.
    #[error("{}: {message}", place(path, *line, *column))]
    Invalid {
        /// The scene file.
        path: PathBuf,
        /// Line, 1-based.
        line: usize,
        /// Column, 1-based.
        column: usize,
        /// What went wrong.
        message: String,
    },
}

/// Scene files larger than this are refused before they are read.
pub const MAX_SCENE_BYTES: u64 = 16 << 20;
/// Physics steps a run may take (duration / dt): the log and the summary stream, but a run
/// this long at 1 kHz is 11.6 simulated days.
pub const MAX_STEPS: f64 = 1e9;
/// Obstacles in one scene.
pub const MAX_OBSTACLES: usize = 1000;

/// `duration / dt` checked against [`MAX_STEPS`]: the error message, or the number of steps.
pub fn check_steps(duration: f64, dt: f64) -> Result<u64, String> {
    let steps = (duration / dt).round();
    if steps <= MAX_STEPS {
        Ok(steps.max(1.0) as u64)
    } else {
        Err(format!(
            "duration / dt = {} s / {} s = {steps:e} physics steps, more than the limit of {MAX_STEPS:e}",
            num(duration),
            num(dt)
        ))
    }
}

/// A number as written by hand: `9`, `0.001`, but `1e300` rather than 301 digits.
pub fn num(x: f64) -> String {
    if x != 0.0 && !(1e-4..1e9).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// `path:line:column`, or the path alone when `line` is 0 (an error with no place in the file).
pub fn place(path: &Path, line: usize, column: usize) -> String {
    if line == 0 {
        path.display().to_string()
    } else {
        format!("{}:{line}:{column}", path.display())
    }
}

/// [`exact`] for an optional key whose place is kept.
fn exact_spanned<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Option<Spanned<[f64; 3]>>, D::Error> {
    let Some(v) = Option::<Spanned<Vec<f64>>>::deserialize(d)? else {
        return Ok(None);
    };
    let array = <[f64; 3]>::try_from(v.get_ref().as_slice()).map_err(|_| {
        serde::de::Error::custom(format!("expected 3 numbers, found {}", v.get_ref().len()))
    })?;
    Ok(Some(Spanned::new(v.span(), array)))
}

/// serde reads an internally tagged table (`[trajectory]`, each `[[tasks]]`, tagged by `type`)
/// as a whole, so its errors point at the table. This finds the key at fault without knowing
/// the schema: the first key (in file order, the tag excepted) whose removal changes the error,
/// and inside it, if it is a table (`orientation = { ... }`), the key at fault there. A key
/// whose removal only makes it missing is not at fault for a missing key (the table is, or
/// the inline table lacking it). An error `message` in an array of tables (which serde places
/// at the array's start) is the first entry's that gives it alone. `span` is returned
/// unchanged when it is not the start of `table`, or no key is found.
fn refine_in_tagged_table<T: serde::de::DeserializeOwned>(
    text: &str,
    table: &str,
    span: Range<usize>,
    message: &str,
) -> Range<usize> {
    use toml::de::{DeTable, DeValue};
    let Ok(doc) = DeTable::parse(text) else {
        return span;
    };
    let Some((_, value)) = doc
        .get_ref()
        .iter()
        .find(|(k, _)| k.get_ref().as_ref() == table)
    else {
        return span;
    };
    let Ok(mut parsed) = text.parse::<toml::Table>() else {
        return span;
    };
    let (entries, parsed) = match (value.get_ref(), parsed.remove(table)) {
        (DeValue::Table(entries), Some(toml::Value::Table(p)))
            if value.span().start == span.start =>
        {
            (entries, p)
        }
        (DeValue::Array(items), Some(toml::Value::Array(mut list)))
            if items.first().is_some_and(|i| i.span().start == span.start) =>
        {
            let alone = |v: &toml::Value| v.as_table().and_then(|t| error_of::<T>(t.clone()));
            let Some(i) = list
                .iter()
                .position(|v| alone(v).as_deref() == Some(message))
            else {
                return span;
            };
            match (items[i].get_ref(), list.swap_remove(i)) {
                (DeValue::Table(entries), toml::Value::Table(p)) => (entries, p),
                _ => return span,
            }
        }
        _ => return span,
    };
    key_at_fault(entries, &parsed, &error_of::<T>, true).unwrap_or(span)
}

/// The error of reading `t` as a `T`.
fn error_of<T: serde::de::DeserializeOwned>(t: toml::Table) -> Option<String> {
    toml::Value::Table(t)
        .try_into::<T>()
        .err()
        .map(|e| e.message().trim_end().to_string())
}

/// The span of the key of `entries` (the file's table, `parsed` its value) at fault for
/// `error`, descending into inline tables; `None` when no key is.
fn key_at_fault(
    entries: &toml::de::DeTable,
    parsed: &toml::Table,
    error: &dyn Fn(toml::Table) -> Option<String>,
    tagged: bool,
) -> Option<Range<usize>> {
    let original = error(parsed.clone());
    let missing = original
        .as_deref()
        .is_some_and(|m| m.starts_with("missing field"));
    let mut keys: Vec<_> = entries
        .iter()
        .filter(|(k, _)| !(tagged && k.get_ref().as_ref() == "type"))
        .collect();
    keys.sort_by_key(|(k, _)| k.span().start);
    let (key, value) = keys.into_iter().find(|(k, _)| {
        let name = k.get_ref().as_ref();
        let mut without = parsed.clone();
        without.remove(name);
        let changed = error(without);
        changed != original
            && !(missing && changed.as_deref() == Some(&*format!("missing field `{name}`")))
    })?;
    let name = key.get_ref().as_ref();
    if let (toml::de::DeValue::Table(inner), Some(toml::Value::Table(sub))) =
        (value.get_ref(), parsed.get(name))
    {
        let within = |t: toml::Table| {
            let mut whole = parsed.clone();
            whole.insert(name.to_string(), toml::Value::Table(t));
            error(whole)
        };
        return key_at_fault(inner, sub, &within, false).or(Some(key.span()));
    }
    Some(key.span())
}

/// Span of the key at `key` in TOML `text` (see [`Scene::key_span`]).
pub fn key_span(text: &str, key: &[&str]) -> Option<Range<usize>> {
    use toml::de::{DeTable, DeValue};
    let doc = DeTable::parse(text).ok()?;
    let mut table: &DeTable = doc.get_ref();
    let mut span = None;
    let mut value: Option<&DeValue> = None;
    for part in key {
        if let Some(DeValue::Array(items)) = value {
            let item = items.get(part.parse::<usize>().ok()?)?;
            span = Some(item.span());
            value = Some(item.get_ref());
        } else {
            if let Some(DeValue::Table(t)) = value {
                table = t;
            } else if value.is_some() {
                return None;
            }
            let (k, v) = table.iter().find(|(k, _)| k.get_ref().as_ref() == *part)?;
            span = Some(k.span());
            value = Some(v.get_ref());
        }
    }
    span
}

/// 1-based line and column of a byte offset.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rfind('\n').map_or(offset, |i| offset - i - 1) + 1;
    (line, column)
}

/// The start configuration of a scene without `q0`: every joint bent away from 0 (a straight
/// arm is singular), alternating in sign: joint i (from 0) at mid-range + (-1)^i min(0.5,
/// range / 4) rad, inside its limits; a continuous or unlimited joint at (-1)^i 0.5 rad. The
/// LWR4's is [0.5, -0.5, 0.5, -0.5, 0.5, -0.5, 0.5]. `tools/urdf_collection.py` starts every
/// robot of its collection so.
pub fn default_q0(chain: &kinematics::Chain) -> Vec<f64> {
    chain
        .joints()
        .iter()
        .enumerate()
        .map(|(i, joint)| {
            let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
            match joint.limit {
                Some(l)
                    if joint.kind != kinematics::JointKind::Continuous
                        && l.lower.is_finite()
                        && l.upper.is_finite() =>
                {
                    let range = l.upper - l.lower;
                    (0.5 * (l.lower + l.upper) + sign * (0.25 * range).min(0.5))
                        .clamp(l.lower, l.upper)
                }
                _ => 0.5 * sign,
            }
        })
        .collect()
}

/// What carries out the commanded joint rates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PhysicsMode {
    /// The Rapier arm, driven by joint motors.
    Rapier,
    /// Exact integration of the command, q += q_dot dt (the report's own setting).
    None,
}

priority::vocabulary!(PhysicsMode, "physics", [
    PhysicsMode::Rapier => "rapier",
    PhysicsMode::None => "none",
]);
priority::vocabulary_serde!(PhysicsMode);

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum TimeLawFile {
    #[default]
    Quintic,
    Constant,
}

#[derive(Debug, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum TrajectoryFile {
    /// A circle through the initial end-effector position.
    Circle {
        radius: f64,
        /// Normal of the circle's plane.
        #[serde(deserialize_with = "exact")]
        normal: [f64; 3],
        /// From the centre towards the initial end-effector position (projected on the plane).
        #[serde(deserialize_with = "exact")]
        start_direction: [f64; 3],
        #[serde(default)]
        time_law: TimeLawFile,
        /// Quintic: time of the one lap; constant: the lap period.
        period: f64,
    },
    /// A straight line from the initial end-effector position to `to`.
    Linear {
        #[serde(deserialize_with = "exact")]
        to: [f64; 3],
        duration: f64,
    },
    /// r_d = centre + cos(2 pi s) u + sin(2 pi s) v, absolute (m).
    Ellipse {
        centre: [f64; 3],
        u: [f64; 3],
        v: [f64; 3],
        #[serde(default)]
        laps: Option<f64>,
        #[serde(default)]
        time_law: TimeLawFile,
        period: f64,
    },
    /// Quintic rest-to-rest segments through absolute points.
    Waypoints {
        points: Vec<[f64; 3]>,
        durations: Vec<f64>,
    },
}

/// One `[[tasks]]` entry.
#[derive(Debug, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum TaskFile {
    Position {
        name: Option<String>,
        link: Option<String>,
        offset: Option<[f64; 3]>,
        kp: Option<f64>,
    },
    Pose {
        name: Option<String>,
        link: Option<String>,
        offset: Option<[f64; 3]>,
        kp: Option<f64>,
        kp_orientation: Option<f64>,
        orientation: Option<OrientationFile>,
    },
    Orientation {
        name: Option<String>,
        link: Option<String>,
        kp: Option<f64>,
        orientation: Option<OrientationFile>,
    },
    Elevation {
        name: Option<String>,
        from: Option<String>,
        to: Option<String>,
        kp: Option<f64>,
    },
    Posture {
        name: Option<String>,
        joints: Option<Vec<String>>,
        q: Option<Vec<f64>>,
        kp: Option<f64>,
    },
    JointCentering {
        name: Option<String>,
        kp: Option<f64>,
    },
}

/// `orientation = { rpy = [[r, p, y], ...], durations = [...] }` of a pose/orientation task.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct OrientationFile {
    rpy: Vec<[f64; 3]>,
    #[serde(default)]
    durations: Vec<f64>,
}

/// Each key absent: [`Repulsion::default`]'s.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RepulsionFile {
    #[serde(default)]
    v_max: Option<f64>,
    #[serde(default)]
    rho: Option<f64>,
    #[serde(default)]
    alpha: Option<f64>,
}

/// `lambda_max` absent: the default's; `sigma_threshold` absent: sqrt(2) lambda_max
/// ([`Damping::with_lambda_max`]).
#[derive(Debug, Deserialize)]
#[serde(
    deny_unknown_fields,
    expecting = "a table: damping = { lambda_max = ..., sigma_threshold = ... }"
)]
struct DampingFile {
    #[serde(default)]
    lambda_max: Option<f64>,
    #[serde(default)]
    sigma_threshold: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ControlPointFile {
    name: String,
    link: String,
    #[serde(default, deserialize_with = "exact")]
    offset: [f64; 3],
    #[serde(default, deserialize_with = "exact_opt")]
    to: Option<[f64; 3]>,
}

#[derive(Debug)]
enum ControlPointsFile {
    Preset(String),
    List(Vec<ControlPointFile>),
}

/// A preset name or a list of points; unlike `#[serde(untagged)]` it keeps the list's own
/// errors (a wrong key, an offset of four numbers).
impl<'de> Deserialize<'de> for ControlPointsFile {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Points;
        impl<'de> serde::de::Visitor<'de> for Points {
            type Value = ControlPointsFile;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("\"default\", \"report\" or a list of points")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Self::Value, E> {
                Ok(ControlPointsFile::Preset(v.to_string()))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                seq: A,
            ) -> Result<Self::Value, A::Error> {
                Vec::deserialize(serde::de::value::SeqAccessDeserializer::new(seq))
                    .map(ControlPointsFile::List)
            }
        }
        d.deserialize_any(Points)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AxisFile {
    from: String,
    to: String,
}

#[derive(Debug)]
enum ElevationAxisFile {
    Off(String),
    Between(AxisFile),
}

/// `"off"` or `{ from, to }`; unlike `#[serde(untagged)]` it keeps the table's own errors (a
/// missing or misspelt key).
impl<'de> Deserialize<'de> for ElevationAxisFile {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Axis;
        impl<'de> serde::de::Visitor<'de> for Axis {
            type Value = ElevationAxisFile;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("\"off\" or a table { from = \"LINK\", to = \"LINK\" }")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Self::Value, E> {
                Ok(ElevationAxisFile::Off(v.to_string()))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                map: A,
            ) -> Result<Self::Value, A::Error> {
                AxisFile::deserialize(serde::de::value::MapAccessDeserializer::new(map))
                    .map(ElevationAxisFile::Between)
            }
        }
        d.deserialize_any(Axis)
    }
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct ControllerFile {
    #[serde(default)]
    ee_link: Option<Spanned<String>>,
    #[serde(default, deserialize_with = "exact_spanned")]
    ee_offset: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    elevation_axis: Option<Spanned<ElevationAxisFile>>,
    #[serde(default)]
    policy: Option<Policy>,
    #[serde(default)]
    solver: Option<SolverKind>,
    #[serde(default)]
    kp_ee: Option<f64>,
    #[serde(default)]
    kp_elevation: Option<f64>,
    #[serde(default)]
    elevation: Option<ElevationMode>,
    #[serde(default)]
    critical: Option<f64>,
    #[serde(default)]
    dangerous: Option<f64>,
    #[serde(default)]
    hysteresis: Option<f64>,
    #[serde(default)]
    damping: Option<DampingFile>,
    #[serde(default)]
    control_points: Option<Spanned<ControlPointsFile>>,
    #[serde(default)]
    repulsion_ee: Option<RepulsionFile>,
    #[serde(default)]
    repulsion_cp: Option<RepulsionFile>,
    #[serde(default)]
    limit_gain: Option<f64>,
    #[serde(default)]
    limit_margin: Option<f64>,
    /// Blend time of a reordering, s; 0 is instant.
    #[serde(default)]
    transition: Option<f64>,
    /// Joint centring at the lowest priority, 1/s; 0 is none.
    #[serde(default)]
    posture_gain: Option<f64>,
}

/// `[limits]`: per-joint acceleration (rad/s^2) and jerk (rad/s^3) limits; an absent key is
/// no limit, an absent section the defaults for the robot's joint count ([`Scene::limits_for`]).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LimitsSection {
    #[serde(default)]
    acceleration: Option<Vec<f64>>,
    #[serde(default)]
    jerk: Option<Vec<f64>>,
}

impl LimitsSection {
    /// The section (or the defaults' limits when absent) and where it is in the file.
    fn spec(
        section: Option<Spanned<LimitsSection>>,
        defaults: &ControllerConfig,
        invalid: &dyn Fn(Range<usize>, String) -> SceneError,
    ) -> Result<(LimitsSpec, Range<usize>), SceneError> {
        match section {
            None => Ok((defaults.limits.clone(), 0..0)),
            Some(l) => {
                let span = l.span();
                let spec = l
                    .into_inner()
                    .checked()
                    .map_err(|m| invalid(span.clone(), m))?;
                Ok((spec, span))
            }
        }
    }

    /// The section as the controller takes it; every value must be a positive number.
    fn checked(self) -> Result<LimitsSpec, String> {
        for (key, values) in [("acceleration", &self.acceleration), ("jerk", &self.jerk)] {
            let values = values.iter().flatten();
            if let Some((j, v)) = values
                .enumerate()
                .find(|(_, v)| !v.is_finite() || **v <= 0.0)
            {
                return Err(format!(
                    "limits.{key}[{j}] = {v}: expected a positive number"
                ));
            }
        }
        Ok(LimitsSpec {
            acceleration: self.acceleration,
            jerk: self.jerk,
        })
    }
}

/// A limits file for `tpm check-limits --limits FILE`: any of `lower`, `upper` (rad),
/// `velocity` (rad/s), `acceleration` (rad/s^2), `jerk` (rad/s^3), one value per joint, at the
/// top level. An absent key keeps the robot's URDF value (position, velocity) or checks
/// nothing (acceleration, jerk).
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsFile {
    /// Lower position limits, rad.
    #[serde(default)]
    pub lower: Option<Vec<f64>>,
    /// Upper position limits, rad.
    #[serde(default)]
    pub upper: Option<Vec<f64>>,
    /// Velocity limits, rad/s.
    #[serde(default)]
    pub velocity: Option<Vec<f64>>,
    /// Acceleration limits, rad/s^2.
    #[serde(default)]
    pub acceleration: Option<Vec<f64>>,
    /// Jerk limits, rad/s^3.
    #[serde(default)]
    pub jerk: Option<Vec<f64>>,
}

impl LimitsFile {
    /// Reads and checks a limits file; errors name the file, line and column.
    pub fn load(path: &Path) -> Result<LimitsFile, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let invalid = |span: Option<Range<usize>>, message: String| {
            let (line, column) = span.map_or((0, 0), |s| line_column(&text, s.start));
            SceneError::Invalid {
                path: path.to_path_buf(),
                line,
                column,
                message,
            }
        };
        let file: LimitsFile =
            toml::from_str(&text).map_err(|e| invalid(e.span(), e.message().trim().into()))?;
        for (key, values, positive) in [
            ("lower", &file.lower, false),
            ("upper", &file.upper, false),
            ("velocity", &file.velocity, true),
            ("acceleration", &file.acceleration, true),
            ("jerk", &file.jerk, true),
        ] {
            let bad = values
                .iter()
                .flatten()
                .enumerate()
                .find(|(_, v)| v.is_nan() || (positive && **v <= 0.0));
            if let Some((j, v)) = bad {
                let at = text.find(key).map(|i| i..i);
                return Err(invalid(
                    at,
                    format!(
                        "{key}[{j}] = {v}: expected {}",
                        if positive {
                            "a positive number"
                        } else {
                            "a number"
                        }
                    ),
                ));
            }
        }
        Ok(file)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    #[serde(default)]
    name: Option<String>,
    /// The URDF, relative to the scene file.
    robot: Spanned<String>,
    #[serde(default)]
    base_link: Option<String>,
    #[serde(default)]
    tip_link: Option<String>,
    /// Folders for `package://NAME/...` meshes, relative to the scene file.
    #[serde(default)]
    package_dirs: Option<Spanned<Vec<String>>>,
    #[serde(default)]
    q0: Option<Spanned<Vec<f64>>>,
    #[serde(default)]
    duration: Option<Spanned<f64>>,
    #[serde(default)]
    dt: Option<Spanned<f64>>,
    #[serde(default)]
    control_divider: Option<Spanned<u32>>,
    #[serde(default)]
    physics: Option<PhysicsMode>,
    /// Where the MCAP log goes, relative to the working directory.
    #[serde(default)]
    output: Option<String>,
    trajectory: Spanned<TrajectoryFile>,
    #[serde(default)]
    controller: Option<Spanned<ControllerFile>>,
    /// The declared stack; absent: the report's.
    #[serde(default)]
    tasks: Option<Vec<Spanned<TaskFile>>>,
    #[serde(default)]
    obstacles: Vec<Spanned<ObstacleSpec>>,
    #[serde(default)]
    limits: Option<Spanned<LimitsSection>>,
}

/// A trajectory as the file gives it, before the initial end-effector position is known.
#[derive(Clone, Debug, PartialEq)]
pub enum TrajectorySpec {
    /// A circle through the initial end-effector position.
    Circle {
        /// Radius (m).
        radius: f64,
        /// Normal of its plane.
        normal: Vector3<f64>,
        /// From the centre towards the start.
        start_direction: Vector3<f64>,
        /// Timing.
        law: TimeLaw,
    },
    /// A straight line from the initial end-effector position.
    Linear {
        /// End point (m).
        to: Point3<f64>,
        /// Time to get there (s).
        duration: f64,
    },
    /// A path given in absolute coordinates (ellipse, waypoints): it may start away from the
    /// end-effector, whose feedback term closes the gap.
    Absolute(Trajectory),
}

impl TrajectorySpec {
    /// When the path comes to rest (s): a scene's default `duration`. A constant-speed circle,
    /// which has no end, runs one lap.
    pub fn duration(&self) -> f64 {
        let law_end = |law: &TimeLaw| match *law {
            TimeLaw::Quintic { duration } => duration,
            TimeLaw::Constant { period } => period,
        };
        match self {
            TrajectorySpec::Circle { law, .. } => law_end(law),
            TrajectorySpec::Linear { duration, .. } => *duration,
            TrajectorySpec::Absolute(Trajectory::Ellipse { law, laps, .. })
                if laps.is_infinite() =>
            {
                law_end(law)
            }
            TrajectorySpec::Absolute(path) => path.end(),
        }
    }

    /// The trajectory that starts at the end-effector position `start`.
    pub fn resolve(&self, start: Point3<f64>) -> Option<Trajectory> {
        match *self {
            TrajectorySpec::Circle {
                radius,
                normal,
                start_direction,
                law,
            } => Trajectory::circle_through(start, radius, normal, start_direction, law),
            TrajectorySpec::Linear { to, duration } => Some(Trajectory::Linear {
                from: start,
                to,
                law: TimeLaw::Quintic { duration },
            }),
            TrajectorySpec::Absolute(ref path) => Some(path.clone()),
        }
    }
}

/// `elevation_axis` in `[controller]`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ElevationAxis {
    /// `elevation_axis = "off"`: no elevation task.
    Off,
    /// `elevation_axis = { from = "LINK", to = "LINK" }`.
    Between {
        /// The axis starts at this link's origin.
        from: String,
        /// And ends at this one's.
        to: String,
    },
}

/// A valid scene: everything `run` needs, with the file's text kept for the log.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The scene file.
    pub path: PathBuf,
    /// Its text (logged).
    pub text: String,
    /// Scene name; not given: the file's stem.
    pub name: String,
    /// The URDF, resolved against the scene file's folder.
    pub robot_path: PathBuf,
    /// Base link of the chain; `None`: the URDF's single root.
    pub base_link: Option<String>,
    /// Tip link of the chain; `None`: the URDF's single leaf.
    pub tip_link: Option<String>,
    /// `package_dirs`, resolved against the scene file's folder.
    pub package_dirs: Vec<PathBuf>,
    /// `[controller] ee_link`; `None`: the chain's tip link.
    pub ee_link: Option<String>,
    /// `[controller] elevation_axis`; `None`: [`kinematics::Chain::default_elevation_axis`].
    pub elevation_axis: Option<ElevationAxis>,
    /// `control_points = "default"` (or none given): one whole-link point per moving link
    /// with collision geometry, made once the robot is loaded.
    pub whole_arm_points: bool,
    /// Initial joint positions (rad); empty when the file gives none, until
    /// [`crate::Prepared::new`] sets [`default_q0`] for the robot.
    pub q0: Vec<f64>,
    /// Simulated time (s); not given: the path's ([`TrajectorySpec::duration`]).
    pub duration: f64,
    /// Physics step (s); not given: [`DEFAULT_DT`].
    pub dt: f64,
    /// The controller runs every `control_divider` physics steps.
    pub control_divider: u32,
    /// What carries out the command; not given: Rapier.
    pub physics: PhysicsMode,
    /// Where the MCAP log goes; not given: `logs/NAME.mcap`.
    pub output: PathBuf,
    /// The desired path, before the start point is known.
    pub trajectory: TrajectorySpec,
    /// The controller's configuration.
    pub controller: ControllerConfig,
    /// The obstacles.
    pub obstacles: Vec<ObstacleSpec>,
    /// Byte ranges of the keys whose validity can only be checked once the robot is loaded.
    pub spans: SceneSpans,
}

/// Where in the file some values are, for errors found after parsing (limits, intersections).
#[derive(Clone, Debug, Default)]
pub struct SceneSpans {
    /// `robot`.
    pub robot: Range<usize>,
    /// `q0`.
    pub q0: Range<usize>,
    /// `controller.control_points`.
    pub control_points: Range<usize>,
    /// `[controller]`.
    pub controller: Range<usize>,
    /// `[controller] ee_link` (the table when absent).
    pub ee_link: Range<usize>,
    /// `[controller] elevation_axis` (the table when absent).
    pub elevation_axis: Range<usize>,
    /// `package_dirs` (empty when absent).
    pub package_dirs: Range<usize>,
    /// `[trajectory]`.
    pub trajectory: Range<usize>,
    /// Each `[[obstacles]]`.
    pub obstacles: Vec<Range<usize>>,
    /// `[limits]` (empty when the section is absent).
    pub limits: Range<usize>,
}

impl Scene {
    /// Reads and checks a scene file (everything that does not need the robot).
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let invalid = |line, column, message| SceneError::Invalid {
            path: path.to_path_buf(),
            line,
            column,
            message,
        };
        let text = kinematics::read_text(path, MAX_SCENE_BYTES).map_err(|e| match e {
            kinematics::TextError::Io(source) => SceneError::Read {
                path: path.to_path_buf(),
                source,
            },
            kinematics::TextError::Utf8 { line, column, .. } => invalid(
                line,
                column,
                "invalid UTF-8: a scene file is UTF-8 text".into(),
            ),
            e => invalid(0, 0, e.to_string()),
        })?;
        Scene::parse(path, &text)
    }

    /// The acceleration and jerk limits a run of this scene uses on a chain of `dof` joints: its
    /// `[limits]`, or without that section [`LimitsSpec::default_for`] `dof` (an arm's own limits
    /// are in its data sheet, not its URDF).
    pub fn limits_for(&self, dof: usize) -> LimitsSpec {
        if self.spans.limits.is_empty() {
            LimitsSpec::default_for(dof)
        } else {
            self.controller.limits.clone()
        }
    }

    /// Where `key` (a path of table keys, or array indices for `[[obstacles]]`) is written in
    /// the file; `None` for a key the file does not have (a default).
    pub fn key_span(&self, key: &[&str]) -> Option<Range<usize>> {
        key_span(&self.text, key)
    }

    /// An error at byte offset `span.start` of this scene's file.
    pub fn error_at(&self, span: &Range<usize>, message: impl Into<String>) -> SceneError {
        let (line, column) = if span.is_empty() && span.start == 0 {
            (0, 0)
        } else {
            line_column(&self.text, span.start)
        };
        SceneError::Invalid {
            path: self.path.clone(),
            line,
            column,
            message: message.into(),
        }
    }

    /// Parses scene `text` read from `path` (the path names errors and anchors `robot`).
    pub fn parse(path: &Path, text: &str) -> Result<Scene, SceneError> {
        let invalid = |span: Range<usize>, message: String| {
            let (line, column) = line_column(text, span.start);
            SceneError::Invalid {
                path: path.to_path_buf(),
                line,
                column,
                message,
            }
        };
        let file: SceneFile = toml::from_str(text).map_err(|e| {
            let message = e.message().trim_end();
            let span = e
                .span()
                .map(|s| refine_in_tagged_table::<TrajectoryFile>(text, "trajectory", s, message))
                .map(|s| refine_in_tagged_table::<TaskFile>(text, "tasks", s, message));
            let (line, column) = span.map_or((0, 0), |s| line_column(text, s.start));
            SceneError::Invalid {
                path: path.to_path_buf(),
                line,
                column,
                message: e.message().trim_end().to_string(),
            }
        })?;

        let trajectory_span = file.trajectory.span();
        let trajectory = trajectory(text, file.trajectory, &invalid)?;
        let path_time = (trajectory.duration(), trajectory_span.clone());
        let (duration, dt, control_divider) = timing(
            file.duration.as_ref(),
            file.dt.as_ref(),
            file.control_divider.as_ref(),
            path_time,
            &invalid,
        )?;
        let (q0, q0_span) = file
            .q0
            .map_or((Vec::new(), 0..0), |q| (q.get_ref().clone(), q.span()));
        if let Some(i) = q0.iter().position(|v| !v.is_finite()) {
            return Err(invalid(q0_span, format!("q0[{i}] is not a finite number")));
        }
        if q0.is_empty() && !q0_span.is_empty() {
            return Err(invalid(
                q0_span,
                "q0 is empty: give one value per joint, or leave q0 out for the default".into(),
            ));
        }
        let controller_span = file.controller.as_ref().map_or(0..0, |c| c.span());
        let mut c = file.controller.map(Spanned::into_inner).unwrap_or_default();
        let tasks = file.tasks.map(|t| task_specs(text, t)).transpose();
        let tasks = tasks.map_err(|(span, m)| invalid(span, m))?;
        let (control_points, whole_arm, control_points_span) =
            control_points(c.control_points.take(), &controller_span)
                .map_err(|(span, message)| invalid(span, message))?;
        let links = controller_links(
            c.ee_link.take(),
            c.ee_offset.take(),
            c.elevation_axis.take(),
            &controller_span,
        )
        .map_err(|(span, message)| invalid(span, message))?;
        let mut controller = controller_config(
            &c,
            links.ee_offset,
            control_points,
            dt * control_divider as f64,
        );
        let (limits, limits_span) = LimitsSection::spec(file.limits, &controller, &invalid)?;
        controller.limits = limits;
        controller.tasks = tasks;

        let (obstacles, obstacle_spans) = obstacles(text, file.obstacles, &invalid)?;

        let scene_dir = path.parent().unwrap_or(Path::new(""));
        let robot_path = scene_dir.join(file.robot.get_ref());
        let package_dirs_span = file.package_dirs.as_ref().map_or(0..0, |p| p.span());
        let package_dirs = file
            .package_dirs
            .map(|p| p.into_inner().iter().map(|d| scene_dir.join(d)).collect())
            .unwrap_or_default();
        let (name, output) = name_and_output(path, file.name, file.output);
        Ok(Scene {
            path: path.to_path_buf(),
            text: text.to_string(),
            name,
            robot_path,
            base_link: file.base_link,
            tip_link: file.tip_link,
            package_dirs,
            ee_link: links.ee_link,
            elevation_axis: links.elevation_axis,
            whole_arm_points: whole_arm,
            q0,
            duration,
            dt,
            control_divider,
            physics: file.physics.unwrap_or(PhysicsMode::Rapier),
            output,
            trajectory,
            controller,
            obstacles,
            spans: SceneSpans {
                robot: file.robot.span(),
                q0: q0_span,
                control_points: control_points_span,
                controller: controller_span,
                ee_link: links.ee_link_span,
                elevation_axis: links.elevation_axis_span,
                package_dirs: package_dirs_span,
                trajectory: trajectory_span,
                obstacles: obstacle_spans,
                limits: limits_span,
            },
        })
    }
}

/// `name` (default: the file's stem) and `output` (default: `logs/NAME.mcap`).
fn name_and_output(path: &Path, name: Option<String>, output: Option<String>) -> (String, PathBuf) {
    let name = name.unwrap_or_else(|| {
        path.file_stem()
            .map_or("scene".into(), |s| s.to_string_lossy().into_owned())
    });
    let output = output.map_or_else(
        || Path::new("logs").join(format!("{name}.mcap")),
        PathBuf::from,
    );
    (name, output)
}

/// The `[[obstacles]]`, at most [`MAX_OBSTACLES`], each valid, with unique names; and their
/// spans.
fn obstacles(
    text: &str,
    file: Vec<Spanned<ObstacleSpec>>,
    invalid: &Invalid,
) -> Result<(Vec<ObstacleSpec>, Vec<Range<usize>>), SceneError> {
    if let Some(o) = file.get(MAX_OBSTACLES) {
        return Err(invalid(
            o.span(),
            format!(
                "{} obstacles, more than the limit of {MAX_OBSTACLES}",
                file.len()
            ),
        ));
    }
    let mut obstacles = Vec::with_capacity(file.len());
    let mut spans = Vec::with_capacity(file.len());
    for o in file {
        let span = o.span();
        let spec = o.into_inner();
        spec.validate().map_err(|m| invalid(span.clone(), m))?;
        if obstacles.iter().any(|p: &ObstacleSpec| p.name == spec.name) {
            let index = obstacles.len().to_string();
            return Err(invalid(
                key_span(text, &["obstacles", &index, "name"]).unwrap_or(span),
                format!("two obstacles are named `{}`", spec.name),
            ));
        }
        obstacles.push(spec);
        spans.push(span);
    }
    Ok((obstacles, spans))
}

/// An error at a span of the scene file.
type Invalid<'a> = dyn Fn(Range<usize>, String) -> SceneError + 'a;

fn positive_at(
    v: f64,
    span: &Range<usize>,
    what: &str,
    invalid: &Invalid,
) -> Result<f64, SceneError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(
            span.clone(),
            format!(
                "{what} must be a positive number of seconds, got {}",
                num(v)
            ),
        ))
    }
}

/// The physics step when a scene gives none (s).
pub const DEFAULT_DT: f64 = 0.001;

/// `duration`, `dt` and `control_divider`, checked together: ticks against [`MAX_STEPS`], a
/// control period no longer than the run. Absent: the path's duration (`path_time`, with the
/// place of `[trajectory]`), [`DEFAULT_DT`] and 1.
fn timing(
    duration: Option<&Spanned<f64>>,
    dt: Option<&Spanned<f64>>,
    divider: Option<&Spanned<u32>>,
    path_time: (f64, Range<usize>),
    invalid: &Invalid,
) -> Result<(f64, f64, u32), SceneError> {
    let (duration, duration_span) = match duration {
        Some(d) => (
            positive_at(*d.get_ref(), &d.span(), "duration", invalid)?,
            d.span(),
        ),
        None => path_time,
    };
    let (dt, dt_span) = match dt {
        Some(d) => (
            positive_at(*d.get_ref(), &d.span(), "dt", invalid)?,
            d.span(),
        ),
        None => (DEFAULT_DT, duration_span.clone()),
    };
    if dt > duration {
        return Err(invalid(
            dt_span,
            format!("dt = {dt} s is longer than the duration {duration} s"),
        ));
    }
    check_steps(duration, dt).map_err(|m| invalid(duration_span, m))?;
    let Some(divider) = divider else {
        return Ok((duration, dt, 1));
    };
    let period = dt * f64::from(*divider.get_ref());
    if *divider.get_ref() == 0 {
        return Err(invalid(
            divider.span(),
            "control_divider must be at least 1".into(),
        ));
    }
    if period > duration {
        return Err(invalid(
            divider.span(),
            format!(
                "control_divider = {} makes the control period {} s (control_divider x dt) longer than the duration {duration} s",
                divider.get_ref(),
                num(period)
            ),
        ));
    }
    Ok((duration, dt, *divider.get_ref()))
}

/// The `[trajectory]` table, every error at its key (or at the table for a key it lacks).
fn trajectory(
    text: &str,
    file: Spanned<TrajectoryFile>,
    invalid: &Invalid,
) -> Result<TrajectorySpec, SceneError> {
    let table = file.span();
    let at = |what: &str| key_span(text, &["trajectory", what]).unwrap_or(table.clone());
    let finite3 = |v: &[f64; 3], what: &str| {
        if v.iter().all(|x| x.is_finite()) {
            Ok(Vector3::from(*v))
        } else {
            Err(invalid(
                at(what),
                format!("trajectory {what} must be finite numbers"),
            ))
        }
    };
    Ok(match file.into_inner() {
        TrajectoryFile::Circle {
            radius,
            normal,
            start_direction,
            time_law,
            period,
        } => {
            if !(radius.is_finite() && radius > 0.0) {
                return Err(invalid(
                    at("radius"),
                    format!("radius must be a positive length, got {}", num(radius)),
                ));
            }
            let p = positive_at(period, &at("period"), "period", invalid)?;
            let normal = finite3(&normal, "normal")?;
            let start_direction = finite3(&start_direction, "start_direction")?;
            let zero = normal.norm() < 1e-9;
            if zero
                || normal.cross(&start_direction).norm() < 1e-9 * start_direction.norm().max(1.0)
            {
                return Err(invalid(
                    at(if zero { "normal" } else { "start_direction" }),
                    "normal must be non-zero and start_direction must not be parallel to it".into(),
                ));
            }
            let law = match time_law {
                TimeLawFile::Quintic => TimeLaw::Quintic { duration: p },
                TimeLawFile::Constant => TimeLaw::Constant { period: p },
            };
            TrajectorySpec::Circle {
                radius,
                normal,
                start_direction,
                law,
            }
        }
        TrajectoryFile::Linear { to, duration } => TrajectorySpec::Linear {
            duration: positive_at(duration, &at("duration"), "trajectory duration", invalid)?,
            to: Point3::from(finite3(&to, "to")?),
        },
        other => TrajectorySpec::Absolute(absolute_path(other).map_err(|(key, m)| {
            let mut path = vec!["trajectory"];
            path.extend(key.iter().map(String::as_str));
            invalid(key_span(text, &path).unwrap_or(table.clone()), m)
        })?),
    })
}

/// The controller's configuration from the `[controller]` table; `dt` is the control period.
fn controller_config(
    c: &ControllerFile,
    ee_offset: [f64; 3],
    control_points: Vec<ControlPointSpec>,
    dt: f64,
) -> ControllerConfig {
    let defaults = ControllerConfig::default();
    let repulsion = |r: &Option<RepulsionFile>| {
        let d = Repulsion::default();
        r.as_ref().map_or(d, |r| Repulsion {
            v_max: r.v_max.unwrap_or(d.v_max),
            rho: r.rho.unwrap_or(d.rho),
            alpha: r.alpha.unwrap_or(d.alpha),
        })
    };
    ControllerConfig {
        ee_offset,
        elevation_mode: c.elevation.unwrap_or_default(),
        control_points,
        kp_ee: c.kp_ee.unwrap_or(defaults.kp_ee),
        kp_elevation: c.kp_elevation.unwrap_or(defaults.kp_elevation),
        repulsion_ee: repulsion(&c.repulsion_ee),
        repulsion_cp: repulsion(&c.repulsion_cp),
        critical: c.critical.unwrap_or(defaults.critical),
        dangerous: c.dangerous.unwrap_or(defaults.dangerous),
        hysteresis: c.hysteresis.unwrap_or(defaults.hysteresis),
        policy: c.policy.unwrap_or(defaults.policy),
        solver: c.solver.unwrap_or(defaults.solver),
        damping: c.damping.as_ref().map_or(defaults.damping, |d| {
            let lambda_max = d.lambda_max.unwrap_or(defaults.damping.lambda_max);
            Damping {
                lambda_max,
                sigma_threshold: d
                    .sigma_threshold
                    .unwrap_or(Damping::with_lambda_max(lambda_max).sigma_threshold),
            }
        }),
        dt,
        limit_gain: c.limit_gain.unwrap_or(defaults.limit_gain),
        limit_margin: c.limit_margin.unwrap_or(defaults.limit_margin),
        transition: c.transition.unwrap_or(defaults.transition),
        posture_gain: c.posture_gain.unwrap_or(defaults.posture_gain),
        ..defaults
    }
}

/// `control_points`: the points, whether they are the whole-arm default (made once the robot
/// is loaded), and the span errors about them point at.
type ControlPoints = (Vec<ControlPointSpec>, bool, Range<usize>);

fn control_points(
    file: Option<Spanned<ControlPointsFile>>,
    controller_span: &Range<usize>,
) -> Result<ControlPoints, (Range<usize>, String)> {
    let Some(cp) = file else {
        return Ok((Vec::new(), true, controller_span.clone()));
    };
    let span = cp.span();
    Ok(match cp.into_inner() {
        ControlPointsFile::Preset(name) if name == "default" => (Vec::new(), true, span),
        ControlPointsFile::Preset(name) if name == "report" => {
            (ControlPointSpec::report_set(), false, span)
        }
        ControlPointsFile::Preset(name) => {
            return Err((
                span,
                format!(
                    "control_points = \"{name}\": expected \"default\", \"report\" or a list of points"
                ),
            ));
        }
        ControlPointsFile::List(list) => {
            let points = list
                .into_iter()
                .map(|p| ControlPointSpec {
                    name: p.name,
                    link: p.link,
                    offset: p.offset,
                    to: p.to,
                    whole_link: false,
                })
                .collect();
            (points, false, span)
        }
    })
}

/// `ee_link`, `ee_offset` and `elevation_axis` of `[controller]`, with the spans their errors
/// point at (the `[controller]` table's when a key is absent).
struct ControllerLinks {
    ee_link: Option<String>,
    ee_link_span: Range<usize>,
    ee_offset: [f64; 3],
    elevation_axis: Option<ElevationAxis>,
    elevation_axis_span: Range<usize>,
}

fn controller_links(
    ee_link: Option<Spanned<String>>,
    ee_offset: Option<Spanned<[f64; 3]>>,
    elevation_axis: Option<Spanned<ElevationAxisFile>>,
    controller_span: &Range<usize>,
) -> Result<ControllerLinks, (Range<usize>, String)> {
    let span_of = |s: Option<Range<usize>>| s.unwrap_or_else(|| controller_span.clone());
    let ee_link_span = span_of(ee_link.as_ref().map(Spanned::span));
    let ee_offset = match ee_offset {
        None => [0.0; 3],
        Some(o) if o.get_ref().iter().all(|x| x.is_finite()) => *o.get_ref(),
        Some(o) => {
            return Err((
                o.span(),
                "ee_offset must be three finite numbers (m, in the ee_link frame)".into(),
            ));
        }
    };
    let elevation_axis_span = span_of(elevation_axis.as_ref().map(Spanned::span));
    let elevation_axis = match elevation_axis.map(Spanned::into_inner) {
        None => None,
        Some(ElevationAxisFile::Off(off)) if off == "off" => Some(ElevationAxis::Off),
        Some(ElevationAxisFile::Off(other)) => {
            return Err((
                elevation_axis_span,
                format!(
                    "elevation_axis = \"{other}\": expected \"off\" or {{ from = \"LINK\", to = \"LINK\" }}"
                ),
            ));
        }
        Some(ElevationAxisFile::Between(AxisFile { from, to })) => {
            Some(ElevationAxis::Between { from, to })
        }
    };
    Ok(ControllerLinks {
        ee_link: ee_link.map(Spanned::into_inner),
        ee_link_span,
        ee_offset,
        elevation_axis,
        elevation_axis_span,
    })
}

/// An ellipse or a waypoint path of the file, checked; an error names the key at fault (a
/// key of `[trajectory]`, or a key and an index into it).
fn absolute_path(file: TrajectoryFile) -> Result<Trajectory, (Vec<String>, String)> {
    let at = |key: &str, m: String| (vec![key.to_string()], m);
    let finite = |v: &[f64], what: &str| {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(at(
                what,
                format!("trajectory {what} must be finite numbers"),
            ))
        }
    };
    match file {
        TrajectoryFile::Ellipse {
            centre,
            u,
            v,
            laps,
            time_law,
            period,
        } => {
            for (x, what) in [(&centre, "centre"), (&u, "u"), (&v, "v")] {
                finite(x, what)?;
            }
            if Vector3::from(u).cross(&Vector3::from(v)).norm() < 1e-9 {
                let key = if Vector3::from(u).norm() < 1e-9 {
                    "u"
                } else {
                    "v"
                };
                return Err(at(
                    key,
                    "ellipse u and v must be non-zero and not parallel".into(),
                ));
            }
            if !(period.is_finite() && period > 0.0) {
                return Err(at(
                    "period",
                    format!("period must be a positive number of seconds, got {period}"),
                ));
            }
            let laps = laps.unwrap_or(1.0);
            if laps.is_nan() || laps <= 0.0 {
                return Err(at("laps", format!("laps must be positive, got {laps}")));
            }
            Ok(Trajectory::Ellipse {
                centre: Point3::from(centre),
                u: Vector3::from(u),
                v: Vector3::from(v),
                law: match time_law {
                    TimeLawFile::Quintic => TimeLaw::Quintic { duration: period },
                    TimeLawFile::Constant => TimeLaw::Constant { period },
                },
                laps,
            })
        }
        TrajectoryFile::Waypoints { points, durations } => {
            if let Some(i) = points.iter().position(|p| p.iter().any(|x| !x.is_finite())) {
                return Err((
                    vec!["points".into(), i.to_string()],
                    format!("trajectory points[{i}] must be finite numbers"),
                ));
            }
            let n = points.len();
            let key = match durations.iter().position(|d| !(d.is_finite() && *d > 0.0)) {
                _ if n < 2 => vec!["points".into()],
                Some(i) if durations.len() + 1 == n => vec!["durations".into(), i.to_string()],
                _ => vec!["durations".into()],
            };
            Trajectory::waypoints(points.into_iter().map(Point3::from).collect(), &durations)
                .ok_or_else(|| {
                    (
                        key,
                        format!(
                            "waypoints: {n} points need {} positive segment durations, got {durations:?}",
                            n.saturating_sub(1)
                        ),
                    )
                })
        }
        _ => unreachable!("circle and linear are resolved at the start point"),
    }
}

/// The orientation path of a pose or orientation task (the start's when absent); an error is
/// about its `durations`.
fn orientation_target(file: Option<OrientationFile>) -> Result<OrientationTarget, String> {
    match file {
        None => Ok(OrientationTarget::HoldStart),
        Some(o) => OrientationTarget::rpy_waypoints(&o.rpy, &o.durations).ok_or_else(|| {
            format!(
                "orientation: {} rpy waypoints need {} positive durations, got {:?}",
                o.rpy.len(),
                o.rpy.len().saturating_sub(1),
                o.durations
            )
        }),
    }
}

/// The `[[tasks]]` entries as the controller's [`TaskSpec`]s, with their defaults: names by
/// type, gains 4 1/s (position, pose, orientation), 2 (elevation), 1 (posture, centering).
/// An error points at the key at fault in `text` (the entry when the key is not written).
fn task_specs(
    text: &str,
    list: Vec<Spanned<TaskFile>>,
) -> Result<Vec<TaskSpec>, (Range<usize>, String)> {
    let mut specs: Vec<TaskSpec> = Vec::with_capacity(list.len());
    let mut names: Vec<String> = Vec::with_capacity(list.len());
    for (i, entry) in list.into_iter().enumerate() {
        let span = entry.span();
        let index = i.to_string();
        let at = |key: &[&str], m: String| {
            let mut path = vec!["tasks", index.as_str()];
            path.extend_from_slice(key);
            (key_span(text, &path).unwrap_or(span.clone()), m)
        };
        let (given_name, spec) = task_spec(entry.into_inner(), &at, |key| {
            key_span(text, &["tasks", &index, "orientation", key]).is_some()
        })?;
        let name = spec.name().to_string();
        if names.contains(&name) {
            let how = if given_name.is_some() {
                ""
            } else {
                " (the default name of its type)"
            };
            return Err(at(&["name"], format!("two tasks are named `{name}`{how}")));
        }
        names.push(name);
        specs.push(spec);
    }
    Ok(specs)
}

/// An error at a key path inside one `[[tasks]]` entry.
type TaskKeyError<'a> = dyn Fn(&[&str], String) -> (Range<usize>, String) + 'a;

/// One `[[tasks]]` entry: its name as written and its spec, errors through `at`;
/// `orientation_has(key)`: the entry's orientation table writes `key`.
fn task_spec(
    file: TaskFile,
    at: &TaskKeyError,
    orientation_has: impl Fn(&str) -> bool,
) -> Result<(Option<String>, TaskSpec), (Range<usize>, String)> {
    let gain = |kp: Option<f64>, default: f64, key: &str| match kp.unwrap_or(default) {
        k if k.is_finite() && k >= 0.0 => Ok(k),
        k => Err(at(
            &[key],
            format!("task gain {key} must be a number >= 0, got {k}"),
        )),
    };
    let offset_of = |o: Option<[f64; 3]>| match o {
        Some(v) if v.iter().any(|x| !x.is_finite()) => Err(at(
            &["offset"],
            "task offset must be three finite numbers (m)".into(),
        )),
        o => Ok(o),
    };
    let orientation_of = |o: Option<OrientationFile>| {
        orientation_target(o).map_err(|m| {
            if orientation_has("durations") {
                at(&["orientation", "durations"], m)
            } else {
                at(&["orientation"], m)
            }
        })
    };
    Ok(match file {
        TaskFile::Position {
            name,
            link,
            offset,
            kp,
        } => (
            name.clone(),
            TaskSpec::Position {
                name: name.unwrap_or_else(|| "end_effector".into()),
                link,
                offset: offset_of(offset)?,
                kp: gain(kp, 4.0, "kp")?,
            },
        ),
        TaskFile::Pose {
            name,
            link,
            offset,
            kp,
            kp_orientation,
            orientation,
        } => (
            name.clone(),
            TaskSpec::Pose {
                name: name.unwrap_or_else(|| "pose".into()),
                link,
                offset: offset_of(offset)?,
                kp: gain(kp, 4.0, "kp")?,
                kp_orientation: gain(kp_orientation, 4.0, "kp_orientation")?,
                orientation: orientation_of(orientation)?,
            },
        ),
        TaskFile::Orientation {
            name,
            link,
            kp,
            orientation,
        } => (
            name.clone(),
            TaskSpec::Orientation {
                name: name.unwrap_or_else(|| "orientation".into()),
                link,
                kp: gain(kp, 4.0, "kp")?,
                orientation: orientation_of(orientation)?,
            },
        ),
        TaskFile::Elevation { name, from, to, kp } => (
            name.clone(),
            TaskSpec::Elevation {
                name: name.unwrap_or_else(|| "elevation".into()),
                from,
                to,
                kp: gain(kp, 2.0, "kp")?,
            },
        ),
        TaskFile::Posture {
            name,
            joints,
            q,
            kp,
        } => {
            if let Some(j) = q.iter().flatten().position(|v| !v.is_finite()) {
                return Err(at(
                    &["q", &j.to_string()],
                    format!("task q[{j}] must be a finite number"),
                ));
            }
            (
                name.clone(),
                TaskSpec::Posture {
                    name: name.unwrap_or_else(|| "posture".into()),
                    joints,
                    q,
                    kp: gain(kp, 1.0, "kp")?,
                },
            )
        }
        TaskFile::JointCentering { name, kp } => (
            name.clone(),
            TaskSpec::JointCentering {
                name: name.unwrap_or_else(|| "joint_centering".into()),
                kp: gain(kp, 1.0, "kp")?,
            },
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_and_column_are_one_based() {
        let text = "ab\ncde\nf";
        assert_eq!(line_column(text, 0), (1, 1));
        assert_eq!(line_column(text, 4), (2, 2));
        assert_eq!(line_column(text, 7), (3, 1));
    }
}
