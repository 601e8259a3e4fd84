//! The Task Priority Matrix (§1.3): `A^T = Q R` by a rank-aware Gram–Schmidt, block
//! Gauss–Jordan on R with damped pseudo-inverses of the pivot blocks, `F = G^T`, and
//! `x = A^# F b` (eq. 2).
//!
//! Why rank-aware: a Householder QR gives a column of `A^T` that depends on earlier ones (a
//! dependent row of A) a near-zero diagonal but an arbitrary new direction in Q, and later
//! columns get coordinates along it. When `m > n` there is no room left for such a direction,
//! and padding R and Q to m columns does not restore `x` (tests/literal_formula.rs shows
//! relative errors up to 2 against Siciliano–Slotine). Here a dependent column gets a zero
//! Q column and a zero row of R, so `A = R^T Q^T` with the nonzero columns of Q orthonormal.
//!
//! The product `A^# F b`: the Gauss–Jordan steps are row operations, `G = E R`, so
//! `F b = R^T E^T b` lies in the range of `R^T`, and `A^# F b = Q (R^T)^# R^T E^T b = Q E^T b`
//! (`(R^T)^# R^T` projects onto the coordinates of the nonzero rows of R, where Q's columns are
//! zero anyway). `E^T b` is accumulated during the elimination; the literal `A^# F b` with a
//! Moore–Penrose `A^#` is the cross-check in tests/literal_formula.rs. This route never divides
//! by a small diagonal of R, so it keeps the damping's bound.

#![allow(clippy::needless_range_loop)]

use crate::jacobi::{damped_coefficients, orthogonalize};
use crate::solver::{Solution, Workspace, push_state};
use crate::{Damping, Stack};

/// Fraction of a column's norm below which Gram–Schmidt orthogonalizes a second time
/// ("twice is enough", with Rutishauser's factor 10: a pass that cancels less than that
/// leaves the new column orthogonal to the others to about 10 eps). A column whose remainder
/// is already at or below the rank cut after the first pass is dependent and skips the second.
/// (1/sqrt 2, the DGKS value, costs a second pass on most columns of a 6-row stack on 7
/// joints, for no change in the tests.)
const REORTHOGONALIZE: f64 = 0.1;

pub(crate) fn solve(
    stack: &Stack,
    damping: &Damping,
    cut: f64,
    ws: &mut Workspace,
    sol: &mut Solution,
) {
    // The common arm sizes get loops of constant length, which the compiler unrolls.
    match stack.n() {
        6 => qr::<6>(stack, cut, ws),
        7 => qr::<7>(stack, cut, ws),
        _ => qr::<0>(stack, cut, ws),
    }
    eliminate(stack, damping, cut, ws, sol);
    let (n, m) = (stack.n(), stack.rows());
    // x = Q E^T b
    let (_, b) = stack.raw();
    resolve(ws, &sol.starts, n, &b[..m], m, sol.x.as_mut_slice());
    // F = G^T
    let mr = ws.mr;
    for (c, f_col) in sol
        .f
        .as_mut_slice()
        .chunks_exact_mut(mr)
        .take(m)
        .enumerate()
    {
        for (f, g_col) in f_col[..m].iter_mut().zip(ws.g.chunks_exact(mr)) {
            *f = g_col[c];
        }
    }
}

/// `x` of the last factorization for the right-hand side `b` of its first `rows` rows (a
/// whole number of tasks): `w = E^T b`, `w_k = P_k^T (b_k - sum_{i<k} G_ik^T b_i)`, from the
/// blocks [`eliminate`] kept, then `x = Q w`. [`solve`] calls it with the stack's own b. The
/// Gram–Schmidt and the elimination of a stack's first tasks do not depend on the later ones,
/// so with fewer rows this is the solution of those tasks alone with targets `b`.
pub(crate) fn resolve(
    ws: &mut Workspace,
    starts: &[usize],
    n: usize,
    b: &[f64],
    rows: usize,
    x: &mut [f64],
) {
    let mr = ws.mr;
    for k in starts.windows(2).take_while(|r| r[0] < rows) {
        let (s, mk) = (k[0], k[1] - k[0]);
        for j in 0..mk {
            let col = &ws.above[(s + j) * mr..(s + j) * mr + s];
            ws.t1[j] = b[s + j] - dot(col, &b[..s]);
        }
        if ws.triangular[s] {
            for a in 0..mk {
                let ra = &ws.pivots[(s + a) * mr + s..(s + a) * mr + s + a + 1];
                ws.w[s + a] = (ws.t1[a] - dot(&ra[..a], &ws.w[s..s + a])) / ra[a];
            }
        } else {
            let pk = &ws.pivots[s * mr..s * mr + mk * mk];
            for a in 0..mk {
                ws.w[s + a] = dot(&pk[a * mk..(a + 1) * mk], &ws.t1[..mk]);
            }
        }
    }
    x.fill(0.0);
    for (&wi, qi) in ws.w[..rows].iter().zip(ws.q.chunks_exact(n)) {
        if wi != 0.0 {
            for (xc, qc) in x.iter_mut().zip(qi) {
                *xc += wi * qc;
            }
        }
    }
}

