//! What the report keeps of a run, tick by tick, and the same-state solver check.

use super::results::TOLERANCE_SAME_STATE;
use control::Controller;
use control::TickFrame;
use priority::{Damping, SolverKind};
use sim::ObstacleSet;

/// The per-tick series of one run (controller ticks). Distances are NaN where a point has no
/// obstacle; a rank is `None` while the task is outside the stack.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trace {
    /// Joint names, in chain order.
    pub joint_names: Vec<String>,
    /// Watched point names.
    pub point_names: Vec<String>,
    /// Task names.
    pub task_names: Vec<String>,
    /// Simulation time of each tick, s.
    pub t: Vec<f64>,
    /// `q[j][i]`: joint j at tick i, rad.
    pub q: Vec<Vec<f64>>,
    /// The commanded rate `TickRecord::qdot_cmd`, `qdot[j][i]`, rad/s.
    pub qdot: Vec<Vec<f64>>,
    /// `distance[p][i]`: watched point p (end-effector first) to its nearest obstacle, m.
    pub distance: Vec<Vec<f64>>,
    /// `error[k][i]`: |error| of task k at tick i, in the task's unit
    /// (`control::TaskRecord::error`).
    pub error: Vec<Vec<f64>>,
    /// `rank[k][i]`: position of task k in the stack at tick i (0 = highest priority).
    pub rank: Vec<Vec<Option<u8>>>,
    /// The stack order changed at this tick.
    pub order_changed: Vec<bool>,
}

impl Trace {
    /// An empty trace with room for `ticks` ticks.
    pub fn with_capacity(ticks: usize) -> Self {
        Trace {
            t: Vec::with_capacity(ticks),
            ..Trace::default()
        }
    }

    /// Ticks recorded.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True before the first tick.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Appends one tick; the first tick fixes the names.
    pub fn push(&mut self, frame: &TickFrame, joint_names: &[String]) {
        let r = frame.record;
        if self.t.is_empty() {
            self.joint_names = joint_names.to_vec();
            self.point_names = r.points.iter().map(|p| p.name.clone()).collect();
            self.task_names = r.tasks.iter().map(|t| t.name.clone()).collect();
            let cap = self.t.capacity();
            self.q = vec![Vec::with_capacity(cap); r.qdot_cmd.len()];
            self.qdot = vec![Vec::with_capacity(cap); r.qdot_cmd.len()];
            self.distance = vec![Vec::with_capacity(cap); r.points.len()];
            self.rank = vec![Vec::with_capacity(cap); r.tasks.len()];
            self.error = vec![Vec::with_capacity(cap); r.tasks.len()];
        }
        self.t.push(frame.t);
        for (j, series) in self.q.iter_mut().enumerate() {
            series.push(frame.q[j]);
        }
        for (j, series) in self.qdot.iter_mut().enumerate() {
            series.push(r.qdot_cmd[j]);
        }
        for (p, series) in self.distance.iter_mut().enumerate() {
            let point = &r.points[p];
            series.push(if point.nearest.is_some() {
                point.distance
            } else {
                f64::NAN
            });
        }
        for (k, task) in r.tasks.iter().enumerate() {
            self.rank[k].push(task.rank.map(|x| x.min(u8::MAX as usize) as u8));
            self.error[k].push(task.error.abs());
        }
        self.order_changed.push(r.order_changed);
    }

    /// The |error| series of the task named `name` (empty when there is none).
    pub fn task_error(&self, name: &str) -> &[f64] {
        self.task_names
            .iter()
            .position(|n| n == name)
            .map_or(&[], |k| self.error[k].as_slice())
    }

    /// Per tick, the smallest distance over all watched points (NaN without obstacles), m.
    pub fn min_distance(&self) -> Vec<f64> {
        (0..self.len())
            .map(|i| {
                self.distance
                    .iter()
                    .map(|d| d[i])
                    .filter(|d| !d.is_nan())
                    .fold(f64::NAN, f64::min)
            })
            .collect()
    }

    /// Times of the ticks at which the stack order changed, s.
    pub fn reorder_times(&self) -> Vec<f64> {
        self.t
            .iter()
            .zip(&self.order_changed)
            .filter(|(_, c)| **c)
            .map(|(t, _)| *t)
            .collect()
    }

