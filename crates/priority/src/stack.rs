use crate::PriorityError;
use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut, DVector, DVectorView, DVectorViewMut};
use std::ops::Range;

/// An ordered stack of tasks `A_k x = b_k` (eq. 1), task 0 the highest priority. The rows of
/// all tasks are stored one after another in a column-major `max_rows x n` matrix, so
/// `A = [A_1; ...; A_l]` is a contiguous view. All storage is allocated by [`Stack::new`];
/// no operation allocates afterwards.
#[derive(Clone, Debug)]
pub struct Stack {
    n: usize,
    max_tasks: usize,
    a: DMatrix<f64>,
    b: DVector<f64>,
    /// `starts[k]..starts[k + 1]` are task k's rows; `starts.len() == len() + 1`.
    starts: Vec<usize>,
    a_spare: DMatrix<f64>,
    b_spare: DVector<f64>,
    starts_spare: Vec<usize>,
}

impl Stack {
    /// Room for `max_tasks` tasks of `max_rows` rows in total, on `n` joints.
    pub fn new(n: usize, max_rows: usize, max_tasks: usize) -> Stack {
        let mut starts = Vec::with_capacity(max_tasks + 1);
        starts.push(0);
        let mut starts_spare = Vec::with_capacity(max_tasks + 1);
        starts_spare.push(0);
        Stack {
            n,
            max_tasks,
            a: DMatrix::zeros(max_rows, n),
            b: DVector::zeros(max_rows),
            starts,
            a_spare: DMatrix::zeros(max_rows, n),
            b_spare: DVector::zeros(max_rows),
            starts_spare,
        }
    }

    /// Degrees of freedom (columns of every `A_k`).
    pub fn n(&self) -> usize {
        self.n
    }
    /// Number of tasks.
    pub fn len(&self) -> usize {
        self.starts.len() - 1
    }
    /// True without tasks.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Total number of rows `m = sum m_k`.
    pub fn rows(&self) -> usize {
        self.starts[self.len()]
    }
    /// Rows the stack has room for.
    pub fn max_rows(&self) -> usize {
        self.a.nrows()
    }
    /// Tasks the stack has room for.
    pub fn max_tasks(&self) -> usize {
        self.max_tasks
    }

    /// Removes every task (keeps the storage).
    pub fn clear(&mut self) {
        self.starts.truncate(1);
    }

