//! Joint-space tasks: a posture (target joint positions) and joint centering.

use crate::record::Region;
use crate::task::{Evaluation, Rank, Signal, Task, TaskContext, TaskTarget};
use kinematics::{Chain, JointKind};

/// Joint positions q_S of a subset S of the joints driven to q_d: one row per joint,
/// A = w_i e_j^T, b = K w_i (q_d,i - q_j), so q_dot_j = K (q_d,i - q_j) when nothing above
/// needs the joint. Pinned last (below every other task) by default. Task coordinate: w_i q_j.
/// Error: ||w (q_d - q_S)|| (rad for a posture; relative to the half range for centering).
/// With no target given the task holds the configuration of its first tick.
#[derive(Clone, Debug)]
pub struct PostureTask {
    name: String,
    kind: &'static str,
    joints: Vec<usize>,
    weights: Vec<f64>,
    target: Vec<f64>,
    has_target: bool,
    kp: f64,
    rank: Rank,
}

impl PostureTask {
    /// Joints `joints` (indices into q) towards `target` (one value each; `None`: the first
    /// tick's q) with gain `kp` (1/s).
    pub fn new(name: &str, joints: Vec<usize>, target: Option<Vec<f64>>, kp: f64) -> Self {
        let m = joints.len();
        Self {
            name: name.into(),
            kind: "posture",
            weights: vec![1.0; m],
            has_target: target.is_some(),
            target: target.unwrap_or_else(|| vec![0.0; m]),
            joints,
            kp,
            rank: Rank::PinnedLast,
        }
    }

    /// Every joint with finite position limits towards the middle of its range, each row
    /// scaled by 2 / (upper - lower) so that the error counts half ranges.
    pub fn centering(name: &str, chain: &Chain, kp: f64) -> Self {
        let (mut joints, mut target, mut weights) = (Vec::new(), Vec::new(), Vec::new());
        for (j, info) in chain.joints().iter().enumerate() {
            let finite = |l: &kinematics::Limit| {
                l.upper > l.lower && l.lower.is_finite() && l.upper.is_finite()
            };
            if let Some(l) = info
                .limit
                .filter(|l| info.kind != JointKind::Continuous && finite(l))
            {
                joints.push(j);
                target.push(0.5 * (l.lower + l.upper));
                weights.push(2.0 / (l.upper - l.lower));
            }
        }
        Self {
            kind: "joint_centering",
            weights,
            ..Self::new(name, joints, Some(target), kp)
        }
    }

    /// Moves the task in the §3.2 ordering (default: pinned last).
    pub fn with_rank(mut self, rank: Rank) -> Self {
        self.rank = rank;
        self
    }

    /// The joints of the task, as indices into q.
    pub fn joints(&self) -> &[usize] {
        &self.joints
    }

    /// The joint rates that meet the task exactly, A^+ b of its rows: q_dot_j = K (q_d,i - q_j)
    /// at its joints (the weights cancel), 0 at the others. The controller's `posture_gain`
    /// sends [`PostureTask::centering`]'s as the bounded solve's rest, below the whole stack
    /// ([`priority::SnsSolver::set_rest`]). Allocates nothing.
    pub fn joint_rates(&mut self, q: &[f64], rates: &mut [f64]) {
        self.take_start(q);
        rates.fill(0.0);
        for (&j, t) in self.joints.iter().zip(&self.target) {
            rates[j] = self.kp * (t - q[j]);
        }
    }

    /// With no target given, the first q seen is the target.
    fn take_start(&mut self, q: &[f64]) {
        if !self.has_target {
            for (t, &j) in self.target.iter_mut().zip(&self.joints) {
                *t = q[j];
            }
            self.has_target = true;
        }
    }
}

impl Task for PostureTask {
    fn name(&self) -> &str {
        &self.name
    }

    fn kind(&self) -> &'static str {
        self.kind
    }

    fn unit(&self) -> &'static str {
        if self.kind == "posture" { "rad" } else { "1" }
    }

    fn dim(&self) -> usize {
        self.joints.len()
    }

    fn rank(&self) -> Rank {
        self.rank
    }

    fn signals(&self) -> Vec<(&'static str, usize)> {
        vec![("q", self.joints.len()), ("q_desired", self.joints.len())]
    }

    fn evaluate(
        &mut self,
        ctx: &TaskContext<'_>,
        a: &mut [f64],
        b: &mut [f64],
        signals: &mut [Signal],
    ) -> Evaluation {
        self.take_start(ctx.q);
        a.fill(0.0);
        let n = ctx.q.len();
        let mut sq = 0.0;
        for (i, &j) in self.joints.iter().enumerate() {
            let w = self.weights[i];
            let e = self.target[i] - ctx.q[j];
            a[i * n + j] = w;
            b[i] = self.kp * w * e;
            sq += (w * e) * (w * e);
            signals[0].values[i] = ctx.q[j];
            signals[1].values[i] = self.target[i];
        }
        Evaluation {
            error: sq.sqrt(),
            cost: f64::INFINITY,
            region: Region::Safe,
            in_stack: true,
            point: None,
        }
    }

    fn coordinate(&mut self, ctx: &TaskContext<'_>, x: &mut [f64]) {
        for (i, &j) in self.joints.iter().enumerate() {
            x[i] = self.weights[i] * ctx.q[j];
        }
    }

    fn set_target(&mut self, target: &TaskTarget<'_>) -> bool {
        match *target {
            TaskTarget::Joints(q) if q.len() == self.target.len() => {
                self.target.copy_from_slice(q);
                self.has_target = true;
                true
            }
            _ => false,
        }
    }
}
