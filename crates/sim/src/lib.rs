//! sim

pub mod error;
pub mod obstacles;

pub use error::SimError;
pub use obstacles::{Motion, ObstacleSet, ObstacleShape, ObstacleSpec, validate_obstacles};
