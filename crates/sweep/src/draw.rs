//! Random scenes: the base scene with a drawn q0, path and obstacles, as a scene file's text.
//! Scene `index` of a sweep depends only on the sweep file and `index` (its own random stream),
//! so any shard draws it the same. A draw whose obstacles touch the arm at t = 0, or whose
//! path the end-effector cannot follow within the joint limits, is drawn again and counted.

use crate::spec::{Interval, PathKind, Placement, Setting, ShapeKind, Spec, Variation};
use control::Trajectory;
use kinematics::{Chain, FrameId, JointKind, KinematicsData};
use nalgebra::{DVector, Matrix3, Matrix3xX, Point3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use sim::scene::TrajectorySpec;
use sim::{ObstacleShape, ObstacleSpec, Prepared, RunOptions, Scene};
use std::path::{Path, PathBuf};
use toml::{Table, Value};

/// Draws before a scene index is given up.
pub const MAX_DRAWS: u32 = 1000;
/// Path samples checked for reachability.
const PATH_SAMPLES: usize = 24;
/// A path point counts as reached within this distance, m.
const REACH_TOLERANCE: f64 = 2e-3;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
/// Why a scene could not be drawn.
pub enum DrawError {
    #[error(
        "scene {index}: no valid scene in {MAX_DRAWS} draws ({intersecting} touched the arm at t = 0, {unreachable} had a path out of reach): widen the sweep file's ranges"
    )]
    /// Every draw of the scene was thrown away.
    Exhausted {
        /// Index of the scene.
        index: u64,
        /// Draws in which an obstacle touched the arm at t = 0.
        intersecting: u32,
        /// Draws whose path left the arm's reach.
        unreachable: u32,
    },
    #[error("scene {index}: {message}")]
    /// Building the drawn scene failed.
    Sim {
        /// Index of the scene.
        index: u64,
        /// What went wrong.
        message: String,
    },
}

/// The base scene, loaded once: its table (rewritten per scene) and its robot.
pub struct Base {
    table: Table,
    chain: Chain,
    /// The physics arm, built once: each draw's check of q0 against the obstacles uses its
    /// collision shapes.
    model: sim::ArmModel,
    ee_frame: FrameId,
    ee_offset: Vector3<f64>,
    q0: Vec<f64>,
    /// Joint bounds for q0 and the reachability check: the limits, or ±pi for continuous joints.
    bounds: Vec<(f64, f64)>,
    robot_path: PathBuf,
    /// The base scene's `package_dirs`, absolute: the drawn scenes' files live in another
    /// folder, which the base scene's relative entries would be resolved against.
    package_dirs: Vec<PathBuf>,
}

impl Base {
    /// The physics arm of the base scene's robot and chain, which every drawn scene shares.
    pub fn model(&self) -> &sim::ArmModel {
        &self.model
    }

    /// Reads and checks the base scene (errors located in the base scene's file).
    pub fn load(spec: &Spec) -> Result<Base, String> {
        let scene = Scene::load(&spec.base).map_err(|e| e.to_string())?;
        let text = scene.text.clone();
        let robot_path = std::fs::canonicalize(&scene.robot_path)
            .map_err(|e| format!("{}: {e}", scene.robot_path.display()))?;
        let package_dirs = scene
            .package_dirs
            .iter()
            .map(|d| {
                std::fs::canonicalize(d)
                    .or_else(|_| std::path::absolute(d))
                    .unwrap_or_else(|_| d.clone())
            })
            .collect();
        let prepared = Prepared::new(scene, &RunOptions::default()).map_err(|e| e.to_string())?;
        let table: Table = text.parse().map_err(|e: toml::de::Error| e.to_string())?;
        let chain = prepared.controller.chain().clone();
        let config = prepared.controller.config();
        let ee_frame = chain
            .frame(&config.ee_link)
            .ok_or_else(|| format!("end-effector link `{}` not on the chain", config.ee_link))?;
        let bounds = chain
            .joints()
            .iter()
            .map(|j| match j.limit {
                Some(l) if j.kind != JointKind::Continuous => (l.lower, l.upper),
                _ => (-std::f64::consts::PI, std::f64::consts::PI),
            })
            .collect();
        Ok(Base {
            table,
            ee_offset: Vector3::from(config.ee_offset),
            ee_frame,
            q0: prepared.scene.q0.clone(),
            bounds,
            model: prepared.model,
            chain,
            robot_path,
            package_dirs,
        })
    }
}

