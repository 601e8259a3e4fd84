use crate::{Damping, PriorityError, Stack};
use nalgebra::{DMatrix, DMatrixView, DVector, DVectorView};

/// Which solution of the stack to compute.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolverKind {
    /// Task Priority Matrix (§1.3): `x = A^# F b`, eq. (2).
    Tpm,
    /// Siciliano–Slotine recursive null-space projection (§1.2).
    SicilianoSlotine,
    /// The unprioritized `x = A^# b` (§1.3), with the damping applied to `A` as one block.
    Pinv,
}

crate::vocabulary!(SolverKind, "solver", [
    SolverKind::Tpm => "tpm",
    SolverKind::SicilianoSlotine => "ss",
    SolverKind::Pinv => "pinv",
]);
#[cfg(feature = "serde")]
crate::vocabulary_serde!(SolverKind);

/// How a task relates to the tasks above it, from the numerical rank of its pivot block
/// `R_kk` (TPM, Pinv) or of its projection `A_k P_{k-1}` (Siciliano–Slotine).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TaskState {
    /// Full rank `m_k`: the task can be met whatever the higher tasks ask.
    Independent,
    /// Rank between 1 and `m_k - 1`: partly dependent on higher tasks (or on its own rows).
    Partial,
    /// Rank 0: every row is a combination of higher tasks' rows.
    Dependent,
}

impl TaskState {
    fn from_rank(rank: usize, m_k: usize) -> Self {
        match rank {
            0 => TaskState::Dependent,
            r if r >= m_k => TaskState::Independent,
            _ => TaskState::Partial,
        }
    }
}

/// The result of [`Solver::solve`]: the solution and its introspection, stored in the solver.
#[derive(Clone, Debug)]
pub struct Solution {
    pub(crate) kind: SolverKind,
    pub(crate) m: usize,
    pub(crate) x: DVector<f64>,
    pub(crate) residuals: Vec<f64>,
    pub(crate) has_f: bool,
    pub(crate) f: DMatrix<f64>,
    pub(crate) states: Vec<TaskState>,
    pub(crate) ranks: Vec<usize>,
    pub(crate) sigma: Vec<f64>,
    pub(crate) sigma_known: Vec<bool>,
    pub(crate) starts: Vec<usize>,
}

impl Solution {
    /// The solver that produced this solution.
    pub fn kind(&self) -> SolverKind {
        self.kind
    }
    /// The joint-space solution `x` (length n).
    pub fn x(&self) -> DVectorView<'_, f64> {
        self.x.rows(0, self.x.len())
    }
    /// `||A_k x - b_k||` for every task, in stack order; empty when the solver was built
    /// [`Solver::with_residuals`]`(false)`.
    pub fn residuals(&self) -> &[f64] {
        &self.residuals
    }
    /// The `m x m` task priority matrix F (eq. 2); `None` unless the solver was [`SolverKind::Tpm`].
    pub fn f(&self) -> Option<DMatrixView<'_, f64>> {
        self.has_f.then(|| self.f.view((0, 0), (self.m, self.m)))
    }
    /// Each task's [`TaskState`], in stack order.
    pub fn states(&self) -> &[TaskState] {
        &self.states
    }
    /// Numerical rank of each task's pivot block (TPM, Pinv) or projected task (SS).
    pub fn ranks(&self) -> &[usize] {
        &self.ranks
    }
    /// Singular values of task k's pivot block `R_kk` (TPM, Pinv) or of `A_k P_{k-1}` (SS), in
    /// no particular order; the states come from these and the rank tolerance. `None` where
    /// the solver did not compute them: a nonsingular pivot inverted by triangular solves (with
    /// damping on, shown above `sigma_threshold` by a Cholesky test), a damped inverse formed by
    /// the normal equations, or a rest task at the bottom solved in closed form (its pivot's
    /// singular values are 1, rank times, and 0).
    pub fn singular_values(&self, k: usize) -> Option<&[f64]> {
        let known = *self.sigma_known.get(k)?;
        known.then(|| &self.sigma[self.starts[k]..self.starts[k + 1]])
    }
    /// Task k's dependency coefficients: the `m_k x (rows above k)` block of F left of its
    /// diagonal block (§1.3); `None` unless the solver was TPM (or k is out of range).
    pub fn dependency(&self, k: usize) -> Option<DMatrixView<'_, f64>> {
        let (s, e) = (*self.starts.get(k)?, *self.starts.get(k + 1)?);
        self.has_f.then(|| self.f.view((s, 0), (e - s, s)))
    }
}