/// Classical Gram–Schmidt with selective re-orthogonalization on the columns of `A^T`, in stack
/// order: `A^T = Q R`, R upper triangular (m x m), written into `ws.g` where the elimination
/// works on it in place. A column whose remainder has norm at most
/// `cut` is dependent: zero Q column and zero R row. `N` is n when it is known at compile time,
/// 0 when it is not (the same code, the same arithmetic in the same order).
fn qr<const N: usize>(stack: &Stack, cut: f64, ws: &mut Workspace) {
    debug_assert!(N == 0 || N == stack.n());
    let n = if N > 0 { N } else { stack.n() };
    let m = stack.rows();
    let mr = ws.mr;
    let (a, _) = stack.raw();
    let lda = stack.max_rows();
    for (c, a_col) in a.chunks_exact(lda).take(n).enumerate() {
        for (q_col, &v) in ws.q.chunks_exact_mut(n).zip(&a_col[..m]) {
            q_col[c] = v;
        }
    }
    for i in 0..m {
        let rcol = &mut ws.g[i * mr..i * mr + m];
        rcol.fill(0.0);
        let (done, rest) = ws.q.split_at_mut(i * n);
        let qi = &mut rest[..n];
        // Squared norms: rows of A have finite squared norms (checked), so these cannot
        // overflow, and one square root per column is left.
        let cut2 = cut * cut;
        let mut before = dot(qi, qi);
        let mut after = before;
        if i > 0 && before > cut2 {
            for _pass in 0..2 {
                // Classical Gram–Schmidt: all coefficients from the same v (independent dot
                // products), then one update. Dependent q_j are zero and drop out.
                let coef = &mut ws.t1[..i];
                for (c, qj) in coef.iter_mut().zip(done.chunks_exact(n)) {
                    *c = dot(qj, qi);
                }
                for ((&c, qj), r) in coef.iter().zip(done.chunks_exact(n)).zip(rcol.iter_mut()) {
                    if c != 0.0 {
                        for (v, q) in qi.iter_mut().zip(qj) {
                            *v -= c * q;
                        }
                        *r += c;
                    }
                }
                after = dot(qi, qi);
                // A second pass only lowers the norm: a column at or below `cut` is dependent.
                if after > REORTHOGONALIZE * REORTHOGONALIZE * before || after <= cut2 {
                    break;
                }
                before = after;
            }
        }
        if after > cut2 {
            let after = after.sqrt();
            ws.dependent[i] = false;
            rcol[i] = after;
            let inv = 1.0 / after;
            qi.iter_mut().for_each(|v| *v *= inv);
        } else {
            ws.dependent[i] = true;
            qi.fill(0.0);
        }
    }
    // A dependent row has q_i = 0, hence R[i, j] = q_i . a_j = 0 for j > i: already so, since
    // no later column projects on a dependent q_i.
}

