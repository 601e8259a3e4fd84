//! Hard joint bounds inside the prioritized solve, after Flacco, De Luca and Khatib's
//! Saturation in the Null Space (SNS; ICRA 2012, IEEE T-RO 2015).
//!
//! Given a box `lo_j <= x_j <= hi_j` for every variable, the stack is solved task by task in
//! priority order. At level k the tasks `1..=k` are solved together (by the chosen
//! [`SolverKind`], so the higher tasks keep their claim on the free variables) with
//! - every variable saturated so far substituted at its bound ([`Stack::fix_variable`]),
//! - every higher task's target scaled by its factor `s_i`.
//!
//! If the solution leaves the box, it is split as `x(s) = x_a + s x_b` (`x_a` with `b_k = 0`,
//! so `A_k x(s) = s b_k`: the direction of the task is kept; [`SnsSolver::solve_from`] scales
//! from another base than rest), the largest `s in [0, 1]`
//! inside the box is noted (the task scaling factor, with the saturation set that gave it),
//! and the most critical variable (the first to reach its bound as `s` grows) is saturated at
//! that bound; then the level is solved again. The level ends when the solution is inside the
//! box (`s_k = 1`), or when a saturation would change a higher task's residual or break the
//! direction of task k (the task lost rank among the free variables): then the best scaled
//! solution noted is taken; if there is none (not even `s = 0` fits), task k is dropped
//! (`s_k = 0`: it adds nothing) and the solution of the higher tasks is kept, which was inside
//! the box. A stack whose unbounded solution already lies in the box is solved once.
//!
//! Every accepted solution lies in the box, so the result does; the higher tasks keep their
//! (scaled) targets. Everything is allocated by [`SnsSolver::new`].

use crate::{Damping, PriorityError, Solution, Solver, SolverKind, Stack};

/// A saturation is refused when it raises a higher task's residual `||A_i x - s_i b_i||`, or
/// breaks task k's direction, by more than `RESIDUAL_ATOL + rtol ||b_i||` (default
/// `RESIDUAL_RTOL`, [`SnsSolver::with_tolerance`]: damping changes a little when a column
/// leaves a pivot block).
pub const RESIDUAL_RTOL: f64 = 1e-6;
/// The absolute part of the saturation tolerance.
pub const RESIDUAL_ATOL: f64 = 1e-9;

/// A variable reaching a bound: its index, the s (or excess) at which, and the bound.
type Hit = (usize, f64, f64);

/// The result of [`SnsSolver::solve`].
#[derive(Clone, Debug)]
pub struct SnsSolution {
    x: Vec<f64>,
    unbounded: Vec<f64>,
    scales: Vec<f64>,
    saturated: Vec<bool>,
    solves: usize,
    warm_levels: usize,
}

impl SnsSolution {
    /// The bounded solution (inside the box).
    pub fn x(&self) -> &[f64] {
        &self.x
    }
    /// The unbounded solution (the solver's, before any saturation).
    pub fn unbounded(&self) -> &[f64] {
        &self.unbounded
    }
    /// Each task's scaling factor in `[0, 1]`, stack order: 1 where the task was met, 0 where
    /// it was dropped.
    pub fn scales(&self) -> &[f64] {
        &self.scales
    }
    /// Per variable: held at a bound of its box.
    pub fn saturated(&self) -> &[bool] {
        &self.saturated
    }
    /// Factorizations (priority solves) this call took: 1 when the box was not reached; a level
    /// answered from the unbounded solve's factorization ([`SolverKind::Tpm`]) takes none.
    pub fn solves(&self) -> usize {
        self.solves
    }
    /// Levels this call answered from the last solve's saturations
    /// ([`SnsSolver::with_warm_start`]); 0 with the warm start off.
    pub fn warm_levels(&self) -> usize {
        self.warm_levels
    }
    /// Whether any task was scaled below 1.
    pub fn scaled(&self) -> bool {
        self.scales.iter().any(|&s| s < 1.0)
    }
}

/// A workspace for box-bounded solves of stacks up to `max_rows` rows in `max_tasks` tasks on
/// `n` variables.
#[derive(Clone, Debug)]
pub struct SnsSolver {
    work: Stack,
    sol: SnsSolution,
    fixed: Vec<Option<f64>>,
    level_fixed: Vec<Option<f64>>,
    saved_fixed: Vec<Option<f64>>,
    best_fixed: Vec<Option<f64>>,
    x_full: Vec<f64>,
    x_a: Vec<f64>,
    best_x: Vec<f64>,
    /// Accepted solution of the levels so far.
    x_accepted: Vec<f64>,
    /// Residuals of the accepted levels, `||A_i x - s_i b_i||`.
    reference: Vec<f64>,
    dropped: Vec<bool>,
    /// The stack of the change from `from`, its box, and `from`.
    shifted: Option<Stack>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    from: Vec<f64>,
    /// The rest task's target ([`SnsSolver::set_rest`]) and the stack with it appended.
    rest: Vec<f64>,
    rest_on: bool,
    /// Whether [`SnsSolver::solve_from`]'s levels end with `x = 0` when there is no rest task
    /// ([`SnsSolver::with_rest_to_zero`]).
    rest_to_zero: bool,
    full: Option<Stack>,
    rtol: f64,
    /// Whether a solve ends with the factorization of its final stack ([`SnsSolver::with_f`]).
    f_on: bool,
    /// The levels run on the stack of the unbounded solve ([`SnsSolution::unbounded`]).
    known_full: bool,
    /// The priority solvers, indexed by [`Which`]: the unbounded solve's, whose factorization
    /// with TPM also gives every level's solve that has nothing saturated or dropped
    /// ([`Solver::resolve`]; shifting the variables by `from` changes only the targets); the
    /// reachability tests' (nothing saturated); and [`SAT_SLOTS`] for the levels' solves with
    /// the saturations of `fixed`, the least recently used one refactorized when the
    /// saturations or drops are new, so that a level that comes back to an earlier set (the
    /// best scale's, after a refused saturation; the next level's start) finds it kept.
    held: Vec<Held>,
    /// Whose solution [`SnsSolver::last_solve`] is.
    last: Which,
    /// Counts factorizations and reuses, for the least recently used saturation slot.
    clock: u64,
    /// A level's targets for `fast`, and the solution of [`SnsSolver::solve_first`].
    rhs: Vec<f64>,
    xs: Vec<f64>,
    /// The saturated variables of a `targets` call: column offset in A and value.
    fixed_list: Vec<(usize, f64)>,
    /// The warm start ([`SnsSolver::with_warm_start`]): on or off, the levels' stack layout of
    /// the last solve that ran the levels (kind, rows per task; empty: nothing remembered),
    /// per variable the level that saturated it and whether at its upper bound, and the same
    /// for the solve running.
    warm_on: bool,
    warm_kind: SolverKind,
    warm_layout: Vec<usize>,
    warm_sat: Vec<Option<(usize, bool)>>,
    warm_next: Vec<Option<(usize, bool)>>,
}

