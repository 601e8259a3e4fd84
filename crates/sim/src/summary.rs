//! The figures of a run, accumulated tick by tick and printed as a table or written as JSON.

use control::{Region, TickRecord};
use serde::Serialize;
use std::fmt::Write as _;

/// Per watched point (the end-effector first, then the control points).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct PointSummary {
    /// Point name.
    pub name: String,
    /// Minimum signed distance to the nearest obstacle over the run, m (null without obstacles).
    pub min_distance: Option<f64>,
    /// Time at which it occurred, s.
    pub min_distance_time: Option<f64>,
    /// Time spent in the dangerous region (D <= distance < d, with hysteresis), s.
    pub time_dangerous: f64,
    /// Time spent in the critical region (distance < D), s.
    pub time_critical: f64,
}

/// Error statistics of one quantity over the run.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct ErrorStats {
    /// Largest value.
    pub max: f64,
    /// Root mean square.
    pub rms: f64,
    /// Value at the last tick.
    pub last: f64,
}

/// Per task, in base order: its error over the run and how long it was in the stack.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct TaskSummary {
    /// Task name.
    pub name: String,
    /// The task's type ("position", "elevation", "collision", ...).
    pub kind: String,
    /// Unit of the error.
    pub unit: String,
    /// |error| as the task defines it (`control::TaskRecord::error`).
    pub error: ErrorStats,
    /// Time in the stack, s.
    pub time_in_stack: f64,
}

/// Per joint: the commanded rates against the limit.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct JointRateSummary {
    /// Joint name.
    pub joint: String,
    /// max |q_dot| commanded, rad/s.
    pub peak: f64,
    /// RMS of the commanded rate, rad/s.
    pub rms: f64,
    /// The joint's velocity limit, rad/s.
    pub limit: f64,
    /// On the physics arm, max |q_ref - q|: how far the joint fell behind the integrated
    /// command (rad, or m for a prismatic joint). None without physics.
    pub lag_max: Option<f64>,
}

/// The first time the physics arm fell behind its integrated command by more than the run's
/// threshold, with the torque holding the arm still there takes at that joint: above the
/// joint's effort limit, the motor cannot carry the arm's weight.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct LagOnset {
    /// When (s).
    pub time: f64,
    /// The joint with the largest lag then.
    pub joint: String,
    /// Its lag |q_ref - q| (rad, or m for a prismatic joint).
    pub lag: f64,
    /// The threshold it passed.
    pub threshold: f64,
    /// |torque| holding the arm still at that joint (N m, or N for a prismatic joint).
    pub holding_torque: f64,
    /// The joint's effort limit (same unit); None when the URDF gives none.
    pub effort_limit: Option<f64>,
    /// "N m" or "N".
    pub unit: &'static str,
}

/// [`LagOnset`] as the run loop notes it ([`SummaryBuilder::set_lag_onset`]): the joint by its
/// chain index, `effort_limit` `f64::MAX` when there is none.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LagOnsetAt {
    /// When (s).
    pub time: f64,
    /// The joint's chain index.
    pub joint: usize,
    /// Its lag.
    pub lag: f64,
    /// The threshold it passed.
    pub threshold: f64,
    /// |torque| holding the arm still at that joint.
    pub holding_torque: f64,
    /// The joint's effort limit.
    pub effort_limit: f64,
    /// "N m" or "N".
    pub unit: &'static str,
}

/// The physics arm's largest lag behind the integrated command over a run.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct PhysicsLag {
    /// The joint.
    pub joint: String,
    /// max |q_ref - q| (rad, or m for a prismatic joint).
    pub max: f64,
    /// When (s).
    pub time: f64,
}

