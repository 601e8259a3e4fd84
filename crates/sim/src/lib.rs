//! sim

pub mod error;
pub mod obstacles;
pub mod record;

pub use error::SimError;
pub use obstacles::{Motion, ObstacleSet, ObstacleShape, ObstacleSpec, validate_obstacles};
pub use record::{
    RecordError, RecordOptions, RecordStats, Recorder, RecordingSetup, RunEnd, TickFrame,
};
