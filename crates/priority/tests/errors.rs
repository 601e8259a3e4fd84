//! Bad input is an error, never a panic or a NaN.

use nalgebra::{DMatrix, dmatrix};
use priority::{Damping, PriorityError, Solver, SolverKind, Stack};

const KINDS: [SolverKind; 3] = [
    SolverKind::Tpm,
    SolverKind::SicilianoSlotine,
    SolverKind::Pinv,
];

#[test]
fn non_finite_entries_filled_in_place_are_reported_at_solve_with_their_place() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut s = Stack::new(3, 4, 2);
        s.push(dmatrix![1.0, 0.0, 0.0].as_view(), &[1.0]).unwrap();
        let (mut a, _) = s.push_rows(2).unwrap();
        a[(1, 2)] = bad;
        let mut solver = Solver::new(3, 4, 2);
        for kind in KINDS {
            assert_eq!(
                solver.solve(kind, &s, &Damping::default()).unwrap_err(),
                PriorityError::NonFinite {
                    task: 1,
                    row: 1,
                    col: 2
                }
            );
        }
        let mut s = Stack::new(3, 4, 2);
        let (_, mut b) = s.push_rows(2).unwrap();
        b[1] = bad;
        assert_eq!(
            solver
                .solve(SolverKind::Tpm, &s, &Damping::none())
                .unwrap_err(),
            PriorityError::NonFiniteTarget { task: 0, row: 1 }
        );
    }
}

#[test]
fn overflowing_rows_empty_stacks_zero_dof_and_bad_damping_are_errors() {
    let mut solver = Solver::new(2, 3, 3);
    let mut s = Stack::new(2, 3, 3);
    for kind in KINDS {
        assert_eq!(
            solver.solve(kind, &s, &Damping::none()).unwrap_err(),
            PriorityError::EmptyStack
        );
    }
    s.push(dmatrix![1e200, 1e200].as_view(), &[1.0]).unwrap();
    assert_eq!(
        solver
            .solve(SolverKind::Tpm, &s, &Damping::none())
            .unwrap_err(),
        PriorityError::TooLarge { task: 0, row: 0 }
    );
    let mut zero = Stack::new(0, 3, 3);
    assert_eq!(zero.push_rows(1).unwrap_err(), PriorityError::ZeroDof);
    assert_eq!(
        zero.push(DMatrix::<f64>::zeros(1, 0).as_view(), &[1.0])
            .unwrap_err(),
        PriorityError::ZeroDof
    );
    assert_eq!(
        Solver::new(0, 3, 3)
            .solve(SolverKind::Tpm, &zero, &Damping::none())
            .unwrap_err(),
        PriorityError::ZeroDof
    );
    let mut s = Stack::new(2, 3, 3);
    s.push(dmatrix![1.0, 2.0].as_view(), &[1.0]).unwrap();
    for d in [
        Damping {
            sigma_threshold: -1.0,
            lambda_max: 0.1,
        },
        Damping {
            sigma_threshold: 0.1,
            lambda_max: f64::NAN,
        },
    ] {
        assert!(matches!(
            solver.solve(SolverKind::Tpm, &s, &d),
            Err(PriorityError::BadDamping { .. })
        ));
    }
}

#[test]
fn shape_mismatches_are_errors() {
    let mut s = Stack::new(3, 4, 2);
    assert_eq!(
        s.push(dmatrix![1.0, 2.0].as_view(), &[1.0]).unwrap_err(),
        PriorityError::WrongRowLength {
            task: 0,
            row: 0,
            expected: 3,
            found: 2
        }
    );
    assert_eq!(
        s.push(dmatrix![1.0, 2.0, 3.0].as_view(), &[1.0, 2.0])
            .unwrap_err(),
        PriorityError::TargetLength {
            task: 0,
            rows: 1,
            b_len: 2
        }
    );
    s.push(
        dmatrix![1.0, 2.0, 3.0; 0.0, 1.0, 0.0].as_view(),
        &[1.0, 2.0],
    )
    .unwrap();
    s.push(dmatrix![1.0, 2.0, 3.0].as_view(), &[1.0]).unwrap();
    // The solver is smaller than the stack, or made for another n.
    assert!(matches!(
        Solver::new(3, 2, 2).solve(SolverKind::Tpm, &s, &Damping::none()),
        Err(PriorityError::CapacityExceeded { .. })
    ));
    assert_eq!(
        Solver::new(4, 4, 2)
            .solve(SolverKind::Tpm, &s, &Damping::none())
            .unwrap_err(),
        PriorityError::DofMismatch {
            stack: 3,
            solver: 4
        }
    );
}

#[test]
fn zero_matrix_gives_zero_velocity_not_nan() {
    let mut s = Stack::new(3, 4, 2);
    s.push(DMatrix::zeros(2, 3).as_view(), &[1.0, -1.0])
        .unwrap();
    s.push(DMatrix::zeros(2, 3).as_view(), &[2.0, 0.5]).unwrap();
    let mut solver = Solver::new(3, 4, 2);
    for kind in KINDS {
        for d in [Damping::none(), Damping::default()] {
            let sol = solver.solve(kind, &s, &d).unwrap();
            assert!(sol.x().iter().all(|&v| v == 0.0), "{kind:?}");
        }
    }
}
