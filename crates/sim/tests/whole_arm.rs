//! Whole-arm control points: the link-geometry queries of `ObstacleSet` against an analytic
//! distance (a box mesh and a ball), its nearest-obstacle search against the obstacles asked
//! one by one, and a controller tick with one point per LWR4 link among three obstacles
//! allocating nothing.

use alloc_count::allocations_in as allocations;
use control::{Controller, ControllerConfig, ObstacleField, Policy};
use control::{LinkProximity, Proximity};
use kinematics::{
    Chain, KinematicsData, PackageDirs, forward_kinematics, load_meshes, load_urdf, parse_urdf,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use sim::{ArmGeometry, ObstacleSet, ObstacleShape, ObstacleSpec, whole_arm_points};

#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

fn ball(name: &str, radius: f64, at: [f64; 3]) -> ObstacleSpec {
    ObstacleSpec::fixed(name, ObstacleShape::Ball { radius }, at)
}

const BOX_OBJ: &str = "v -0.1 -0.05 -0.2\nv 0.1 -0.05 -0.2\nv 0.1 0.05 -0.2\nv -0.1 0.05 -0.2\n\
v -0.1 -0.05 0.2\nv 0.1 -0.05 0.2\nv 0.1 0.05 0.2\nv -0.1 0.05 0.2\n\
f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";

/// The distance from `p` (in the box's frame) to the box of half extents h: outside, the norm
/// of the excess; inside, minus the depth to the nearest face.
fn box_distance(p: Vector3<f64>, h: Vector3<f64>) -> f64 {
    let q = p.abs() - h;
    let outside = q.map(|x| x.max(0.0)).norm();
    outside + q.max().min(0.0)
}

#[test]
fn link_queries_match_the_analytic_box_ball_distance() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("whole_arm");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("box.obj"), BOX_OBJ).unwrap();
    let urdf = r#"<robot name="r"><link name="base"/>
      <joint name="j" type="revolute"><parent link="base"/><child link="arm"/>
        <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
        <limit lower="-2" upper="2" effort="10" velocity="1"/></joint>
      <link name="arm">
        <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01"/></inertial>
        <collision><origin xyz="0 0 0.2" rpy="0 0 0.4"/>
          <geometry><mesh filename="box.obj"/></geometry></collision>
      </link></robot>"#;
    let mut robot = parse_urdf(urdf).unwrap();
    load_meshes(&mut robot, &dir.join("r.urdf"), &PackageDirs::default()).unwrap();
    let chain = Chain::from_robot(&robot, "base", "arm").unwrap();
    let arm = ArmGeometry::new(&robot, &chain).unwrap();
    let frame = chain.frame("arm").unwrap().index();
    assert_eq!(arm.frames().collect::<Vec<_>>(), [frame]);
    let link_pose = Isometry3::from_parts(
        Translation3::new(0.05, -0.02, 0.3),
        UnitQuaternion::from_euler_angles(0.2, 0.7, -0.3),
    );
    let box_pose = link_pose
        * Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.2),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4),
        );
    let h = Vector3::new(0.1, 0.05, 0.2);
    let r = 0.03;
    let mut checked = 0;
    for (i, local) in [
        [0.3, 0.1, 0.05],
        [-0.05, 0.2, 0.3],
        [0.0, 0.0, -0.5],
        [0.12, 0.0, 0.0],
        [0.02, 0.01, 0.03],
    ]
    .into_iter()
    .enumerate()
    {
        let centre = box_pose * Point3::from(Vector3::from(local));
        let set = ObstacleSet::new(&[ball("b", r, centre.coords.into())]).with_arm(arm.clone());
        let lp = set
            .closest_to_link(frame, &link_pose, 0, f64::INFINITY)
            .expect("within reach");
        let exact = box_distance(Vector3::from(local), h) - r;
        // Within the file's f32 vertices (mesh-loader reads f32: 0.1 is off by 1.5e-9).
        assert!(
            (lp.distance - exact).abs() < 1e-7,
            "{i}: {} vs {exact}",
            lp.distance
        );
        // The link point is on the box surface, the obstacle point on the ball's.
        let on_box = box_pose.inverse() * lp.on_link;
        assert!(box_distance(on_box.coords, h).abs() < 1e-7, "{i}: {on_box}");
        assert!(((lp.on_obstacle - centre).norm() - r).abs() < 1e-7, "{i}");
        // A bound below the distance skips the query.
        assert!(
            set.closest_to_link(frame, &link_pose, 0, exact - 0.5)
                .is_none()
        );
        checked += 1;
    }
    assert_eq!(checked, 5);
}

