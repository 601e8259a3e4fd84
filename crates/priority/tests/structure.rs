//! The structure of F (§1.3) and the rank-1 case study of the report.

mod common;

use common::{Kind, Rng, matrices, pinv, rel, scale, shape, to_stack};
use nalgebra::{DMatrix, DVector, dmatrix};
use priority::{Damping, Solver, SolverKind, Stack, TaskState};

#[test]
fn rank_one_case_gives_the_reports_f_and_x() {
    for d in [0.5, -2.0, 3.0] {
        let a1 = dmatrix![1.0, -2.0, 0.5];
        let a2 = &a1 * d;
        let (b1, b2) = (0.7, -1.3);
        let mut s = Stack::new(3, 2, 2);
        s.push(a1.as_view(), &[b1]).unwrap();
        s.push(a2.as_view(), &[b2]).unwrap();
        let mut solver = Solver::new(3, 2, 2);
        let sol = solver.solve(SolverKind::Tpm, &s, &Damping::none()).unwrap();
        let f = sol.f().unwrap();
        let expected = dmatrix![1.0, 0.0; d, 0.0];
        assert!((f - &expected).norm() < 1e-12, "F = {f}");
        let x_expected = pinv(&a1, 1e-12) * b1;
        assert!(rel(sol.x().as_slice(), x_expected.as_slice()) < 1e-12);
        assert_eq!(
            sol.states(),
            &[TaskState::Independent, TaskState::Dependent]
        );
        assert!((sol.dependency(1).unwrap()[(0, 0)] - d).abs() < 1e-12);
        // The unprioritized solution weighs both tasks: (b1 + d b2) / (1 + d^2) a1^#.
        let sol = solver
            .solve(SolverKind::Pinv, &s, &Damping::none())
            .unwrap();
        let x_bar = pinv(&a1, 1e-12) * ((b1 + d * b2) / (1.0 + d * d));
        assert!(rel(sol.x().as_slice(), x_bar.as_slice()) < 1e-12);
    }
}

fn f_of(stack: &Stack) -> DMatrix<f64> {
    let mut solver = Solver::new(stack.n(), stack.rows(), stack.len());
    solver
        .solve(SolverKind::Tpm, stack, &Damping::none())
        .unwrap()
        .f()
        .unwrap()
        .clone_owned()
}

#[test]
fn f_is_identity_when_no_task_depends_on_another() {
    let mut rng = Rng::new(3);
    for _ in 0..300 {
        let (n, dims) = shape(&mut rng, Kind::Independent);
        let (a, b) = matrices(&mut rng, Kind::Independent, n, &dims);
        let f = f_of(&to_stack(&a, &b, &dims));
        let m = a.nrows();
        assert!((f - DMatrix::identity(m, m)).norm() < 1e-9);
    }
}

#[test]
fn f_is_lower_block_triangular_with_identity_or_zero_pivots() {
    let mut rng = Rng::new(4);
    for _ in 0..300 {
        let (n, dims) = shape(&mut rng, Kind::SeveralDependent);
        let (a, b) = matrices(&mut rng, Kind::SeveralDependent, n, &dims);
        let stack = to_stack(&a, &b, &dims);
        let mut solver = Solver::new(n, stack.rows(), stack.len());
        let sol = solver
            .solve(SolverKind::Tpm, &stack, &Damping::none())
            .unwrap();
        let f = sol.f().unwrap();
        for k in 0..dims.len() {
            let rk = stack.task_rows(k);
            // Nothing right of the diagonal block.
            assert!(
                f.view((rk.start, rk.end), (rk.len(), f.ncols() - rk.end))
                    .norm()
                    < 1e-12
            );
            let diag = f.view((rk.start, rk.start), (rk.len(), rk.len()));
            match sol.states()[k] {
                TaskState::Independent => {
                    assert!((diag - DMatrix::identity(rk.len(), rk.len())).norm() < 1e-9)
                }
                TaskState::Dependent => assert!(diag.norm() < 1e-9),
                // A projector of the task's own independent part: idempotent.
                TaskState::Partial => assert!((diag * diag - diag).norm() < 1e-9),
            }
        }
        // Tasks 3.. were built as combinations of the rows above: fully dependent.
        for k in 2..dims.len() {
            assert_eq!(sol.states()[k], TaskState::Dependent);
        }
    }
}

#[test]
fn dependency_block_holds_the_combination_coefficients() {
    let mut rng = Rng::new(5);
    for _ in 0..200 {
        // Two independent higher tasks, then A_3 = C [A_1; A_2].
        let n = 6 + rng.below(6);
        let dims = [1 + rng.below(3), 1 + rng.below(3)];
        let above = dims[0] + dims[1];
        let a_above = DMatrix::from_fn(above, n, |_, _| rng.normal());
        let m3 = 1 + rng.below(4);
        let c = DMatrix::from_fn(m3, above, |_, _| rng.normal());
        let a = DMatrix::from_fn(above + m3, n, |i, j| {
            if i < above {
                a_above[(i, j)]
            } else {
                (c.row(i - above) * a_above.column(j))[0]
            }
        });
        let b = DVector::from_fn(above + m3, |_, _| rng.normal());
        let stack = to_stack(&a, &b, &[dims[0], dims[1], m3]);
        let mut solver = Solver::new(n, stack.rows(), 3);
        let sol = solver
            .solve(SolverKind::Tpm, &stack, &Damping::none())
            .unwrap();
        let dep = sol.dependency(2).unwrap();
        assert!(
            (dep - &c).norm() < 1e-9 * c.norm() * scale(&a),
            "{dep} vs {c}"
        );
        assert_eq!(sol.states()[2], TaskState::Dependent);
    }
}

#[test]
fn residuals_are_the_task_norms_of_a_x_minus_b_and_can_be_skipped() {
    let mut rng = Rng::new(9);
    for kind in [Kind::Conflicting, Kind::SeveralDependent] {
        for _ in 0..50 {
            let (n, dims) = shape(&mut rng, kind);
            let (a, b) = matrices(&mut rng, kind, n, &dims);
            let stack = to_stack(&a, &b, &dims);
            let damping = Damping::default();
            let mut with = Solver::new(n, stack.rows(), stack.len());
            let mut without = Solver::new(n, stack.rows(), stack.len()).with_residuals(false);
            for solver_kind in [SolverKind::Tpm, SolverKind::SicilianoSlotine] {
                let sol = with.solve(solver_kind, &stack, &damping).unwrap();
                let x = sol.x().clone_owned();
                let e = &a * &x - &b;
                for k in 0..dims.len() {
                    let r = stack.task_rows(k);
                    let expected = e.rows(r.start, r.len()).norm();
                    assert!((sol.residuals()[k] - expected).abs() <= 1e-12 * (1.0 + expected));
                }
                let skipped = without.solve(solver_kind, &stack, &damping).unwrap();
                assert!(skipped.residuals().is_empty());
                assert_eq!(skipped.x().as_slice(), x.as_slice());
            }
        }
    }
}
