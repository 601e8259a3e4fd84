//! The pose and posture tasks in the kinematic closed loop (q += q_dot dt) on the LWR4.

mod common;

use common::{Q0, Spheres, closed_loop, lwr4, seed_circle};
use control::{
    Controller, ControllerConfig, LimitsSpec, OrientationTarget, Policy, TaskSpec, TaskTarget,
    Trajectory,
};
use nalgebra::{Point3, Vector3};

fn pose_stack() -> Vec<TaskSpec> {
    vec![
        TaskSpec::Pose {
            name: "flange".into(),
            link: None,
            offset: None,
            kp: 10.0,
            kp_orientation: 10.0,
            orientation: OrientationTarget::HoldStart,
        },
        TaskSpec::Elevation {
            name: "elevation".into(),
            from: None,
            to: None,
            kp: 2.0,
        },
    ]
}

/// The report's circle with a pose task instead of the position task (gains 10 1/s, damping
/// lambda_max 0.035: with the defaults, 4 1/s and 0.07, the damped 6-row block lags by up to
/// 1.9 mm): the flange keeps its start orientation within 1 degree while its origin tracks the
/// circle within 1 mm. The position task alone lets the flange turn (the contrast shows the
/// pose task is what holds it).
#[test]
fn pose_task_holds_the_flange_orientation_on_the_circle() {
    let chain = lwr4();
    let run = |tasks: Option<Vec<TaskSpec>>| {
        let cfg = ControllerConfig {
            tasks,
            policy: Policy::OnDanger,
            damping: priority::Damping::with_lambda_max(0.035),
            ..ControllerConfig::default()
        };
        let name = if cfg.tasks.is_some() {
            "flange"
        } else {
            "end_effector"
        };
        let (mut worst_position, mut worst_angle) = (0.0_f64, 0.0_f64);
        let mut start = None;
        let flange = chain.frame("flange").unwrap();
        let mut data = kinematics::KinematicsData::new(&chain);
        closed_loop(
            cfg,
            seed_circle(&chain, &Q0),
            &mut |_| Spheres::default(),
            9.0,
            |r, q| {
                worst_position = worst_position.max(r.task(name).unwrap().error);
                kinematics::forward_kinematics(&chain, &mut data, q);
                let rot = data.frame_pose(flange).rotation;
                let r0 = *start.get_or_insert(rot);
                worst_angle = worst_angle.max(r0.angle_to(&rot));
            },
        );
        (worst_position, worst_angle.to_degrees())
    };
    let (position, angle) = run(Some(pose_stack()));
    eprintln!("pose task: worst position error {position:e} m, flange turned {angle} deg");
    assert!(position < 1e-3, "pose task: position error {position} m");
    assert!(angle < 1.0, "pose task: flange turned {angle} deg");
    let (_, free_angle) = run(None);
    eprintln!("position task alone: flange turned {free_angle} deg");
    assert!(
        free_angle > 5.0,
        "position task alone: flange turned only {free_angle} deg"
    );
}

/// The report's stack as a declared one, with a posture task at the lowest priority if asked;
/// no acceleration limits. (With them the bounded solve works on the change of the command
/// wherever a band binds, `SnsSolver::solve_from`, whose damped solution is not the unbounded
/// one even with nothing saturated: the two runs would differ by history, not by the posture.)
fn report_with_posture(posture: bool) -> ControllerConfig {
    let mut specs = vec![
        TaskSpec::Position {
            name: "end_effector".into(),
            link: None,
            offset: None,
            kp: 4.0,
        },
        TaskSpec::Elevation {
            name: "elevation".into(),
            from: None,
            to: None,
            kp: 2.0,
        },
    ];
    if posture {
        specs.push(TaskSpec::Posture {
            name: "posture".into(),
            joints: None,
            q: Some(vec![0.0, -0.5, 0.0, -1.2, 1.0, 0.5, 0.8]),
            kp: 1.0,
        });
    }
    ControllerConfig {
        tasks: Some(specs),
        policy: Policy::Always,
        limits: LimitsSpec::none(),
        ..ControllerConfig::default()
    }
}

/// Runs `with` on the seed circle beside a ball near the elbow and, at every tick, `without` at
/// the same q: the worst difference of a task residual `without` has, over the ticks where no
/// limit bent either command, with the number of such ticks and the final q of `with`.
fn residual_difference(
    with: ControllerConfig,
    without: ControllerConfig,
) -> (usize, f64, Vec<f64>) {
    let chain = lwr4();
    let elbow = common::point_at(&chain, "link_4", [0.0; 3], &Q0);
    let ball = Spheres::one([elbow.x + 0.13, elbow.y - 0.075, elbow.z - 0.15], 0.04);
    let path = seed_circle(&chain, &Q0);
    let mut without = Controller::new(chain.clone(), without, path.clone()).unwrap();
    let mut with = Controller::new(chain, with, path).unwrap();
    let (mut compared, mut worst) = (0, 0.0_f64);
    let mut q = Q0.to_vec();
    for k in 0..9000 {
        let t = k as f64 * 1e-3;
        let a = with.step(t, &q, &ball).unwrap().clone();
        let b = without.step(t, &q, &ball).unwrap();
        let limited =
            a.position_limited.iter().any(|&l| l) || b.position_limited.iter().any(|&l| l);
        // Neither run bent by a limit (the bounded solve, the acceleration limits).
        let bent = |r: &control::TickRecord| {
            r.saturated.iter().any(|&s| s)
                || r.acceleration_scale < 1.0
                || r.tasks.iter().any(|t| t.scale < 1.0)
        };
        if !limited && !bent(&a) && !bent(b) && a.velocity_scale == 1.0 && b.velocity_scale == 1.0 {
            for tb in &b.tasks {
                let ta = a.task(&tb.name).unwrap();
                worst = worst.max((ta.residual - tb.residual).abs());
            }
            compared += 1;
        }
        for (qi, v) in q.iter_mut().zip(a.qdot_cmd.iter()) {
            *qi += v * 1e-3;
        }
    }
    (compared, worst, q)
}