impl SnsSolver {
    /// Room for stacks of up to `max_rows` rows in `max_tasks` tasks on `n` variables.
    pub fn new(n: usize, max_rows: usize, max_tasks: usize) -> Self {
        Self {
            work: Stack::new(n, max_rows + n, max_tasks + 1),
            sol: SnsSolution {
                x: vec![0.0; n],
                unbounded: vec![0.0; n],
                scales: Vec::with_capacity(max_tasks + 1),
                saturated: vec![false; n],
                solves: 0,
                warm_levels: 0,
            },
            fixed: vec![None; n],
            level_fixed: vec![None; n],
            saved_fixed: vec![None; n],
            best_fixed: vec![None; n],
            x_full: vec![0.0; n],
            x_a: vec![0.0; n],
            best_x: vec![0.0; n],
            x_accepted: vec![0.0; n],
            reference: vec![0.0; max_tasks + 1],
            dropped: vec![false; max_tasks + 1],
            shifted: Some(Stack::new(n, max_rows + n, max_tasks + 1)),
            lo: vec![0.0; n],
            hi: vec![0.0; n],
            from: vec![0.0; n],
            rest: vec![0.0; n],
            rest_on: false,
            rest_to_zero: true,
            full: Some(Stack::new(n, max_rows + n, max_tasks + 1)),
            rtol: RESIDUAL_RTOL,
            f_on: true,
            known_full: false,
            held: (0..SAT + SAT_SLOTS)
                .map(|i| Held::new(n, max_rows, max_tasks, i == FAST))
                .collect(),
            last: FAST,
            clock: 0,
            rhs: vec![0.0; max_rows + n],
            xs: vec![0.0; n],
            fixed_list: vec![(0, 0.0); n],
            warm_on: false,
            warm_kind: SolverKind::Tpm,
            warm_layout: Vec::with_capacity(max_tasks + 2),
            warm_sat: vec![None; n],
            warm_next: vec![None; n],
        }
    }

    /// A task `x = rest` below every task of the stack (`None`: none, and in
    /// [`SnsSolver::solve_from`]'s levels `x = 0`, so that the tasks' null space comes to
    /// rest, unless [`SnsSolver::with_rest_to_zero`] turned that off). A joint-centering rate `-k (q - q_centre)` keeps the null space's motion away
    /// from the joint limits.
    pub fn set_rest(&mut self, rest: Option<&[f64]>) {
        self.rest_on = rest.is_some();
        if let Some(r) = rest {
            self.rest.copy_from_slice(r);
        }
    }

    /// The relative residual tolerance of a saturation (default [`RESIDUAL_RTOL`]).
    pub fn with_tolerance(mut self, rtol: f64) -> Self {
        self.rtol = rtol;
        self
    }

    /// Whether [`SnsSolver::solve_from`] ends its levels with the task `x = 0` when no rest
    /// task is set (default `true`). With `false` the levels' smallest change of `from` leaves
    /// what the tasks leave free at `from` (a caller whose `from` is already drawn towards the
    /// unbounded solution), and the solve saves that last, `n`-row level.
    pub fn with_rest_to_zero(mut self, on: bool) -> Self {
        self.rest_to_zero = on;
        self
    }

    /// Whether a solve ends with F and the task states of its final stack
    /// ([`SnsSolver::last_solve`]; default `true`). Off, it stops at the command: for a caller
    /// that only needs x, the final saturations' factorization (when no held one matches them)
    /// and F are not computed, and [`SnsSolver::last_solve`] is the unbounded solve's.
    pub fn with_f(mut self, on: bool) -> Self {
        self.f_on = on;
        self
    }

    /// Whether a level's saturations start from those the same level ended with in the last
    /// solve that ran the levels (default `false`: every output as without it). On, level k's
    /// first saturation (the critical variable of the unsaturated level, as without it) also
    /// fixes the variables that level k saturated last time and that this level's solution
    /// puts beyond the same bound, at their new bounds; the level is taken only if it then ends
    /// inside the box (`s_k = 1`, the loop's tests of the higher tasks' residuals and of task
    /// k's direction passed), otherwise it runs again from its start without them. Where the
    /// level ends with the saturations the greedy loop would have reached, the command is the
    /// same bit for bit (a factorization depends on the set, not on the order it was found
    /// in), in fewer factorizations. Where it ends with others, the command is in the box and
    /// meets task k, but the lower tasks may keep less: a joint held that the greedy loop would
    /// have left free. The memory is dropped when the levels' stack layout (tasks and rows per
    /// task, with the appended rest task) or the solver kind changes, and by
    /// [`SnsSolver::forget_warm_start`] (a caller that reorders tasks of the same rows).
    /// Figures in docs/benchmarks.md ("The ninth session").
    pub fn with_warm_start(mut self, on: bool) -> Self {
        self.warm_on = on;
        self
    }

    /// Drops the warm start's memory ([`SnsSolver::with_warm_start`]): for a caller whose stack
    /// changed its tasks' order without changing its layout.
    pub fn forget_warm_start(&mut self) {
        self.warm_layout.clear();
        self.warm_sat.fill(None);
    }

    /// Keeps `slots` saturation sets factorized (default [`SAT_SLOTS`], at least 1).
    #[cfg(test)]
    fn with_saturation_slots(mut self, slots: usize) -> Self {
        let template = self.held[SAT].clone();
        self.held.truncate(SAT);
        self.held.resize(SAT + slots.max(1), template);
        self
    }

    /// The last result.
    pub fn solution(&self) -> &SnsSolution {
        &self.sol
    }

    /// The priority solver's last solution: that of the full stack as finally modified
    /// (saturated variables substituted, scaled targets, dropped tasks zeroed), whose F and
    /// task states describe the command. Its x is NaN unless it is the unbounded solve's (with
    /// TPM the levels keep factorizations and replay them): the command is
    /// [`SnsSolution::x`].
    pub fn last_solve(&self) -> &Solution {
        self.held[self.last].solver.solution()
    }

    /// Solves `stack` with every `x_j` in `[lo[j], hi[j]]` (`lo <= hi`, possibly infinite); a
    /// task that does not fit is scaled from rest, `s b_k`.
    pub fn solve(
        &mut self,
        kind: SolverKind,
        stack: &Stack,
        damping: &Damping,
        lo: &[f64],
        hi: &[f64],
    ) -> Result<&SnsSolution, PriorityError> {
        self.solve_from(kind, stack, damping, lo, hi, None)
    }

    /// As [`SnsSolver::solve`], but where the unbounded solution leaves the box the levels
    /// solve for the change `dx = x - from`: `A dx = b - A from` in `[lo - from, hi - from]`.
    /// A task that does not fit is then scaled from what `from` gives it, its target
    /// `A_k from + s (b_k - A_k from)` (the direction of the change kept), and each level's
    /// minimum-norm solution is the smallest change of `from`. With `from` the previous
    /// command and a box that bounds the change of the command (acceleration and jerk limits),
    /// `s = 0` is "keep the task's rate", which such a box allows, where `s b_k` would ask the
    /// rate to drop to zero at once.
    pub fn solve_from(
        &mut self,
        kind: SolverKind,
        stack: &Stack,
        damping: &Damping,
        lo: &[f64],
        hi: &[f64],
        from: Option<&[f64]>,
    ) -> Result<&SnsSolution, PriorityError> {
        let n = stack.n();
        if lo.len() != n
            || hi.len() != n
            || self.fixed.len() != n
            || from.is_some_and(|f| f.len() != n)
        {
            return Err(PriorityError::DofMismatch {
                stack: n,
                solver: self.fixed.len(),
            });
        }
        if let Some(j) = (0..n).find(|&j| lo[j].is_nan() || hi[j].is_nan() || lo[j] > hi[j]) {
            return Err(PriorityError::BadBox {
                index: j,
                lo: lo[j],
                hi: hi[j],
            });
        }
        let l = stack.len();
        self.sol.scales.clear();
        self.sol.scales.resize(l, 1.0);
        self.sol.saturated.fill(false);
        self.sol.solves = 1;
        self.sol.warm_levels = 0;
        self.fixed.fill(None);
        self.dropped[..l].fill(false);

        let mut full = self.full.take().expect("put back after every solve");
        let result = self.solve_full(kind, stack, &mut full, damping, lo, hi, from);
        self.full = Some(full);
        result?;
        crate::solver::finite_solution(&self.sol.x)?;
        // F only for the solve that describes the command.
        if self.f_on {
            self.held[self.last].solver.finish_f();
        }
        Ok(&self.sol)
    }

