//! TPM against Siciliano–Slotine, same damping (the default), same inputs:
//! `cargo bench -p tpm-priority --bench solve`.

use criterion::{Criterion, criterion_group, criterion_main};
use priority::{Damping, Solver, SolverKind, Stack};
use std::hint::black_box;

mod stacks;
use stacks::stack;

/// The seed stack with task 0's rows scaled to singular values near (1, 0.5, 0.01): below the
/// damping threshold, so its pivot is damped: Siciliano–Slotine by its SVD (Jacobi), the TPM by
/// the normal equations with sigma_min by inverse iteration (the group keeps its name).
fn near_singular_seed() -> Stack {
    let mut s = stack(7, &[3, 1, 1, 1], 7);
    let mut a0 = s.task_a(0).clone_owned();
    let b0: Vec<f64> = s.task_b(0).iter().copied().collect();
    // Make row 2 nearly row 0 + row 1.
    for j in 0..7 {
        a0[(2, j)] = a0[(0, j)] + a0[(1, j)] + 0.01 * ((j as f64) * 0.7).sin();
    }
    let rest: Vec<(nalgebra::DMatrix<f64>, Vec<f64>)> = (1..4)
        .map(|k| {
            (
                s.task_a(k).clone_owned(),
                s.task_b(k).iter().copied().collect(),
            )
        })
        .collect();
    s.clear();
    s.push(a0.as_view(), &b0).unwrap();
    for (a, b) in &rest {
        s.push(a.as_view(), b).unwrap();
    }
    s
}

fn bench(c: &mut Criterion) {
    let damping = Damping::default();
    let cases: [(&str, usize, &[usize]); 4] = [
        ("seed 3,1,1,1 n7", 7, &[3, 1, 1, 1]),
        ("full 3,1,1,1,1 n7", 7, &[3, 1, 1, 1, 1]),
        ("over-full 6,1,1,1 n7", 7, &[6, 1, 1, 1]),
        ("large 5x3 n30", 30, &[3, 3, 3, 3, 3]),
    ];
    for (name, n, dims) in cases {
        let s = stack(n, dims, 7);
        let mut solver = Solver::new(n, s.rows(), s.len());
        let mut group = c.benchmark_group(name);
        for (label, kind) in [
            ("tpm", SolverKind::Tpm),
            ("ss", SolverKind::SicilianoSlotine),
        ] {
            group.bench_function(label, |bch| {
                bch.iter(|| {
                    let sol = solver
                        .solve(kind, black_box(&s), black_box(&damping))
                        .unwrap();
                    black_box(sol.x()[0])
                })
            });
        }
        group.finish();
    }
    let s = near_singular_seed();
    let mut solver = Solver::new(7, s.rows(), s.len());
    let mut group = c.benchmark_group("seed, task 0 near-singular (SVD path) n7");
    for (label, kind) in [
        ("tpm", SolverKind::Tpm),
        ("ss", SolverKind::SicilianoSlotine),
    ] {
        // Task 0 is damped: rank 3 with sigma_min below the threshold (SS computes it).
        let sol = solver.solve(kind, &s, &damping).unwrap();
        assert_eq!(sol.ranks()[0], 3);
        if kind == SolverKind::SicilianoSlotine {
            let s_min = sol
                .singular_values(0)
                .unwrap()
                .iter()
                .fold(f64::INFINITY, |m, v| m.min(*v));
            assert!(s_min < damping.sigma_threshold);
        }
        group.bench_function(label, |bch| {
            bch.iter(|| {
                let sol = solver
                    .solve(kind, black_box(&s), black_box(&damping))
                    .unwrap();
                black_box(sol.x()[0])
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