/// Block Gauss–Jordan on R (§1.3), in place in `ws.g`: for each task k in order, block row k times the damped
/// pseudo-inverse `P_k` of its pivot `R_kk`, then the blocks above the pivot eliminated with
/// it. Keeps what `w = E^T b` needs ([`resolve`]): each `G_ik` as it stands before step k, and
/// each pivot's `P_k` (or `R_kk`, where it is inverted by triangular solves).
fn eliminate(stack: &Stack, damping: &Damping, cut: f64, ws: &mut Workspace, sol: &mut Solution) {
    let m = stack.rows();
    let mr = ws.mr;
    for k in 0..stack.len() {
        let rows = stack.task_rows(k);
        let (s, mk) = (rows.start, rows.len());
        let (rank, known) = pivot_pinv(ws, s, mk, damping, cut, &mut sol.sigma);
        push_state(sol, rank, mk, known);

        // G_ik and P_k kept: `resolve` forms w_k = P_k^T (b_k - sum_{i<k} G_ik^T b_i).
        for j in 0..mk {
            let col = (s + j) * mr..(s + j) * mr + s;
            ws.above[col.clone()].copy_from_slice(&ws.g[col]);
        }
        let triangular = mk > 1 && !known;
        ws.triangular[s] = triangular;
        if triangular {
            for a in 0..mk {
                let at = (s + a) * mr + s..(s + a) * mr + s + a + 1;
                ws.pivots[at.clone()].copy_from_slice(&ws.g[at]);
            }
        } else {
            ws.pivots[s * mr..s * mr + mk * mk].copy_from_slice(&ws.pk[..mk * mk]);
        }

        // Block row k <- P_k (block row k), columns s..m (the rest is zero).
        if triangular {
            // Columns right of the pivot: back substitution with R_kk; then the pivot is I.
            for c in s + mk..m {
                let (left, right) = ws.g.split_at_mut(c * mr);
                let col = &mut right[s..s + mk];
                for j in (0..mk).rev() {
                    let rj = &left[(s + j) * mr + s..(s + j) * mr + s + j + 1];
                    let yj = col[j] / rj[j];
                    col[j] = yj;
                    for (y, r) in col[..j].iter_mut().zip(&rj[..j]) {
                        *y -= r * yj;
                    }
                }
            }
            for c in 0..mk {
                let col = &mut ws.g[(s + c) * mr + s..(s + c) * mr + s + mk];
                col.fill(0.0);
                col[c] = 1.0;
            }
        } else if mk == 1 {
            let p = ws.pk[0];
            for c in s..m {
                ws.g[c * mr + s] *= p;
            }
        } else {
            for c in s..m {
                let col = &mut ws.g[c * mr..c * mr + m];
                ws.t1[..mk].copy_from_slice(&col[s..s + mk]);
                for a in 0..mk {
                    let mut sum = 0.0;
                    for j in 0..mk {
                        sum += ws.pk[j * mk + a] * ws.t1[j];
                    }
                    col[s + a] = sum;
                }
            }
        }

        // Rows above: G[0..s, c] -= C G[s..s+mk, c] with C = G[0..s, s..s+mk] (a copy).
        if s > 0 {
            for j in 0..mk {
                ws.c[j * mr..j * mr + s].copy_from_slice(&ws.g[(s + j) * mr..(s + j) * mr + s]);
            }
            for c in s..m {
                let col = &mut ws.g[c * mr..c * mr + m];
                let (above, pivot) = col.split_at_mut(s);
                for j in 0..mk {
                    let gjc = pivot[j];
                    if gjc != 0.0 {
                        for (g, cc) in above.iter_mut().zip(&ws.c[j * mr..j * mr + s]) {
                            *g -= cc * gjc;
                        }
                    }
                }
            }
        }
    }
}

/// P_k = R_kk^# (damped), for R_kk = W V^T: V diag(coef) W^T, into `ws.pk`; or, when the
/// Cholesky test shows sigma_min > sigma_threshold (so lambda = 0), nothing: R_kk^{-1} is then
/// applied by triangular solves. Returns the pivot's rank and whether its singular values
/// were computed (into `sigma`, indexed by stack row).
fn pivot_pinv(
    ws: &mut Workspace,
    s: usize,
    mk: usize,
    damping: &Damping,
    cut: f64,
    sigma: &mut [f64],
) -> (usize, bool) {
    let mr = ws.mr;
    let tiny = (cut * 1e-3) * (cut * 1e-3);
    if mk == 1 {
        let r = ws.g[s * mr + s];
        let sigma_0 = r.abs();
        sigma[s] = sigma_0;
        if sigma_0 > cut {
            ws.pk[0] = r / (r * r + damping.lambda_squared(sigma_0));
            (1, true)
        } else {
            ws.pk[0] = 0.0;
            (0, true)
        }
    } else if well_conditioned(&ws.g, mr, s, mk, damping, &mut ws.chol) {
        // P_k = R_kk^{-1}, applied by triangular solves below.
        (mk, false)
    } else {
        for c in 0..mk {
            for r in 0..mk {
                ws.blk[c * mk + r] = ws.g[(s + c) * mr + s + r];
            }
        }
        orthogonalize(&mut ws.blk, mk, mk, mk, &mut ws.v, mk, tiny);
        let rank = damped_coefficients(
            &ws.blk,
            mk,
            mk,
            damping,
            cut,
            &mut sigma[s..s + mk],
            &mut ws.coef,
        );
        for bcol in 0..mk {
            for a in 0..mk {
                let mut sum = 0.0;
                for j in 0..mk {
                    sum += ws.v[j * mk + a] * ws.coef[j] * ws.blk[j * mk + bcol];
                }
                ws.pk[bcol * mk + a] = sum;
            }
        }
        (rank, true)
    }
}

