//! A target streamed to the controller from outside every tick, as a teleoperation device or
//! a planner would send it: the end-effector task of the report's stack follows a figure-eight
//! that only this loop knows. `Controller::set_target` takes the point and its velocity (the
//! feed-forward of eq. (4)) and allocates nothing, so it can run in the control loop.
//!
//!     cargo run --example streamed_target

use control::{Controller, ControllerConfig, ObstacleField, Proximity, TaskTarget, Trajectory};
use kinematics::{Chain, KinematicsData, forward_kinematics, point_world};
use nalgebra::{Point3, Vector3};
use std::f64::consts::TAU;
use std::path::Path;

/// No obstacles.
struct Free;

impl ObstacleField for Free {
    fn len(&self) -> usize {
        0
    }

    fn closest(&self, _index: usize, p: &Point3<f64>) -> Proximity {
        Proximity {
            point: *p,
            distance: f64::INFINITY,
        }
    }

    fn name(&self, _index: usize) -> &str {
        ""
    }
}

/// What the run measured.
#[derive(Debug)]
pub struct Outcome {
    /// Ticks run.
    pub ticks: usize,
    /// Largest ||r_d - r|| after the first second (m), the streamed target being r_d.
    pub max_error_after_1s: f64,
    /// ||r_d - r|| at the last tick (m).
    pub final_error: f64,
    /// How far the streamed target went from the start (m): the error is small relative to it.
    pub target_excursion: f64,
}

/// The figure-eight the outside sends: 8 cm wide, 4 cm high, one loop in 4 s, faded in over
/// the first second so it starts at rest. Returns (r_d, r_dot_d).
fn figure_eight(start: Point3<f64>, t: f64) -> (Point3<f64>, Vector3<f64>) {
    let (a, w) = (0.04, TAU / 4.0);
    let (ramp, ramp_dot) = if t < 1.0 {
        (t * t * (3.0 - 2.0 * t), 6.0 * t * (1.0 - t))
    } else {
        (1.0, 0.0)
    };
    let shape = Vector3::new(0.0, a * (w * t).sin(), 0.5 * a * (2.0 * w * t).sin());
    let shape_dot = Vector3::new(0.0, a * w * (w * t).cos(), a * w * (2.0 * w * t).cos());
    (start + shape * ramp, shape_dot * ramp + shape * ramp_dot)
}

/// 6 s at 1 kHz on the LWR4 in a kinematic loop (q += q_dot dt).
pub fn run() -> Result<Outcome, Box<dyn std::error::Error>> {
    let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/lwr4.urdf");
    let chain = Chain::from_urdf_file(&urdf, "link_0", "flange")?;
    let q0 = [0.2, -0.7, 0.1, -0.85, 1.5, 1.0, 0.0];
    let mut data = KinematicsData::new(&chain);
    forward_kinematics(&chain, &mut data, &q0);
    let flange = chain.frame("flange").ok_or("no flange")?;
    let start = point_world(&chain, &data, flange, &Vector3::zeros());
    // The path is only the start: every tick's target comes from set_target.
    let config = ControllerConfig::default();
    let dt = config.dt;
    let mut controller = Controller::new(chain, config, Trajectory::Hold { at: start })?;
    let mut q = q0.to_vec();
    let mut o = Outcome {
        ticks: 6000,
        max_error_after_1s: 0.0,
        final_error: 0.0,
        target_excursion: 0.0,
    };
    for k in 0..o.ticks {
        let t = k as f64 * dt;
        let (position, velocity) = figure_eight(start, t);
        o.target_excursion = o.target_excursion.max((position - start).norm());
        controller.set_target("end_effector", TaskTarget::Point { position, velocity })?;
        let r = controller.step(t, &q, &Free)?;
        let error = r.task("end_effector").map_or(f64::NAN, |e| e.error);
        if t >= 1.0 {
            o.max_error_after_1s = o.max_error_after_1s.max(error);
        }
        o.final_error = error;
        for (qi, v) in q.iter_mut().zip(r.qdot_cmd.iter()) {
            *qi += v * dt;
        }
    }
    Ok(o)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let o = run()?;
    println!(
        "LWR4, end-effector on a streamed figure-eight ({:.1} cm from the start at most), {} ticks",
        o.target_excursion * 100.0,
        o.ticks
    );
    println!(
        "tracking error: {:.4} mm largest after 1 s, {:.4} mm at the end",
        o.max_error_after_1s * 1e3,
        o.final_error * 1e3
    );
    Ok(())
}