#[test]
fn a_whole_arm_tick_among_three_obstacles_allocates_nothing() {
    let robot = load_urdf(&fixtures::lwr4_path()).unwrap();
    let chain = Chain::from_robot(&robot, "link_0", "flange").unwrap();
    let arm = ArmGeometry::new(&robot, &chain).unwrap();
    let points = whole_arm_points(&chain, &arm);
    let names: Vec<&str> = points.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(
        names,
        (1..=7).map(|i| format!("link_{i}")).collect::<Vec<_>>()
    );
    let specs = [
        ball("near", 0.04, [0.3825, -0.0238, 0.4664]),
        ball("path", 0.04, [0.2103, 0.1549, 0.8256]),
        ball("far", 0.04, [-0.6, -0.6, 0.2]),
    ];
    let set = ObstacleSet::new(&specs).with_arm(arm);
    let q0 = [0.2, -0.7, 0.1, -0.85, 1.5, 1.0, 0.0];
    let config = ControllerConfig {
        control_points: points,
        policy: Policy::Always,
        ..ControllerConfig::default()
    };
    let trajectory = fixtures::seed_circle(&chain, &q0);
    let mut c = Controller::new(chain, config, trajectory).unwrap();
    let mut q = q0.to_vec();
    let tick = |c: &mut Controller, k: usize, q: &mut Vec<f64>| {
        let r = c.step(k as f64 * 1e-3, q, &set).unwrap();
        for (qj, v) in q.iter_mut().zip(r.qdot_cmd.iter()) {
            *qj += v * 1e-3;
        }
    };
    for k in 0..100 {
        tick(&mut c, k, &mut q);
    }
    let n = allocations(|| {
        for k in 100..2100 {
            tick(&mut c, k, &mut q);
        }
    });
    assert_eq!(n, 0, "whole-arm ticks allocated {n} times");
    // Every link's point found an obstacle, on the link's surface.
    assert!(c.record().points[1..].iter().all(|p| p.nearest.is_some()));
}

/// The field's link queries without its own nearest-obstacle search: the trait's default,
/// which asks every obstacle in index order.
struct InIndexOrder<'a>(&'a ObstacleSet);

impl ObstacleField for InIndexOrder<'_> {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn closest(&self, index: usize, p: &Point3<f64>) -> Proximity {
        self.0.closest(index, p)
    }
    fn name(&self, index: usize) -> &str {
        self.0.name(index)
    }
    fn closest_to_link(
        &self,
        frame: usize,
        pose: &Isometry3<f64>,
        index: usize,
        max_distance: f64,
    ) -> Option<LinkProximity> {
        self.0.closest_to_link(frame, pose, index, max_distance)
    }
    fn has_link_geometry(&self, frame: usize) -> bool {
        self.0.has_link_geometry(frame)
    }
}

/// At `q`, for every link frame of `arm`: the set's nearest obstacle to the link, checked equal
/// to every obstacle asked in index order, then `check(frame, pose, (index, proximity))`.
fn each_link(
    set: &ObstacleSet,
    arm: &ArmGeometry,
    chain: &Chain,
    data: &mut KinematicsData,
    q: &[f64],
    mut check: impl FnMut(usize, &Isometry3<f64>, (usize, LinkProximity)),
) {
    forward_kinematics(chain, data, q);
    for frame in arm.frames() {
        let id = chain.frame(&chain.frames()[frame].name).unwrap();
        let pose = *data.frame_pose(id);
        let fast = set.nearest_to_link(frame, &pose);
        let plain = InIndexOrder(set).nearest_to_link(frame, &pose);
        assert_eq!(fast, plain, "frame {frame}, q {q:?}");
        check(frame, &pose, fast.expect("obstacles within reach"));
    }
}

