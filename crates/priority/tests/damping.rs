//! Damping through singularities: bounded, continuous ||x|| for both solvers; how far the
//! damped solutions are from each other and from the undamped one (printed with --nocapture).

mod common;

use common::{KINDS, Kind, Rng, matrices, reference_ss_damped, rel, scale, shape, to_stack};
use nalgebra::{DMatrix, DVector};
use priority::{Damping, Solver, SolverKind, Stack};

/// An orthogonal 7 x 7 matrix from a QR of a random one.
fn orthogonal(rng: &mut Rng, n: usize) -> DMatrix<f64> {
    DMatrix::from_fn(n, n, |_, _| rng.normal()).qr().q()
}

/// Seed-like stack on n = 7: a 3-row task with singular values (1, 0.5, s), three 1-row tasks.
fn own_singularity(u: &DMatrix<f64>, v: &DMatrix<f64>, lower: &DMatrix<f64>, s: f64) -> Stack {
    let sig = DMatrix::from_fn(3, 7, |i, j| if i == j { [1.0, 0.5, s][i] } else { 0.0 });
    let a1 = u.view((0, 0), (3, 3)) * sig * v.transpose();
    let mut st = Stack::new(7, 6, 4);
    st.push(a1.as_view(), &[0.3, -0.2, 0.4]).unwrap();
    for k in 0..3 {
        st.push(lower.rows(k, 1), &[0.5 - 0.3 * k as f64]).unwrap();
    }
    st
}

/// Task 2's row turns into task 1's first row as t -> 0, with conflicting targets.
fn alignment(e: &DMatrix<f64>, lower: &DMatrix<f64>, t: f64) -> Stack {
    let mut st = Stack::new(7, 6, 4);
    st.push(e.rows(0, 3), &[0.3, -0.2, 0.4]).unwrap();
    let row = e.row(0) * t.cos() + e.row(3) * t.sin();
    st.push(
        DMatrix::from_row_slice(1, 7, row.as_slice()).as_view(),
        &[-0.5],
    )
    .unwrap();
    for k in 0..2 {
        st.push(lower.rows(k, 1), &[0.5 - 0.3 * k as f64]).unwrap();
    }
    st
}

struct Sweep {
    max_norm: [f64; 3],
    max_jump: [f64; 3],
    tpm_vs_ss: f64,
    tpm_vs_undamped: f64,
    ss_vs_undamped: f64,
}

fn sweep(make: impl Fn(f64) -> Stack, from: f64, to: f64, steps: usize) -> Sweep {
    let mut solver = Solver::new(7, 6, 4);
    let d = Damping::default();
    let mut out = Sweep {
        max_norm: [0.0; 3],
        max_jump: [0.0; 3],
        tpm_vs_ss: 0.0,
        tpm_vs_undamped: 0.0,
        ss_vs_undamped: 0.0,
    };
    let mut prev: Option<[DVector<f64>; 3]> = None;
    for i in 0..=steps {
        let p = from + (to - from) * i as f64 / steps as f64;
        let st = make(p);
        let xs = [
            solver
                .solve(SolverKind::Tpm, &st, &d)
                .unwrap()
                .x()
                .clone_owned(),
            solver
                .solve(SolverKind::SicilianoSlotine, &st, &d)
                .unwrap()
                .x()
                .clone_owned(),
            solver
                .solve(SolverKind::SicilianoSlotine, &st, &Damping::none())
                .unwrap()
                .x()
                .clone_owned(),
        ];
        for j in 0..3 {
            out.max_norm[j] = out.max_norm[j].max(xs[j].norm());
            if let Some(prev) = &prev {
                out.max_jump[j] = out.max_jump[j].max((&xs[j] - &prev[j]).norm());
            }
        }
        let scale = xs[0].norm().max(xs[1].norm());
        out.tpm_vs_ss = out.tpm_vs_ss.max((&xs[0] - &xs[1]).norm() / scale);
        out.tpm_vs_undamped = out
            .tpm_vs_undamped
            .max(rel(xs[0].as_slice(), xs[2].as_slice()));
        out.ss_vs_undamped = out
            .ss_vs_undamped
            .max(rel(xs[1].as_slice(), xs[2].as_slice()));
        prev = Some(xs);
    }
    out
}

