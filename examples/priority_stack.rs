//! A strict priority stack solved with the Task Priority Matrix (`tpm-priority`), no robot:
//! three tasks on four variables, the third a combination of the first two, so the TPM marks it
//! dependent and F says of which rows (§1.3, eq. 2: x = A^# F b).
//!
//!     cargo run --example priority_stack

use nalgebra::DMatrix;
use priority::{Damping, PriorityError, Solver, SolverKind, Stack, TaskState};

/// What the example computes, for its test.
#[derive(Debug)]
pub struct Outcome {
    /// The TPM's solution.
    pub x: Vec<f64>,
    /// Siciliano–Slotine's solution of the same stack (undamped, it must equal the TPM's).
    pub x_ss: Vec<f64>,
    /// The task priority matrix F, m x m in stack order.
    pub f: DMatrix<f64>,
    /// Each task's state.
    pub states: Vec<TaskState>,
    /// ||A_k x - b_k|| per task.
    pub residuals: Vec<f64>,
}

/// Task 1: x0 + x1 = 1. Task 2: x2 - x3 = 2. Task 3: 2 x0 + 2 x1 + x2 - x3 = 10, which is
/// 2 (task 1) + (task 2) asking 10 where the higher tasks give 2 * 1 + 2 = 4.
pub fn run() -> Result<Outcome, PriorityError> {
    let n = 4;
    // All storage is allocated here; clear/push/solve allocate nothing afterwards.
    let mut stack = Stack::new(n, 3, 3);
    let mut solver = Solver::new(n, 3, 3);
    let mut reference = Solver::new(n, 3, 3);
    stack.push_row_major(&[1.0, 1.0, 0.0, 0.0], &[1.0])?;
    stack.push_row_major(&[0.0, 0.0, 1.0, -1.0], &[2.0])?;
    stack.push_row_major(&[2.0, 2.0, 1.0, -1.0], &[10.0])?;
    let exact = Damping::none();
    let x_ss = reference
        .solve(SolverKind::SicilianoSlotine, &stack, &exact)?
        .x()
        .iter()
        .copied()
        .collect();
    let sol = solver.solve(SolverKind::Tpm, &stack, &exact)?;
    Ok(Outcome {
        x: sol.x().iter().copied().collect(),
        x_ss,
        f: sol.f().expect("the TPM computes F").into_owned(),
        states: sol.states().to_vec(),
        residuals: sol.residuals().to_vec(),
    })
}

fn main() -> Result<(), PriorityError> {
    let o = run()?;
    println!("stack: x0 + x1 = 1 > x2 - x3 = 2 > 2 x0 + 2 x1 + x2 - x3 = 10 (n = 4)");
    println!("x (TPM)                = {:.6?}", o.x);
    println!("x (Siciliano–Slotine)  = {:.6?}", o.x_ss);
    println!("F =");
    for row in o.f.row_iter() {
        let row: Vec<String> = row.iter().map(|v| format!("{v:9.6}")).collect();
        println!("    [{}]", row.join(" "));
    }
    for (k, (state, r)) in o.states.iter().zip(&o.residuals).enumerate() {
        println!("task {}: {state:?}, residual {r:.6}", k + 1);
    }
    Ok(())
}
