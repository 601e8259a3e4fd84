//! Errors of chain construction and configuration checks.

pub use crate::urdf::UrdfError;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum KinematicsError {
    #[error(transparent)]
    Urdf(#[from] UrdfError),
    #[error("unknown link `{link}`")]
    UnknownLink { link: String },
    #[error("no unique serial path from `{base}` to `{tip}`: {reason}")]
    NoPath {
        base: String,
        tip: String,
        reason: String,
    },
    #[error("a configuration of this chain has {expected} joint values, found {found}")]
    ConfigurationLength { expected: usize, found: usize },
}