/// Preallocated storage of the three algorithms (column-major, leading dimensions as noted).
#[derive(Clone, Debug)]
pub(crate) struct Workspace {
    /// Leading dimension of the m x m buffers (the solver's `max_rows`).
    pub mr: usize,
    /// TPM: `Q` (n x m, ld n), initially `A^T`. Pinv: `A^T V`.
    pub q: Vec<f64>,
    /// TPM: R, then the Gauss–Jordan iterate (m x m, ld max_rows).
    pub g: Vec<f64>,
    /// TPM: `E^T b`, where E is the product of the Gauss–Jordan row operations.
    pub w: Vec<f64>,
    /// Jacobi input/output: a pivot block (ld m_k) or `P A_k^T` (n x m_k, ld n).
    pub blk: Vec<f64>,
    /// Jacobi rotations (ld m_k).
    pub v: Vec<f64>,
    /// TPM: damped pseudo-inverse of the current pivot block (m_k x m_k, ld m_k).
    pub pk: Vec<f64>,
    /// TPM, kept for [`Solver::resolve`]: each task's `G_ik` (i < k) as it stood before step
    /// k (ld max_rows), and its pivot: `R_kk` (ld max_rows) where `triangular[s_k]`, else
    /// `P_k` (ld m_k) from offset `s_k max_rows`.
    pub above: Vec<f64>,
    pub pivots: Vec<f64>,
    pub triangular: Vec<bool>,
    pub coef: Vec<f64>,
    /// TPM: the current pivot R_kk, dense (m_k x m_k, ld m_k).
    pub rkk: Vec<f64>,
    /// A task's Gram matrix and its Cholesky factor (m_k x m_k, ld m_k).
    pub gram: Vec<f64>,
    pub chol: Vec<f64>,
    /// SS: the projector `P_k` (n x n, ld n).
    pub p: Vec<f64>,
    pub t1: Vec<f64>,
    pub t2: Vec<f64>,
    pub dependent: Vec<bool>,
    /// TPM: the start row of the last solve's rest task when it took the closed form
    /// (`crate::tpm` module docs), which variables that task holds, and its damping factor
    /// `1 / (1 + lambda^2)` (0 where the task has rank 0).
    pub rest: Option<usize>,
    pub rest_free: Vec<bool>,
    pub rest_c: f64,
    /// TPM: `g` holds the elimination's G (else R: [`Solver::with_deferred_elimination`]).
    pub eliminated: bool,
}

/// A workspace for solving stacks on `n` joints with up to `max_rows` rows in `max_tasks`
/// tasks. After [`Solver::new`], [`Solver::solve`] allocates nothing.
#[derive(Clone, Debug)]
pub struct Solver {
    n: usize,
    max_rows: usize,
    max_tasks: usize,
    rank_rtol: f64,
    residuals: bool,
    f_on: bool,
    x_on: bool,
    /// A TPM solve whose F is not formed yet ([`Solver::with_f`]).
    f_pending: bool,
    /// [`Solver::with_deferred_elimination`].
    deferred: bool,
    pub(crate) ws: Workspace,
    pub(crate) sol: Solution,
}

/// Default relative rank tolerance: a QR diagonal or singular value at most
/// `1e-10 * max_i ||row_i(A)||` counts as zero.
pub const RANK_RTOL: f64 = 1e-10;

/// [`PriorityError::NonFiniteSolution`] at the first entry of `x` that is not finite.
pub(crate) fn finite_solution(x: &[f64]) -> Result<(), PriorityError> {
    match x.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(PriorityError::NonFiniteSolution { index }),
    }
}

impl Solver {
    /// A solver for stacks on `n` variables with up to `max_rows` rows in `max_tasks` tasks;
    /// every buffer is allocated here.
    pub fn new(n: usize, max_rows: usize, max_tasks: usize) -> Solver {
        let mr = max_rows.max(1);
        let big = n.max(mr);
        let ws = Workspace {
            mr,
            q: vec![0.0; n * mr],
            g: vec![0.0; mr * mr],
            w: vec![0.0; mr],
            blk: vec![0.0; big * mr],
            v: vec![0.0; mr * mr],
            pk: vec![0.0; mr * mr],
            above: vec![0.0; mr * mr],
            pivots: vec![0.0; mr * mr],
            triangular: vec![false; mr],
            coef: vec![0.0; mr],
            rkk: vec![0.0; mr * mr],
            gram: vec![0.0; mr * mr],
            chol: vec![0.0; mr * mr],
            p: vec![0.0; n * n],
            t1: vec![0.0; big],
            t2: vec![0.0; big],
            dependent: vec![false; mr],
            rest: None,
            rest_free: vec![false; n],
            rest_c: 0.0,
            eliminated: false,
        };
        let sol = Solution {
            kind: SolverKind::Tpm,
            m: 0,
            x: DVector::zeros(n),
            residuals: Vec::with_capacity(max_tasks),
            has_f: false,
            f: DMatrix::zeros(mr, mr),
            states: Vec::with_capacity(max_tasks),
            ranks: Vec::with_capacity(max_tasks),
            sigma: vec![0.0; mr],
            sigma_known: Vec::with_capacity(max_tasks),
            starts: Vec::with_capacity(max_tasks + 1),
        };
        Solver {
            n,
            max_rows,
            max_tasks,
            rank_rtol: RANK_RTOL,
            residuals: true,
            f_on: true,
            x_on: true,
            f_pending: false,
            deferred: false,
            ws,
            sol,
        }
    }

