//! `tpm solve`'s path: a stack file's text parsed (sizes checked before allocation), then
//! solved by each solver with and without damping. Promise: an error or a solution, never a
//! panic, a hang or an allocation beyond the stated limits.
#![no_main]

use libfuzzer_sys::fuzz_target;
use priority::{Damping, Solver, SolverKind};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(parsed) = priority::json::parse_stack_json(text) else {
        return;
    };
    let stack = &parsed.stack;
    let mut solver = Solver::new(stack.n(), stack.rows(), stack.len());
    for kind in [SolverKind::Tpm, SolverKind::SicilianoSlotine, SolverKind::Pinv] {
        for damping in [Damping::default(), Damping::none()] {
            if let Ok(sol) = solver.solve(kind, stack, &damping) {
                assert_eq!(sol.x().len(), stack.n());
                assert_eq!(sol.residuals().len(), stack.len());
            }
        }
    }
    for k in 0..stack.len() {
        let _ = parsed.label(k);
    }
});
