//! The control tick allocates nothing on the heap after `Controller::new`.

mod common;

use alloc_count::allocations_in;
use common::{Q0, Spheres, lwr4, point_at, seed_circle};
use control::{Controller, ControllerConfig, Policy};
use priority::SolverKind;

#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

/// The counter is one for the process: the tests of this file take turns.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Both policies and both solvers, with and without `posture_gain`'s joint centring, an
/// obstacle beside the elbow that brings tasks in and out, and a target that drives joints into
/// their limits: 9,000 ticks (the lap), zero allocations.
#[test]
fn a_tick_allocates_nothing() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let chain = lwr4();
    let elbow = point_at(&chain, "link_4", [0.0; 3], &Q0);
    let ball = Spheres::one([elbow.x + 0.13, elbow.y - 0.075, elbow.z - 0.15], 0.04);
    let settings = [SolverKind::Tpm, SolverKind::SicilianoSlotine]
        .into_iter()
        .flat_map(|s| [Policy::Always, Policy::OnDanger].map(|p| (s, p)))
        .flat_map(|(s, p)| [0.0, 2.0].map(|g| (s, p, g)));
    for (solver, policy, posture_gain) in settings {
        let cfg = ControllerConfig {
            policy,
            solver,
            posture_gain,
            ..ControllerConfig::default()
        };
        let dt = cfg.dt;
        let mut c = Controller::new(chain.clone(), cfg, seed_circle(&chain, &Q0)).unwrap();
        let mut q = Q0.to_vec();
        assert_eq!(
            allocations_in(|| drop(std::hint::black_box(Box::new(1.0)))),
            1,
            "the counter counts"
        );
        let mut order_changes = 0;
        let mut statuses = [0usize; 2];
        let count = allocations_in(|| {
            for k in 0..9000 {
                let r = c.step(k as f64 * dt, &q, &ball).unwrap();
                order_changes += usize::from(r.order_changed);
                let limited = r.position_limited.iter().any(|&l| l);
                assert_eq!(r.status.position_limited(), limited);
                assert_eq!(r.status.velocity_scaled(), r.velocity_scale < 1.0);
                statuses[usize::from(limited)] += 1;
                for (qi, v) in q.iter_mut().zip(r.qdot_cmd.iter()) {
                    *qi += v * dt;
                }
            }
        });
        assert_eq!(
            count, 0,
            "{solver:?} {policy:?} posture_gain {posture_gain}: {count} allocations"
        );
        assert!(
            posture_gain > 0.0 || (statuses[0] > 0 && statuses[1] > 0),
            "the run should have nominal and position-limited ticks: {statuses:?}"
        );
        if policy == Policy::OnDanger {
            assert!(
                order_changes > 0,
                "{solver:?} posture_gain {posture_gain}: the run should insert and remove tasks"
            );
        }
    }
}

/// The declared stack with every task type (pose, orientation, elevation, posture, joint
/// centering) and the collision tasks, with a target streamed to the pose and the posture
/// every tick: no allocation either.
#[test]
fn every_task_type_and_streamed_targets_allocate_nothing() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    use control::{OrientationTarget, TaskSpec, TaskTarget};
    use nalgebra::{Rotation3, Vector3};
    let chain = lwr4();
    let elbow = point_at(&chain, "link_4", [0.0; 3], &Q0);
    let ball = Spheres::one([elbow.x + 0.13, elbow.y - 0.075, elbow.z - 0.15], 0.04);
    let cfg = ControllerConfig {
        tasks: Some(vec![
            TaskSpec::Pose {
                name: "pose".into(),
                link: None,
                offset: None,
                kp: 4.0,
                kp_orientation: 4.0,
                orientation: OrientationTarget::HoldStart,
            },
            TaskSpec::Orientation {
                name: "wrist".into(),
                link: Some("link_5".into()),
                kp: 1.0,
                orientation: OrientationTarget::rpy_waypoints(
                    &[[0.0, 0.0, 0.0], [0.2, 0.1, 0.0]],
                    &[2.0],
                )
                .unwrap(),
            },
            TaskSpec::Elevation {
                name: "elevation".into(),
                from: None,
                to: None,
                kp: 2.0,
            },
            TaskSpec::Posture {
                name: "posture".into(),
                joints: Some(vec!["joint_3".into(), "joint_7".into()]),
                q: None,
                kp: 1.0,
            },
            TaskSpec::JointCentering {
                name: "centering".into(),
                kp: 0.5,
            },
        ]),
        policy: Policy::OnDanger,
        ..ControllerConfig::default()
    };
    let dt = cfg.dt;
    let start = point_at(&chain, "flange", [0.0; 3], &Q0);
    let mut c = Controller::new(chain.clone(), cfg, seed_circle(&chain, &Q0)).unwrap();
    let mut q = Q0.to_vec();
    let rotation = Rotation3::identity();
    let mut count = 0;
    for k in 0..3000 {
        let t = k as f64 * dt;
        let velocity = Vector3::new(0.0, 0.02, 0.0);
        let set = allocations_in(|| {
            c.set_target(
                "pose",
                TaskTarget::Pose {
                    position: start + velocity * t,
                    velocity,
                    rotation,
                    angular_velocity: Vector3::zeros(),
                },
            )
            .unwrap();
            c.set_target("posture", TaskTarget::Joints(&[0.1, 0.2 * t.sin()]))
                .unwrap();
        });
        let step = allocations_in(|| {
            c.step(t, &q, &ball).unwrap();
        });
        assert_eq!(
            set + step,
            0,
            "tick {k}: set_target {set}, step {step} allocations"
        );
        count += set + step;
        for (qi, v) in q.iter_mut().zip(c.record().qdot_cmd.iter()) {
            *qi += v * dt;
        }
    }
    assert_eq!(count, 0, "{count} allocations");
    assert_eq!(
        c.record().tasks.len(),
        8,
        "five declared tasks and three control points"
    );
}