/// Everything `tpm run` reports about a run.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Summary {
    /// Scene name.
    pub scene: String,
    /// Solver name.
    pub solver: String,
    /// Policy name.
    pub policy: String,
    /// Physics name.
    pub physics: String,
    /// Controller ticks.
    pub ticks: u64,
    /// Simulated time (s).
    pub simulated_time: f64,
    /// Wall-clock time of the loop (s).
    pub wall_time: f64,
    /// Simulated time over wall time.
    pub real_time_factor: f64,
    /// The run was stopped (Ctrl-C) before its end.
    pub interrupted: bool,
    /// Every watched point.
    pub points: Vec<PointSummary>,
    /// Every task of the stack.
    pub tasks: Vec<TaskSummary>,
    /// Every joint.
    pub joint_rates: Vec<JointRateSummary>,
    /// Ticks at which the stack order changed.
    pub reorderings: u64,
    /// Arm–obstacle contacts that started during the run (Rapier). With `--physics none`,
    /// which has no collision shapes, ticks at which a watched point (end-effector or control
    /// point) was inside an obstacle.
    pub contacts: u64,
    /// Ticks at which the velocity limits scaled the command down.
    pub velocity_limited_ticks: u64,
    /// Ticks at which a joint was held back from its position limit.
    pub position_limited_ticks: u64,
    /// The physics arm's worst joint lag behind the integrated command; None without physics.
    pub physics_lag: Option<PhysicsLag>,
    /// When the lag first passed its threshold, and why (None: it never did).
    pub lag_onset: Option<LagOnset>,
    /// What the run warned about before its start (`Prepared::warnings`).
    pub warnings: Vec<String>,
    /// Solver time per tick, median over the run, µs (the controller's whole step; the same
    /// as `stages.controller.median_us`).
    pub controller_time_median_us: f64,
    /// Where the loop's wall time went, stage by stage. Wall-clock figures: they differ from
    /// run to run, so they are printed and written to `--summary-json` but never logged.
    pub stages: StageTimes,
}

/// One stage of the simulation tick over a run.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct StageTime {
    /// Times the stage ran.
    pub calls: u64,
    /// Median wall time of one call, µs (a histogram bin's centre, within 1.2 %).
    pub median_us: f64,
    /// Wall time of all calls, s.
    pub total_s: f64,
    /// `total_s` over the loop's wall time.
    pub share: f64,
}

/// The loop's wall time by stage: the controller (`Controller::step`, every control tick), the
/// physics (one Rapier step, or the exact integration with `--physics none`, every physics
/// step), the recording (the tick sink: encoding the tick into MCAP messages on the loop's
/// thread; the log's writer thread compresses and writes them on another core) and the rest
/// of the loop (state reads, finiteness checks, obstacle poses, the summary itself).
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct StageTimes {
    /// `Controller::step`.
    pub controller: StageTime,
    /// The physics step.
    pub physics: StageTime,
    /// The tick sink (the MCAP recorder).
    pub recording: StageTime,
    /// The rest of the loop's wall time, s.
    pub rest_s: f64,
    /// `rest_s` over the loop's wall time.
    pub rest_share: f64,
}

/// A stage of the simulation tick, for [`SummaryBuilder::add_time`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// `Controller::step`.
    Controller,
    /// The physics step.
    Physics,
    /// The tick sink.
    Recording,
}

/// Accumulates a [`Summary`] from the ticks.
#[derive(Clone, Debug)]
pub struct SummaryBuilder {
    dt: f64,
    ticks: u64,
    points: Vec<PointSummary>,
    tasks: Vec<TaskSummary>,
    task_sq: Vec<f64>,
    rate_sq: Vec<f64>,
    joint_rates: Vec<JointRateSummary>,
    reorderings: u64,
    velocity_limited_ticks: u64,
    position_limited_ticks: u64,
    /// Time of each joint's largest lag ([`SummaryBuilder::add_lag`]).
    lag_time: Vec<f64>,
    /// [`SummaryBuilder::set_lag_onset`]'s figures.
    lag_onset: Option<LagOnsetAt>,
    /// Per [`Stage`], in its order.
    stage_times: [StepTimes; 3],
}

