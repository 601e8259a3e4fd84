//! The fixed-step loop: read the joint state, step the controller, drive the arm, hand the
//! tick to the sink (the MCAP recorder lives in its own crate and is one such sink).

use crate::error::SimError;
use crate::obstacles::ObstacleSet;
use crate::physics::{ArmGeometry, ArmModel, PhysicsConfig, PhysicsWorld};
use crate::scene::{ElevationAxis, PhysicsMode, Scene, SceneError, check_steps, num};
use crate::summary::{LagOnsetAt, Stage, Summary, SummaryBuilder};
use control::{Controller, ObstacleField, Policy, TaskSpec, TickFrame, TickSink, Trajectory};
use kinematics::{Chain, Robot, point_world};
use nalgebra::{Isometry3, Vector3};
use priority::SolverKind;
use std::ops::Range;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Fixed start of the log clock, 2026-01-01T00:00:00Z, so viewers do not show 1970. The
/// simulation time t is logged at START_OFFSET_NS + t.
pub const START_OFFSET_NS: u64 = 1_767_225_600_000_000_000;

/// Command-line overrides of a scene.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Insertion policy instead of the scene's.
    pub policy: Option<Policy>,
    /// Solver instead of the scene's.
    pub solver: Option<SolverKind>,
    /// Physics instead of the scene's.
    pub physics: Option<PhysicsMode>,
    /// Log path instead of the scene's `output`.
    pub output: Option<PathBuf>,
    /// Simulated time instead of the scene's (s).
    pub duration: Option<f64>,
    /// Transition time of a reordering, s (0: instant) [default: the scene's].
    pub transition: Option<f64>,
    /// Write the MCAP log.
    pub record: bool,
}

/// A scene made ready to run: robot loaded, every value checked against it.
pub struct Prepared {
    /// The scene, with the overrides applied.
    pub scene: Scene,
    /// The robot model.
    pub robot: Robot,
    /// The physics arm (bodies, masses, collision shapes), built once for the geometry, the
    /// checks at q0 and the physics world.
    pub model: ArmModel,
    /// The arm's link shapes for the whole-link control points.
    pub arm: ArmGeometry,
    /// The URDF text.
    pub urdf_text: String,
    /// The controller, built and checked.
    pub controller: Controller,
    /// What carries out the command.
    pub physics: PhysicsMode,
    /// Simulated time (s).
    pub duration: f64,
    /// Where the log goes.
    pub output: PathBuf,
    /// Whether to write the log.
    pub record: bool,
    /// What the user should know before the run, each located (a joint that cannot hold the
    /// physics arm against gravity at q0: [`crate::effort_shortfalls`]).
    pub warnings: Vec<String>,
}

impl Prepared {
    /// Loads the scene's robot and checks q0, the controller parameters and the obstacles
    /// against it; errors point at the scene file's line.
    pub fn new(scene: Scene, options: &RunOptions) -> Result<Prepared, SimError> {
        Self::prepare(scene, options, None)
    }

    /// [`Prepared::new`] with the physics arm of `model` instead of one built from the scene's
    /// robot (the costly part of a mesh arm's start-up): for runs of many scenes of the same
    /// robot file and chain, such as a sweep's, which builds it once from its base scene. A
    /// model built for another chain is refused.
    pub fn with_model(
        scene: Scene,
        options: &RunOptions,
        model: &ArmModel,
    ) -> Result<Prepared, SimError> {
        Self::prepare(scene, options, Some(model))
    }

