//! The obstacle field and the joint-state reads allocate nothing, and neither does a warm
//! physics step of the LWR4 beside a fixed ball (the physics bench's world): the patched Rapier
//! keeps its mass-matrix factorizations, its solver's buffers and its energy guard's vectors
//! from step to step (patches/README.md, changes 10 to 12); Rapier's debug builds validate their
//! islands every step, one allocation. With moving obstacles (kinematic bodies) Rapier allocates
//! once a step (twice in a debug build) in its own code; those are counted and printed, none is
//! in `sim`.

use alloc_count::allocations_in as allocations;
use control::ObstacleField;
use kinematics::{Chain, load_urdf};
use nalgebra::Point3;
use sim::{Motion, ObstacleSet, ObstacleShape, ObstacleSpec, PhysicsConfig, PhysicsWorld};

#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

fn obstacles() -> Vec<ObstacleSpec> {
    let shapes = [
        ObstacleShape::Ball { radius: 0.04 },
        ObstacleShape::Cuboid {
            half_extents: [0.1, 0.2, 0.05],
        },
        ObstacleShape::Capsule {
            radius: 0.05,
            half_height: 0.1,
        },
        ObstacleShape::Cylinder {
            radius: 0.05,
            half_height: 0.1,
        },
    ];
    shapes
        .into_iter()
        .enumerate()
        .map(|(i, shape)| ObstacleSpec {
            name: format!("o{i}"),
            shape,
            position: [0.6, -0.6 + 0.4 * i as f64, 0.4],
            rpy: [0.1, 0.2, 0.3],
            motion: Some(Motion::Sine {
                amplitude: [0.0, 0.0, 0.1],
                period: 2.0,
            }),
        })
        .collect()
}

/// Warm steps of the LWR4 beside a fixed ball (the physics bench's world and command): none
/// allocates in a release build (`alloc_count` counts every thread, so this runs inside the one
/// test of this file).
fn warm_steps_beside_a_fixed_ball_allocate_nothing() {
    let robot = load_urdf(&fixtures::lwr4_path()).unwrap();
    let chain = Chain::from_robot(&robot, "link_0", "flange").unwrap();
    let ball = ObstacleSpec::fixed(
        "near",
        ObstacleShape::Ball { radius: 0.04 },
        fixtures::PHYSICS_BENCH_BALL,
    );
    let mut w = PhysicsWorld::new(
        &robot,
        &chain,
        &fixtures::Q0,
        &[ball],
        &PhysicsConfig::default(),
    )
    .unwrap();
    let mut u = [0.0; 7];
    for _ in 0..100 {
        fixtures::physics_bench_command(w.time(), &mut u);
        w.step(&u);
    }
    let bench = allocations(|| {
        for _ in 0..1000 {
            fixtures::physics_bench_command(w.time(), &mut u);
            w.step(&u);
        }
    });
    // Rapier's debug builds validate its islands every step (`cfg(debug_assertions)`), which
    // allocates once; its release builds allocate nothing.
    let per_step = if cfg!(debug_assertions) { 1 } else { 0 };
    assert!(
        bench <= 1000 * per_step + 1,
        "warm physics steps allocated {bench} times in 1,000"
    );
}

#[test]
fn obstacle_field_queries_and_joint_reads_allocate_nothing_and_steps_are_counted() {
    let mut set = ObstacleSet::new(&obstacles());
    let n = allocations(|| {
        for k in 0..1000 {
            set.set_time(k as f64 * 1e-3);
            for i in 0..set.len() {
                let p = set.closest(i, &Point3::new(0.1, 0.2, 0.3 + 1e-4 * k as f64));
                assert!(p.distance.is_finite());
            }
        }
    });
    assert_eq!(n, 0, "ObstacleSet::set_time/closest allocated");

    let path = fixtures::lwr4_path();
    let robot = load_urdf(&path).unwrap();
    let chain = Chain::from_robot(&robot, "link_0", "flange").unwrap();
    let q0 = fixtures::Q0;
    let mut w =
        PhysicsWorld::new(&robot, &chain, &q0, &obstacles(), &PhysicsConfig::default()).unwrap();
    let (mut q, mut v, u) = ([0.0; 7], [0.0; 7], [0.05; 7]);
    for _ in 0..100 {
        w.step(&u);
    }
    let reads = allocations(|| {
        for _ in 0..100 {
            w.joint_positions(&mut q);
            w.joint_velocities(&mut v);
            assert!(!w.contacts().touching_now);
        }
    });
    assert_eq!(reads, 0, "joint reads or contacts() allocated");
    let steps = allocations(|| {
        for _ in 0..1000 {
            w.step(&u);
        }
    });
    println!(
        "Rapier: {} allocations per physics step",
        steps as f64 / 1000.0
    );

    warm_steps_beside_a_fixed_ball_allocate_nothing();
}
