//! The control law of §2–§3 as a pipeline, once per tick and without heap allocation after
//! [`Controller::new`]: evaluate the tasks, order them (§3.2), solve within the joint limits,
//! fill the record.

use crate::config::{ControlPointSpec, ControllerConfig, ElevationMode, TaskSpec};
use crate::error::ControlError;
use crate::joint_limits::{MotionLimits, joint_limits};
use crate::limits::{
    JointBox, JointLimit, LimitContext, PositionLimits, StepStatus, VelocityLimits,
};
use crate::obstacle::ObstacleField;
use crate::ordering::{Candidate, reorder};
use crate::record::{PointRecord, Region, TaskRecord, TickRecord};
use crate::task::{Rank, Signal, Task, TaskContext, TaskTarget, Watched};
use crate::tasks::{
    CollisionTask, ElevationTask, LinkPoint, LinkSegment, LinkShape, OrientationTask, PointSource,
    PoseTask, PositionTask, PostureTask,
};
use crate::trajectory::{Target, Trajectory};
use kinematics::{Chain, FrameId, KinematicsData, forward_kinematics};
use nalgebra::{DMatrix, DVector, Point3, Vector3};
use priority::{SnsSolver, Stack};
use std::ops::Range;

/// Index of the end-effector and elevation tasks in the report's stack ([`report_stack`]);
/// control point `i` is task `FIRST_CP + i`.
pub const EE_TASK: usize = 0;
/// Index of the elevation task in [`TickRecord::tasks`](crate::TickRecord).
pub const ELEVATION_TASK: usize = 1;
/// Index of the first control-point task in [`TickRecord::tasks`](crate::TickRecord).
pub const FIRST_CP: usize = 2;

/// The controller: a constant model (chain, configuration, tasks, limits) and the per-tick
/// workspace.
pub struct Controller {
    chain: Chain,
    config: ControllerConfig,
    trajectory: Trajectory,
    data: KinematicsData,
    tasks: Vec<Box<dyn Task>>,
    /// Rows of each task in `rows_a` / `rows_b`, in task order.
    rows: Vec<Range<usize>>,
    /// Each task's watched point in `record.points`, if it has one.
    point_of: Vec<Option<usize>>,
    /// Every task's rows of A, one after another (row-major, n entries a row).
    rows_a: Vec<f64>,
    /// The targets b, one per row of `rows_a`.
    rows_b: Vec<f64>,
    candidates: Vec<Candidate>,
    previous_order: Vec<usize>,
    position_limits: PositionLimits,
    velocity_limits: VelocityLimits,
    motion_limits: MotionLimits,
    /// The box of admissible rates of the tick: every limit's, intersected.
    bounds: JointBox,
    /// The finite-difference acceleration of the last command (0 before the first tick).
    qddot_previous: Vec<f64>,
    /// `posture_gain`'s joint-centering task, sent as the bounded solve's rest.
    centring: Option<PostureTask>,
    /// The joint-centring rates of the tick.
    rest: Vec<f64>,
    /// Where the bounded solve starts when there are acceleration or jerk limits
    /// ([`SnsSolver::solve_from`]): `f = clamp(x_u)`, the point of the tick's box nearest the
    /// last tick's unbounded solution `x_u` (rest at the first tick). Each level sends the
    /// smallest change of `f` its tasks need, and a task that does not fit is scaled from the
    /// rate `f` gives it, `A_k f + s (b_k - A_k f)` (the direction of the change kept; from rest,
    /// `s b_k`), which the box allows at `s = 0`; what the tasks leave free stays at `f`
    /// ([`SnsSolver::with_rest_to_zero`] off). Starting from the last command `u_{t-1}` instead
    /// keeps every motion no task asks for, and with the damped pivots the command drifts
    /// towards the undamped solution: self-motion built up until joints rode their velocity
    /// and position limits (last session's chaotic seed runs; far scene: q5 at its 3.56 rad/s
    /// limit and on to -2.95 rad). Bases between the two, `u_{t-1} + c dt (x_u - u_{t-1})`,
    /// measured in the README ("Commands a real arm can follow").
    from: Vec<f64>,
    ticks: u64,
    stack: Stack,
    /// The box-bounded solve (SNS) of the stack, and of the old order during a transition.
    sns: SnsSolver,
    sns_old: SnsSolver,
    transition: Transition,
    record: TickRecord,
}

