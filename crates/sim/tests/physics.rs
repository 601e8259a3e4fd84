//! The Rapier arm against the URDF and the kinematics crate: masses, poses, joint tracking with
//! gravity on, initial intersections and contact counting.

use kinematics::{Chain, KinematicsData, Robot, forward_kinematics, load_urdf};
use nalgebra::{Isometry3, Point3, Vector3};
use sim::initial_intersections;
use sim::{MotorMode, ObstacleShape, ObstacleSpec, PhysicsConfig, PhysicsWorld, SimError};

use fixtures::Q0;

fn lwr4() -> (Robot, Chain) {
    let path = fixtures::lwr4_path();
    let robot = load_urdf(&path).expect("robots/lwr4.urdf parses");
    let chain = Chain::from_robot(&robot, "link_0", "flange").expect("chain");
    (robot, chain)
}

fn ball(name: &str, centre: Point3<f64>, radius: f64) -> ObstacleSpec {
    ObstacleSpec::fixed(name, ObstacleShape::Ball { radius }, centre.coords.into())
}

/// World poses of every chain frame at `q`, by the kinematics crate.
fn chain_poses(chain: &Chain, q: &[f64]) -> Vec<(String, Isometry3<f64>)> {
    let mut data = KinematicsData::new(chain);
    forward_kinematics(chain, &mut data, q);
    chain
        .frames()
        .iter()
        .map(|f| {
            (
                f.name.clone(),
                *data.frame_pose(chain.frame(&f.name).unwrap()),
            )
        })
        .collect()
}

#[derive(Debug, Default)]
struct Tracking {
    /// RMS over joints and steps after `SETTLE` of qdot - qdot_cmd (rad/s).
    rate_rms: f64,
    /// Largest |q - q_int| over joints and steps after `SETTLE`, q_int = q0 + sum qdot_cmd dt
    /// (rad).
    pos_max: f64,
    /// Largest |q - q_int| at the end (rad).
    pos_final: f64,
}

/// The start-up transient left out of the RMS and maximum (a command may start with a jump).
const SETTLE: f64 = 0.5;

/// Runs `duration` seconds of `cmd(t, out)` (zero-order hold per step) and compares the
/// multibody joint state with the command and its running sum.
fn track(
    robot: &Robot,
    chain: &Chain,
    cfg: &PhysicsConfig,
    duration: f64,
    cmd: impl Fn(f64, &mut [f64]),
) -> Tracking {
    let mut w = PhysicsWorld::new(robot, chain, &Q0, &[], cfg).expect("world");
    let n = w.dof();
    let steps = (duration / cfg.dt).round() as usize;
    let (mut u, mut q, mut qd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut q_int = Q0.to_vec();
    let (mut sq, mut count, mut pos_max) = (0.0, 0usize, 0.0f64);
    for k in 0..steps {
        cmd(k as f64 * cfg.dt, &mut u);
        w.step(&u);
        for i in 0..n {
            q_int[i] += u[i] * cfg.dt;
        }
        w.joint_positions(&mut q);
        w.joint_velocities(&mut qd);
        if w.time() < SETTLE {
            continue;
        }
        for i in 0..n {
            sq += (qd[i] - u[i]).powi(2);
            pos_max = pos_max.max((q[i] - q_int[i]).abs());
        }
        count += n;
    }
    w.joint_positions(&mut q);
    Tracking {
        rate_rms: (sq / count as f64).sqrt(),
        pos_max,
        pos_final: q
            .iter()
            .zip(&q_int)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max),
    }
}

/// q_i = q0_i + 0.3 (1 - cos(w t)) (+-), period 4 s: starts at rest.
fn sine_cmd(t: f64, out: &mut [f64]) {
    let w = std::f64::consts::TAU / 4.0;
    for (i, o) in out.iter_mut().enumerate() {
        let sign = if i.is_multiple_of(2) { 1.0 } else { -1.0 };
        *o = sign * 0.3 * w * (w * t).sin();
    }
}

fn const_cmd(_t: f64, out: &mut [f64]) {
    for (i, o) in out.iter_mut().enumerate() {
        *o = if i.is_multiple_of(2) { 0.1 } else { -0.1 };
    }
}