/// Step times as a histogram of 100 bins a decade from 1 ns to 10 s: the median to within
/// 1.2 %, in memory that does not grow with the run; and their sum.
#[derive(Clone, Debug)]
struct StepTimes {
    counts: Box<[u64; StepTimes::BINS]>,
    total: u64,
    sum_s: f64,
}

impl StepTimes {
    const PER_DECADE: f64 = 100.0;
    const BINS: usize = 1000;
    const FLOOR_S: f64 = 1e-9;

    fn new() -> Self {
        StepTimes {
            counts: Box::new([0; StepTimes::BINS]),
            total: 0,
            sum_s: 0.0,
        }
    }

    fn add(&mut self, seconds: f64) {
        let bin = ((seconds / Self::FLOOR_S).log10() * Self::PER_DECADE).floor();
        // NaN and times below 1 ns go to the first bin, above 10 s to the last.
        let bin = if bin.is_nan() { 0.0 } else { bin };
        self.counts[bin.clamp(0.0, (Self::BINS - 1) as f64) as usize] += 1;
        self.total += 1;
        if seconds.is_finite() {
            self.sum_s += seconds;
        }
    }

    /// The stage's figures, `share` of `wall` seconds.
    fn stage(&self, wall: f64) -> StageTime {
        StageTime {
            calls: self.total,
            median_us: self.median() * 1e6,
            total_s: self.sum_s,
            share: self.sum_s / wall.max(1e-9),
        }
    }

    /// The geometric centre of the bin holding the `total / 2`-th smallest time (0-based), s.
    fn median(&self) -> f64 {
        if self.total == 0 {
            return 0.0;
        }
        let k = self.total / 2;
        let mut seen = 0;
        let bin = self
            .counts
            .iter()
            .position(|&c| {
                seen += c;
                seen > k
            })
            .unwrap_or(Self::BINS - 1);
        Self::FLOOR_S * 10f64.powf((bin as f64 + 0.5) / Self::PER_DECADE)
    }
}

impl SummaryBuilder {
    /// `dt` is the controller period; `joints` the joint names and velocity limits.
    pub fn new(dt: f64, record: &TickRecord, joints: &[(String, f64)]) -> Self {
        Self {
            dt,
            ticks: 0,
            points: record
                .points
                .iter()
                .map(|p| PointSummary {
                    name: p.name.clone(),
                    min_distance: None,
                    min_distance_time: None,
                    time_dangerous: 0.0,
                    time_critical: 0.0,
                })
                .collect(),
            tasks: record
                .tasks
                .iter()
                .map(|t| TaskSummary {
                    name: t.name.clone(),
                    kind: t.kind.into(),
                    unit: t.unit.into(),
                    error: ErrorStats::default(),
                    time_in_stack: 0.0,
                })
                .collect(),
            task_sq: vec![0.0; record.tasks.len()],
            rate_sq: vec![0.0; joints.len()],
            joint_rates: joints
                .iter()
                .map(|(name, limit)| JointRateSummary {
                    joint: name.clone(),
                    peak: 0.0,
                    rms: 0.0,
                    limit: *limit,
                    lag_max: None,
                })
                .collect(),
            lag_time: vec![0.0; joints.len()],
            lag_onset: None,
            reorderings: 0,
            velocity_limited_ticks: 0,
            position_limited_ticks: 0,
            stage_times: [StepTimes::new(), StepTimes::new(), StepTimes::new()],
        }
    }

    /// Adds `seconds` of wall time spent in `stage` (one call). Allocates nothing.
    pub fn add_time(&mut self, stage: Stage, seconds: f64) {
        self.stage_times[stage as usize].add(seconds);
    }

    /// Adds the physics arm's positions `q` at time `t` against its integrated command
    /// `q_ref` (the position target of its motors). Allocates nothing.
    pub fn add_lag(&mut self, t: f64, q_ref: &[f64], q: &[f64]) {
        for ((r, at), (a, b)) in self
            .joint_rates
            .iter_mut()
            .zip(&mut self.lag_time)
            .zip(q_ref.iter().zip(q))
        {
            let lag = (a - b).abs();
            if r.lag_max.is_none_or(|m| lag > m) {
                r.lag_max = Some(lag);
                *at = t;
            }
        }
    }