/// How much a saturation may raise a higher task's residual in the bounded solve, relative to
/// its target ([`priority::SnsSolver::with_tolerance`]). With damped pivots a saturated column
/// changes the damping, not only the free joints; measured on the seed scenes (rtol, largest
/// end-effector error on-path always / on-danger, contacts): 1e-6: 0.85 / 0.40 m, 7; 1e-2:
/// 0.13 / 0.27 m, 5; 0.1: 0.12 / 0.11 m, 0 (the report's 0.11 m push-off), recovering to 0.2 mm.
const SATURATION_RTOL: f64 = 0.1;

/// A blend from the solution of the old stack order to the new one after a reordering:
/// `x = (1 - w) x_old + w x_new`, `w = 3 s^2 - 2 s^3` with `s` the time since the change over
/// the transition time (C1: no step in the command at either end). Both solutions lie in the
/// tick's box, so the blend does.
struct Transition {
    /// The order before the change.
    from: Vec<usize>,
    /// Simulation time of the change; `None` when no blend is running.
    since: Option<f64>,
    stack: Stack,
    x_new: Vec<f64>,
}

/// The report's stack (§2, §3.1) for `config`: the end-effector position task on `trajectory`
/// (eqs. 4-6), the elevation task (eqs. 7-8), then one collision task (eq. 10) per control
/// point. Task indices: [`EE_TASK`], [`ELEVATION_TASK`], [`FIRST_CP`] + i.
pub fn report_stack(
    chain: &Chain,
    config: &ControllerConfig,
    trajectory: Trajectory,
) -> Result<Vec<Box<dyn Task>>, ControlError> {
    let c = config;
    let ee_frame = frame(chain, "end-effector", &c.ee_link)?;
    let (elevation_from, elevation_to) = if c.elevation_mode == ElevationMode::Off {
        (ee_frame, ee_frame)
    } else {
        (
            frame(chain, "elevation axis (from)", &c.elevation_from)?,
            frame(chain, "elevation axis (to)", &c.elevation_to)?,
        )
    };
    let mut tasks: Vec<Box<dyn Task>> = vec![
        Box::new(PositionTask::new(
            "end_effector",
            chain,
            ee_frame,
            Vector3::from(c.ee_offset),
            Target::Path(trajectory),
            c.kp_ee,
            c.repulsion_ee,
        )),
        Box::new(ElevationTask::new(
            "elevation",
            chain,
            elevation_from,
            elevation_to,
            c.elevation_mode,
            c.elevation_smoothing,
            c.kp_elevation,
            c.dangerous + 1.0, // §3.1
        )),
    ];
    for p in &c.control_points {
        tasks.push(Box::new(collision_task(chain, c, p)?));
    }
    Ok(tasks)
}