/// Why draws were thrown away.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Redraws {
    /// An obstacle intersected the arm at t = 0.
    pub intersecting: u32,
    /// The path left the arm's reach (or went below `min_height`).
    pub unreachable: u32,
}

/// One random scene.
#[derive(Clone, Debug)]
pub struct Drawn {
    /// Index of the scene in the sweep (names its file, seeds its draws).
    pub index: u64,
    /// The scene with the base scene's controller (what `DIR/scenes/<index>.toml` holds).
    pub table: Table,
    /// Number of obstacles in the scene.
    pub obstacles: usize,
    /// How many of those obstacles move.
    pub moving: usize,
    /// Shape of the end-effector path.
    pub path: PathKind,
    /// Draws thrown away before this one was kept.
    pub redraws: Redraws,
}

impl Drawn {
    /// The scene file's text for one setting of the grid.
    pub fn text_for(&self, setting: &Setting) -> String {
        let mut table = self.table.clone();
        apply(&mut table, setting);
        toml::to_string(&table).unwrap_or_default()
    }

    /// The file written to `DIR/scenes/<index>.toml`: a header naming the settings, then the
    /// scene with the base controller.
    pub fn file_text(&self, spec: &Spec, path: &Path) -> String {
        let mut s = format!(
            "# Random scene {} of sweep `{}` (seed {}); drawn again {} time(s) because an obstacle \
             touched the arm at t = 0, {} time(s) because the path was out of reach.\n\
             # results.parquet names each run by this index and its setting; rerun one alone:\n",
            self.index, spec.name, spec.seed, self.redraws.intersecting, self.redraws.unreachable
        );
        for setting in &spec.settings {
            let flags: Vec<String> = setting
                .keys
                .iter()
                .map(|(k, v)| match (k.as_str(), v) {
                    ("policy" | "solver", Value::String(name)) => format!("--{k} {name}"),
                    _ => format!("(set [controller] {k} = {v})"),
                })
                .collect();
            s.push_str(&format!(
                "#   {}: tpm run {} {}\n",
                setting.label,
                path.display(),
                flags.join(" ")
            ));
        }
        s.push('\n');
        s.push_str(&toml::to_string(&self.table).unwrap_or_default());
        s
    }
}

/// Sets the setting's keys (dotted, under `[controller]`) in a scene table.
pub fn apply(table: &mut Table, setting: &Setting) {
    for (key, value) in &setting.keys {
        let mut at = table
            .entry("controller")
            .or_insert_with(|| Value::Table(Table::new()));
        let mut parts = key.split('.').peekable();
        while let Some(part) = parts.next() {
            let Value::Table(t) = at else { break };
            if parts.peek().is_none() {
                t.insert(part.to_string(), value.clone());
                break;
            }
            at = t
                .entry(part.to_string())
                .or_insert_with(|| Value::Table(Table::new()));
        }
    }
}

/// splitmix64: decorrelates the seeds of neighbouring scene indices.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn uniform(rng: &mut Pcg64, i: Interval) -> f64 {
    if i.max > i.min {
        rng.random_range(i.min..=i.max)
    } else {
        i.min
    }
}