    fn prepare(
        mut scene: Scene,
        options: &RunOptions,
        model: Option<&ArmModel>,
    ) -> Result<Prepared, SimError> {
        if let Some(p) = options.policy {
            scene.controller.policy = p;
        }
        if let Some(s) = options.solver {
            scene.controller.solver = s;
        }
        if let Some(t) = options.transition {
            scene.controller.transition = t;
        }
        let physics = options.physics.unwrap_or(scene.physics);
        let duration = options.duration.unwrap_or(scene.duration);
        if let Some(d) = options.duration {
            check_duration_argument(d, scene.dt)?;
        }
        let robot_path = scene.robot_path.clone();
        let (mut robot, urdf_text) = load_robot(&scene)?;
        kinematics::load_meshes(
            &mut robot,
            &robot_path,
            &kinematics::PackageDirs::new(scene.package_dirs.clone()),
        )
        .map_err(|e| mesh_error(&scene, e))?;
        let chain = scene_chain(&scene, &robot)?;
        if scene.q0.is_empty() {
            scene.q0 = crate::scene::default_q0(&chain);
        }
        scene.controller.limits = scene.limits_for(chain.dof());
        check_q0(&scene, &chain)?;
        resolve_links(&mut scene, &chain)?;

        let ee_frame = chain
            .frame(&scene.controller.ee_link)
            .expect("resolve_links checked it");
        let mut data = kinematics::KinematicsData::new(&chain);
        kinematics::forward_kinematics(&chain, &mut data, &scene.q0);
        let start = point_world(
            &chain,
            &data,
            ee_frame,
            &Vector3::from(scene.controller.ee_offset),
        );
        let trajectory = scene.trajectory.resolve(start).ok_or_else(|| {
            scene.error_at(&scene.spans.trajectory, "the trajectory is degenerate")
        })?;

        let locate = |e| locate_mass(&scene, &urdf_text, e);
        let model = match model {
            Some(m) => m.for_chain(&chain)?.clone(),
            None => ArmModel::new(&robot, &chain).map_err(locate)?,
        };
        let arm = ArmGeometry::of(&model, &chain).map_err(locate)?;
        if scene.whole_arm_points {
            scene.controller.control_points = whole_arm_points(&chain, &arm);
        }
        check_start(&scene, &model, &urdf_text)?;

        let controller =
            Controller::new(chain, scene.controller.clone(), trajectory).map_err(|e| match &e {
                control::ControlError::UnknownLink { .. } => {
                    scene.error_at(&scene.spans.control_points, e.to_string())
                }
                control::ControlError::BadParameter { name, .. } => {
                    parameter_error(&scene, name, e.to_string())
                }
                control::ControlError::BadLimits { .. } => {
                    scene.error_at(&scene.spans.limits, e.to_string())
                }
                _ => scene.error_at(&scene.spans.controller, e.to_string()),
            })?;
        let warnings = match physics {
            PhysicsMode::Rapier => effort_warnings(&scene, &model, &urdf_text)?,
            PhysicsMode::None => Vec::new(),
        };
        let output = options
            .output
            .clone()
            .unwrap_or_else(|| scene.output.clone());
        Ok(Prepared {
            scene,
            model,
            arm,
            robot,
            urdf_text,
            controller,
            physics,
            duration,
            output,
            record: options.record,
            warnings,
        })
    }

    /// The desired end-effector path.
    pub fn trajectory(&self) -> &Trajectory {
        self.controller.trajectory()
    }

    /// Metadata written into the log: the scene, solver, policy, gains, thresholds, version.
    pub fn metadata(&self) -> Vec<(String, String)> {
        let c = self.controller.config();
        let mut m = vec![
            ("scene".to_string(), self.scene.name.clone()),
            (
                "scene_path".to_string(),
                self.scene.path.display().to_string(),
            ),
            (
                "robot_path".to_string(),
                self.scene.robot_path.display().to_string(),
            ),
            ("solver".to_string(), c.solver.to_string()),
            ("policy".to_string(), c.policy.to_string()),
            ("physics".to_string(), self.physics.to_string()),
            ("dt".to_string(), self.scene.dt.to_string()),
            (
                "control_divider".to_string(),
                self.scene.control_divider.to_string(),
            ),
            ("duration".to_string(), self.duration.to_string()),
            ("kp_ee".to_string(), c.kp_ee.to_string()),
            ("kp_elevation".to_string(), c.kp_elevation.to_string()),
            (
                "elevation_mode".to_string(),
                format!("{:?}", c.elevation_mode),
            ),
            ("critical_D".to_string(), c.critical.to_string()),
            ("dangerous_d".to_string(), c.dangerous.to_string()),
            ("hysteresis".to_string(), c.hysteresis.to_string()),
            ("repulsion_ee".to_string(), format!("{:?}", c.repulsion_ee)),
            ("repulsion_cp".to_string(), format!("{:?}", c.repulsion_cp)),
            ("damping".to_string(), format!("{:?}", c.damping)),
            (
                "tpm_version".to_string(),
                env!("CARGO_PKG_VERSION").to_string(),
            ),
            (
                "log_time_offset_ns".to_string(),
                START_OFFSET_NS.to_string(),
            ),
        ];
        m.sort();
        m
    }
}