/// The stack `config` declares ([`ControllerConfig::tasks`], the report's stack when it
/// declares none), then one collision task per control point. Point and pose tasks follow
/// `trajectory`.
pub fn build_stack(
    chain: &Chain,
    config: &ControllerConfig,
    trajectory: Trajectory,
) -> Result<Vec<Box<dyn Task>>, ControlError> {
    let Some(specs) = &config.tasks else {
        return report_stack(chain, config, trajectory);
    };
    let c = config;
    let link =
        |role: &str, l: &Option<String>| frame(chain, role, l.as_ref().unwrap_or(&c.ee_link));
    let offset = |o: &Option<[f64; 3]>| Vector3::from(o.unwrap_or(c.ee_offset));
    let mut tasks: Vec<Box<dyn Task>> = Vec::with_capacity(specs.len() + c.control_points.len());
    for spec in specs {
        let task: Box<dyn Task> = match spec {
            TaskSpec::Position {
                name,
                link: l,
                offset: o,
                kp,
            } => Box::new(PositionTask::new(
                name,
                chain,
                link(&format!("task `{name}`"), l)?,
                offset(o),
                Target::Path(trajectory.clone()),
                *kp,
                c.repulsion_ee,
            )),
            TaskSpec::Pose {
                name,
                link: l,
                offset: o,
                kp,
                kp_orientation,
                orientation,
            } => Box::new(PoseTask::new(
                name,
                chain,
                link(&format!("task `{name}`"), l)?,
                offset(o),
                Target::Path(trajectory.clone()),
                orientation.clone(),
                *kp,
                *kp_orientation,
                c.repulsion_ee,
            )),
            TaskSpec::Orientation {
                name,
                link: l,
                kp,
                orientation,
            } => Box::new(OrientationTask::new(
                name,
                chain,
                link(&format!("task `{name}`"), l)?,
                orientation.clone(),
                *kp,
            )),
            TaskSpec::Elevation { name, from, to, kp } => Box::new(ElevationTask::new(
                name,
                chain,
                frame(
                    chain,
                    &format!("task `{name}` (from)"),
                    from.as_ref().unwrap_or(&c.elevation_from),
                )?,
                frame(
                    chain,
                    &format!("task `{name}` (to)"),
                    to.as_ref().unwrap_or(&c.elevation_to),
                )?,
                c.elevation_mode,
                c.elevation_smoothing,
                *kp,
                c.dangerous + 1.0, // §3.1
            )),
            TaskSpec::Posture {
                name,
                joints,
                q,
                kp,
            } => Box::new(posture_task(chain, name, joints, q, *kp)?),
            TaskSpec::JointCentering { name, kp } => {
                Box::new(PostureTask::centering(name, chain, *kp))
            }
        };
        tasks.push(task);
    }
    for p in &c.control_points {
        tasks.push(Box::new(collision_task(chain, c, p)?));
    }
    Ok(tasks)
}

fn posture_task(
    chain: &Chain,
    name: &str,
    joints: &Option<Vec<String>>,
    q: &Option<Vec<f64>>,
    kp: f64,
) -> Result<PostureTask, ControlError> {
    let indices = match joints {
        None => (0..chain.dof()).collect(),
        Some(names) => names
            .iter()
            .map(|j| {
                chain
                    .joints()
                    .iter()
                    .position(|info| &info.name == j)
                    .ok_or_else(|| ControlError::UnknownJoint {
                        task: name.into(),
                        joint: j.clone(),
                    })
            })
            .collect::<Result<Vec<_>, _>>()?,
    };
    if let Some(q) = q.as_ref().filter(|q| q.len() != indices.len()) {
        return Err(ControlError::WrongTargetLength {
            task: name.into(),
            expected: indices.len(),
            found: q.len(),
        });
    }
    Ok(PostureTask::new(name, indices, q.clone(), kp))
}

/// The collision task of one control point, with the configuration's repulsion and policy.
pub fn collision_task(
    chain: &Chain,
    config: &ControllerConfig,
    point: &ControlPointSpec,
) -> Result<CollisionTask, ControlError> {
    let frame = frame(
        chain,
        &format!("control point `{}`", point.name),
        &point.link,
    )?;
    let from = Vector3::from(point.offset);
    let source: Box<dyn PointSource> = match point.to {
        _ if point.whole_link => Box::new(LinkShape { frame }),
        None => Box::new(LinkPoint {
            frame,
            offset: from,
        }),
        Some(to) => Box::new(LinkSegment {
            frame,
            from,
            to: Vector3::from(to),
        }),
    };
    Ok(CollisionTask::new(
        &point.name,
        chain,
        source,
        config.repulsion_cp,
        config.policy,
    ))
}