    /// Rows of task `k` within `A`.
    pub fn task_rows(&self, k: usize) -> Range<usize> {
        self.starts[k]..self.starts[k + 1]
    }
    /// `A_k` (`m_k x n`).
    pub fn task_a(&self, k: usize) -> DMatrixView<'_, f64> {
        let r = self.task_rows(k);
        self.a.view((r.start, 0), (r.len(), self.n))
    }
    /// `b_k`.
    pub fn task_b(&self, k: usize) -> DVectorView<'_, f64> {
        let r = self.task_rows(k);
        self.b.rows(r.start, r.len())
    }
    /// `||A_k x - b_k||`, the residual of task `k` at `x` (of length n).
    pub fn task_residual(&self, k: usize, x: &[f64]) -> f64 {
        self.scaled_residual(k, x, 1.0)
    }
    /// `||A_k x - s b_k||`.
    #[inline]
    pub(crate) fn scaled_residual(&self, k: usize, x: &[f64], s: f64) -> f64 {
        let (a, b) = (self.task_a(k), self.task_b(k));
        let mut sum = 0.0;
        for r in 0..a.nrows() {
            let mut e = -s * b[r];
            for (c, xc) in x.iter().enumerate() {
                e += a[(r, c)] * xc;
            }
            sum += e * e;
        }
        sum.sqrt()
    }
    /// The augmented `A = [A_1; ...; A_l]` (`m x n`).
    pub fn a(&self) -> DMatrixView<'_, f64> {
        self.a.view((0, 0), (self.rows(), self.n))
    }
    /// The augmented `b`.
    pub fn b(&self) -> DVectorView<'_, f64> {
        self.b.rows(0, self.rows())
    }

    fn check_room(&self, m: usize) -> Result<(), PriorityError> {
        if self.n == 0 {
            return Err(PriorityError::ZeroDof);
        }
        if m == 0 {
            return Err(PriorityError::EmptyTask { task: self.len() });
        }
        if self.len() + 1 > self.max_tasks || self.rows() + m > self.max_rows() {
            return Err(PriorityError::CapacityExceeded {
                rows: self.rows() + m,
                max_rows: self.max_rows(),
                tasks: self.len() + 1,
                max_tasks: self.max_tasks,
            });
        }
        Ok(())
    }

    fn check_task(
        &self,
        task: usize,
        a: &DMatrixView<f64>,
        b: &[f64],
    ) -> Result<(), PriorityError> {
        if a.ncols() != self.n {
            return Err(PriorityError::WrongRowLength {
                task,
                row: 0,
                expected: self.n,
                found: a.ncols(),
            });
        }
        if a.nrows() != b.len() {
            return Err(PriorityError::TargetLength {
                task,
                rows: a.nrows(),
                b_len: b.len(),
            });
        }
        self.check_room(a.nrows()).map_err(|e| match e {
            PriorityError::EmptyTask { .. } => PriorityError::EmptyTask { task },
            e => e,
        })?;
        for row in 0..a.nrows() {
            for col in 0..a.ncols() {
                if !a[(row, col)].is_finite() {
                    return Err(PriorityError::NonFinite { task, row, col });
                }
            }
            if !b[row].is_finite() {
                return Err(PriorityError::NonFiniteTarget { task, row });
            }
        }
        Ok(())
    }

    /// Appends `A_k x = b_k` as the lowest-priority task.
    pub fn push(&mut self, a: DMatrixView<f64>, b: &[f64]) -> Result<(), PriorityError> {
        self.check_task(self.len(), &a, b)?;
        let (mut a_k, mut b_k) = self.push_rows(a.nrows())?;
        a_k.copy_from(&a);
        b_k.copy_from_slice(b);
        Ok(())
    }

    /// Appends a task of `m` rows, zeroed, and returns `(A_k, b_k)` to be filled in place.
    /// Its entries are checked for finiteness when the stack is solved.
    pub fn push_rows(
        &mut self,
        m: usize,
    ) -> Result<(DMatrixViewMut<'_, f64>, DVectorViewMut<'_, f64>), PriorityError> {
        self.check_room(m)?;
        let r0 = self.rows();
        self.starts.push(r0 + m);
        let (n, ld) = (self.n, self.max_rows());
        let data = self.a.as_mut_slice();
        for c in 0..n {
            data[c * ld + r0..c * ld + r0 + m].fill(0.0);
        }
        self.b.as_mut_slice()[r0..r0 + m].fill(0.0);
        Ok((self.a.view_mut((r0, 0), (m, n)), self.b.rows_mut(r0, m)))
    }

    /// Appends a task of `b.len()` rows from `a`, its rows one after another (row-major,
    /// `b.len() * n` entries). The entries are checked for finiteness when the stack is solved.
    pub fn push_row_major(&mut self, a: &[f64], b: &[f64]) -> Result<(), PriorityError> {
        let (n, m, task) = (self.n, b.len(), self.len());
        if a.len() != m * n {
            return Err(PriorityError::WrongRowLength {
                task,
                row: 0,
                expected: m * n,
                found: a.len(),
            });
        }
        self.check_room(m).map_err(|e| match e {
            PriorityError::EmptyTask { .. } => PriorityError::EmptyTask { task },
            e => e,
        })?;
        let (r0, ld) = (self.rows(), self.max_rows());
        self.starts.push(r0 + m);
        let data = self.a.as_mut_slice();
        for (r, row) in a.chunks_exact(n).enumerate() {
            for (c, &v) in row.iter().enumerate() {
                data[c * ld + r0 + r] = v;
            }
        }
        self.b.as_mut_slice()[r0..r0 + m].copy_from_slice(b);
        Ok(())
    }

    /// Substitutes the known value `x_j = value` into every task: `b -= A e_j value`, then
    /// column j of A is zeroed, so the solvers leave `x_j = 0` and spend the other joints on
    /// the tasks. Used to hold a joint at a limit; substituting twice for the same j is a no-op
    /// the second time (the column is already zero).
    pub fn fix_variable(&mut self, j: usize, value: f64) -> Result<(), PriorityError> {
        if j >= self.n {
            return Err(PriorityError::VariableIndex {
                index: j,
                n: self.n,
            });
        }
        let (m, ld) = (self.rows(), self.max_rows());
        let col = &mut self.a.as_mut_slice()[j * ld..j * ld + m];
        for (bi, aij) in self.b.as_mut_slice()[..m].iter_mut().zip(col.iter_mut()) {
            *bi -= *aij * value;
            *aij = 0.0;
        }
        Ok(())
    }

    /// Makes this stack a copy of `other` without allocating (same `n`, room for its rows and
    /// tasks; panics otherwise, a programming error).
    pub fn copy_from(&mut self, other: &Stack) {
        assert!(
            self.n == other.n && self.max_rows() >= other.rows() && self.max_tasks >= other.len(),
            "Stack::copy_from: the stacks differ in n or capacity"
        );
        let (m, ld, ldo) = (other.rows(), self.max_rows(), other.max_rows());
        let (dst, src) = (self.a.as_mut_slice(), other.a.as_slice());
        for c in 0..self.n {
            dst[c * ld..c * ld + m].copy_from_slice(&src[c * ldo..c * ldo + m]);
        }
        self.b.as_mut_slice()[..m].copy_from_slice(&other.b.as_slice()[..m]);
        self.starts.clear();
        self.starts.extend_from_slice(&other.starts);
    }

    /// Keeps the first `len` tasks (no-op if there are fewer).
    pub fn truncate(&mut self, len: usize) {
        self.starts.truncate(len + 1);
    }

    /// `b_k *= s`: task k's target scaled, its direction kept.
    pub fn scale_task(&mut self, k: usize, s: f64) {
        let r = self.task_rows(k);
        self.b.as_mut_slice()[r].iter_mut().for_each(|v| *v *= s);
    }

    /// `b -= A e_j value` without zeroing column j: the variable becomes `x_j - value`.
    pub fn shift_variable(&mut self, j: usize, value: f64) {
        let (m, ld) = (self.rows(), self.max_rows());
        let col = &self.a.as_slice()[j * ld..j * ld + m];
        for (bi, aij) in self.b.as_mut_slice()[..m].iter_mut().zip(col) {
            *bi -= aij * value;
        }
    }

    /// Task k becomes `0 x = 0`: it keeps its place and adds nothing.
    pub fn zero_task(&mut self, k: usize) {
        let (r, ld) = (self.task_rows(k), self.max_rows());
        let data = self.a.as_mut_slice();
        if r.len() == 1 {
            // One row: a store per column, not a call to fill a slice of one.
            for c in 0..self.n {
                data[c * ld + r.start] = 0.0;
            }
        } else {
            for c in 0..self.n {
                data[c * ld + r.start..c * ld + r.end].fill(0.0);
            }
        }
        self.b.as_mut_slice()[r].fill(0.0);
    }

    /// Reorders the tasks: new task `i` is old task `order[i]`.
    pub fn permute(&mut self, order: &[usize]) -> Result<(), PriorityError> {
        let len = self.len();
        let bad = PriorityError::BadPermutation;
        if order.len() != len {
            return Err(bad);
        }
        for (i, &o) in order.iter().enumerate() {
            if o >= len || order[..i].contains(&o) {
                return Err(bad);
            }
        }
        self.starts_spare.truncate(1);
        let mut r = 0;
        for &o in order {
            let src = self.task_rows(o);
            let m = src.len();
            for c in 0..self.n {
                for (i, s) in src.clone().enumerate() {
                    self.a_spare[(r + i, c)] = self.a[(s, c)];
                }
            }
            for (i, s) in src.enumerate() {
                self.b_spare[r + i] = self.b[s];
            }
            r += m;
            self.starts_spare.push(r);
        }
        std::mem::swap(&mut self.a, &mut self.a_spare);
        std::mem::swap(&mut self.b, &mut self.b_spare);
        std::mem::swap(&mut self.starts, &mut self.starts_spare);
        Ok(())
    }

    /// Inserts `A x = b` as task `k` (`k == len()` appends); tasks `k..` move down one place.
    pub fn insert(
        &mut self,
        k: usize,
        a: DMatrixView<f64>,
        b: &[f64],
    ) -> Result<(), PriorityError> {
        let len = self.len();
        if k > len {
            return Err(PriorityError::TaskIndex { index: k, len });
        }
        self.check_task(k, &a, b)?;
        let m = a.nrows();
        let (r0, rows, ld) = (self.starts[k], self.rows(), self.max_rows());
        let data = self.a.as_mut_slice();
        for c in 0..self.n {
            data[c * ld..(c + 1) * ld].copy_within(r0..rows, r0 + m);
        }
        self.b.as_mut_slice().copy_within(r0..rows, r0 + m);
        self.a.view_mut((r0, 0), (m, self.n)).copy_from(&a);
        self.b.as_mut_slice()[r0..r0 + m].copy_from_slice(b);
        self.starts.insert(k + 1, r0 + m);
        for s in &mut self.starts[k + 2..] {
            *s += m;
        }
        Ok(())
    }

    /// Removes task `k`; tasks `k + 1..` move up one place.
    pub fn remove(&mut self, k: usize) -> Result<(), PriorityError> {
        let len = self.len();
        if k >= len {
            return Err(PriorityError::TaskIndex { index: k, len });
        }
        let (r0, r1, rows, ld) = (
            self.starts[k],
            self.starts[k + 1],
            self.rows(),
            self.max_rows(),
        );
        let m = r1 - r0;
        let data = self.a.as_mut_slice();
        for c in 0..self.n {
            data[c * ld..(c + 1) * ld].copy_within(r1..rows, r0);
        }
        self.b.as_mut_slice().copy_within(r1..rows, r0);
        self.starts.remove(k + 1);
        for s in &mut self.starts[k + 1..] {
            *s -= m;
        }
        Ok(())
    }

    /// Column-major storage of `A` (leading dimension [`Stack::max_rows`]) and `b`.
    pub(crate) fn raw(&self) -> (&[f64], &[f64]) {
        (self.a.as_slice(), self.b.as_slice())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::dmatrix;

    fn three_tasks() -> Stack {
        let mut s = Stack::new(2, 6, 4);
        s.push(dmatrix![1.0, 2.0].as_view(), &[10.0]).unwrap();
        s.push(dmatrix![3.0, 4.0; 5.0, 6.0].as_view(), &[20.0, 21.0])
            .unwrap();
        s.push(dmatrix![7.0, 8.0].as_view(), &[30.0]).unwrap();
        s
    }

    #[test]
    fn task_residuals_are_the_norms_of_each_tasks_rows_of_a_x_minus_b() {
        let s = three_tasks();
        let x = [0.5, -1.25];
        // By hand: A_1 x - b_1 = [-12]; A_2 x - b_2 = [-23.5, -26]; A_3 x - b_3 = [-36.5].
        let expected = [12.0, (23.5_f64.powi(2) + 26.0_f64.powi(2)).sqrt(), 36.5];
        for (k, e) in expected.iter().enumerate() {
            assert!((s.task_residual(k, &x) - e).abs() < 1e-12, "task {k}");
        }
        // With the target scaled to zero: ||A_2 x|| = ||[-3.5, -5]||.
        assert!((s.scaled_residual(1, &x, 0.0) - 37.25_f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn permute_moves_rows_and_targets_together() {
        let mut s = three_tasks();
        s.permute(&[2, 0, 1]).unwrap();
        assert_eq!(s.task_a(0), dmatrix![7.0, 8.0]);
        assert_eq!(s.task_a(1), dmatrix![1.0, 2.0]);
        assert_eq!(s.task_a(2), dmatrix![3.0, 4.0; 5.0, 6.0]);
        assert_eq!(s.task_b(2).as_slice(), &[20.0, 21.0]);
        assert_eq!(s.task_rows(2), 2..4);
        assert!(s.permute(&[0, 0, 1]).is_err());
        assert!(s.permute(&[0, 1]).is_err());
        assert!(s.permute(&[0, 1, 3]).is_err());
    }

    #[test]
    fn insert_and_remove_shift_the_lower_tasks() {
        let mut s = three_tasks();
        s.insert(1, dmatrix![9.0, 9.5].as_view(), &[40.0]).unwrap();
        assert_eq!(s.len(), 4);
        assert_eq!(s.rows(), 5);
        assert_eq!(s.task_a(1), dmatrix![9.0, 9.5]);
        assert_eq!(s.task_a(2), dmatrix![3.0, 4.0; 5.0, 6.0]);
        assert_eq!(s.task_b(3).as_slice(), &[30.0]);
        s.remove(2).unwrap();
        assert_eq!(s.rows(), 3);
        assert_eq!(s.task_a(2), dmatrix![7.0, 8.0]);
        assert_eq!(s.task_b(1).as_slice(), &[40.0]);
        assert!(s.remove(3).is_err());
        assert!(s.insert(4, dmatrix![1.0, 1.0].as_view(), &[1.0]).is_err());
    }

    #[test]
    fn push_row_major_matches_push_of_the_same_matrix() {
        let mut by_view = Stack::new(2, 6, 4);
        by_view
            .push(dmatrix![3.0, 4.0; 5.0, 6.0].as_view(), &[20.0, 21.0])
            .unwrap();
        let mut by_rows = Stack::new(2, 6, 4);
        by_rows
            .push_row_major(&[3.0, 4.0, 5.0, 6.0], &[20.0, 21.0])
            .unwrap();
        assert_eq!(by_rows.task_a(0), by_view.task_a(0));
        assert_eq!(by_rows.b(), by_view.b());
        assert!(matches!(
            by_rows.push_row_major(&[1.0, 2.0, 3.0], &[1.0]),
            Err(PriorityError::WrongRowLength {
                task: 1,
                expected: 2,
                found: 3,
                ..
            })
        ));
        assert!(matches!(
            by_rows.push_row_major(&[], &[]),
            Err(PriorityError::EmptyTask { task: 1 })
        ));
        assert!(matches!(
            by_rows.push_row_major(&[0.0; 10], &[0.0; 5]),
            Err(PriorityError::CapacityExceeded { .. })
        ));
        assert!(matches!(
            Stack::new(0, 3, 3).push_row_major(&[], &[1.0]),
            Err(PriorityError::ZeroDof)
        ));
    }

    #[test]
    fn fix_variable_moves_the_known_joint_into_b() {
        let mut s = three_tasks();
        s.fix_variable(1, 0.5).unwrap();
        assert_eq!(s.a(), dmatrix![1.0, 0.0; 3.0, 0.0; 5.0, 0.0; 7.0, 0.0]);
        assert_eq!(s.b().as_slice(), &[9.0, 18.0, 18.0, 26.0]);
        s.fix_variable(1, 0.5).unwrap();
        assert_eq!(s.b().as_slice(), &[9.0, 18.0, 18.0, 26.0]);
        assert!(matches!(
            s.fix_variable(2, 1.0),
            Err(PriorityError::VariableIndex { index: 2, n: 2 })
        ));
    }

    #[test]
    fn capacity_and_shape_errors() {
        let mut s = three_tasks();
        assert!(matches!(
            s.push(dmatrix![1.0, 2.0, 3.0].as_view(), &[1.0]),
            Err(PriorityError::WrongRowLength {
                task: 3,
                expected: 2,
                found: 3,
                ..
            })
        ));
        assert!(matches!(
            s.push(dmatrix![f64::NAN, 2.0].as_view(), &[1.0]),
            Err(PriorityError::NonFinite {
                task: 3,
                row: 0,
                col: 0
            })
        ));
        assert!(matches!(
            s.push(dmatrix![1.0, 2.0].as_view(), &[f64::INFINITY]),
            Err(PriorityError::NonFiniteTarget { task: 3, row: 0 })
        ));
        assert!(matches!(
            s.push_rows(3),
            Err(PriorityError::CapacityExceeded { .. })
        ));
        s.push_rows(2).unwrap();
        assert!(matches!(
            s.push_rows(1),
            Err(PriorityError::CapacityExceeded { .. })
        ));
        assert!(matches!(
            Stack::new(0, 3, 3).push_rows(1),
            Err(PriorityError::ZeroDof)
        ));
        s.clear();
        assert!(s.is_empty());
        assert!(matches!(
            s.push_rows(0),
            Err(PriorityError::EmptyTask { task: 0 })
        ));
    }
}