fn check(name: &str, s: &Sweep, step: f64) {
    eprintln!(
        "{name}: max |x| tpm {:.3} ss {:.3} undamped {:.3e}; max step jump tpm {:.2e} ss {:.2e} undamped {:.2e} (parameter step {step:.1e}); \
         max rel. diff tpm-ss {:.3} tpm-undamped {:.3} ss-undamped {:.3}",
        s.max_norm[0],
        s.max_norm[1],
        s.max_norm[2],
        s.max_jump[0],
        s.max_jump[1],
        s.max_jump[2],
        s.tpm_vs_ss,
        s.tpm_vs_undamped,
        s.ss_vs_undamped
    );
    for j in 0..2 {
        // Bounded: the damped gain never exceeds 1 / threshold = 20 per pivot.
        assert!(s.max_norm[j] < 50.0, "{name}: |x| = {}", s.max_norm[j]);
        assert!(
            s.max_norm[2] > 100.0 * s.max_norm[j],
            "{name}: the undamped sweep did not blow up"
        );
        // Continuous: a step of the parameter moves x by a bounded multiple of it.
        assert!(s.max_jump[j] < 2e3 * step, "{name}: jump {}", s.max_jump[j]);
    }
}

#[test]
fn damped_solutions_stay_bounded_and_continuous_through_a_task_singularity() {
    let mut rng = Rng::new(31);
    let (u, v) = (orthogonal(&mut rng, 7), orthogonal(&mut rng, 7));
    let lower = DMatrix::from_fn(3, 7, |_, _| rng.normal());
    // Offset so that no sample lands exactly on s = 0.
    let steps = 4000;
    let s = sweep(
        |p| own_singularity(&u, &v, &lower, p),
        -0.2 + 1.3e-5,
        0.2 + 1.3e-5,
        steps,
    );
    check(
        "own singularity (sigma_3 of task 1 from -0.2 to 0.2)",
        &s,
        0.4 / steps as f64,
    );
}

#[test]
fn damped_solutions_stay_bounded_and_continuous_as_a_task_becomes_dependent() {
    let mut rng = Rng::new(32);
    let e = orthogonal(&mut rng, 7);
    let lower = DMatrix::from_fn(2, 7, |_, _| rng.normal());
    let steps = 4000;
    let s = sweep(
        |t| alignment(&e, &lower, t),
        -0.3 + 1.7e-5,
        0.3 + 1.7e-5,
        steps,
    );
    check(
        "alignment (task 2 turns into task 1's row, angle -0.3..0.3 rad)",
        &s,
        0.6 / steps as f64,
    );
}