fn frame(chain: &Chain, role: &str, link: &str) -> Result<FrameId, ControlError> {
    chain.frame(link).ok_or_else(|| ControlError::UnknownLink {
        role: role.into(),
        link: link.into(),
    })
}

fn check(name: &str, value: f64, ok: bool, expected: &str) -> Result<(), ControlError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ControlError::BadParameter {
            name: name.into(),
            value,
            expected: expected.into(),
        })
    }
}

fn validate(c: &ControllerConfig) -> Result<(), ControlError> {
    check("kp_ee", c.kp_ee, c.kp_ee >= 0.0, "a gain >= 0")?;
    check(
        "kp_elevation",
        c.kp_elevation,
        c.kp_elevation >= 0.0,
        "a gain >= 0",
    )?;
    for (name, r) in [
        ("repulsion_ee", &c.repulsion_ee),
        ("repulsion_cp", &c.repulsion_cp),
    ] {
        check(
            &format!("{name}.v_max"),
            r.v_max,
            r.v_max >= 0.0,
            "a speed >= 0",
        )?;
        check(&format!("{name}.rho"), r.rho, r.rho > 0.0, "a distance > 0")?;
        check(
            &format!("{name}.alpha"),
            r.alpha,
            r.alpha > 0.0,
            "a steepness > 0",
        )?;
    }
    check("critical", c.critical, c.critical > 0.0, "D > 0")?;
    check("dangerous", c.dangerous, c.dangerous > c.critical, "d > D")?;
    check(
        "hysteresis",
        c.hysteresis,
        c.hysteresis >= 0.0,
        "a band >= 0",
    )?;
    check("dt", c.dt, c.dt > 0.0, "a period > 0")?;
    check(
        "limit_gain",
        c.limit_gain,
        c.limit_gain > 0.0 && c.limit_gain * c.dt < 1.0,
        "0 < limit_gain < 1 / dt",
    )?;
    check(
        "limit_margin",
        c.limit_margin,
        c.limit_margin >= 0.0,
        "a margin >= 0",
    )?;
    check(
        "elevation_smoothing",
        c.elevation_smoothing,
        (0.0..1.0).contains(&c.elevation_smoothing),
        "a value in [0, 1)",
    )?;
    for (name, v) in [
        ("damping.lambda_max", c.damping.lambda_max),
        ("damping.sigma_threshold", c.damping.sigma_threshold),
    ] {
        check(name, v, v >= 0.0, "a value >= 0")?;
    }
    for p in c.control_points.iter() {
        for v in p.offset.iter().chain(p.to.iter().flatten()) {
            check(
                &format!("control point {} offset", p.name),
                *v,
                true,
                "finite numbers",
            )?;
        }
    }
    for v in c.ee_offset {
        check("ee_offset", v, true, "finite numbers")?;
    }
    check(
        "posture_gain",
        c.posture_gain,
        c.posture_gain >= 0.0,
        "a gain >= 0 (0: no joint centring)",
    )?;
    check(
        "transition",
        c.transition,
        c.transition >= 0.0,
        "a time >= 0 s (0: instant)",
    )?;
    Ok(())
}

impl Controller {
    /// The stack of `config` ([`build_stack`]: the report's stack unless it declares one) on
    /// `trajectory`; allocates every buffer a tick needs.
    pub fn new(
        chain: Chain,
        config: ControllerConfig,
        trajectory: Trajectory,
    ) -> Result<Self, ControlError> {
        validate(&config)?;
        let tasks = build_stack(&chain, &config, trajectory.clone())?;
        Self::with_tasks(chain, config, trajectory, tasks)
    }

