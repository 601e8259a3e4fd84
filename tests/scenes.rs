//! The seed scenes of §4, run on the Rapier arm with both insertion policies, each asserting
//! what the report says the scene shows. Thresholds are stated beside each assertion.

use control::{FIRST_CP, Policy, Region};
use sim::{PhysicsMode, Prepared, RunOptions, Scene, Summary, TickFrame};
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// What the tests look at, tick by tick.
#[derive(Default)]
struct Trace {
    t: Vec<f64>,
    q: Vec<Vec<f64>>,
    ee_error: Vec<f64>,
    /// (region, in_stack) of the elbow task.
    elbow: Vec<(Region, bool)>,
    /// Minimum distance over all points this tick.
    min_distance: Vec<f64>,
    /// Any point outside the safe region.
    any_unsafe: Vec<bool>,
}

impl Trace {
    /// The smallest distance of the run, over all points and ticks.
    fn smallest_distance(&self) -> f64 {
        self.min_distance
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min)
    }
}

fn run(scene: &str, policy: Policy, physics: PhysicsMode) -> (Summary, Trace) {
    run_with(scene, policy, physics, None)
}

/// [`run`] with a reordering blend of `transition` seconds (0: instant; `None`: the scene's).
fn run_with(
    scene: &str,
    policy: Policy,
    physics: PhysicsMode,
    transition: Option<f64>,
) -> (Summary, Trace) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(scene);
    let scene = Scene::load(&path).expect("seed scene loads");
    let options = RunOptions {
        policy: Some(policy),
        physics: Some(physics),
        record: false,
        transition,
        ..RunOptions::default()
    };
    let mut prepared = Prepared::new(scene, &options).expect("seed scene is valid");
    let mut trace = Trace::default();
    let stop = AtomicBool::new(false);
    let summary = sim::run(
        &mut prepared,
        &stop,
        &mut |_, _| {},
        &mut |f: &TickFrame| {
            let r = f.record;
            trace.t.push(f.t);
            trace.q.push(f.q.to_vec());
            trace.ee_error.push(r.tasks[0].error);
            let elbow = &r.tasks[FIRST_CP];
            assert_eq!(elbow.name, "elbow");
            trace.elbow.push((elbow.region, elbow.in_stack));
            trace.min_distance.push(
                r.points
                    .iter()
                    .map(|p| p.distance)
                    .fold(f64::INFINITY, f64::min),
            );
            trace
                .any_unsafe
                .push(r.points[1..].iter().any(|p| p.region != Region::Safe));
        },
    )
    .expect("run completes");
    (summary, trace)
}

const POLICIES: [Policy; 2] = [Policy::Always, Policy::OnDanger];

/// §4.1: the far ball never brings a control point into the dangerous region, and the
/// end-effector tracks the circle: below 1 mm throughout.
#[test]
fn far_obstacle_leaves_every_point_safe_and_the_path_tracked() {
    for policy in POLICIES {
        let (s, trace) = run("far.toml", policy, PhysicsMode::Rapier);
        assert!(
            !trace.any_unsafe.iter().any(|&u| u),
            "{policy:?}: a control point left the safe region"
        );
        assert!(
            s.task_error("end_effector").max < 1e-3,
            "{policy:?}: end-effector error {} m",
            s.task_error("end_effector").max
        );
        assert_eq!(s.contacts, 0);
    }
}

/// §4.2: the elbow starts in the dangerous region; the on-danger policy has its task in the
/// stack from the first tick and removes it when the elbow leaves; the always policy reorders
/// no more often; nothing touches the ball.
#[test]
fn near_obstacle_inserts_and_removes_the_elbow_task() {
    let (always, _) = run("near.toml", Policy::Always, PhysicsMode::Rapier);
    let (on_danger, trace) = run("near.toml", Policy::OnDanger, PhysicsMode::Rapier);
    assert_eq!(
        trace.elbow[0],
        (Region::Dangerous, true),
        "the elbow starts dangerous, its task in the stack"
    );
    let removed = trace
        .elbow
        .iter()
        .position(|&(_, in_stack)| !in_stack)
        .expect("the elbow task is removed");
    assert_ne!(
        trace.elbow[removed].0,
        Region::Dangerous,
        "removed only once out of the dangerous region"
    );
    assert!(
        always.reorderings <= on_danger.reorderings,
        "{} > {}",
        always.reorderings,
        on_danger.reorderings
    );
    assert_eq!(always.contacts + on_danger.contacts, 0);
}