/// A bad controller parameter at its key in `[controller]`; one the file does not set (a
/// default made invalid by the control period, say) at `control_divider` or `dt`.
fn parameter_error(scene: &Scene, name: &str, message: String) -> SceneError {
    let path: Vec<&str> = std::iter::once("controller")
        .chain(name.split('.'))
        .collect();
    if let Some(span) = scene.key_span(&path) {
        return scene.error_at(&span, message);
    }
    let (key, span) = match scene.key_span(&["control_divider"]) {
        Some(span) => ("control_divider", span),
        None => ("dt", scene.key_span(&["dt"]).unwrap_or_default()),
    };
    if name == "dt" || name == "limit_gain" {
        return scene.error_at(
            &span,
            format!(
                "{key}: the control period {} s makes the default of {message}",
                scene.dt * f64::from(scene.control_divider)
            ),
        );
    }
    scene.error_at(&scene.spans.controller, message)
}

/// The scene's chain of `robot`: `base_link` to `tip_link`, by default the URDF's single root
/// and leaf.
pub fn scene_chain(scene: &Scene, robot: &Robot) -> Result<Chain, SimError> {
    let base = match &scene.base_link {
        Some(b) => b.clone(),
        None => single(&robot.root_links(), "root", scene)?,
    };
    let tip = match &scene.tip_link {
        Some(t) => t.clone(),
        None => single(&robot.leaf_links(), "leaf", scene)?,
    };
    Chain::from_robot(robot, &base, &tip).map_err(|source| {
        let key = match &source {
            kinematics::KinematicsError::UnknownLink { link } if *link == base => "base_link",
            _ => "tip_link",
        };
        let span = scene.key_span(&[key]).unwrap_or(scene.spans.robot.clone());
        let at = format!("{key}: {source} in {}", scene.robot_path.display());
        scene.error_at(&span, at).into()
    })
}

/// An error at `span` unless `link` is on the chain.
fn link_on_chain(
    scene: &Scene,
    chain: &Chain,
    key: &str,
    span: &Range<usize>,
    link: &str,
) -> Result<(), SceneError> {
    if chain.frame(link).is_some() {
        return Ok(());
    }
    let names: Vec<&str> = chain.frames().iter().map(|f| f.name.as_str()).collect();
    Err(scene.error_at(
        span,
        format!(
            "{key}: link `{link}` is not on the chain (its links are {})",
            names.join(", ")
        ),
    ))
}

/// The links, joints and joint targets the `[[tasks]]` name, against the chain: an error at the
/// key (`tasks[i].link`, `.from`, `.to`, `.joints[k]`, `.q`).
fn check_tasks(scene: &Scene, chain: &Chain) -> Result<(), SceneError> {
    let Some(specs) = &scene.controller.tasks else {
        return Ok(());
    };
    for (i, spec) in specs.iter().enumerate() {
        let index = i.to_string();
        let span = |key: &[&str]| {
            let mut path = vec!["tasks", index.as_str()];
            path.extend_from_slice(key);
            scene.key_span(&path).unwrap_or_default()
        };
        let links: Vec<(&str, &Option<String>)> = match spec {
            TaskSpec::Position { link, .. }
            | TaskSpec::Pose { link, .. }
            | TaskSpec::Orientation { link, .. } => vec![("link", link)],
            TaskSpec::Elevation { from, to, .. } => vec![("from", from), ("to", to)],
            _ => Vec::new(),
        };
        for (key, link) in links {
            if let Some(l) = link {
                link_on_chain(scene, chain, &format!("tasks[{i}].{key}"), &span(&[key]), l)?;
            }
        }
        let TaskSpec::Posture { joints, q, .. } = spec else {
            continue;
        };
        let names: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
        for (k, joint) in joints.iter().flatten().enumerate() {
            if !names.contains(&joint.as_str()) {
                return Err(scene.error_at(
                    &span(&["joints", &k.to_string()]),
                    format!(
                        "tasks[{i}].joints[{k}]: joint `{joint}` is not on the chain (its joints are {})",
                        names.join(", ")
                    ),
                ));
            }
        }
        let expected = joints.as_ref().map_or(names.len(), Vec::len);
        if let Some(q) = q.as_ref().filter(|q| q.len() != expected) {
            return Err(scene.error_at(
                &span(&["q"]),
                format!(
                    "tasks[{i}].q has {} values for the task's {expected} joints",
                    q.len()
                ),
            ));
        }
    }
    Ok(())
}