    /// Notes the lag's onset; only the first call counts. Allocates nothing.
    pub fn set_lag_onset(&mut self, at: LagOnsetAt) {
        self.lag_onset.get_or_insert(at);
    }

    /// Whether [`SummaryBuilder::set_lag_onset`] was called.
    pub fn has_lag_onset(&self) -> bool {
        self.lag_onset.is_some()
    }

    /// Adds one controller tick; `step_seconds` is how long the controller step took.
    pub fn add(&mut self, record: &TickRecord, step_seconds: f64) {
        self.ticks += 1;
        for (s, p) in self.points.iter_mut().zip(&record.points) {
            if p.nearest.is_some() && s.min_distance.is_none_or(|m| p.distance < m) {
                s.min_distance = Some(p.distance);
                s.min_distance_time = Some(record.t);
            }
            match p.region {
                Region::Dangerous => s.time_dangerous += self.dt,
                Region::Critical => s.time_critical += self.dt,
                Region::Safe => {}
            }
        }
        for ((s, sq), task) in self
            .tasks
            .iter_mut()
            .zip(&mut self.task_sq)
            .zip(&record.tasks)
        {
            let e = task.error.abs();
            s.error.max = s.error.max.max(e);
            s.error.last = e;
            *sq += e * e;
            if task.in_stack {
                s.time_in_stack += self.dt;
            }
        }
        for (j, r) in self.joint_rates.iter_mut().enumerate() {
            let v = record.qdot_cmd[j];
            r.peak = r.peak.max(v.abs());
            self.rate_sq[j] += v * v;
        }
        self.reorderings += u64::from(record.order_changed);
        self.velocity_limited_ticks += u64::from(record.velocity_scale < 1.0);
        self.position_limited_ticks += u64::from(record.position_limited.iter().any(|&l| l));
        self.add_time(Stage::Controller, step_seconds);
    }

    /// The summary. `names` are (scene, solver, policy, physics).
    pub fn finish(
        mut self,
        names: [&str; 4],
        wall_time: f64,
        contacts: u64,
        interrupted: bool,
        warnings: Vec<String>,
    ) -> Summary {
        let n = self.ticks.max(1) as f64;
        for (s, sq) in self.tasks.iter_mut().zip(&self.task_sq) {
            s.error.rms = (sq / n).sqrt();
        }
        for (r, sq) in self.joint_rates.iter_mut().zip(&self.rate_sq) {
            r.rms = (sq / n).sqrt();
        }
        let [controller, physics, recording] =
            self.stage_times.each_ref().map(|t| t.stage(wall_time));
        let rest_s =
            (wall_time - controller.total_s - physics.total_s - recording.total_s).max(0.0);
        let stages = StageTimes {
            controller,
            physics,
            recording,
            rest_s,
            rest_share: rest_s / wall_time.max(1e-9),
        };
        let simulated_time = self.ticks as f64 * self.dt;
        let physics_lag = self
            .joint_rates
            .iter()
            .zip(&self.lag_time)
            .filter_map(|(r, &time)| r.lag_max.map(|max| (r, max, time)))
            .fold(None::<PhysicsLag>, |worst, (r, max, time)| match worst {
                Some(w) if w.max >= max => Some(w),
                _ => Some(PhysicsLag {
                    joint: r.joint.clone(),
                    max,
                    time,
                }),
            });
        let lag_onset = self.lag_onset.map(|o| LagOnset {
            time: o.time,
            joint: self.joint_rates[o.joint].joint.clone(),
            lag: o.lag,
            threshold: o.threshold,
            holding_torque: o.holding_torque,
            effort_limit: (o.effort_limit < f64::MAX).then_some(o.effort_limit),
            unit: o.unit,
        });
        Summary {
            scene: names[0].into(),
            solver: names[1].into(),
            policy: names[2].into(),
            physics: names[3].into(),
            ticks: self.ticks,
            simulated_time,
            wall_time,
            real_time_factor: simulated_time / wall_time.max(1e-9),
            interrupted,
            points: self.points,
            tasks: self.tasks,
            joint_rates: self.joint_rates,
            reorderings: self.reorderings,
            contacts,
            velocity_limited_ticks: self.velocity_limited_ticks,
            position_limited_ticks: self.position_limited_ticks,
            physics_lag,
            lag_onset,
            warnings,
            controller_time_median_us: controller.median_us,
            stages,
        }
    }
}