/// A posture task at the lowest priority never disturbs the tasks above it: at every tick of a
/// run with it, a controller without it at the same q gives the higher tasks the same
/// residuals up to rounding (ticks where a joint limit acted differently are skipped).
#[test]
fn lowest_priority_posture_does_not_disturb_the_tasks_above() {
    let (compared, worst, q) =
        residual_difference(report_with_posture(true), report_with_posture(false));
    assert!(compared > 4000, "only {compared} ticks compared");
    assert!(
        worst < 1e-9,
        "a higher task's residual changed by {worst:e}"
    );
    let target = [0.0, -0.5, 0.0, -1.2, 1.0, 0.5, 0.8];
    let moved: f64 = q.iter().zip(target).map(|(a, b)| (a - b).powi(2)).sum();
    assert!(
        moved.sqrt() > 1e-3,
        "the posture task must be unsatisfied to test anything: {moved}"
    );
}

/// `posture_gain` (the joint-centering task as the bounded solve's rest, below the whole
/// stack) disturbs no task either; and with the end-effector held still it moves the joints
/// towards the middles of their ranges through the null space.
#[test]
fn posture_gain_centres_the_joints_in_what_the_stack_leaves_free() {
    let centred = |gain: f64| ControllerConfig {
        posture_gain: gain,
        ..report_with_posture(false)
    };
    let (compared, worst, _) = residual_difference(centred(2.0), centred(0.0));
    assert!(compared > 2000, "only {compared} ticks compared");
    assert!(worst < 1e-9, "a task's residual changed by {worst:e}");

    let chain = lwr4();
    let centre: Vec<f64> = chain
        .joints()
        .iter()
        .map(|j| j.limit.map_or(0.0, |l| 0.5 * (l.lower + l.upper)))
        .collect();
    let off_centre = |q: &[f64]| -> f64 {
        q.iter()
            .zip(&centre)
            .map(|(q, c)| (q - c).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let hold = Trajectory::Hold {
        at: common::point_at(&chain, "flange", [0.0; 3], &Q0),
    };
    let held = |gain: f64| {
        let mut worst = 0.0_f64;
        let q = closed_loop(
            centred(gain),
            hold.clone(),
            &mut |_| Spheres::default(),
            5.0,
            |r, _| {
                worst = worst.max(r.task("end_effector").unwrap().error);
            },
        );
        (off_centre(&q), worst)
    };
    let (start, (with, ee_with), (without, ee_without)) = (off_centre(&Q0), held(2.0), held(0.0));
    eprintln!(
        "off centre: q0 {start}, 5 s held with posture_gain 2: {with} (end-effector error {ee_with:e} m), without: {without} ({ee_without:e} m)"
    );
    // Without it the elevation task alone moves the arm (phi -> 0), less far from the centre.
    assert!(
        with < 0.9 * without && with < 0.9 * start,
        "{with} with against {without} without, {start} at q0"
    );
    assert!(
        ee_with < 1e-4,
        "centring moved the end-effector by {ee_with} m"
    );
}

/// A target streamed each tick (a point moving on a line): the end-effector follows it.
#[test]
fn a_streamed_target_is_followed() {
    let chain = lwr4();
    let start = common::point_at(&chain, "flange", [0.0; 3], &Q0);
    let mut c = Controller::new(
        chain,
        ControllerConfig::default(),
        Trajectory::Hold { at: start },
    )
    .unwrap();
    let mut q = Q0.to_vec();
    let velocity = Vector3::new(0.0, 0.05, 0.0);
    let mut worst = 0.0_f64;
    for k in 0..3000 {
        let t = k as f64 * 1e-3;
        let position = start + velocity * t;
        c.set_target("end_effector", TaskTarget::Point { position, velocity })
            .unwrap();
        let r = c.step(t, &q, &Spheres::default()).unwrap();
        if t > 0.5 {
            worst = worst.max(r.task("end_effector").unwrap().error);
        }
        for (qi, v) in q.iter_mut().zip(r.qdot_cmd.iter()) {
            *qi += v * 1e-3;
        }
    }
    assert!(worst < 1e-4, "streamed target: error {worst} m");
    let end = common::point_at(c.chain(), "flange", [0.0; 3], &q);
    assert!(
        (end - (start + velocity * 3.0)).norm() < 2e-3,
        "ended at {end:?}"
    );
    assert!(
        c.set_target(
            "elevation",
            TaskTarget::Point {
                position: Point3::origin(),
                velocity
            }
        )
        .is_err()
    );
    assert!(c.set_target("nope", TaskTarget::Joints(&[0.0])).is_err());
}
