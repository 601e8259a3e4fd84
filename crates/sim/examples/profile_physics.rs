//! The physics bench's run (`benches/physics.rs`: the LWR4 with one ball near the elbow, the
//! bench's slow oscillating command) for instruction counts:
//!
//! ```text
//! cargo build --release -p tpm-sim --example profile_physics
//! valgrind --tool=callgrind --toggle-collect='sim::physics::PhysicsWorld::step' \
//!     target/release/examples/profile_physics 4000
//! ```
//!
//! (instructions in `PhysicsWorld::step` / the step count = a step's; default 4,000 steps).
//! Name the function exactly: a pattern such as `*PhysicsWorld*step*` also matches Rapier's
//! own `PhysicsWorld::step`, whose entry toggles the collection off again.
//! Prints the last joint positions.

use kinematics::{Chain, load_urdf};
use sim::{ObstacleShape, ObstacleSpec, PhysicsConfig, PhysicsWorld};

fn main() {
    let steps: usize = match std::env::args().nth(1).map(|s| s.parse()) {
        None => 4000,
        Some(Ok(n)) => n,
        Some(Err(e)) => {
            eprintln!("error: the step count: {e}");
            std::process::exit(2);
        }
    };
    let robot = load_urdf(&fixtures::lwr4_path()).expect("the LWR4");
    let chain = Chain::from_robot(&robot, "link_0", "flange").expect("its chain");
    let ball = ObstacleSpec::fixed(
        "near",
        ObstacleShape::Ball { radius: 0.04 },
        fixtures::PHYSICS_BENCH_BALL,
    );
    let mut world = PhysicsWorld::new(
        &robot,
        &chain,
        &fixtures::Q0,
        &[ball],
        &PhysicsConfig::default(),
    )
    .expect("the world");
    let mut u = [0.0; 7];
    for _ in 0..steps {
        fixtures::physics_bench_command(world.time(), &mut u);
        world.step(&u);
    }
    let mut q = [0.0; 7];
    world.joint_positions(&mut q);
    println!("q = {q:?}");
}
