//! Undamped, TPM and Siciliano–Slotine give the same x (§1.3), on thousands of random stacks of
//! each kind; both also agree with a direct nalgebra transcription of §1.2.

mod common;

use common::{KINDS, Kind, Rng, matrices, reference_ss, rel, scale, shape, to_stack};
use priority::{Damping, Solver, SolverKind, TaskState};
use proptest::prelude::*;

const TOL: f64 = 1e-9;
/// The Gram-matrix reference squares condition numbers.
const REF_TOL: f64 = 1e-6;

/// Relative differences TPM vs SS and SS vs the reference; the latter is `None` when a kept
/// singular value is below 1e-3 (the squared-Gram reference is not accurate enough there).
fn compare(kind: Kind, seed: u64) -> (f64, Option<f64>) {
    let mut rng = Rng::new(seed);
    let (n, dims) = shape(&mut rng, kind);
    let (a, b) = matrices(&mut rng, kind, n, &dims);
    let stack = to_stack(&a, &b, &dims);
    let mut solver = Solver::new(n, stack.rows(), stack.len());
    let tpm = solver
        .solve(SolverKind::Tpm, &stack, &Damping::none())
        .unwrap()
        .x()
        .clone_owned();
    let sol = solver
        .solve(SolverKind::SicilianoSlotine, &stack, &Damping::none())
        .unwrap();
    let ss = sol.x().clone_owned();
    let well_conditioned = (0..dims.len())
        .flat_map(|k| sol.singular_values(k).unwrap().iter().copied())
        .all(|s| s < 1e-8 * scale(&a) || s > 1e-3 * scale(&a));
    let d_ref = well_conditioned.then(|| {
        let reference = reference_ss(&a, &b, &dims, 1e-10 * scale(&a));
        rel(ss.as_slice(), reference.as_slice())
    });
    (rel(tpm.as_slice(), ss.as_slice()), d_ref)
}

#[test]
fn undamped_tpm_equals_siciliano_slotine_on_every_kind_of_stack() {
    for kind in KINDS {
        let (mut worst, mut worst_ref, mut skipped) = (0.0_f64, 0.0_f64, 0);
        for seed in 0..3000 {
            let (d_tpm, d_ref) = compare(kind, seed * 7919 + kind as u64);
            assert!(
                d_tpm <= TOL,
                "{kind:?} seed {seed}: |x_tpm - x_ss| / |x_ss| = {d_tpm:e}"
            );
            worst = worst.max(d_tpm);
            match d_ref {
                Some(d) => {
                    assert!(
                        d <= REF_TOL,
                        "{kind:?} seed {seed}: |x_ss - x_ref| / |x_ref| = {d:e}"
                    );
                    worst_ref = worst_ref.max(d);
                }
                None => skipped += 1,
            }
        }
        assert!(
            skipped < 300,
            "{kind:?}: {skipped} of 3000 stacks too ill-conditioned for the reference"
        );
        eprintln!(
            "{kind:?}: worst tpm-vs-ss {worst:.1e}, ss-vs-reference {worst_ref:.1e} ({skipped} skipped)"
        );
    }
}

#[test]
fn zero_column_gets_zero_velocity_and_dependent_tasks_are_flagged() {
    let mut rng = Rng::new(11);
    for _ in 0..200 {
        let (n, dims) = shape(&mut rng, Kind::ZeroColumn);
        let (a, b) = matrices(&mut rng, Kind::ZeroColumn, n, &dims);
        let stack = to_stack(&a, &b, &dims);
        let zero = (0..n)
            .find(|&c| a.column(c).iter().all(|&v| v == 0.0))
            .unwrap();
        let mut solver = Solver::new(n, stack.rows(), stack.len());
        for kind in [SolverKind::Tpm, SolverKind::SicilianoSlotine] {
            let sol = solver.solve(kind, &stack, &Damping::none()).unwrap();
            assert!(sol.x()[zero].abs() < 1e-12, "{kind:?}");
        }
    }
    let mut rng = Rng::new(12);
    for _ in 0..200 {
        let (n, dims) = shape(&mut rng, Kind::CombinationOfHigher);
        let (a, b) = matrices(&mut rng, Kind::CombinationOfHigher, n, &dims);
        let stack = to_stack(&a, &b, &dims);
        let mut solver = Solver::new(n, stack.rows(), stack.len());
        for kind in [SolverKind::Tpm, SolverKind::SicilianoSlotine] {
            let sol = solver.solve(kind, &stack, &Damping::none()).unwrap();
            assert_eq!(
                *sol.states().last().unwrap(),
                TaskState::Dependent,
                "{kind:?}"
            );
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]
    #[test]
    fn proptest_tpm_equals_siciliano_slotine(
        n in 2usize..12,
        dims in proptest::collection::vec(1usize..6, 1..6),
        kind in 0usize..KINDS.len(),
        seed in any::<u64>(),
    ) {
        let mut kind = KINDS[kind];
        let m: usize = dims.iter().sum();
        if kind == Kind::RankDeficientTask && dims.iter().all(|&d| d < 2) || dims.len() < 2 && matches!(kind, Kind::CombinationOfHigher | Kind::SeveralDependent | Kind::OverfullWithDependent) {
            kind = Kind::Independent;
        }
        if kind == Kind::ZeroColumn && m > n {
            kind = Kind::Conflicting;
        }
        let mut rng = Rng::new(seed);
        let (a, b) = matrices(&mut rng, kind, n, &dims);
        let stack = to_stack(&a, &b, &dims);
        let mut solver = Solver::new(n, m, dims.len());
        let tpm = solver.solve(SolverKind::Tpm, &stack, &Damping::none()).unwrap().x().clone_owned();
        let ss = solver.solve(SolverKind::SicilianoSlotine, &stack, &Damping::none()).unwrap().x().clone_owned();
        prop_assert!(rel(tpm.as_slice(), ss.as_slice()) <= TOL, "{:?} {:e}", kind, rel(tpm.as_slice(), ss.as_slice()));
    }
}
