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
//! zero anyway). `E^T b` is formed from the blocks the elimination keeps, or, where the
//! elimination is left to F (the bounded solve's level factorizations, whose F is seldom
//! asked for), by forward substitution on R ([`resolve`]); the literal `A^# F b` with a
//! Moore–Penrose `A^#` is the cross-check in tests/literal_formula.rs. This route never divides
//! by a small diagonal of R, so it keeps the damping's bound.
//!
//! A rest task at the bottom, `x_j = r_j` on the free variables S (rows `e_j^T`, zero rows for
//! the variables a bounded solve substituted, whose columns are zero in every higher row), has
//! a closed form. The Gram–Schmidt of its columns leaves an orthonormal basis `Q_k` of what the
//! higher tasks leave free on S, so `R_kk` has orthonormal rows (singular values 1) and
//! `P_k R_kk = c Pi` with `Pi = I_S - Q_h Q_h^T` (`Q_h` the higher tasks' Q) and
//! `c = 1 / (1 + lambda^2)` (its damping: `lambda_max` when it has dependent rows, as
//! [`pivot_pinv`] damps such a pivot). Hence `x = x_h + c Pi r` and `G_kk = c Pi`, the blocks
//! above it the higher rows' R columns `Q_h^T e_j` after their elimination (less
//! `C c Pi = 0`): no Gram–Schmidt of its n columns and no n x n pivot, which cost more than the
//! rest of a 7-joint stack (docs/benchmarks.md, "The twelfth session").

#![allow(clippy::needless_range_loop)]

use crate::jacobi::{damped_coefficients, orthogonalize};
use crate::solver::{Solution, Workspace, push_state};
use crate::{Damping, Stack};
use std::ops::Range;

/// Fraction of a column's norm below which Gram–Schmidt orthogonalizes a second time
/// ("twice is enough", with Rutishauser's factor 10: a pass that cancels less than that
/// leaves the new column orthogonal to the others to about 10 eps). A column whose remainder
/// is already at or below the rank cut after the first pass is dependent and skips the second.
/// (1/sqrt 2, the DGKS value, costs a second pass on most columns of a 6-row stack on 7
/// joints, for no change in the tests.)
const REORTHOGONALIZE: f64 = 0.1;

/// `$f::<K>(args)` with `K` = `$k` where it is one of the listed sizes (loops of constant
/// length), else `$f::<0>(args)` (the same code with the size read at run time).
macro_rules! sized {
    ($k:expr, [$($size:literal),*], $f:ident $args:tt) => {
        match $k {
            $($size => $f::<$size> $args,)*
            _ => $f::<0> $args,
        }
    };
}

/// [`SolverKind::Tpm`]'s solve of `stack` into `ws` and `sol`; x only where `x_on`, a last rest
/// task in closed form where `closed_rest` (module docs), the elimination left to F where
/// `deferred` (x and [`resolve`] then by forward substitution on R).
///
/// [`SolverKind::Tpm`]: crate::SolverKind::Tpm
#[allow(clippy::too_many_arguments)]
pub(crate) fn solve(
    stack: &Stack,
    damping: &Damping,
    cut: f64,
    ws: &mut Workspace,
    sol: &mut Solution,
    x_on: bool,
    closed_rest: bool,
    deferred: bool,
) {
    let (n, m) = (stack.n(), stack.rows());
    let l = stack.len();
    ws.rest = if closed_rest && l >= 2 && stack.task_rows(l - 1).len() == n {
        rest_tail(stack, &mut ws.rest_free)
    } else {
        None
    };
    let (tasks, m_h) = match ws.rest {
        Some(s) => (l - 1, s),
        None => (l, m),
    };
    // The common arm sizes get loops of constant length, which the compiler unrolls.
    sized!(n, [6, 7], qr(stack, m_h, cut, ws));
    pivots(stack, tasks, damping, cut, ws, sol);
    ws.eliminated = !deferred;
    if !deferred {
        eliminate(ws, &sol.starts, m_h);
    }
    if ws.rest.is_some() {
        rest_level(ws, m_h, n, damping, sol);
    }
    // x = Q E^T b
    if x_on {
        let (_, b) = stack.raw();
        resolve(ws, &sol.starts, n, &b[..m], m, sol.x.as_mut_slice());
    } else {
        sol.x.fill(f64::NAN);
    }
}

