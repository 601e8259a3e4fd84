//! The acceleration band inside the bounded solve: a tight acceleration limit around the
//! previous command is part of the box SNS solves in (it saturates joints and scales the top
//! task, which a band applied after the solve never could), and the scaled top task keeps the
//! direction of the change it asks for. The end-effector's rate is measured by central finite
//! differences of the forward kinematics, not with the controller's Jacobian.

mod common;

use common::{Q0, Spheres, lwr4, point_at, seed_circle};
use control::{Controller, ControllerConfig, LimitsSpec, Policy, TaskTarget};
use nalgebra::{Point3, Vector3};

/// rad/s^2 on every joint: the end-effector's target below asks for far more in one tick.
const A: f64 = 1.0;
const DT: f64 = 0.001;

fn controller() -> Controller {
    let config = ControllerConfig {
        policy: Policy::OnDanger,
        limits: LimitsSpec {
            acceleration: Some(vec![A; 7]),
            jerk: None,
        },
        dt: DT,
        ..ControllerConfig::default()
    };
    Controller::new(lwr4(), config, seed_circle(&lwr4(), &Q0)).unwrap()
}

fn ee(q: &[f64]) -> Point3<f64> {
    point_at(&lwr4(), "flange", [0.0; 3], q)
}

/// `J(q) u` by central differences along u.
fn ee_rate(q: &[f64], u: &[f64]) -> Vector3<f64> {
    let eps = 1e-3;
    let at = |s: f64| -> Vec<f64> { q.iter().zip(u).map(|(q, u)| q + s * u).collect() };
    (ee(&at(eps)) - ee(&at(-eps))) / (2.0 * eps)
}

fn angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (a.dot(b) / (a.norm() * b.norm())).clamp(-1.0, 1.0).acos()
}

#[test]
fn the_acceleration_band_is_part_of_the_box_the_stack_is_solved_in() {
    let mut c = controller();
    let target = ee(&Q0) + Vector3::new(0.0, 0.05, -0.05);
    c.set_target(
        "end_effector",
        TaskTarget::Point {
            position: target,
            velocity: Vector3::zeros(),
        },
    )
    .unwrap();
    let r = c.step(0.0, &Q0, &Spheres::default()).unwrap();
    // From rest: every joint within A h of zero.
    for (j, u) in r.qdot_cmd.iter().enumerate() {
        assert!(u.abs() <= A * DT * (1.0 + 1e-12), "joint {j}: {u}");
    }
    // The solve itself met the band: joints held at its edges, the top task scaled.
    assert!(r.saturated.iter().any(|&s| s), "{:?}", r.saturated);
    let scale = r.task("end_effector").unwrap().scale;
    assert!(scale > 0.0 && scale < 0.1, "end-effector scale {scale}");
    assert_eq!(
        r.acceleration_scale, 1.0,
        "nothing is scaled after the solve"
    );
}

/// The end-effector's rate changes along the change its target asks for, `b - J u_{t-1}`, only
/// shorter: from rest at the first tick, and from a moving command (the arm first holds its
/// end-effector while the elevation task turns it, until a tick whose command is the unbounded
/// solution, so that the solve's base is that command; then the target jumps 7 cm).
#[test]
fn a_top_task_infeasible_inside_a_tight_acceleration_box_keeps_its_direction() {
    let (rest, _) = direction_after_a_jump(false);
    assert!(rest < 1e-6, "from rest: the change turned by {rest} rad");
    let (moving, speed) = direction_after_a_jump(true);
    assert!(speed > 0.1, "the arm was not moving: {speed} rad/s");
    assert!(moving < 1e-6, "moving: the change turned by {moving} rad");
}

/// Holds the end-effector (if `moving`) until a tick sends the unbounded solution with a joint
/// faster than 0.1 rad/s, then asks for a point 7 cm away: the angle between the change of the
/// end-effector's rate and the change asked for at the jump, and the fastest joint before it.
fn direction_after_a_jump(moving: bool) -> (f64, f64) {
    let mut c = controller();
    let kp = c.config().kp_ee;
    let start = ee(&Q0);
    let mut q = Q0.to_vec();
    let mut previous = vec![0.0; 7];
    let speed = |u: &[f64]| u.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let target = |c: &mut Controller, at: Point3<f64>| {
        c.set_target(
            "end_effector",
            TaskTarget::Point {
                position: at,
                velocity: Vector3::zeros(),
            },
        )
        .unwrap()
    };
    let mut tick = 0;
    while moving && tick < 5000 {
        target(&mut c, start);
        let r = c.step(tick as f64 * DT, &q, &Spheres::default()).unwrap();
        previous = r.qdot_cmd.iter().copied().collect();
        let free = r.qdot_cmd == r.qdot_solver;
        for (qi, v) in q.iter_mut().zip(&previous) {
            *qi += v * DT;
        }
        tick += 1;
        if free && speed(&previous) > 0.1 {
            break;
        }
    }
    assert!(
        tick < 5000,
        "no tick sent the unbounded solution while moving"
    );
    let jump = start + Vector3::new(0.0, 0.05, -0.05);
    target(&mut c, jump);
    let r = c.step(tick as f64 * DT, &q, &Spheres::default()).unwrap();
    let u: Vec<f64> = r.qdot_cmd.iter().copied().collect();
    let scale = r.task("end_effector").unwrap().scale;
    assert!(scale < 0.1, "the target fits the box (scale {scale})");
    let wanted = kp * (jump - ee(&q)) - ee_rate(&q, &previous);
    let got = ee_rate(&q, &u) - ee_rate(&q, &previous);
    assert!(got.norm() < 0.1 * wanted.norm(), "not scaled down");
    (angle(&got, &wanted), speed(&previous))
}
