//! A tick as the recorder keeps it between the loop's thread and the writer's: only its
//! numbers ([`TickData`]), copied out of the [`TickFrame`] into storage that is reused from
//! tick to tick, and the names and shapes of its tasks and points ([`Layout`]), which stay the
//! same from tick to tick and travel only when they change. The writer thread builds the
//! messages from the two (`Writer::fill` in lib.rs), so the loop's thread writes a few
//! hundred numbers a tick instead of updating seven messages' worth of scattered fields.

use control::{Region, TickFrame, TickRecord};
use kinematics::FrameId;
use nalgebra::{Isometry3, Point3};
use priority::TaskState;

/// The names and shapes of a tick's tasks and points: what its numbers are the numbers of.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Layout {
    /// The tasks in base order (`TickRecord::tasks`).
    pub tasks: Vec<TaskLayout>,
    /// The watched points' names (`TickRecord::points`).
    pub points: Vec<String>,
}

/// One task's name, kind, unit and signals.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct TaskLayout {
    pub name: String,
    pub kind: &'static str,
    pub unit: &'static str,
    pub signals: Vec<SignalLayout>,
}

/// One signal: its name and where its values lie in [`TickData::signals`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SignalLayout {
    pub name: &'static str,
    pub start: usize,
    pub len: usize,
}

impl SignalLayout {
    /// Its values in `signals` ([`TickData::signals`]).
    pub fn values<'a>(&self, signals: &'a [f64]) -> &'a [f64] {
        &signals[self.start..self.start + self.len]
    }
}

/// The same `&'static str`: the same pointer and length at once (the usual case, both from the
/// same literal), else the same text.
fn same_static(a: &'static str, b: &'static str) -> bool {
    (std::ptr::eq(a.as_ptr(), b.as_ptr()) && a.len() == b.len()) || a == b
}

impl Layout {
    /// The layout of `rec`.
    pub fn of(rec: &TickRecord) -> Layout {
        let mut start = 0;
        let tasks = rec
            .tasks
            .iter()
            .map(|t| TaskLayout {
                name: t.name.clone(),
                kind: t.kind,
                unit: t.unit,
                signals: t
                    .signals
                    .iter()
                    .map(|s| {
                        let layout = SignalLayout {
                            name: s.name,
                            start,
                            len: s.values.len(),
                        };
                        start += s.values.len();
                        layout
                    })
                    .collect(),
            })
            .collect();
        Layout {
            tasks,
            points: rec.points.iter().map(|p| p.name.clone()).collect(),
        }
    }

    /// Whether `rec` has this layout.
    pub fn matches(&self, rec: &TickRecord) -> bool {
        self.tasks.len() == rec.tasks.len()
            && self.points.len() == rec.points.len()
            && self.tasks.iter().zip(&rec.tasks).all(|(l, t)| {
                l.signals.len() == t.signals.len()
                    && same_static(l.kind, t.kind)
                    && same_static(l.unit, t.unit)
                    && l.name == t.name
                    && l.signals
                        .iter()
                        .zip(&t.signals)
                        .all(|(l, s)| l.len == s.values.len() && same_static(l.name, s.name))
            })
            && self
                .points
                .iter()
                .zip(&rec.points)
                .all(|(l, p)| *l == p.name)
    }
}

/// One task's numbers (`control::TaskRecord` without its names and signals).
#[derive(Clone, Copy, Debug)]
pub(crate) struct TaskNumbers {
    pub dims: usize,
    pub in_stack: bool,
    pub rank: Option<usize>,
    pub region: Region,
    pub cost: f64,
    pub error: f64,
    pub residual: f64,
    pub state: Option<TaskState>,
    pub scale: f64,
}

/// One watched point's numbers (`control::PointRecord` without its name).
#[derive(Clone, Copy, Debug)]
pub(crate) struct PointNumbers {
    pub position: Point3<f64>,
    pub distance: f64,
    pub nearest: Option<usize>,
    pub closest: Point3<f64>,
    pub region: Region,
}

