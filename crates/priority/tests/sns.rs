//! The box-bounded solve (SNS) against an independent route: the largest task scaling factor
//! that fits the box, found by enumerating the vertices of the linear program
//! `max s  s.t.  A x = s b,  lo <= x <= hi,  0 <= s <= 1` (every choice of variables at a
//! bound, the rest solved by LU), on small random problems; and the guarantees on random
//! stacks of several tasks.

mod common;

use common::Rng;
use nalgebra::{DMatrix, DVector};
use priority::{Damping, SnsSolver, Solver, SolverKind, Stack};

/// The LP optimum by vertex enumeration (3^n assignments: free, at lo, at hi).
fn max_scale(a: &DMatrix<f64>, b: &DVector<f64>, lo: &[f64], hi: &[f64]) -> f64 {
    let (m, n) = a.shape();
    let mut best: f64 = 0.0;
    let total = 3usize.pow(n as u32);
    for code in 0..total {
        let mut state = vec![0u8; n];
        let mut c = code;
        for s in state.iter_mut() {
            *s = (c % 3) as u8;
            c /= 3;
        }
        let free: Vec<usize> = (0..n).filter(|&j| state[j] == 0).collect();
        let mut rhs = DVector::zeros(m);
        for j in 0..n {
            let v = match state[j] {
                1 => lo[j],
                2 => hi[j],
                _ => continue,
            };
            for r in 0..m {
                rhs[r] -= a[(r, j)] * v;
            }
        }
        let check = |xf: &DVector<f64>, s: f64| {
            (-1e-12..=1.0 + 1e-12).contains(&s)
                && free
                    .iter()
                    .enumerate()
                    .all(|(i, &j)| xf[i] >= lo[j] - 1e-12 && xf[i] <= hi[j] + 1e-12)
        };
        if free.len() + 1 == m {
            // Unknowns x_F and s: [A_F, -b] [x_F; s] = rhs.
            let mut mat = DMatrix::zeros(m, m);
            for (i, &j) in free.iter().enumerate() {
                mat.set_column(i, &a.column(j));
            }
            mat.set_column(m - 1, &(-b));
            if let Some(sol) = mat.lu().solve(&rhs) {
                let s = sol[m - 1];
                if sol.iter().all(|v| v.is_finite()) && check(&sol.rows(0, m - 1).into(), s) {
                    best = best.max(s.min(1.0));
                }
            }
        } else if free.len() == m {
            let mut mat = DMatrix::zeros(m, m);
            for (i, &j) in free.iter().enumerate() {
                mat.set_column(i, &a.column(j));
            }
            if let Some(sol) = mat.lu().solve(&(rhs + b))
                && sol.iter().all(|v| v.is_finite())
                && check(&sol, 1.0)
            {
                best = 1.0;
            }
        }
    }
    best
}

fn random_box(rng: &mut Rng, n: usize) -> (Vec<f64>, Vec<f64>) {
    let lo = (0..n).map(|_| -0.1 - 1.4 * rng.uniform()).collect();
    let hi = (0..n).map(|_| 0.1 + 1.4 * rng.uniform()).collect();
    (lo, hi)
}

#[test]
fn the_scale_of_a_single_task_is_the_largest_that_fits_the_box() {
    let mut rng = Rng::new(13);
    let mut sns = SnsSolver::new(5, 2, 1);
    let (mut scaled, mut optimal, mut cases, mut gap) = (0, 0, 0, 0.0_f64);
    for _ in 0..2000 {
        let n = 2 + rng.below(4);
        let m = 1 + rng.below(2.min(n - 1));
        let a = DMatrix::from_fn(m, n, |_, _| rng.normal());
        let b = DVector::from_fn(m, |_, _| 3.0 * rng.normal());
        let (lo, hi) = random_box(&mut rng, n);
        let mut stack = Stack::new(n, 2, 1);
        stack.push(a.as_view(), b.as_slice()).unwrap();
        let mut sns_n = if n == 5 {
            std::mem::replace(&mut sns, SnsSolver::new(5, 2, 1))
        } else {
            SnsSolver::new(n, 2, 1)
        };
        let r = sns_n
            .solve(SolverKind::Tpm, &stack, &Damping::none(), &lo, &hi)
            .unwrap();
        let x = DVector::from_column_slice(r.x());
        let s = r.scales()[0];
        for j in 0..n {
            assert!(x[j] >= lo[j] && x[j] <= hi[j], "outside the box");
        }
        // Direction kept: A x = s b.
        let e = (&a * &x - &b * s).norm();
        assert!(e <= 1e-9 * (1.0 + b.norm()), "A x - s b = {e}, s = {s}");
        let s_lp = max_scale(&a, &b, &lo, &hi);
        assert!(
            s <= s_lp + 1e-9,
            "SNS scale {s} above the LP optimum {s_lp}"
        );
        cases += 1;
        scaled += usize::from(s_lp < 1.0);
        optimal += usize::from(s >= s_lp - 1e-7);
        gap = gap.max(s_lp - s);
    }
    eprintln!(
        "{cases} problems, {scaled} need scaling, SNS scale optimal on {optimal}, largest shortfall {gap:.3}"
    );
    assert!(
        scaled > 300,
        "too few problems exercise the scaling: {scaled}"
    );
    // The basic SNS picks the first variable to reach its bound; it is not always the one the
    // LP optimum saturates (T-RO 2015 §IV: Opt-SNS closes that gap). Measured: 1983 of 2000.
    assert!(
        optimal * 100 >= cases * 98,
        "SNS scale optimal on only {optimal} of {cases}"
    );
}

