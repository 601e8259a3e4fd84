//! The end-effector position task of eqs. (4)-(6).

use super::{Nearest, away_direction, nearest_with_repulsion};
use crate::config::Repulsion;
use crate::record::Region;
use crate::task::{
    Evaluation, Rank, Signal, Task, TaskContext, TaskTarget, Watched, rows_from_columns,
};
use crate::trajectory::Target;
use kinematics::{Chain, FrameId, point_jacobian_world, point_world};
use nalgebra::{Matrix3xX, Point3, Vector3};

/// The point-tracking part shared by the position and pose tasks: r_d(t), r_dot_d(t), the
/// repulsive feed-forward r_dot_o of eq. (5) and the point's region.
#[derive(Clone, Debug)]
pub(crate) struct PointTracking {
    pub frame: FrameId,
    pub offset: Vector3<f64>,
    pub target: Target,
    pub kp: f64,
    pub repulsion: Repulsion,
    eta: Vector3<f64>,
    region: Region,
    jacobian: Matrix3xX<f64>,
}

/// What [`PointTracking::evaluate`] found, for the record and the ordering.
pub(crate) struct PointState {
    pub position: Point3<f64>,
    pub desired: Point3<f64>,
    pub desired_velocity: Vector3<f64>,
    pub repulsion: Vector3<f64>,
    pub error: Vector3<f64>,
    pub nearest: Nearest,
    pub region: Region,
}

impl PointState {
    /// The first four signals: position, desired, desired_velocity, repulsion.
    pub fn write_signals(&self, signals: &mut [Signal]) {
        for (signal, v) in signals.iter_mut().zip([
            self.position.coords,
            self.desired.coords,
            self.desired_velocity,
            self.repulsion,
        ]) {
            signal.values.copy_from_slice(v.as_slice());
        }
    }
}

impl PointTracking {
    pub fn new(
        chain: &Chain,
        frame: FrameId,
        offset: Vector3<f64>,
        target: Target,
        kp: f64,
        repulsion: Repulsion,
    ) -> Self {
        Self {
            frame,
            offset,
            target,
            kp,
            repulsion,
            eta: Vector3::z(),
            region: Region::Safe,
            jacobian: Matrix3xX::zeros(chain.dof()),
        }
    }

    pub fn position(&self, ctx: &TaskContext<'_>) -> Point3<f64> {
        point_world(ctx.chain, ctx.data, self.frame, &self.offset)
    }

    /// A = J_1 (3 rows into `a`), b = r_dot_d + r_dot_o + K_p1 (r_d - r) (eqs. 4-6).
    pub fn evaluate(&mut self, ctx: &TaskContext<'_>, a: &mut [f64], b: &mut [f64]) -> PointState {
        let p = self.position(ctx);
        point_jacobian_world(ctx.chain, ctx.data, self.frame, &p, &mut self.jacobian);
        rows_from_columns(self.jacobian.as_slice(), 3, a);
        let (r_d, rdot_d) = self.target.sample(ctx.t);
        let (near, rdot_o) = nearest_with_repulsion(ctx.obstacles, &p, &self.repulsion, self.eta);
        self.eta = away_direction(&p, &near, self.eta);
        let e = r_d - p;
        let b1 = rdot_d + rdot_o + e * self.kp;
        b.copy_from_slice(b1.as_slice());
        self.region = ctx.thresholds.classify(near.distance, self.region);
        PointState {
            position: p,
            desired: r_d,
            desired_velocity: rdot_d,
            repulsion: rdot_o,
            error: e,
            nearest: near,
            region: self.region,
        }
    }
}

/// Position of a point fixed in a frame (the end-effector), tracking a path or a streamed
/// target, pushed off the obstacles by the feed-forward of eq. (5):
/// A = J (3 x n), b = r_dot_d + r_dot_o + K_p (r_d - r). Task coordinate: r (m).
/// Error: ||r_d - r|| (m); cost: the point's distance to its nearest obstacle.
#[derive(Clone, Debug)]
pub struct PositionTask {
    name: String,
    pub(crate) point: PointTracking,
}

pub(crate) const POSITION_SIGNALS: &[(&str, usize)] = &[
    ("position", 3),
    ("desired", 3),
    ("desired_velocity", 3),
    ("repulsion", 3),
];

impl PositionTask {
    /// The point `offset` of `frame` tracks `target` with gain `kp` (1/s).
    pub fn new(
        name: &str,
        chain: &Chain,
        frame: FrameId,
        offset: Vector3<f64>,
        target: Target,
        kp: f64,
        repulsion: Repulsion,
    ) -> Self {
        Self {
            name: name.into(),
            point: PointTracking::new(chain, frame, offset, target, kp, repulsion),
        }
    }

    /// Replaces the target (a path, or a streamed point with its velocity).
    pub fn set_position(&mut self, target: Target) {
        self.point.target = target;
    }

    /// What the task follows.
    pub fn target(&self) -> &Target {
        &self.point.target
    }
}

impl Task for PositionTask {
    fn name(&self) -> &str {
        &self.name
    }

    fn kind(&self) -> &'static str {
        "position"
    }

    fn unit(&self) -> &'static str {
        "m"
    }

    fn dim(&self) -> usize {
        3
    }

    fn rank(&self) -> Rank {
        Rank::PinnedFirst
    }

    fn watches_point(&self) -> bool {
        true
    }

    fn signals(&self) -> Vec<(&'static str, usize)> {
        POSITION_SIGNALS.to_vec()
    }

    fn evaluate(
        &mut self,
        ctx: &TaskContext<'_>,
        a: &mut [f64],
        b: &mut [f64],
        signals: &mut [Signal],
    ) -> Evaluation {
        let s = self.point.evaluate(ctx, a, b);
        s.write_signals(signals);
        Evaluation {
            error: s.error.norm(),
            cost: s.nearest.distance,
            region: s.region,
            in_stack: true,
            point: Some(Watched {
                position: s.position,
                nearest: s.nearest,
            }),
        }
    }

    fn coordinate(&mut self, ctx: &TaskContext<'_>, x: &mut [f64]) {
        x.copy_from_slice(self.point.position(ctx).coords.as_slice());
    }

    fn set_target(&mut self, target: &TaskTarget<'_>) -> bool {
        match *target {
            TaskTarget::Point { position, velocity } => {
                self.set_position(Target::Streamed { position, velocity });
                true
            }
            _ => false,
        }
    }
}