/// `ObstacleSet` asks the obstacle with the nearest bounding sphere first and skips the ones
/// its sphere test rules out: the same obstacle (the lowest index of a tie: two balls at one
/// place), the same points and distance as every obstacle asked in index order, and as the
/// minimum of the unbounded queries.
#[test]
fn the_nearest_obstacle_to_a_link_is_the_one_every_query_in_index_order_finds() {
    let robot = load_urdf(&fixtures::lwr4_path()).unwrap();
    let chain = Chain::from_robot(&robot, "link_0", "flange").unwrap();
    let arm = ArmGeometry::new(&robot, &chain).unwrap();
    let mut data = KinematicsData::new(&chain);
    let mut uniform = fixtures::uniform(0x2545_f491_4f6c_dd1d_u64);
    let (mut queries, mut ties, mut not_first) = (0, 0, 0);
    for _ in 0..200 {
        let mut at = || {
            [
                0.8 * uniform() - 0.4,
                0.8 * uniform() - 0.4,
                1.1 * uniform(),
            ]
        };
        let (a, b, c) = (at(), at(), at());
        let specs = [
            ball("a", 0.04, a),
            ObstacleSpec::fixed(
                "box",
                ObstacleShape::Cuboid {
                    half_extents: [0.05, 0.1, 0.03],
                },
                b,
            ),
            ball("b", 0.06, c),
            ball("a-again", 0.04, a),
        ];
        let set = ObstacleSet::new(&specs).with_arm(arm.clone());
        let q: Vec<f64> = (0..7).map(|_| 2.0 * uniform() - 1.0).collect();
        each_link(&set, &arm, &chain, &mut data, &q, |frame, pose, (i, lp)| {
            let unbounded = (0..set.len())
                .filter_map(|i| Some((i, set.closest_to_link(frame, pose, i, f64::INFINITY)?)))
                .reduce(|a, b| if b.1.distance < a.1.distance { b } else { a });
            assert_eq!(Some((i, lp)), unbounded, "frame {frame}, q {q:?}");
            queries += 1;
            ties += usize::from(
                i == 0
                    && set
                        .closest_to_link(frame, pose, 3, f64::INFINITY)
                        .map(|l| l.distance)
                        == Some(lp.distance),
            );
            not_first += usize::from(i != 0);
        });
    }
    // The tie and the other obstacles' wins are exercised.
    assert!(
        queries == 1400 && ties > 100 && not_first > 400,
        "{queries} {ties} {not_first}"
    );
}

/// The same with more obstacles than `ObstacleSet` keeps sphere gaps for (eight): twelve
/// balls and a box, the last ball a copy of the fourth (a tie across the kept gaps), and the
/// winners beyond the eighth obstacle exercised.
#[test]
fn among_many_obstacles_the_nearest_to_a_link_is_the_one_in_index_order() {
    let robot = load_urdf(&fixtures::lwr4_path()).unwrap();
    let chain = Chain::from_robot(&robot, "link_0", "flange").unwrap();
    let arm = ArmGeometry::new(&robot, &chain).unwrap();
    let mut data = KinematicsData::new(&chain);
    let mut uniform = fixtures::uniform(0x6a09_e667_f3bc_c908_u64);
    let (mut beyond, mut ties) = (0, 0);
    for _ in 0..100 {
        let mut at = || {
            [
                0.8 * uniform() - 0.4,
                0.8 * uniform() - 0.4,
                1.1 * uniform(),
            ]
        };
        let mut specs: Vec<ObstacleSpec> = (0..11)
            .map(|k| ball(&format!("b{k}"), 0.02 + 0.005 * k as f64, at()))
            .collect();
        specs.insert(
            5,
            ObstacleSpec::fixed(
                "box",
                ObstacleShape::Cuboid {
                    half_extents: [0.05, 0.1, 0.03],
                },
                at(),
            ),
        );
        let mut copy = specs[3].clone();
        copy.name = "b3-again".into();
        specs.push(copy);
        let set = ObstacleSet::new(&specs).with_arm(arm.clone());
        let q: Vec<f64> = (0..7).map(|_| 2.0 * uniform() - 1.0).collect();
        each_link(&set, &arm, &chain, &mut data, &q, |frame, pose, (i, lp)| {
            beyond += usize::from(i >= 8);
            ties += usize::from(
                i == 3
                    && set
                        .closest_to_link(frame, pose, 12, f64::INFINITY)
                        .map(|l| l.distance)
                        == Some(lp.distance),
            );
        });
    }
    assert!(
        beyond > 100 && ties > 20,
        "{beyond} beyond the eighth, {ties} ties"
    );
}