    /// [`SnsSolver::solve_from`] on `stack`, with the rest task appended in `full`.
    #[allow(clippy::too_many_arguments)]
    fn solve_full(
        &mut self,
        kind: SolverKind,
        stack: &Stack,
        full: &mut Stack,
        damping: &Damping,
        lo: &[f64],
        hi: &[f64],
        from: Option<&[f64]>,
    ) -> Result<(), PriorityError> {
        let (n, l) = (stack.n(), stack.len());
        let stack = if self.rest_on {
            full.copy_from(stack);
            let (mut a, mut b) = full.push_rows(n)?;
            for j in 0..n {
                a[(j, j)] = 1.0;
                b[j] = self.rest[j];
            }
            self.sol.scales.push(1.0);
            self.dropped[l] = false;
            &*full
        } else {
            stack
        };
        // Fast path: the unbounded solution.
        let fast = &mut self.held[FAST];
        fast.len = if kind == SolverKind::Tpm {
            stack.len()
        } else {
            0
        };
        let x = fast.solver.solve(kind, stack, damping)?.x();
        self.last = FAST;
        self.sol.x.copy_from_slice(x.as_slice());
        self.sol.unbounded.copy_from_slice(x.as_slice());
        if inside(&self.sol.x, lo, hi) {
            self.sol.scales.truncate(l);
            return Ok(());
        }

        // The change from `from`: A dx = b - A from, lo - from <= dx <= hi - from.
        let mut shifted = self.shifted.take().expect("put back after every solve");
        shifted.copy_from(stack);
        for j in 0..n {
            let f = from.map_or(0.0, |f| f[j]);
            self.from[j] = f;
            self.lo[j] = lo[j] - f;
            self.hi[j] = hi[j] - f;
            if f != 0.0 {
                shifted.shift_variable(j, f);
            }
        }
        // Lowest priority: x = 0, i.e. dx = -from, so that what the tasks leave free (their
        // null space) comes to rest as fast as the box allows instead of keeping `from`'s
        // motion; without a box, [tasks; x = 0] is the tasks' minimum-norm solution.
        if from.is_some() && !self.rest_on && self.rest_to_zero {
            let (mut a, mut b) = shifted.push_rows(n)?;
            for j in 0..n {
                a[(j, j)] = 1.0;
                b[j] = -self.from[j];
            }
            self.sol.scales.push(1.0);
            self.dropped[l] = false;
        }
        let (lo_d, hi_d) = (std::mem::take(&mut self.lo), std::mem::take(&mut self.hi));
        // Unshifted, the levels' stack is the one solved above, and its solution is known.
        self.known_full = from.is_none();
        let result = self.levels(kind, &shifted, damping, &lo_d, &hi_d);
        (self.lo, self.hi, self.shifted) = (lo_d, hi_d, Some(shifted));
        result?;
        for j in 0..n {
            self.sol.x[j] = (self.from[j] + self.x_accepted[j]).clamp(lo[j], hi[j]);
            self.sol.saturated[j] = self.fixed[j].is_some();
        }
        self.sol.scales.truncate(l);
        Ok(())
    }

    /// Every level on `stack` in the box `[lo, hi]` (which holds 0 unless a bound forbids
    /// rest), then the accepted stack solved once more for F and the task states.
    fn levels(
        &mut self,
        kind: SolverKind,
        stack: &Stack,
        damping: &Damping,
        lo: &[f64],
        hi: &[f64],
    ) -> Result<(), PriorityError> {
        let (n, l) = (stack.n(), stack.len());
        // Before the first level: the point of the box nearest rest.
        for j in 0..n {
            self.x_accepted[j] = 0.0_f64.clamp(lo[j], hi[j]);
        }
        for held in &mut self.held[FREE..] {
            held.len = 0;
        }
        let warm = self.warm_on && self.same_layout(kind, stack);
        if self.warm_on {
            if !warm {
                self.warm_sat.fill(None);
            }
            self.warm_next.fill(None);
        }
        for k in 0..l {
            self.level(kind, stack, damping, lo, hi, k, warm)?;
        }
        if self.warm_on {
            self.warm_kind = kind;
            self.warm_layout.clear();
            self.warm_layout
                .extend((0..l).map(|i| stack.task_rows(i).len()));
            std::mem::swap(&mut self.warm_sat, &mut self.warm_next);
        }
        if !self.f_on {
            self.last = FAST;
            return Ok(());
        }
        // F and the task states do not depend on the targets: a factorization of the final
        // saturations and drops is the final solve.
        self.last = match self.holding(l, true) {
            Some(which) => which,
            None => self.factorize(kind, stack, damping, SAT, l, None)?,
        };
        Ok(())
    }

    /// With x_full out of the box at level k's first saturation: fixes the variables the last
    /// solve's level k saturated that x_full puts beyond the same bound (free ones, finite
    /// bounds, `but` excepted: the loop's own choice); whether any was.
    fn warm_fix(&mut self, k: usize, lo: &[f64], hi: &[f64], but: usize) -> bool {
        let mut any = false;
        for (j, w) in self.warm_sat.iter().enumerate() {
            if let Some((level, upper)) = *w {
                let (bound, out) = if upper {
                    (hi[j], self.x_full[j] > hi[j])
                } else {
                    (lo[j], self.x_full[j] < lo[j])
                };
                if level == k && j != but && out && self.fixed[j].is_none() && bound.is_finite() {
                    self.fixed[j] = Some(bound);
                    any = true;
                }
            }
        }
        any
    }

    /// Notes the variables level k saturated (and at which side) for the next solve.
    fn note_warm(&mut self, k: usize, hi: &[f64]) {
        let now = self.fixed.iter().zip(&self.level_fixed);
        for ((next, (f, before)), h) in self.warm_next.iter_mut().zip(now).zip(hi) {
            if let (Some(v), None) = (f, before) {
                *next = Some((k, v == h));
            }
        }
    }

    /// Whether `stack` has the layout (tasks and rows per task) of the last solve's levels,
    /// with the same solver kind.
    fn same_layout(&self, kind: SolverKind, stack: &Stack) -> bool {
        kind == self.warm_kind
            && self.warm_layout.len() == stack.len()
            && (0..stack.len()).all(|i| stack.task_rows(i).len() == self.warm_layout[i])
    }

