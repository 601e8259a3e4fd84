#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod error;
pub mod obstacles;
pub mod physics;
pub mod run;
pub mod scene;
pub mod summary;

pub use control::{TickFrame, TickSink};
pub use error::SimError;
pub use obstacles::{Motion, ObstacleSet, ObstacleShape, ObstacleSpec, validate_obstacles};
pub use physics::{
    ArmGeometry, ArmModel, ContactStats, EffortShortfall, MotorMode, PhysicsConfig, PhysicsWorld,
    effort_shortfalls, effort_unit, holding_torques, initial_intersections,
};
pub use run::{
    LAG_ONSET, Prepared, RunOptions, START_OFFSET_NS, run, scene_chain, whole_arm_points,
};
pub use scene::{ElevationAxis, LimitsFile, PhysicsMode, Scene, SceneError};
pub use summary::{
    LagOnset, LagOnsetAt, PhysicsLag, Stage, StageTime, StageTimes, Summary, SummaryBuilder,
};