    /// A controller of the given tasks, in base order (the order of the stack when no
    /// reordering acts). `trajectory` is the path drawn for the run; the configuration's
    /// task keys (gains, control points) are not used, its thresholds, solver, damping and
    /// limits are.
    pub fn with_tasks(
        chain: Chain,
        config: ControllerConfig,
        trajectory: Trajectory,
        tasks: Vec<Box<dyn Task>>,
    ) -> Result<Self, ControlError> {
        validate(&config)?;
        let limits = joint_limits(&chain, &config.limits)?;
        crate::joint_limits::brakeable(&chain, &limits)?;
        let n = chain.dof();
        let mut rows = Vec::with_capacity(tasks.len());
        let mut point_of = Vec::with_capacity(tasks.len());
        let mut records = Vec::with_capacity(tasks.len());
        let mut points = Vec::new();
        let mut end = 0;
        for task in &tasks {
            rows.push(end..end + task.dim());
            end += task.dim();
            point_of.push(task.watches_point().then_some(points.len()));
            if task.watches_point() {
                points.push(point_record(task.name()));
            }
            records.push(task_record(task.as_ref()));
        }
        let max_rows = end;
        let n_tasks = tasks.len();
        let record = TickRecord {
            t: 0.0,
            qdot_cmd: DVector::zeros(n),
            qdot_solver: DVector::zeros(n),
            velocity_scale: 1.0,
            position_limited: vec![false; n],
            saturated: vec![false; n],
            transition: 1.0,
            acceleration_scale: 1.0,
            status: StepStatus::Nominal,
            tasks: records,
            order: Vec::with_capacity(n_tasks),
            order_changed: false,
            points,
            f_storage: DMatrix::zeros(max_rows, max_rows),
            f_rows: 0,
        };
        Ok(Self {
            data: KinematicsData::new(&chain),
            tasks,
            rows,
            point_of,
            rows_a: vec![0.0; max_rows * n],
            rows_b: vec![0.0; max_rows],
            candidates: Vec::with_capacity(n_tasks),
            previous_order: Vec::with_capacity(n_tasks),
            position_limits: PositionLimits::from_chain(
                &chain,
                config.limit_gain,
                config.limit_margin,
            ),
            velocity_limits: VelocityLimits::from_chain(&chain),
            motion_limits: MotionLimits::new(limits, config.limit_margin),
            bounds: JointBox::new(n),
            qddot_previous: vec![0.0; n],
            centring: (config.posture_gain > 0.0)
                .then(|| PostureTask::centering("posture_gain", &chain, config.posture_gain)),
            rest: vec![0.0; n],
            from: vec![0.0; n],
            ticks: 0,
            stack: Stack::new(n, max_rows, n_tasks),
            sns: SnsSolver::new(n, max_rows, n_tasks)
                .with_tolerance(SATURATION_RTOL)
                .with_rest_to_zero(false),
            // Only its command is blended in; F and the task states are the new order's.
            sns_old: SnsSolver::new(n, max_rows, n_tasks)
                .with_tolerance(SATURATION_RTOL)
                .with_rest_to_zero(false)
                .with_f(false),
            transition: Transition {
                from: Vec::with_capacity(n_tasks),
                since: None,
                stack: Stack::new(n, max_rows, n_tasks),
                x_new: vec![0.0; n],
            },
            record,
            chain,
            config,
            trajectory,
        })
    }

    /// The kinematic chain the controller drives.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The desired end-effector path.
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// The tasks in base order.
    pub fn tasks(&self) -> &[Box<dyn Task>] {
        &self.tasks
    }

    /// Streams `target` to the task named `task` (a point, an orientation, a pose or joint
    /// positions, with the velocities that enter b as feed-forward), from the next tick on.
    /// Allocates nothing: call it every tick.
    pub fn set_target(&mut self, task: &str, target: TaskTarget<'_>) -> Result<(), ControlError> {
        let t = self
            .tasks
            .iter_mut()
            .find(|t| t.name() == task)
            .ok_or_else(|| ControlError::UnknownTask { name: task.into() })?;
        if t.set_target(&target) {
            Ok(())
        } else {
            Err(ControlError::WrongTarget {
                task: task.into(),
                target: match target {
                    TaskTarget::Point { .. } => "point",
                    TaskTarget::Orientation { .. } => "orientation",
                    TaskTarget::Pose { .. } => "pose",
                    TaskTarget::Joints(_) => "joint",
                },
            })
        }
    }