    /// Level k of the SNS: see the module documentation. With `warm` (the warm start on and
    /// the same layout as the last solve's levels), the level's first saturation also takes the
    /// variables the last solve's level k saturated that are out at the same side
    /// ([`SnsSolver::warm_fix`]); if any was taken and the level does not end inside the box
    /// (`s_k = 1`), it is run again from its start without them.
    #[allow(clippy::too_many_arguments)]
    fn level(
        &mut self,
        kind: SolverKind,
        stack: &Stack,
        damping: &Damping,
        lo: &[f64],
        hi: &[f64],
        k: usize,
        mut warm: bool,
    ) -> Result<(), PriorityError> {
        let n = stack.n();
        self.level_fixed.copy_from_slice(&self.fixed);
        let rtol = self.rtol;
        let tol = |stack: &Stack, i: usize| RESIDUAL_ATOL + rtol * stack.task_b(i).norm();
        let mut reachable: Option<f64> = None;
        'pass: loop {
            let mut best_scale = -1.0;
            // What task k can reach under the higher tasks without saturations: a saturation
            // that leaves it short of this (rank lost among the free variables) ends the level.
            // Solved only when task k misses its own target (it cannot do better than zero). With
            // nothing saturated yet it is x_full itself, and with every higher task met as well,
            // at the last level x_full is the unbounded solution (already outside the box).
            let free = self.fixed.iter().all(Option::is_none);
            let unbounded = free
                && self.known_full
                && k + 1 == stack.len()
                && (0..k).all(|i| !self.dropped[i] && self.sol.scales[i] == 1.0);
            let mut first = true;
            // Whether the remembered saturations were taken (at the first saturation).
            let (mut warm_first, mut warmed) = (warm, false);
            loop {
                // x_full: tasks 0..=k at their targets.
                if std::mem::take(&mut first) && unbounded {
                    self.x_full.copy_from_slice(&self.sol.unbounded);
                } else {
                    self.solve_first(kind, stack, damping, k + 1, None, false)?;
                    for j in 0..n {
                        self.x_full[j] = self.fixed[j].unwrap_or(self.xs[j]);
                    }
                }
                let rk = stack.scaled_residual(k, &self.x_full, 1.0);
                if free && reachable.is_none() {
                    reachable = Some(rk);
                }
                let tol_k = tol(stack, k);
                let short = rk > tol_k
                    && rk
                        > tol_k
                            + match reachable {
                                Some(r) => r,
                                None => {
                                    let r = self.reachable(kind, stack, damping, k)?;
                                    *reachable.insert(r)
                                }
                            };
                let broken = short
                    || (0..k).any(|i| {
                        !self.dropped[i]
                            && stack.scaled_residual(i, &self.x_full, self.sol.scales[i])
                                > self.reference[i] + tol(stack, i)
                    });
                if broken {
                    break;
                }
                if inside(&self.x_full, lo, hi) {
                    self.sol.scales[k] = 1.0;
                    self.x_accepted.copy_from_slice(&self.x_full);
                    self.reference[k] = rk;
                    if warmed {
                        self.sol.warm_levels += 1;
                    }
                    break 'pass;
                }
                // x_a: task k held at zero; x(s) = x_a + s (x_full - x_a).
                self.solve_first(kind, stack, damping, k + 1, Some(k), false)?;
                for j in 0..n {
                    self.x_a[j] = self.fixed[j].unwrap_or(self.xs[j]);
                }
                let (s_min, s_max, critical, worst) = self.scan(lo, hi);
                if s_min <= s_max && s_max > best_scale {
                    best_scale = s_max;
                    self.best_fixed.copy_from_slice(&self.fixed);
                    for j in 0..n {
                        self.best_x[j] = self.x_a[j] + s_max * (self.x_full[j] - self.x_a[j]);
                    }
                }
                let choice = if s_min <= s_max { critical } else { None }.or(worst);
                match choice {
                    Some((j, _, bound)) => {
                        self.fixed[j] = Some(bound);
                        if std::mem::take(&mut warm_first) {
                            warmed = self.warm_fix(k, lo, hi, j);
                        }
                    }
                    None => break,
                }
            }
            if warmed {
                self.fixed.copy_from_slice(&self.level_fixed);
                warm = false;
                continue;
            }
            self.settle(stack, k, best_scale);
            break;
        }
        if self.warm_on {
            self.note_warm(k, hi);
        }
        Ok(())
    }

    /// Level k ended outside the box: the best scaled solution noted (`best_scale >= 0`), or
    /// task k dropped with the level's start kept.
    fn settle(&mut self, stack: &Stack, k: usize, best_scale: f64) {
        if best_scale >= 0.0 {
            self.sol.scales[k] = best_scale;
            self.fixed.copy_from_slice(&self.best_fixed);
            self.x_accepted.copy_from_slice(&self.best_x);
            let x = std::mem::take(&mut self.best_x);
            self.reference[k] = stack.scaled_residual(k, &x, best_scale);
            self.best_x = x;
        } else {
            self.sol.scales[k] = 0.0;
            self.dropped[k] = true;
            self.fixed.copy_from_slice(&self.level_fixed);
        }
    }

    /// Along `x(s) = x_a + s (x_full - x_a)`, over the free variables: the range `[s_min,
    /// s_max]` of s inside the box, the critical variable (the first to reach its bound as s
    /// grows, with that s and the bound) and the one furthest out at `s = 1` (with its excess
    /// and bound).
    fn scan(&self, lo: &[f64], hi: &[f64]) -> (f64, f64, Option<Hit>, Option<Hit>) {
        let (mut s_min, mut s_max) = (0.0_f64, 1.0_f64);
        let mut critical: Option<Hit> = None;
        let mut worst: Option<Hit> = None;
        for j in (0..self.fixed.len()).filter(|&j| self.fixed[j].is_none()) {
            let (a, d) = (self.x_a[j], self.x_full[j] - self.x_a[j]);
            let excess = (self.x_full[j] - hi[j]).max(lo[j] - self.x_full[j]);
            if excess > 0.0 && worst.is_none_or(|w| excess > w.1) {
                let bound = if self.x_full[j] > hi[j] { hi[j] } else { lo[j] };
                worst = Some((j, excess, bound));
            }
            if d == 0.0 {
                if a < lo[j] || a > hi[j] {
                    s_min = f64::INFINITY;
                }
                continue;
            }
            let (to_lo, to_hi) = ((lo[j] - a) / d, (hi[j] - a) / d);
            let (enter, leave, bound) = if d > 0.0 {
                (to_lo, to_hi, hi[j])
            } else {
                (to_hi, to_lo, lo[j])
            };
            s_min = s_min.max(enter);
            if leave < 1.0 && critical.is_none_or(|c| leave < c.1) {
                critical = Some((j, leave, bound));
            }
            s_max = s_max.min(leave);
        }
        (s_min, s_max, critical, worst)
    }

    /// Task k's residual under the higher tasks (accepted scales and drops) with no variable
    /// saturated.
    fn reachable(
        &mut self,
        kind: SolverKind,
        stack: &Stack,
        damping: &Damping,
        k: usize,
    ) -> Result<f64, PriorityError> {
        self.solve_first(kind, stack, damping, k + 1, None, true)?;
        self.x_a.copy_from_slice(&self.xs);
        Ok(stack.scaled_residual(k, &self.x_a, 1.0))
    }

    /// `xs` = the solution of [`SnsSolver::build`]'s stack of the first `len` tasks (with no
    /// variable saturated if `unsaturated`). With TPM from a factorization of (at least) those
    /// tasks with the same saturations and drops and the level's targets ([`Solver::resolve`]: the
    /// Gram–Schmidt and the elimination of a stack's first tasks do not depend on the later
    /// ones; scales and substituted values change only the targets): the unbounded solve's
    /// while nothing is saturated or dropped, else `sat`'s (or `free`'s, unsaturated),
    /// factorized on the whole stack when they change, so that the later levels reuse it.
    /// Otherwise solved.
    fn solve_first(
        &mut self,
        kind: SolverKind,
        stack: &Stack,
        damping: &Damping,
        len: usize,
        zero: Option<usize>,
        unsaturated: bool,
    ) -> Result<(), PriorityError> {
        if unsaturated {
            self.saved_fixed.copy_from_slice(&self.fixed);
            self.fixed.fill(None);
        }
        let result = self.solve_first_as_fixed(kind, stack, damping, len, zero, unsaturated);
        if unsaturated {
            self.fixed.copy_from_slice(&self.saved_fixed);
        }
        result
    }

    /// [`SnsSolver::solve_first`] with the saturations of `fixed`.
    fn solve_first_as_fixed(
        &mut self,
        kind: SolverKind,
        stack: &Stack,
        damping: &Damping,
        len: usize,
        zero: Option<usize>,
        unsaturated: bool,
    ) -> Result<(), PriorityError> {
        // Siciliano–Slotine has no factorization to replay.
        if kind != SolverKind::Tpm {
            let which = self.factorize(kind, stack, damping, SAT, len, zero)?;
            let x = self.held[which].solver.solution().x();
            self.xs.copy_from_slice(x.as_slice());
            return Ok(());
        }
        let which = match self.holding(len, false) {
            Some(which) => which,
            None => {
                let slot = if unsaturated { FREE } else { SAT };
                self.factorize(kind, stack, damping, slot, stack.len(), None)?
            }
        };
        let rows = self.targets(stack, len, zero);
        let x = self.held[which].solver.resolve(&self.rhs[..rows], len);
        self.xs.copy_from_slice(x);
        Ok(())
    }

    /// A solver that holds the factorization of (at least) the first `len` tasks with the
    /// saturations of `fixed` and the drops of `dropped`, noted as used for
    /// [`SnsSolver::factorize`]'s choice of a saturation slot.
    fn holding(&mut self, len: usize, exactly: bool) -> Option<Which> {
        let which = (0..self.held.len())
            .find(|&w| self.held[w].holds(len, &self.fixed, &self.dropped, exactly))?;
        self.clock += 1;
        self.held[which].used = self.clock;
        Some(which)
    }

    /// `which` solves [`SnsSolver::build`]'s stack (its factorization: the first `len` tasks
    /// with the saturations of `fixed` and the drops).
    fn factorize(
        &mut self,
        kind: SolverKind,
        stack: &Stack,
        damping: &Damping,
        slot: Which,
        len: usize,
        zero: Option<usize>,
    ) -> Result<Which, PriorityError> {
        // Siciliano–Slotine's solves are not replayed: one saturation slot is enough.
        let which = if slot == SAT && kind == SolverKind::Tpm {
            (SAT..self.held.len())
                .min_by_key(|&w| self.held[w].used)
                .unwrap_or(SAT)
        } else {
            slot
        };
        self.build(stack, len, zero);
        self.clock += 1;
        let held = &mut self.held[which];
        held.solver.solve(kind, &self.work, damping)?;
        held.note(len, &self.fixed, &self.dropped);
        held.used = self.clock;
        self.sol.solves += 1;
        Ok(which)
    }

    /// `rhs` = the targets of [`SnsSolver::build`]'s stack of the first `len` tasks (the same
    /// arithmetic in the same order); returns their rows.
    fn targets(&mut self, stack: &Stack, len: usize, zero: Option<usize>) -> usize {
        let rows = stack.task_rows(len - 1).end;
        let (a, b) = stack.raw();
        let ld = stack.max_rows();
        let rhs = &mut self.rhs[..rows];
        rhs.copy_from_slice(&b[..rows]);
        for i in 0..len {
            let r = stack.task_rows(i);
            if self.dropped[i] {
                rhs[r].fill(0.0);
            } else if Some(i) == zero {
                rhs[r].iter_mut().for_each(|v| *v *= 0.0);
            } else if i < self.sol.scales.len() && self.sol.scales[i] != 1.0 {
                let s = self.sol.scales[i];
                rhs[r].iter_mut().for_each(|v| *v *= s);
            }
        }
        // Each row's subtractions in the order of `build`'s `fix_variable` calls (j ascending).
        let mut count = 0;
        for (j, f) in self.fixed.iter().enumerate() {
            if let Some(v) = *f {
                self.fixed_list[count] = (j * ld, v);
                count += 1;
            }
        }
        if count > 0 {
            let fixed = &self.fixed_list[..count];
            for i in (0..len).filter(|&i| !self.dropped[i]) {
                for r in stack.task_rows(i) {
                    let mut bi = rhs[r];
                    for &(col, v) in fixed {
                        bi -= a[col + r] * v;
                    }
                    rhs[r] = bi;
                }
            }
        }
        rows
    }

    /// `work` = the first `len` tasks of `stack` with the accepted scales, dropped tasks
    /// zeroed, the saturated variables substituted, and task `zero` (if any) given `b = 0`.
    fn build(&mut self, stack: &Stack, len: usize, zero: Option<usize>) {
        self.work.copy_from(stack);
        self.work.truncate(len);
        for i in 0..len {
            if self.dropped[i] {
                self.work.zero_task(i);
            } else if Some(i) == zero {
                self.work.scale_task(i, 0.0);
            } else if i < self.sol.scales.len() && self.sol.scales[i] != 1.0 {
                self.work.scale_task(i, self.sol.scales[i]);
            }
        }
        for (j, f) in self.fixed.iter().enumerate() {
            if let Some(v) = f {
                // j < n by construction.
                let _ = self.work.fix_variable(j, *v);
            }
        }
    }
}