#[test]
fn damping_changes_nothing_where_every_pivot_is_above_the_threshold() {
    // Independent stacks, well conditioned: the Cholesky fast path (damped) must reproduce the
    // SVD path (undamped) exactly, for both solvers.
    let mut rng = Rng::new(33);
    let d = Damping {
        sigma_threshold: 1e-3,
        lambda_max: 1e-3,
    };
    let mut checked = 0;
    for _ in 0..2000 {
        let (n, dims) = shape(&mut rng, Kind::Independent);
        let (a, b) = matrices(&mut rng, Kind::Independent, n, &dims);
        let stack = to_stack(&a, &b, &dims);
        let mut solver = Solver::new(n, stack.rows(), stack.len());
        let exact = solver
            .solve(SolverKind::SicilianoSlotine, &stack, &Damping::none())
            .unwrap();
        if (0..dims.len()).any(|k| exact.singular_values(k).unwrap().iter().any(|&s| s < 2e-3)) {
            continue;
        }
        let exact = exact.x().clone_owned();
        checked += 1;
        for kind in [SolverKind::Tpm, SolverKind::SicilianoSlotine] {
            let damped = solver.solve(kind, &stack, &d).unwrap();
            assert!(
                rel(damped.x().as_slice(), exact.as_slice()) < 1e-9,
                "{kind:?}"
            );
            for (k, &d) in dims.iter().enumerate() {
                if d > 1 {
                    assert!(damped.singular_values(k).is_none(), "fast path not taken");
                }
            }
        }
    }
    assert!(checked > 1000);
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn damped_tpm_and_ss_differ_on_dependent_stacks_and_the_figures_are_printed() {
    let mut rng = Rng::new(34);
    for kind in [
        Kind::Independent,
        Kind::Conflicting,
        Kind::CombinationOfHigher,
        Kind::OverfullWithDependent,
    ] {
        let (mut ts, mut tu, mut su, mut norm_t, mut norm_s) =
            (vec![], vec![], vec![], vec![], vec![]);
        for _ in 0..1000 {
            let (n, dims) = shape(&mut rng, kind);
            let (a, b) = matrices(&mut rng, kind, n, &dims);
            let stack = to_stack(&a, &b, &dims);
            let mut solver = Solver::new(n, stack.rows(), stack.len());
            let d = Damping::default();
            let t = solver
                .solve(SolverKind::Tpm, &stack, &d)
                .unwrap()
                .x()
                .clone_owned();
            let s = solver
                .solve(SolverKind::SicilianoSlotine, &stack, &d)
                .unwrap()
                .x()
                .clone_owned();
            let u = solver
                .solve(SolverKind::SicilianoSlotine, &stack, &Damping::none())
                .unwrap()
                .x()
                .clone_owned();
            ts.push(rel(t.as_slice(), s.as_slice()));
            tu.push(rel(t.as_slice(), u.as_slice()));
            su.push(rel(s.as_slice(), u.as_slice()));
            norm_t.push(t.norm() / u.norm());
            norm_s.push(s.norm() / u.norm());
        }
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        eprintln!(
            "{kind:?}, default damping, 1000 stacks: |x_tpm - x_ss|/|x_ss| median {:.1e} max {:.1e}; \
             vs undamped x_u: |x_tpm - x_u|/|x_u| median {:.1e} max {:.1e}, |x_ss - x_u|/|x_u| median {:.1e} max {:.1e}; \
             |x|/|x_u| max tpm {:.2} ss {:.1}",
            median(ts.clone()),
            max(&ts),
            median(tu.clone()),
            max(&tu),
            median(su.clone()),
            max(&su),
            max(&norm_t),
            max(&norm_s)
        );
        // Measured on these stacks (a regression pin, not a theorem): damping never made the
        // TPM's answer larger than the exact one, while damped SS reached thousands of times it.
        assert!(max(&norm_t) <= 1.0 + 1e-9, "{kind:?}");
    }
}

#[test]
fn damped_siciliano_slotine_matches_a_direct_transcription() {
    let mut rng = Rng::new(35);
    for kind in KINDS {
        for _ in 0..500 {
            let (n, dims) = shape(&mut rng, kind);
            let (a, b) = matrices(&mut rng, kind, n, &dims);
            let stack = to_stack(&a, &b, &dims);
            let mut solver = Solver::new(n, stack.rows(), stack.len());
            for d in [
                Damping::default(),
                Damping {
                    sigma_threshold: 0.8,
                    lambda_max: 0.5,
                },
            ] {
                let ours = solver
                    .solve(SolverKind::SicilianoSlotine, &stack, &d)
                    .unwrap()
                    .x()
                    .clone_owned();
                let reference = reference_ss_damped(&a, &b, &dims, &d, 1e-10 * scale(&a));
                let e = rel(ours.as_slice(), reference.as_slice());
                assert!(e < 1e-6, "{kind:?} {d:?}: {e:e}");
            }
        }
    }
}
