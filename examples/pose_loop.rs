//! The controller in a kinematic closed loop (q += q_dot dt, no physics engine), as on a real
//! arm's velocity interface: the LWR4 of `robots/lwr4.urdf` holds its flange's orientation while
//! the flange tracks a circle, beside two obstacles given by an analytic field (a ball beside the elbow
//! and a point beside the upper arm), with the report's collision tasks on the elbow and the upper arm.
//!
//!     cargo run --example pose_loop

use control::{
    ControlError, ControlPointSpec, Controller, ControllerConfig, ObstacleField, OrientationTarget,
    Policy, Proximity, TaskSpec, TimeLaw, Trajectory,
};
use kinematics::{Chain, KinematicsData, forward_kinematics, point_world};
use nalgebra::{Point3, Vector3};
use std::path::Path;

/// Balls in closed form; a ball of radius 0 is a point obstacle.
pub struct Balls {
    /// Centres (m), world frame.
    pub centres: Vec<Point3<f64>>,
    /// Radii (m).
    pub radii: Vec<f64>,
}

impl ObstacleField for Balls {
    fn len(&self) -> usize {
        self.centres.len()
    }

    fn closest(&self, index: usize, p: &Point3<f64>) -> Proximity {
        let (c, r) = (self.centres[index], self.radii[index]);
        let towards = (p - c).try_normalize(0.0).unwrap_or_else(Vector3::z);
        Proximity {
            point: c + towards * r,
            distance: (p - c).norm() - r,
        }
    }

    fn name(&self, index: usize) -> &str {
        ["ball", "point"][index.min(1)]
    }
}

/// What the run measured.
#[derive(Debug)]
pub struct Outcome {
    /// Ticks run.
    pub ticks: usize,
    /// Smallest distance of any watched point (flange, elbow, upper arm) to an obstacle (m).
    pub min_distance: f64,
    /// Largest ||r_d - r|| of the flange over the run (m).
    pub max_position_error: f64,
    /// Largest angle between the flange's orientation and its start orientation (rad).
    pub max_orientation_error: f64,
    /// Ticks with a collision task in the stack.
    pub collision_ticks: usize,
}

/// The seed scenes' start (rad).
pub const Q0: [f64; 7] = [0.2, -0.7, 0.1, -0.85, 1.5, 1.0, 0.0];

/// The LWR4 from `link_0` to `flange`.
pub fn lwr4() -> Result<Chain, kinematics::KinematicsError> {
    let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/lwr4.urdf");
    Chain::from_urdf_file(&urdf, "link_0", "flange")
}

/// World position of `offset` in `link` at `q`.
pub fn point_at(chain: &Chain, link: &str, offset: [f64; 3], q: &[f64]) -> Point3<f64> {
    let mut data = KinematicsData::new(chain);
    forward_kinematics(chain, &mut data, q);
    let frame = chain.frame(link).expect("a link of the chain");
    point_world(chain, &data, frame, &Vector3::from(offset))
}

/// 8 s at 1 kHz: one 15 cm circle, quintic, through the flange's start.
pub fn run() -> Result<Outcome, Box<dyn std::error::Error>> {
    let chain = lwr4()?;
    let start = point_at(&chain, "flange", [0.0; 3], &Q0);
    let elbow = point_at(&chain, "link_4", [0.0; 3], &Q0);
    let upper_arm = point_at(&chain, "link_3", [0.0, 0.0, 0.2], &Q0);
    let circle = Trajectory::circle_through(
        start,
        0.15,
        Vector3::x(),
        Vector3::new(0.0, -1.0, 1.0),
        TimeLaw::Quintic { duration: 8.0 },
    )
    .ok_or("degenerate circle")?;
    let obstacles = Balls {
        centres: vec![
            elbow + Vector3::new(0.13, -0.075, -0.15),
            upper_arm + Vector3::new(0.0, 0.17, 0.0),
        ],
        radii: vec![0.04, 0.0],
    };
    let config = ControllerConfig {
        // The stack above the collision tasks: the flange's full pose (6 rows), then the
        // elevation of the forearm in what is left.
        tasks: Some(vec![
            TaskSpec::Pose {
                name: "flange".into(),
                link: None,
                offset: None,
                kp: 10.0,
                kp_orientation: 10.0,
                orientation: OrientationTarget::HoldStart,
            },
            TaskSpec::Elevation {
                name: "elevation".into(),
                from: None,
                to: None,
                kp: 2.0,
            },
        ]),
        control_points: ControlPointSpec::report_set(),
        policy: Policy::OnDanger,
        damping: priority::Damping::with_lambda_max(0.035),
        ..ControllerConfig::default()
    };
    let dt = config.dt;
    let mut controller = Controller::new(chain, config, circle)?;
    let mut q = Q0.to_vec();
    let mut o = Outcome {
        ticks: 8000,
        min_distance: f64::INFINITY,
        max_position_error: 0.0,
        max_orientation_error: 0.0,
        collision_ticks: 0,
    };
    for k in 0..o.ticks {
        let r = controller.step(k as f64 * dt, &q, &obstacles)?;
        let flange = r.task("flange").ok_or(ControlError::UnknownTask {
            name: "flange".into(),
        })?;
        o.max_position_error = o.max_position_error.max(flange.error);
        let rotation = flange.signal("rotation_error").unwrap_or(&[0.0; 3]);
        o.max_orientation_error = o
            .max_orientation_error
            .max(Vector3::from_column_slice(rotation).norm());
        for p in &r.points {
            o.min_distance = o.min_distance.min(p.distance);
        }
        if r.tasks.iter().any(|t| t.kind == "collision" && t.in_stack) {
            o.collision_ticks += 1;
        }
        for (qi, v) in q.iter_mut().zip(r.qdot_cmd.iter()) {
            *qi += v * dt;
        }
    }
    Ok(o)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let o = run()?;
    println!(
        "LWR4, pose task on a 15 cm circle, {} ticks of 1 ms",
        o.ticks
    );
    println!("minimum distance to an obstacle: {:.4} m", o.min_distance);
    println!(
        "tracking error: position {:.4} mm, orientation {:.4} deg (largest over the run)",
        o.max_position_error * 1e3,
        o.max_orientation_error.to_degrees()
    );
    println!(
        "ticks with a collision task in the stack: {}",
        o.collision_ticks
    );
    Ok(())
}
