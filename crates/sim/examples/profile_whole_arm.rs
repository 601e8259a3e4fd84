//! One lap (9,000 ticks) of the whole-arm tick bench's run (`benches/whole_arm.rs`: one point
//! per LWR4 link, parry distances to the seed scenes' three balls), for instruction counts:
//!
//! ```text
//! cargo build --release -p tpm-sim --example profile_whole_arm
//! valgrind --tool=callgrind --toggle-collect='*Controller*step*' \
//!     target/release/examples/profile_whole_arm always
//! ```
//!
//! (`always` or `on-danger`; instructions in `Controller::step` / 9,000 = a tick's). Prints the
//! sum of the first joint's command.

use control::{Controller, ControllerConfig, Policy};
use kinematics::{Chain, load_urdf};
use sim::{ArmGeometry, ObstacleSet, ObstacleShape, ObstacleSpec, whole_arm_points};

fn ball(name: &str, at: [f64; 3]) -> ObstacleSpec {
    ObstacleSpec::fixed(name, ObstacleShape::Ball { radius: 0.04 }, at)
}

fn main() {
    let policy = match std::env::args().nth(1).as_deref() {
        None | Some("always") => Policy::Always,
        Some("on-danger") => Policy::OnDanger,
        Some(other) => {
            eprintln!("error: unknown policy `{other}`: expected always or on-danger");
            std::process::exit(2);
        }
    };
    let robot = load_urdf(&fixtures::lwr4_path()).expect("the LWR4");
    let chain = Chain::from_robot(&robot, "link_0", "flange").expect("its chain");
    let arm = ArmGeometry::new(&robot, &chain).expect("its geometry");
    let specs = [
        ball("near", [0.3825, -0.0238, 0.4664]),
        ball("path", [0.2103, 0.1549, 0.8256]),
        ball("far", [-0.6, -0.6, 0.2]),
    ];
    let set = ObstacleSet::new(&specs).with_arm(arm.clone());
    let config = ControllerConfig {
        control_points: whole_arm_points(&chain, &arm),
        policy,
        ..ControllerConfig::default()
    };
    let trajectory = fixtures::seed_circle(&chain, &fixtures::Q0);
    let mut ctl = Controller::new(chain, config, trajectory).expect("a valid controller");
    let (mut q, mut sum) = (fixtures::Q0.to_vec(), 0.0);
    for k in 0..9000 {
        let r = ctl.step(k as f64 * 1e-3, &q, &set).expect("a tick");
        for (qj, v) in q.iter_mut().zip(r.qdot_cmd.iter()) {
            *qj += v * 1e-3;
        }
        sum += r.qdot_cmd[0];
    }
    println!("{sum}");
}
