//! Errors of the simulation crate.

/// What can go wrong building the simulated world.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    #[error("cannot build the physics arm: {reason}")]
    ArmModel { reason: String },
    #[error("joint state has {got} values, the chain has {expected} joints")]
    JointCount { expected: usize, got: usize },
    #[error("joint `{joint}` = {value} is outside its limits [{lower}, {upper}] or not finite")]
    JointOutOfLimits {
        joint: String,
        value: f64,
        lower: f64,
        upper: f64,
    },
    #[error("obstacle `{name}`: {reason}")]
    InvalidObstacle { name: String, reason: String },
    #[error("physics settings: {reason}")]
    InvalidPhysicsConfig { reason: String },
}