    /// RMS over ticks of the joint-rate norm ||q_dot_cmd||, rad/s.
    pub fn rate_norm_rms(&self) -> f64 {
        let n = self.len().max(1) as f64;
        let sum: f64 = self.qdot.iter().flatten().map(|v| v * v).sum();
        (sum / n).sqrt()
    }
}

/// Largest per-tick difference of two command series, `max_i max_j |a[j][i] - b[j][i]|`
/// over the ticks both have, rad/s; `None` when they share no tick or joint.
pub fn max_command_difference(a: &[Vec<f64>], b: &[Vec<f64>]) -> Option<f64> {
    let mut max: Option<f64> = None;
    for (ja, jb) in a.iter().zip(b) {
        for (x, y) in ja.iter().zip(jb) {
            let d = (x - y).abs();
            let d = if d.is_nan() { f64::INFINITY } else { d };
            max = Some(max.map_or(d, |m: f64| m.max(d)));
        }
    }
    max
}

/// The same-state comparison of the two algorithms: at each tick of a run, controllers that
/// differ from the run's only in their solver (and damping) are stepped at the run's own q
/// and obstacle poses, so their stacks are identical to the run's, and their solver outputs
/// `qdot_solver` (before any joint limit) are compared.
pub struct Shadow {
    obstacles: ObstacleSet,
    /// (TPM, Siciliano–Slotine) with the run's damping, and the same pair undamped.
    damped: [Controller; 2],
    undamped: [Controller; 2],
    /// What the comparison found so far.
    pub stats: ShadowStats,
}

/// Results of [`Shadow`], rad/s.
#[derive(Clone, Debug, PartialEq)]
pub struct ShadowStats {
    /// Ticks compared.
    pub ticks: u64,
    /// max |qdot_tpm - qdot_ss| with the scene's damping.
    pub damped_max_abs: f64,
    /// That difference at every tick.
    pub damped: Vec<f64>,
    /// Undamped (exact pseudo-inverses), over the ticks whose undamped command stays within
    /// [`ILL_CONDITIONED_RATE`]: max |qdot_tpm - qdot_ss|, and the same divided by
    /// max(1, max|qdot_tpm|).
    pub undamped_max_abs: f64,
    /// The undamped difference divided by max(1, max|q_dot_tpm|).
    pub undamped_max_rel: f64,
    /// Ticks whose undamped command exceeds [`ILL_CONDITIONED_RATE`] (near-singular stacks).
    pub ill_conditioned_ticks: u64,
    /// The relative difference over all ticks.
    pub undamped_max_rel_all: f64,
    /// Ticks whose relative difference exceeds [`TOLERANCE_SAME_STATE`], and the smallest
    /// undamped max|qdot_tpm| among them.
    pub undamped_ticks_over_tolerance: u64,
    /// The smallest undamped max|q_dot_tpm| among those ticks (rad/s).
    pub undamped_over_tolerance_min_rate: f64,
    /// At each of those ticks, the largest task residual `||A_k q_dot - b_k||` of the stack
    /// (without the joint-centring rest) at the undamped solution of (TPM, Siciliano–Slotine):
    /// which of the two kept the priority where they part.
    pub undamped_over_tolerance_residuals: Vec<[f64; 2]>,
}

impl Default for ShadowStats {
    fn default() -> Self {
        ShadowStats {
            ticks: 0,
            damped_max_abs: 0.0,
            damped: Vec::new(),
            undamped_max_abs: 0.0,
            undamped_max_rel: 0.0,
            ill_conditioned_ticks: 0,
            undamped_max_rel_all: 0.0,
            undamped_ticks_over_tolerance: 0,
            undamped_over_tolerance_min_rate: f64::INFINITY,
            undamped_over_tolerance_residuals: Vec::new(),
        }
    }
}

/// The largest task residual of `c`'s last stack at its solver output.
fn worst_residual(c: &Controller) -> f64 {
    let (stack, x) = (c.stack(), c.record().qdot_solver.as_slice());
    (0..stack.len())
        .map(|k| stack.task_residual(k, x))
        .fold(0.0, f64::max)
}

