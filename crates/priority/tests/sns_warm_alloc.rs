//! `SnsSolver::solve` with the warm start on allocates nothing after `SnsSolver::new`, through
//! warm levels taken, refused and forgotten. Its own test binary: the counter is shared by the
//! binary's threads.

use alloc_count::allocations_in;
mod common;

use common::fill;
use priority::{Damping, SolverKind, Stack};

#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

#[test]
fn a_warm_started_solve_allocates_nothing() {
    let layouts: [&[usize]; 2] = [&[3, 1, 1, 1], &[3, 1, 1, 1, 1]];
    let mut stack = Stack::new(7, 8, 5);
    let mut sns = priority::SnsSolver::new(7, 8, 5).with_warm_start(true);
    let (lo, hi) = ([-0.2; 7], [0.2; 7]);
    let mut taken = 0;
    let count = allocations_in(|| {
        for step in 0..200 {
            fill(
                &mut stack,
                layouts[(step / 25) % 2],
                step as f64 * 0.01,
                false,
            );
            if step % 25 == 12 {
                sns.forget_warm_start();
            }
            for kind in [
                SolverKind::Tpm,
                SolverKind::SicilianoSlotine,
                SolverKind::Tpm,
            ] {
                let r = sns
                    .solve(kind, &stack, &Damping::default(), &lo, &hi)
                    .unwrap();
                taken += r.warm_levels();
            }
        }
    });
    assert!(taken > 0, "no level was answered warm");
    assert_eq!(count, 0, "{count} allocations");
}