/// §4.3: the ball on the circle forces the end-effector off the path (error above 5 cm at
/// its worst, against below 1 mm in the far scene) and it returns to the path: below 1 mm at
/// the end, with no contact.
#[test]
fn on_path_obstacle_is_skirted_and_the_error_recovered() {
    for policy in POLICIES {
        let (s, trace) = run("on-path.toml", policy, PhysicsMode::Rapier);
        let worst = trace.ee_error.iter().cloned().fold(0.0, f64::max);
        let at = trace.ee_error.iter().position(|&e| e == worst).unwrap();
        assert!(
            worst > 0.05,
            "{policy:?}: the ball should block the path (worst error {worst} m)"
        );
        assert!(
            trace.t[at] > 1.0 && trace.t[at] < 7.0,
            "{policy:?}: worst error at t = {}",
            trace.t[at]
        );
        assert!(
            s.task_error("end_effector").last < 1e-3,
            "{policy:?}: final error {} m",
            s.task_error("end_effector").last
        );
        assert_eq!(s.contacts, 0, "{policy:?}: contact");
    }
}

/// §4.4: among two and three balls on a point-to-point path, no contact and every point's
/// distance stays above D.
#[test]
fn cluttered_scenes_keep_every_point_above_the_critical_distance() {
    for scene in ["cluttered-2.toml", "cluttered-3.toml"] {
        for policy in POLICIES {
            let (s, trace) = run(scene, policy, PhysicsMode::Rapier);
            let min = trace.smallest_distance();
            assert!(min > 0.1, "{scene} {policy:?}: minimum distance {min} m");
            assert_eq!(s.contacts, 0, "{scene} {policy:?}: contact");
        }
    }
}

/// §4.4 as `tpm report` checks it, with the report's instant switch at a reordering: the
/// smallest distance over all points is below d for less than 10 % of the run (the report's
/// "rarely") and stays above D. (With the 0.1 s blend a collision task that enters the stack
/// takes effect only gradually, and the forearm stays inside d for longer: README, §4.)
#[test]
fn cluttered_scenes_rarely_go_below_d_under_the_reports_instant_switch() {
    for scene in ["cluttered-2.toml", "cluttered-3.toml"] {
        let (s, trace) = run_with(scene, Policy::OnDanger, PhysicsMode::Rapier, Some(0.0));
        let below = trace.min_distance.iter().filter(|&&d| d < 0.2).count();
        let fraction = below as f64 / trace.min_distance.len() as f64;
        let min = trace.smallest_distance();
        eprintln!(
            "{scene}: below d {:.2} % of the time, minimum {min:.4} m",
            100.0 * fraction
        );
        assert!(
            fraction < 0.1,
            "{scene}: below d {:.1} % of the time",
            100.0 * fraction
        );
        assert!(min > 0.1, "{scene}: minimum distance {min} m");
        assert_eq!(s.contacts, 0, "{scene}: contact");
    }
}

/// The Rapier arm, with gravity on, follows the joint trajectory of the exact integration of
/// the same scene within 0.02 rad at every tick.
#[test]
fn physics_run_stays_close_to_the_ideal_run() {
    for scene in ["near.toml", "cluttered-3.toml"] {
        let (_, rapier) = run(scene, Policy::OnDanger, PhysicsMode::Rapier);
        let (_, ideal) = run(scene, Policy::OnDanger, PhysicsMode::None);
        assert_eq!(rapier.q.len(), ideal.q.len());
        let worst = rapier
            .q
            .iter()
            .zip(&ideal.q)
            .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
            .fold(0.0, f64::max);
        eprintln!("{scene}: Rapier vs ideal, worst joint difference {worst:.2e} rad");
        assert!(worst < 0.02, "{scene}: joints {worst} rad apart");
    }
}
