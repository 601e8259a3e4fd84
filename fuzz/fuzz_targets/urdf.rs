//! A URDF as `tpm kinematics` and `tpm run` take it: parsed (sizes and limits checked), then
//! for each root-to-leaf chain the kinematics at the rest pose, the arm's collision geometry
//! and the Rapier world of a run, stepped twice. Promise: an error or a model, never a panic,
//! a hang or an unbounded allocation.
#![no_main]

use kinematics::{Chain, KinematicsData, Robot, forward_kinematics, frame_jacobian, point_jacobian};
use libfuzzer_sys::fuzz_target;
use nalgebra::{Matrix3xX, Matrix6xX, Vector3};
use sim::{ArmGeometry, PhysicsConfig, PhysicsWorld, initial_intersections};

/// Chains tried per input, so that a tree of many leaves stays one input's worth of work.
const MAX_CHAINS: usize = 4;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(robot) = kinematics::parse_urdf(text) else {
        return;
    };
    let roots = robot.root_links();
    let leaves = robot.leaf_links();
    let pairs = roots.iter().flat_map(|r| leaves.iter().map(move |l| (*r, *l)));
    for (base, tip) in pairs.take(MAX_CHAINS) {
        if let Ok(chain) = Chain::from_robot(&robot, base, tip) {
            chain_checks(&robot, &chain);
        }
    }
});

fn chain_checks(robot: &Robot, chain: &Chain) {
    // 0 clamped into the position limits, as a joint off the chain is held.
    let q: Vec<f64> = chain
        .joints()
        .iter()
        .map(|j| match j.limit {
            Some(l) if l.lower <= l.upper => 0.0_f64.clamp(l.lower, l.upper),
            _ => 0.0,
        })
        .collect();
    let mut data = KinematicsData::new(chain);
    forward_kinematics(chain, &mut data, &q);
    let mut jac = Matrix3xX::zeros(chain.dof());
    let mut jac6 = Matrix6xX::zeros(chain.dof());
    for info in chain.frames() {
        let frame = chain.frame(&info.name).expect("a frame of the chain");
        point_jacobian(chain, &data, frame, &Vector3::new(0.1, 0.0, 0.0), &mut jac);
        frame_jacobian(chain, &data, frame, &mut jac6);
    }
    let _ = chain.default_elevation_axis();
    let _ = chain.check_configuration(&q);
    let _ = kinematics::branches(robot, chain);
    if let Ok(arm) = ArmGeometry::new(robot, chain) {
        let _ = sim::whole_arm_points(chain, &arm);
    }
    let _ = initial_intersections(robot, chain, &q, &[]);
    if let Ok(mut world) = PhysicsWorld::new(robot, chain, &q, &[], &PhysicsConfig::default()) {
        let qdot = vec![0.1; world.dof()];
        world.step(&qdot);
        world.step(&qdot);
    }
}