/// One of [`SnsSolver`]'s priority solvers: an index of its `held`.
type Which = usize;
/// The unbounded solve's.
const FAST: Which = 0;
/// The reachability tests' (nothing saturated).
const FREE: Which = 1;
/// The first of the levels' saturation slots.
const SAT: Which = 2;
/// How many saturation sets a bounded solve keeps factorized: a level's refused saturation
/// and the next level's start come back to the set before, rarely to one older.
const SAT_SLOTS: usize = 3;

/// A priority solver and what its factorization is of: the first `len` tasks of the levels'
/// stack (0: none), with the variables of `fixed` substituted and the tasks of `dropped`
/// zeroed.
#[derive(Clone, Debug)]
struct Held {
    solver: Solver,
    len: usize,
    fixed: Vec<bool>,
    dropped: Vec<bool>,
    /// [`SnsSolver`]'s clock when last factorized or reused.
    used: u64,
}

impl Held {
    /// `with_x`: whether its solves compute x (the unbounded solve's do; the levels' TPM
    /// factorizations are only replayed with their own targets).
    fn new(n: usize, max_rows: usize, max_tasks: usize, with_x: bool) -> Self {
        Self {
            // The levels' factorizations seldom give the final F: their elimination waits
            // for it.
            solver: Solver::new(n, max_rows + n, max_tasks + 1)
                .with_residuals(false)
                .with_f(false)
                .with_x(with_x)
                .with_deferred_elimination(!with_x),
            len: 0,
            fixed: vec![false; n],
            dropped: vec![false; max_tasks + 1],
            used: 0,
        }
    }