/// A direction drawn uniformly on the unit sphere.
fn direction(rng: &mut Pcg64) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..=1.0),
            rng.random_range(-1.0..=1.0),
            rng.random_range(-1.0..=1.0),
        );
        let n = v.norm();
        if n > 1e-3 && n <= 1.0 {
            return v / n;
        }
    }
}

fn round(x: f64) -> f64 {
    // Six decimals (µm, µrad) keep the scene files readable; the scene runs as written.
    (x * 1e6).round() / 1e6
}

fn array(v: impl IntoIterator<Item = f64>) -> Value {
    Value::Array(v.into_iter().map(|x| Value::Float(round(x))).collect())
}

/// Draws scene `index` of the sweep.
pub fn draw(base: &Base, spec: &Spec, index: u64) -> Result<Drawn, DrawError> {
    let mut rng = Pcg64::seed_from_u64(mix(spec.seed ^ mix(index)));
    let v = &spec.variation;
    let mut redraws = Redraws::default();
    let mut data = KinematicsData::new(&base.chain);
    let sim_error = |e: sim::SimError| DrawError::Sim {
        index,
        message: e.to_string(),
    };
    for _ in 0..MAX_DRAWS {
        let q0: Vec<f64> = base
            .q0
            .iter()
            .zip(&base.bounds)
            .map(|(&q, &(lo, hi))| {
                let x = uniform(
                    &mut rng,
                    Interval {
                        min: q - v.q0_spread,
                        max: q + v.q0_spread,
                    },
                );
                round(x.clamp(lo, hi))
            })
            .collect();
        kinematics::forward_kinematics(&base.chain, &mut data, &q0);
        let start = kinematics::point_world(&base.chain, &data, base.ee_frame, &base.ee_offset);
        let (kind, duration, trajectory_value, trajectory_spec) = draw_path(&mut rng, v, start);
        let Some(trajectory) = trajectory_spec.resolve(start) else {
            redraws.unreachable += 1;
            continue;
        };
        let samples: Vec<Point3<f64>> = (0..=PATH_SAMPLES)
            .map(|k| {
                trajectory
                    .sample(duration * k as f64 / PATH_SAMPLES as f64)
                    .0
            })
            .collect();
        if samples.iter().any(|p| p.z < v.min_height) || !reachable(base, &q0, &samples) {
            redraws.unreachable += 1;
            continue;
        }
        let obstacles = draw_obstacles(&mut rng, v, &trajectory, duration);
        let hits = base
            .model
            .intersections(&q0, &obstacles)
            .map_err(sim_error)?;
        if !hits.is_empty() {
            redraws.intersecting += 1;
            continue;
        }
        let table = scene_table(base, spec, index, &q0, trajectory_value, &obstacles);
        return Ok(Drawn {
            index,
            table,
            obstacles: obstacles.len(),
            moving: obstacles.iter().filter(|o| o.motion.is_some()).count(),
            path: kind,
            redraws,
        });
    }
    Err(DrawError::Exhausted {
        index,
        intersecting: redraws.intersecting,
        unreachable: redraws.unreachable,
    })
}

/// A path type, its duration, and the path as the scene file's table and as a spec.
fn draw_path(
    rng: &mut Pcg64,
    v: &Variation,
    start: Point3<f64>,
) -> (PathKind, f64, Table, TrajectorySpec) {
    let kind = v.path_types[rng.random_range(0..v.path_types.len())];
    let duration = round(uniform(rng, v.path_duration));
    let (trajectory_value, trajectory_spec) = match kind {
        PathKind::Linear => {
            let length = uniform(rng, v.length);
            let to = start.coords + direction(rng) * length;
            let to = Point3::new(round(to.x), round(to.y), round(to.z));
            let mut t = Table::new();
            t.insert("type".into(), "linear".into());
            t.insert("to".into(), array(to.coords.iter().copied()));
            t.insert("duration".into(), Value::Float(duration));
            (t, TrajectorySpec::Linear { to, duration })
        }
        PathKind::Circle => {
            let radius = round(uniform(rng, v.radius));
            let normal = direction(rng).map(round);
            let mut start_direction = direction(rng);
            while normal.cross(&start_direction).norm() < 0.1 {
                start_direction = direction(rng);
            }
            let start_direction = start_direction.map(round);
            let mut t = Table::new();
            t.insert("type".into(), "circle".into());
            t.insert("radius".into(), Value::Float(radius));
            t.insert("normal".into(), array(normal.iter().copied()));
            t.insert(
                "start_direction".into(),
                array(start_direction.iter().copied()),
            );
            t.insert("time_law".into(), "quintic".into());
            t.insert("period".into(), Value::Float(duration));
            (
                t,
                TrajectorySpec::Circle {
                    radius,
                    normal,
                    start_direction,
                    law: control::TimeLaw::Quintic { duration },
                },
            )
        }
    };
    (kind, duration, trajectory_value, trajectory_spec)
}