#[test]
fn random_stacks_stay_in_the_box_and_keep_the_higher_tasks() {
    let mut rng = Rng::new(7);
    for _ in 0..2000 {
        let n = 3 + rng.below(5);
        let l = 1 + rng.below(3);
        let mut dims = vec![];
        let mut rows = 0;
        for _ in 0..l {
            let d = 1 + rng.below(2);
            if rows + d <= n {
                dims.push(d);
                rows += d;
            }
        }
        let mut stack = Stack::new(n, rows, dims.len());
        for &d in &dims {
            let a = DMatrix::from_fn(d, n, |_, _| rng.normal());
            let b: Vec<f64> = (0..d).map(|_| 2.0 * rng.normal()).collect();
            stack.push(a.as_view(), &b).unwrap();
        }
        let (lo, hi) = random_box(&mut rng, n);
        for kind in [SolverKind::Tpm, SolverKind::SicilianoSlotine] {
            let mut sns = SnsSolver::new(n, rows, dims.len());
            let r = sns.solve(kind, &stack, &Damping::none(), &lo, &hi).unwrap();
            let x = DVector::from_column_slice(r.x());
            for j in 0..n {
                assert!(x[j] >= lo[j] && x[j] <= hi[j]);
            }
            for (k, &s) in r.scales().iter().enumerate() {
                assert!((0.0..=1.0).contains(&s));
                if s == 0.0 {
                    continue; // dropped: it adds nothing
                }
                // Independent tasks (m <= n, random rows): each task meets its scaled target.
                let e = (stack.task_a(k) * &x - stack.task_b(k) * s).norm();
                let tol = 1e-3 * stack.task_b(k).norm() * (k + 1) as f64 + 1e-8;
                assert!(e <= tol, "{kind:?} task {k}: residual {e}, scale {s}");
            }
            // Inside the box the unbounded solution is returned unchanged.
            if r.solves() == 1 {
                let mut plain = Solver::new(n, rows, dims.len());
                let xp = plain.solve(kind, &stack, &Damping::none()).unwrap().x();
                assert!((xp - &x).norm() <= 1e-12 * (1.0 + x.norm()));
            }
        }
    }
}

/// Stacks shaped like the whole-arm tick's (a 3-row task, a 1-row task, then more 1-row tasks
/// than the variables leave room for, so the lowest ones are dependent), solved from a point
/// inside a tight box: the TPM route, which replays held factorizations across levels
/// (a one-row task of rank 0 counting as dropped), gives the x, scales and saturations of
/// Siciliano–Slotine, which solves every level from scratch, in fewer factorizations.
#[test]
fn the_levels_replayed_from_held_factorizations_match_a_fresh_solve_each_level() {
    let mut rng = Rng::new(29);
    let n = 7;
    let (mut tpm_solves, mut ss_solves, mut drops, mut saturations, mut cases) = (0, 0, 0, 0, 0);
    let mut agree = 0;
    for _ in 0..500 {
        let ones = 4 + rng.below(5);
        let mut stack = Stack::new(n, 4 + ones, 2 + ones);
        for d in [3, 1].into_iter().chain(std::iter::repeat_n(1, ones)) {
            let a = DMatrix::from_fn(d, n, |_, _| rng.normal());
            let b: Vec<f64> = (0..d).map(|_| 0.5 * rng.normal()).collect();
            stack.push(a.as_view(), &b).unwrap();
        }
        let from: Vec<f64> = (0..n).map(|_| 0.2 * rng.normal()).collect();
        let lo: Vec<f64> = from
            .iter()
            .map(|f| f - 0.05 - 0.3 * rng.uniform())
            .collect();
        let hi: Vec<f64> = from
            .iter()
            .map(|f| f + 0.05 + 0.3 * rng.uniform())
            .collect();
        let run = |kind| {
            let mut sns = SnsSolver::new(n, stack.rows(), stack.len());
            sns.solve_from(kind, &stack, &Damping::none(), &lo, &hi, Some(&from))
                .unwrap()
                .clone()
        };
        let (tpm, ss) = (run(SolverKind::Tpm), run(SolverKind::SicilianoSlotine));
        if tpm.solves() == 1 {
            continue;
        }
        cases += 1;
        tpm_solves += tpm.solves();
        ss_solves += ss.solves();
        drops += tpm.scales().iter().filter(|&&s| s == 0.0).count();
        saturations += tpm.saturated().iter().filter(|&&s| s).count();
        for j in 0..n {
            assert!(
                tpm.x()[j] >= lo[j] && tpm.x()[j] <= hi[j],
                "outside the box"
            );
        }
        let same = tpm.saturated() == ss.saturated()
            && tpm
                .scales()
                .iter()
                .zip(ss.scales())
                .all(|(a, b)| (a - b).abs() <= 1e-9)
            && tpm
                .x()
                .iter()
                .zip(ss.x())
                .all(|(a, b)| (a - b).abs() <= 1e-9);
        agree += usize::from(same);
    }
    eprintln!(
        "{cases} stacks reach the box: {drops} drops, {saturations} saturations; \
         {tpm_solves} TPM factorizations, {ss_solves} SS solves; {agree} agree"
    );
    assert!(
        cases > 300 && drops > 100 && saturations > 300,
        "too few cases exercise SNS"
    );
    // Decisions at a tie (a variable at its bound by rounding) may part the two routes.
    assert!(agree * 100 >= cases * 99, "only {agree} of {cases} agree");
    // Measured: 7,232 against 14,169 (11,782 when each level factorized its own tasks).
    assert!(
        tpm_solves * 3 < ss_solves * 2,
        "{tpm_solves} against {ss_solves}"
    );
}