/// `ee_link` and `elevation_axis` of the scene (or their defaults: the chain's tip link, and
/// [`Chain::default_elevation_axis`]) into the controller configuration; a link that is not on
/// the chain is an error at its key.
fn resolve_links(scene: &mut Scene, chain: &Chain) -> Result<(), SimError> {
    let on_chain =
        |key: &str, span: &Range<usize>, link: &str| link_on_chain(scene, chain, key, span, link);
    let ee_link = match &scene.ee_link {
        Some(l) => {
            on_chain("ee_link", &scene.spans.ee_link, l)?;
            l.clone()
        }
        None => chain.tip().name.clone(),
    };
    let axis = match &scene.elevation_axis {
        Some(ElevationAxis::Off) => None,
        Some(ElevationAxis::Between { from, to }) => {
            for l in [from, to] {
                on_chain("elevation_axis", &scene.spans.elevation_axis, l)?;
            }
            if from == to {
                return Err(scene
                    .error_at(
                        &scene.spans.elevation_axis,
                        format!("elevation_axis: `from` and `to` are the same link `{from}`"),
                    )
                    .into());
            }
            Some((from.clone(), to.clone()))
        }
        None => chain.default_elevation_axis().map(|(f, t)| {
            (
                chain.frame_info(f).name.clone(),
                chain.frame_info(t).name.clone(),
            )
        }),
    };
    check_tasks(scene, chain)?;
    let c = &mut scene.controller;
    c.ee_link = ee_link;
    match axis {
        Some((from, to)) => {
            c.elevation_from = from;
            c.elevation_to = to;
        }
        None => c.elevation_mode = control::ElevationMode::Off,
    }
    Ok(())
}

/// The default control points: one per moving link with collision geometry, named after it.
pub fn whole_arm_points(chain: &Chain, arm: &ArmGeometry) -> Vec<control::ControlPointSpec> {
    arm.frames()
        .map(|f| {
            let name = &chain.frames()[f].name;
            control::ControlPointSpec::link_geometry(name, name)
        })
        .collect()
}

fn single(names: &[&str], what: &str, scene: &Scene) -> Result<String, SimError> {
    // Read again only to locate the error.
    let urdf = std::fs::read_to_string(&scene.robot_path).unwrap_or_default();
    let place = match names.get(1) {
        Some(second) => kinematics::urdf::element_place(&scene.robot_path, &urdf, "link", second),
        None => scene.robot_path.display().to_string(),
    };
    match names {
        [one] => Ok(one.to_string()),
        _ => Err(scene
            .error_at(
                &scene.spans.robot,
                format!(
                    "robot {place}: the robot has {} {what} links ({}); name the {} link in the scene",
                    names.len(),
                    names.join(", "),
                    if what == "root" {
                        "base_link"
                    } else {
                        "tip_link"
                    }
                ),
            )
            .into()),
    }
}

fn check_q0(scene: &Scene, chain: &Chain) -> Result<(), SimError> {
    let n = chain.dof();
    if scene.q0.len() != n {
        return Err(scene
            .error_at(
                &scene.spans.q0,
                format!("q0 has {} values, the robot has {n} joints", scene.q0.len()),
            )
            .into());
    }
    for (j, (q, joint)) in scene.q0.iter().zip(chain.joints()).enumerate() {
        if let Some(l) = joint.limit
            && joint.kind != kinematics::JointKind::Continuous
            && (*q < l.lower || *q > l.upper)
        {
            return Err(scene
                .error_at(
                    &scene.spans.q0,
                    format!(
                        "q0[{j}] = {q} is outside the limits [{}, {}] of `{}`",
                        l.lower, l.upper, joint.name
                    ),
                )
                .into());
        }
    }
    Ok(())
}

/// `--duration`: positive, and no more ticks than [`crate::scene::MAX_STEPS`].
fn check_duration_argument(duration: f64, dt: f64) -> Result<(), SimError> {
    let message = if !(duration.is_finite() && duration > 0.0) {
        format!(
            "--duration must be a positive number of seconds, got {}",
            num(duration)
        )
    } else {
        match check_steps(duration, dt) {
            Ok(_) => return Ok(()),
            Err(m) => format!("--duration {}: {m}", num(duration)),
        }
    };
    Err(SimError::Argument { message })
}

