//! One-sided Jacobi (Hestenes) singular value decomposition over caller-owned storage: the
//! pivot blocks of the TPM and the projected tasks of Siciliano–Slotine are small, and
//! nalgebra's dynamic SVD allocates.

use crate::Damping;

const MAX_SWEEPS: usize = 40;

/// Two distinct columns `p < q` of a column-major matrix with leading dimension `ld`.
#[inline]
fn two_columns(
    w: &mut [f64],
    ld: usize,
    rows: usize,
    p: usize,
    q: usize,
) -> (&mut [f64], &mut [f64]) {
    let (left, right) = w.split_at_mut(q * ld);
    (&mut left[p * ld..p * ld + rows], &mut right[..rows])
}

#[inline]
fn rotate(x: &mut [f64], y: &mut [f64], c: f64, s: f64) {
    for (xi, yi) in x.iter_mut().zip(y.iter_mut()) {
        let (a, b) = (*xi, *yi);
        *xi = c * a - s * b;
        *yi = s * a + c * b;
    }
}

/// Rotates the `cols` columns of the `rows x cols` matrix `w` (column-major, leading dimension
/// `ldw`) until they are mutually orthogonal, and sets `v` (`cols x cols`, leading dimension
/// `ldv`) to the accumulated rotation: `W_in V = W_out`, `V` orthogonal. So
/// `W_in = U diag(sigma) V^T` with `sigma_j = |W_out e_j|` and `U e_j = W_out e_j / sigma_j`.
/// Columns whose squared norm is at most `tiny` are treated as zero and left alone.
pub(crate) fn orthogonalize(
    w: &mut [f64],
    rows: usize,
    cols: usize,
    ldw: usize,
    v: &mut [f64],
    ldv: usize,
    tiny: f64,
) {
    for j in 0..cols {
        let col = &mut v[j * ldv..j * ldv + cols];
        col.fill(0.0);
        col[j] = 1.0;
    }
    if cols < 2 {
        return;
    }
    let tol = f64::EPSILON * (rows.max(4) as f64);
    for _ in 0..MAX_SWEEPS {
        let mut rotated = false;
        for p in 0..cols - 1 {
            for q in p + 1..cols {
                let (wp, wq) = two_columns(w, ldw, rows, p, q);
                let (mut alpha, mut beta, mut gamma) = (0.0, 0.0, 0.0);
                for (a, b) in wp.iter().zip(wq.iter()) {
                    alpha += a * a;
                    beta += b * b;
                    gamma += a * b;
                }
                if alpha <= tiny || beta <= tiny || gamma.abs() <= tol * (alpha * beta).sqrt() {
                    continue;
                }
                rotated = true;
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                let c = 1.0 / (1.0 + t * t).sqrt();
                let s = c * t;
                rotate(wp, wq, c, s);
                let (vp, vq) = two_columns(v, ldv, cols, p, q);
                rotate(vp, vq, c, s);
            }
        }
        if !rotated {
            break;
        }
    }
}

/// After [`orthogonalize`] (with `ldw = rows`): writes `sigma_j = |W e_j|` into `sigma`, and into `coef` the factor
/// of the damped pseudo-inverse in the form `M^# = V diag(coef) W^T` (for `M = W V^T`):
/// `coef_j = 1 / (sigma_j^2 + lambda^2)`, 0 where `sigma_j <= cut`, with `lambda` from the
/// smallest `sigma_j` (see [`Damping`]). Returns the numerical rank (count of `sigma_j > cut`).
pub(crate) fn damped_coefficients(
    w: &[f64],
    rows: usize,
    cols: usize,
    damping: &Damping,
    cut: f64,
    sigma: &mut [f64],
    coef: &mut [f64],
) -> usize {
    let mut s_min = f64::INFINITY;
    for j in 0..cols {
        let s = w[j * rows..(j + 1) * rows]
            .iter()
            .map(|x| x * x)
            .sum::<f64>()
            .sqrt();
        sigma[j] = s;
        s_min = s_min.min(s);
    }
    let lambda2 = damping.lambda_squared(if s_min <= cut { 0.0 } else { s_min });
    let mut rank = 0;
    for j in 0..cols {
        let s = sigma[j];
        coef[j] = if s > cut {
            rank += 1;
            1.0 / (s * s + lambda2)
        } else {
            0.0
        };
    }
    rank
}

/// In-place Cholesky `G = L L^T` of the `k x k` symmetric `g` (column-major, ld k; only the
/// lower triangle is read and overwritten with L) after subtracting `shift` from its diagonal.
/// Returns false, leaving `g` partly overwritten, unless `G - shift I` is positive definite.
/// With `G = M M^T`, success at `shift = t^2` is exactly `sigma_min(M) > t`.
pub(crate) fn cholesky(g: &mut [f64], k: usize, shift: f64) -> bool {
    cholesky_of::<0>(g, k, shift)
}