impl Summary {
    /// The first figure that is not finite (an overflow: a target 1e300 m away), with its value.
    pub fn non_finite(&self) -> Option<(String, f64)> {
        let mut figures: Vec<(String, f64)> = vec![("simulated time".into(), self.simulated_time)];
        for t in &self.tasks {
            for (stat, v) in [
                ("max", t.error.max),
                ("RMS", t.error.rms),
                ("final", t.error.last),
            ] {
                figures.push((format!("{} error {stat}", t.name), v));
            }
        }
        for p in &self.points {
            let d = p.min_distance.unwrap_or(0.0);
            figures.push((format!("minimum distance of {}", p.name), d));
        }
        for r in &self.joint_rates {
            figures.push((format!("peak rate of {}", r.joint), r.peak));
            figures.push((format!("RMS rate of {}", r.joint), r.rms));
        }
        figures.into_iter().find(|(_, v)| !v.is_finite())
    }

    /// The task named `name`.
    pub fn task(&self, name: &str) -> Option<&TaskSummary> {
        self.tasks.iter().find(|t| t.name == name)
    }

    /// The error statistics of task `name`; zeros when there is no such task.
    pub fn task_error(&self, name: &str) -> ErrorStats {
        self.task(name).map(|t| t.error).unwrap_or_default()
    }

    /// The physics lag's lines of [`Summary::table`].
    fn lag_lines(&self, s: &mut String) {
        if let Some(lag) = &self.physics_lag {
            let _ = writeln!(
                s,
                "physics lag max        {:.3e} ({} at {:.3} s)",
                lag.max, lag.joint, lag.time
            );
        }
        if let Some(o) = &self.lag_onset {
            let (h, u) = (o.holding_torque, o.unit);
            let why = match o.effort_limit {
                Some(l) if h > l => format!(
                    "holding the arm there takes {h:.2} {u}, {:.0}% of its effort limit of {l} {u}",
                    100.0 * h / l
                ),
                Some(l) => format!(
                    "holding the arm there takes {h:.2} {u}, {:.1}% of its effort limit of {l} {u}: the rest is the motion's own torques, or a contact",
                    100.0 * h / l
                ),
                None => format!("holding the arm there takes {h:.2} {u}; it has no effort limit"),
            };
            let _ = writeln!(
                s,
                "physics lag passed {:.0e} at {:.3} s ({}): {why}",
                o.threshold, o.time, o.joint
            );
        }
    }

