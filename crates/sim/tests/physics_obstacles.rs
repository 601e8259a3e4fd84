//! The parry obstacle field against analytic formulas, obstacle motion, and the scene syntax.

use control::ObstacleField;
use nalgebra::{Point3, Vector3};
use sim::{Motion, ObstacleSet, ObstacleShape, ObstacleSpec};

/// A small deterministic generator (xorshift64*), uniform in [-1, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let x = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (x >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
    fn vec(&mut self, scale: f64) -> Vector3<f64> {
        Vector3::new(self.next(), self.next(), self.next()) * scale
    }
}

fn spec(name: &str, shape: ObstacleShape, position: [f64; 3], rpy: [f64; 3]) -> ObstacleSpec {
    ObstacleSpec {
        name: name.into(),
        shape,
        position,
        rpy,
        motion: None,
    }
}

#[test]
fn ball_closest_point_and_signed_distance_match_the_sphere_formula() {
    let c = Point3::new(0.3, -0.2, 0.5);
    let r = 0.07;
    let set = ObstacleSet::new(&[spec(
        "ball",
        ObstacleShape::Ball { radius: r },
        c.coords.into(),
        [0.0; 3],
    )]);
    let mut rng = Rng(7);
    let (mut inside, mut outside) = (0, 0);
    for _ in 0..2000 {
        let p = c + rng.vec(0.2);
        let d = (p - c).norm();
        if d < 1e-6 {
            continue;
        }
        let expected_point = c + (p - c) * (r / d);
        let prox = set.closest(0, &p);
        assert!((prox.distance - (d - r)).abs() < 1e-12, "{p} {prox:?}");
        assert!((prox.point - expected_point).norm() < 1e-12, "{p} {prox:?}");
        if d < r { inside += 1 } else { outside += 1 }
    }
    assert!(
        inside > 20 && outside > 20,
        "both sides sampled: {inside} {outside}"
    );
    assert_eq!(set.name(0), "ball");
    assert_eq!(set.len(), 1);
}

/// Distance and closest boundary point of an axis-aligned box of half extents `h` at the
/// origin, by cases: outside, clamp; inside, move the coordinate nearest a face onto it.
fn box_local(p: Vector3<f64>, h: Vector3<f64>) -> (Vector3<f64>, f64) {
    let q = p.abs() - h;
    if q.max() > 0.0 {
        let closest = Vector3::new(
            p.x.clamp(-h.x, h.x),
            p.y.clamp(-h.y, h.y),
            p.z.clamp(-h.z, h.z),
        );
        (closest, (p - closest).norm())
    } else {
        let axis = q.imax();
        let mut closest = p;
        closest[axis] = h[axis] * p[axis].signum();
        (closest, q[axis])
    }
}

#[test]
fn rotated_cuboid_closest_point_and_signed_distance_match_the_box_formula() {
    let h = Vector3::new(0.1, 0.05, 0.2);
    let s = spec(
        "box",
        ObstacleShape::Cuboid {
            half_extents: h.into(),
        },
        [0.4, 0.1, 0.6],
        [0.3, -0.4, 1.2],
    );
    let pose = s.base_pose();
    let set = ObstacleSet::new(&[s]);
    let mut rng = Rng(11);
    let (mut inside, mut outside) = (0, 0);
    for _ in 0..3000 {
        let p_local = rng.vec(0.3);
        let (c_local, d) = box_local(p_local, h);
        let p = pose * Point3::from(p_local);
        let prox = set.closest(0, &p);
        assert!((prox.distance - d).abs() < 1e-9, "{p_local} {d} {prox:?}");
        assert!(
            (prox.point - pose * Point3::from(c_local)).norm() < 1e-9,
            "{p_local} {prox:?}"
        );
        if d < 0.0 { inside += 1 } else { outside += 1 }
    }
    assert!(
        inside > 20 && outside > 20,
        "both sides sampled: {inside} {outside}"
    );
}

