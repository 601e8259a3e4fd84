//! The tasks of the stack, each an implementation of [`crate::Task`]: the report's
//! end-effector position (eqs. 4-6), elevation (eqs. 7-8) and collision (eq. 10) tasks; the
//! orientation and pose of any frame (rotation-vector error); a posture and joint centering;
//! and the geometry they share (nearest obstacle, eta, the repulsive velocities).

mod collision;
mod elevation;
mod geometry;
mod orientation;
mod position;
mod posture;

pub use collision::{CollisionTask, LinkPoint, LinkSegment, LinkShape, Located, PointSource};
pub use elevation::ElevationTask;
pub use geometry::{
    Nearest, away_direction, nearest, nearest_on_segment, nearest_to_link, nearest_with_repulsion,
    segment_parameter_of_point,
};
pub use orientation::{OrientationTarget, OrientationTask, PoseTask};
pub use position::PositionTask;
pub use posture::PostureTask;
