//! The orthogonal projection onto a task's row space: `P v = A^+ A v`, the least-norm vector
//! with the task rate of `v` (`A P v = A v`). A controller uses it to split a change of the
//! command into the part its top task needs and the rest, without a priority solve.

use crate::{PriorityError, RANK_RTOL};

/// A workspace for projections onto the row space of up to `max_rows` rows on `n` variables;
/// [`RowProjection::project`] allocates nothing.
#[derive(Clone, Debug)]
pub struct RowProjection {
    n: usize,
    max_rows: usize,
    /// An orthonormal basis of the row space, one row of n each.
    basis: Vec<f64>,
}

impl RowProjection {
    /// Room for `max_rows` rows on `n` variables.
    pub fn new(n: usize, max_rows: usize) -> Self {
        Self {
            n,
            max_rows,
            basis: vec![0.0; n * max_rows],
        }
    }

    /// `out = A^+ A v` for `A` given by its rows (`rows.len() = m n`, row-major, `m <= max_rows`).
    ///
    /// Gram–Schmidt on the rows, each orthogonalized twice ("twice is enough"); a row whose
    /// remainder is at most [`RANK_RTOL`] times the largest row norm depends on the rows before
    /// it and adds nothing, so a rank-deficient `A` gives the projection onto its rank. The
    /// result is a projection: `||P v|| <= ||v||` however ill-conditioned `A` is.
    pub fn project(
        &mut self,
        rows: &[f64],
        v: &[f64],
        out: &mut [f64],
    ) -> Result<(), PriorityError> {
        let n = self.n;
        if v.len() != n || out.len() != n || !rows.len().is_multiple_of(n.max(1)) {
            return Err(PriorityError::DofMismatch {
                stack: v.len(),
                solver: n,
            });
        }
        let m = rows.len() / n.max(1);
        if m > self.max_rows {
            return Err(PriorityError::CapacityExceeded {
                rows: m,
                max_rows: self.max_rows,
                tasks: 1,
                max_tasks: 1,
            });
        }
        match n {
            6 => project::<6>(&mut self.basis, rows, v, out),
            7 => project::<7>(&mut self.basis, rows, v, out),
            _ => project::<0>(&mut self.basis, rows, v, out),
        }
        Ok(())
    }
}

/// [`RowProjection::project`] with `N = n` known at compile time, or `N = 0` (any n): the same
/// arithmetic.
fn project<const N: usize>(basis: &mut [f64], rows: &[f64], v: &[f64], out: &mut [f64]) {
    let n = if N > 0 { N } else { v.len() };
    let largest = rows
        .chunks_exact(n)
        .map(|r| dot(r, r))
        .fold(0.0_f64, f64::max);
    let cut2 = RANK_RTOL * RANK_RTOL * largest;
    let mut k = 0;
    for row in rows.chunks_exact(n) {
        let (done, rest) = basis.split_at_mut(k * n);
        let q = &mut rest[..n];
        q.copy_from_slice(row);
        for _pass in 0..2 {
            for qj in done.chunks_exact(n) {
                let c = dot(&qj[..n], &q[..n]);
                q[..n]
                    .iter_mut()
                    .zip(&qj[..n])
                    .for_each(|(a, b)| *a -= c * b);
            }
        }
        let norm2 = dot(&q[..n], &q[..n]);
        if norm2 > cut2 && norm2 > 0.0 {
            let inv = 1.0 / norm2.sqrt();
            q[..n].iter_mut().for_each(|a| *a *= inv);
            k += 1;
        }
    }
    out.fill(0.0);
    for q in basis[..k * n].chunks_exact(n) {
        let c = dot(&q[..n], &v[..n]);
        out[..n]
            .iter_mut()
            .zip(&q[..n])
            .for_each(|(o, b)| *o += c * b);
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// Against the SVD pseudo-inverse, `A^+ A v`, on full-rank, rank-deficient (a row that is a
    /// combination of others, a repeated row, a zero row) and wide-or-tall matrices.
    #[test]
    fn the_projection_equals_the_svd_pseudo_inverse_route() {
        let n = 7;
        // The i j term gives rows of full rank (of sin(a i + b j) alone, any three are dependent).
        let entry = |i: usize, j: usize| ((i * 31 + j * 17 + i * j * 5) as f64 * 0.37).sin();
        let cases: Vec<Vec<Vec<f64>>> = vec![
            (0..3)
                .map(|i| (0..n).map(|j| entry(i, j)).collect())
                .collect(),
            (0..6)
                .map(|i| (0..n).map(|j| entry(i, j)).collect())
                .collect(),
            (0..9)
                .map(|i| (0..n).map(|j| entry(i, j)).collect())
                .collect(),
            vec![
                (0..n).map(|j| entry(0, j)).collect(),
                (0..n).map(|j| entry(1, j)).collect(),
                (0..n)
                    .map(|j| 2.0 * entry(0, j) - 0.5 * entry(1, j))
                    .collect(),
            ],
            vec![
                (0..n).map(|j| entry(4, j)).collect(),
                (0..n).map(|j| entry(4, j)).collect(),
                vec![0.0; n],
            ],
        ];
        let v: Vec<f64> = (0..n).map(|j| (j as f64 * 1.3).cos()).collect();
        let mut proj = RowProjection::new(n, 9);
        let mut out = vec![0.0; n];
        // Full rank (3, 6, and 7 of 9 rows), a combination of two rows, a repeated and a zero row.
        let mut ranks = [3, 6, 7, 2, 1].into_iter();
        for rows in cases {
            let m = rows.len();
            let flat: Vec<f64> = rows.concat();
            proj.project(&flat, &v, &mut out).unwrap();
            let a = DMatrix::from_row_slice(m, n, &flat);
            let rank = a.rank(1e-9);
            assert_eq!(rank, ranks.next().unwrap(), "m = {m}");
            let expected =
                a.clone().pseudo_inverse(1e-9).unwrap() * &a * DVector::from_column_slice(&v);
            for (o, e) in out.iter().zip(expected.iter()) {
                assert!((o - e).abs() < 1e-12, "m = {m}: {out:?} against {expected}");
            }
            // The same task rate.
            let (av, ap) = (
                &a * DVector::from_column_slice(&v),
                &a * DVector::from_column_slice(&out),
            );
            assert!((av - ap).norm() < 1e-12, "m = {m}");
        }
    }

    #[test]
    fn too_many_rows_or_the_wrong_length_is_an_error() {
        let mut proj = RowProjection::new(2, 1);
        let mut out = [0.0; 2];
        assert!(
            proj.project(&[1.0, 0.0, 0.0, 1.0], &[1.0, 1.0], &mut out)
                .is_err()
        );
        assert!(proj.project(&[1.0, 0.0], &[1.0], &mut out[..1]).is_err());
        proj.project(&[1.0, 0.0], &[3.0, 4.0], &mut out).unwrap();
        assert_eq!(out, [3.0, 0.0]);
    }
}
