//! One full control tick: kinematics, tasks, costs, reordering and the prioritized solve, for
//! the seed stack (end-effector, elevation, and the control points) with one obstacle.

use control::{Controller, ControllerConfig, Policy, TimeLaw, Trajectory};
use criterion::{Criterion, criterion_group, criterion_main};
use fixtures::Ball;
use nalgebra::{Point3, Vector3};
use priority::SolverKind;
use std::hint::black_box;

/// Benchmarks `controller`'s tick along its own command (q += q_dot dt), so every tick is one
/// of a real run along the circle; the run restarts from q0 after its 9 s.
fn follow(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    controller: &mut Controller,
    ball: &Ball,
) {
    let q0 = fixtures::Q0;
    let (mut t, mut q) = (0.0, q0);
    group.bench_function(name, |b| {
        b.iter(|| {
            let r = controller.step(black_box(t), black_box(&q), ball).unwrap();
            for (qi, v) in q.iter_mut().zip(r.qdot_cmd.iter()) {
                *qi += v * 1e-3;
            }
            t += 1e-3;
            if t > 9.0 {
                t = 0.0;
                q = q0;
            }
        })
    });
}

fn bench(c: &mut Criterion) {
    let chain = fixtures::lwr4();
    let start = Point3::new(0.2103, -0.0572, 1.0378);
    let circle = Trajectory::circle_through(
        start,
        0.15,
        Vector3::x(),
        Vector3::new(0.0, -1.0, 1.0),
        TimeLaw::Quintic { duration: 8.0 },
    )
    .unwrap();
    // Beside the elbow: the elbow is dangerous, so every policy has a collision task in the stack.
    let ball = Ball {
        centre: Point3::new(0.4226, 0.0512, 0.5664),
        radius: 0.04,
    };
    let mut group = c.benchmark_group("control_tick");
    // The seed stack's first entry again with only the position and velocity limits (no
    // acceleration band: the box rarely binds), beside the default (LWR4 acceleration limits).
    for (name, limits) in [
        (
            "seed_report_points_on_danger_tpm_limits_off",
            control::LimitsSpec::none(),
        ),
        (
            "seed_report_points_on_danger_tpm_limits_on",
            control::LimitsSpec::lwr4(),
        ),
    ] {
        let cfg = ControllerConfig {
            policy: Policy::OnDanger,
            control_points: control::ControlPointSpec::report_set(),
            limits,
            ..ControllerConfig::default()
        };
        let mut controller = Controller::new(chain.clone(), cfg, circle.clone()).unwrap();
        follow(&mut group, name, &mut controller, &ball);
    }
    // The report's stack with joint centring below it (scenes/far.toml's `posture_gain`): the
    // bounded solve's rest task, n identity rows in every solve.
    let cfg = ControllerConfig {
        policy: Policy::OnDanger,
        control_points: control::ControlPointSpec::report_set(),
        posture_gain: 0.5,
        ..ControllerConfig::default()
    };
    let mut controller = Controller::new(chain.clone(), cfg, circle.clone()).unwrap();
    follow(
        &mut group,
        "seed_report_points_posture_on_danger_tpm",
        &mut controller,
        &ball,
    );
    // The report's stack with a pose task (position and orientation, 6 rows) for the position
    // task: issue 12's pose-task tick.
    let d = ControllerConfig::default();
    let pose_stack = vec![
        control::TaskSpec::Pose {
            name: "pose".into(),
            link: None,
            offset: None,
            kp: d.kp_ee,
            kp_orientation: d.kp_ee,
            orientation: control::OrientationTarget::HoldStart,
        },
        control::TaskSpec::Elevation {
            name: "elevation".into(),
            from: None,
            to: None,
            kp: d.kp_elevation,
        },
    ];
    let cfg = ControllerConfig {
        policy: Policy::OnDanger,
        control_points: control::ControlPointSpec::report_set(),
        tasks: Some(pose_stack),
        ..ControllerConfig::default()
    };
    let mut controller = Controller::new(chain.clone(), cfg, circle.clone()).unwrap();
    follow(
        &mut group,
        "pose_task_on_danger_tpm",
        &mut controller,
        &ball,
    );
    for (name, policy, solver, points) in [
        (
            "seed_report_points_on_danger_tpm",
            Policy::OnDanger,
            SolverKind::Tpm,
            control::ControlPointSpec::report_set(),
        ),
        (
            "seed_report_points_always_tpm",
            Policy::Always,
            SolverKind::Tpm,
            control::ControlPointSpec::report_set(),
        ),
        (
            "default_points_always_tpm",
            Policy::Always,
            SolverKind::Tpm,
            control::ControlPointSpec::default_set(),
        ),
        (
            "default_points_always_ss",
            Policy::Always,
            SolverKind::SicilianoSlotine,
            control::ControlPointSpec::default_set(),
        ),
    ] {
        let cfg = ControllerConfig {
            policy,
            solver,
            control_points: points,
            ..ControllerConfig::default()
        };
        let mut controller = Controller::new(chain.clone(), cfg, circle.clone()).unwrap();
        follow(&mut group, name, &mut controller, &ball);
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