/// The base scene's table with the drawn q0, path and obstacles.
fn scene_table(
    base: &Base,
    spec: &Spec,
    index: u64,
    q0: &[f64],
    trajectory_value: Table,
    obstacles: &[ObstacleSpec],
) -> Table {
    let mut table = base.table.clone();
    table.insert("name".into(), format!("{}-{index}", spec.name).into());
    table.insert("robot".into(), base.robot_path.display().to_string().into());
    if !base.package_dirs.is_empty() {
        let dirs = base.package_dirs.iter();
        table.insert(
            "package_dirs".into(),
            Value::Array(dirs.map(|d| d.display().to_string().into()).collect()),
        );
    }
    table.insert("q0".into(), array(q0.iter().copied()));
    table.insert(
        "output".into(),
        format!("logs/{}-{index}.mcap", spec.name).into(),
    );
    if let Some(d) = spec.duration {
        table.insert("duration".into(), Value::Float(d));
    }
    if let Some(p) = spec.physics {
        table.insert("physics".into(), p.to_string().into());
    }
    table.insert("trajectory".into(), Value::Table(trajectory_value));
    table.insert(
        "obstacles".into(),
        Value::Array(obstacles.iter().map(obstacle_value).collect()),
    );
    table
}

fn draw_obstacles(
    rng: &mut Pcg64,
    v: &Variation,
    trajectory: &Trajectory,
    duration: f64,
) -> Vec<ObstacleSpec> {
    let count = rng.random_range(v.count.0..=v.count.1);
    (0..count)
        .map(|k| {
            let centre = match &v.placement {
                Placement::NearPath(distance) => {
                    let on_path = trajectory.sample(rng.random_range(0.0..=duration)).0;
                    on_path.coords + direction(rng) * uniform(rng, *distance)
                }
                Placement::Region { min, max } => Vector3::from_fn(|i, _| {
                    uniform(
                        rng,
                        Interval {
                            min: min[i],
                            max: max[i],
                        },
                    )
                }),
            };
            let shape = match v.shapes[rng.random_range(0..v.shapes.len())] {
                ShapeKind::Ball => ObstacleShape::Ball {
                    radius: round(uniform(rng, v.obstacle_radius)),
                },
                ShapeKind::Cuboid => ObstacleShape::Cuboid {
                    half_extents: [0, 1, 2].map(|_| round(uniform(rng, v.half_extents))),
                },
                ShapeKind::Capsule => ObstacleShape::Capsule {
                    radius: round(uniform(rng, v.obstacle_radius)),
                    half_height: round(uniform(rng, v.half_height)),
                },
                ShapeKind::Cylinder => ObstacleShape::Cylinder {
                    radius: round(uniform(rng, v.obstacle_radius)),
                    half_height: round(uniform(rng, v.half_height)),
                },
            };
            let rpy = if matches!(shape, ObstacleShape::Ball { .. }) {
                [0.0; 3]
            } else {
                [0, 1, 2]
                    .map(|_| round(rng.random_range(-std::f64::consts::PI..=std::f64::consts::PI)))
            };
            let motion = (v.moving > 0.0 && rng.random_bool(v.moving)).then(|| {
                let velocity = direction(rng) * uniform(rng, v.speed);
                sim::Motion::Linear {
                    velocity: [velocity.x, velocity.y, velocity.z].map(round),
                }
            });
            ObstacleSpec {
                name: format!("o{k}"),
                shape,
                position: [centre.x, centre.y, centre.z].map(round),
                rpy,
                motion,
            }
        })
        .collect()
}

