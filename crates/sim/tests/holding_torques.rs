//! The torques that hold the arm against gravity: against a finite difference of the potential
//! energy computed by the kinematics crate, and against the Rapier arm itself, which holds its
//! pose when every effort limit is above them and sags when one is below.

use kinematics::{Chain, KinematicsData, Robot, forward_kinematics, parse_urdf};
use nalgebra::{Point3, Vector3};
use sim::{PhysicsConfig, PhysicsWorld, effort_shortfalls, holding_torques};

const GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];

fn lwr4_with_efforts(efforts: &[f64]) -> (Robot, Chain) {
    let mut text = fixtures::lwr4_urdf();
    let mut from = 0;
    for e in efforts {
        let at = from + text[from..].find("effort=\"").expect("seven limits") + 8;
        let end = at + text[at..].find('"').unwrap();
        text.replace_range(at..end, &format!("{e}"));
        from = end;
    }
    let robot = parse_urdf(&text).expect("the edited LWR4 parses");
    let chain = Chain::from_robot(&robot, "link_0", "flange").expect("its chain");
    (robot, chain)
}

fn lwr4() -> (Robot, Chain) {
    lwr4_with_efforts(&[176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0])
}

/// `V(q) = -sum_links m g . c(q)`, each link's centre of mass placed by the kinematics crate's
/// forward kinematics (not the physics arm's model).
fn potential(robot: &Robot, chain: &Chain, q: &[f64]) -> f64 {
    let mut data = KinematicsData::new(chain);
    forward_kinematics(chain, &mut data, q);
    let g = Vector3::from(GRAVITY);
    chain
        .frames()
        .iter()
        .filter_map(|f| {
            let inertial = robot.link(&f.name)?.inertial.as_ref()?;
            let pose = data.frame_pose(chain.frame(&f.name).unwrap());
            let c = pose * Point3::from(inertial.origin.translation.vector);
            Some(-inertial.mass * g.dot(&c.coords))
        })
        .sum()
}

#[test]
fn holding_torques_are_the_gradient_of_the_potential_energy() {
    let (robot, chain) = lwr4();
    let mut rng = fixtures::uniform(7);
    for _ in 0..20 {
        let q: Vec<f64> = (0..7).map(|_| 3.0 * rng() - 1.5).collect();
        let tau = holding_torques(&robot, &chain, &q, GRAVITY).unwrap();
        let h = 1e-6;
        for i in 0..7 {
            let (mut up, mut down) = (q.clone(), q.clone());
            up[i] += h;
            down[i] -= h;
            let fd =
                (potential(&robot, &chain, &up) - potential(&robot, &chain, &down)) / (2.0 * h);
            assert!(
                (tau[i] - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                "joint {i} at {q:?}: {} against the finite difference {fd}",
                tau[i]
            );
        }
    }
}

/// How far joint `i` of the Rapier arm, commanded to stand still at `q0`, has moved after `t`.
fn sag(robot: &Robot, chain: &Chain, q0: &[f64], i: usize, t: f64) -> f64 {
    let cfg = PhysicsConfig::default();
    let mut world = PhysicsWorld::new(robot, chain, q0, &[], &cfg).unwrap();
    let zero = vec![0.0; q0.len()];
    for _ in 0..(t / cfg.dt).round() as usize {
        world.step(&zero);
    }
    let mut q = vec![0.0; q0.len()];
    world.joint_positions(&mut q);
    (q[i] - q0[i]).abs()
}

#[test]
fn the_physics_arm_sags_exactly_when_an_effort_limit_is_below_its_holding_torque() {
    let (robot, chain) = lwr4();
    let q0 = fixtures::Q0;
    let tau = holding_torques(&robot, &chain, &q0, GRAVITY).unwrap();
    let i = (0..7)
        .max_by(|&a, &b| tau[a].abs().total_cmp(&tau[b].abs()))
        .unwrap();
    assert!(
        effort_shortfalls(&robot, &chain, &q0, GRAVITY)
            .unwrap()
            .is_empty()
    );
    let held = sag(&robot, &chain, &q0, i, 0.5);
    assert!(
        held < 1e-3,
        "joint {i} moved {held} rad with its URDF limit"
    );

    for (factor, sags) in [(1.2, false), (0.8, true)] {
        let mut efforts = [176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0];
        efforts[i] = factor * tau[i].abs();
        let (robot, chain) = lwr4_with_efforts(&efforts);
        let short = effort_shortfalls(&robot, &chain, &q0, GRAVITY).unwrap();
        assert_eq!(short.len(), usize::from(sags), "{short:?}");
        let moved = sag(&robot, &chain, &q0, i, 0.5);
        if sags {
            assert_eq!(short[0].joint, chain.joints()[i].name);
            assert!((short[0].needed - tau[i].abs()).abs() < 1e-12);
            assert!(
                moved > 0.05,
                "joint {i} at {factor} x its holding torque moved {moved}"
            );
        } else {
            assert!(
                moved < 1e-3,
                "joint {i} at {factor} x its holding torque moved {moved}"
            );
        }
    }
}
