#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

mod damping;
mod error;
mod jacobi;
#[cfg(feature = "json")]
pub mod json;
mod projection;
mod sns;
mod solver;
mod ss;
mod stack;
mod tpm;
mod vocabulary;

// The solve bench's pseudo-random stacks, for the unit tests too.
#[cfg(test)]
#[path = "../benches/stacks/mod.rs"]
mod bench_stacks;

pub use damping::Damping;
pub use error::PriorityError;
pub use projection::RowProjection;
pub use sns::{RESIDUAL_ATOL, RESIDUAL_RTOL, SnsSolution, SnsSolver};
pub use solver::{RANK_RTOL, Solution, Solver, SolverKind, TaskState};
pub use stack::Stack;
pub use vocabulary::UnknownName;