/// The scene's URDF and its text; every error at the scene's `robot` line, then the URDF's own
/// place.
fn load_robot(scene: &Scene) -> Result<(Robot, String), SimError> {
    let path = &scene.robot_path;
    let robot_error = |at: String| scene.error_at(&scene.spans.robot, format!("robot {at}"));
    let text = kinematics::read_text(path, kinematics::urdf::MAX_URDF_BYTES).map_err(|e| {
        robot_error(match e {
            kinematics::TextError::Utf8 { line, column, .. } => {
                format!("{}:{line}:{column}: invalid UTF-8", path.display())
            }
            e => format!("{}: {e}", path.display()),
        })
    })?;
    let robot = kinematics::parse_urdf(&text).map_err(|e| robot_error(e.located(path)))?;
    Ok((robot, text))
}

/// A mesh of the URDF that cannot be loaded, at the scene's `package_dirs` line (where the
/// folders searched are given; its `robot` line without one), with the URDF's `<mesh>` line and
/// every path tried.
fn mesh_error(scene: &Scene, e: kinematics::UrdfError) -> SimError {
    let span = if scene.spans.package_dirs.is_empty() {
        &scene.spans.robot
    } else {
        &scene.spans.package_dirs
    };
    scene.error_at(span, format!("robot {e}")).into()
}

/// A massless moving link (or one whose inertia no body has) at the scene's `robot` line and
/// the link's line (its `<inertia>`'s) in the URDF.
fn locate_mass(scene: &Scene, urdf_text: &str, e: SimError) -> SimError {
    let path = &scene.robot_path;
    let at = match &e {
        SimError::LinkMass { link } => {
            kinematics::urdf::element_place(path, urdf_text, "link", link)
        }
        SimError::LinkInertia { link, .. } => {
            kinematics::urdf::inertia_place(path, urdf_text, link)
        }
        _ => return e,
    };
    scene
        .error_at(&scene.spans.robot, format!("robot {at}: {e}"))
        .into()
}

/// The scene's obstacles against the arm at q0: the first link an obstacle intersects is an
/// error at that obstacle's entry.
fn check_start(scene: &Scene, model: &ArmModel, urdf_text: &str) -> Result<(), SimError> {
    let hits = model
        .intersections(&scene.q0, &scene.obstacles)
        .map_err(|e| locate_mass(scene, urdf_text, e))?;
    if let Some((link, obstacle)) = hits.first() {
        let i = scene
            .obstacles
            .iter()
            .position(|o| &o.name == obstacle)
            .unwrap_or(0);
        let span = scene.spans.obstacles.get(i).cloned().unwrap_or_default();
        return Err(scene
            .error_at(
                &span,
                format!(
                    "obstacle `{obstacle}` intersects link `{link}` at t = 0 ({})",
                    if scene.spans.q0.is_empty() {
                        format!("the default q0 {:?}: give one", scene.q0)
                    } else {
                        "q0".into()
                    }
                ),
            )
            .into());
    }
    Ok(())
}

/// One warning per chain joint whose URDF effort limit cannot hold the physics arm still at
/// q0 under the physics' gravity, located at the joint's element.
fn effort_warnings(
    scene: &Scene,
    model: &ArmModel,
    urdf_text: &str,
) -> Result<Vec<String>, SimError> {
    let gravity = PhysicsConfig::default().gravity;
    let short = model
        .effort_shortfalls(&scene.q0, gravity)
        .map_err(|e| locate_mass(scene, urdf_text, e))?;
    Ok(short
        .iter()
        .map(|s| {
            let unit = s.unit;
            format!(
                "{}: joint `{}` needs {:.3} {unit} to hold q0 against gravity, more than its \
                 effort limit of {} {unit}: the physics arm's motor saturates and the arm sags \
                 away from the command (see the summary's lag; raise the limit or run \
                 --physics none)",
                kinematics::urdf::element_place(&scene.robot_path, urdf_text, "joint", &s.joint),
                s.joint,
                s.needed,
                s.limit
            )
        })
        .collect())
}

/// `Diverged` naming `what[i]`, the first value that is not finite.
fn finite(t: f64, values: &[f64], what: &str) -> Result<(), SimError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(SimError::Diverged {
            t,
            what: format!("{what}[{i}]"),
        }),
    }
}