/// F = G^T of the last [`solve`] into `sol.f`, from G in `ws.g` (which only the next solve
/// overwrites; a deferred elimination is run first, and a closed-form rest task's blocks are
/// written into it).
pub(crate) fn fill_f(ws: &mut Workspace, sol: &mut Solution) {
    if !std::mem::replace(&mut ws.eliminated, true) {
        eliminate(ws, &sol.starts, ws.rest.unwrap_or(sol.m));
    }
    if let Some(s) = ws.rest {
        rest_blocks(ws, &sol.starts, s, sol.m - s);
    }
    let (m, mr) = (sol.m, ws.mr);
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
/// blocks [`eliminate`] kept, then `x = Q w`. Before the elimination (deferred) the same `w` by
/// forward substitution on R, `w_k = P_k^T (b_k - sum_{i<k} R_ik^T w_i)`: with `E^(k)` the
/// first k steps, `G_ik = (E^(k) R)_ik` before step k and `(E^(k)T b)_i = w_i` for `i < k`.
/// [`solve`] calls it with the stack's own b. The Gram–Schmidt and the elimination of a
/// stack's first tasks do not depend on the later ones, so with fewer rows this is the
/// solution of those tasks alone with targets `b`.
pub(crate) fn resolve(
    ws: &mut Workspace,
    starts: &[usize],
    n: usize,
    b: &[f64],
    rows: usize,
    x: &mut [f64],
) {
    // The higher tasks' rows, then a closed-form rest task's part.
    let rest = ws.rest.filter(|&s| rows > s);
    let rows_h = rest.unwrap_or(rows);
    sized!(n, [6, 7], resolve_of(ws, starts, n, b, rows_h, x));
    if let Some(s) = rest {
        add_rest(ws, s, n, &b[s..s + n], x);
    }
}

/// [`resolve`] with `N` = n when it is known at compile time, 0 when it is not.
fn resolve_of<const N: usize>(
    ws: &mut Workspace,
    starts: &[usize],
    n: usize,
    b: &[f64],
    rows: usize,
    x: &mut [f64],
) {
    let n = if N > 0 { N } else { n };
    let mr = ws.mr;
    for k in starts.windows(2).take_while(|r| r[0] < rows) {
        let (s, mk) = (k[0], k[1] - k[0]);
        // The kept G_ik against b, or (deferred) R's blocks against the w formed so far.
        let (cols, v) = if ws.eliminated {
            (&ws.above, &b[..s])
        } else {
            (&ws.g, &ws.w[..s])
        };
        for j in 0..mk {
            ws.t1[j] = b[s + j] - dot(&cols[(s + j) * mr..(s + j) * mr + s], v);
        }
        if ws.triangular[s] {
            for a in 0..mk {
                let ra = &ws.pivots[(s + a) * mr + s..(s + a) * mr + s + a + 1];
                ws.w[s + a] = (ws.t1[a] - dot(&ra[..a], &ws.w[s..s + a])) / ra[a];
            }
        } else if mk == 1 {
            // dot of one term: -0.0 + p t = p t.
            ws.w[s] = ws.pivots[s * mr] * ws.t1[0];
        } else {
            let pk = &ws.pivots[s * mr..s * mr + mk * mk];
            for a in 0..mk {
                ws.w[s + a] = dot(&pk[a * mk..(a + 1) * mk], &ws.t1[..mk]);
            }
        }
    }
    let x = &mut x[..n];
    x.fill(0.0);
    for (i, &wi) in ws.w[..rows].iter().enumerate() {
        if wi != 0.0 {
            let qi = &ws.q[i * n..i * n + n];
            for k in 0..n {
                x[k] += wi * qi[k];
            }
        }
    }
}

/// Classical Gram–Schmidt with selective re-orthogonalization on the first `m` columns of
/// `A^T`, in stack order: `A^T = Q R`, R upper triangular (m x m), written into `ws.g` where the
/// elimination works on it in place. A column whose remainder has norm at most
/// `cut` is dependent: zero Q column and zero R row. `N` is n when it is known at compile time,
/// 0 when it is not (the same code, the same arithmetic in the same order).
fn qr<const N: usize>(stack: &Stack, m: usize, cut: f64, ws: &mut Workspace) {
    debug_assert!(N == 0 || N == stack.n());
    debug_assert!(m <= stack.rows());
    let n = if N > 0 { N } else { stack.n() };
    let mr = ws.mr;
    let (a, _) = stack.raw();
    let lda = stack.max_rows();
    let q = &mut ws.q[..m * n];
    if N > 0 {
        // The columns of A sliced once: one bound check per column, not per entry.
        let cols: [&[f64]; N] = std::array::from_fn(|c| &a[c * lda..c * lda + m]);
        for (i, qi) in q.chunks_exact_mut(N).enumerate() {
            for (v, col) in qi.iter_mut().zip(&cols) {
                *v = col[i];
            }
        }
    } else {
        for (i, qi) in q.chunks_exact_mut(n).enumerate() {
            for (c, v) in qi.iter_mut().enumerate() {
                *v = a[c * lda + i];
            }
        }
    }
    let cut2 = cut * cut;
    for i in 0..m {
        let rcol = &mut ws.g[i * mr..i * mr + m];
        let (done, rest) = q.split_at_mut(i * n);
        let qi = &mut rest[..n];
        // Squared norms: rows of A have finite squared norms (checked), so these cannot
        // overflow, and one square root per column is left.
        let mut before = dot_of::<N>(qi, qi);
        let mut after = before;
        rcol.fill(0.0);
        if i > 0 && before > cut2 {
            let coef = &mut ws.t1[..i];
            for _pass in 0..2 {
                // Classical Gram–Schmidt: all coefficients from the same v (independent dot
                // products), then one update. Dependent q_j are zero and drop out.
                for (j, c) in coef.iter_mut().enumerate() {
                    *c = dot_of::<N>(&done[j * n..], qi);
                }
                for (j, &c) in coef.iter().enumerate() {
                    if c != 0.0 {
                        axpy_of::<N>(qi, c, &done[j * n..]);
                        rcol[j] += c;
                    }
                }
                after = dot_of::<N>(qi, qi);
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

/// Each task's pivot (the first `tasks`): its damped pseudo-inverse `P_k` of `R_kk` (no
/// elimination step changes block row k before step k) kept for [`eliminate`] and [`resolve`]
/// (or `R_kk` itself where it is inverted by triangular solves), and its state.
fn pivots(
    stack: &Stack,
    tasks: usize,
    damping: &Damping,
    cut: f64,
    ws: &mut Workspace,
    sol: &mut Solution,
) {
    let mr = ws.mr;
    for k in 0..tasks {
        let rows = stack.task_rows(k);
        let (s, mk) = (rows.start, rows.len());
        let (rank, known, by_pk) = pivot_pinv(ws, s, mk, damping, cut, &mut sol.sigma);
        push_state(sol, rank, mk, known);
        let triangular = mk > 1 && !by_pk;
        ws.triangular[s] = triangular;
        if triangular {
            for a in 0..mk {
                let at = (s + a) * mr + s..(s + a) * mr + s + a + 1;
                ws.pivots[at.clone()].copy_from_slice(&ws.g[at]);
            }
        } else if mk == 1 {
            ws.pivots[s * mr] = ws.pk[0];
        } else {
            ws.pivots[s * mr..s * mr + mk * mk].copy_from_slice(&ws.pk[..mk * mk]);
        }
    }
}

/// Block Gauss–Jordan on R (§1.3), in place in `ws.g`, of the tasks of the first `m` rows,
/// with the pivots of [`pivots`]: for each task k in order, block row k times `P_k`, then the
/// blocks above the pivot eliminated with it. Keeps each `G_ik` as it stands before step k
/// (for [`resolve`] and a closed-form rest task's blocks).
fn eliminate(ws: &mut Workspace, starts: &[usize], m: usize) {
    let mr = ws.mr;
    for k in starts.windows(2).take_while(|r| r[0] < m) {
        let (s, mk) = (k[0], k[1] - k[0]);
        if s > 0 {
            for j in 0..mk {
                let col = (s + j) * mr..(s + j) * mr + s;
                ws.above[col.clone()].copy_from_slice(&ws.g[col]);
            }
        }
        // Block row k <- P_k (block row k), columns s..m (left of s it is zero).
        let triangular = ws.triangular[s];
        match mk {
            1 => {
                let p = ws.pivots[s * mr];
                for c in s..m {
                    ws.g[c * mr + s] *= p;
                }
            }
            _ => {
                let lo = if triangular { s + mk } else { s };
                sized!(mk, [2, 3, 6], block_row(ws, s, mk, lo, m, triangular));
                if triangular {
                    unit_pivot(ws, s, mk);
                }
            }
        }
        rows_above_less(ws, s, mk, s..m, m);
    }
}

/// Step k's elimination of the rows above its pivot (rows `s..s + mk`) in columns `cols` of
/// `ws.g` (m rows): `G[0..s, c] -= C G[s..s+mk, c]`, with `C = G[0..s, s..s+mk]` as it stood
/// before the step, the copy of `G_ik` kept in `ws.above`.
#[inline(always)]
fn rows_above_less(ws: &mut Workspace, s: usize, mk: usize, cols: Range<usize>, m: usize) {
    if s == 0 {
        return;
    }
    let mr = ws.mr;
    for c in cols {
        let col = &mut ws.g[c * mr..c * mr + m];
        let (above, pivot) = col.split_at_mut(s);
        for j in 0..mk {
            let gjc = pivot[j];
            if gjc != 0.0 {
                let cj = &ws.above[(s + j) * mr..(s + j) * mr + s];
                for (g, cc) in above.iter_mut().zip(cj) {
                    *g -= cc * gjc;
                }
            }
        }
    }
}

/// Block row k (rows `s..s + mk`) times `P_k`, columns `lo..hi` of `ws.g`: by back
/// substitution with R_kk where `triangular` (columns right of the pivot; the pivot becomes I,
/// [`unit_pivot`]), else by the product with `P_k` as [`pivots`] keeps it. `M` is mk when it
/// is known at compile time, 0 when it is not.
fn block_row<const M: usize>(
    ws: &mut Workspace,
    s: usize,
    mk: usize,
    lo: usize,
    hi: usize,
    triangular: bool,
) {
    let mk = if M > 0 { M } else { mk };
    let mr = ws.mr;
    if triangular {
        for c in lo..hi {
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
    } else {
        let pk = &ws.pivots[s * mr..s * mr + mk * mk];
        let t = &mut ws.t1[..mk];
        for c in lo..hi {
            let col = &mut ws.g[c * mr + s..c * mr + s + mk];
            t.copy_from_slice(col);
            for a in 0..mk {
                let mut sum = 0.0;
                for j in 0..mk {
                    sum += pk[j * mk + a] * t[j];
                }
                col[a] = sum;
            }
        }
    }
}

/// The pivot block of rows and columns `s..s + mk` of `ws.g` set to I (after its back
/// substitution).
fn unit_pivot(ws: &mut Workspace, s: usize, mk: usize) {
    let mr = ws.mr;
    for c in 0..mk {
        let col = &mut ws.g[(s + c) * mr + s..(s + c) * mr + s + mk];
        col.fill(0.0);
        col[c] = 1.0;
    }
}

/// The start row of `stack`'s last task when it is a rest task with a closed form (module
/// docs): below at least one task, n rows, row j `e_j^T` (j free, noted in `free`) or zero,
/// at least one free, and column j of every higher row zero where row j is (as
/// [`Stack::fix_variable`] leaves a substituted variable).
#[inline(never)]
fn rest_tail(stack: &Stack, free: &mut [bool]) -> Option<usize> {
    let (n, l) = (stack.n(), stack.len());
    if l < 2 || stack.task_rows(l - 1).len() != n {
        return None;
    }
    let s = stack.task_rows(l - 1).start;
    let (a, _) = stack.raw();
    let lda = stack.max_rows();
    for (r, f) in free.iter_mut().enumerate().take(n) {
        for c in (0..n).filter(|&c| c != r) {
            if a[c * lda + s + r] != 0.0 {
                return None;
            }
        }
        let diagonal = a[r * lda + s + r];
        if diagonal != 1.0 && diagonal != 0.0 {
            return None;
        }
        *f = diagonal == 1.0;
    }
    let free = &free[..n];
    let substituted_clean =
        (0..n).all(|j| free[j] || a[j * lda..j * lda + s].iter().all(|&v| v == 0.0));
    (free.contains(&true) && substituted_clean).then_some(s)
}

/// The closed-form rest task's state and damping factor, after the higher tasks' Gram–Schmidt
/// (their `s` rows) and elimination: its rank is the free variables' count less the higher
/// tasks' rank; `c = 1 / (1 + lambda^2)` with lambda as [`pivot_pinv`] would damp its pivot
/// (`R_kk = I` when the higher tasks have rank 0, else orthonormal rows and dependent ones).
fn rest_level(ws: &mut Workspace, s: usize, n: usize, damping: &Damping, sol: &mut Solution) {
    let rank_h = ws.dependent[..s].iter().filter(|&&d| !d).count();
    let free = ws.rest_free[..n].iter().filter(|&&f| f).count();
    let rank = free.saturating_sub(rank_h);
    push_state(sol, rank, n, false);
    let s_min = if rank == n { 1.0 } else { 0.0 };
    ws.rest_c = if rank == 0 {
        0.0
    } else {
        1.0 / (1.0 + damping.lambda_squared(s_min))
    };
}

/// `x += c Pi r`, the closed-form rest task's part of x for its targets `r` (module docs):
/// `Pi r = r_S - Q_h Q_h^T r_S`, with `Q_h` the first `s` columns of Q.
fn add_rest(ws: &mut Workspace, s: usize, n: usize, r: &[f64], x: &mut [f64]) {
    let c = ws.rest_c;
    if c == 0.0 {
        return;
    }
    let t = &mut ws.t2[..n];
    for (j, t) in t.iter_mut().enumerate() {
        *t = if ws.rest_free[j] { r[j] } else { 0.0 };
    }
    for i in 0..s {
        ws.coef[i] = dot(&ws.q[i * n..i * n + n], t);
    }
    for i in (0..s).filter(|&i| ws.coef[i] != 0.0) {
        let (qi, d) = (&ws.q[i * n..i * n + n], ws.coef[i]);
        for (t, q) in t.iter_mut().zip(qi) {
            *t -= d * q;
        }
    }
    for (x, t) in x[..n].iter_mut().zip(t.iter()) {
        *x += c * t;
    }
}

/// The closed-form rest task's blocks of G (rows and columns `s..s + n`), as the generic
/// elimination leaves them: above it `C`, the higher rows' R columns `Q_h^T e_j` (j free)
/// after the higher tasks' elimination steps (its own step subtracts `C c Pi = 0`: `Pi`
/// projects out `Q_h`), `G_kk = c Pi`, zero left of it.
fn rest_blocks(ws: &mut Workspace, starts: &[usize], s: usize, n: usize) {
    let mr = ws.mr;
    let c = ws.rest_c;
    // Pi = I_S - Q_h Q_h^T on the free variables (ld n, in `ws.p`).
    for b in 0..n {
        for a in 0..n {
            let both = ws.rest_free[a] && ws.rest_free[b];
            ws.p[b * n + a] = if both {
                let qq: f64 = (0..s).map(|i| ws.q[i * n + a] * ws.q[i * n + b]).sum();
                f64::from(u8::from(a == b)) - qq
            } else {
                0.0
            };
        }
    }
    for j in 0..n {
        let col = &mut ws.g[(s + j) * mr..(s + j) * mr + s + n];
        for (i, g) in col[..s].iter_mut().enumerate() {
            *g = if ws.rest_free[j] {
                ws.q[i * n + j]
            } else {
                0.0
            };
        }
        apply_e(
            &ws.above,
            &ws.pivots,
            &ws.triangular,
            &mut ws.t1,
            mr,
            starts,
            s,
            &mut col[..s],
        );
        for (a, g) in col[s..].iter_mut().enumerate() {
            *g = c * ws.p[j * n + a];
        }
    }
    for col in 0..s {
        ws.g[col * mr + s..col * mr + s + n].fill(0.0);
    }
}

/// The higher tasks' elimination steps (the first `s` rows) applied to a column `v` of R, as
/// [`eliminate`] applies them to the columns right of every pivot: block row k times `P_k`
/// (by back substitution with `R_kk` where `triangular`), then the rows above it less their
/// kept `G_ik` times it.
#[allow(clippy::too_many_arguments)]
fn apply_e(
    above: &[f64],
    pivots: &[f64],
    triangular: &[bool],
    t: &mut [f64],
    mr: usize,
    starts: &[usize],
    s: usize,
    v: &mut [f64],
) {
    for k in starts.windows(2).take_while(|r| r[0] < s) {
        let (sk, mk) = (k[0], k[1] - k[0]);
        if triangular[sk] {
            for j in (0..mk).rev() {
                let rj = &pivots[(sk + j) * mr + sk..(sk + j) * mr + sk + j + 1];
                let yj = v[sk + j] / rj[j];
                v[sk + j] = yj;
                for (y, r) in v[sk..sk + j].iter_mut().zip(&rj[..j]) {
                    *y -= r * yj;
                }
            }
        } else if mk == 1 {
            v[sk] *= pivots[sk * mr];
        } else {
            let pk = &pivots[sk * mr..sk * mr + mk * mk];
            t[..mk].copy_from_slice(&v[sk..sk + mk]);
            for a in 0..mk {
                v[sk + a] = (0..mk).map(|j| pk[j * mk + a] * t[j]).sum();
            }
        }
        let (up, pivot) = v.split_at_mut(sk);
        for (j, &g) in pivot[..mk].iter().enumerate() {
            if g != 0.0 {
                let cj = &above[(sk + j) * mr..(sk + j) * mr + sk];
                for (u, cc) in up.iter_mut().zip(cj) {
                    *u -= cc * g;
                }
            }
        }
    }
}

/// P_k = R_kk^# (damped) into `ws.pk`, or nothing when the Cholesky test shows
/// sigma_min > sigma_threshold (so lambda = 0): R_kk^{-1} is then applied by triangular solves.
/// A nonsingular pivot (sigma_min above the rank cut) needs only sigma_min for its lambda
/// ([`Damping::lambda_squared`]): `P_k = (R_kk^T R_kk + lambda^2 I)^{-1} R_kk^T`, with
/// sigma_min by inverse iteration ([`nonsingular_sigma_min`]); one with dependent rows and
/// clearly independent others the same at lambda_max ([`independent_rows`]). Any other is
/// truncated through its SVD, `R_kk = W V^T`: `P_k = V diag(coef) W^T`. Returns the pivot's rank,
/// whether its singular values were computed (into `sigma`, indexed by stack row), and
/// whether `ws.pk` holds P_k.
fn pivot_pinv(
    ws: &mut Workspace,
    s: usize,
    mk: usize,
    damping: &Damping,
    cut: f64,
    sigma: &mut [f64],
) -> (usize, bool, bool) {
    // The common task dimensions get loops of constant length.
    match mk {
        1 => {
            let r = ws.g[s * ws.mr + s];
            let sigma_0 = r.abs();
            sigma[s] = sigma_0;
            if sigma_0 > cut {
                ws.pk[0] = r / (r * r + damping.lambda_squared(sigma_0));
                (1, true, true)
            } else {
                ws.pk[0] = 0.0;
                (0, true, true)
            }
        }
        _ => sized!(mk, [2, 3, 6], block_pinv(ws, s, mk, damping, cut, sigma)),
    }
}

/// [`pivot_pinv`] of a pivot with `mk > 1` rows, on a dense copy of R_kk in `ws.rkk` (ld mk)
/// and its Gram matrix `R_kk^T R_kk` in `ws.gram` (lower triangle, ld mk), formed once. `M`
/// is mk when it is known at compile time, 0 when it is not.
fn block_pinv<const M: usize>(
    ws: &mut Workspace,
    s: usize,
    mk: usize,
    damping: &Damping,
    cut: f64,
    sigma: &mut [f64],
) -> (usize, bool, bool) {
    debug_assert!(M == 0 || M == mk);
    let mk = if M > 0 { M } else { mk };
    load_pivot(ws, s, mk);
    // With damping on, the Gram matrix is formed here for every later use (the normal
    // equations and the dependent-rows branch are reached only then).
    if damping.is_active() {
        gram::<M>(&ws.rkk, mk, &mut ws.gram);
        // sigma_min > sigma_threshold <=> R^T R - threshold^2 I is positive definite.
        let t = damping.sigma_threshold;
        ws.chol[..mk * mk].copy_from_slice(&ws.gram[..mk * mk]);
        if crate::jacobi::cholesky_of::<M>(&mut ws.chol, mk, t * t) {
            // P_k = R_kk^{-1}, applied by triangular solves below.
            return (mk, false, false);
        }
    }
    if let Some(s_min) = nonsingular_sigma_min::<M>(ws, mk, cut, damping.is_active()) {
        let lambda2 = damping.lambda_squared(s_min);
        if lambda2 == 0.0 {
            // P_k = R_kk^{-1}, applied by triangular solves below.
            return (mk, false, false);
        }
        if normal_pinv::<M>(ws, mk, s_min, lambda2) {
            (mk, false, true)
        } else {
            svd_pinv(ws, s, mk, damping, cut, sigma)
        }
    } else if let Some(rank) = independent_rows(ws, s, mk, damping) {
        // Singular: damped at lambda_max, as `damped_coefficients` damps a pivot with a
        // singular value at or below the cut.
        if normal_pinv::<M>(ws, mk, 0.0, damping.lambda_squared(0.0)) {
            (rank, false, true)
        } else {
            svd_pinv(ws, s, mk, damping, cut, sigma)
        }
    } else {
        svd_pinv(ws, s, mk, damping, cut, sigma)
    }
}

/// R_kk (rows and columns `s..s + mk` of `ws.g`) into `ws.rkk`, dense with ld mk.
fn load_pivot(ws: &mut Workspace, s: usize, mk: usize) {
    let mr = ws.mr;
    for c in 0..mk {
        let col = &ws.g[(s + c) * mr + s..(s + c) * mr + s + mk];
        ws.rkk[c * mk..(c + 1) * mk].copy_from_slice(col);
    }
}

/// `P_k = (R_kk^T R_kk + lambda^2 I)^{-1} R_kk^T` into `ws.pk` by Cholesky, unless the normal
/// equations' condition number (at most `(||R||_F^2 + lambda^2) / (sigma_min^2 + lambda^2)`)
/// would cost more than 6 of the 16 digits or `lambda = 0` leaves them singular: false.
/// With `R = U S V^T` it is `V diag(s / (s^2 + lambda^2)) U^T`, the SVD's damped inverse.
/// Reads R_kk from `ws.rkk` and its Gram matrix from `ws.gram`.
fn normal_pinv<const M: usize>(ws: &mut Workspace, mk: usize, s_min: f64, lambda2: f64) -> bool {
    let mk = if M > 0 { M } else { mk };
    let rk = &ws.rkk[..mk * mk];
    let frobenius2: f64 = (0..mk)
        .map(|c| {
            let col = &rk[c * mk..c * mk + c + 1];
            col.iter().map(|v| v * v).sum::<f64>()
        })
        .sum();
    if frobenius2 + lambda2 > 1e6 * (s_min * s_min + lambda2) {
        return false;
    }
    ws.chol[..mk * mk].copy_from_slice(&ws.gram[..mk * mk]);
    if !crate::jacobi::cholesky_of::<M>(&mut ws.chol, mk, -lambda2) {
        return false;
    }
    let l = &ws.chol[..mk * mk];
    let pk = &mut ws.pk[..mk * mk];
    for bcol in 0..mk {
        // Row bcol of R_kk (zero left of the diagonal), then L y = r, L^T x = y.
        let x = &mut pk[bcol * mk..(bcol + 1) * mk];
        for a in 0..mk {
            let r = if a >= bcol { rk[a * mk + bcol] } else { 0.0 };
            let mut y = r;
            for i in 0..a {
                y -= l[i * mk + a] * x[i];
            }
            x[a] = y / l[a * mk + a];
        }
        for a in (0..mk).rev() {
            let mut v = x[a];
            for i in a + 1..mk {
                v -= l[a * mk + i] * x[i];
            }
            x[a] = v / l[a * mk + a];
        }
    }
    true
}

/// For a damped pivot with dependent rows (zero rows of R_kk, from the Gram–Schmidt) whose
/// other rows are clearly independent (smallest singular value above 1e-4 ||R_kk||_F, by the
/// Cholesky test on their Gram matrix): their number, the pivot's rank. Else none.
fn independent_rows(ws: &mut Workspace, s: usize, mk: usize, damping: &Damping) -> Option<usize> {
    let rk = &ws.rkk;
    let dependent = &ws.dependent[s..s + mk];
    let rank = dependent.iter().filter(|&&d| !d).count();
    if !damping.is_active() || rank == 0 || rank == mk {
        return None;
    }
    let r = |row: usize, col: usize| rk[col * mk + row];
    let rows = (0..mk).filter(|&a| !dependent[a]);
    let frobenius2: f64 = (0..mk)
        .map(|a| (a..mk).map(|c| r(a, c) * r(a, c)).sum::<f64>())
        .sum();
    // The independent rows' Gram matrix, lower triangle, ld rank.
    let chol = &mut ws.chol;
    for (bi, b) in rows.clone().enumerate() {
        for (ai, a) in rows.clone().enumerate().skip(bi) {
            chol[bi * rank + ai] = (a.max(b)..mk).map(|c| r(a, c) * r(b, c)).sum();
        }
    }
    let tau2 = 1e-8 * frobenius2;
    crate::jacobi::cholesky(chol, rank, tau2).then_some(rank)
}

/// [`pivot_pinv`] through the SVD of R_kk (a pivot that may be singular).
fn svd_pinv(
    ws: &mut Workspace,
    s: usize,
    mk: usize,
    damping: &Damping,
    cut: f64,
    sigma: &mut [f64],
) -> (usize, bool, bool) {
    let mr = ws.mr;
    let tiny = (cut * 1e-3) * (cut * 1e-3);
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
    (rank, true, true)
}

/// The smallest singular value of the upper triangular pivot R_kk, if every diagonal entry
/// is above `cut` and so is it: inverse iteration on `R^T R` (two triangular solves a step,
/// from a start that grows the solution as LINPACK's condition estimator does), with the
/// Rayleigh quotient `||R v||` of the unit iterate, an upper bound that converges to sigma_min
/// (quadratically in the iterate's error); where it does not converge, bisection with the
/// Cholesky test to 1e-10 (on `ws.gram`, formed here unless `gram_known`). Reads R_kk from
/// `ws.rkk`; uses `ws.t1`, `ws.t2` and `ws.chol`.
fn nonsingular_sigma_min<const M: usize>(
    ws: &mut Workspace,
    mk: usize,
    cut: f64,
    gram_known: bool,
) -> Option<f64> {
    let mk = if M > 0 { M } else { mk };
    let rk = &ws.rkk[..mk * mk];
    let r = |row: usize, col: usize| rk[col * mk + row];
    if (0..mk).any(|a| r(a, a).abs() <= cut) {
        return None;
    }
    let (v, y) = (&mut ws.t1[..mk], &mut ws.t2[..mk]);
    // R^T z = e, e_a = +-1 against the sum so far; then R y = z.
    for a in 0..mk {
        let sum: f64 = (0..a).map(|i| r(i, a) * v[i]).sum();
        let e = if sum > 0.0 { -1.0 } else { 1.0 };
        v[a] = (e - sum) / r(a, a);
    }
    let mut sigma = f64::INFINITY;
    let mut converged = false;
    for _ in 0..64 {
        for a in (0..mk).rev() {
            let sum: f64 = (a + 1..mk).map(|j| r(a, j) * y[j]).sum();
            y[a] = (v[a] - sum) / r(a, a);
        }
        let norm = y.iter().map(|x| x * x).sum::<f64>().sqrt();
        for (vi, yi) in v.iter_mut().zip(y.iter()) {
            *vi = yi / norm;
        }
        // ||R v||
        let rv2: f64 = (0..mk)
            .map(|row| {
                let e: f64 = (row..mk).map(|j| r(row, j) * v[j]).sum();
                e * e
            })
            .sum();
        let next = rv2.sqrt();
        converged = sigma - next <= 1e-15 * next;
        sigma = next;
        if converged {
            break;
        }
        // v <- R^{-T} v, for the next R^{-1} step.
        for a in 0..mk {
            let sum: f64 = (0..a).map(|i| r(i, a) * v[i]).sum();
            v[a] = (v[a] - sum) / r(a, a);
        }
    }
    // Where the two smallest singular values are too close for the iteration (it converges
    // as their squared ratio): bisection below its bound with the Cholesky test (positive
    // definite `R^T R - x^2 I` <=> sigma_min > x).
    if converged {
        return (sigma > cut).then_some(sigma);
    }
    if !gram_known {
        gram::<M>(&ws.rkk, mk, &mut ws.gram);
    }
    let (gram, chol) = (&ws.gram[..mk * mk], &mut ws.chol[..mk * mk]);
    let mut above = |x: f64| {
        chol.copy_from_slice(gram);
        crate::jacobi::cholesky_of::<M>(chol, mk, x * x)
    };
    const RTOL: f64 = 1e-10;
    let (mut lo, mut hi) = (0.0, sigma);
    while hi - lo > RTOL * hi {
        let mid = 0.5 * (lo + hi);
        if above(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (hi > cut).then_some(hi)
}

/// The lower triangle of `R_kk^T R_kk` into `gram` (column-major, ld mk), from the upper
/// triangular `rk` (column-major, ld mk).
fn gram<const M: usize>(rk: &[f64], mk: usize, gram: &mut [f64]) {
    let mk = if M > 0 { M } else { mk };
    let (rk, gram) = (&rk[..mk * mk], &mut gram[..mk * mk]);
    for b in 0..mk {
        for a in b..mk {
            // (R^T R)[a, b] = sum_{r <= b} R[r, a] R[r, b]
            let mut sum = 0.0;
            for r in 0..=b {
                sum += rk[a * mk + r] * rk[b * mk + r];
            }
            gram[b * mk + a] = sum;
        }
    }
}

#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// [`dot`] of the first `N` entries when `N > 0` (a loop of constant length, the same sum in
/// the same order: `Sum` for f64 folds from -0.0), else of the shorter slice.
#[inline(always)]
fn dot_of<const N: usize>(a: &[f64], b: &[f64]) -> f64 {
    if N > 0 {
        let (a, b) = (&a[..N], &b[..N]);
        let mut sum = -0.0;
        for k in 0..N {
            sum += a[k] * b[k];
        }
        sum
    } else {
        dot(a, b)
    }
}

/// `y -= c x` over the first `N` entries when `N > 0`, else over y.
#[inline(always)]
fn axpy_of<const N: usize>(y: &mut [f64], c: f64, x: &[f64]) {
    let len = if N > 0 { N } else { y.len() };
    let (y, x) = (&mut y[..len], &x[..len]);
    for k in 0..len {
        y[k] -= c * x[k];
    }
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
            let row = |i: usize, j: usize| full_rank_entry(i, j);
            for (k, m) in [3, 1, 1, 2].into_iter().enumerate() {
                let (mut a, _) = stack.push_rows(m).unwrap();
                for r in 0..m {
                    for j in 0..n {
                        a[(r, j)] = match (k, r) {
                            // Stack rows 0 and 3 (generator rows 0 and 4).
                            (2, 0) => 0.5 * row(0, j) - 2.0 * row(4, j),
                            (3, 1) => row(1, j) + 1e-9 * row(9, j),
                            _ => row(4 * k + r, j),
                        };
                    }
                }
            }
            let cut = crate::RANK_RTOL * 3.0;
            let ws_of = |f: fn(&Stack, usize, f64, &mut Workspace)| {
                let mut solver = Solver::new(n, 8, 5);
                f(&stack, stack.rows(), cut, &mut solver.ws);
                solver.ws
            };
            let (fixed, generic) = match n {
                6 => (ws_of(qr::<6>), ws_of(qr::<0>)),
                _ => (ws_of(qr::<7>), ws_of(qr::<0>)),
            };
            assert_eq!(fixed.q, generic.q);
            assert_eq!(fixed.g, generic.g);
            assert_eq!(fixed.dependent, generic.dependent);
            // Row 6 is row 1 plus 1e-9 of another: dependent or not by the cut.
            assert_eq!(
                generic.dependent[..6],
                [false, false, false, false, true, false],
                "n {n}: row 4 is a combination of rows 0 and 3, and the others independent"
            );
        }
    }

    /// Entries of pseudo-random rows of full rank. (Rows of `sin(a i + b j)` alone span two
    /// directions: `sin(a i) cos(b j) + cos(a i) sin(b j)`.)
    fn full_rank_entry(i: usize, j: usize) -> f64 {
        ((i * 13 + j * 7 + i * j * 5) as f64 * 0.37).sin()
    }

    /// A workspace whose G holds the upper triangular `r` (mk x mk) as the pivot of rows
    /// `s..s + mk`.
    fn workspace_with_pivot(r: &nalgebra::DMatrix<f64>, s: usize) -> Workspace {
        let mk = r.nrows();
        let mut ws = Solver::new(7, s + mk, 3).ws;
        let mr = ws.mr;
        for c in 0..mk {
            for row in 0..=c {
                ws.g[(s + c) * mr + s + row] = r[(row, c)];
            }
        }
        ws
    }

    /// The pivots of constant size (2, 3 and 6 rows) do the generic one's arithmetic: the same
    /// rank, path and P_k bit for bit, on well conditioned, damped and singular pivots.
    #[test]
    fn pivots_of_known_size_equal_the_generic_pivot_bit_for_bit() {
        let damping = Damping::with_lambda_max(0.07);
        let mut paths = [0; 3];
        for mk in [2, 3, 6] {
            // The last diagonal entry; a zero one flagged dependent (as the Gram–Schmidt flags
            // it) or not.
            for (case, (small, flagged)) in [
                (1.0, false),
                (0.03, false),
                (1e-3, false),
                (0.0, true),
                (0.0, false),
            ]
            .into_iter()
            .enumerate()
            {
                let r = nalgebra::DMatrix::from_fn(mk, mk, |i, j| {
                    let v = ((i * 5 + j * 3 + mk + case) as f64 * 0.61).cos();
                    match (i > j, i == j && i + 1 == mk) {
                        (true, _) => 0.0,
                        (false, true) => small,
                        _ => v + if i == j { 1.5 } else { 0.0 },
                    }
                });
                let s = 1;
                let (mut fixed, mut generic) =
                    (workspace_with_pivot(&r, s), workspace_with_pivot(&r, s));
                if flagged {
                    fixed.dependent[s + mk - 1] = true;
                    generic.dependent[s + mk - 1] = true;
                }
                let (mut sig_f, mut sig_g) = (vec![0.0; s + mk], vec![0.0; s + mk]);
                let got = pivot_pinv(&mut fixed, s, mk, &damping, 1e-10, &mut sig_f);
                let want = block_pinv::<0>(&mut generic, s, mk, &damping, 1e-10, &mut sig_g);
                assert_eq!(got, want, "mk {mk} case {case}");
                assert_eq!(sig_f, sig_g);
                if got.2 {
                    let (f, g) = (&fixed.pk[..mk * mk], &generic.pk[..mk * mk]);
                    assert!(f.iter().zip(g).all(|(a, b)| a.to_bits() == b.to_bits()));
                }
                paths[usize::from(got.2) + usize::from(got.1)] += 1;
            }
        }
        // Triangular solves (neither P_k nor singular values), P_k by the normal equations,
        // and P_k by the SVD all occur.
        assert!(paths.iter().all(|&p| p > 0), "{paths:?}");
    }

    /// A block row times P_k (or its back substitution) over loops of constant length does the
    /// generic loop's arithmetic, bit for bit, for 2, 3 and 6 rows.
    #[test]
    fn block_rows_of_known_size_equal_the_generic_block_row_bit_for_bit() {
        for mk in [2, 3, 6] {
            for triangular in [false, true] {
                let (s, m) = (2, 2 + mk + 3);
                let mut ws = Solver::new(7, m, 4).ws;
                let mr = ws.mr;
                for c in 0..m {
                    for r in 0..=c {
                        ws.g[c * mr + r] = ((c * 11 + r * 5 + mk) as f64 * 0.37).sin()
                            + if r == c { 2.0 } else { 0.0 };
                    }
                }
                for (i, p) in ws.pivots[s * mr..s * mr + mk * mk].iter_mut().enumerate() {
                    *p = (i as f64 * 0.53 + mk as f64).cos();
                }
                let mut generic = ws.clone();
                let lo = if triangular { s + mk } else { s };
                sized!(mk, [2, 3, 6], block_row(&mut ws, s, mk, lo, m, triangular));
                block_row::<0>(&mut generic, s, mk, lo, m, triangular);
                let same =
                    ws.g.iter()
                        .zip(&generic.g)
                        .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "mk {mk}, triangular {triangular}");
                // The block row changed (the test compares real work).
                assert_ne!(ws.g[(s + mk) * mr + s], 0.0);
            }
        }
    }

    /// Upper triangular pivots with singular values spread from 1 down to `small`, some with
    /// the two smallest clustered: sigma_min by inverse iteration against nalgebra's SVD, and
    /// the damped pseudo-inverse by the normal equations against the Jacobi SVD's, on pivots
    /// above and below the damping threshold.
    #[test]
    fn the_damped_pivot_without_an_svd_equals_the_svds() {
        let damping = Damping::with_lambda_max(0.07);
        let mut checked = 0;
        for (case, (mk, small, cluster)) in [
            (2, 0.3_f64, false),
            (3, 0.01, false),
            (3, 0.02, true),
            (6, 0.004, false),
            (6, 0.03, true),
            (4, 1e-5, false),
        ]
        .into_iter()
        .enumerate()
        {
            // R = qr(U diag(sigma) V^T).r with pseudo-random orthogonal U, V.
            let rot = |seed: usize| {
                let m = nalgebra::DMatrix::from_fn(mk, mk, |i, j| {
                    ((i * 7 + j * 3 + seed * 11) as f64 * 0.77).sin()
                });
                m.qr().q()
            };
            let sigma = nalgebra::DVector::from_fn(mk, |i, _| {
                if cluster && i == mk - 2 {
                    small * 1.001
                } else {
                    small.powf(i as f64 / (mk - 1) as f64)
                }
            });
            let a =
                rot(case) * nalgebra::DMatrix::from_diagonal(&sigma) * rot(case + 5).transpose();
            let r = a.qr().r();
            let s = 1;
            let mut ws = workspace_with_pivot(&r, s);
            load_pivot(&mut ws, s, mk);
            let s_min = nonsingular_sigma_min::<0>(&mut ws, mk, 1e-10, false).unwrap();
            let exact = r.clone().svd(false, false).singular_values.min();
            assert!(
                (s_min - exact).abs() <= 1e-10 * exact,
                "case {case}: {s_min} against {exact}"
            );
            let mut sig = vec![0.0; s + mk];
            let (rank, _, by_pk) = pivot_pinv(&mut ws, s, mk, &damping, 1e-10, &mut sig);
            assert_eq!(rank, mk);
            let fast = ws.pk[..mk * mk].to_vec();
            let (_, known, _) = svd_pinv(&mut ws, s, mk, &damping, 1e-10, &mut sig);
            assert!(known);
            let svd = &ws.pk[..mk * mk];
            if exact < damping.sigma_threshold {
                assert!(by_pk, "case {case}: damped, so P_k is formed");
                let scale = svd.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
                for (f, e) in fast.iter().zip(svd) {
                    assert!(
                        (f - e).abs() <= 1e-11 * scale,
                        "case {case}: {f} against {e}"
                    );
                }
                checked += 1;
            }
        }
        assert!(checked >= 4);
    }

    /// A pivot with a dependent row (a zero row of R, as the Gram–Schmidt leaves it) and
    /// independent others: damped at lambda_max by the normal equations, the rank and P_k of
    /// the Jacobi SVD's truncated, damped inverse.
    #[test]
    fn a_singular_damped_pivot_without_an_svd_equals_the_svds() {
        let damping = Damping::with_lambda_max(0.07);
        for (mk, zero) in [(3, 1), (6, 2), (6, 5), (4, 0)] {
            let mut r = nalgebra::DMatrix::from_fn(mk, mk, |i, j| {
                if i > j {
                    0.0
                } else {
                    ((i * 5 + j * 3 + mk) as f64 * 0.61).cos() + if i == j { 1.5 } else { 0.0 }
                }
            });
            r.row_mut(zero).fill(0.0);
            let s = 2;
            let mut ws = workspace_with_pivot(&r, s);
            ws.dependent[s + zero] = true;
            let mut sig = vec![0.0; s + mk];
            let (rank, known, by_pk) = pivot_pinv(&mut ws, s, mk, &damping, 1e-10, &mut sig);
            assert!(
                by_pk && !known,
                "mk {mk}: the normal equations, not the SVD"
            );
            let fast = ws.pk[..mk * mk].to_vec();
            let (svd_rank, _, _) = svd_pinv(&mut ws, s, mk, &damping, 1e-10, &mut sig);
            assert_eq!(rank, svd_rank);
            assert_eq!(rank, mk - 1);
            let svd = &ws.pk[..mk * mk];
            let scale = svd.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            for (f, e) in fast.iter().zip(svd) {
                assert!((f - e).abs() <= 1e-11 * scale, "mk {mk}: {f} against {e}");
            }
        }
    }

    /// A new right-hand side through the kept factorization gives what a fresh solve of the
    /// stack's first tasks with that b gives: damped (pivots by SVD and by the Cholesky test),
    /// with a dependent row and m > n; the whole stack bit for bit.
    #[test]
    fn resolve_equals_a_fresh_solve_of_the_stacks_first_tasks() {
        let n = 7;
        let row = full_rank_entry;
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

    /// A stack of higher tasks (rows from `row`, `zero_rows` of them zero) with a rest task
    /// `x = r` below, and `fixed` variables substituted afterwards.
    fn with_rest(n: usize, dims: &[usize], zero_rows: &[usize], fixed: &[usize]) -> Stack {
        let row = full_rank_entry;
        let mut st = Stack::new(n, 24, 6);
        let mut r0 = 0;
        for &m in dims {
            let (mut a, mut b) = st.push_rows(m).unwrap();
            for r in 0..m {
                let i = r0 + r;
                for j in 0..n {
                    a[(r, j)] = match i {
                        _ if zero_rows.contains(&i) => 0.0,
                        // A combination of rows 0 and 2: a dependent row.
                        4 => 0.5 * row(0, j) - row(2, j),
                        _ => row(i, j),
                    };
                }
                b[r] = (i as f64 * 0.3).cos();
            }
            r0 += m;
        }
        let (mut a, mut b) = st.push_rows(n).unwrap();
        for j in 0..n {
            a[(j, j)] = 1.0;
            b[j] = 0.4 - (j as f64 * 1.3).sin();
        }
        for &j in fixed {
            st.fix_variable(j, 0.25).unwrap();
        }
        st
    }

    /// The rest task's closed form (module docs) gives the x, F, ranks and states of the
    /// generic Gram–Schmidt and elimination of its n rows, and so does a resolve with other
    /// targets: plain, with substituted variables, with higher tasks of rank 0 (`R_kk = I`) and
    /// of full rank (the rest task dependent), damped and not, on 7 joints and on 5 (the loops
    /// of run-time length).
    #[test]
    fn a_rest_task_in_closed_form_equals_its_generic_elimination() {
        let dampings = [
            Damping::none(),
            Damping::default(),
            Damping {
                sigma_threshold: 0.6,
                lambda_max: 0.2,
            },
            // Damps even the rest's identity pivot (singular values 1).
            Damping {
                sigma_threshold: 2.0,
                lambda_max: 0.3,
            },
        ];
        // n, rows per higher task, zero rows, substituted variables.
        type Case = (usize, &'static [usize], &'static [usize], &'static [usize]);
        let cases: [Case; 6] = [
            (7, &[3, 1, 2], &[], &[]),
            (7, &[3, 1, 2], &[], &[2, 5]),
            (7, &[1, 2], &[0, 1, 2], &[]),
            (7, &[3, 3, 2], &[4], &[]),
            (7, &[3, 1], &[], &[0, 1, 2, 3, 4, 5]),
            (5, &[2, 1, 2], &[], &[3]),
        ];
        for (n, dims, zero_rows, fixed) in cases {
            let st = with_rest(n, dims, zero_rows, fixed);
            let (m, l) = (st.rows(), st.len());
            let scale = (0..m)
                .map(|i| (0..n).map(|j| st.a()[(i, j)].powi(2)).sum::<f64>().sqrt())
                .fold(0.0, f64::max);
            let cut = crate::RANK_RTOL * scale;
            let b2: Vec<f64> = (0..m).map(|i| 0.2 - (i as f64 * 1.7).sin()).collect();
            for damping in dampings {
                let mut closed = Solver::new(n, 24, 6);
                closed.solve(SolverKind::Tpm, &st, &damping).unwrap();
                assert_eq!(closed.ws.rest, Some(m - n), "the closed form was taken");
                let mut generic = Solver::new(n, 24, 6);
                generic.solve(SolverKind::Tpm, &st, &damping).unwrap();
                let sol = &mut generic.sol;
                sol.states.clear();
                sol.ranks.clear();
                sol.sigma_known.clear();
                solve(&st, &damping, cut, &mut generic.ws, sol, true, false, false);
                fill_f(&mut generic.ws, sol);
                assert_eq!(generic.ws.rest, None);
                let what = format!(
                    "n {n}, tasks {dims:?}, zero rows {zero_rows:?}, fixed {fixed:?}, {damping:?}"
                );
                let (c, g) = (closed.solution(), generic.solution());
                assert_eq!(c.ranks(), g.ranks(), "{what}");
                assert_eq!(c.states(), g.states(), "{what}");
                close(
                    c.x().as_slice(),
                    g.x().as_slice(),
                    1e-12,
                    &format!("{what}: x"),
                );
                let (fc, fg) = (c.f().unwrap(), g.f().unwrap());
                assert_eq!(fc.shape(), (m, m));
                let (fc, fg) = (fc.clone_owned(), fg.clone_owned());
                close(fc.as_slice(), fg.as_slice(), 1e-12, &format!("{what}: F"));
                let xc = closed.resolve(&b2, l).to_vec();
                let xg = generic.resolve(&b2, l).to_vec();
                close(&xc, &xg, 1e-12, &format!("{what}: resolved x"));
            }
        }
    }

    /// The largest `|a_i - e_i| / max(|e_i|, 1)`, asserted at most `tol`.
    fn close(a: &[f64], e: &[f64], tol: f64, what: &str) -> f64 {
        let gap = a
            .iter()
            .zip(e)
            .map(|(a, e)| (a - e).abs() / e.abs().max(1.0))
            .fold(0.0, f64::max);
        assert!(gap <= tol, "{what}: {a:?} against {e:?}");
        gap
    }

    /// A solver that defers its elimination to F (`Solver::with_deferred_elimination`) gives
    /// the eager elimination's F bit for bit once F is formed, and its x and resolved x by
    /// forward substitution on R equal to rounding (two routes to `w = E^T b`): pivots of 1, 2,
    /// 3 and 6 rows, damped (normal equations), at lambda_max with dependent rows, inverted by
    /// triangular solves, with and without a closed-form rest task and substituted variables.
    #[test]
    fn a_deferred_elimination_gives_the_eager_f_bit_for_bit_and_x_to_rounding() {
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let dampings = [
            Damping::none(),
            Damping::default(),
            Damping::with_lambda_max(0.3),
        ];
        let mut worst: f64 = 0.0;
        for (n, dims, zero_rows, fixed) in [
            (7, &[3, 1, 2][..], &[][..], &[][..]),
            (7, &[6, 1], &[], &[4]),
            (7, &[2, 3, 1, 1], &[5], &[]),
            (6, &[3, 3, 2], &[], &[1]),
        ] {
            let full = with_rest(n, dims, zero_rows, fixed);
            let mut no_rest = full.clone();
            no_rest.truncate(full.len() - 1);
            for st in [&full, &no_rest] {
                let (m, l) = (st.rows(), st.len());
                for damping in dampings {
                    let what = format!("n {n}, tasks {dims:?}, {l} tasks, {damping:?}");
                    let mut eager = Solver::new(n, 24, 6);
                    eager.solve(SolverKind::Tpm, st, &damping).unwrap();
                    let mut deferred = Solver::new(n, 24, 6)
                        .with_f(false)
                        .with_deferred_elimination(true);
                    deferred.solve(SolverKind::Tpm, st, &damping).unwrap();
                    assert!(!deferred.ws.eliminated, "{what}");
                    assert_eq!(eager.solution().ranks(), deferred.solution().ranks());
                    let (xe, xd) = (eager.solution().x(), deferred.solution().x());
                    worst = worst.max(close(xe.as_slice(), xd.as_slice(), 1e-12, &what));
                    let b: Vec<f64> = (0..m).map(|i| 0.3 - (i as f64 * 0.9).cos()).collect();
                    for tasks in 1..=l {
                        let re = eager.resolve(&b, tasks).to_vec();
                        let rd = deferred.resolve(&b, tasks).to_vec();
                        let what = format!("{what}: resolved, {tasks} tasks");
                        worst = worst.max(close(&re, &rd, 1e-12, &what));
                    }
                    deferred.finish_f();
                    let fe = eager.solution().f().unwrap().clone_owned();
                    let fd = deferred.solution().f().unwrap().clone_owned();
                    assert_eq!(bits(fe.as_slice()), bits(fd.as_slice()), "{what}: F");
                    // Formed, the elimination is the eager one's: so are its replays.
                    let re = eager.resolve(&b, l).to_vec();
                    let rd = deferred.resolve(&b, l).to_vec();
                    assert_eq!(bits(&re), bits(&rd), "{what}: resolved after F");
                }
            }
        }
        // The two routes differ (the test compares two computations, not one twice).
        assert!(worst > 0.0);
    }
}