    /// The human-readable table `tpm run` prints.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "scene {}  solver {}  policy {}  physics {}{}",
            self.scene,
            self.solver,
            self.policy,
            self.physics,
            if self.interrupted {
                "  (INTERRUPTED)"
            } else {
                ""
            }
        );
        // Each table's first column as wide as its longest name (a third-party arm's link and
        // joint names run longer than the LWR4's).
        let width = |names: &mut dyn Iterator<Item = &str>, least: usize| {
            names.map(|n| n.chars().count()).fold(least, usize::max)
        };
        let w = width(&mut self.points.iter().map(|p| p.name.as_str()), 14);
        let _ = writeln!(
            s,
            "\n{:<w$} {:>12} {:>8} {:>14} {:>14}",
            "point", "min dist [m]", "at [s]", "dangerous [s]", "critical [s]"
        );
        for p in &self.points {
            let (d, at) = match (p.min_distance, p.min_distance_time) {
                (Some(d), Some(t)) => (format!("{d:.4}"), format!("{t:.3}")),
                _ => ("-".into(), "-".into()),
            };
            let _ = writeln!(
                s,
                "{:<w$} {:>12} {:>8} {:>14.3} {:>14.3}",
                p.name, d, at, p.time_dangerous, p.time_critical
            );
        }
        let w = width(&mut self.tasks.iter().map(|t| t.name.as_str()), 14);
        let _ = writeln!(
            s,
            "\n{:<w$} {:<12} {:>12} {:>12} {:>12} {:>10}",
            "task", "type", "error max", "rms", "final", "in stack"
        );
        for t in &self.tasks {
            let _ = writeln!(
                s,
                "{:<w$} {:<12} {:>12} {:>12} {:>12} {:>9.3}s",
                t.name,
                t.kind,
                format!("{:.3e} {}", t.error.max, t.unit),
                format!("{:.3e}", t.error.rms),
                format!("{:.3e}", t.error.last),
                t.time_in_stack
            );
        }
        let w = width(&mut self.joint_rates.iter().map(|r| r.joint.as_str()), 10);
        let _ = writeln!(
            s,
            "\n{:<w$} {:>12} {:>12} {:>12} {:>8}",
            "joint", "peak [r/s]", "rms [r/s]", "limit [r/s]", "peak %"
        );
        for r in &self.joint_rates {
            let _ = writeln!(
                s,
                "{:<w$} {:>12.4} {:>12.4} {:>12.4} {:>7.1}%",
                r.joint,
                r.peak,
                r.rms,
                r.limit,
                100.0 * r.peak / r.limit
            );
        }
        let _ = writeln!(s);
        let _ = writeln!(s, "reorderings            {}", self.reorderings);
        let _ = writeln!(s, "contacts               {}", self.contacts);
        let _ = writeln!(s, "velocity-limited ticks {}", self.velocity_limited_ticks);
        let _ = writeln!(s, "position-limited ticks {}", self.position_limited_ticks);
        self.lag_lines(&mut s);
        let _ = writeln!(
            s,
            "\n{:<12} {:>8} {:>12} {:>10} {:>7}",
            "stage", "calls", "median [µs]", "total [s]", "share"
        );
        let st = &self.stages;
        for (name, t) in [
            ("controller", &st.controller),
            ("physics", &st.physics),
            ("recording", &st.recording),
        ] {
            let _ = writeln!(
                s,
                "{name:<12} {:>8} {:>12.2} {:>10.4} {:>6.1}%",
                t.calls,
                t.median_us,
                t.total_s,
                100.0 * t.share
            );
        }
        let _ = writeln!(
            s,
            "{:<12} {:>8} {:>12} {:>10.4} {:>6.1}%",
            "rest",
            "",
            "",
            st.rest_s,
            100.0 * st.rest_share
        );
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "simulated {:.3} s ({} ticks) in {:.3} s wall: {:.1}x real time",
            self.simulated_time, self.ticks, self.wall_time, self.real_time_factor
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::StepTimes;

    #[test]
    fn the_histogram_median_is_within_its_bin_of_the_sorted_median() {
        let times: Vec<f64> = (0..1001)
            .map(|i| 1e-6 * (1.0 + (i * 37 % 1001) as f64))
            .collect();
        let mut h = StepTimes::new();
        for &t in &times {
            h.add(t);
        }
        let mut sorted = times.clone();
        sorted.sort_by(f64::total_cmp);
        let exact = sorted[sorted.len() / 2];
        let got = h.median();
        assert!((got / exact - 1.0).abs() < 0.012, "{got} vs {exact}");
        h.add(f64::NAN);
        h.add(1e9);
        assert!(h.median().is_finite());
        assert_eq!(StepTimes::new().median(), 0.0);
    }
}