/// The arm: Rapier, or the exact integration of the command.
enum Plant {
    Rapier(Box<PhysicsWorld>),
    Ideal { q: Vec<f64>, qdot: Vec<f64> },
}

impl Plant {
    /// The arm of `prepared` at q0, at rest.
    fn new(prepared: &Prepared) -> Result<Plant, SimError> {
        let scene = &prepared.scene;
        Ok(match prepared.physics {
            PhysicsMode::Rapier => {
                let cfg = PhysicsConfig {
                    dt: scene.dt,
                    ..PhysicsConfig::default()
                };
                Plant::Rapier(Box::new(PhysicsWorld::with_model(
                    &prepared.model,
                    &scene.q0,
                    &scene.obstacles,
                    &cfg,
                )?))
            }
            PhysicsMode::None => Plant::Ideal {
                q: scene.q0.clone(),
                qdot: vec![0.0; scene.q0.len()],
            },
        })
    }

    /// The joint state now.
    fn read(&self, q: &mut [f64], qdot: &mut [f64]) {
        match self {
            Plant::Rapier(world) => {
                world.joint_positions(q);
                world.joint_velocities(qdot);
            }
            Plant::Ideal { q: qi, qdot: vi } => {
                q.copy_from_slice(qi);
                qdot.copy_from_slice(vi);
            }
        }
    }

    /// One step of `dt` under the joint-rate command.
    fn step(&mut self, cmd: &[f64], dt: f64) {
        match self {
            Plant::Rapier(world) => world.step(cmd),
            Plant::Ideal { q: qi, qdot: vi } => {
                for (qj, v) in qi.iter_mut().zip(cmd) {
                    *qj += v * dt;
                }
                vi.copy_from_slice(cmd);
            }
        }
    }
}

/// A lag of the physics arm behind its integrated command this large (rad, or m) is reported
/// once with the torque that holding the arm there takes (the summary's `lag_onset`), and by
/// `tpm check-limits` as the arm not following its command: a hundred times what the shipped
/// arms lag in a run (docs/robots.md).
pub const LAG_ONSET: f64 = 1e-2;

/// The holding torques when the lag passes [`LAG_ONSET`], and the effort limits.
struct LagScratch {
    torques: Vec<f64>,
    efforts: Vec<f64>,
}

/// The physics arm's lag behind its integrated command at `t` into `summary`, and the first
/// time it passes [`LAG_ONSET`], with the holding torque then. Allocates nothing.
fn note_lag(
    world: &mut PhysicsWorld,
    t: f64,
    q: &[f64],
    chain: &Chain,
    lag: &mut LagScratch,
    summary: &mut SummaryBuilder,
) {
    let q_ref = world.integrated_command();
    summary.add_lag(t, q_ref, q);
    if summary.has_lag_onset() {
        return;
    }
    let Some((j, worst)) = worst_lag(q_ref, q).filter(|w| w.1 > LAG_ONSET) else {
        return;
    };
    world.holding_torques_now(&mut lag.torques);
    let unit = crate::physics::effort_unit(chain.joints()[j].kind);
    summary.set_lag_onset(LagOnsetAt {
        time: t,
        joint: j,
        lag: worst,
        threshold: LAG_ONSET,
        holding_torque: lag.torques[j].abs(),
        effort_limit: lag.efforts[j],
        unit,
    });
}

/// The joint furthest behind `q_ref`, and by how much.
fn worst_lag(q_ref: &[f64], q: &[f64]) -> Option<(usize, f64)> {
    q_ref
        .iter()
        .zip(q)
        .map(|(a, b)| (a - b).abs())
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))
}

/// Each joint's name and velocity limit (infinite without one), for the summary.
fn joint_rate_limits(chain: &Chain) -> Vec<(String, f64)> {
    chain
        .joints()
        .iter()
        .map(|j| {
            (
                j.name.clone(),
                j.limit.map_or(f64::INFINITY, |l| l.velocity),
            )
        })
        .collect()
}

/// Some watched point is inside an obstacle (the contact of `--physics none`).
fn inside_an_obstacle(record: &control::TickRecord) -> bool {
    record
        .points
        .iter()
        .any(|p| p.nearest.is_some() && p.distance < 0.0)
}