/// Prints the figures behind the motor choice (docs/benchmarks.md). Run with
/// `cargo test -p tpm-sim --release --test physics -- --ignored --nocapture`.
#[test]
#[ignore = "measurement, prints a table"]
fn motor_modes_measured() {
    let (robot, chain) = lwr4();
    let modes = [
        MotorMode::Velocity { damping: 1e3 },
        MotorMode::Velocity { damping: 1e4 },
        MotorMode::Velocity { damping: 1e5 },
        MotorMode::PositionVelocity {
            stiffness: 1e4,
            damping: 1e2,
        },
        MotorMode::PositionVelocity {
            stiffness: 1e5,
            damping: 1e3,
        },
        MotorMode::PositionVelocity {
            stiffness: 1e6,
            damping: 1e3,
        },
        MotorMode::PositionVelocity {
            stiffness: 1e6,
            damping: 1e4,
        },
        MotorMode::PositionVelocity {
            stiffness: 1e7,
            damping: 1e3,
        },
    ];
    let hold = |_t: f64, out: &mut [f64]| out.fill(0.0);
    for motor in modes {
        let cfg = PhysicsConfig {
            motor,
            ..PhysicsConfig::default()
        };
        for (name, r) in [
            ("hold", track(&robot, &chain, &cfg, 10.0, hold)),
            ("const", track(&robot, &chain, &cfg, 10.0, const_cmd)),
            ("sine", track(&robot, &chain, &cfg, 10.0, sine_cmd)),
        ] {
            println!(
                "{motor:?} {name:5}: rate RMS {:.2e} rad/s, |q - q_int| max {:.2e} final {:.2e} rad",
                r.rate_rms, r.pos_max, r.pos_final
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Tracking with gravity on.

#[test]
fn position_velocity_motor_tracks_the_integrated_command_with_gravity_on() {
    let (robot, chain) = lwr4();
    let cfg = PhysicsConfig::default();
    assert_eq!(cfg.gravity, [0.0, 0.0, -9.81]);
    // Measured (release, 10 s): sine 4.0e-5 rad max, rate RMS 6e-6 rad/s; constant rate
    // 4.8e-5 rad; hold 1.6e-5 rad (gravity sag).
    let sine = track(&robot, &chain, &cfg, 4.0, sine_cmd);
    assert!(sine.pos_max < 1e-3 && sine.rate_rms < 1e-3, "sine {sine:?}");
    let constant = track(&robot, &chain, &cfg, 4.0, const_cmd);
    assert!(
        constant.pos_max < 2e-4 && constant.rate_rms < 1e-4,
        "constant {constant:?}"
    );
    let hold = track(&robot, &chain, &cfg, 4.0, |_, u| u.fill(0.0));
    assert!(hold.pos_final < 1e-4, "hold {hold:?}");
}

#[test]
fn velocity_motor_drifts_under_gravity_where_the_position_velocity_motor_does_not() {
    let (robot, chain) = lwr4();
    let hold = |_: f64, u: &mut [f64]| u.fill(0.0);
    let velocity = PhysicsConfig {
        motor: MotorMode::Velocity { damping: 1e4 },
        ..PhysicsConfig::default()
    };
    let drift = track(&robot, &chain, &velocity, 4.0, hold).pos_final;
    let pv = track(&robot, &chain, &PhysicsConfig::default(), 4.0, hold).pos_final;
    // Measured over 10 s: 2.9e-2 rad against 1.6e-5 rad.
    assert!(
        drift > 1e-3 && drift > 50.0 * pv,
        "velocity {drift:e}, pos+vel {pv:e}"
    );
    // Gravity is the cause: without it the velocity servo holds too.
    let no_gravity = PhysicsConfig {
        gravity: [0.0; 3],
        ..velocity
    };
    let still = track(&robot, &chain, &no_gravity, 4.0, hold).pos_final;
    assert!(still < 1e-6, "no gravity: {still:e}");
}

#[test]
fn gravity_pulls_a_limp_arm_down_along_world_z() {
    let (robot, chain) = lwr4();
    let cfg = PhysicsConfig {
        motor: MotorMode::Velocity { damping: 1.0 },
        ..PhysicsConfig::default()
    };
    let mut w = PhysicsWorld::new(&robot, &chain, &Q0, &[], &cfg).unwrap();
    let c0 = w.arm_center_of_mass();
    for _ in 0..100 {
        w.step(&[0.0; 7]);
    }
    let c1 = w.arm_center_of_mass();
    assert!(c1.z < c0.z - 1e-3, "{c0} -> {c1}");
}

// ---------------------------------------------------------------------------------------------
// The model against the URDF and the kinematics crate.

#[test]
fn rapier_arm_mass_and_centre_of_mass_equal_the_urdf() {
    let (robot, chain) = lwr4();
    let w = PhysicsWorld::new(&robot, &chain, &Q0, &[], &PhysicsConfig::default()).unwrap();
    let moving: Vec<_> = robot.links.iter().filter(|l| l.name != "link_0").collect();
    let mass: f64 = moving
        .iter()
        .filter_map(|l| l.inertial.as_ref())
        .map(|i| i.mass)
        .sum();
    assert!(mass > 10.0);
    assert!(
        (w.arm_mass() - mass).abs() < 1e-9,
        "{} vs {mass}",
        w.arm_mass()
    );

    // Centre of mass from the kinematics crate's frames and the URDF inertial origins.
    let poses = chain_poses(&chain, &Q0);
    let mut acc = Vector3::zeros();
    for l in &moving {
        if let Some(i) = &l.inertial {
            let pose = poses.iter().find(|(n, _)| *n == l.name).expect("frame").1;
            acc += (pose * i.origin * Point3::origin()).coords * i.mass;
        }
    }
    let com = Point3::from(acc / mass);
    assert!(
        (w.arm_center_of_mass() - com).norm() < 1e-9,
        "{} vs {com}",
        w.arm_center_of_mass()
    );
}

#[test]
fn rapier_link_poses_equal_the_chain_forward_kinematics_at_the_multibody_coordinates() {
    let (robot, chain) = lwr4();
    let mut w = PhysicsWorld::new(&robot, &chain, &Q0, &[], &PhysicsConfig::default()).unwrap();
    let mut q = [0.0; 7];
    let mut u = [0.0; 7];
    for k in 0..=600usize {
        if k.is_multiple_of(300) {
            w.joint_positions(&mut q);
            for (name, pose) in chain_poses(&chain, &q) {
                let rapier = w.link_pose_by_name(&name).expect("simulated link");
                let err = (rapier.to_homogeneous() - pose.to_homogeneous()).norm();
                assert!(err < 1e-9, "t = {}: {name} differs by {err:e}", w.time());
            }
        }
        sine_cmd(w.time(), &mut u);
        w.step(&u);
    }
    assert!(
        q.iter().zip(&Q0).any(|(a, b)| (a - b).abs() > 0.1),
        "the arm moved"
    );
}

#[test]
fn joint_velocities_are_the_rates_the_coordinates_moved_at() {
    let (robot, chain) = lwr4();
    let mut w = PhysicsWorld::new(&robot, &chain, &Q0, &[], &PhysicsConfig::default()).unwrap();
    let (mut u, mut a, mut b, mut v) = ([0.0; 7], [0.0; 7], [0.0; 7], [0.0; 7]);
    for _ in 0..200 {
        sine_cmd(w.time(), &mut u);
        w.joint_positions(&mut a);
        w.step(&u);
        w.joint_positions(&mut b);
        w.joint_velocities(&mut v);
        for i in 0..7 {
            assert!((v[i] - (b[i] - a[i]) / 0.001).abs() < 1e-9);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Intersections at t = 0 and contacts.

/// World centre of link_3's collision cylinder (0.23 m along its z axis) and its x axis.
fn link3_centre(chain: &Chain, q: &[f64]) -> (Point3<f64>, Vector3<f64>) {
    let pose = chain_poses(chain, q)
        .into_iter()
        .find(|(n, _)| n == "link_3")
        .unwrap()
        .1;
    (pose * Point3::new(0.0, 0.0, 0.23), pose * Vector3::x())
}

#[test]
fn an_obstacle_across_a_link_at_t0_is_an_initial_intersection_and_one_just_outside_is_not() {
    let (robot, chain) = lwr4();
    let (c, x) = link3_centre(&chain, &Q0);
    let hits = initial_intersections(&robot, &chain, &Q0, &[ball("across", c, 0.03)]).unwrap();
    assert_eq!(hits, vec![("link_3".to_string(), "across".to_string())]);
    // link_3's cylinder has radius 0.06: a ball of 0.03 touches it with its centre at 0.09.
    let inside = ball("in", c + x * 0.085, 0.03);
    let outside = ball("out", c + x * 0.095, 0.03);
    let far = ball("far", Point3::new(-0.6, -0.6, 0.2), 0.04);
    let hits = initial_intersections(&robot, &chain, &Q0, &[inside, outside, far]).unwrap();
    assert_eq!(hits, vec![("link_3".to_string(), "in".to_string())]);
}

/// Joint 1 turns at `RATE` for `SWEEP_T` seconds: the elbow sweeps a horizontal arc.
const RATE: f64 = 1.0;
const SWEEP_T: f64 = 1.0;

fn sweep_q(t: f64) -> [f64; 7] {
    let mut q = Q0;
    q[0] += RATE * t;
    q
}

/// The first time on the ideal sweep at which the obstacle intersects the arm.
fn ideal_hit_time(robot: &Robot, chain: &Chain, o: &ObstacleSpec) -> Option<f64> {
    (0..=200).map(|k| k as f64 * SWEEP_T / 200.0).find(|&t| {
        !initial_intersections(robot, chain, &sweep_q(t), std::slice::from_ref(o))
            .unwrap()
            .is_empty()
    })
}

/// A ball on the elbow's arc, `out` metres radially outward.
fn arc_ball(chain: &Chain, radius: f64, out: f64) -> ObstacleSpec {
    let elbow = chain_poses(chain, &sweep_q(0.6 * SWEEP_T))
        .into_iter()
        .find(|(n, _)| n == "link_4")
        .unwrap()
        .1
        * Point3::origin();
    let radial = Vector3::new(elbow.x, elbow.y, 0.0).normalize();
    ball("arc", elbow + radial * out, radius)
}

fn run_sweep(robot: &Robot, chain: &Chain, o: &ObstacleSpec) -> sim::ContactStats {
    let mut w = PhysicsWorld::new(
        robot,
        chain,
        &Q0,
        std::slice::from_ref(o),
        &PhysicsConfig::default(),
    )
    .unwrap();
    let mut u = [0.0; 7];
    u[0] = RATE;
    for _ in 0..(SWEEP_T / 0.001) as usize {
        w.step(&u);
    }
    w.contacts()
}

#[test]
fn driving_the_arm_into_an_obstacle_is_counted_as_a_contact() {
    let (robot, chain) = lwr4();
    let o = arc_ball(&chain, 0.05, 0.0);
    assert!(
        initial_intersections(&robot, &chain, &Q0, std::slice::from_ref(&o))
            .unwrap()
            .is_empty()
    );
    let t_ideal = ideal_hit_time(&robot, &chain, &o).expect("the ideal sweep hits");
    let c = run_sweep(&robot, &chain, &o);
    assert!(c.events >= 1 && c.ticks_in_contact > 0, "{c:?}");
    let (t, link, obstacle) = c.first.clone().expect("a first contact");
    assert_eq!(obstacle, "arc");
    assert!(link.starts_with("link_"), "{link}");
    // Sampled every 5 ms; Rapier sees contacts one step late.
    assert!(
        (t - t_ideal).abs() < 0.01,
        "first contact at {t}, ideal path hits at {t_ideal}"
    );
    assert!(c.max_penetration >= 0.0);
}

#[test]
fn driving_the_arm_past_an_obstacle_one_centimetre_away_is_not_a_contact() {
    let (robot, chain) = lwr4();
    let r = 0.05;
    // Bisect the radial offset at which a ball 1 cm larger just clears the ideal sweep.
    let (mut hit, mut clear) = (0.0, 0.5);
    assert!(ideal_hit_time(&robot, &chain, &arc_ball(&chain, r + 0.01, clear)).is_none());
    for _ in 0..20 {
        let mid = 0.5 * (hit + clear);
        if ideal_hit_time(&robot, &chain, &arc_ball(&chain, r + 0.01, mid)).is_some() {
            hit = mid;
        } else {
            clear = mid;
        }
    }
    let o = arc_ball(&chain, r, clear);
    // Near: 1.5 cm larger, it would touch the ideal sweep.
    assert!(ideal_hit_time(&robot, &chain, &arc_ball(&chain, r + 0.015, clear)).is_some());
    let c = run_sweep(&robot, &chain, &o);
    assert_eq!(
        (c.events, c.ticks_in_contact, c.first.clone()),
        (0, 0, None),
        "{c:?}"
    );
    assert!(!c.touching_now);
}

#[test]
fn an_obstacle_moving_into_the_still_arm_is_a_contact_and_is_where_pose_at_says() {
    let (robot, chain) = lwr4();
    let (c, x) = link3_centre(&chain, &Q0);
    let mut o = ball("mover", c + x * 0.3, 0.03);
    o.motion = Some(sim::Motion::Linear {
        velocity: (x * -0.3).into(),
    });
    let mut sine = ball("sine", Point3::new(-0.6, -0.6, 0.5), 0.04);
    sine.motion = Some(sim::Motion::Sine {
        amplitude: [0.0, 0.0, 0.2],
        period: 0.8,
    });
    let obstacles = [o, sine];
    let mut w =
        PhysicsWorld::new(&robot, &chain, &Q0, &obstacles, &PhysicsConfig::default()).unwrap();
    for k in 1..=1000usize {
        w.step(&[0.0; 7]);
        if k.is_multiple_of(100) {
            for (i, spec) in obstacles.iter().enumerate() {
                let err = (w.obstacle_pose(i).translation.vector
                    - spec.pose_at(w.time()).translation.vector)
                    .norm();
                assert!(err < 1e-12, "{} at t = {}: {err:e}", spec.name, w.time());
            }
        }
    }
    let contacts = w.contacts();
    // The mover reaches link_3's surface (0.09 from its centre) at t = 0.7 s.
    let (t, link, obstacle) = contacts.first.clone().expect("contact");
    assert_eq!((link.as_str(), obstacle.as_str()), ("link_3", "mover"));
    assert!((t - 0.7).abs() < 0.01, "first contact at {t}");
    assert_eq!(contacts.events, 1);
    assert!(contacts.touching_now);
}

/// A ball oscillating 0.6 mm about a point 0.3 mm off link_3's surface, ten periods.
fn grazing_contacts(release: f64) -> sim::ContactStats {
    let (robot, chain) = lwr4();
    let (c, x) = link3_centre(&chain, &Q0);
    let mut o = ball("grazer", c + x * 0.0903, 0.03);
    o.motion = Some(sim::Motion::Sine {
        amplitude: (x * 0.0006).into(),
        period: 0.1,
    });
    let cfg = PhysicsConfig {
        contact_release: release,
        ..PhysicsConfig::default()
    };
    let mut w = PhysicsWorld::new(&robot, &chain, &Q0, &[o], &cfg).unwrap();
    for _ in 0..1000 {
        w.step(&[0.0; 7]);
    }
    w.contacts()
}

#[test]
fn a_grazing_obstacle_is_one_contact_thanks_to_the_release_band() {
    let banded = grazing_contacts(PhysicsConfig::default().contact_release);
    assert_eq!(banded.events, 1, "{banded:?}");
    assert!(
        banded.ticks_in_contact > 100 && banded.ticks_in_contact < 900,
        "{banded:?}"
    );
    let raw = grazing_contacts(0.0);
    assert!(
        raw.events >= 5,
        "without the band every touch counts: {raw:?}"
    );
}

// ---------------------------------------------------------------------------------------------
// Bad input.

const TINY: &str = r#"<robot name="tiny">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
  <link name="l1">
    INERTIAL
    <collision><geometry><mesh filename="l1.stl"/></geometry></collision>
    <collision><origin xyz="0 0 0.1"/><geometry><box size="0.05 0.05 0.2"/></geometry></collision>
  </link>
</robot>"#;

fn tiny(inertial: &str) -> (Robot, Chain) {
    let robot = kinematics::parse_urdf(&TINY.replace("INERTIAL", inertial)).expect("tiny URDF");
    let chain = Chain::from_robot(&robot, "base", "l1").unwrap();
    (robot, chain)
}

#[test]
fn bad_input_gives_errors_and_an_unloaded_mesh_is_one() {
    let inertial = r#"<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>"#;
    let (mut robot, chain) = tiny(inertial);
    let cfg = PhysicsConfig::default();
    let unloaded = PhysicsWorld::new(&robot, &chain, &[0.5], &[], &cfg).unwrap_err();
    assert!(
        unloaded.to_string().contains("l1.stl") && unloaded.to_string().contains("line 10"),
        "{unloaded}"
    );
    // Loaded, the mesh is a collider: the world builds.
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("tiny_mesh");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("l1.stl"), box_stl([0.05, 0.05, 0.1])).unwrap();
    kinematics::load_meshes(
        &mut robot,
        &dir.join("tiny.urdf"),
        &kinematics::PackageDirs::default(),
    )
    .unwrap();
    let w = PhysicsWorld::new(&robot, &chain, &[0.5], &[], &cfg).unwrap();
    assert!((w.arm_mass() - 1.0).abs() < 1e-12);

    let err = |r: Result<PhysicsWorld, SimError>| r.map(|_| ()).unwrap_err();
    assert!(matches!(
        err(PhysicsWorld::new(&robot, &chain, &[0.1, 0.2], &[], &cfg)),
        SimError::JointCount {
            expected: 1,
            got: 2
        }
    ));
    assert!(matches!(
        err(PhysicsWorld::new(&robot, &chain, &[1.5], &[], &cfg)),
        SimError::JointOutOfLimits { .. }
    ));
    assert!(matches!(
        err(PhysicsWorld::new(&robot, &chain, &[f64::NAN], &[], &cfg)),
        SimError::JointOutOfLimits { .. }
    ));
    let bad_dt = PhysicsConfig {
        dt: 0.0,
        ..cfg.clone()
    };
    assert!(matches!(
        err(PhysicsWorld::new(&robot, &chain, &[0.0], &[], &bad_dt)),
        SimError::InvalidPhysicsConfig { .. }
    ));
    let bad_ball = ball("neg", Point3::new(1.0, 0.0, 0.0), -0.1);
    assert!(matches!(
        err(PhysicsWorld::new(&robot, &chain, &[0.0], &[bad_ball], &cfg)),
        SimError::InvalidObstacle { .. }
    ));

    let (massless, chain) = tiny("");
    let e = err(PhysicsWorld::new(&massless, &chain, &[0.0], &[], &cfg));
    assert!(
        matches!(&e, SimError::LinkMass { link } if link == "l1")
            || matches!(&e, SimError::ArmModel { reason } if reason.contains("l1")),
        "{e}"
    );
}

#[test]
fn a_nan_command_stops_the_joint_instead_of_poisoning_the_world() {
    let (robot, chain) = lwr4();
    let mut w = PhysicsWorld::new(&robot, &chain, &Q0, &[], &PhysicsConfig::default()).unwrap();
    let mut u = [0.1; 7];
    u[3] = f64::NAN;
    for _ in 0..100 {
        w.step(&u);
    }
    let mut q = [0.0; 7];
    w.joint_positions(&mut q);
    assert!(q.iter().all(|x| x.is_finite()));
    assert!(
        (q[3] - Q0[3]).abs() < 1e-3 && (q[0] - Q0[0] - 0.01).abs() < 1e-3,
        "{q:?}"
    );
}

/// A binary STL of the box [-h, h] (12 triangles, outward).
fn box_stl(h: [f64; 3]) -> Vec<u8> {
    let c = |i: usize, s: [i32; 3]| (s[i] as f64 * h[i]) as f32;
    let corner = |s: [i32; 3]| [c(0, s), c(1, s), c(2, s)];
    let mut tris: Vec<[[f32; 3]; 3]> = Vec::new();
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for sign in [1, -1] {
            let at = |a: i32, b: i32| {
                let mut s = [0; 3];
                s[axis] = sign;
                s[u] = a;
                s[v] = b * sign;
                corner(s)
            };
            tris.push([at(-1, -1), at(1, -1), at(1, 1)]);
            tris.push([at(-1, -1), at(1, 1), at(-1, 1)]);
        }
    }
    let mut out = vec![0u8; 80];
    out.extend_from_slice(&(tris.len() as u32).to_le_bytes());
    for t in tris {
        out.extend_from_slice(&[0u8; 12]);
        for p in t {
            for x in p {
                out.extend_from_slice(&x.to_le_bytes());
            }
        }
        out.extend_from_slice(&[0u8; 2]);
    }
    out
}