/// rad/s: an undamped command above this marks a near-singular stack (the arm's limits are
/// 2-4 rad/s).
pub const ILL_CONDITIONED_RATE: f64 = 1e3;

impl Shadow {
    /// From a controller of the run (its configuration and path) and the scene's obstacles.
    pub fn new(
        controller: &Controller,
        obstacles: &[sim::ObstacleSpec],
    ) -> Result<Shadow, control::ControlError> {
        let make = |solver: SolverKind, damping: Option<Damping>| {
            let mut config = controller.config().clone();
            config.solver = solver;
            if let Some(d) = damping {
                config.damping = d;
            }
            Controller::new(
                controller.chain().clone(),
                config,
                controller.trajectory().clone(),
            )
        };
        Ok(Shadow {
            obstacles: ObstacleSet::new(obstacles),
            damped: [
                make(SolverKind::Tpm, None)?,
                make(SolverKind::SicilianoSlotine, None)?,
            ],
            undamped: [
                make(SolverKind::Tpm, Some(Damping::none()))?,
                make(SolverKind::SicilianoSlotine, Some(Damping::none()))?,
            ],
            stats: ShadowStats::default(),
        })
    }

    /// Steps the four controllers at the frame's state.
    pub fn step(&mut self, frame: &TickFrame) -> Result<(), control::ControlError> {
        self.obstacles.set_time(frame.t);
        let s = &mut self.stats;
        s.ticks += 1;
        for (pair, undamped) in [(&mut self.damped, false), (&mut self.undamped, true)] {
            let [tpm, ss] = pair;
            tpm.step(frame.t, frame.q, &self.obstacles)?;
            ss.step(frame.t, frame.q, &self.obstacles)?;
            let a = &tpm.record().qdot_solver;
            let b = &ss.record().qdot_solver;
            let diff = (a - b).amax();
            let diff = if diff.is_nan() { f64::INFINITY } else { diff };
            if undamped {
                let size = a.amax();
                let rel = diff / size.max(1.0);
                s.undamped_max_rel_all = s.undamped_max_rel_all.max(rel);
                if rel > TOLERANCE_SAME_STATE {
                    s.undamped_ticks_over_tolerance += 1;
                    s.undamped_over_tolerance_min_rate =
                        s.undamped_over_tolerance_min_rate.min(size);
                    s.undamped_over_tolerance_residuals
                        .push([worst_residual(tpm), worst_residual(ss)]);
                }
                if size.is_finite() && size <= ILL_CONDITIONED_RATE {
                    s.undamped_max_abs = s.undamped_max_abs.max(diff);
                    s.undamped_max_rel = s.undamped_max_rel.max(rel);
                } else {
                    s.ill_conditioned_ticks += 1;
                }
            } else {
                s.damped_max_abs = s.damped_max_abs.max(diff);
                s.damped.push(diff);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn max_command_difference_takes_the_largest_joint_and_tick() {
        let a = vec![vec![0.0, 1.0, 2.0], vec![5.0, 5.0, 5.0]];
        let b = vec![vec![0.0, 1.5, 2.0], vec![5.0, 4.0, 5.25]];
        assert_eq!(max_command_difference(&a, &b), Some(1.0));
        // Ticks beyond the shorter run are not compared.
        let c = vec![vec![0.0], vec![5.0]];
        assert_eq!(max_command_difference(&a, &c), Some(0.0));
        assert_eq!(max_command_difference(&[], &[]), None);
    }

    #[test]
    fn max_command_difference_reports_a_nan_as_infinite() {
        let a = vec![vec![0.0, f64::NAN]];
        let b = vec![vec![0.0, 1.0]];
        assert_eq!(max_command_difference(&a, &b), Some(f64::INFINITY));
    }

    #[test]
    fn min_distance_skips_points_without_obstacles() {
        let trace = Trace {
            t: vec![0.0, 0.1],
            distance: vec![
                vec![0.3, f64::NAN],
                vec![0.2, 0.5],
                vec![f64::NAN, f64::NAN],
            ],
            ..Trace::default()
        };
        let m = trace.min_distance();
        assert_eq!(m[0], 0.2);
        assert_eq!(m[1], 0.5);
    }
}