    /// The task named `name`, to change it between ticks.
    pub fn task_mut(&mut self, name: &str) -> Option<&mut (dyn Task + 'static)> {
        self.tasks
            .iter_mut()
            .find(|t| t.name() == name)
            .map(|t| t.as_mut())
    }

    /// The kinematics of the last tick's q: every frame's world pose.
    pub fn kinematics(&self) -> &KinematicsData {
        &self.data
    }

    /// The stack the last tick solved, in its priority order ([`TickRecord::order`]), without
    /// the joint-centring rest the bounded solve appends below it.
    pub fn stack(&self) -> &Stack {
        &self.stack
    }

    /// The record of the last tick.
    pub fn record(&self) -> &TickRecord {
        &self.record
    }

    /// One tick: q_dot_cmd for time `t` at joint positions `q` among `obstacles`.
    pub fn step(
        &mut self,
        t: f64,
        q: &[f64],
        obstacles: &dyn ObstacleField,
    ) -> Result<&TickRecord, ControlError> {
        self.check_state(q)?;
        forward_kinematics(&self.chain, &mut self.data, q);
        self.record.t = t;
        self.evaluate_tasks(t, q, obstacles);
        self.order_tasks();
        self.solve_within_limits(t, q)?;
        self.fill_record();
        Ok(&self.record)
    }