    /// Whether this factorization gives the first `len` tasks with `fixed` and `dropped`. With
    /// `exactly` false, a one-row task of rank 0 here counts as dropped too: its row is dependent,
    /// so its Gram–Schmidt column and its pivot are zero, as a zeroed row's are, and every
    /// other task's blocks and x are the same.
    fn holds(&self, len: usize, fixed: &[Option<f64>], dropped: &[bool], exactly: bool) -> bool {
        let sol = self.solver.solution();
        self.len >= len
            && self.fixed.iter().zip(fixed).all(|(&h, f)| h == f.is_some())
            && (0..len).all(|i| {
                self.dropped[i] == dropped[i]
                    || (!exactly
                        && dropped[i]
                        && sol.starts[i + 1] - sol.starts[i] == 1
                        && sol.ranks[i] == 0)
            })
    }

    fn note(&mut self, len: usize, fixed: &[Option<f64>], dropped: &[bool]) {
        self.len = len;
        for (h, f) in self.fixed.iter_mut().zip(fixed) {
            *h = f.is_some();
        }
        self.dropped[..len].copy_from_slice(&dropped[..len]);
    }
}

fn inside(x: &[f64], lo: &[f64], hi: &[f64]) -> bool {
    x.iter()
        .zip(lo.iter().zip(hi))
        .all(|(v, (l, h))| *v >= *l && *v <= *h)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, dmatrix};

    const INF: f64 = f64::INFINITY;

    fn solve(stack: &Stack, lo: &[f64], hi: &[f64]) -> SnsSolution {
        let mut s = SnsSolver::new(stack.n(), stack.max_rows(), stack.max_tasks());
        s.solve(SolverKind::Tpm, stack, &Damping::none(), lo, hi)
            .unwrap()
            .clone()
    }

    #[test]
    fn an_unbounded_solution_inside_the_box_is_solved_once() {
        let mut st = Stack::new(3, 3, 2);
        st.push(dmatrix![1.0, 1.0, 0.0].as_view(), &[1.0]).unwrap();
        let r = solve(&st, &[-1.0; 3], &[1.0; 3]);
        assert_eq!(r.solves(), 1);
        for (v, e) in r.x().iter().zip([0.5, 0.5, 0.0]) {
            assert!((v - e).abs() < 1e-15);
        }
        assert_eq!(r.scales(), &[1.0]);
    }

    #[test]
    fn a_saturated_joint_is_compensated_by_the_others() {
        // x0 + x1 + x2 = 3 with x0 <= 0.5: min-norm is (1, 1, 1); SNS saturates x0 and
        // gives the others 1.25 each.
        let mut st = Stack::new(3, 3, 2);
        st.push(dmatrix![1.0, 1.0, 1.0].as_view(), &[3.0]).unwrap();
        let r = solve(&st, &[-INF; 3], &[0.5, INF, INF]);
        assert_eq!(r.saturated(), &[true, false, false]);
        assert_eq!(r.scales(), &[1.0]);
        for (v, e) in r.x().iter().zip([0.5, 1.25, 1.25]) {
            assert!((v - e).abs() < 1e-12, "{:?}", r.x());
        }
    }

    /// Task 0 fits; task 1's minimum-norm solution leaves the box, which one saturation
    /// mends. Level 0 and task 1's x_a come from the unbounded solve's factorization, the last
    /// level starts from the unbounded solution, the lazy reachability test needs no solve
    /// (task 1 meets its target), and the accepted last level is the final solve: two solves
    /// (the unbounded one and the saturated level 1), where each step used to take one (8).
    #[test]
    fn a_lowest_task_mended_by_one_saturation_takes_two_solves() {
        let mut st = Stack::new(3, 3, 2);
        st.push(dmatrix![1.0, 0.0, 0.0].as_view(), &[0.5]).unwrap();
        st.push(dmatrix![0.0, 1.0, 1.0].as_view(), &[3.0]).unwrap();
        let r = solve(&st, &[-INF; 3], &[INF, 1.0, 2.5]);
        for (v, e) in r.x().iter().zip([0.5, 1.0, 2.0]) {
            assert!((v - e).abs() < 1e-12, "{:?}", r.x());
        }
        assert_eq!(r.saturated(), &[false, true, false]);
        assert_eq!(r.scales(), &[1.0, 1.0]);
        assert_eq!(r.solves(), 2);
        // Siciliano–Slotine has no factorization to reuse: the same answer in four.
        let mut ss = SnsSolver::new(3, 3, 2);
        let r = ss
            .solve(
                SolverKind::SicilianoSlotine,
                &st,
                &Damping::none(),
                &[-INF; 3],
                &[INF, 1.0, 2.5],
            )
            .unwrap();
        for (v, e) in r.x().iter().zip([0.5, 1.0, 2.0]) {
            assert!((v - e).abs() < 1e-12, "{:?}", r.x());
        }
        assert_eq!(r.solves(), 4);
    }

    /// Two saturations in one level: after the first, the solve with the task held at zero
    /// has the same saturations as the one before it, so it reuses that factorization (three
    /// solves where each step used to take one: four); Siciliano–Slotine gives the same x.
    #[test]
    fn a_level_reuses_the_factorization_of_its_saturations() {
        // x0 + x1 + x2 = 3 with x0 <= 0.5 and x1 <= 0.8: x0 first (it leaves at s = 0.5),
        // then x1; x2 takes the rest.
        let mut st = Stack::new(3, 3, 2);
        st.push(dmatrix![1.0, 1.0, 1.0].as_view(), &[3.0]).unwrap();
        let (lo, hi) = ([-INF; 3], [0.5, 0.8, INF]);
        let r = solve(&st, &lo, &hi);
        for (v, e) in r.x().iter().zip([0.5, 0.8, 1.7]) {
            assert!((v - e).abs() < 1e-12, "{:?}", r.x());
        }
        assert_eq!(r.saturated(), &[true, true, false]);
        assert_eq!(r.solves(), 3);
        let mut ss = SnsSolver::new(3, 3, 2);
        let x = ss
            .solve(
                SolverKind::SicilianoSlotine,
                &st,
                &Damping::none(),
                &lo,
                &hi,
            )
            .unwrap()
            .x()
            .to_vec();
        for (a, b) in x.iter().zip(r.x()) {
            assert!((a - b).abs() < 1e-12, "{x:?} against {:?}", r.x());
        }
    }

    #[test]
    fn an_infeasible_top_task_is_scaled_keeping_its_direction_and_the_box() {
        // Two rows on three joints, every joint in [-1, 1]: b = (4, 2) cannot be met.
        let mut st = Stack::new(3, 4, 2);
        st.push(
            dmatrix![1.0, 1.0, 0.0; 0.0, 1.0, 1.0].as_view(),
            &[4.0, 2.0],
        )
        .unwrap();
        st.push(dmatrix![1.0, -1.0, 1.0].as_view(), &[0.3]).unwrap();
        let (lo, hi) = ([-1.0; 3], [1.0; 3]);
        let r = solve(&st, &lo, &hi);
        let s = r.scales()[0];
        assert!(s > 0.0 && s < 1.0, "scale {s}");
        let x = r.x();
        assert!(x.iter().all(|v| v.abs() <= 1.0 + 1e-15), "{x:?}");
        let y = [x[0] + x[1], x[1] + x[2]];
        // A x = s b: the same direction, shortened.
        assert!(
            (y[0] - 4.0 * s).abs() < 1e-9 && (y[1] - 2.0 * s).abs() < 1e-9,
            "{y:?} {s}"
        );
        // x0 + x1 <= 2 within the box: s = 0.5 is the largest that fits.
        assert!((s - 0.5).abs() < 1e-9, "scale {s}");
    }

    #[test]
    fn a_lower_task_never_costs_a_higher_one_its_target() {
        // Task 0: x0 = 0.5. Task 1: x0 + x1 = 5 with |x| <= 1: task 1 scales, task 0 keeps.
        let mut st = Stack::new(2, 2, 2);
        st.push(dmatrix![1.0, 0.0].as_view(), &[0.5]).unwrap();
        st.push(dmatrix![1.0, 1.0].as_view(), &[5.0]).unwrap();
        let r = solve(&st, &[-1.0; 2], &[1.0; 2]);
        assert!((r.x()[0] - 0.5).abs() < 1e-12);
        assert!((r.x()[1] - 1.0).abs() < 1e-12);
        assert_eq!(r.scales()[0], 1.0);
        assert!((r.scales()[1] - 0.3).abs() < 1e-12, "{:?}", r.scales());
    }

    #[test]
    fn a_box_that_excludes_zero_is_met_even_when_no_task_fits() {
        let mut st = Stack::new(2, 2, 1);
        st.push(dmatrix![1.0, 1.0].as_view(), &[-3.0]).unwrap();
        let r = solve(&st, &[0.2, 0.1], &[0.4, 0.3]);
        assert!(inside(r.x(), &[0.2, 0.1], &[0.4, 0.3]), "{:?}", r.x());
    }

    /// Finite rows and targets whose solution overflows (found by the `stack_json` fuzz target:
    /// a bounded solve returned NaN, outside its box): the unbounded solve is an error with each
    /// solver (and leaves no F of an earlier solve), and the bounded solve either meets its box
    /// or is that error (it is on at least one of the cases); the same rows with a target of
    /// 1e300 solve.
    #[test]
    fn a_solution_that_overflows_is_an_error() {
        let stack_with = |b1: f64| {
            let mut st = Stack::new(2, 2, 2);
            st.push(
                DMatrix::from_row_slice(1, 2, &[10.0, 1.0]).as_view(),
                &[5.0],
            )
            .unwrap();
            st.push(
                DMatrix::from_row_slice(1, 2, &[-0.0, 5e-4]).as_view(),
                &[b1],
            )
            .unwrap();
            st
        };
        let overflowing = stack_with(-1e308);
        let mut errors = 0;
        for kind in [SolverKind::Tpm, SolverKind::SicilianoSlotine] {
            let mut solver = Solver::new(2, 2, 2);
            solver
                .solve(kind, &stack_with(1.0), &Damping::none())
                .unwrap();
            let unbounded = solver.solve(kind, &overflowing, &Damping::none());
            assert_eq!(
                unbounded.err(),
                Some(PriorityError::NonFiniteSolution { index: 0 }),
                "{kind:?}"
            );
            // Nothing of the failed solve stands: not the good solve's F either.
            assert!(solver.solution().f().is_none());
            for (lo, hi) in [(-1.0, 1.0), (-0.05, 0.1)] {
                let (lo, hi) = ([lo; 2], [hi; 2]);
                let mut sns = SnsSolver::new(2, 2, 2);
                match sns.solve(kind, &overflowing, &Damping::default(), &lo, &hi) {
                    Ok(sol) => {
                        let x = sol.x();
                        assert!(x.iter().all(|v| (lo[0]..=hi[0]).contains(v)), "{x:?}");
                    }
                    Err(PriorityError::NonFiniteSolution { .. }) => errors += 1,
                    Err(e) => panic!("{kind:?}: {e}"),
                }
                let large = stack_with(-1e300);
                let x = sns
                    .solve(kind, &large, &Damping::default(), &lo, &hi)
                    .unwrap()
                    .x();
                assert!(x.iter().all(|v| (lo[0]..=hi[0]).contains(v)), "{x:?}");
            }
        }
        assert!(errors > 0);
    }

    #[test]
    fn an_empty_box_is_an_error() {
        let mut st = Stack::new(2, 2, 1);
        st.push(dmatrix![1.0, 1.0].as_view(), &[1.0]).unwrap();
        let mut s = SnsSolver::new(2, 2, 1);
        assert!(matches!(
            s.solve(
                SolverKind::Tpm,
                &st,
                &Damping::none(),
                &[0.0, 1.0],
                &[1.0, 0.0]
            ),
            Err(PriorityError::BadBox { index: 1, .. })
        ));
    }

    /// A whole-arm-shaped stack on `n` variables (a 3-row task, a 1-row task, then `ones` 1-row
    /// tasks, more than the variables leave room for) and a tight box `lo`, `hi` around a
    /// `from`: (stack, from, lo, hi).
    fn whole_arm_case(
        next: &mut impl FnMut() -> f64,
        n: usize,
        ones: usize,
    ) -> (Stack, Vec<f64>, Vec<f64>, Vec<f64>) {
        let mut st = Stack::new(n, 4 + ones, 2 + ones);
        for d in [3, 1].into_iter().chain(std::iter::repeat_n(1, ones)) {
            let (mut a, mut b) = st.push_rows(d).unwrap();
            a.iter_mut().for_each(|v| *v = next());
            b.iter_mut().for_each(|v| *v = 0.5 * next());
        }
        let from: Vec<f64> = (0..n).map(|_| 0.2 * next()).collect();
        let lo: Vec<f64> = from.iter().map(|f| f - 0.1 - 0.1 * next()).collect();
        let hi: Vec<f64> = from.iter().map(|f| f + 0.1 + 0.1 * next()).collect();
        (st, from, lo, hi)
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// `a`'s and `b`'s bounded solves of a [`whole_arm_case`] (TPM, default damping), asserted
    /// to give the same command bit for bit: x, scales and saturations.
    fn same_command(
        a: &mut SnsSolver,
        b: &mut SnsSolver,
        (st, from, lo, hi): (&Stack, &[f64], &[f64], &[f64]),
        case: usize,
    ) -> (SnsSolution, SnsSolution) {
        let damping = Damping::default();
        let ra = a
            .solve_from(SolverKind::Tpm, st, &damping, lo, hi, Some(from))
            .unwrap()
            .clone();
        let rb = b
            .solve_from(SolverKind::Tpm, st, &damping, lo, hi, Some(from))
            .unwrap()
            .clone();
        assert_eq!(bits(ra.x()), bits(rb.x()), "case {case}");
        assert_eq!(bits(ra.scales()), bits(rb.scales()), "case {case}");
        assert_eq!(ra.saturated(), rb.saturated(), "case {case}");
        (ra, rb)
    }

    /// Whole-arm-shaped stacks ([`whole_arm_case`]) in tight boxes around `from`: the kept
    /// saturation sets give the result of a solver that keeps one, bit for bit (x, scales,
    /// saturations, F and task states), in fewer factorizations.
    #[test]
    fn kept_saturation_sets_give_the_one_slot_result_in_fewer_factorizations() {
        let mut rng = crate::bench_stacks::SplitMix(17);
        let mut next = move || rng.next_f64();
        let n = 7;
        let (mut kept, mut one) = (0, 0);
        for case in 0..300 {
            let (st, from, lo, hi) = whole_arm_case(&mut next, n, 4 + case % 5);
            let mut a = SnsSolver::new(n, st.rows(), st.len());
            let mut b = SnsSolver::new(n, st.rows(), st.len()).with_saturation_slots(1);
            let (ra, rb) = same_command(&mut a, &mut b, (&st, &from, &lo, &hi), case);
            let (fa, fb) = (a.last_solve().f().unwrap(), b.last_solve().f().unwrap());
            assert_eq!(
                bits(fa.clone_owned().as_slice()),
                bits(fb.clone_owned().as_slice())
            );
            assert_eq!(
                a.last_solve().states(),
                b.last_solve().states(),
                "case {case}"
            );
            assert!(ra.solves() <= rb.solves(), "case {case}");
            kept += ra.solves();
            one += rb.solves();
        }
        assert!(
            kept < one,
            "{kept} factorizations with kept sets, {one} with one"
        );
    }

    /// Whole-arm-shaped stacks ([`whole_arm_case`]): without F the command is the same,
    /// bit for bit (x, scales, saturations), in no more factorizations, and fewer over all.
    #[test]
    fn a_solve_without_f_gives_the_same_command_in_fewer_factorizations() {
        let mut rng = crate::bench_stacks::SplitMix(29);
        let mut next = move || rng.next_f64();
        let n = 7;
        let (mut with, mut without) = (0, 0);
        for case in 0..300 {
            let (st, from, lo, hi) = whole_arm_case(&mut next, n, 4 + case % 5);
            let mut a = SnsSolver::new(n, st.rows(), st.len());
            let mut b = SnsSolver::new(n, st.rows(), st.len()).with_f(false);
            let (ra, rb) = same_command(&mut a, &mut b, (&st, &from, &lo, &hi), case);
            assert!(a.last_solve().f().is_some(), "case {case}");
            assert!(rb.solves() <= ra.solves(), "case {case}");
            with += ra.solves();
            without += rb.solves();
        }
        assert!(
            without < with,
            "{without} factorizations without F, {with} with"
        );
    }

    /// A slowly changing [`whole_arm_case`] at `t`: `base` moved `t` along `dir` (A, b and
    /// `from`; the box keeps its widths around `from`), the targets times `gain`.
    fn drifted(
        base: &(Stack, Vec<f64>, Vec<f64>, Vec<f64>),
        dir: &(Stack, Vec<f64>, Vec<f64>, Vec<f64>),
        t: f64,
        gain: f64,
    ) -> (Stack, Vec<f64>, Vec<f64>, Vec<f64>) {
        let (st0, from0, lo0, hi0) = base;
        let st1 = &dir.0;
        let mut st = Stack::new(st0.n(), st0.max_rows(), st0.max_tasks());
        for i in 0..st0.len() {
            let a = st0.task_a(i) + st1.task_a(i) * t;
            let b: Vec<f64> = (st0.task_b(i) + st1.task_b(i) * t)
                .iter()
                .map(|v| gain * v)
                .collect();
            st.push(a.as_view(), &b).unwrap();
        }
        let from: Vec<f64> = from0.iter().zip(&dir.1).map(|(f, d)| f + t * d).collect();
        let lo = (0..from.len())
            .map(|j| from[j] - (from0[j] - lo0[j]))
            .collect();
        let hi = (0..from.len())
            .map(|j| from[j] + (hi0[j] - from0[j]))
            .collect();
        (st, from, lo, hi)
    }

    /// Level k's saturations as the last solve noted them (`warm_sat` after a solve).
    fn level_set(s: &SnsSolver, k: usize) -> Vec<Option<bool>> {
        s.warm_sat
            .iter()
            .map(|w| w.filter(|w| w.0 == k).map(|w| w.1))
            .collect()
    }

    /// `||A_i x - (A_i f + s (b_i - A_i f))||`: task i's residual against its scaled target.
    fn scaled_residual(st: &Stack, i: usize, x: &[f64], from: &[f64], s: f64) -> f64 {
        let (a, b) = (st.task_a(i), st.task_b(i));
        let ax = a * nalgebra::DVector::from_column_slice(x);
        let af = a * nalgebra::DVector::from_column_slice(from);
        (ax - (&af + (b - &af) * s)).norm()
    }

    /// Slowly changing whole-arm-shaped stacks and boxes ([`drifted`]), each solved warm and
    /// cold (a warm-start solver whose memory is dropped before every solve, which must give the
    /// default solver's bits and note its levels' saturations): the warm command is in the box;
    /// up to the first level whose scale or saturations differ from the cold solve's, the two
    /// are the same, and at that level the warm start took `s_k = 1` (no less than the cold
    /// scale), with every task up to it no further from its scaled target than the cold
    /// command's beyond the levels' tolerances; where no level differs, the commands are the
    /// same bit for bit.
    #[test]
    fn a_warm_start_keeps_the_box_and_changes_a_solve_only_at_a_level_it_meets() {
        let mut rng = crate::bench_stacks::SplitMix(41);
        let mut next = move || rng.next_f64();
        let n = 7;
        let damping = Damping::default();
        let (mut taken, mut differing, mut same) = (0, 0, 0);
        for seq in 0..60 {
            let ones = 4 + seq % 5;
            let base = whole_arm_case(&mut next, n, ones);
            let dir = whole_arm_case(&mut next, n, ones);
            let (rows, tasks) = (base.0.rows(), base.0.len());
            let mut warm = SnsSolver::new(n, rows, tasks).with_warm_start(true);
            let mut cold = SnsSolver::new(n, rows, tasks).with_warm_start(true);
            let mut plain = SnsSolver::new(n, rows, tasks);
            for t in 0..40 {
                // Targets small enough for most levels to fit with a saturation or two.
                let (st, from, lo, hi) = drifted(&base, &dir, 0.004 * t as f64, 0.3);
                let case = (&st, &from[..], &lo[..], &hi[..]);
                cold.forget_warm_start();
                let (rc, _) = same_command(&mut cold, &mut plain, case, seq);
                assert_eq!(rc.warm_levels(), 0);
                let rw = warm
                    .solve_from(SolverKind::Tpm, &st, &damping, &lo, &hi, Some(&from))
                    .unwrap()
                    .clone();
                taken += rw.warm_levels();
                let x = rw.x();
                assert!(inside(x, &lo, &hi), "seq {seq} t {t}: {x:?}");
                // The levels: the stack's tasks, then the appended x = 0.
                let levels = st.len() + 1;
                let differs = (0..levels).find(|&k| {
                    level_set(&warm, k) != level_set(&cold, k)
                        || (k < st.len() && rw.scales()[k] != rc.scales()[k])
                });
                let Some(e) = differs else {
                    assert_eq!(bits(rw.x()), bits(rc.x()), "seq {seq} t {t}");
                    same += 1;
                    continue;
                };
                differing += 1;
                assert!(rw.warm_levels() > 0, "seq {seq} t {t}");
                if e == st.len() {
                    // Only the last level's (x = 0) saturations: every task's scale kept.
                    assert_eq!(bits(rw.scales()), bits(rc.scales()), "seq {seq} t {t}");
                    continue;
                }
                assert_eq!(rw.scales()[e], 1.0, "seq {seq} t {t}: level {e}");
                for i in 0..=e {
                    let s = rc.scales()[i];
                    let tol =
                        levels as f64 * (RESIDUAL_ATOL + warm.rtol * (st.task_b(i).norm() + 1.0));
                    let (r_w, r_c) = (
                        scaled_residual(&st, i, rw.x(), &from, s),
                        scaled_residual(&st, i, rc.x(), &from, s),
                    );
                    assert!(
                        r_w <= r_c + tol || i == e,
                        "seq {seq} t {t}: task {i} residual {r_w} warm, {r_c} cold"
                    );
                }
            }
        }
        assert!(
            taken > 0 && differing > 0 && same > 0,
            "{taken} warm levels, {differing} differing solves, {same} the same"
        );
    }
}
