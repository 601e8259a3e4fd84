//! `tpm solve`'s path: a stack file's text parsed (sizes checked before allocation), then
//! solved by each solver with and without damping, and by the bounded solve (the controller's:
//! its level factorizations leave their elimination to F) in a wide and a tight box. Promise: an
//! error or a solution, never a panic, a hang or an allocation beyond the stated limits; a
//! bounded solution lies in its box.
#![no_main]

use libfuzzer_sys::fuzz_target;
use priority::{Damping, SnsSolver, Solver, SolverKind};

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
    let n = stack.n();
    let mut sns = SnsSolver::new(n, stack.rows(), stack.len());
    for (lo, hi) in [(-1.0, 1.0), (-0.05, 0.1)] {
        let (lo, hi) = (vec![lo; n], vec![hi; n]);
        for kind in [SolverKind::Tpm, SolverKind::SicilianoSlotine] {
            if let Ok(sol) = sns.solve(kind, stack, &Damping::default(), &lo, &hi) {
                let mut inside = sol.x().iter().zip(lo.iter().zip(&hi));
                assert!(inside.all(|(x, (l, h))| l <= x && x <= h));
            }
        }
    }
    for k in 0..stack.len() {
        let _ = parsed.label(k);
    }
});