/// The numbers of one tick, in storage reused from tick to tick: once a slot has held a tick,
/// filling it again allocates nothing unless the tick is larger (more tasks, points, signal
/// values or joints than any tick before; room for every task in the stack and for the whole
/// of F's storage is made at the first fill).
#[derive(Debug, Default)]
pub(crate) struct TickData {
    /// Log time (ns).
    pub ns: u64,
    /// World pose of each recorded chain frame.
    pub frames: Vec<Isometry3<f64>>,
    pub obstacles: Vec<Isometry3<f64>>,
    pub q: Vec<f64>,
    pub qdot_measured: Vec<f64>,
    pub qdot_applied: Vec<f64>,
    pub qdot_cmd: Vec<f64>,
    pub qdot_solver: Vec<f64>,
    pub velocity_scale: f64,
    pub position_limited: Vec<bool>,
    pub saturated: Vec<bool>,
    pub acceleration_scale: f64,
    pub transition: f64,
    pub tasks: Vec<TaskNumbers>,
    /// Every task's signal values, in task then signal order ([`SignalLayout::start`]).
    pub signals: Vec<f64>,
    pub order: Vec<usize>,
    pub order_changed: bool,
    pub points: Vec<PointNumbers>,
    /// Rows (= columns) of F; 0 when the solver computed none.
    pub f_rows: usize,
    /// F's storage, column by column: `f_rows` columns of `f_stride` values, F's column the
    /// first `f_rows` of each.
    pub f: Vec<f64>,
    pub f_stride: usize,
    /// The layout from this tick on, when it differs from the previous tick's.
    pub layout: Option<Box<Layout>>,
}

fn copy<T: Copy>(dst: &mut Vec<T>, src: &[T]) {
    dst.clear();
    dst.extend_from_slice(src);
}

impl TickData {
    /// Copies `tick`'s numbers at log time `ns`, the poses of `frames`. `layout` is the layout
    /// of the ticks filled so far (none before the first): when `tick` has another, it
    /// becomes `tick`'s and goes with this tick's numbers.
    ///
    /// Panics when the stack order names a task the record does not have.
    pub fn fill(
        &mut self,
        tick: &TickFrame,
        ns: u64,
        frames: &[FrameId],
        layout: &mut Option<Layout>,
    ) {
        let rec = tick.record;
        self.ns = ns;
        self.frames.clear();
        self.frames
            .extend(frames.iter().map(|&f| *tick.kinematics.frame_pose(f)));
        copy(&mut self.obstacles, tick.obstacle_poses);
        copy(&mut self.q, tick.q);
        copy(&mut self.qdot_measured, tick.qdot_measured);
        copy(&mut self.qdot_applied, tick.qdot_applied);
        copy(&mut self.qdot_cmd, rec.qdot_cmd.as_slice());
        copy(&mut self.qdot_solver, rec.qdot_solver.as_slice());
        self.velocity_scale = rec.velocity_scale;
        copy(&mut self.position_limited, &rec.position_limited);
        copy(&mut self.saturated, &rec.saturated);
        self.acceleration_scale = rec.acceleration_scale;
        self.transition = rec.transition;
        self.tasks.clear();
        self.tasks.extend(rec.tasks.iter().map(|t| TaskNumbers {
            dims: t.dims,
            in_stack: t.in_stack,
            rank: t.rank,
            region: t.region,
            cost: t.cost,
            error: t.error,
            residual: t.residual,
            state: t.state,
            scale: t.scale,
        }));
        self.signals.clear();
        for s in rec.tasks.iter().flat_map(|t| &t.signals) {
            self.signals.extend_from_slice(&s.values);
        }
        assert!(
            rec.order.iter().all(|&i| i < rec.tasks.len()),
            "the stack order names a task the record does not have"
        );
        // Room for every task in the stack, so a later, longer order does not grow it.
        self.order.clear();
        self.order.reserve(rec.tasks.len());
        self.order.extend_from_slice(&rec.order);
        self.order_changed = rec.order_changed;
        self.points.clear();
        self.points.extend(rec.points.iter().map(|p| PointNumbers {
            position: p.position,
            distance: p.distance,
            nearest: p.nearest,
            closest: p.closest,
            region: p.region,
        }));
        // F's columns whole, the storage's rows below F's included: one copy. Room for the
        // whole storage, so a larger F later does not grow it.
        self.f_rows = rec.f().map_or(0, |f| f.nrows());
        self.f_stride = rec.f_storage.nrows();
        self.f.clear();
        self.f.reserve(rec.f_storage.len());
        self.f
            .extend_from_slice(&rec.f_storage.as_slice()[..self.f_rows * self.f_stride]);
        if layout.as_ref().is_some_and(|l| l.matches(rec)) {
            self.layout = None;
        } else {
            let new = Layout::of(rec);
            self.layout = Some(Box::new(new.clone()));
            *layout = Some(new);
        }
    }

    /// Row `r` of F.
    pub fn f_row(&self, r: usize) -> impl Iterator<Item = f64> + '_ {
        (0..self.f_rows).map(move |j| self.f[j * self.f_stride + r])
    }
}
