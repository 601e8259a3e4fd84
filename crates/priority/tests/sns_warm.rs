//! The bounded solve's warm start (`SnsSolver::with_warm_start`): its memory is dropped when
//! the stack's layout or the solver kind changes and by `forget_warm_start`, and a solve
//! without memory is the cold solve bit for bit.

mod common;

use common::fill;
use priority::{Damping, SnsSolution, SnsSolver, SolverKind, Stack};

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn assert_same(a: &SnsSolution, b: &SnsSolution, what: &str) {
    assert_eq!(bits(a.x()), bits(b.x()), "{what}");
    assert_eq!(bits(a.scales()), bits(b.scales()), "{what}");
    assert_eq!(a.saturated(), b.saturated(), "{what}");
}

/// A slowly changing stack (`fill`'s phase moving by 0.01 a step) in a tight box, solved by a
/// warm-start solver and a default one: the warm start answers levels where the layout stays,
/// and the first solve after each change of layout (a task more or less, rows moved between
/// tasks), after a solve with another solver kind and after `forget_warm_start` is the cold
/// solve's, bit for bit, with no warm level.
#[test]
fn the_warm_start_forgets_on_a_layout_change() {
    let layouts: [&[usize]; 3] = [&[3, 1, 1, 1], &[3, 1, 1, 1, 1], &[3, 2, 1, 1]];
    let mut stack = Stack::new(7, 8, 5);
    let mut warm = SnsSolver::new(7, 8, 5).with_warm_start(true);
    let mut cold = SnsSolver::new(7, 8, 5);
    let damping = Damping::default();
    let (lo, hi) = ([-0.2; 7], [0.2; 7]);
    let (mut taken, mut fresh) = (0, 0);
    for step in 0..300 {
        // A layout for 20 steps, then the next.
        let dims = layouts[(step / 20) % layouts.len()];
        let changed = step % 20 == 0;
        let forget = step % 20 == 10;
        let other_kind = step % 20 == 15;
        fill(&mut stack, dims, step as f64 * 0.01, false);
        if forget {
            warm.forget_warm_start();
        }
        if other_kind {
            // Siciliano–Slotine's levels in between: the next TPM solve starts cold.
            warm.solve(SolverKind::SicilianoSlotine, &stack, &damping, &lo, &hi)
                .unwrap();
        }
        let w = warm
            .solve(SolverKind::Tpm, &stack, &damping, &lo, &hi)
            .unwrap()
            .clone();
        let c = cold
            .solve(SolverKind::Tpm, &stack, &damping, &lo, &hi)
            .unwrap();
        assert_eq!(
            c.warm_levels(),
            0,
            "step {step}: the default has no warm start"
        );
        assert!(
            w.x()
                .iter()
                .zip(lo.iter().zip(&hi))
                .all(|(v, (l, h))| l <= v && v <= h),
            "step {step}: {:?}",
            w.x()
        );
        if changed || forget || other_kind {
            assert_eq!(w.warm_levels(), 0, "step {step}: memory kept");
            assert_same(&w, c, &format!("step {step}"));
            fresh += 1;
        }
        taken += w.warm_levels();
    }
    assert!(fresh > 0);
    assert!(taken > 0, "no level was answered warm");
}