fn obstacle_value(o: &ObstacleSpec) -> Value {
    let mut shape = Table::new();
    let (kind, fields): (&str, Vec<(&str, Value)>) = match o.shape {
        ObstacleShape::Ball { radius } => ("ball", vec![("radius", Value::Float(radius))]),
        ObstacleShape::Cuboid { half_extents } => {
            ("cuboid", vec![("half_extents", array(half_extents))])
        }
        ObstacleShape::Capsule {
            radius,
            half_height,
        } => (
            "capsule",
            vec![
                ("radius", Value::Float(radius)),
                ("half_height", Value::Float(half_height)),
            ],
        ),
        ObstacleShape::Cylinder {
            radius,
            half_height,
        } => (
            "cylinder",
            vec![
                ("radius", Value::Float(radius)),
                ("half_height", Value::Float(half_height)),
            ],
        ),
    };
    shape.insert("type".into(), kind.into());
    for (k, v) in fields {
        shape.insert(k.into(), v);
    }
    let mut t = Table::new();
    t.insert("name".into(), o.name.clone().into());
    t.insert("shape".into(), Value::Table(shape));
    t.insert("position".into(), array(o.position));
    if o.rpy != [0.0; 3] {
        t.insert("rpy".into(), array(o.rpy));
    }
    if let Some(sim::Motion::Linear { velocity }) = &o.motion {
        let mut m = Table::new();
        m.insert("type".into(), "linear".into());
        m.insert("velocity".into(), array(*velocity));
        t.insert("motion".into(), Value::Table(m));
    }
    Value::Table(t)
}

/// Damped least-squares position IK along the path, each point warm-started from the last:
/// dq = J^T (J J^T + lambda^2 I)^-1 e, q clamped to the joint bounds. Every sample must come
/// within [`REACH_TOLERANCE`].
fn reachable(base: &Base, q0: &[f64], samples: &[Point3<f64>]) -> bool {
    const LAMBDA: f64 = 0.05;
    const ITERATIONS: usize = 200;
    let n = base.chain.dof();
    let mut q = DVector::from_column_slice(q0);
    let mut data = KinematicsData::new(&base.chain);
    let mut jacobian = Matrix3xX::zeros(n);
    for target in samples {
        let mut reached = false;
        for _ in 0..ITERATIONS {
            kinematics::forward_kinematics(&base.chain, &mut data, q.as_slice());
            let p = kinematics::point_world(&base.chain, &data, base.ee_frame, &base.ee_offset);
            let e = target - p;
            if e.norm() < REACH_TOLERANCE {
                reached = true;
                break;
            }
            kinematics::point_jacobian(
                &base.chain,
                &data,
                base.ee_frame,
                &base.ee_offset,
                &mut jacobian,
            );
            let jjt: Matrix3<f64> =
                &jacobian * jacobian.transpose() + Matrix3::identity() * (LAMBDA * LAMBDA);
            let Some(inv) = jjt.try_inverse() else {
                return false;
            };
            let dq: DVector<f64> = jacobian.transpose() * (inv * e);
            for (j, (qj, &(lo, hi))) in q.iter_mut().zip(&base.bounds).enumerate() {
                *qj = (*qj + dq[j]).clamp(lo, hi);
            }
        }
        if !reached {
            return false;
        }
    }
    true
}