    fn check_state(&self, q: &[f64]) -> Result<(), ControlError> {
        let n = self.chain.dof();
        if q.len() != n {
            return Err(ControlError::WrongJointCount {
                expected: n,
                found: q.len(),
            });
        }
        match q.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            Some((joint, &value)) => Err(ControlError::NonFiniteState { joint, value }),
            None => Ok(()),
        }
    }

    /// Every task writes its rows, error, cost and region; its watched point goes to the
    /// record; the ordering's candidates are collected.
    fn evaluate_tasks(&mut self, t: f64, q: &[f64], obstacles: &dyn ObstacleField) {
        let n = q.len();
        let ctx = TaskContext {
            chain: &self.chain,
            data: &self.data,
            q,
            obstacles,
            t,
            thresholds: self.config.thresholds(),
        };
        self.candidates.clear();
        for (k, task) in self.tasks.iter_mut().enumerate() {
            let rows = self.rows[k].clone();
            let tr = &mut self.record.tasks[k];
            let e = task.evaluate(
                &ctx,
                &mut self.rows_a[rows.start * n..rows.end * n],
                &mut self.rows_b[rows],
                &mut tr.signals,
            );
            tr.error = e.error;
            tr.cost = e.cost;
            tr.region = e.region;
            if let (Some(w), Some(i)) = (e.point, self.point_of[k]) {
                update_point(&mut self.record.points[i], &w, e.region);
            }
            let rank = task.rank();
            self.candidates.push(Candidate {
                task: k,
                cost: e.cost,
                region: e.region,
                pinned_critical: rank == Rank::PinnedFirst,
                pinned_last: rank == Rank::PinnedLast,
                in_stack: e.in_stack,
            });
        }
    }

    /// §3.2: the stack order from regions and costs, with last tick's order for hysteresis.
    fn order_tasks(&mut self) {
        let rec = &mut self.record;
        reorder(
            &self.candidates,
            &self.previous_order,
            self.config.hysteresis,
            &mut rec.order,
        );
        rec.order_changed = self.ticks > 0 && rec.order != self.previous_order;
        if rec.order_changed && self.config.transition > 0.0 {
            self.transition.from.clear();
            self.transition.from.extend_from_slice(&self.previous_order);
            self.transition.since = Some(rec.t);
        }
        self.ticks += 1;
        self.previous_order.clear();
        self.previous_order.extend_from_slice(&rec.order);
    }

    /// The tick's box of admissible rates (position, velocity, acceleration and jerk limits,
    /// around the previous command), the stack in order solved inside it task by task (SNS:
    /// saturated joints, scaled tasks), blended with the old order's solution while a
    /// transition runs.
    fn solve_within_limits(&mut self, t: f64, q: &[f64]) -> Result<(), ControlError> {
        let n = q.len();
        let rec = &mut self.record;
        fill_stack(
            &mut self.stack,
            &rec.order,
            &self.rows,
            &self.rows_a,
            &self.rows_b,
            n,
        )?;
        let ctx = LimitContext {
            q,
            qdot_previous: rec.qdot_cmd.as_slice(),
            qddot_previous: &self.qddot_previous,
            dt: self.config.dt,
        };
        self.bounds.reset();
        self.position_limits.constrain(&ctx, &mut self.bounds);
        self.velocity_limits.constrain(&ctx, &mut self.bounds);
        // Braking-aware position and jerk-aware velocity bounds, then the acceleration (and
        // jerk) band around the previous command: the box the SNS solves in.
        self.motion_limits.constrain(&ctx, &mut self.bounds);
        // Lowest priority, inside the bounded solve: joint centring (docs/ARCHITECTURE.md, D6: the seed
        // circle's minimum-norm rates drive joints into their limits and into line).
        let rest = self.centring.as_mut().map(|c| {
            c.joint_rates(q, &mut self.rest);
            self.rest.as_slice()
        });
        self.sns.set_rest(rest);
        self.sns_old.set_rest(rest);
        let (lo, hi) = (&self.bounds.lower, &self.bounds.upper);
        let (kind, damping) = (self.config.solver, &self.config.damping);
        // Started from the box's point nearest the last unbounded solution where there are
        // bands, from rest otherwise.
        let from = if self.motion_limits.is_active() {
            for (j, (f, x_u)) in self.from.iter_mut().zip(rec.qdot_solver.iter()).enumerate() {
                *f = x_u.clamp(lo[j], hi[j]);
            }
            Some(self.from.as_slice())
        } else {
            None
        };

        // The old order first, so the new order's solve is the last (its F is recorded).
        let tr = &mut self.transition;
        let weight = match tr.since {
            Some(t0) if t - t0 < self.config.transition => {
                let s = (t - t0) / self.config.transition;
                Some(s * s * (3.0 - 2.0 * s))
            }
            _ => None,
        };
        if weight.is_none() {
            tr.since = None;
        } else {
            fill_stack(
                &mut tr.stack,
                &tr.from,
                &self.rows,
                &self.rows_a,
                &self.rows_b,
                n,
            )?;
            self.sns_old
                .solve_from(kind, &tr.stack, damping, lo, hi, from)?;
        }
        let r = self
            .sns
            .solve_from(kind, &self.stack, damping, lo, hi, from)?;
        rec.qdot_solver
            .as_mut_slice()
            .copy_from_slice(r.unbounded());
        tr.x_new.copy_from_slice(r.x());
        rec.saturated.copy_from_slice(r.saturated());
        for tr in rec.tasks.iter_mut() {
            tr.scale = 1.0;
        }
        for (&task, &scale) in rec.order.iter().zip(r.scales()) {
            rec.tasks[task].scale = scale;
        }
        if let Some(w) = weight {
            let old = self.sns_old.solution();
            for (x, o) in tr.x_new.iter_mut().zip(old.x()) {
                *x = (1.0 - w) * o + w * *x;
            }
            for (s, o) in rec.saturated.iter_mut().zip(old.saturated()) {
                *s |= o;
            }
        }
        rec.transition = weight.unwrap_or(1.0);
        // The bands are part of the box and the box is convex, so the blend of two solutions
        // in it keeps every limit: nothing is scaled after the solve.
        rec.acceleration_scale = 1.0;

        let dt = self.config.dt;
        for (j, ((cmd, a), &x)) in rec
            .qdot_cmd
            .as_mut_slice()
            .iter_mut()
            .zip(self.qddot_previous.iter_mut())
            .zip(&tr.x_new)
            .enumerate()
        {
            *a = (x - *cmd) / dt;
            *cmd = x;
            // Held by the position limits: at the edge of the position box (with braking).
            let p = &self.position_limits;
            let (b_lo, b_hi) = self.motion_limits.braking(j, q[j]);
            let p_hi = (p.gain * (p.upper[j] - p.margin - q[j])).min(b_hi);
            let p_lo = (p.gain * (p.lower[j] + p.margin - q[j])).max(b_lo);
            rec.position_limited[j] = rec.saturated[j] && (x >= p_hi || x <= p_lo);
        }
        let scale = self.velocity_limits.scale(&tr.x_new);
        rec.velocity_scale = scale;
        rec.status = StepStatus::new(rec.position_limited.iter().any(|&b| b), scale < 1.0);
        Ok(())
    }

    /// F and the task states of the last solve (the one sent), and every task's residual for
    /// the command sent.
    fn fill_record(&mut self) {
        let n = self.chain.dof();
        let rec = &mut self.record;
        let solution = self.sns.last_solve();
        match solution.f() {
            Some(f) => {
                // The stack's rows: the bounded solve may have added a last task of its own.
                let (m, ld) = (self.stack.rows(), rec.f_storage.nrows());
                rec.f_rows = m;
                let dst = rec.f_storage.as_mut_slice().chunks_exact_mut(ld);
                for (dst, src) in dst.zip(f.column_iter()) {
                    dst[..m].copy_from_slice(&src.as_slice()[..m]);
                }
            }
            None => rec.f_rows = 0,
        }
        for tr in rec.tasks.iter_mut() {
            tr.in_stack = false;
            tr.rank = None;
            tr.state = None;
        }
        for (rank, &task) in rec.order.iter().enumerate() {
            let tr = &mut rec.tasks[task];
            tr.in_stack = true;
            tr.rank = Some(rank);
            tr.state = solution.states().get(rank).copied();
        }
        let qdot = rec.qdot_cmd.as_slice();
        for (tr, rows) in rec.tasks.iter_mut().zip(&self.rows) {
            let a = self.rows_a[rows.start * n..rows.end * n].chunks_exact(n);
            let sq: f64 = a
                .zip(&self.rows_b[rows.clone()])
                .map(|(row, b)| {
                    let ax: f64 = row.iter().zip(qdot).map(|(a, v)| a * v).sum();
                    (ax - b).powi(2)
                })
                .sum();
            tr.residual = sq.sqrt();
        }
    }
}