    /// Sets the relative rank tolerance (default [`RANK_RTOL`]).
    pub fn with_rank_tolerance(mut self, rtol: f64) -> Solver {
        self.rank_rtol = rtol;
        self
    }

    /// Whether [`Solver::solve`] computes [`Solution::residuals`] (default true). A caller that
    /// changes x after the solve (a controller that saturates or scales the command) computes
    /// its own and can skip this pass.
    pub fn with_residuals(mut self, on: bool) -> Solver {
        self.residuals = on;
        self
    }

    /// Whether [`Solver::solve`] forms F (default true). A caller that solves many stacks and
    /// reports the F of few skips the m x m copy and asks for it with [`Solver::finish_f`].
    pub(crate) fn with_f(mut self, on: bool) -> Solver {
        self.f_on = on;
        self
    }

    /// Whether a [`SolverKind::Tpm`] solve computes x (default true). A caller that only keeps
    /// the factorization, for [`Solver::resolve`] with targets of its own, skips `x = Q E^T b`;
    /// [`Solution::x`] is then NaN.
    pub(crate) fn with_x(mut self, on: bool) -> Solver {
        self.x_on = on;
        self
    }

    /// Whether a [`SolverKind::Tpm`] solve leaves its Gauss–Jordan elimination, which only F
    /// needs, to [`Solver::finish_f`] (default false): for a solver whose F is rarely asked for
    /// ([`Solver::with_f`]`(false)`). x and [`Solver::resolve`] are then by forward substitution
    /// on R, the same up to rounding; F, once formed, the same bit for bit.
    pub(crate) fn with_deferred_elimination(mut self, on: bool) -> Solver {
        self.deferred = on;
        self
    }

    /// Forms the F of the last solve if [`Solver::with_f`]`(false)` skipped it (TPM only).
    pub(crate) fn finish_f(&mut self) {
        if std::mem::take(&mut self.f_pending) {
            crate::tpm::fill_f(&mut self.ws, &mut self.sol);
            self.sol.has_f = true;
        }
    }

    /// The last solution.
    pub fn solution(&self) -> &Solution {
        &self.sol
    }

    /// Solves the stack with the chosen algorithm and damping. Errors on an empty stack, n = 0,
    /// a non-finite entry, a stack larger than the solver, or invalid damping.
    pub fn solve(
        &mut self,
        kind: SolverKind,
        stack: &Stack,
        damping: &Damping,
    ) -> Result<&Solution, PriorityError> {
        let scale = self.check(stack, damping)?;
        let cut = self.rank_rtol * scale;
        let l = stack.len();
        let sol = &mut self.sol;
        sol.kind = kind;
        sol.m = stack.rows();
        sol.starts.clear();
        sol.starts.extend((0..l).map(|k| stack.task_rows(k).start));
        sol.starts.push(stack.rows());
        sol.states.clear();
        sol.ranks.clear();
        sol.sigma_known.clear();
        match kind {
            SolverKind::Tpm => crate::tpm::solve(
                stack,
                damping,
                cut,
                &mut self.ws,
                sol,
                self.x_on,
                true,
                self.deferred,
            ),
            SolverKind::SicilianoSlotine => {
                crate::ss::solve(stack, damping, cut, &mut self.ws, sol)
            }
            SolverKind::Pinv => {
                // Its own x and F from the generic factorization (it overwrites Q).
                crate::tpm::solve(stack, damping, cut, &mut self.ws, sol, true, false, false);
                crate::ss::solve_pinv(stack, damping, cut, &mut self.ws, sol);
            }
        }
        let tpm = kind == SolverKind::Tpm;
        if (!tpm || self.x_on)
            && let Err(e) = finite_solution(sol.x.as_slice())
        {
            // Nothing of this solve stands, not even an F of the last one.
            sol.has_f = false;
            self.f_pending = false;
            return Err(e);
        }
        if tpm && self.f_on {
            crate::tpm::fill_f(&mut self.ws, sol);
        }
        sol.has_f = tpm && self.f_on;
        self.f_pending = tpm && !self.f_on;
        if self.residuals {
            residuals(stack, sol, &mut self.ws.t1);
        } else {
            sol.residuals.clear();
        }
        Ok(&self.sol)
    }

