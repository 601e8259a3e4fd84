use thiserror::Error;

/// Why a stack could not be built or solved. Indices are 0-based: `task` in stack order, `row`
/// within the task, `col` the joint.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum PriorityError {
    /// An entry of A is NaN or infinite.
    #[error("task {task}, row {row}, column {col}: entry is not finite")]
    NonFinite {
        /// Task index in stack order.
        task: usize,
        /// Row within the task.
        row: usize,
        /// Column (joint).
        col: usize,
    },
    /// An entry of b is NaN or infinite.
    #[error("task {task}, row {row}: target b is not finite")]
    NonFiniteTarget {
        /// Task index in stack order.
        task: usize,
        /// Row within the task.
        row: usize,
    },
    /// A row of A does not have n entries.
    #[error("task {task}, row {row}: {found} entries, expected n = {expected}")]
    WrongRowLength {
        /// Task index in stack order.
        task: usize,
        /// Row within the task.
        row: usize,
        /// n.
        expected: usize,
        /// Entries in the row.
        found: usize,
    },
    /// A row's squared norm overflows.
    #[error("task {task}, row {row}: entries so large that the row's squared norm overflows")]
    TooLarge {
        /// Task index in stack order.
        task: usize,
        /// Row within the task.
        row: usize,
    },
    /// A and b of a task differ in length.
    #[error("task {task}: A has {rows} rows but b has {b_len} entries")]
    TargetLength {
        /// Task index in stack order.
        task: usize,
        /// Rows of A.
        rows: usize,
        /// Entries of b.
        b_len: usize,
    },
    /// A task with no row.
    #[error("task {task}: a task needs at least one row")]
    EmptyTask {
        /// Task index in stack order.
        task: usize,
    },
    /// Nothing to solve.
    #[error("the stack has no task")]
    EmptyStack,
    /// No degree of freedom.
    #[error("n = 0: there is no degree of freedom")]
    ZeroDof,
    /// More rows or tasks than the stack was made for.
    #[error(
        "capacity exceeded: {rows} rows in {tasks} tasks, room for {max_rows} rows in {max_tasks} tasks"
    )]
    CapacityExceeded {
        /// Rows the stack would hold.
        rows: usize,
        /// Rows it has room for.
        max_rows: usize,
        /// Tasks it would hold.
        tasks: usize,
        /// Tasks it has room for.
        max_tasks: usize,
    },
    /// Stack and solver sized for different n.
    #[error("stack has n = {stack}, solver was made for n = {solver}")]
    DofMismatch {
        /// n of the stack.
        stack: usize,
        /// n of the solver.
        solver: usize,
    },
    /// An order that is not a permutation of the tasks.
    #[error("the order is not a permutation of the stack's tasks")]
    BadPermutation,
    /// A task index out of range.
    #[error("task index {index} out of range for {len} tasks")]
    TaskIndex {
        /// The index.
        index: usize,
        /// Tasks in the stack.
        len: usize,
    },
    /// A variable index out of range.
    #[error("variable index {index} out of range for n = {n}")]
    VariableIndex {
        /// The index.
        index: usize,
        /// Variables.
        n: usize,
    },
    /// A variable's box is empty or NaN.
    #[error("box of variable {index}: [{lo}, {hi}] is empty or not a number")]
    BadBox {
        /// The variable.
        index: usize,
        /// Its lower bound.
        lo: f64,
        /// Its upper bound.
        hi: f64,
    },
    /// The solution overflowed: finite rows and targets whose x is not finite (targets of the
    /// order of the largest double against small rows).
    #[error("x[{index}] of the solution is not finite: the targets are too large for their rows")]
    NonFiniteSolution {
        /// The first variable that is not finite.
        index: usize,
    },
    /// Damping parameters that are negative or not finite.
    #[error(
        "damping: sigma_threshold = {sigma_threshold} and lambda_max = {lambda_max} must be finite and >= 0"
    )]
    BadDamping {
        /// The threshold given.
        sigma_threshold: f64,
        /// The lambda_max given.
        lambda_max: f64,
    },
}
