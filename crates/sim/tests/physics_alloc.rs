//! The obstacle field and the joint-state reads allocate nothing; a physics step's allocations
//! are counted and printed: 8 to 9 per step, all inside Rapier (the two LU factorizations of the
//! multibody mass matrices, `Multibody::update_mass_matrix`, and the staged island solver's
//! buffers), none in `sim`.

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
}
