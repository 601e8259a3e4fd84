//! The read-only account of one tick that the controller hands to whoever logs it.

use crate::limits::StepStatus;
use crate::task::Signal;
use nalgebra::{DMatrix, DMatrixView, DVector, Point3};
use priority::TaskState;

/// Where a distance lies with respect to the thresholds D < d (§3, docs/ARCHITECTURE.md D2):
/// below D critical, in [D, d) dangerous, from d up safe.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Region {
    /// Distance < D.
    Critical,
    /// D ≤ distance < d.
    Dangerous,
    /// Distance ≥ d.
    Safe,
}

impl Region {
    /// The name in logs: `critical`, `dangerous`, `safe`.
    pub fn as_str(self) -> &'static str {
        match self {
            Region::Critical => "critical",
            Region::Dangerous => "dangerous",
            Region::Safe => "safe",
        }
    }
}

/// One task of the tick, whether it is in the stack or not.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskRecord {
    /// Task name in logs (`end_effector`, `elevation`, a control point's name).
    pub name: String,
    /// [`crate::Task::kind`]: "position", "elevation", "collision", ...
    pub kind: &'static str,
    /// Unit of `error`.
    pub unit: &'static str,
    /// Rows of the task.
    pub dims: usize,
    /// Whether the task was in the stack this tick.
    pub in_stack: bool,
    /// Position in the stack, 0 = highest priority; `None` when not in the stack.
    pub rank: Option<usize>,
    /// Region of the task's point (the elevation task, which has none, is always `Safe`).
    pub region: Region,
    /// §3.1: the distance of the task's point to its nearest obstacle; d + 1 for the elevation.
    pub cost: f64,
    /// Task-space error, as each task defines it ([`crate::Evaluation::error`]): ||r_d - r||
    /// (m) for a point, phi (rad) for the elevation, and for a collision task how far its point
    /// is inside the dangerous distance, max(0, d - distance) (m).
    pub error: f64,
    /// ||A_k q_dot - b_k|| for the command actually sent (after the joint limits).
    pub residual: f64,
    /// Dependency state from the solve (TPM; Siciliano–Slotine from its projected block).
    pub state: Option<TaskState>,
    /// The bounded solve's scaling factor of the task's target, in [0, 1] (1 when met in full
    /// or not in the stack).
    pub scale: f64,
    /// The task's own logged vectors ([`crate::Task::signals`]).
    pub signals: Vec<Signal>,
}

/// A point whose distance to the obstacles is watched: the end-effector first, then the
/// control points in configuration order.
#[derive(Clone, Debug, PartialEq)]
pub struct PointRecord {
    /// Point name (`end_effector` or a control point's).
    pub name: String,
    /// World position (m).
    pub position: Point3<f64>,
    /// Signed distance to the nearest obstacle's surface (infinite when there is none).
    pub distance: f64,
    /// Index of the nearest obstacle.
    pub nearest: Option<usize>,
    /// Closest point on that obstacle.
    pub closest: Point3<f64>,
    /// The region of its distance, with hysteresis.
    pub region: Region,
}

/// Everything the controller decided in one tick.
#[derive(Clone, Debug)]
pub struct TickRecord {
    /// Simulation time of the tick (s).
    pub t: f64,
    /// The command: joint rates after the joint limits.
    pub qdot_cmd: DVector<f64>,
    /// What the priority solver returned, before any limit acted.
    pub qdot_solver: DVector<f64>,
    /// Factor (<= 1) by which the command was scaled down to meet the velocity limits.
    pub velocity_scale: f64,
    /// Per joint: its rate was bounded to keep it inside its position limits.
    pub position_limited: Vec<bool>,
    /// Per joint: held at an edge of the tick's box of admissible rates by the bounded solve.
    pub saturated: Vec<bool>,
    /// Factor (<= 1) by which the change of the command was scaled after the solve to meet the
    /// acceleration limits: always 1, the acceleration and jerk bands are part of the box the
    /// stack is solved in (what they cost shows in the task scales). Kept for the log.
    pub acceleration_scale: f64,
    /// Progress of the blend after a reordering (0 at the change, 1 when done or none runs).
    pub transition: f64,
    /// How the limits shaped the command.
    pub status: StepStatus,
    /// Tasks in base order (the report's stack: end-effector, elevation, then one per control
    /// point).
    pub tasks: Vec<TaskRecord>,
    /// Task indices (into `tasks`) in stack order, highest priority first.
    pub order: Vec<usize>,
    /// The stack order differs from the previous tick's (tasks added, removed or swapped).
    pub order_changed: bool,
    /// The end-effector first, then the control points.
    pub points: Vec<PointRecord>,
    /// Storage for the task priority matrix of the final solve; read it with [`Self::f`].
    pub f_storage: DMatrix<f64>,
    /// Rows (= columns) of F in `f_storage`; 0 when the solver computes none.
    pub f_rows: usize,
}

impl TaskRecord {
    /// The values of the task's signal `name` ([`crate::Task::signals`]).
    pub fn signal(&self, name: &str) -> Option<&[f64]> {
        self.signals
            .iter()
            .find(|s| s.name == name)
            .map(|s| s.values.as_slice())
    }
}

impl TickRecord {
    /// The task named `name`.
    pub fn task(&self, name: &str) -> Option<&TaskRecord> {
        self.tasks.iter().find(|t| t.name == name)
    }

    /// Names of the tasks in stack order.
    pub fn order_names(&self) -> impl Iterator<Item = &str> {
        self.order.iter().map(|&i| self.tasks[i].name.as_str())
    }

    /// The task priority matrix F (m x m, rows in stack order), if the solver computed it.
    pub fn f(&self) -> Option<DMatrixView<'_, f64>> {
        (self.f_rows > 0).then(|| self.f_storage.view((0, 0), (self.f_rows, self.f_rows)))
    }
}
