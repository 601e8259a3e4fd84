//! One physics step of the 7-DOF LWR4 arm (gravity on, position-plus-velocity motors) with one
//! ball obstacle near the elbow (the near scene's): `cargo bench -p tpm-sim --bench physics`.

use criterion::{Criterion, criterion_group, criterion_main};
use kinematics::{Chain, load_urdf};
use sim::{ObstacleShape, ObstacleSpec, PhysicsConfig, PhysicsWorld};
use std::hint::black_box;

fn physics_step(c: &mut Criterion) {
    let path = fixtures::lwr4_path();
    let robot = load_urdf(&path).expect("robots/lwr4.urdf");
    let chain = Chain::from_robot(&robot, "link_0", "flange").expect("chain");
    let q0 = fixtures::Q0;
    let ball = ObstacleSpec::fixed(
        "near",
        ObstacleShape::Ball { radius: 0.04 },
        fixtures::PHYSICS_BENCH_BALL,
    );
    let mut world =
        PhysicsWorld::new(&robot, &chain, &q0, &[ball], &PhysicsConfig::default()).expect("world");
    let mut u = [0.0; 7];
    c.bench_function("physics_step_lwr4_one_ball", |b| {
        b.iter(|| {
            fixtures::physics_bench_command(world.time(), &mut u);
            world.step(black_box(&u));
        })
    });
}

criterion_group!(benches, physics_step);
criterion_main!(benches);