/// `stack` = the tasks of `order`, in that order.
fn fill_stack(
    stack: &mut Stack,
    order: &[usize],
    rows: &[Range<usize>],
    rows_a: &[f64],
    rows_b: &[f64],
    n: usize,
) -> Result<(), ControlError> {
    stack.clear();
    for &task in order {
        let r = rows[task].clone();
        stack.push_row_major(&rows_a[r.start * n..r.end * n], &rows_b[r])?;
    }
    Ok(())
}

fn update_point(point: &mut PointRecord, watched: &Watched, region: Region) {
    point.position = watched.position;
    point.distance = watched.nearest.distance;
    point.nearest = watched.nearest.index;
    point.closest = watched.nearest.closest;
    point.region = region;
}

fn task_record(task: &dyn Task) -> TaskRecord {
    TaskRecord {
        name: task.name().into(),
        kind: task.kind(),
        unit: task.unit(),
        dims: task.dim(),
        in_stack: false,
        rank: None,
        region: Region::Safe,
        cost: f64::INFINITY,
        error: 0.0,
        residual: 0.0,
        state: None,
        scale: 1.0,
        signals: task
            .signals()
            .iter()
            .map(|&(name, len)| Signal {
                name,
                values: vec![0.0; len],
            })
            .collect(),
    }
}

fn point_record(name: &str) -> PointRecord {
    PointRecord {
        name: name.into(),
        position: Point3::origin(),
        distance: f64::INFINITY,
        nearest: None,
        closest: Point3::origin(),
        region: Region::Safe,
    }
}
