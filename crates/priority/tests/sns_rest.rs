//! `SnsSolver::with_rest_to_zero`: whether `solve_from` ends its levels with `x = 0` (what the
//! tasks leave free drawn towards rest) or leaves that part of the solution at `from`.

use priority::{Damping, SnsSolver, SolverKind, Stack};

/// `x0 + x1 + x2 = 1` with `x0` boxed in [0.9, 1.1], so the minimum-norm solution (1/3 each)
/// leaves the box; `from = (1, 0.3, -0.3)` already meets the task, so the levels change
/// nothing the task needs, and only the last level can move the null space.
fn solve(rest_to_zero: bool) -> Vec<f64> {
    let mut stack = Stack::new(3, 1, 1);
    stack.push_row_major(&[1.0, 1.0, 1.0], &[1.0]).unwrap();
    let (lo, hi) = ([0.9, -1.0, -1.0], [1.1, 1.0, 1.0]);
    let from = [1.0, 0.3, -0.3];
    let mut sns = SnsSolver::new(3, 1, 1).with_rest_to_zero(rest_to_zero);
    let r = sns
        .solve_from(
            SolverKind::Tpm,
            &stack,
            &Damping::none(),
            &lo,
            &hi,
            Some(&from),
        )
        .unwrap();
    let x = r.x().to_vec();
    let task: f64 = x.iter().sum();
    assert!((task - 1.0).abs() < 1e-12, "task missed: {x:?}");
    for j in 0..3 {
        assert!(x[j] >= lo[j] && x[j] <= hi[j], "outside the box: {x:?}");
    }
    x
}

#[test]
fn without_the_rest_level_the_null_space_stays_at_from() {
    let x = solve(false);
    for (v, f) in x.iter().zip([1.0, 0.3, -0.3]) {
        assert!((v - f).abs() < 1e-12, "{x:?}");
    }
}

#[test]
fn with_the_rest_level_the_null_space_moves_towards_rest() {
    let x = solve(true);
    // x1 and x2 drawn together (towards the minimum-norm solution), x0 towards 1/3.
    assert!((x[1] - x[2]).abs() < 0.6 - 1e-3, "{x:?}");
    assert!(x[0] < 1.0, "{x:?}");
}