/// Runs a prepared scene to its end or until `stop` is set. `progress(t, duration)` is called
/// about a hundred times, `sink` once per controller tick; an error of the sink stops the run.
/// Opening and closing a log around the run is the caller's (`report::run_logged`).
pub fn run(
    prepared: &mut Prepared,
    stop: &AtomicBool,
    progress: &mut dyn FnMut(f64, f64),
    sink: &mut dyn TickSink,
) -> Result<Summary, SimError> {
    let scene = &prepared.scene;
    let n = prepared.controller.chain().dof();
    let dt = scene.dt;
    let divider = scene.control_divider as u64;
    let steps =
        check_steps(prepared.duration, dt).map_err(|message| SimError::Argument { message })?;
    let mut obstacles = ObstacleSet::new(&scene.obstacles).with_arm(prepared.arm.clone());
    let mut plant = Plant::new(prepared)?;
    let mut lag = LagScratch {
        torques: vec![0.0; n],
        efforts: vec![f64::MAX; n],
    };
    if let Plant::Rapier(world) = &plant {
        world.effort_limits(&mut lag.efforts);
    }
    let joints = joint_rate_limits(prepared.controller.chain());
    let mut summary =
        SummaryBuilder::new(dt * divider as f64, prepared.controller.record(), &joints);
    let mut q = scene.q0.clone();
    let mut qdot = vec![0.0; n];
    let mut cmd = vec![0.0; n];
    let mut obstacle_poses: Vec<Isometry3<f64>> = vec![Isometry3::identity(); obstacles.len()];
    let mut geometric_contacts = 0u64;
    let mut interrupted = false;
    let wall = Instant::now();
    let report_every = (steps / 100).max(1);

    let result = (|| -> Result<(), SimError> {
        for step in 0..steps {
            let t = step as f64 * dt;
            if step % report_every == 0 {
                progress(t, prepared.duration);
            }
            if stop.load(Ordering::Relaxed) {
                interrupted = true;
                break;
            }
            plant.read(&mut q, &mut qdot);
            finite(t, &q, "joint position q")?;
            if let Plant::Rapier(world) = &mut plant {
                note_lag(
                    world,
                    t,
                    &q,
                    prepared.controller.chain(),
                    &mut lag,
                    &mut summary,
                );
            }
            obstacles.set_time(t);
            if step % divider == 0 {
                let started = Instant::now();
                prepared.controller.step(t, &q, &obstacles)?;
                let elapsed = started.elapsed().as_secs_f64();
                let record = prepared.controller.record();
                finite(t, record.qdot_cmd.as_slice(), "commanded joint rate q_dot")?;
                if let Some(task) = record.tasks.iter().find(|k| !k.error.is_finite()) {
                    let what = format!("error of task `{}`", task.name);
                    return Err(SimError::Diverged { t, what });
                }
                cmd.copy_from_slice(record.qdot_cmd.as_slice());
                summary.add(record, elapsed);
                for (i, pose) in obstacle_poses.iter_mut().enumerate() {
                    *pose = obstacles.pose(i);
                }
                let frame = TickFrame {
                    t,
                    q: &q,
                    qdot_measured: &qdot,
                    qdot_applied: &cmd,
                    kinematics: prepared.controller.kinematics(),
                    obstacle_poses: &obstacle_poses,
                    record,
                };
                let sink_started = Instant::now();
                sink.tick(&frame).map_err(SimError::Sink)?;
                summary.add_time(Stage::Recording, sink_started.elapsed().as_secs_f64());
                if matches!(plant, Plant::Ideal { .. }) && inside_an_obstacle(record) {
                    geometric_contacts += 1;
                }
            }
            let physics_started = Instant::now();
            plant.step(&cmd, dt);
            summary.add_time(Stage::Physics, physics_started.elapsed().as_secs_f64());
        }
        Ok(())
    })();
    progress(prepared.duration.min(steps as f64 * dt), prepared.duration);

    result?;
    let contacts = match &plant {
        Plant::Rapier(world) => world.contacts().events as u64,
        Plant::Ideal { .. } => geometric_contacts,
    };
    let c = prepared.controller.config();
    let summary = summary.finish(
        [
            &prepared.scene.name,
            c.solver.as_str(),
            c.policy.as_str(),
            prepared.physics.as_str(),
        ],
        wall.elapsed().as_secs_f64(),
        contacts,
        interrupted,
        prepared.warnings.clone(),
    );
    match summary.non_finite() {
        Some((what, value)) => Err(SimError::NotFinite { what, value }),
        None => Ok(summary),
    }
}