    /// After a [`SolverKind::Tpm`] solve of a stack, the x of the same factorization for the
    /// stack's first `tasks` tasks with targets `b` (an entry per row of those tasks): the
    /// solution of those tasks alone, with the rank decisions of the whole stack. Only x
    /// changes in [`Solver::solution`].
    pub(crate) fn resolve(&mut self, b: &[f64], tasks: usize) -> &[f64] {
        debug_assert!(self.sol.kind == SolverKind::Tpm && tasks < self.sol.starts.len());
        let rows = self.sol.starts[tasks];
        let x = self.sol.x.as_mut_slice();
        crate::tpm::resolve(&mut self.ws, &self.sol.starts, self.n, b, rows, x);
        x
    }

    /// Validates the stack and returns the largest row norm of A.
    fn check(&mut self, stack: &Stack, damping: &Damping) -> Result<f64, PriorityError> {
        if stack.n() == 0 || self.n == 0 {
            return Err(PriorityError::ZeroDof);
        }
        if stack.is_empty() {
            return Err(PriorityError::EmptyStack);
        }
        if stack.n() != self.n {
            return Err(PriorityError::DofMismatch {
                stack: stack.n(),
                solver: self.n,
            });
        }
        if stack.rows() > self.max_rows || stack.len() > self.max_tasks {
            return Err(PriorityError::CapacityExceeded {
                rows: stack.rows(),
                max_rows: self.max_rows,
                tasks: stack.len(),
                max_tasks: self.max_tasks,
            });
        }
        if !damping.is_valid() {
            return Err(PriorityError::BadDamping {
                sigma_threshold: damping.sigma_threshold,
                lambda_max: damping.lambda_max,
            });
        }
        let (a, b) = stack.raw();
        let ld = stack.max_rows();
        let m = stack.rows();
        let locate = |i: usize| {
            let k = (0..stack.len())
                .find(|&k| stack.task_rows(k).contains(&i))
                .unwrap_or(0);
            (k, i - stack.task_rows(k).start)
        };
        if let Some(i) = b[..m].iter().position(|v| !v.is_finite()) {
            let (task, row) = locate(i);
            return Err(PriorityError::NonFiniteTarget { task, row });
        }
        // Squared row norms, column by column; a non-finite entry makes its row's sum NaN/inf.
        // (The first column's squares are its sums from zero: 0 + v^2 = v^2.)
        let norms = &mut self.ws.t2[..m];
        for (s, v) in norms.iter_mut().zip(&a[..m]) {
            *s = v * v;
        }
        for c in 1..self.n {
            for (s, v) in norms.iter_mut().zip(&a[c * ld..c * ld + m]) {
                *s += v * v;
            }
        }
        let mut scale2: f64 = 0.0;
        for (i, &s) in norms.iter().enumerate() {
            if !s.is_finite() {
                let (task, row) = locate(i);
                return Err(match (0..self.n).find(|&c| !a[c * ld + i].is_finite()) {
                    Some(col) => PriorityError::NonFinite { task, row, col },
                    None => PriorityError::TooLarge { task, row },
                });
            }
            scale2 = scale2.max(s);
        }
        Ok(scale2.sqrt())
    }
}

/// `||A_k x - b_k||` per task, with `e = A x - b` accumulated column by column in `e`.
fn residuals(stack: &Stack, sol: &mut Solution, e: &mut [f64]) {
    let (a, b) = stack.raw();
    let ld = stack.max_rows();
    let m = stack.rows();
    let e = &mut e[..m];
    for (ei, bi) in e.iter_mut().zip(&b[..m]) {
        *ei = -bi;
    }
    for (c, &xc) in sol.x.iter().enumerate() {
        for (ei, ai) in e.iter_mut().zip(&a[c * ld..c * ld + m]) {
            *ei += ai * xc;
        }
    }
    sol.residuals.clear();
    for k in 0..stack.len() {
        let sum: f64 = e[stack.task_rows(k)].iter().map(|v| v * v).sum();
        sol.residuals.push(sum.sqrt());
    }
}

pub(crate) fn push_state(sol: &mut Solution, rank: usize, m_k: usize, sigma_known: bool) {
    sol.sigma_known.push(sigma_known);
    sol.ranks.push(rank);
    sol.states.push(TaskState::from_rank(rank, m_k));
}
