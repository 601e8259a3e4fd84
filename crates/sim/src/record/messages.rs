//! The project's own per-tick messages, encoded as protobuf by `foxglove::Encode` (derived:
//! the schema is a `FileDescriptorSet` stored in the MCAP file, so any protobuf reader decodes
//! them). Field order is the wire order: append new fields at the end.
//!
//! Every message has a `timestamp` equal to its log time (the simulation clock plus the start
//! offset). Quantities that can be infinite (the distance to an obstacle when there is none)
//! are `optional` and absent then: Foxglove's JSON and plots reject NaN/Inf.

use foxglove::Encode;
use foxglove::schemas::Timestamp;

/// A point or vector, world frame (m, m/s).
#[derive(Encode, Clone, Copy, Debug, Default, PartialEq)]
pub struct Vec3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl From<nalgebra::Vector3<f64>> for Vec3 {
    fn from(v: nalgebra::Vector3<f64>) -> Self {
        Vec3 {
            x: v.x,
            y: v.y,
            z: v.z,
        }
    }
}

impl From<nalgebra::Point3<f64>> for Vec3 {
    fn from(p: nalgebra::Point3<f64>) -> Self {
        p.coords.into()
    }
}

/// `control::Region`: critical below D, dangerous in [D, d), safe from d up.
#[derive(Encode, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Region {
    #[default]
    Safe,
    Dangerous,
    Critical,
}

impl From<control::Region> for Region {
    fn from(r: control::Region) -> Self {
        match r {
            control::Region::Critical => Region::Critical,
            control::Region::Dangerous => Region::Dangerous,
            control::Region::Safe => Region::Safe,
        }
    }
}

/// `control::TaskKind`.
#[derive(Encode, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TaskKind {
    #[default]
    EndEffector,
    Elevation,
    Collision,
}

impl From<control::TaskKind> for TaskKind {
    fn from(k: control::TaskKind) -> Self {
        match k {
            control::TaskKind::EndEffector => TaskKind::EndEffector,
            control::TaskKind::Elevation => TaskKind::Elevation,
            control::TaskKind::Collision => TaskKind::Collision,
        }
    }
}

/// `priority::TaskState`, plus `NotSolved` for a task outside the stack (or a solver that
/// computes no states).
#[derive(Encode, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DependencyState {
    #[default]
    NotSolved,
    Independent,
    Partial,
    Dependent,
}

impl From<Option<priority::TaskState>> for DependencyState {
    fn from(s: Option<priority::TaskState>) -> Self {
        match s {
            None => DependencyState::NotSolved,
            Some(priority::TaskState::Independent) => DependencyState::Independent,
            Some(priority::TaskState::Partial) => DependencyState::Partial,
            Some(priority::TaskState::Dependent) => DependencyState::Dependent,
        }
    }
}

/// `/command`: the joint rates the controller asked for and what the arm received (rad/s).
#[derive(Encode, Clone, Debug, Default, PartialEq)]
pub struct JointCommand {
    pub timestamp: Timestamp,
    pub joint_names: Vec<String>,
    /// The controller's command, after its joint limits (`TickRecord::qdot_cmd`).
    pub commanded: Vec<f64>,
    /// The priority solver's output before any limit (`TickRecord::qdot_solver`).
    pub solver: Vec<f64>,
    /// What the simulation applied to the joints.
    pub applied: Vec<f64>,
    /// Factor (<= 1) the command was scaled by to meet the velocity limits.
    pub velocity_scale: f64,
    /// Per joint: its rate was bounded to keep it inside its position limits.
    pub position_limited: Vec<bool>,
}

/// One task of the tick (`control::TaskRecord`).
#[derive(Encode, Clone, Debug, Default, PartialEq)]
pub struct Task {
    pub name: String,
    pub kind: TaskKind,
    pub dims: u32,
    pub in_stack: bool,
    /// Position in the stack, 0 = highest priority; -1 when not in the stack.
    pub rank: i32,
    pub region: Region,
    /// §3.1 cost; absent when infinite (no obstacle).
    pub cost: Option<f64>,
    /// Task-space error (m for points, rad for the elevation).
    pub error: f64,
    /// ||A_k q_dot - b_k|| for the command sent.
    pub residual: f64,
    pub state: DependencyState,
}

/// `/control/tasks`: every task, in configuration order, and the end-effector quantities.
#[derive(Encode, Clone, Debug, Default, PartialEq)]
pub struct ControlTasks {
    pub timestamp: Timestamp,
    pub tasks: Vec<Task>,
    pub ee_position: Vec3,
    pub ee_desired: Vec3,
    /// ||ee_desired - ee_position|| (m).
    pub ee_error: f64,
    pub ee_desired_velocity: Vec3,
    /// The repulsive feed-forward of eq. (5) (m/s).
    pub ee_repulsion: Vec3,
    /// Elevation phi of the link axis (rad).
    pub elevation: f64,
}

/// One watched point (`control::PointRecord`).
#[derive(Encode, Clone, Debug, Default, PartialEq)]
pub struct ControlPoint {
    pub name: String,
    pub position: Vec3,
    /// Signed distance to the nearest obstacle surface (m); absent when there is no obstacle.
    pub distance: Option<f64>,
    /// Name of the nearest obstacle, empty when there is none.
    pub nearest: String,
    /// Index of the nearest obstacle in the scene, -1 when there is none.
    pub nearest_index: i32,
    /// Closest point on that obstacle (the point itself when there is none).
    pub closest: Vec3,
    pub region: Region,
}

/// `/control/distances`: the end-effector and each control point, with the thresholds.
#[derive(Encode, Clone, Debug, Default, PartialEq)]
pub struct ControlDistances {
    pub timestamp: Timestamp,
    /// D (m), repeated every tick so plots can draw it as a reference line.
    pub critical: f64,
    /// d (m).
    pub dangerous: f64,
    pub points: Vec<ControlPoint>,
    /// The smallest distance over the control points (the end-effector excluded); absent with
    /// no obstacle.
    pub min_distance: Option<f64>,
}

/// A row of F.
#[derive(Encode, Clone, Debug, Default, PartialEq)]
pub struct MatrixRow {
    pub values: Vec<f64>,
}

/// A task's dependency state in the stack.
#[derive(Encode, Clone, Debug, Default, PartialEq)]
pub struct StackEntry {
    pub name: String,
    pub state: DependencyState,
    /// Rows of the task.
    pub dims: u32,
}

/// `/control/priority`: the stack order, F and the dependency states.
#[derive(Encode, Clone, Debug, Default, PartialEq)]
pub struct ControlPriority {
    pub timestamp: Timestamp,
    /// Task names in stack order, highest priority first.
    pub order: Vec<String>,
    /// The same joined with " > " (one string per order, for the State Transitions panel).
    pub order_text: String,
    pub order_changed: bool,
    /// The stack in order with each task's state.
    pub stack: Vec<StackEntry>,
    /// F (m x m, rows and columns in stack order), as rows; empty when the solver has none.
    pub f: Vec<MatrixRow>,
    /// For each row of F, the name of the task it belongs to.
    pub row_tasks: Vec<String>,
}

/// `/robot_description`: the URDF text, as `std_msgs/String` has it.
#[derive(Encode, Clone, Debug, Default, PartialEq)]
pub struct RobotDescription {
    pub data: String,
}
