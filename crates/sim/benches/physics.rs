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
        [0.48, 0.06, 0.63],
    );
    let mut world =
        PhysicsWorld::new(&robot, &chain, &q0, &[ball], &PhysicsConfig::default()).expect("world");
    let mut u = [0.0; 7];
    c.bench_function("physics_step_lwr4_one_ball", |b| {
        b.iter(|| {
            // A slow oscillation: the arm keeps moving but stays in its workspace.
            let s = (world.time() * std::f64::consts::TAU / 4.0).sin();
            for (i, ui) in u.iter_mut().enumerate() {
                *ui = if i.is_multiple_of(2) {
                    0.2 * s
                } else {
                    -0.2 * s
                };
            }
            world.step(black_box(&u));
        })
    });
}

criterion_group!(benches, physics_step);
criterion_main!(benches);