#[test]
fn capsule_distance_is_distance_to_its_axis_segment_minus_radius() {
    let (r, hh) = (0.05, 0.15);
    let s = spec(
        "cap",
        ObstacleShape::Capsule {
            radius: r,
            half_height: hh,
        },
        [0.0, 0.2, 0.3],
        [0.0, std::f64::consts::FRAC_PI_2, 0.0],
    );
    let pose = s.base_pose();
    let set = ObstacleSet::new(&[s]);
    let mut rng = Rng(3);
    for _ in 0..1000 {
        let p = pose * Point3::from(rng.vec(0.3));
        let local = pose.inverse() * p;
        let on_axis = Point3::new(0.0, 0.0, local.z.clamp(-hh, hh));
        let d = (local - on_axis).norm() - r;
        assert!((set.closest(0, &p).distance - d).abs() < 1e-9);
    }
}

#[test]
fn moving_obstacles_are_where_their_motion_says() {
    let mut lin = spec(
        "lin",
        ObstacleShape::Ball { radius: 0.05 },
        [0.1, 0.2, 0.3],
        [0.0; 3],
    );
    lin.motion = Some(Motion::Linear {
        velocity: [0.5, 0.0, -0.25],
    });
    let mut sine = spec(
        "sine",
        ObstacleShape::Ball { radius: 0.05 },
        [0.0, 0.0, 1.0],
        [0.0; 3],
    );
    sine.motion = Some(Motion::Sine {
        amplitude: [0.0, 0.2, 0.0],
        period: 2.0,
    });
    let mut set = ObstacleSet::new(&[lin, sine]);
    assert!((set.pose(0).translation.vector - Vector3::new(0.1, 0.2, 0.3)).norm() < 1e-15);
    // A quarter period: the full amplitude; half a period: back at the centre.
    set.set_time(0.5);
    assert!((set.pose(0).translation.vector - Vector3::new(0.35, 0.2, 0.175)).norm() < 1e-15);
    assert!((set.pose(1).translation.vector - Vector3::new(0.0, 0.2, 1.0)).norm() < 1e-15);
    set.set_time(1.0);
    assert!((set.pose(1).translation.vector - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
    // The field follows: distance from the sine ball's t = 1 centre is minus the radius.
    assert!((set.closest(1, &Point3::new(0.0, 0.0, 1.0)).distance + 0.05).abs() < 1e-12);
    for i in 0..2 {
        assert_eq!(set.pose(i), set.specs()[i].pose_at(1.0));
    }
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Scene {
    obstacles: Vec<ObstacleSpec>,
}

#[test]
fn scene_syntax_reads_every_shape_and_motion_and_refuses_unknown_keys() {
    let text = r#"
        [[obstacles]]
        name = "a"
        shape = { type = "ball", radius = 0.04 }
        position = [0.48, 0.06, 0.63]

        [[obstacles]]
        name = "b"
        shape = { type = "cuboid", half_extents = [0.1, 0.2, 0.3] }
        position = [0, 0, 0]
        rpy = [0, 0, 1.5]
        motion = { type = "linear", velocity = [0.1, 0, 0] }

        [[obstacles]]
        name = "c"
        shape = { type = "capsule", radius = 0.05, half_height = 0.1 }
        position = [1, 1, 1]
        motion = { type = "sine", amplitude = [0, 0, 0.1], period = 4 }

        [[obstacles]]
        name = "d"
        shape = { type = "cylinder", radius = 0.05, half_height = 0.1 }
        position = [1, 1, 1]
    "#;
    let scene: Scene = toml::from_str(text).expect("valid scene");
    assert_eq!(scene.obstacles.len(), 4);
    assert_eq!(
        scene.obstacles[0].shape,
        ObstacleShape::Ball { radius: 0.04 }
    );
    assert_eq!(scene.obstacles[1].rpy, [0.0, 0.0, 1.5]);
    assert_eq!(
        scene.obstacles[2].motion,
        Some(Motion::Sine {
            amplitude: [0.0, 0.0, 0.1],
            period: 4.0
        })
    );
    assert!(sim::validate_obstacles(&scene.obstacles).is_ok());

    for bad in [
        r#"shape = { type = "ball", radius = 0.04, colour = "red" }"#,
        r#"shape = { type = "sphere", radius = 0.04 }"#,
        r#"shape = { type = "ball", radius = 0.04 }
           velocity = [0, 0, 0]"#,
        r#"shape = { type = "ball", radius = "big" }"#,
    ] {
        let text = format!("[[obstacles]]\nname = \"x\"\nposition = [0, 0, 0]\n{bad}\n");
        assert!(toml::from_str::<Scene>(&text).is_err(), "accepted: {bad}");
    }
}