/// Whether damping is on and the pivot `R_kk` (rows and columns `s..s + mk` of the upper
/// triangular `g`, ld `mr`) has `sigma_min > sigma_threshold`: Cholesky of
/// `R_kk^T R_kk - threshold^2 I`.
fn well_conditioned(
    g: &[f64],
    mr: usize,
    s: usize,
    mk: usize,
    damping: &Damping,
    chol: &mut [f64],
) -> bool {
    if !damping.is_active() {
        return false;
    }
    for b in 0..mk {
        for a in b..mk {
            // (R^T R)[a, b] = sum_{r <= b} R[r, a] R[r, b]
            let mut sum = 0.0;
            for r in 0..=b {
                sum += g[(s + a) * mr + s + r] * g[(s + b) * mr + s + r];
            }
            chol[b * mk + a] = sum;
        }
    }
    let t = damping.sigma_threshold;
    crate::jacobi::cholesky(chol, mk, t * t)
}

#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Solver, SolverKind};

    /// The unrolled QR for n = 6 and 7 does the generic one's arithmetic: bit-identical Q, R
    /// and dependency flags, on stacks with a dependent and a nearly dependent row.
    #[test]
    fn qr_of_known_n_equals_the_generic_qr_bit_for_bit() {
        for n in [6, 7] {
            let mut stack = Stack::new(n, 8, 5);
            let row = |i: usize, j: usize| ((i * 13 + j * 7) as f64 * 0.71).sin();
            for (k, m) in [3, 1, 1, 2].into_iter().enumerate() {
                let (mut a, _) = stack.push_rows(m).unwrap();
                for r in 0..m {
                    for j in 0..n {
                        a[(r, j)] = match (k, r) {
                            (2, 0) => 0.5 * row(0, j) - 2.0 * row(3, j),
                            (3, 1) => row(1, j) + 1e-9 * row(9, j),
                            _ => row(4 * k + r, j),
                        };
                    }
                }
            }
            let cut = crate::RANK_RTOL * 3.0;
            let ws_of = |f: fn(&Stack, f64, &mut Workspace)| {
                let mut solver = Solver::new(n, 8, 5);
                f(&stack, cut, &mut solver.ws);
                solver.ws
            };
            let (fixed, generic) = match n {
                6 => (ws_of(qr::<6>), ws_of(qr::<0>)),
                _ => (ws_of(qr::<7>), ws_of(qr::<0>)),
            };
            assert_eq!(fixed.q, generic.q);
            assert_eq!(fixed.g, generic.g);
            assert_eq!(fixed.dependent, generic.dependent);
            assert!(
                generic.dependent[4],
                "row 4 is a combination of rows 0 and 3"
            );
        }
    }

    /// A new right-hand side through the kept factorization gives what a fresh solve of the
    /// stack's first tasks with that b gives: damped (pivots by SVD and by the Cholesky test),
    /// with a dependent row and m > n; the whole stack bit for bit.
    #[test]
    fn resolve_equals_a_fresh_solve_of_the_stacks_first_tasks() {
        let n = 7;
        let row = |i: usize, j: usize| ((i * 13 + j * 7) as f64 * 0.71).sin();
        let dims = [3, 1, 2, 1, 3];
        let build = |len: usize, b: &dyn Fn(usize) -> f64| {
            let mut st = Stack::new(n, 10, 5);
            let mut r0 = 0;
            for &m in &dims[..len] {
                let (mut a, mut bb) = st.push_rows(m).unwrap();
                for r in 0..m {
                    for j in 0..n {
                        a[(r, j)] = if r0 + r == 4 {
                            0.5 * row(0, j) - row(2, j)
                        } else {
                            row(r0 + r, j)
                        };
                    }
                    bb[r] = b(r0 + r);
                }
                r0 += m;
            }
            st
        };
        let b1 = |i: usize| (i as f64 * 0.3).cos();
        let b2 = |i: usize| 0.2 - (i as f64 * 1.7).sin();
        let dampings = [
            Damping::none(),
            Damping {
                sigma_threshold: 0.05,
                lambda_max: 0.1,
            },
            Damping {
                sigma_threshold: 0.6,
                lambda_max: 0.2,
            },
        ];
        for damping in dampings {
            let mut solver = Solver::new(n, 10, 5);
            solver
                .solve(SolverKind::Tpm, &build(5, &b1), &damping)
                .unwrap();
            let b2v: Vec<f64> = (0..10).map(b2).collect();
            for len in 1..=5 {
                let x = solver.resolve(&b2v, len).to_vec();
                let mut fresh = Solver::new(n, 10, 5);
                let st = build(len, &b2);
                let expected: Vec<f64> = fresh
                    .solve(SolverKind::Tpm, &st, &damping)
                    .unwrap()
                    .x()
                    .iter()
                    .copied()
                    .collect();
                for (a, e) in x.iter().zip(&expected) {
                    assert!(
                        (a - e).abs() <= 1e-14 * e.abs().max(1.0),
                        "{damping:?}, first {len} tasks: {x:?} against {expected:?}"
                    );
                }
                if len == 5 {
                    assert_eq!(x, expected, "the whole stack, bit for bit");
                }
            }
        }
    }
}