/// [`cholesky`] with `K` = k when k is known at compile time (loops of constant length), 0 when
/// it is not.
pub(crate) fn cholesky_of<const K: usize>(g: &mut [f64], k: usize, shift: f64) -> bool {
    debug_assert!(K == 0 || K == k);
    let k = if K > 0 { K } else { k };
    let g = &mut g[..k * k];
    for j in 0..k {
        let mut d = g[j * k + j] - shift;
        for i in 0..j {
            d -= g[i * k + j] * g[i * k + j];
        }
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        g[j * k + j] = d;
        for r in j + 1..k {
            let mut s = g[j * k + r];
            for i in 0..j {
                s -= g[i * k + r] * g[i * k + j];
            }
            g[j * k + r] = s / d;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    fn check(m: DMatrix<f64>) {
        let (rows, cols) = m.shape();
        let mut w = m.clone();
        let mut v = DMatrix::zeros(cols, cols);
        orthogonalize(
            w.as_mut_slice(),
            rows,
            cols,
            rows,
            v.as_mut_slice(),
            cols,
            0.0,
        );
        // W = M V with V orthogonal and W's columns orthogonal.
        assert!((&m * &v - &w).norm() < 1e-13 * m.norm().max(1.0));
        assert!((v.transpose() * &v - DMatrix::identity(cols, cols)).norm() < 1e-13);
        let g = w.transpose() * &w;
        for p in 0..cols {
            for q in 0..cols {
                if p != q {
                    assert!(g[(p, q)].abs() < 1e-13 * m.norm_squared().max(1.0));
                }
            }
        }
        let mut ours: Vec<f64> = (0..cols).map(|j| w.column(j).norm()).collect();
        let mut reference: Vec<f64> = m
            .clone()
            .svd(false, false)
            .singular_values
            .iter()
            .copied()
            .collect();
        reference.resize(cols, 0.0);
        ours.sort_by(|a, b| b.total_cmp(a));
        reference.sort_by(|a, b| b.total_cmp(a));
        for (a, b) in ours.iter().zip(&reference) {
            assert!(
                (a - b).abs() < 1e-12 * reference[0].max(1.0),
                "{ours:?} vs {reference:?}"
            );
        }
    }

    #[test]
    fn singular_values_match_nalgebra_svd() {
        check(DMatrix::from_row_slice(
            3,
            3,
            &[2.0, -1.0, 0.5, 0.0, 3.0, 1.0, 0.0, 0.0, 0.1],
        ));
        // Full rank: the i j terms (`sin(a i + b j)` alone has rank 2).
        check(DMatrix::from_fn(7, 3, |i, j| {
            ((i * 3 + j + i * j) as f64 * 0.7).sin()
        }));
        check(DMatrix::from_fn(4, 6, |i, j| {
            ((i + 2 * j + i * j) as f64 * 1.3).cos()
        }));
        // Rank 2 of 3 and of 4.
        check(DMatrix::from_fn(7, 3, |i, j| {
            ((i * 3 + j) as f64 * 0.7).sin()
        }));
        check(DMatrix::from_fn(4, 6, |i, j| {
            ((i + 2 * j) as f64 * 1.3).cos()
        }));
        // Rank deficient: third column = first + second.
        check(DMatrix::from_fn(5, 3, |i, j| {
            if j < 2 {
                (i as f64 + 1.0).powi(j as i32 + 1)
            } else {
                (i as f64 + 1.0) + (i as f64 + 1.0).powi(2)
            }
        }));
        check(DMatrix::zeros(3, 2));
    }

    #[test]
    fn cholesky_succeeds_exactly_above_the_smallest_singular_value() {
        let m = DMatrix::from_row_slice(2, 3, &[1.0, 2.0, 0.5, -0.3, 0.4, 2.0]);
        let s_min = m.clone().svd(false, false).singular_values.min();
        let gram = &m * m.transpose();
        for (t, expect) in [(s_min * 0.999, true), (s_min * 1.001, false)] {
            let mut g = gram.clone();
            assert_eq!(cholesky(g.as_mut_slice(), 2, t * t), expect);
        }
        let mut g = gram.clone();
        assert!(cholesky(g.as_mut_slice(), 2, 0.0));
        let l = g.lower_triangle();
        assert!((&l * l.transpose() - gram).norm() < 1e-14);
    }

    #[test]
    fn damped_coefficients_cut_and_damp() {
        let w = [3.0, 0.0, 0.0, 0.01];
        let (mut s, mut c) = ([0.0; 2], [0.0; 2]);
        let d = Damping {
            sigma_threshold: 0.1,
            lambda_max: 0.1,
        };
        assert_eq!(damped_coefficients(&w, 2, 2, &d, 1e-9, &mut s, &mut c), 2);
        let l2 = 0.01 * (1.0 - 0.01);
        assert!((c[0] - 1.0 / (9.0 + l2)).abs() < 1e-15);
        assert!((c[1] - 1.0 / (1e-4 + l2)).abs() < 1e-9);
        assert_eq!(
            damped_coefficients(&w, 2, 2, &Damping::none(), 0.02, &mut s, &mut c),
            1
        );
        assert_eq!(c[1], 0.0);
    }
}
