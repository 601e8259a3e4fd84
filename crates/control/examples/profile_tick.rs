//! One lap (9,000 ticks, 9 s at 1 kHz) of the tick bench's run, for instruction counts that
//! do not depend on the machine's load:
//!
//! ```text
//! cargo build --release -p tpm-control --example profile_tick
//! valgrind --tool=callgrind --toggle-collect='*Controller*step*' \
//!     target/release/examples/profile_tick on
//! ```
//!
//! (instructions in `Controller::step` / 9,000 = a tick's). The cases are the tick bench's: the
//! report's control points under on-danger with the position and velocity limits only (`off`)
//! or with the LWR4's acceleration limits (`on`), the same under always (`always`), and the
//! default point set (with the forearm segment) under always (`default`), and `on` with a pose
//! task (position and orientation) for the position task (`pose`) or with scenes/far.toml's
//! joint centring below the stack (`posture`, `posture_gain = 0.5`). It prints the sum of
//! the first joint's command, which changes when the arithmetic does.

use control::{
    ControlPointSpec, Controller, ControllerConfig, LimitsSpec, OrientationTarget, Policy,
    TaskSpec, TimeLaw, Trajectory,
};
use fixtures::Ball;
use nalgebra::{Point3, Vector3};

fn main() {
    let case = std::env::args().nth(1).unwrap_or_else(|| "on".into());
    let (limits, policy, points) = match case.as_str() {
        "off" => (
            LimitsSpec::none(),
            Policy::OnDanger,
            ControlPointSpec::report_set(),
        ),
        "on" | "posture" => (
            LimitsSpec::lwr4(),
            Policy::OnDanger,
            ControlPointSpec::report_set(),
        ),
        "always" => (
            LimitsSpec::lwr4(),
            Policy::Always,
            ControlPointSpec::report_set(),
        ),
        "default" | "pose" => (
            LimitsSpec::lwr4(),
            if case == "pose" {
                Policy::OnDanger
            } else {
                Policy::Always
            },
            if case == "pose" {
                ControlPointSpec::report_set()
            } else {
                ControlPointSpec::default_set()
            },
        ),
        other => {
            eprintln!(
                "error: unknown case `{other}`: expected off, on, always, default, pose or posture"
            );
            std::process::exit(2);
        }
    };
    // The tick bench's circle and ball (crates/control/benches/tick.rs).
    let circle = Trajectory::circle_through(
        Point3::new(0.2103, -0.0572, 1.0378),
        0.15,
        Vector3::x(),
        Vector3::new(0.0, -1.0, 1.0),
        TimeLaw::Quintic { duration: 8.0 },
    )
    .expect("a valid circle");
    let ball = Ball {
        centre: Point3::new(0.4226, 0.0512, 0.5664),
        radius: 0.04,
    };
    let d = ControllerConfig::default();
    let tasks = (case == "pose").then(|| {
        vec![
            TaskSpec::Pose {
                name: "pose".into(),
                link: None,
                offset: None,
                kp: d.kp_ee,
                kp_orientation: d.kp_ee,
                orientation: OrientationTarget::HoldStart,
            },
            TaskSpec::Elevation {
                name: "elevation".into(),
                from: None,
                to: None,
                kp: d.kp_elevation,
            },
        ]
    });
    let config = ControllerConfig {
        policy,
        control_points: points,
        limits,
        tasks,
        posture_gain: if case == "posture" { 0.5 } else { 0.0 },
        ..d
    };
    let mut controller =
        Controller::new(fixtures::lwr4(), config, circle).expect("a valid controller");
    let (mut t, mut q, mut sum) = (0.0, fixtures::Q0, 0.0);
    for _ in 0..9000 {
        let r = controller.step(t, &q, &ball).expect("a tick");
        for (qi, v) in q.iter_mut().zip(r.qdot_cmd.iter()) {
            *qi += v * 1e-3;
        }
        sum += r.qdot_cmd[0];
        t += 1e-3;
    }
    println!("{sum}");
}
